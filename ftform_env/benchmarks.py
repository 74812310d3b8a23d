"""ftform-bench: frozen, versioned task suites with normalised scores.

A suite is data: :func:`suite` returns a :class:`Suite` of frozen :class:`Task` records,
each with the env id, the exact env options, the evaluation seeds, the horizon, the names
of the two reference policies that anchor its score, and the anchors' measured costs.
Scoring a policy (``ftform benchmark``, :mod:`agents.benchmark`) runs one batch core per
task on the task's seeds and reads everything else from here.

Normalised score of a task (one evaluation episode or the task mean)::

    score = 100 · (J_zero − J) / (J_zero − J_reference)

J is the project's comparison cost (``agents.metrics.comparison_cost``), J_zero the mean
J of the zero-input policy on the task's seeds (score 0: the uncontrolled team) and
J_reference the mean J of the task's reference policy (score 100; above 100 beats it).
Every task names its reference policy (``reference_policy``, a name of
``baselines.registry``) and says why it is the one (``reference_note``): the tuned
fixed-time baseline where a tuned preset exists for the task's scenario, the strongest
scripted fixed-time law measured otherwise.

Versions.  ``"v0"`` is the first suite (linear score above); ``"v1"`` has tasks that need
more than the paper's law (the paper's QBot experiment against a stronger law, pinned
leader access over lossy links, leader delays, saturation, actuator lag, a switching
graph, a large team, obstacles, the HMAS under pinned access) and the log-ratio score::

    score = 100 · ln(J_zero / J) / ln(J_zero / J_reference)

(:func:`log_ratio_score`), with its reference chosen per task among the shipped scripted
laws inside the QBot 2e limits (default sets, scenario presets and the presets tuned on
the task) and a measured ceiling per task (:class:`Ceiling`).
``"v0-smoke"`` and ``"v1-smoke"`` are the same tasks with 2 seeds and a 3 s horizon, for
tests and quick checks only (their scores are not comparable with the full suites').  A suite is frozen: a change that moves a committed reference score (the
tasks, the seeds, the env, the baselines, the cost) needs a new suite version, and the
env ids (``-v0``) name the env version the suite runs.  Unknown versions raise
:class:`UnknownSuiteError`.

This module imports no torch, SB3 or matplotlib and nothing from ``baselines`` or
``agents``.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "Anchors",
    "Task",
    "Suite",
    "NotApplicable",
    "UnknownSuiteError",
    "UnknownTaskError",
    "SUITE_VERSIONS",
    "Ceiling",
    "SCORE_SCALES",
    "suite",
    "normalized_score",
    "log_ratio_score",
    "score_with",
]

#: The env families and the id each one's tasks are built from.
FAMILY_ENV_IDS = {"wmr": "ftform/WMRFormation-v0", "hmas": "ftform/HMASFormation-v0"}
_TASK_ID = re.compile(r"^[a-z0-9][a-z0-9-]*$")


class UnknownSuiteError(LookupError):
    """A suite version that does not exist."""


class UnknownTaskError(LookupError):
    """A task id that the suite does not hold."""


class NotApplicable(Exception):
    """Raised by a policy factory for a task it cannot drive (a baseline without a tuned
    preset for the env, a checkpoint trained for other sizes).  The benchmark records the
    task as not scored, with this message as the reason, and says so in the aggregate."""


def _freeze(v: Any) -> Any:
    """A read-only deep copy: dicts become mapping proxies, lists tuples."""
    if isinstance(v, Mapping):
        return MappingProxyType({str(k): _freeze(x) for k, x in v.items()})
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    """Plain dicts and lists again (what the env configs and JSON take)."""
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return copy.deepcopy(v)


#: Relative tolerance of a scripted closed loop's mean J across CPU models.  numba compiles
#: the kernels for the host CPU, so the last bits of an episode differ between CPU models
#: (measured: a few ulps of J between the host target and ``NUMBA_CPU_NAME=generic``;
#: docs/reliability.md).  Anchors re-measured on another CPU agree with the suite's within it.
ANCHOR_RTOL = 1e-9


def normalized_score(cost, cost_zero: float, cost_reference: float):
    """``100 · (cost_zero − cost) / (cost_zero − cost_reference)`` (a float or an array).

    Raises
    ------
    ValueError
        If the anchors are not finite or ``cost_zero <= cost_reference`` (the zero-input
        policy must be the worse one), or a cost is not finite.
    """
    z, r = float(cost_zero), float(cost_reference)
    if not (math.isfinite(z) and math.isfinite(r)) or z <= r:
        raise ValueError(f"score anchors must be finite with cost_zero > cost_reference, got {z!r} and {r!r}")
    c = np.asarray(cost, dtype=np.float64)
    if not np.all(np.isfinite(c)):
        raise ValueError("costs must be finite to be scored")
    s = 100.0 * ((z - c) / (z - r))  # the ratio first: exactly 0 and 100 at the anchors
    return float(s) if s.ndim == 0 else s


def _check_anchor_pair(z: float, r: float, positive: bool = False) -> None:
    if not (math.isfinite(z) and math.isfinite(r)) or z <= r or (positive and r <= 0.0):
        raise ValueError(f"score anchors must be finite with cost_zero > cost_reference{' > 0' if positive else ''}, "
                         f"got {z!r} and {r!r}")


def log_ratio_score(cost, cost_zero: float, cost_reference: float):
    """``100 · ln(cost_zero / cost) / ln(cost_zero / cost_reference)`` (a float or an array).

    0 at ``cost_zero`` and 100 at ``cost_reference`` exactly: every logarithm is
    ``math.log`` of a quotient formed the same way, so a cost equal to an anchor gives
    the anchor's logarithm bit for bit (ln 1 = 0, and x / x = 1).  Each halving of J
    is worth the same number of points, wherever it happens.

    Raises
    ------
    ValueError
        If the anchors are not finite and positive with ``cost_zero > cost_reference``,
        or a cost is not finite and positive.
    """
    z, r = float(cost_zero), float(cost_reference)
    _check_anchor_pair(z, r, positive=True)
    c = np.asarray(cost, dtype=np.float64)
    if not np.all(np.isfinite(c)) or np.any(c <= 0.0):
        raise ValueError("costs must be finite and positive to be scored on the log-ratio scale")
    den = math.log(z / r)
    s = np.array([100.0 * (math.log(z / x) / den) for x in c.ravel()], dtype=np.float64).reshape(c.shape)
    return float(s) if s.ndim == 0 else s


#: The score scales a suite may use: name -> ``f(cost, cost_zero, cost_reference)``.
SCORE_SCALES = MappingProxyType({"linear": normalized_score, "log-ratio": log_ratio_score})


def score_with(scale: str, cost, cost_zero: float, cost_reference: float):
    """The score of ``cost`` on the scale ``scale`` (``"linear"``: :func:`normalized_score`,
    ``"log-ratio"``: :func:`log_ratio_score`)."""
    if scale not in SCORE_SCALES:
        raise ValueError(f"score scale must be one of {sorted(SCORE_SCALES)}, got {scale!r}")
    return SCORE_SCALES[scale](cost, cost_zero, cost_reference)


@dataclass(frozen=True)
class Anchors:
    """The measured costs of a task's two reference policies (mean J over its seeds).

    Parameters
    ----------
    cost_zero : float
        Mean J of the zero-input policy: score 0.
    cost_reference : float
        Mean J of the reference policy: score 100.
    """

    cost_zero: float
    cost_reference: float

    def __post_init__(self):
        for name in ("cost_zero", "cost_reference"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"Anchors.{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.cost_zero <= self.cost_reference:
            raise ValueError(f"Anchors: cost_zero = {self.cost_zero!r} must exceed cost_reference = {self.cost_reference!r}")

    def score(self, cost, scale: str = "linear"):
        """The score of ``cost`` (float or array) on ``scale`` (:func:`score_with`)."""
        return score_with(scale, cost, self.cost_zero, self.cost_reference)


@dataclass(frozen=True)
class Ceiling:
    """What is reachable on a task, as far as measured: the lowest mean J found.

    Parameters
    ----------
    cost : float
        Its mean J on the task's seeds.
    policy : str
        What reached it (a registered name, or a description).
    assumes : str
        What it assumes beyond what the task gives a policy (the robot's limits ignored,
        full information, ...).
    """

    cost: float
    policy: str
    assumes: str

    def __post_init__(self):
        v = self.cost
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or float(v) <= 0:
            raise ValueError(f"Ceiling.cost must be a finite positive number, got {v!r}")
        object.__setattr__(self, "cost", float(v))
        for name in ("policy", "assumes"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"Ceiling.{name} must be a non-empty string")


@dataclass(frozen=True)
class Task:
    """One benchmark task.

    Parameters
    ----------
    id : str
        Lower-case id, unique in its suite (``[a-z0-9-]``).
    family : str
        ``"wmr"`` or ``"hmas"``.
    env_id : str
        The registered id the env options apply to (``ftform/WMRFormation-v0`` …).
    env_kwargs : mapping
        The exact env options (read-only; :meth:`env_options` gives a plain copy).
        ``max_cycles`` equals ``horizon``.
    seeds : tuple of int
        Evaluation seeds: episode s is ``reset(seed=s)`` of the env.
    horizon : int
        Control steps per episode.
    zero_policy, reference_policy : str
        Names (``baselines.registry``) of the policies that score 0 and 100.
    reference_note : str
        Why ``reference_policy`` is the 100-point reference on this task.
    anchors : Anchors
        Their measured mean costs on ``seeds``.
    description : str
        One line for tables.
    score_scale : str
        ``"linear"`` (v0) or ``"log-ratio"`` (:data:`SCORE_SCALES`).
    ceiling : Ceiling, optional
        The measured ceiling on ``seeds`` (None: not measured).
    selection_seeds : tuple of int
        Seeds the reference was chosen on (disjoint from ``seeds``; empty: none recorded).
    """

    id: str
    family: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    seeds: Tuple[int, ...]
    horizon: int
    zero_policy: str
    reference_policy: str
    reference_note: str
    anchors: Anchors
    description: str = ""
    score_scale: str = "linear"
    ceiling: Optional[Ceiling] = None
    selection_seeds: Tuple[int, ...] = ()

    def __post_init__(self):
        if not isinstance(self.id, str) or not _TASK_ID.match(self.id):
            raise ValueError(f"Task.id must match {_TASK_ID.pattern}, got {self.id!r}")
        if self.family not in FAMILY_ENV_IDS:
            raise ValueError(f"Task {self.id}: family must be one of {sorted(FAMILY_ENV_IDS)}, got {self.family!r}")
        if self.env_id != FAMILY_ENV_IDS[self.family]:
            raise ValueError(f"Task {self.id}: env_id must be {FAMILY_ENV_IDS[self.family]!r} for family "
                             f"{self.family!r}, got {self.env_id!r}")
        if not isinstance(self.env_kwargs, Mapping):
            raise TypeError(f"Task {self.id}: env_kwargs must be a mapping, got {type(self.env_kwargs).__name__}")
        object.__setattr__(self, "env_kwargs", _freeze(self.env_kwargs))
        seeds = tuple(self.seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in seeds):
            raise ValueError(f"Task {self.id}: seeds must be a non-empty sequence of integers >= 0, got {self.seeds!r}")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"Task {self.id}: seeds must be distinct")
        object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"Task {self.id}: horizon must be an integer >= 1, got {self.horizon!r}")
        if self.env_kwargs.get("max_cycles") != self.horizon:
            raise ValueError(f"Task {self.id}: env_kwargs['max_cycles'] = {self.env_kwargs.get('max_cycles')!r} must "
                             f"equal horizon = {self.horizon}")
        for name in ("zero_policy", "reference_policy", "reference_note"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"Task {self.id}: {name} must be a non-empty string")
        if not isinstance(self.anchors, Anchors):
            raise TypeError(f"Task {self.id}: anchors must be an Anchors, got {type(self.anchors).__name__}")
        if self.score_scale not in SCORE_SCALES:
            raise ValueError(f"Task {self.id}: score_scale must be one of {sorted(SCORE_SCALES)}, got {self.score_scale!r}")
        if self.score_scale == "log-ratio" and self.anchors.cost_reference <= 0:
            raise ValueError(f"Task {self.id}: the log-ratio scale needs cost_reference > 0")
        if self.ceiling is not None and not isinstance(self.ceiling, Ceiling):
            raise TypeError(f"Task {self.id}: ceiling must be a Ceiling or None, got {type(self.ceiling).__name__}")
        sel = tuple(int(x) for x in self.selection_seeds)
        if set(sel) & set(self.seeds):
            raise ValueError(f"Task {self.id}: selection_seeds must be disjoint from the evaluation seeds")
        object.__setattr__(self, "selection_seeds", sel)
        from .model_registry import get_model  # the options are validated by the model's own config

        cfg_cls = get_model(self.family).config_cls
        try:
            cfg_cls.from_options(**self.env_options())
        except (TypeError, ValueError, KeyError) as e:
            raise ValueError(f"Task {self.id}: env_kwargs refused by {cfg_cls.__name__}: {e}") from None

    def env_options(self) -> dict:
        """The env options as a new plain dict (safe to change; JSON-ready)."""
        return _thaw(self.env_kwargs)

    def score(self, cost):
        """Score of ``cost`` (float or array) on this task's scale."""
        return self.anchors.score(cost, self.score_scale)

    def with_seeds(self, seeds: Sequence[int], anchors: Anchors) -> "Task":
        """This task on other evaluation ``seeds`` with the ``anchors`` measured there (the
        ceiling, measured on the suite's seeds, is dropped)."""
        return dataclasses.replace(self, seeds=tuple(seeds), anchors=anchors, ceiling=None)

    def describe(self) -> dict:
        """A JSON-ready record of the task."""
        return {"id": self.id, "family": self.family, "env_id": self.env_id, "env_kwargs": self.env_options(),
                "seeds": list(self.seeds), "horizon": self.horizon, "dt": float(self.env_kwargs.get("dt", 0.01)),
                "zero_policy": self.zero_policy, "reference_policy": self.reference_policy,
                "reference_note": self.reference_note, "anchors": dataclasses.asdict(self.anchors),
                "description": self.description, "score_scale": self.score_scale,
                **({"selection_seeds": list(self.selection_seeds)} if self.selection_seeds else {}),
                **({"ceiling": {**dataclasses.asdict(self.ceiling), "score": float(self.score(self.ceiling.cost))}}
                   if self.ceiling is not None else {})}


