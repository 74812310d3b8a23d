"""What ``ftform benchmark POLICY`` runs: the POLICY argument resolved to a factory, and a
checked wrapper that names the task and the agent of a bad action.

POLICY is, in this order of lookup:

0. ``reference``: on every task, that task's own 100-point reference policy
   (``Task.reference_policy``; it scores exactly 100 where the anchors were measured);
1. a registered controller (:func:`baselines.registry.names`: the shipped baselines
   ``zero``, ``fixed_time``, ``fixed_time:tuned``, ``linear``, ``linear:tuned``, …, and
   every ``baselines.register(name, factory, supports=…)``); a task it does not support
   is not applicable, with the reason;
2. a checkpoint directory of ``ftform train`` (:func:`agents.loading.load_agent`; no
   pickle is loaded).  It runs on the tasks whose env family and sizes (followers,
   observation, input, action) match its manifest; the others are not applicable;
3. ``module:factory`` or ``path/to/file.py:factory``: ``factory(env)`` is called once per
   task with an object whose ``.core`` is the task's batch core (``n``, ``obs_dim``,
   ``action_dim``, ``input_dim``, ``message_dim``, ``config``) and returns a policy with
   the baselines' calling convention: ``reset(seed=None, ids=None)`` (``reset()`` without
   ``ids`` is accepted) and ``act(obs)`` or ``__call__(obs)`` taking the whole batch of
   teams, a (B, N, O) array, and returning (B, N, A) actions (normalised inputs in
   [−1, 1], then the message slots).  ``baselines.interface.dispatch`` gives the dict
   form for the PettingZoo env from the same ``act``.  A factory may raise
   :class:`ftform_env.benchmarks.NotApplicable` for a task it does not handle.

Errors are :class:`BenchmarkPolicyError` (a :class:`baselines.io.UsageError`: the command
line reports them without a traceback, exit status 2), each naming the task and, for
actions, the agent: :class:`PolicyLoadError`, :class:`PolicyConventionError`,
:class:`PolicyOutputError`, :class:`PolicyCallError`.
"""
from __future__ import annotations

import inspect
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, Optional

import numpy as np

from baselines.io import UsageError, import_user_module
from ftform_env.benchmarks import NotApplicable

__all__ = ["REFERENCE", "BenchmarkPolicyError", "PolicyLoadError", "PolicyConventionError", "PolicyOutputError", "PolicyCallError",
           "PolicySpec", "resolve_policy", "CheckedPolicy"]


class BenchmarkPolicyError(UsageError):
    """A POLICY that cannot be benchmarked; ``task`` and ``agent`` say where (None: n/a)."""

    def __init__(self, message: str, task: Optional[str] = None, agent: Optional[str] = None):
        where = "".join([f"task {task}: " if task else "", f"agent {agent}: " if agent else ""])
        super().__init__(where + message)
        self.task, self.agent = task, agent


class PolicyLoadError(BenchmarkPolicyError):
    """POLICY is no registered baseline, loadable checkpoint or importable ``module:factory``."""


class PolicyConventionError(BenchmarkPolicyError):
    """The policy does not follow the baselines' calling convention."""


class PolicyOutputError(BenchmarkPolicyError):
    """Actions of the wrong shape, or not finite."""


class PolicyCallError(BenchmarkPolicyError):
    """The policy raised while acting."""


@dataclass(frozen=True)
class PolicySpec:
    """A resolved POLICY.

    Parameters
    ----------
    text : str
        The POLICY argument as given.
    kind : str
        ``"baseline"``, ``"checkpoint"`` or ``"factory"``.
    build : callable
        ``build(task, env) -> policy`` (may raise NotApplicable).
    info : dict
        JSON-ready facts about the policy (description, manifest, module).
    """

    text: str
    kind: str
    build: Callable[[Any, Any], Any]
    info: Dict[str, Any] = field(default_factory=dict)


def _build_registered(name: str, task, env):
    """The registered controller ``name`` built for ``task``'s env; a factory that raises
    (other than NotApplicable) is a :class:`PolicyCallError` naming the task."""
    from baselines.registry import make

    try:
        return make(name, env)
    except (NotApplicable, BenchmarkPolicyError):
        raise
    except Exception as e:
        raise PolicyCallError(f"controller {name!r}: its factory raised {type(e).__name__}: {e}", task=task.id) from e


