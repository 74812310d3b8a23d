"""Save and load learned agents.

A checkpoint is SB3's zip (``model.save``) with one more member, ``ftform_agent.json``:
the algorithm, mode (residual / pure), α, env family, the exact env options, the
sizes (N, observation, residual observation, input and action), the package versions
and the training config.  ``load_agent(path, env)`` returns a :class:`ResidualAgent`
with the baselines' interface, usable in the PettingZoo env::

    env = wmr_formation_v0.parallel_env(**agent_env_kwargs)
    agent = load_agent("out/ppo/best.zip", env)
    obs, _ = env.reset(seed=0); agent.reset(seed=0)
    while env.agents:
        obs, *_ = env.step(agent(obs))

Every failure says what is wrong: a missing file, a file that is not a zip or whose zip
is corrupt, a zip without ``ftform_agent.json`` (a plain SB3 model), an env with
another number of followers, observation or action size, or other env options.
"""
from __future__ import annotations

import json
import os
import zipfile
from typing import Any, Dict, Mapping, Optional

import numpy as np

from .common import POLICY_NEUTRAL_OPTIONS, config_differences, core_env, core_of, family, make_core

__all__ = ["CheckpointError", "META_NAME", "FORMAT", "save_agent", "read_metadata", "load_agent", "load_model"]

META_NAME = "ftform_agent.json"
FORMAT = "ftform-agent/1"
ALGOS = ("ppo", "sac")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (corrupt, not an ftform agent, or mismatched)."""


def _algo_cls(algo: str):
    from stable_baselines3 import PPO, SAC

    try:
        return {"ppo": PPO, "sac": SAC}[algo]
    except KeyError:
        raise CheckpointError(f"unknown algorithm {algo!r} in the checkpoint; known: {ALGOS}") from None


def save_agent(model, path, metadata: Mapping[str, Any]) -> str:
    """``model.save(path)`` and add ``ftform_agent.json`` (``metadata``) to the zip."""
    path = os.fspath(path)
    if not path.endswith(".zip"):
        path += ".zip"
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    meta = dict(metadata)
    meta.setdefault("format", FORMAT)
    text = json.dumps(meta, indent=2, allow_nan=False)
    tmp = path + ".tmp.zip"
    model.save(tmp)
    with zipfile.ZipFile(tmp, "a") as z:
        z.writestr(META_NAME, text)
    os.replace(tmp, path)
    return path


def read_metadata(path) -> Dict[str, Any]:
    """The ``ftform_agent.json`` of a checkpoint (with the errors of the module doc)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint not found: {path}")
    if os.path.isdir(path):
        raise CheckpointError(f"{path} is a directory, not a checkpoint zip (pass e.g. {os.path.join(path, 'best.zip')})")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path} is not a zip file: corrupt or truncated checkpoint (or not a checkpoint)")
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            if bad is not None:
                raise CheckpointError(f"{path}: corrupt zip (member {bad!r} fails its CRC check)")
            names = z.namelist()
            if "data" not in names:
                raise CheckpointError(f"{path}: corrupt or truncated checkpoint zip (no SB3 'data' member; "
                                      f"found {names[:4]})")
            if META_NAME not in names:
                raise CheckpointError(f"{path} has no {META_NAME}: not an ftform agent checkpoint "
                                      f"(a plain SB3 model? save with agents.loading.save_agent)")
            raw = z.read(META_NAME)
    except CheckpointError:
        raise
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as e:
        raise CheckpointError(f"{path}: corrupt zip ({e})") from None
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: {META_NAME} is not valid JSON ({e})") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: unknown checkpoint format {meta.get('format')!r} (expected {FORMAT!r})")
    for k in ("algo", "mode", "alpha", "env", "env_kwargs", "n_agents", "obs_dim", "residual_obs_dim", "input_dim", "action_dim"):
        if k not in meta:
            raise CheckpointError(f"{path}: {META_NAME} lacks {k!r}")
    return meta


def load_model(path, meta: Optional[Mapping[str, Any]] = None, device: str = "cpu"):
    """The SB3 model of a checkpoint (``CheckpointError`` if SB3 cannot read it)."""
    meta = read_metadata(path) if meta is None else meta
    cls = _algo_cls(meta["algo"])
    try:
        model = cls.load(os.fspath(path), device=device)
    except Exception as e:  # SB3 raises many kinds (KeyError, RuntimeError, pickle errors …)
        raise CheckpointError(f"{path}: the SB3 {meta['algo'].upper()} model cannot be loaded "
                              f"({type(e).__name__}: {e})") from None
    shape = tuple(getattr(model.observation_space, "shape", ()) or ())
    if shape != (int(meta["residual_obs_dim"]),):
        raise CheckpointError(f"{path}: the network takes observations of shape {shape}, the metadata says "
                              f"({meta['residual_obs_dim']},)")
    return model


def _check_env(path, meta, core) -> None:
    """Mismatches between a checkpoint and an env, each by name."""
    checks = (("n_agents", core.n, "number of followers N"), ("obs_dim", core.obs_dim, "observation size"),
              ("input_dim", core.input_dim, "physical input size"), ("action_dim", core.action_dim, "action size"))
    for key, have, what in checks:
        if int(meta[key]) != int(have):
            raise CheckpointError(f"{path}: {what} mismatch: the checkpoint was trained with {key} = {meta[key]}, "
                                  f"the env has {have}")
    fam = family(meta["env"])
    try:
        saved = fam.config_cls.from_options(**meta["env_kwargs"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: the checkpoint's env options are not accepted by this ftform_env ({e})") from None
    diff = config_differences(saved, core.config, ignore=POLICY_NEUTRAL_OPTIONS)
    if diff:
        raise CheckpointError(f"{path}: env options mismatch in {', '.join(diff)}: the env differs from the one the agent "
                              f"was trained on (checkpoint env_kwargs = {json.dumps(meta['env_kwargs'])})")


def load_agent(path, env=None, device: str = "cpu", check_env: bool = True):
    """Load a checkpoint as a policy with the baselines' interface (``reset``,
    ``__call__`` on dicts or arrays, ``act``).  ``env``: the PettingZoo env (or any
    object with ``.core``) it will drive; None builds a batch core from the saved env
    options (for array use).  ``check_env=False`` skips the env-options comparison
    (the sizes are always checked)."""
    from .residual import ResidualAgent

    meta = read_metadata(path)
    if env is None:
        try:
            env = core_env(make_core(meta["env_kwargs"], 1, meta["env"]))
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{path}: the checkpoint's env options are not accepted by this ftform_env ({e})") from None
    core = core_of(env)
    if check_env:
        _check_env(path, meta, core)
    else:
        for key, have in (("n_agents", core.n), ("obs_dim", core.obs_dim), ("input_dim", core.input_dim)):
            if int(meta[key]) != int(have):
                raise CheckpointError(f"{path}: {key} mismatch: checkpoint {meta[key]}, env {have}")
    model = load_model(path, meta, device=device)
    return ResidualAgent(env, residual_fn=predictor(model), mode=meta["mode"], alpha=meta["alpha"], metadata=meta,
                         observer_sees_residual=bool(meta.get("observer_sees_residual", True)))


def predictor(model):
    """Deterministic action of an SB3 model on ``(M, R)`` residual observations."""

    def fn(r: np.ndarray) -> np.ndarray:
        a, _ = model.predict(np.asarray(r, dtype=np.float32), deterministic=True)
        return a

    return fn
