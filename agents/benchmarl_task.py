"""BenchMARL tasks for the formation envs (needs the ``marl`` extra).

``pip install torch==2.13.0 && pip install -e ".[marl]"`` installs BenchMARL and TorchRL;
this module imports both at import time, so import it only where the extra is installed
(``import agents`` and ``import ftform_env`` never import it).

:class:`FormationTask` enumerates eight tasks, the convention of BenchMARL's own
environments (``VmasTask``, ``PettingZooTask``): the WMR and the HMAS team, each in the
``ideal`` and the ``qbot_realistic`` scenario, each plain (the learner's action is the
env's action) or residual (the learner's action is a correction of the fixed-time
baseline's input, :class:`agents.wrappers.ResidualParallelEnv`)::

    WMR_IDEAL            WMR_REALISTIC            HMAS_IDEAL            HMAS_REALISTIC
    WMR_IDEAL_RESIDUAL   WMR_REALISTIC_RESIDUAL   HMAS_IDEAL_RESIDUAL   HMAS_REALISTIC_RESIDUAL

``FormationTask.WMR_IDEAL_RESIDUAL.get_task({"max_cycles": 500, "alpha": 0.3})`` gives
the :class:`FormationTaskClass` that a ``benchmarl.experiment.Experiment`` takes.  The
env is the one ``ftform train`` trains on (:func:`agents.common.make_env_kwargs`: the
paper's three robots in a triangle, ``message_dim`` for the baseline's messages), with
``message_dim = 0`` on the plain tasks unless given.  BenchMARL's ``num_envs`` teams run
in one batched TorchRL env (:class:`agents.torchrl_batched.FormationBatchedEnv`, the
default) or, with ``batched: false``, each in TorchRL's ``PettingZooWrapper``
(:class:`FormationTorchRLEnv`, with a vectorised step) inside BenchMARL's ``SerialEnv``;
both have the followers in one group ``"agents"``, the env's ``state()`` as ``"state"``
(MAPPO's centralised critic reads it) and the env's infos under ``("agents", "info")``.
The rewards are the env's (on batched residual tasks, optionally the comparison
cost's, as ``ftform train`` has them).  :class:`BaselineStart` (a BenchMARL callback) starts a residual policy at
the baseline, as ``ftform train`` does; :func:`run_experiment` adds it on the residual
tasks.

Run ``python -m agents.benchmarl_task --help`` for the command line (MAPPO or IPPO on
one task).
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import difflib
import json
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

try:
    import torch
    from benchmarl.environments.common import Task, TaskClass
    from tensordict import TensorDict
    from benchmarl.experiment.callback import Callback
    from torchrl.data import Composite
    from torchrl.envs import EnvBase, PettingZooWrapper
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("agents.benchmarl_task needs BenchMARL and TorchRL: "
                      "pip install torch==2.13.0 && pip install -e \".[marl]\"") from exc

from baselines.cliargs import seed_int

from .common import make_env_kwargs
from .residual import DEFAULT_ALPHA, alpha_vector, initial_log_std

__all__ = ["ENV_NAME", "GROUP", "BASELINE_START_SCALE", "BaselineStart", "FormationTask", "FormationTaskClass",
           "FormationTaskConfig", "FormationTorchRLEnv", "make_parallel_env", "run_experiment", "start_at_baseline", "main"]

#: The environment name of the tasks (BenchMARL's ``env_name``).
ENV_NAME = "ftform"
#: The one agent group: every follower.
GROUP = "agents"

#: Task name -> (env family, scenario, residual).
_TASKS: Dict[str, Tuple[str, str, bool]] = {
    f"{fam.upper()}_{sc_name}{'_RESIDUAL' if res else ''}": (fam, sc, res)
    for res in (False, True)
    for fam in ("wmr", "hmas")
    for sc_name, sc in (("IDEAL", "ideal"), ("REALISTIC", "qbot_realistic"))
}
#: The options of the residual tasks beyond the env's.
_RESIDUAL_OPTIONS = ("alpha", "baseline_params", "reward", "reward_scale", "divergence_penalty")
#: Env options a task config may not set: the task name fixes the scenario, and the
#: wrapper renders nothing.
_FIXED_OPTIONS = ("scenario", "render_mode")


def _model(family: str):
    """The registered robot model ``family``."""
    from .common import family as _family

    return _family(family).model


@dataclass(frozen=True)
class FormationTaskConfig:
    """The validated configuration of one formation task.

    Parameters
    ----------
    family : str
        A registered robot model (the tasks: ``"wmr"``, ``"hmas"``).
    scenario : str
        ``"ideal"`` or ``"qbot_realistic"``.
    residual : bool
        Whether the learner's action is a residual on the fixed-time baseline.
    env_options : dict
        The options of ``parallel_env`` the task builds the env with (the scenario
        included), validated by the env's own config class.
    alpha : tuple of float or None
        The residual gain per physical input component (residual tasks), None on the
        plain tasks.
    max_cycles : int
        The episode length in control steps (BenchMARL's ``max_steps``).
    batched : bool
        Whether the TorchRL env is one batched env of all teams
        (:class:`agents.torchrl_batched.FormationBatchedEnv`) rather than one env per
        team in BenchMARL's ``SerialEnv``.
    baseline_params : str or None
        The fixed-time baseline's parameter preset (``"default"``, ``"tuned"``; None: the
        default) on residual tasks.
    reward, reward_scale, divergence_penalty : str, float, str
        The learner's reward, as :class:`agents.vec_adapter.FormationVecEnv` has them
        (``"env"`` or ``"cost"``; > 0; ``"none"``, ``"bound"`` or ``"hold"``); other than
        ``"env"``, 1 and ``"none"`` on batched residual tasks only.

    Notes
    -----
    Built by :meth:`from_dict` from a task name and a BenchMARL config dict.
    """

    family: str
    scenario: str
    residual: bool
    env_options: Dict[str, Any]
    alpha: Optional[Tuple[float, ...]]
    max_cycles: int
    batched: bool = True
    baseline_params: Optional[str] = None
    reward: str = "env"
    reward_scale: float = 1.0
    divergence_penalty: str = "none"

    @classmethod
    def from_dict(cls, name: str, config: Optional[Mapping[str, Any]] = None) -> "FormationTaskConfig":
        """Validate ``config`` for task ``name``.

        Parameters
        ----------
        name : str
            A :class:`FormationTask` member name, e.g. ``"WMR_IDEAL_RESIDUAL"``.
        config : mapping, optional
            Env options of ``parallel_env`` (``max_cycles``, ``n_followers``, ``topology``,
            ``team_reward`` …, all but ``scenario`` and ``render_mode``), ``batched`` (bool,
            default True: all teams in one batched TorchRL env) and, on residual
            tasks, ``alpha`` (one gain or one per physical input, >= 0; default 0.3),
            ``baseline_params`` (``"default"`` or ``"tuned"``), and, batched only,
            ``reward`` (``"env"``, default, or ``"cost"``), ``reward_scale`` (> 0, default
            1) and ``divergence_penalty`` (``"none"``, default, ``"bound"`` or ``"hold"``).

        Returns
        -------
        FormationTaskConfig

        Raises
        ------
        ValueError
            For an unknown task name or a bad value (the env's own message).
        TypeError
            For a config that is not a mapping, or unknown keys (all of them named;
            ``scenario``, ``render_mode``, and ``alpha`` on a plain task, among them).
        """
        if name not in _TASKS:
            raise ValueError(f"unknown ftform task {name!r}; tasks: {', '.join(_TASKS)}")
        family, scenario, residual = _TASKS[name]
        if config is None:
            config = {}
        if not isinstance(config, Mapping):
            raise TypeError(f"the config of task {name} must be a dict, got {type(config).__name__}")
        config = dict(config)
        config_cls = _model(family).config_cls
        env_names = {f.name for f in dataclasses.fields(config_cls) if f.init} - set(_FIXED_OPTIONS)
        allowed = env_names | {"batched"} | (set(_RESIDUAL_OPTIONS) if residual else set())
        unknown = sorted(str(k) for k in config if k not in allowed)
        if unknown:
            fixed = [k for k in unknown if k in _FIXED_OPTIONS]
            residual_only = [k for k in _RESIDUAL_OPTIONS if k in unknown]
            notes = []
            if fixed:
                notes.append(f"{', '.join(fixed)} is fixed by the task")
            if residual_only:
                notes.append(f"{', '.join(residual_only)} applies to the residual tasks only")
            hints = []
            for k in unknown:
                close = difflib.get_close_matches(k, sorted(allowed), n=1)
                hints.append(k + (f" (did you mean {close[0]!r}?)" if close and k not in _FIXED_OPTIONS else ""))
            raise TypeError(f"unknown option(s) for ftform task {name}: {', '.join(hints)}"
                            + (f" ({'; '.join(notes)})" if notes else "")
                            + f"; valid options: {', '.join(sorted(allowed))}")
        alpha = None
        batched = config.pop("batched", True)
        if not isinstance(batched, bool):
            raise TypeError(f"batched must be true or false, got {batched!r}")
        learner: Dict[str, Any] = {"batched": batched}
        if residual:
            learner.update(_learner_options(config, batched))
            raw = config.pop("alpha", DEFAULT_ALPHA)
            if isinstance(raw, bool) or isinstance(raw, str):
                raise TypeError(f"alpha must be a number or a list of numbers, got {raw!r}")
        overrides = dict(config)
        if not residual and "message_dim" not in overrides:
            overrides["message_dim"] = 0  # the plain task's action is the physical input only
        options = make_env_kwargs(scenario, family, overrides)
        env_config = config_cls.from_options(**options)  # the env's own checks (values, unknown keys)
        if residual:
            try:
                vec = alpha_vector(raw, _model(family).input_dim(env_config))
            except TypeError:
                raise TypeError(f"alpha must be a number or a list of numbers, got {raw!r}") from None
            alpha = tuple(float(a) for a in vec)
        if learner.get("baseline_params") is not None:  # the preset exists for this env
            from .common import make_core
            from .residual import baseline_spec

            baseline_spec(make_core(options, 1, family), learner["baseline_params"], family)
        return cls(family=family, scenario=scenario, residual=residual, env_options=options, alpha=alpha,
                   max_cycles=int(env_config.max_cycles), **learner)


def _learner_options(config: Dict[str, Any], batched: bool) -> Dict[str, Any]:
    """Pop and check the residual task's own options (all but ``alpha``) from ``config``."""
    from .vec_adapter import check_reward_options

    out: Dict[str, Any] = {}
    params = config.pop("baseline_params", None)
    if params is not None and not isinstance(params, str):
        raise TypeError(f"baseline_params must be a preset name ('default', 'tuned'), got {params!r}")
    out["baseline_params"] = params
    out["reward"] = config.pop("reward", "env")
    out["divergence_penalty"] = config.pop("divergence_penalty", "none")
    check_reward_options(out["reward"], out["divergence_penalty"])
    scale = config.pop("reward_scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0 < scale < math.inf):
        raise ValueError(f"reward_scale must be a finite number > 0, got {scale!r}")
    out["reward_scale"] = float(scale)
    changed = [k for k, d in (("reward", "env"), ("reward_scale", 1.0), ("divergence_penalty", "none")) if out[k] != d]
    if changed and not batched:
        raise ValueError(f"{', '.join(changed)} need(s) the batched env (batched true): the one-team view's "
                         "rewards are the env's")
    return out


def make_parallel_env(settings: FormationTaskConfig):
    """The PettingZoo parallel env of a task (no TorchRL involved).

    Parameters
    ----------
    settings : FormationTaskConfig

    Returns
    -------
    pettingzoo.ParallelEnv
        ``wmr_formation_v0.parallel_env(**settings.env_options)`` (or the HMAS one), inside
        :class:`agents.wrappers.ResidualParallelEnv` with the family's fixed-time
        baseline and ``settings.alpha`` on residual tasks.
    """
    from ftform_env.model_registry import v0_module

    module = v0_module(settings.family)
    env = module.parallel_env(**copy.deepcopy(settings.env_options))
    if settings.residual:
        from .wrappers import ResidualParallelEnv

        baseline = None
        if settings.baseline_params is not None:
            from .residual import baseline_spec, build_baseline

            baseline = build_baseline(env, baseline_spec(env.core, settings.baseline_params, settings.family),
                                      settings.family)
        env = ResidualParallelEnv(env, baseline, alpha=list(settings.alpha))
    return env


class FormationTorchRLEnv(PettingZooWrapper):
    """TorchRL's ``PettingZooWrapper`` with one vectorised step for the formation envs.

    The specs, keys, reset and semantics are ``PettingZooWrapper``'s (one group, no
    masks, ``done_on_any``); ``_step`` fills each entry of the group with one stacked
    array instead of one tensor per agent and key, which the formation envs allow
    because every follower acts and every episode ends for all of them together.

    Parameters
    ----------
    env : pettingzoo.ParallelEnv
        A formation env (or its residual wrapper).
    **kwargs
        ``PettingZooWrapper``'s arguments; ``group_map`` is one group of all agents.
    """

    def _step(self, tensordict):
        if len(self.group_map) != 1 or self.use_mask:
            return super()._step(tensordict)
        (group, agents), = self.group_map.items()
        action = tensordict.get((group, "action")).detach().cpu().numpy()
        obs, rew, term, trunc, info = self._env.step({a: action[i] for i, a in enumerate(agents)})
        if len(obs) != len(agents):
            raise RuntimeError(f"the env returned observations for {sorted(obs)}, expected every agent of {agents}")
        dev, n = self.device, len(agents)
        t = torch.as_tensor(np.array([[bool(term[a])] for a in agents]), device=dev)
        tr = torch.as_tensor(np.array([[bool(trunc[a])] for a in agents]), device=dev)
        entries = {
            "observation": torch.as_tensor(np.stack([obs[a] for a in agents]), dtype=torch.float32, device=dev),
            "reward": torch.as_tensor(np.array([[rew[a]] for a in agents], dtype=np.float32), device=dev),
            "done": t | tr, "terminated": t, "truncated": tr,
        }
        info_keys = self._info_keys(group)
        if info_keys:
            entries["info"] = TensorDict(
                {k: torch.as_tensor(np.stack([np.asarray(info[a][k], dtype=np.float32) for a in agents]), device=dev)
                 for k in info_keys}, batch_size=[n], device=dev)
        any_t, any_tr = bool(t.any()), bool(tr.any())
        out = {group: TensorDict(entries, batch_size=[n], device=dev),
               "done": torch.tensor([any_t or any_tr], device=dev), "terminated": torch.tensor([any_t], device=dev),
               "truncated": torch.tensor([any_tr], device=dev)}
        if self.return_state:
            out["state"] = torch.as_tensor(np.asarray(self._env.state(), dtype=np.float32), device=dev)
        return TensorDict(out, batch_size=[], device=dev)

    def _info_keys(self, group: str) -> Tuple[str, ...]:
        # cached in __dict__: a missing attribute of a TorchRL wrapper goes through its
        # __getattr__ (forwarding to the env), which costs more than the rest of a step
        keys = self.__dict__.get("_ftform_info_keys")
        if keys is None:
            spec = self.observation_spec[group]
            keys = tuple(spec["info"].keys()) if "info" in spec.keys() else ()
            self.__dict__["_ftform_info_keys"] = keys
        return keys


class FormationTaskClass(TaskClass):
    """A formation task with its config (what ``FormationTask.X.get_task(config)`` returns).

    Parameters
    ----------
    name : str
        The :class:`FormationTask` member name.
    config : dict or None
        See :meth:`FormationTaskConfig.from_dict`; validated here, so a bad config fails
        when the task is made, not inside an experiment.

    Attributes
    ----------
    config : dict
        The config as given (BenchMARL compares and logs it).
    settings : FormationTaskConfig
        The validated config.
    """

    def __init__(self, name: str, config: Optional[Dict[str, Any]] = None):
        settings = FormationTaskConfig.from_dict(name, config)
        super().__init__(name=name, config=dict(config or {}))
        self.settings = settings

    # ------------------------------------------------------------------ env
    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: Optional[int],
                    device) -> Callable[[], EnvBase]:
        """A function building the TorchRL env of this task.

        Parameters
        ----------
        num_envs : int
            The number of teams of the batched env (``batched`` tasks); ignored otherwise:
            the env is one team, and BenchMARL batches it in a ``SerialEnv``.
        continuous_actions : bool
            Must be True (the actions are continuous).
        seed : int or None
            The seed of the env's first reset.
        device : str or torch.device
            The TorchRL device.

        Returns
        -------
        callable
            A function of no arguments returning a
            :class:`agents.torchrl_batched.FormationBatchedEnv` of ``num_envs`` teams
            (``batched`` tasks) or a :class:`FormationTorchRLEnv` of one team (a
            ``torchrl.envs.PettingZooWrapper``).
        """
        if not continuous_actions:
            raise ValueError(f"ftform task {self.name} has continuous actions only")
        settings = self.settings
        if settings.batched:
            from .torchrl_batched import FormationBatchedEnv

            learner = {} if not settings.residual else dict(
                baseline_params=settings.baseline_params, reward=settings.reward, reward_scale=settings.reward_scale,
                divergence_penalty=settings.divergence_penalty)
            return lambda: FormationBatchedEnv(settings.env_options, settings.family, settings.alpha, int(num_envs),
                                               seed=seed, device=device, group=GROUP, **learner)

        def make() -> EnvBase:
            env = make_parallel_env(settings)
            return FormationTorchRLEnv(env=env, return_state=True, group_map={GROUP: list(env.possible_agents)},
                                       categorical_actions=True, seed=seed, device=device, done_on_any=True)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self.settings.max_cycles

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        return env.group_map

    # ------------------------------------------------------------------ specs
    def _group_entries(self, env: EnvBase, keep: str) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != keep:
                    del spec[group][key]
        if "state" in spec.keys():
            del spec["state"]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_entries(env, "observation")

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return self._group_entries(env, "info")

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        spec = env.full_observation_spec_unbatched
        if "state" in spec.keys():
            return Composite({"state": spec["state"].clone()})
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class FormationTask(Task):
    """The formation tasks (an enum, as BenchMARL's ``VmasTask``).

    ``get_task(config)`` returns the :class:`FormationTaskClass`; without a config it
    has the defaults (the package ships no yaml files), and ``get_from_yaml(path)``
    reads a config from a yaml file.
    """

    WMR_IDEAL = None
    WMR_REALISTIC = None
    HMAS_IDEAL = None
    HMAS_REALISTIC = None
    WMR_IDEAL_RESIDUAL = None
    WMR_REALISTIC_RESIDUAL = None
    HMAS_IDEAL_RESIDUAL = None
    HMAS_REALISTIC_RESIDUAL = None

    @staticmethod
    def associated_class():
        return FormationTaskClass

    def get_task(self, config: Optional[Dict[str, Any]] = None) -> FormationTaskClass:
        """The task with ``config`` (None: the defaults)."""
        return FormationTaskClass(name=self.name, config={} if config is None else config)

    def get_from_yaml(self, path: Optional[str] = None) -> FormationTaskClass:
        """The task with the config of the yaml file ``path`` (None: the defaults)."""
        if path is None:
            return self.get_task({})
        from benchmarl.utils import _read_yaml_config

        return self.get_task(_read_yaml_config(path))


# --------------------------------------------------------------------------- baseline start
#: The initial action noise of the residual policy, as ``ftform train`` (log-std −2).
BASELINE_START_SCALE = math.exp(initial_log_std("residual"))


def _inverse_scale(mapping, scale: float) -> float:
    """The pre-activation c with ``mapping(c) = scale`` (the mapping is increasing)."""
    import torch

    lo, hi = -50.0, 50.0
    f = lambda c: float(mapping(torch.tensor([c], dtype=torch.float64))[0])  # noqa: E731
    if not f(lo) < scale < f(hi):
        raise ValueError(f"the policy's scale mapping cannot give the scale {scale}")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < scale else (lo, mid)
    return 0.5 * (lo + hi)


def start_at_baseline(policy, scale: float = BASELINE_START_SCALE) -> int:
    """Make a BenchMARL Gaussian policy output the zero action with noise ``scale``.

    The last linear layer of each group's actor gets zero weights, a zero bias on
    the location half and, on the scale half, the bias that the policy's
    ``NormalParamExtractor`` maps to ``scale``.  On a residual task the policy then
    starts at the fixed-time baseline (deterministic action 0, a_res = 0), with
    exploration noise ``scale`` before the tanh, as ``ftform train`` starts.

    Parameters
    ----------
    policy : tensordict.nn.TensorDictModuleBase
        The experiment's policy (``experiment.policy``) or one group's actor; its
        parameters are changed in place, so the losses, which share them, see it.
    scale : float
        The initial scale (> 0).

    Returns
    -------
    int
        The number of actors changed.

    Raises
    ------
    ValueError
        If an actor does not end in a linear layer of 2·A outputs (a model other
        than BenchMARL's ``MlpConfig``) or its scale mapping cannot give ``scale``.
    """
    import torch
    from tensordict.nn import NormalParamExtractor
    from torchrl.modules import ProbabilisticActor

    _check_scale(scale)
    actors = [m for m in policy.modules() if isinstance(m, ProbabilisticActor)]
    for actor in actors:
        extractors = [m for m in actor.modules() if isinstance(m, NormalParamExtractor)]
        params = list(actor.parameters())
        if len(extractors) != 1 or len(params) < 2:
            raise ValueError("start_at_baseline needs a Gaussian actor of BenchMARL (continuous actions)")
        weight, bias = params[-2], params[-1]
        n_out = bias.shape[-1]
        if n_out % 2 or weight.shape[-2] != n_out or weight.shape[:-2] != bias.shape[:-1]:
            raise ValueError(f"the actor does not end in a linear layer of loc and scale outputs "
                             f"(last parameters {tuple(weight.shape)}, {tuple(bias.shape)}); use MlpConfig")
        c = _inverse_scale(extractors[0].scale_mapping, float(scale))
        with torch.no_grad():
            weight.zero_()
            bias[..., : n_out // 2] = 0.0
            bias[..., n_out // 2:] = c
    return len(actors)


class BaselineStart(Callback):
    """A BenchMARL callback: :func:`start_at_baseline` on the experiment's policy at setup.

    Parameters
    ----------
    scale : float
        The initial scale (default :data:`BASELINE_START_SCALE`, e^−2 ≈ 0.135).

    Examples
    --------
    ``Experiment(task=..., ..., callbacks=[BaselineStart()])``
    """

    def __init__(self, scale: float = BASELINE_START_SCALE):
        super().__init__()
        _check_scale(scale)
        self.scale = float(scale)

    def on_setup(self):
        start_at_baseline(self.experiment.policy, self.scale)


def _check_scale(scale) -> None:
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0 < scale < math.inf):
        raise ValueError(f"scale must be a finite number > 0, got {scale!r}")


# --------------------------------------------------------------------------- experiments
def run_experiment(task: FormationTaskClass, algorithm: str = "mappo", seed: int = 0,
                   experiment_overrides: Optional[Mapping[str, Any]] = None, run: bool = True,
                   baseline_start: Optional[bool] = None, callbacks: Sequence[Any] = (), algorithm_config: Any = None,
                   model_config: Any = None):
    """Build (and run) a BenchMARL experiment of MAPPO or IPPO on ``task``.

    Parameters
    ----------
    task : FormationTaskClass
    algorithm : {"mappo", "ippo"}
    seed : int
    experiment_overrides : mapping, optional
        Fields of ``benchmarl.experiment.ExperimentConfig`` over its yaml defaults
        (``max_n_frames``, ``on_policy_collected_frames_per_batch``, ``loggers`` …);
        unknown fields raise ``TypeError`` naming them.  The defaults here differ from
        BenchMARL's in ``loggers`` (``["csv"]``: no wandb) and ``render`` (False).
    run : bool
        Whether to run it (False: only build it).
    baseline_start : bool, optional
        Whether the policy starts at the zero action (:class:`BaselineStart`); None
        (default): on the residual tasks only, where the zero action is the baseline.
    callbacks : sequence of benchmarl.experiment.callback.Callback
        More callbacks of the experiment.
    algorithm_config : MappoConfig or IppoConfig, optional
        The algorithm's config (default: ``algorithm``'s yaml defaults); it must be
        ``algorithm``'s class.
    model_config : benchmarl.models.ModelConfig, optional
        The actor's and the critic's model (default: ``MlpConfig``'s yaml defaults).

    Returns
    -------
    benchmarl.experiment.Experiment
    """
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    algos = {"mappo": MappoConfig, "ippo": IppoConfig}
    if algorithm not in algos:
        raise ValueError(f"algorithm must be one of {sorted(algos)}, got {algorithm!r}")
    config = ExperimentConfig.get_from_yaml()
    config.loggers = ["csv"]
    config.render = False
    overrides = dict(experiment_overrides or {})
    names = {f.name for f in dataclasses.fields(ExperimentConfig)}
    unknown = sorted(k for k in overrides if k not in names)
    if unknown:
        raise TypeError(f"unknown ExperimentConfig field(s): {', '.join(unknown)}")
    for k, v in overrides.items():
        setattr(config, k, v)
    if baseline_start is None:
        baseline_start = task.settings.residual
    if algorithm_config is None:
        algorithm_config = algos[algorithm].get_from_yaml()
    elif not isinstance(algorithm_config, algos[algorithm]):
        raise TypeError(f"algorithm_config must be a {algos[algorithm].__name__} for {algorithm!r}, "
                        f"got {type(algorithm_config).__name__}")
    if model_config is None:
        model_config = MlpConfig.get_from_yaml()
    experiment = Experiment(task=task, algorithm_config=algorithm_config,
                            model_config=model_config, critic_model_config=copy.deepcopy(model_config),
                            seed=int(seed), config=config, callbacks=([BaselineStart()] if baseline_start else []) + list(callbacks))
    if run:
        experiment.run()
    return experiment


def _key_value(text: str) -> Tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m agents.benchmarl_task``: MAPPO or IPPO on one formation task.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on a usage error.
    """
    p = argparse.ArgumentParser(prog="python -m agents.benchmarl_task",
                                description="Train MAPPO or IPPO (BenchMARL) on an ftform task.")
    p.add_argument("--algorithm", choices=["mappo", "ippo"], default="mappo")
    p.add_argument("--task", default="wmr_ideal_residual", type=str.upper,
                   help=f"one of {', '.join(t.lower() for t in _TASKS)} (default wmr_ideal_residual)")
    p.add_argument("--seed", type=seed_int, default=0, help="the experiment's seed (integer >= 0, default 0)")
    p.add_argument("--option", action="append", type=_key_value, default=[], metavar="KEY=VALUE",
                   help="a task option (env option or alpha), VALUE as JSON (a string where it is not JSON); repeatable")
    p.add_argument("--set", action="append", type=_key_value, default=[], metavar="KEY=VALUE", dest="exp",
                   help="an ExperimentConfig field, VALUE as JSON (e.g. max_n_frames=600000); repeatable")
    p.add_argument("--out", default=None, help="the experiment's folder (ExperimentConfig.save_folder)")
    p.add_argument("--start", choices=["auto", "baseline", "random"], default="auto",
                   help="the initial policy: 'baseline' (zero action, noise e^-2), 'random' (BenchMARL's "
                        "initialisation); 'auto' (default): baseline on the residual tasks, random on the plain ones")
    args = p.parse_args(argv)
    if args.task not in _TASKS:
        p.error(f"unknown task {args.task.lower()!r}; tasks: {', '.join(t.lower() for t in _TASKS)}")
    exp = dict(args.exp)
    if args.out is not None:
        import os

        os.makedirs(args.out, exist_ok=True)
        exp["save_folder"] = os.path.abspath(args.out)
    try:
        task = FormationTask[args.task].get_task(dict(args.option))
        start = None if args.start == "auto" else args.start == "baseline"
        experiment = run_experiment(task, args.algorithm, args.seed, exp, run=False, baseline_start=start)
    except (TypeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    experiment.run()
    print(f"{args.algorithm} on {args.task.lower()}: {experiment.total_frames} frames, "
          f"{experiment.n_iters_performed} iterations, mean return {_fmt(experiment.mean_return)}; "
          f"folder {experiment.folder_name}")
    return 0


def _fmt(x) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    return f"{x:.4g}" if math.isfinite(x) else str(x)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
