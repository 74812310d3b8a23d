"""Shared, light helpers of the learned agents: env families, scenario options, seeds,
config fingerprints and version records.  No torch or SB3 here (``import agents.common``
stays as cheap as ``import baselines``).

Env options always travel as a plain dict (``env_kwargs``) from the command line to the
batch core, the PettingZoo env and the checkpoint, so options the env gains later
(``scenario=…``, …) need no change here.
"""
from __future__ import annotations

import dataclasses
import json
import platform
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

from ftform_env.wmr import PAPER_EXPERIMENT

__all__ = [
    "DEFAULT_MODEL",
    "DEFAULT_ENV",
    "EVAL_SEED_BASE",
    "TeamSeeds",
    "HELDOUT_SEED_BASE",
    "POLICY_NEUTRAL_OPTIONS",
    "Family",
    "family",
    "scenario_kwargs",
    "make_env_kwargs",
    "make_core",
    "core_env",
    "core_of",
    "check_json_kwargs",
    "config_fingerprint",
    "config_differences",
    "versions",
    "episode_streams",
]

#: The robot model of the project's experiments: the default of ``--env``.
DEFAULT_MODEL = "wmr"
#: Its env options of the paper's experiment (§5; ``ftform_env.wmr.PAPER_EXPERIMENT``): the
#: default of ``ftform train`` / ``ftform compare``.
DEFAULT_ENV: Dict[str, Any] = dict(PAPER_EXPERIMENT)

#: Seeds of the periodic evaluation during training: EVAL_SEED_BASE + i.
EVAL_SEED_BASE = 500_000
#: Held-out seeds of ``ftform compare``: HELDOUT_SEED_BASE + i (disjoint from training,
#: whose teams start from ``seed + k`` with small seeds, and from the evaluation seeds).
HELDOUT_SEED_BASE = 1_000_000

#: Env options a trained policy does not depend on (checked loosely at load time).
POLICY_NEUTRAL_OPTIONS = ("max_cycles", "render_mode", "num_threads")


@dataclasses.dataclass(frozen=True)
class Family:
    """One env family (a registered robot model): its model, config and batch classes."""

    name: str
    model: Any
    config_cls: Any
    batch_cls: Any

    @property
    def capabilities(self):
        """What the model offers (:class:`ftform_env.robot_model.Capabilities`)."""
        return self.model.capabilities

    @property
    def fixed_time_cls(self):
        """The model's fixed-time policy class (``NotApplicable`` for a model without one)."""
        return self.law_class("fixed-time")

    @property
    def linear_cls(self):
        """The model's linear-consensus policy class (``NotApplicable`` for a model without one)."""
        return self.law_class("linear")

    def law_class(self, law: str):
        """The policy class of a scripted ``law`` for this model (:func:`baselines.registry.law_class`)."""
        from baselines.registry import law_class

        return law_class(self.name, law)


def env_names() -> tuple:
    """The names ``--env`` accepts: every registered robot model."""
    from ftform_env.model_registry import model_names

    return model_names()


def family(name: str = DEFAULT_MODEL) -> Family:
    """The registered robot model ``name`` (``"wmr"``: ``ftform/WMRFormation-v0``,
    ``"hmas"``, or any model registered with :func:`ftform_env.model_registry.register_model`):
    its configuration and core; its scripted laws are looked up when asked for."""
    import functools

    from ftform_env.model_registry import get_model, model_names
    from ftform_env.simulation import TeamBatch

    if name not in model_names():
        raise ValueError(f"env family must be a registered robot model ({', '.join(model_names())}), got {name!r}")
    model = get_model(name)
    return Family(name, model, model.config_cls, functools.partial(TeamBatch, model))


def models_with(capability: str) -> tuple:
    """Names of the registered models whose :class:`~ftform_env.robot_model.Capabilities`
    has ``capability`` true (for messages: ``models_with("body_frame")``)."""
    from ftform_env.model_registry import get_model, model_names

    return tuple(n for n in model_names() if getattr(get_model(n).capabilities, capability))


def scenario_kwargs(name: str, env: str = DEFAULT_MODEL) -> Dict[str, Any]:
    """Env options of a named scenario — the ONE place the mapping lives.

    ``"ideal"``: the paper's assumptions, no extra option (the env default).
    ``"qbot_realistic"``: the non-ideal conditions (delayed/lossy links, switching
    graphs, saturation, noise, mismatch) as ``scenario="qbot_realistic"``.
    """
    if name == "ideal":
        return {}
    if name == "qbot_realistic":
        return {"scenario": "qbot_realistic"}
    raise ValueError(f"scenario must be 'ideal' or 'qbot_realistic', got {name!r}")