@dataclass(frozen=True)
class Suite:
    """A versioned, ordered set of tasks.

    Parameters
    ----------
    version : str
        The suite version (``"v0"`` …).
    tasks : tuple of Task
        In table order; ids unique.
    aggregate : str
        ``"episodes"`` (v0): IQM and mean over the (episodes × tasks) matrix of per-episode
        scores; ``"tasks"`` (v1): the mean (and IQM) of the task scores, each the score of
        the task's mean J, so the anchor policies aggregate to exactly 0 and 100.
    """

    version: str
    tasks: Tuple[Task, ...]
    aggregate: str = "episodes"

    def __post_init__(self):
        tasks = tuple(self.tasks)
        if not tasks or not all(isinstance(t, Task) for t in tasks):
            raise ValueError("Suite.tasks must be a non-empty sequence of Task")
        ids = [t.id for t in tasks]
        if len(set(ids)) != len(ids):
            raise ValueError(f"Suite {self.version}: task ids must be unique, got {ids}")
        if len({t.score_scale for t in tasks}) != 1:
            raise ValueError(f"Suite {self.version}: every task must use the same score scale")
        if self.aggregate not in ("episodes", "tasks"):
            raise ValueError(f"Suite {self.version}: aggregate must be 'episodes' or 'tasks', got {self.aggregate!r}")
        object.__setattr__(self, "tasks", tasks)

    @property
    def score_scale(self) -> str:
        """The tasks' score scale (one per suite)."""
        return self.tasks[0].score_scale

    @property
    def ids(self) -> Tuple[str, ...]:
        return tuple(t.id for t in self.tasks)

    def task(self, task_id: str) -> Task:
        """The task ``task_id`` (:class:`UnknownTaskError` naming the suite's ids)."""
        for t in self.tasks:
            if t.id == task_id:
                return t
        raise UnknownTaskError(f"suite {self.version} has no task {task_id!r}; its tasks: {', '.join(self.ids)}")

    def select(self, task_ids: Optional[Sequence[str]] = None) -> Tuple[Task, ...]:
        """The tasks ``task_ids`` in suite order (all for None)."""
        if task_ids is None:
            return self.tasks
        wanted = [self.task(i).id for i in task_ids]
        return tuple(t for t in self.tasks if t.id in wanted)