def _baseline_spec(text: str) -> Optional[PolicySpec]:
    from baselines.registry import BASELINES

    c = BASELINES.get(text)
    if c is None:
        return None
    info: Dict[str, Any] = {"description": c.description}
    if c.law is not None:  # a shipped law records its law and parameter set
        info.update(law=c.law, params=c.params)
    return PolicySpec(text, "baseline", lambda task, env: _build_registered(text, task, env), info)


#: The POLICY that runs each task's own reference policy.
REFERENCE = "reference"


def _reference_spec() -> PolicySpec:
    return PolicySpec(REFERENCE, "reference", lambda task, env: _build_registered(task.reference_policy, task, env),
                      {"description": "each task's own 100-point reference policy (Task.reference_policy)"})


def _checkpoint_spec(text: str, trust: bool) -> PolicySpec:
    from .loading import CheckpointError, load_agent, read_metadata

    try:
        meta = read_metadata(text, trust=trust)
    except CheckpointError as e:
        raise PolicyLoadError(f"POLICY {text!r} is not a loadable checkpoint: {e}") from None

    def build(task, env):
        core = env.core
        if meta["env"] != task.family:
            raise NotApplicable(f"the checkpoint drives the {meta['env']} env, the task is {task.family}")
        for key, have, what in (("n_agents", core.n, "followers"), ("obs_dim", core.obs_dim, "observation size"),
                                ("input_dim", core.input_dim, "input size"), ("action_dim", core.action_dim, "action size")):
            if int(meta[key]) != int(have):
                raise NotApplicable(f"the checkpoint was trained with {what} {meta[key]}, the task's env has {have}")
        try:
            return load_agent(text, env, check_env=False, trust=trust)
        except CheckpointError as e:
            raise PolicyLoadError(f"POLICY {text!r}: {e}", task=task.id) from None

    info = {k: meta.get(k) for k in ("algo", "mode", "alpha", "env", "env_kwargs")}
    return PolicySpec(text, "checkpoint", build, info)


def _import_factory(text: str) -> Callable:
    mod_name, _, attr = text.rpartition(":")
    if not mod_name or not attr:
        raise PolicyLoadError(f"POLICY {text!r}: expected module:factory")
    try:
        module = import_user_module(mod_name, "ftform_benchmark_user")
    except FileNotFoundError:
        raise PolicyLoadError(f"POLICY {text!r}: no file {Path(mod_name).expanduser()}") from None
    except Exception as e:  # the user's module failed to import: say how, without a traceback
        raise PolicyLoadError(f"POLICY {text!r}: importing {mod_name!r} failed: {type(e).__name__}: {e}") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PolicyLoadError(f"POLICY {text!r}: {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise PolicyLoadError(f"POLICY {text!r}: {attr!r} is a {type(obj).__name__}, not a callable factory(env)")
    return obj


def _factory_spec(text: str) -> PolicySpec:
    factory = _import_factory(text)

    def build(task, env):
        try:
            return factory(env)
        except NotApplicable:
            raise
        except Exception as e:
            raise PolicyCallError(f"factory {text!r} raised {type(e).__name__}: {e}", task=task.id) from e

    return PolicySpec(text, "factory", build, {"factory": text})


def resolve_policy(text: str, trust: bool = False) -> PolicySpec:
    """Resolve the POLICY argument (see the module doc); :class:`PolicyLoadError` if nothing fits."""
    from baselines.registry import names

    if not isinstance(text, str) or not text.strip():
        raise PolicyLoadError("POLICY must be a baseline name, a checkpoint directory or module:factory")
    if text == REFERENCE:
        return _reference_spec()
    spec = _baseline_spec(text)
    if spec is not None:
        return spec
    if os.path.exists(text):
        if os.path.isfile(text) and text.endswith(".py"):
            raise PolicyLoadError(f"POLICY {text!r}: name the factory too, e.g. {text}:make_policy")
        return _checkpoint_spec(text, trust)
    if ":" in text:
        try:
            return _factory_spec(text)
        except PolicyLoadError as e:
            raise PolicyLoadError(f"{e} (and it is no registered baseline: {', '.join(names())})") from None
    raise PolicyLoadError(f"POLICY {text!r} is no registered baseline ({', '.join(names())}), no existing "
                          "checkpoint directory and no module:factory")


def _accepts_ids(fn) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "ids" or p.kind == p.VAR_KEYWORD for p in params)