def make_env_kwargs(scenario: str = "ideal", env: str = DEFAULT_MODEL, overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The model's experiment options (``RobotModel.default_options``: the paper's set-up
    for the WMR, the baseline's relay message size for the HMAS) + the scenario's options
    + explicit overrides (in that order)."""
    given: Dict[str, Any] = dict(scenario_kwargs(scenario, env))
    given.update(dict(overrides or {}))
    kw: Dict[str, Any] = dict(family(env).model.default_options(given))
    kw.update(given)
    check_json_kwargs(kw)
    return kw


def check_json_kwargs(kw: Mapping[str, Any]) -> None:
    """Env options saved with a checkpoint must be JSON (names, numbers, lists, dicts)."""
    try:
        json.dumps(kw, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise TypeError(f"env options must be JSON-serialisable (names, numbers, lists, dicts) to be saved "
                        f"with a checkpoint: {e}") from None


def make_core(env_kwargs: Mapping[str, Any], batch: int, env: str = DEFAULT_MODEL):
    """One batch core ``TeamBatch(model, config, batch)`` of the family from env options."""
    fam = family(env)
    config = fam.config_cls.from_options(**dict(env_kwargs))
    return fam.batch_cls(config, batch=int(batch))


class core_env:
    """The minimal 'env' a baseline policy is built from: an object with ``.core``."""

    def __init__(self, core):
        self.core = core


def core_of(env):
    """The batch core of a PettingZoo env, a Gymnasium view, a wrapper or a ``core_env``."""
    for cand in (env, getattr(env, "unwrapped", None), getattr(getattr(env, "unwrapped", None), "parallel", None),
                 getattr(env, "parallel", None)):
        core = getattr(cand, "core", None)
        if core is not None:
            return core
    raise TypeError(f"{type(env).__name__} is not an ftform env (no .core batch simulation)")


def episode_streams(base_seed: int, episode: int):
    """RNG streams of a team's ``episode``-th episode since it was seeded with
    ``base_seed``: episode 0 is exactly ``spawn_streams(base_seed)`` (the PettingZoo env's
    ``reset(seed=base_seed)``); later ones ``spawn_streams(SeedSequence([base_seed, e]))``.
    The return value is opaque (it is handed to ``core.reset`` as is)."""
    from ftform_env.simulation import spawn_streams

    if episode == 0:
        return spawn_streams(int(base_seed))
    return spawn_streams(np.random.SeedSequence([int(base_seed), int(episode)]))


class TeamSeeds:
    """The episode seeds of K teams on one batch core.

    Team k seeded with s plays episode 0 = ``episode_streams(s, 0)`` (the PettingZoo env's
    ``reset(seed=s)``), then episodes 1, 2 … of the same base seed at each restart; a team
    restarted before it was ever seeded gets a base seed drawn from fresh entropy.

    Parameters
    ----------
    teams : int
        K.
    """

    def __init__(self, teams: int):
        self.base = np.zeros(int(teams), dtype=np.int64)
        self.episode = np.zeros(int(teams), dtype=np.int64)
        self.seeded = False
        self._entropy = np.random.default_rng()

    def streams(self, ids, fresh_seeds: Optional[Sequence[Optional[int]]] = None) -> list:
        """The RNG streams of the next episode of each team in ``ids``; ``fresh_seeds[j]``
        (not None) starts team ``ids[j]`` over at episode 0 of that base seed."""
        out = []
        for j, k in enumerate(ids):
            s = None if fresh_seeds is None else fresh_seeds[j]
            if s is not None:
                self.base[k] = int(s)
                self.episode[k] = 0
            elif not self.seeded:
                self.base[k] = int(self._entropy.integers(0, 2**62))
                self.episode[k] = 0
            else:
                self.episode[k] += 1
            out.append(episode_streams(int(self.base[k]), int(self.episode[k])))
        self.seeded = True
        return out



# --------------------------------------------------------------------------- fingerprints
def _canon(v, depth: int = 0):
    if depth > 6:
        return repr(v)
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, np.ndarray):
        return _canon(v.tolist(), depth + 1)
    if isinstance(v, (list, tuple)):
        return [_canon(x, depth + 1) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _canon(x, depth + 1) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
    if dataclasses.is_dataclass(v):
        d = {f.name: _canon(getattr(v, f.name), depth + 1) for f in dataclasses.fields(v) if not f.name.startswith("_")}
        return {"__class__": type(v).__name__, **d}
    if hasattr(v, "__dict__"):
        d = {k: _canon(x, depth + 1) for k, x in sorted(vars(v).items()) if not k.startswith("_")}
        return {"__class__": type(v).__name__, **d}
    return repr(v)


def config_fingerprint(config) -> Dict[str, Any]:
    """A JSON-able canonical form of a validated env config (every init field, resolved:
    the topology's matrices, the reference's and disturbance's parameters …)."""
    return {f.name: _canon(getattr(config, f.name)) for f in dataclasses.fields(config) if f.init}


def config_differences(a, b, ignore: Iterable[str] = POLICY_NEUTRAL_OPTIONS) -> List[str]:
    """Names of the config fields in which two validated configs differ."""
    fa, fb = config_fingerprint(a), config_fingerprint(b)
    skip = set(ignore)
    return sorted(k for k in set(fa) | set(fb) if k not in skip and fa.get(k) != fb.get(k))


def versions() -> Dict[str, str]:
    """Versions of the packages a result depends on (those importable)."""
    out = {"python": platform.python_version()}
    for mod in ("ftform_env", "numpy", "scipy", "gymnasium", "pettingzoo", "torch", "stable_baselines3"):
        try:
            m = __import__(mod)
            out[mod] = str(getattr(m, "__version__", "?"))
        except ImportError:
            pass
    return out