# --------------------------------------------------------------------------- v0
#: The WMR options of the paper's experiment (§5), as agents.common.DEFAULT_ENV.
_PAPER = dict(topology="paper", formation="triangle", reference="circle", disturbance="multisine", message_dim=2)
_HORIZON = 2000  # 20 s at dt = 0.01 s, the horizon the tuned presets were tuned on
_SEEDS = tuple(range(4_000_000, 4_000_050))  # disjoint from training, evaluation (5e5), held-out (1e6) and 3e6 seeds
_SMOKE_HORIZON = 300
_SMOKE_SEEDS = _SEEDS[:2]

_TUNED = ("the tuned fixed-time baseline: FixedTimeWMRPolicy(env, params='tuned'), the preset tuned for this very "
          "env (baselines/presets/{scenario}.json)")
_TUNED_ELSEWHERE = ("no preset is tuned for this team; FixedTimeWMRPolicy(env, params='tuned:ideal'), the ideal-scenario "
                    "preset tuned on the paper's 3-robot team, applied unchanged: the strongest scripted fixed-time law "
                    "measured here (mean J on 8 selection seeds 600000 … 600007: default {default}, tuned:ideal {tuned}, "
                    "tuned:qbot_realistic {qbot}, alternate {alt})")
_HMAS_REF = ("no tuned preset exists for the HMAS env; FixedTimeHMASPolicy(env) with HMASParams.default, the strongest "
             "scripted fixed-time law measured here (mean J on 8 selection seeds 600000 … 600007: default 2.187, "
             "baselines.studies.study_params(3) 2.193)")


