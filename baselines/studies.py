"""The baseline studies behind docs/results.md: fixed-time property across initial-error
scales (HMAS) and the cost of a coarse control rate (WMR)."""
from __future__ import annotations

import functools
from typing import Callable, Dict, Iterable, Optional

import numpy as np

from ftform_env import Topology, hmas_formation_v0

from .experiments import TOL, run_wmr, settling_time, wmr_metrics
from .fixed_time import theorem2_bound
from .params import HMASParams, ObserverParams, ReachingParams, SurfaceParams
from .policies import FixedTimeHMASPolicy, LinearConsensusPolicy

__all__ = ["study_graph", "study_params", "hmas_scale_run", "fixed_time_study", "control_rate_study"]


def study_graph(n: int = 5) -> Topology:
    """Directed ring of n followers in which only follower_0 hears the leader."""
    return Topology.ring(n)


def study_params(m: int, k_bar: float = 0.5) -> HMASParams:
    """Fixed-time parameters for the scale study: homogeneous surface with κ_q = 0.25
    (the degree of the high-power chain: larger means the settling time saturates at
    smaller initial errors), poles at −1.5, reaching a = (1, 0.5, 1), b = (1, 0.2, 1.2)."""
    return HMASParams(
        ObserverParams.default(k_bar),
        SurfaceParams.homogeneous(m, bandwidth=1.5, kappa_p=-0.1, kappa_q=0.25),
        ReachingParams(1.0, 0.5, 1.0, 1.0, 0.2, 1.2, 0.05),
    )


def hmas_scale_run(policy_cls, m: int, scale: float, seed: int = 0, duration: float = 60.0, dt: float = 0.01,
                   n: int = 5, params: Optional[HMASParams] = None, k_bar: float = 0.5) -> Dict[str, float]:
    """One HMAS run with every initial derivative error of size ``scale`` (random
    directions, seeded).  Returns the settling time of the position error
    (max_i ‖q̃_i,1 − q0,1‖ < TOL) and the reaching time of s (first max_i |s_i| < TOL)."""
    env = hmas_formation_v0.parallel_env(
        topology=study_graph(n), order=m, dim=2, message_dim=2, max_cycles=int(round(duration / dt)), dt=dt,
        max_input=1e12, message_bound=1e15, divergence_radius=1e15, disturbance="multisine", disturbance_amplitude=k_bar,
    )
    params = params or study_params(m, k_bar)
    policy = policy_cls(env, params=params)
    rng = np.random.default_rng(seed)
    core = env.core
    q0, _ = core.reference.evaluate(np.zeros(1), m, 2)
    dirs = rng.normal(size=(n, m, 2))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    q = q0[0][None] + core.shift + scale * dirs
    obs, _ = env.reset(seed=seed, options={"initial_state": q})
    policy.reset(seed=seed)
    def pos_err():  # ‖e‖ of the position components, max over followers
        return np.linalg.norm(core.formation_error()[0][:, 0, :], axis=-1).max()

    t, err, smax = [0.0], [pos_err()], []
    diverged = False
    while env.agents:
        try:
            act = policy(obs)
        except ValueError:  # the protocol's messages blew past any bound: a divergence
            diverged = True
            break
        smax.append(np.abs(policy.last["s"]).max())
        obs, _, term, _, _ = env.step(act)
        diverged = diverged or any(term.values())
        t.append(float(core.t[0]))
        err.append(pos_err())
    t, err, smax = np.array(t), np.array(err), np.array(smax)
    below = np.flatnonzero(smax < TOL)
    if diverged:
        return {"settling_time_s": float("inf"), "reaching_time_s": float("inf"), "final_error": float("inf"), "diverged": True}
    return {
        "diverged": False,
        "settling_time_s": settling_time(t, err[:, None]),
        "reaching_time_s": float(t[below[0]]) if len(below) else float("inf"),
        "final_error": float(err[-1]),
    }


def fixed_time_study(orders: Iterable[int] = (2, 3), scales: Iterable[float] = tuple(10.0**k for k in range(7)),
                     duration: float = 60.0, n: int = 5, mode: str = "centralized",
                     progress: Callable = lambda it, **kw: it) -> Dict:
    """Settling and reaching times of the fixed-time and linear policies per order and scale.

    ``mode="centralized"`` closes (10) exactly; ``"distributed"`` uses the neighbours'
    previous-step messages, a delay of up to N − 1 steps along the graph that the
    high-power terms do not tolerate at large initial errors (docs/results.md)."""
    rows = []
    jobs = [(m, s, name, cls) for m in orders for s in scales for name, cls in (("fixed_time", FixedTimeHMASPolicy), ("linear", LinearConsensusPolicy))]
    for m, s, name, cls in progress(jobs, desc="fixed-time study"):
        r = hmas_scale_run(functools.partial(cls, mode=mode), m, s, duration=duration, n=n)
        p = study_params(m).reaching
        r.update(order=m, scale=s, policy=name, theorem2_bound_s=theorem2_bound(p.a1, p.a3, p.b1, p.b2, p.b3, n, a2=p.a2))
        rows.append(r)
    return {"rows": rows, "mode": mode, "n_followers": n, "graph": "directed ring, only follower_0 pinned", "duration_s": duration, "tol": TOL}


def control_rate_study(rates_hz: Iterable[float] = (1000, 200, 100, 50), seeds: Iterable[int] = (0, 1, 2),
                       duration: float = 30.0, progress: Callable = lambda it, **kw: it) -> Dict:
    """The paper's WMR experiment at several control rates (same seeds): settling time,
    residual error and chattering of the fixed-time baseline."""
    rows = []
    jobs = [(hz, s) for hz in rates_hz for s in seeds]
    for hz, s in progress(jobs, desc="control-rate study"):
        dt = 1.0 / hz
        m = wmr_metrics(run_wmr(seed=s, duration=duration, dt=dt, env_options={"substeps": max(1, int(round(dt / 0.005)))}))
        m.update(rate_hz=hz, seed=s)
        rows.append(m)
    return {"rows": rows, "duration_s": duration}
