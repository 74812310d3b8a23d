"""Robustness of the baselines to the conditions the paper leaves out.

One factor at a time around the ideal scenario: link delay, loss rate, sensor noise
level (multiples of the QBot 2e σ of ``ftform_env.conditions.QBOT_2E``) and actuator
saturation, plus the full ``qbot_realistic`` preset.  Each cell runs the fixed-time
and the linear baseline on the same seeds as one batch (B = seeds) of the WMR core.
"""
from __future__ import annotations

from typing import Callable, Dict, Iterable, List, Optional

import numpy as np

from ftform_env.conditions import QBOT_2E
from ftform_env.config import WMRConfig
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch

from .experiments import PAPER_SETUP, batch_settling_times, chattering_index
from .registry import get_baseline

__all__ = ["GRID", "POLICIES", "condition_options", "batch_rollout", "cell_label", "cell_row", "robustness_study"]

#: row label → registered baseline (:mod:`baselines.registry`): the default laws, and the
#: one-round Jacobi closure with the aggressive gains for reference
POLICIES = {"fixed-time": get_baseline("fixed_time"), "linear": get_baseline("linear"),
            "fixed-time jacobi, aggressive gains": get_baseline("fixed_time:jacobi:aggressive")}

#: factor → levels; level 0 of every factor is the ideal scenario
GRID = {
    "delay_steps": [0, 1, 2, 4, 8],
    "loss_rate": [0.0, 0.05, 0.1, 0.2, 0.4],
    "noise_x_qbot": [0.0, 0.5, 1.0, 2.0, 4.0],
    "saturation_x_qbot": [None, 2.0, 1.0, 0.5, 0.25],
}


def condition_options(factor: str, level) -> dict:
    """Env options of one grid cell."""
    if factor == "delay_steps":
        return {"links": {"delay": int(level)}}
    if factor == "loss_rate":
        return {"links": {"loss": float(level)}}
    if factor == "noise_x_qbot":
        return {"sensing": {"noise_std": tuple(float(level) * s for s in QBOT_2E["noise_std"])}}
    if factor == "saturation_x_qbot":
        if level is None:
            return {}
        return {"actuators": {"saturation": tuple(float(level) * s for s in QBOT_2E["saturation"])}}
    if factor == "scenario":
        return {"scenario": str(level)}
    raise ValueError(f"unknown factor {factor!r}; factors: {list(GRID) + ['scenario']}")


def batch_rollout(policy_cls, seeds: Iterable[int], env_options: Optional[dict] = None, duration: float = 20.0,
                  residual_window: float = 5.0) -> Dict[str, np.ndarray]:
    """Run ``policy_cls`` on one team per seed (a batch) and return per-seed metrics:
    settling time (last time max_i ‖P_i‖ or |θ_i − θ0| exceeds 1 cm / 0.01 rad), residual
    max position error over the last ``residual_window`` s, mean chattering index of u,
    IAE of the mean position error, control energy ∫ mean ‖u‖² dt, divergence."""
    seeds = list(seeds)
    # a controller whose internal state blows up must show as divergence, not be cut off
    # by the message clip (the baselines refuse clipped messages)
    opts = dict(PAPER_SETUP, message_bound=1e12)
    opts.update(env_options or {})
    opts["max_cycles"] = int(round(duration / opts.get("dt", 0.01))) + 1
    cfg = WMRConfig.from_options(**opts)
    core = WMRBatch(cfg, batch=len(seeds))
    core.reset(None, [spawn_streams(s) for s in seeds])
    policy = policy_cls(core_env(core))
    policy.reset()
    steps = opts["max_cycles"] - 1
    dt = cfg.dt
    obs = core.observe().astype(np.float64)
    B = len(seeds)
    err = np.zeros((steps + 1, B))
    pos_mean = np.zeros((steps + 1, B))
    us = np.zeros((steps, B, core.n, 2))
    diverged = np.zeros(B, dtype=bool)

    def record(k):
        fe = core.formation_error()
        pos = np.linalg.norm(fe[..., :2], axis=-1)
        err[k] = np.maximum(pos.max(axis=1), np.abs(fe[..., 2]).max(axis=1))
        pos_mean[k] = pos.mean(axis=1)

    record(0)
    for k in range(steps):
        act = policy.act(obs)
        obs, _, term, _, info = core.step(act)
        obs = obs.astype(np.float64)
        us[k] = info["applied_input"]
        diverged |= term
        record(k + 1)
    t = np.arange(steps + 1) * dt
    settle = batch_settling_times(err, dt)
    late = t >= t[-1] - residual_window
    chat = chattering_index(us, dt).mean(axis=(1, 2))  # (B,): mean over agents and inputs
    return {
        "settling_time_s": settle,
        "residual_error_m": err[late].max(axis=0),
        "chattering": chat,
        "iae_m_s": pos_mean.sum(axis=0) * dt,
        "energy": (us**2).sum(axis=-1).mean(axis=-1).sum(axis=0) * dt,
        "diverged": diverged.astype(np.float64),
    }