def _task_specs():
    """(id, family, description, env options without max_cycles, reference policy, note) of v0."""
    return (
        ("wmr3-paper-ideal", "wmr", "the paper's experiment: 3 WMRs, paper graph, ideal conditions",
         dict(_PAPER), "fixed_time:tuned", _TUNED.format(scenario="ideal")),
        ("wmr3-paper-qbot", "wmr", "the paper's experiment under scenario='qbot_realistic'",
         dict(_PAPER, scenario="qbot_realistic"), "fixed_time:tuned", _TUNED.format(scenario="qbot_realistic")),
        ("wmr12-random-lossy", "wmr", "12 WMRs, sparse random digraph, 1-3 step delay and 5 % loss on every link",
         dict(_PAPER, topology="random", n_followers=12, graph_seed=3, formation="polygon", formation_scale=0.6,
              links=dict(delay=1, max_delay=3, loss=0.05)),
         "fixed_time:tuned:ideal", _TUNED_ELSEWHERE.format(default=0.969, tuned=0.701, qbot=0.731, alt=0.863)),
        ("wmr6-switching", "wmr", "6 WMRs, graph switching among ring, chain and a random digraph every 1-4 s",
         dict(_PAPER, topology="ring", n_followers=6, formation="polygon",
              switching=dict(topologies=["ring", "chain", "random"], dwell_range=[1.0, 4.0])),
         "fixed_time:tuned:ideal", _TUNED_ELSEWHERE.format(default=0.949, tuned=0.688, qbot=0.747, alt=0.839)),
        ("hmas5-ring-m3", "hmas", "HMAS, order m = 3 in the plane, 5 followers on a directed ring, one pinned",
         dict(topology="ring", n_followers=5, order=3, dim=2, message_dim=9), "fixed_time", _HMAS_REF),
    )


