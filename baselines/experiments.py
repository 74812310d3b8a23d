"""Rollouts and metrics of the paper's experiment (§5) and of the baseline studies.

Everything here is plain numpy; figures live in ``baselines.figures`` (matplotlib,
imported only by the commands that draw)."""
from __future__ import annotations

from typing import Callable, Dict, Optional

import numpy as np

from ftform_env import wmr_formation_v0

from .policies import FixedTimeWMRPolicy

__all__ = ["PAPER_SETUP", "QBOT_LIMITS", "run_wmr", "wmr_metrics", "settling_time", "batch_settling_times", "chattering_index",
           "period3_amplitude", "rho_condition"]

#: The experiment of §5: 3 followers on the paper graph, equilateral triangle, circle of
#: radius 0.4 m (0.15 m/s), bounded multi-sine disturbances, irregular initial triangle.
PAPER_SETUP = dict(topology="paper", formation="triangle", reference="circle", disturbance="multisine", message_dim=2)

TOL = 0.01  # m / rad, the settling threshold of the targets

#: What a QBot 2e can execute (docs/conditions.md): |u1| rad/s², |u2| m/s², |v| m/s.
QBOT_LIMITS = {"angular_accel": 4.0, "linear_accel": 2.0, "speed": 0.7}


def run_wmr(policy_factory: Callable = FixedTimeWMRPolicy, seed: int = 0, duration: float = 30.0, dt: float = 0.01,
            env_options: Optional[dict] = None, policy_options: Optional[dict] = None, frames_every: int = 0,
            on_step: Optional[Callable[[int, int], None]] = None) -> Dict[str, np.ndarray]:
    """Roll out one WMR episode and record everything the figures and metrics need.

    Returns arrays with a leading time axis T+1 (reset included): ``t``, ``pose``
    (T+1, N, 5), ``leader`` (T+1, 3), ``slots`` (T+1, N, 2), ``tracking_error``
    (T+1, N, 3), and with T entries: ``u`` (commanded physical input), ``d`` (true
    disturbance over the step), ``d_hat``, ``s`` (sliding variables); ``frames`` if asked.
    ``on_step(k, total)`` is called after each step k = 1 … total (progress display).
    """
    opts = dict(PAPER_SETUP, dt=dt, max_cycles=int(round(duration / dt)))
    opts.update(env_options or {})
    env = wmr_formation_v0.parallel_env(render_mode="rgb_array" if frames_every else None, **opts)
    policy = policy_factory(env, **(policy_options or {}))
    obs, info = env.reset(seed=seed)
    policy.reset(seed=seed)
    core = env.core
    rec = {k: [] for k in ("t", "pose", "leader", "slots", "tracking_error", "u", "d", "d_hat", "s", "omega0")}
    frames = []

    def snap(info):
        rec["t"].append(core.t[0])
        rec["pose"].append(core.x[0].copy())
        rec["leader"].append(core.leader[0].copy())
        rec["slots"].append(core.leader[0, :2] + core.offsets)
        rec["tracking_error"].append(core.tracking_error()[0])

    snap(info)
    diverged = False
    k = 0
    while env.agents:
        d_now = core.disturbance_at(core.t)[0]
        act = policy(obs)
        rec["u"].append(policy.last["u_applied"][0].copy())
        rec["d_hat"].append(policy.last["d_hat"][0].copy())
        rec["s"].append(policy.last["s"][0].copy())
        rec["d"].append(d_now)
        rec["omega0"].append(float(core.reference_rates()["omega0"][0]))
        obs, rew, term, trunc, info = env.step(act)
        diverged = diverged or any(term.values())
        snap(info)
        k += 1
        if frames_every and k % frames_every == 0:
            frames.append(env.render())
        if on_step is not None:
            on_step(k, opts["max_cycles"])
    out = {k: np.asarray(v) for k, v in rec.items()}
    out["diverged"] = np.array(diverged)
    out["dt"] = np.array(dt)
    if frames_every:
        out["frames"] = np.asarray(frames)
    return out


def settling_time(t: np.ndarray, err: np.ndarray, tol: float = TOL) -> float:
    """Last time any component of ``err`` (T, …) exceeds ``tol`` (0 if never; inf if at the end)."""
    over = np.abs(err.reshape(len(t), -1)).max(axis=1) > tol
    if not over.any():
        return 0.0
    last = int(np.flatnonzero(over)[-1])
    return float("inf") if last == len(t) - 1 else float(t[last + 1])


def batch_settling_times(err: np.ndarray, dt: float, tol: float = TOL) -> np.ndarray:
    """:func:`settling_time` of every team at once: ``err`` (T+1, B) sampled every ``dt``
    from t = 0; 0 where it never exceeds ``tol``, inf where it still does at the end."""
    over = err > tol
    steps = len(err) - 1
    last = np.where(over.any(axis=0), steps - np.argmax(over[::-1], axis=0), -1)
    return np.where(last < 0, 0.0, np.where(last >= steps, np.inf, np.minimum(last + 1, steps) * dt))