class CheckedPolicy:
    """A policy wrapped for the benchmark rollout: calls it on the (B, N, O) batch and
    checks every action batch (shape (B, N, action_dim), finite), raising named errors.

    Rows of teams that ended early (the rollout restarts them and records nothing more)
    are reset through ``reset(ids=…)`` when the policy takes ``ids``; their actions are not
    checked (non-finite ones are replaced by 0 so the batch keeps running).
    """

    def __init__(self, policy, task_id: str, core, seeds=None):
        self.task, self.core = task_id, core
        self.seeds = list(seeds) if seeds is not None else None
        if not callable(getattr(policy, "reset", None)):
            raise PolicyConventionError(f"the policy ({type(policy).__name__}) has no reset() method; the baselines' "
                                        "convention is reset(seed=None, ids=None) and act(obs) / __call__(obs)",
                                        task=task_id)
        act = getattr(policy, "act", None)
        if act is None or not callable(act):
            if not callable(policy):
                raise PolicyConventionError(f"the policy ({type(policy).__name__}) has neither act(obs) nor __call__(obs)",
                                            task=task_id)
            act = policy
        self.policy, self._act = policy, act
        self._ids = _accepts_ids(policy.reset)
        self._dead: Optional[np.ndarray] = None
        self.step = 0
        self.agents = [f"follower_{i}" for i in range(core.n)]

    def reset(self, seed: Optional[int] = None, ids=None) -> None:
        if ids is None:
            self.policy.reset()
            self._dead = None
            return
        if self._dead is not None:
            self._dead[np.asarray(ids)] = True
        if self._ids:
            self.policy.reset(ids=ids)

    def _team(self, b: int) -> str:
        return f"team {b}" + (f" (seed {self.seeds[b]})" if self.seeds is not None and b < len(self.seeds) else "")

    def act(self, obs: np.ndarray) -> np.ndarray:
        B, N, A = obs.shape[0], self.core.n, self.core.action_dim
        if self._dead is None or self._dead.shape[0] != B:
            self._dead = np.zeros(B, dtype=bool)
        try:
            out = self._act(obs)
        except BenchmarkPolicyError:
            raise
        except Exception as e:
            if self.step == 0:
                raise PolicyConventionError(
                    f"the policy raised {type(e).__name__}: {e} on its first call with the batch of observations, a "
                    f"(B, N, O) = {tuple(obs.shape)} array; the benchmark calls act(obs) (or the policy) on the whole "
                    "batch, as the baselines take it (a dict-only policy can wrap a batch act with "
                    "baselines.interface.dispatch)", task=self.task) from e
            raise PolicyCallError(f"the policy raised {type(e).__name__} at step {self.step}: {e}", task=self.task) from e
        if isinstance(out, dict):
            raise PolicyConventionError("the policy returned a dict for a (B, N, O) batch array; it must return the "
                                        f"(B, N, A) = ({B}, {N}, {A}) array of actions", task=self.task)
        try:
            a = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise PolicyOutputError(f"actions are not numbers ({e})", task=self.task, agent=self.agents[0]) from None
        if a.shape != (B, N, A):
            raise PolicyOutputError(self._shape_message(a.shape, B, N, A), task=self.task,
                                    agent=self._shape_agent(a.shape, N))
        bad = ~np.isfinite(a)
        if bad.any():
            live = bad & ~self._dead[:, None, None]
            if live.any():
                b, i, k = (int(x) for x in np.argwhere(live)[0])
                raise PolicyOutputError(f"non-finite action {a[b, i, k]!r} (component {k} of {A}) at step {self.step}, "
                                        f"{self._team(b)}", task=self.task, agent=self.agents[i])
            a = np.where(bad, 0.0, a)
        self.step += 1
        return a

    def _shape_agent(self, shape, N: int) -> str:
        if len(shape) == 3 and shape[1] > N:
            return f"follower_{N} (the task has {N} agents, follower_0 … follower_{N - 1})"
        if len(shape) == 3 and shape[1] < N:
            return f"follower_{shape[1]} (no action returned for it and the later ones)"
        return "follower_0 (and every other agent)"

    def _shape_message(self, shape, B: int, N: int, A: int) -> str:
        I, M = self.core.input_dim, self.core.message_dim
        return (f"actions of shape {tuple(shape)} at step {self.step}; expected (B, N, A) = ({B}, {N}, {A}): "
                f"{B} teams, {N} agents, A = {I} normalised inputs + {M} message slots")