#: Measured anchors (cost_zero, cost_reference) per suite version and task; reproduced
#: by scripts/benchmark_references.sh and, for v0-smoke, by tests/ftform_env/test_benchmark_suite.py.
_ANCHORS = {
    "v0": {
        "wmr3-paper-ideal": (21.459992240918144, 0.6285034455870141),
        "wmr3-paper-qbot": (26.454179181809558, 0.9363706501471879),
        "wmr12-random-lossy": (20.328913843264445, 0.6914531516030674),
        "wmr6-switching": (21.787453353797865, 0.6372475022264134),
        "hmas5-ring-m3": (717.2268718957583, 2.548818132093505),
    },
    "v0-smoke": {
        "wmr3-paper-ideal": (0.9623669820351728, 0.6957640726964722),
        "wmr3-paper-qbot": (1.036657856518914, 0.8753982448294647),
        "wmr12-random-lossy": (0.8854937510585494, 0.495736761479946),
        "wmr6-switching": (0.7307422044851015, 0.40928952911943534),
        "hmas5-ring-m3": (3.134619659834816, 2.06950021054069),
    },
}

# --------------------------------------------------------------------------- v1
_V1_SEEDS = tuple(range(5_000_000, 5_000_032))  # disjoint from v0's and from every other seed range of the project
_V1_SELECTION_SEEDS = tuple(range(5_100_000, 5_100_008))  # the reference is chosen here, not on the scoring seeds
_V1_HORIZON = 2000
_V1_SMOKE_HORIZON = 800  # 8 s: at 3 s the zero input is not yet worse than the reference on every task
_RELAY = 9  # FixedTimeWMRPolicy.RELAY_MESSAGE_DIM = HMAS relay (m + 1)·dim + 1 for m = 3, dim = 2
_QBOT = dict(_PAPER, scenario="qbot_realistic")

#: The laws a v1 reference is chosen from (each inside the QBot 2e limits from the box corners to qualify).
V1_REFERENCE_CANDIDATES = ("fixed_time", "fixed_time:tuned:ideal", "fixed_time:tuned:qbot_realistic", "linear",
                           "linear:tuned:ideal", "linear:tuned:qbot_realistic", "tracking", "tracking:tuned:ideal",
                           "tracking:tuned:qbot_realistic")


def _v1_task_specs():
    """(id, family, description, env options without max_cycles) of v1: each task needs
    something the paper's law does not give for free."""
    return (
        ("wmr3-paper-qbot", "wmr", "the paper's own experiment: its team, graph, formation and reference under "
         "qbot_realistic; the reference is the strongest shipped law inside the QBot limits, not the paper's",
         dict(_QBOT)),
        ("wmr12-pinned-lossy", "wmr", "12 WMRs, sparse random digraph, leader_access='pinned' (one of 12 hears the leader), "
         "1-3 step delay and 5 % loss on every link: the leader reaches most followers only over the graph",
         dict(_PAPER, topology="random", n_followers=12, graph_seed=3, formation="polygon", formation_scale=0.6,
              links=dict(delay=1, max_delay=3, loss=0.05), leader_access="pinned", message_dim=_RELAY)),
        ("wmr3-leader-delay", "wmr", "the paper team under qbot_realistic with the leader broadcast delayed 100-300 ms "
         "(10-30 steps) and 2 % loss: the law must predict the leader",
         dict(_QBOT, leader_link=dict(delay=10, max_delay=30, loss=0.02))),
        ("wmr3-saturated", "wmr", "the paper team under qbot_realistic with the accelerations saturated at a quarter "
         "of the QBot limits (1 rad/s², 0.5 m/s²): the law must respect its actuators",
         dict(_QBOT, actuators=dict(saturation=[1.0, 0.5]))),
        ("wmr3-lag-mismatch", "wmr", "the paper team under qbot_realistic with a 0.3 s actuator lag and ±20 % gain "
         "error: the law's model is wrong",
         dict(_QBOT, actuators=dict(lag=0.3), mismatch=dict(gain_error=0.2))),
        ("wmr6-switching-pinned", "wmr", "6 WMRs, graph switching among ring, chain and a random digraph every 1-4 s, "
         "leader_access='pinned': who hears the leader changes with the graph",
         dict(_PAPER, topology="ring", n_followers=6, formation="polygon", leader_access="pinned", message_dim=_RELAY,
              switching=dict(topologies=["ring", "chain", "random"], dwell_range=[1.0, 4.0]))),
        ("wmr24-pinned", "wmr", "24 WMRs, sparse random digraph, leader_access='pinned', 1-2 step delay and 2 % loss "
         "on every link: a large team over a deep graph",
         dict(_PAPER, topology="random", n_followers=24, graph_seed=5, formation="polygon", formation_scale=1.0,
              links=dict(delay=1, max_delay=2, loss=0.02), leader_access="pinned", message_dim=_RELAY)),
        ("wmr3-obstacles", "wmr", "the paper team with small bodies (radius 0.05 m) in a wide formation (scale 1.0) and "
         "2 obstacles (radius 0.05-0.1 m) drawn per seed across the slot paths 6-10 s along the leader's circle: a law "
         "that tracks its slot drives through them; J includes the safety term (1 per second of contact)",
         dict(_PAPER, robot_radius=0.05, formation_scale=1.0, collision=dict(rule="penalty", weight=1.0),
              obstacles=dict(count=2, radius=[0.05, 0.1], along=[6.0, 10.0], lateral=0.05, on="slots"))),
        ("hmas5-ring-m3-pinned", "hmas", "HMAS, order m = 3 in the plane, 5 followers on a directed ring, one pinned, "
         "leader_access='pinned', 1-3 step delay and 5 % loss: the leader's state travels the ring",
         dict(topology="ring", n_followers=5, order=3, dim=2, message_dim=_RELAY, leader_access="pinned",
              links=dict(delay=1, max_delay=3, loss=0.05))),
    )