def chattering_index(u: np.ndarray, dt: float, window: float = 0.2) -> np.ndarray:
    """RMS of u minus its centred moving average over ``window`` seconds, per component.

    ``u`` is (T, …) with T at least one window of samples; a shorter record has no
    moving average to compare with and raises ``ValueError`` naming the sizes."""
    w = max(int(round(window / dt)), 1)
    if len(u) < w:
        raise ValueError(f"chattering_index needs at least one window of samples ({w} = {window:g} s at dt = {dt:g} s), "
                         f"got {len(u)}")
    kernel = np.ones(w) / w
    flat = u.reshape(len(u), -1)
    smooth = np.stack([np.convolve(flat[:, j], kernel, mode="same") for j in range(flat.shape[1])], axis=1)
    half = w // 2 + 1
    diff = (flat - smooth)[half:-half] if len(flat) > 2 * half else flat - smooth
    return np.sqrt(np.mean(diff**2, axis=0)).reshape(u.shape[1:])


def period3_amplitude(u: np.ndarray) -> np.ndarray:
    """Amplitude of the period-3-step component of u (T, …), per component:
    ``2 |mean_k u_k e^{-2πik/3}|`` (a pure ``A cos(2πk/3 + φ)`` gives A)."""
    flat = u.reshape(len(u), -1)
    T = len(flat) - len(flat) % 3  # whole periods only, so a constant has no component
    ph = np.exp(-2j * np.pi * np.arange(T) / 3.0)
    return (2.0 * np.abs(ph @ flat[:T]) / max(T, 1)).reshape(u.shape[1:])


def rho_condition(r: Dict[str, np.ndarray], rho: tuple, h_norm: float = 1.0, after: float = 8.0) -> Dict[str, float]:
    """Fraction of steps after ``after`` s that violate the sufficient sign-gain condition
    of Theorem 2 for the WMR laws, per agent: ρ1 ≥ ‖H‖|d̃_i1| (23) and
    ρ2 ≥ |ω0|‖H‖|d̃_i2| (26), d̃ = d − d̂; and the largest gains the run needed.
    ``h_norm`` is ‖H‖ (1 for the law on H = I of the distributed mode)."""
    t = r["t"][:-1]
    mask = t >= after
    dtil = np.abs(r["d"][mask] - r["d_hat"][mask])  # (T, N, 2)
    w0 = np.abs(np.asarray(r["omega0"])[mask])[:, None]
    need1 = h_norm * dtil[..., 0]
    need2 = h_norm * w0 * dtil[..., 1]
    return {
        "rho1": float(rho[0]), "rho2": float(rho[1]), "h_norm": float(h_norm),
        "violated_fraction_rho1": float((need1 > rho[0]).any(axis=1).mean()),
        "violated_fraction_rho2": float((need2 > rho[1]).any(axis=1).mean()),
        "needed_rho1": float(need1.max()), "needed_rho2": float(need2.max()),
    }


def wmr_metrics(r: Dict[str, np.ndarray], tol: float = TOL, observer_after: float = 2.0, residual_window: float = 10.0) -> Dict[str, float]:
    """The numbers of docs/results.md for one rollout.

    settling time: last time any |X_e|, |Y_e|, |Θ_e| exceeds ``tol``; residual errors:
    over the last ``residual_window`` seconds (steady state); peak inputs over the run,
    late inputs over the last 5 s; observer error: RMS(d − d̂)/RMS(d) per channel after
    ``observer_after`` seconds; chattering: RMS of u minus its 0.2 s moving average;
    period-3 amplitude of u over the last ``residual_window`` seconds (max over agents)."""
    t, e = r["t"], r["tracking_error"]
    dt = float(r["dt"])
    ts = settling_time(t, e, tol)
    after = t >= t[-1] - residual_window
    pos = np.linalg.norm(e[..., :2], axis=-1)
    late = t[:-1] >= t[-1] - 5.0
    u = r["u"]
    obs_mask = t[:-1] >= observer_after
    dt_err = r["d"][obs_mask] - r["d_hat"][obs_mask]
    d_rms = np.sqrt(np.mean(r["d"][obs_mask] ** 2, axis=(0, 1)))
    speed = np.abs(r["pose"][..., 4])
    chat = chattering_index(u, dt)
    p3 = period3_amplitude(u[t[:-1] >= t[-1] - residual_window])  # the mode of a one-round Jacobi closure
    return {
        "settling_time_s": ts,
        "residual_position_error_max_m": float(pos[after].max()) if after.any() else float("nan"),
        "residual_position_error_rms_m": float(np.sqrt(np.mean(pos[after] ** 2))) if after.any() else float("nan"),
        "residual_heading_error_max_rad": float(np.abs(e[after][..., 2]).max()) if after.any() else float("nan"),
        "peak_angular_accel_rad_s2": float(np.abs(u[..., 0]).max()),
        "peak_linear_accel_m_s2": float(np.abs(u[..., 1]).max()),
        "late_angular_accel_rms_rad_s2": float(np.sqrt(np.mean(u[late][..., 0] ** 2))),
        "late_linear_accel_rms_m_s2": float(np.sqrt(np.mean(u[late][..., 1] ** 2))),
        "observer_rms_error_ratio_angular": float(np.sqrt(np.mean(dt_err[..., 0] ** 2)) / d_rms[0]),
        "observer_rms_error_ratio_linear": float(np.sqrt(np.mean(dt_err[..., 1] ** 2)) / d_rms[1]),
        "chattering_angular_rad_s2": float(chat[..., 0].mean()),
        "chattering_linear_m_s2": float(chat[..., 1].mean()),
        "peak_speed_m_s": float(speed.max()),
        "period3_amplitude_angular_rad_s2": float(p3[..., 0].max()),
        "period3_amplitude_linear_m_s2": float(p3[..., 1].max()),
        "diverged": bool(r["diverged"]),
    }