class core_env:
    """The minimal env face a baseline policy is built from (``.core``)."""

    def __init__(self, core):
        self.core = core


def _summary(values: np.ndarray) -> Dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    finite = v[np.isfinite(v)]
    return {
        "mean": float(finite.mean()) if finite.size else float("inf"),
        "std": float(finite.std()) if finite.size else float("nan"),
        "median": float(np.median(v)),
        "n_inf": int((~np.isfinite(v)).sum()),
    }


def cell_label(factor: str, level, policy: str, seeds: List[int]) -> str:
    """What a task of the sweep is: its cell, policy and seeds (for progress and failures)."""
    span = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}…{seeds[-1]}"
    return f"{factor}={'none' if level is None else level} / {policy} ({span})"


def cell_row(factor: str, level, name: str, policy_cls: Callable, seeds: List[int], duration: float) -> dict:
    """One row of the study: ``policy_cls`` on the cell (``factor``, ``level``), all
    ``seeds`` in one batch.  A pure function of its arguments (one Ray task)."""
    m = batch_rollout(policy_cls, seeds, condition_options(factor, level), duration)
    row = {"factor": factor, "level": level, "policy": name, "seeds": len(seeds)}
    for k, v in m.items():
        row[k] = _summary(v)
    row["divergence_rate"] = float(m["diverged"].mean())
    return row


def robustness_study(seeds: Iterable[int] = range(10), duration: float = 20.0, grid: Optional[dict] = None,
                     policies: Optional[Dict[str, Callable]] = None, progress: bool = True, use_ray: bool = False,
                     address: Optional[str] = None, num_cpus: Optional[int] = None,
                     preset_cell: bool = True) -> Dict[str, List[dict]]:
    """Every (factor, level, policy) cell of ``grid`` (default :data:`GRID`) plus the
    ``qbot_realistic`` scenario; rows with per-metric mean/std/median over the seeds.

    Parameters
    ----------
    seeds, duration : the seeds of every cell (one batch) and the simulated time [s].
    grid, policies : the factors and levels, and the policies by name (module-level
        classes or functions of the env, so that Ray can ship them).
    progress : bool
        A progress bar over the cells (tqdm on stderr, when installed).
    use_ray, address, num_cpus
        Run every (cell, policy) as a Ray task (:func:`baselines.tasks.map_tasks`):
        local Ray with ``num_cpus`` CPUs, or the cluster at ``address``.  The rows are
        the serial run's, bit for bit.
    preset_cell : bool
        Add the ``qbot_realistic`` cell.

    Raises
    ------
    baselines.tasks.TaskError
        A cell failed (named with its policy and seeds).
    """
    from .tasks import map_tasks

    grid = GRID if grid is None else grid
    policies = POLICIES if policies is None else policies
    seeds = [int(s) for s in seeds]
    cells = [(f, lv) for f, levels in grid.items() for lv in levels] + ([("scenario", "qbot_realistic")] if preset_cell else [])
    tasks = [(factor, level, name, cls, seeds, duration) for factor, level in cells for name, cls in policies.items()]
    labels = [cell_label(t[0], t[1], t[2], seeds) for t in tasks]
    rows = map_tasks(cell_row, tasks, labels, use_ray=use_ray, address=address, num_cpus=num_cpus,
                     desc="robustness", progress=progress)
    return {"rows": rows, "seeds": seeds, "duration_s": duration}