#: What each v1 task's ceiling may assume beyond the task: env options that remove the
#: task's information or model deficit (None: the key is removed, back to the base
#: scenario's value), and the assumption in words.  The ceiling is the lowest mean J of the
#: shipped laws, on the task itself (the robot's limits ignored) and on this relaxation.
V1_RELAXATIONS = MappingProxyType({
    "wmr12-pinned-lossy": (dict(leader_access="broadcast", leader_link=dict(delay=0, loss=0.0)),
                           "full information: every follower holds the leader's state, undelayed and lossless"),
    "wmr3-leader-delay": (dict(leader_link=None), "the leader's motion over the extra 100-300 ms is known (a perfect "
                                                  "predictor): the leader link as in qbot_realistic"),
    "wmr3-saturated": (dict(actuators=None), "actuators that do not saturate: the qbot_realistic plant's accelerations"),
    "wmr3-obstacles": (dict(obstacles=None), "no obstacles: the cost of tracking the slots of the same wide formation"),
    "wmr3-lag-mismatch": (dict(actuators=None, mismatch=None), "the true model: a law that cancels the 0.3 s lag and the "
                                                               "gain error reaches the qbot_realistic plant's cost"),
    "wmr6-switching-pinned": (dict(leader_access="broadcast"), "full information: every follower holds the leader's "
                                                               "state, whatever the graph"),
    "wmr24-pinned": (dict(leader_access="broadcast", leader_link=dict(delay=0, loss=0.0)),
                     "full information: every follower holds the leader's state, undelayed and lossless"),
    "hmas5-ring-m3-pinned": (dict(links=None), "lossless, undelayed links: the relayed leader state arrives at once"),
})


def relaxed_options(task_id: str, options: Mapping[str, Any]) -> Optional[dict]:
    """The env options of ``task_id``'s ceiling relaxation (:data:`V1_RELAXATIONS`), or None."""
    if task_id not in V1_RELAXATIONS:
        return None
    out = dict(_thaw(options))
    for k, v in V1_RELAXATIONS[task_id][0].items():
        if v is None:
            out.pop(k, None)
        else:
            out[k] = _thaw(v)
    return out


#: v1's reference per task: (registered policy, why it is the one); from
#: ``agents.benchmark.select_references("v1")`` (docs/results/benchmark/v1/selection.json).
_V1_REFERENCES = {
    'wmr3-paper-qbot': ('tracking:tuned:qbot_realistic',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:qbot_realistic 0.652, tracking:tuned:wmr3-paper-qbot 0.652, tracking:tuned:ideal 0.7167, fixed_time:tuned:wmr3-paper-qbot 0.9719, linear:tuned:wmr3-paper-qbot 1.156, tracking 1.188, linear 2.439, fixed_time 2.687; outside the limits (not eligible): linear:tuned:qbot_realistic 0.8241, fixed_time:tuned:qbot_realistic 0.8517, fixed_time:tuned:ideal 1.151, linear:tuned:ideal 1.214 (docs/results/benchmark/v1/selection.json)'),
    'wmr12-pinned-lossy': ('tracking:tuned:ideal',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:ideal 0.5694, tracking:tuned:wmr12-pinned-lossy 0.5694, tracking:tuned:qbot_realistic 0.6055, tracking 0.7377, linear 0.8968, fixed_time 0.9305; outside the limits (not eligible): fixed_time:tuned:ideal 0.6856, linear:tuned:ideal 0.6995, fixed_time:tuned:qbot_realistic 0.7297, linear:tuned:qbot_realistic 0.743 (docs/results/benchmark/v1/selection.json)'),
    'wmr3-leader-delay': ('tracking:tuned:qbot_realistic',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:qbot_realistic 0.652, tracking:tuned:wmr3-leader-delay 0.652, tracking:tuned:ideal 0.7167, tracking 1.188, linear 2.627, fixed_time 2.893; outside the limits (not eligible): linear:tuned:qbot_realistic 1.026, fixed_time:tuned:qbot_realistic 1.043, fixed_time:tuned:ideal 1.401, linear:tuned:ideal 1.468 (docs/results/benchmark/v1/selection.json)'),
    'wmr3-saturated': ('tracking:tuned:wmr3-saturated',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:wmr3-saturated 0.6895, tracking:tuned:qbot_realistic 0.7585, tracking:tuned:ideal 0.8064, tracking 1.53, linear 2.726, fixed_time 3.005; outside the limits (not eligible): fixed_time:tuned:ideal 1.457, fixed_time:tuned:qbot_realistic 56.71, linear:tuned:ideal 56.8, linear:tuned:qbot_realistic 57.7 (docs/results/benchmark/v1/selection.json)'),
    'wmr3-lag-mismatch': ('tracking:tuned:wmr3-lag-mismatch',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:wmr3-lag-mismatch 1.307, tracking:tuned:ideal 1.888, tracking 2.213, tracking:tuned:qbot_realistic 4.835, linear 13.25, fixed_time 18.7; outside the limits (not eligible): fixed_time:tuned:ideal 14.64, linear:tuned:ideal 141.8, linear:tuned:qbot_realistic 154.1, fixed_time:tuned:qbot_realistic 194.4 (docs/results/benchmark/v1/selection.json)'),
    'wmr6-switching-pinned': ('tracking:tuned:ideal',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:ideal 0.5732, tracking:tuned:wmr6-switching-pinned 0.5732, tracking:tuned:qbot_realistic 0.609, tracking 0.7379, linear 0.9147, fixed_time 0.9621; outside the limits (not eligible): fixed_time:tuned:ideal 0.715, linear:tuned:ideal 0.7274, fixed_time:tuned:qbot_realistic 0.7636, linear:tuned:qbot_realistic 0.7798 (docs/results/benchmark/v1/selection.json)'),
    'wmr24-pinned': ('tracking:tuned:ideal',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:ideal 0.5762, tracking:tuned:wmr24-pinned 0.5762, tracking:tuned:qbot_realistic 0.5962, tracking 0.7509, linear 0.9094, fixed_time 0.9364; outside the limits (not eligible): fixed_time:tuned:ideal 0.6855, fixed_time:tuned:qbot_realistic 0.7131, linear:tuned:ideal 0.7257, linear:tuned:qbot_realistic 0.7268 (docs/results/benchmark/v1/selection.json)'),
    'wmr3-obstacles': ('tracking:tuned:wmr3-obstacles',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) that apply and stay inside the QBot 2e limits from the box corners: tracking:tuned:wmr3-obstacles 0.9652, tracking:tuned:ideal 1.179, tracking:tuned:qbot_realistic 1.366, tracking 1.496, linear 4.155, fixed_time 4.178; outside the limits (not eligible): linear:tuned:ideal 4.002, fixed_time:tuned:ideal 4.022, linear:tuned:qbot_realistic 4.049, fixed_time:tuned:qbot_realistic 4.067 (docs/results/benchmark/v1/selection.json)'),
    'hmas5-ring-m3-pinned': ('linear',
     'the lowest mean J on the 8 selection seeds 5100000 … 5100007 among the shipped scripted laws that apply (the HMAS env has no QBot limits): linear 2.273, fixed_time 2.441 (docs/results/benchmark/v1/selection.json)'),
}
#: Measured anchors of v1 on its scoring seeds (``agents.benchmark.measure_draft_anchors``).
_ANCHORS["v1"] = {
    'wmr3-paper-qbot': (29.662026518534788, 0.7036549491609863),
    'wmr12-pinned-lossy': (20.954771891446676, 0.5433505424112168),
    'wmr3-leader-delay': (29.662026518534788, 0.7036549495005735),
    'wmr3-saturated': (29.662026518534788, 0.7921294655186378),
    'wmr3-lag-mismatch': (29.662026518534788, 1.3626684660980952),
    'wmr6-switching-pinned': (22.356530906056264, 0.55014511247719),
    'wmr24-pinned': (21.41727987311131, 0.5767013202954323),
    'wmr3-obstacles': (24.420551268085443, 1.0712347967350173),
    'hmas5-ring-m3-pinned': (669.6352544942469, 2.465567616239998),
}
_ANCHORS["v1-smoke"] = {
    'wmr3-paper-qbot': (5.470303975064844, 0.627804877365122),
    'wmr12-pinned-lossy': (5.116903167842914, 0.5516344946393754),
    'wmr3-leader-delay': (5.470303975064844, 0.6278048774922849),
    'wmr3-saturated': (5.470303975064844, 0.6714918327381355),
    'wmr3-lag-mismatch': (5.470303975064844, 1.110706496966781),
    'wmr6-switching-pinned': (4.26716929072626, 0.5013190637565459),
    'wmr24-pinned': (5.186682293475515, 0.5546980348508619),
    'wmr3-obstacles': (4.6476967416019335, 1.073527906514442),
    'hmas5-ring-m3-pinned': (35.74955785498052, 2.225306069993459),
}
#: v1's ceiling per task: (mean J on the scoring seeds, what reached it, what it assumes);
#: from ``agents.benchmark.measure_ceilings("v1")`` (docs/results/benchmark/v1/ceilings.json).
_V1_CEILINGS = {
    'wmr3-paper-qbot': (0.7036549491609863, 'tracking:tuned:qbot_realistic',
     'nothing beyond the task: the best shipped law found on it, the QBot limits ignored'),
    'wmr12-pinned-lossy': (0.5170861552128034, 'tracking:tuned:ideal on the relaxed task',
     "full information: every follower holds the leader's state, undelayed and lossless; the QBot limits ignored"),
    'wmr3-leader-delay': (0.7036549491609863, 'tracking:tuned:qbot_realistic on the relaxed task',
     "the leader's motion over the extra 100-300 ms is known (a perfect predictor): the leader link as in qbot_realistic; the QBot limits ignored"),
    'wmr3-saturated': (0.6756488210973703, 'tracking:tuned:wmr3-saturated on the relaxed task',
     "actuators that do not saturate: the qbot_realistic plant's accelerations; the QBot limits ignored"),
    'wmr3-lag-mismatch': (0.7036549491609863, 'tracking:tuned:qbot_realistic on the relaxed task',
     "the true model: a law that cancels the 0.3 s lag and the gain error reaches the qbot_realistic plant's cost; the QBot limits ignored"),
    'wmr6-switching-pinned': (0.5338647951800505, 'tracking:tuned:ideal on the relaxed task',
     "full information: every follower holds the leader's state, whatever the graph; the QBot limits ignored"),
    'wmr24-pinned': (0.5111159770987252, 'tracking:tuned:ideal on the relaxed task',
     "full information: every follower holds the leader's state, undelayed and lossless; the QBot limits ignored"),
    'wmr3-obstacles': (0.48996183905636675, 'tracking:tuned:ideal on the relaxed task',
     'no obstacles: the cost of tracking the slots of the same wide formation; the QBot limits ignored'),
    'hmas5-ring-m3-pinned': (2.3386515635090164, 'linear on the relaxed task',
     'lossless, undelayed links: the relayed leader state arrives at once; the QBot limits ignored'),
}


#: v1-smoke's options that differ from v1's: the obstacles of ``wmr3-obstacles`` drawn 4-6 s
#: along (not 6-10 s, which ends after the 8 s smoke episode), so that a law that drives
#: through an obstacle (about 1.6 contact-seconds each) is inside the episode for all of it.
_V1_SMOKE_OPTIONS = {
    "wmr3-obstacles": dict(obstacles=dict(count=2, radius=[0.05, 0.1], along=[4.0, 6.0], lateral=0.05, on="slots")),
}


def draft_tasks(version: str = "v1"):
    """The tasks of ``version`` (``"v1"`` or ``"v1-smoke"``) as plain records without
    reference or anchors: ``(id, family, description, env options with max_cycles, seeds,
    selection seeds)``, what the reference selection and the anchor measurement run on."""
    if version not in ("v1", "v1-smoke"):
        raise UnknownSuiteError(f"draft tasks exist for v1 and v1-smoke, not {version!r}")
    smoke = version.endswith("-smoke")
    horizon, seeds = (_V1_SMOKE_HORIZON, _V1_SEEDS[:2]) if smoke else (_V1_HORIZON, _V1_SEEDS)
    return tuple((tid, fam, desc, dict(kw, **(_V1_SMOKE_OPTIONS.get(tid, {}) if smoke else {}), max_cycles=horizon),
                  seeds, _V1_SELECTION_SEEDS) for tid, fam, desc, kw in _v1_task_specs())


#: The suite versions :func:`suite` knows.
SUITE_VERSIONS = tuple(_ANCHORS)


def suite(version: str = "v0") -> Suite:
    """The task suite ``version`` (``"v0"``, or ``"v0-smoke"`` for tests).

    Raises
    ------
    UnknownSuiteError
        For any other version.
    """
    if version not in _ANCHORS:
        raise UnknownSuiteError(f"unknown benchmark suite version {version!r}; known: {', '.join(SUITE_VERSIONS)}")
    if version.startswith("v1"):
        return _suite_v1(version)
    smoke = version.endswith("-smoke")
    horizon, seeds = (_SMOKE_HORIZON, _SMOKE_SEEDS) if smoke else (_HORIZON, _SEEDS)
    tasks = []
    for tid, fam, desc, kw, ref, note in _task_specs():
        z, r = _ANCHORS[version][tid]
        tasks.append(Task(id=tid, family=fam, env_id=FAMILY_ENV_IDS[fam], env_kwargs=dict(kw, max_cycles=horizon),
                          seeds=seeds, horizon=horizon, zero_policy="zero", reference_policy=ref, reference_note=note,
                          anchors=Anchors(z, r), description=desc))
    return Suite(version, tuple(tasks))


def _suite_v1(version: str) -> Suite:
    tasks = []
    for tid, fam, desc, kw, seeds, sel in draft_tasks(version):
        ref, note = _V1_REFERENCES[tid]
        z, r = _ANCHORS[version][tid]
        ceiling = None
        if version == "v1" and tid in _V1_CEILINGS:
            ceiling = Ceiling(*_V1_CEILINGS[tid])
        tasks.append(Task(id=tid, family=fam, env_id=FAMILY_ENV_IDS[fam], env_kwargs=kw, seeds=seeds,
                          horizon=kw["max_cycles"], zero_policy="zero", reference_policy=ref, reference_note=note,
                          anchors=Anchors(z, r), description=desc, score_scale="log-ratio", ceiling=ceiling,
                          selection_seeds=sel))
    return Suite(version, tuple(tasks), aggregate="tasks")
