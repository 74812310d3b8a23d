"""Batch rollouts on held-out seeds, per-episode metrics and THE comparison cost.

Everything is plain numpy (no torch): a policy is anything with ``reset(ids=None)`` and
``act(obs (B,N,O)) -> (B,N,A)`` built from an env with ``.core`` (the baselines, a
``ResidualAgent``, a loaded checkpoint).  Every policy of a comparison runs on ONE batch
core with ``core.reset(None, [spawn_streams(s) for s in seeds])``: identical initial
states, disturbances, delays, losses and noise per seed, and the same seed gives the
same episode as the PettingZoo env's ``reset(seed=s)``.

Comparison cost (defined here once, :func:`comparison_cost`)::

    J = IAE + λ·E + μ·C,   λ = LAMBDA_ENERGY = 0.13,  μ = MU_CHATTER = 3.8

IAE = ∫ mean_i ‖P_i‖ dt [m·s] (formation position error), E = ∫ mean_i ‖u_i‖² dt
(commanded physical input, rad²/s⁴ + m²/s⁴ per s), C = chattering index of u
(``baselines.experiments.chattering_index``: RMS of u minus its 0.2 s centred moving
average, mean over agents and components).  λ and μ were chosen so the three terms are
of equal size for the fixed-time baseline on the ideal scenario: measured on the 20
held-out seeds (DEFAULT_ENV, 20 s episodes) IAE = 0.419, E = 3.23, C = 0.110, so
λ·E = 0.42 and μ·C = 0.42 (J = 1.26).  The linear baseline there: IAE 0.421, E 2.45,
C 0.018 (J = 0.81): the sign terms' chattering is what the cost penalises most.

Per-episode metrics (:func:`episode_metrics`): ``iae``, ``energy``, ``chattering`` as
above; ``settling_time_s``: last time any ‖P_i‖ > 0.01 m (``baselines.experiments.
settling_time``), the horizon if still above at the end (``settled`` = 0 then);
``residual_error_m``: RMS of ‖P_i‖ over the last min(10 s, 20 % of the episode);
``total_variation``: Σ_t |u(t) − u(t−1)| summed over components, mean over agents, per
second; ``saturation_fraction``: fraction of steps with |a| ≥ 0.999 on any input of
any agent (normalised command); ``diverged``: the team left the divergence radius.

Which input.  J's energy and chattering are measured on the **commanded** input u (what
the policy sends, after its own input filter if it has one, clipped to the command
range), so a policy is charged for what it asks for.  ``cost_applied``,
``energy_applied`` and ``chattering_applied`` are the same terms on the input the robot
receives (the env's ``applied_input``: after actuator saturation, the first-order lag
and the gain error of ``qbot_realistic``; equal to u in the ideal scenario), reported
beside J.  The lag smooths the applied input, so there C_applied < C and a controller's
high-frequency content is partly hidden from the applied-side cost.

Safety (only where the env checks collisions: ``robot_radius`` > 0 or ``obstacles``;
without them no key below exists and J is the expression above)::

    J = IAE + λ·E + μ·C + ν·S,   ν = NU_COLLISION = 1.0 per contact-second

S = ∫ (robot pairs in contact + robot–obstacle pairs in contact) dt [s]
(``contact_time_s``), plus, when the episode ended on a collision (``collision=
{"rule": "terminate"}``), the rest of the horizon (the lost time counts as one contact:
otherwise ending early on a collision would save energy and chattering).  One robot
touching one obstacle for 1 s costs as much as a 1 m formation error held for 1 s, about
2.4 times the whole IAE of the fixed-time law on a 20 s paper episode.  Keys:
``tracking_cost`` (J without the safety term), ``safety_cost`` (ν·S), ``collisions``
(contact onsets: a pair counts again each time it comes back into contact),
``contact_time_s``, ``collided`` (1 if any contact), ``min_robot_clearance_m``
(min over steps and pairs of ‖p_i − p_j‖ − 2R; teams of ≥ 2) and
``min_obstacle_clearance_m`` (min of ‖p_i − c_k‖ − r_k − R; with obstacles), over the
steps after the reset.  ``diverged`` counts divergences only, not collision endings.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

from .common import DEFAULT_MODEL, core_env, make_core

__all__ = [
    "LAMBDA_ENERGY",
    "MU_CHATTER",
    "NU_COLLISION",
    "SAFETY_KEYS",
    "SETTLING_TOL",
    "SAT_LEVEL",
    "METRIC_KEYS",
    "APPLIED_KEYS",
    "comparison_cost",
    "rollout",
    "episode_metrics",
    "summarize",
    "t_interval",
    "CostReward",
    "position_error",
]

LAMBDA_ENERGY = 0.13
MU_CHATTER = 3.8
NU_COLLISION = 1.0  # J per contact-second (robot pairs + robot-obstacle pairs in contact)
SETTLING_TOL = 0.01  # m, as the baseline studies
SAT_LEVEL = 0.999  # |a| at which a normalised input counts as saturated
RESIDUAL_WINDOW_S = 10.0  # residual error over the last min(10 s, 20 % of the episode)
RESIDUAL_FRACTION = 0.2

METRIC_KEYS = ("cost", "iae", "energy", "chattering", "settling_time_s", "settled", "residual_error_m", "total_variation",
               "saturation_fraction", "diverged")
#: The cost's energy and chattering terms on the applied input (``rollout``'s ``u_applied``).
APPLIED_KEYS = ("cost_applied", "energy_applied", "chattering_applied")
#: Safety terms, in the metrics only where the env checks collisions (see the module doc).
SAFETY_KEYS = ("tracking_cost", "safety_cost", "collisions", "contact_time_s", "collided", "min_robot_clearance_m",
               "min_obstacle_clearance_m")


def comparison_cost(metrics: Mapping[str, float]) -> float:
    """J = IAE + λ·energy + μ·chattering (see the module doc for λ, μ and why)."""
    return float(metrics["iae"]) + LAMBDA_ENERGY * float(metrics["energy"]) + MU_CHATTER * float(metrics["chattering"])


def position_error(fe: np.ndarray) -> np.ndarray:
    """‖P_i‖ (B, N) from a core's ``formation_error()``: WMR (B,N,3) → the slot error
    [P_x, P_y]; HMAS (B,N,m,dim) → the position row (derivative 0)."""
    p = fe[:, :, 0, :] if fe.ndim == 4 else fe[..., :2]
    return np.sqrt(np.einsum("bnk,bnk->bn", p, p))


# --------------------------------------------------------------------------- rollouts
def rollout(policy_factory: Callable[[Any], Any], env_kwargs: Mapping[str, Any], seeds: Sequence[int], env: str = DEFAULT_MODEL,
            steps: Optional[int] = None, trajectory_team: Optional[int] = 0) -> Dict[str, np.ndarray]:
    """Run one episode per seed, all seeds as one batch core.

    ``policy_factory(env_like)`` builds the policy from an object with ``.core``.
    Returns ``t`` (T+1,), ``pos_err`` (B, T+1, N) = ‖P_i‖, ``u`` (B, T, N, I) commanded
    physical input, ``a`` (B, T, N, I) normalised input, ``diverged`` (B,) bool,
    ``diverged_step`` (B,) (T if never), ``dt``, and ``xy`` / ``slots`` (T+1, N, 2) of
    team ``trajectory_team``.  A diverged team's error is held at its last value and
    its input at 0 for the rest of the episode (the team is reset to keep the batch
    running; what it does afterwards is not recorded).

    Where the env checks collisions (``core.collisions``): ``contacts`` (B, T) contacts
    per step, ``collision_onsets`` (B,), ``collision_end`` (B,) bool (the episode ended
    on a collision; ``diverged`` is then False), ``min_robot_clearance`` (B,) (N ≥ 2),
    ``min_obstacle_clearance`` (B,) (with obstacles) and ``obstacles`` (M, 3) of team
    ``trajectory_team``."""
    from ftform_env.simulation import spawn_streams

    seeds = [int(s) for s in seeds]
    B = len(seeds)
    core = make_core(env_kwargs, B, env)
    if not callable(getattr(core, "formation_error", None)):
        raise TypeError(f"the {core.model.name} robot model gives no formation_error (list it in its core_methods): "
                        "the metrics integrate the slot distance it returns (docs/extending.md)")
    core.reset(None, [spawn_streams(s) for s in seeds])
    policy = policy_factory(core_env(core))
    policy.reset()
    T = int(steps if steps is not None else core.config.max_cycles)
    if not 1 <= T <= core.config.max_cycles:
        raise ValueError(f"steps must be in 1 … max_cycles = {core.config.max_cycles}, got {T}")
    N, I = core.n, core.input_dim
    dt = float(core.config.dt)
    scale = np.asarray(core.input_scale(), dtype=np.float64)
    pos = np.zeros((B, T + 1, N))
    u = np.zeros((B, T, N, I))
    a_rec = np.zeros((B, T, N, I))
    u_app = np.zeros((B, T, N, I))
    alive = np.ones(B, dtype=bool)
    div_step = np.full(B, T, dtype=np.int64)
    traj = trajectory_team is not None and 0 <= int(trajectory_team) < B
    xy, slots = [], []
    coll = getattr(core, "collisions", None)
    if coll is not None:
        contacts = np.zeros((B, T))
        onsets = np.zeros(B)
        min_rr = np.full(B, np.inf)
        min_ro = np.full(B, np.inf)
        collision_end = np.zeros(B, dtype=bool)
        c0 = coll.evaluate(core)
        prev_rr, prev_ro = c0.robot_contacts, c0.obstacle_contacts

    def perr():
        return position_error(core.formation_error())

    def snap():
        if traj:
            g = core.model.render_geometry(core, int(trajectory_team))
            xy.append(np.array(g["positions"], dtype=np.float64))
            slots.append(np.array(g["slots"], dtype=np.float64))

    pos[:, 0] = perr()
    snap()
    obs = core.observe()
    for k in range(T):
        act = policy.act(obs.astype(np.float64))
        an = np.clip(act[..., :I], -1.0, 1.0)
        a_rec[alive, k] = an[alive]
        u[alive, k] = (an * scale)[alive]
        obs, _, term, trunc, infos = core.step(act)
        if coll is not None:
            c = coll.last
            rr, ro = c.robot_contacts, c.obstacle_contacts
            contacts[alive, k] = c.team_contacts()[alive]
            new = (rr & ~prev_rr).sum(axis=(1, 2)) // 2 + (ro & ~prev_ro).sum(axis=(1, 2))
            onsets[alive] += new[alive]
            min_rr[alive] = np.minimum(min_rr, c.robot_clearance.min(axis=(1, 2), initial=np.inf))[alive]
            min_ro[alive] = np.minimum(min_ro, c.obstacle_clearance.min(axis=(1, 2), initial=np.inf))[alive]
            prev_rr, prev_ro = rr, ro
            collision_end |= term & alive & ~(infos["diverged"][:, 0] > 0)
        applied = getattr(core, "applied", None)
        if applied is not None:
            u_app[alive, k] = np.asarray(applied)[alive]
        e = perr()
        pos[alive, k + 1] = e[alive]
        pos[~alive, k + 1] = pos[~alive, k]
        snap()
        newly = term & alive
        if newly.any():
            ids = np.flatnonzero(newly)
            div_step[ids] = k + 1
            alive[ids] = False
        ended = term | trunc
        if ended.any() and k + 1 < T:
            # keep the batch running: restart the ended teams (their data is not recorded)
            ids = np.flatnonzero(ended)
            core.reset(ids, [spawn_streams(seeds[b]) for b in ids])
            policy.reset(ids=ids)
            obs = core.observe()
    out = {
        "t": np.arange(T + 1) * dt,
        "pos_err": pos,
        "u": u,
        "a": a_rec,
        "u_applied": u_app,
        "diverged": ~alive if coll is None else ~alive & ~collision_end,
        "diverged_step": div_step,
        "dt": np.array(dt),
        "seeds": np.asarray(seeds),
    }
    if traj and xy:
        out["xy"] = np.asarray(xy)
        out["slots"] = np.asarray(slots)
    if coll is not None:
        out.update(contacts=contacts, collision_onsets=onsets, collision_end=collision_end)
        if N >= 2:
            out["min_robot_clearance"] = min_rr
        if coll.obstacles.shape[1]:
            out["min_obstacle_clearance"] = min_ro
            if traj:
                out["obstacles"] = coll.obstacles[int(trajectory_team)].copy()
    return out


def episode_metrics(r: Mapping[str, np.ndarray]) -> List[Dict[str, float]]:
    """Per-episode metrics of a :func:`rollout` (one dict per seed, with ``cost``)."""
    from baselines.experiments import chattering_index, settling_time

    t, pos, u, a = r["t"], r["pos_err"], r["u"], r["a"]
    dt = float(r["dt"])
    B, T1, N = pos.shape
    T = T1 - 1
    horizon = T * dt
    win = min(RESIDUAL_WINDOW_S, RESIDUAL_FRACTION * horizon)
    late = t >= t[-1] - win - 1e-9
    out = []
    for b in range(B):
        m: Dict[str, float] = {}
        m["iae"] = float(pos[b, 1:].mean(axis=1).sum() * dt)
        m["energy"] = float(np.einsum("tni,tni->tn", u[b], u[b]).mean(axis=1).sum() * dt)
        m["chattering"] = float(np.mean(chattering_index(u[b], dt))) if T > 1 else 0.0
        ts = settling_time(t, pos[b], SETTLING_TOL)
        m["settling_time_s"] = float(horizon if not math.isfinite(ts) else ts)  # not settled: the horizon
        m["settled"] = float(math.isfinite(ts))
        m["residual_error_m"] = float(np.sqrt(np.mean(pos[b, late] ** 2)))
        m["total_variation"] = float(np.abs(np.diff(u[b], axis=0)).sum(axis=(0, 2)).mean() / horizon) if T > 1 else 0.0
        m["saturation_fraction"] = float((np.abs(a[b]) >= SAT_LEVEL).any(axis=(1, 2)).mean())
        m["diverged"] = float(bool(r["diverged"][b]))
        m["cost"] = comparison_cost(m)
        if "u_applied" in r:  # the same terms on the input the robot receives (after saturation, lag, gain error)
            ua = r["u_applied"][b]
            app = {"iae": m["iae"], "energy": float(np.einsum("tni,tni->tn", ua, ua).mean(axis=1).sum() * dt),
                   "chattering": float(np.mean(chattering_index(ua, dt))) if T > 1 else 0.0}
            m["energy_applied"], m["chattering_applied"] = app["energy"], app["chattering"]
            m["cost_applied"] = comparison_cost(app)
        if "contacts" in r:  # the env checks collisions: the safety term (module doc)
            _safety(m, r, b, T, dt)
        m["seed"] = int(r["seeds"][b]) if "seeds" in r else b
        out.append(m)
    return out


def _safety(m: Dict[str, float], r: Mapping[str, np.ndarray], b: int, T: int, dt: float) -> None:
    """Add the safety keys of episode ``b`` to ``m`` and the safety term to its costs."""
    contact_time = float(r["contacts"][b].sum() * dt)
    lost = float((T - int(r["diverged_step"][b])) * dt) if bool(r["collision_end"][b]) else 0.0
    m["tracking_cost"] = m["cost"]
    m["safety_cost"] = NU_COLLISION * (contact_time + lost)
    m["collisions"] = float(r["collision_onsets"][b])
    m["contact_time_s"] = contact_time
    m["collided"] = float(contact_time > 0 or bool(r["collision_end"][b]))
    for key in ("min_robot_clearance", "min_obstacle_clearance"):
        if key in r:
            m[key + "_m"] = float(r[key][b])
    m["cost"] = m["tracking_cost"] + m["safety_cost"]
    if "cost_applied" in m:
        m["cost_applied"] += m["safety_cost"]


def t_interval(x: Sequence[float], level: float = 0.95):
    """(mean, half-width) of the t-interval; half-width 0 for one sample, nan if empty."""
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    if n == 0:
        return float("nan"), float("nan")
    mean = float(x.mean())
    if n == 1:
        return mean, 0.0
    from scipy.stats import t as student

    hw = float(student.ppf(0.5 + level / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return mean, hw


def welch_interval(a: Sequence[float], b: Sequence[float], level: float = 0.95):
    """(mean(a) − mean(b), half-width) of the Welch two-sample t-interval (unequal
    variances, Welch–Satterthwaite degrees of freedom); nan with fewer than 2 samples in
    either."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    from scipy.stats import t as student

    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se2 = va + vb
    d = float(a.mean() - b.mean())
    if se2 == 0.0:
        return d, 0.0
    dof = se2 ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    return d, float(student.ppf(0.5 + level / 2, dof) * math.sqrt(se2))


def summarize(rows: Sequence[Mapping[str, float]], keys: Optional[Sequence[str]] = None) -> Dict[str, Dict[str, float]]:
    """{metric: {mean, ci95, n}} over episodes (divergence: the rate, with its t-interval);
    ``keys`` default: METRIC_KEYS and the APPLIED_KEYS and SAFETY_KEYS every row has."""
    if keys is None:
        keys = METRIC_KEYS + tuple(k for k in APPLIED_KEYS + SAFETY_KEYS if rows and all(k in r for r in rows))
    out = {}
    for k in keys:
        vals = [float(r[k]) for r in rows]
        mean, hw = t_interval(vals)
        out[k] = {"mean": mean, "ci95": hw, "n": len(vals)}
    return out


# --------------------------------------------------------------------------- shaped reward
class CostReward:
    """Per-step, per-agent density of the comparison cost, for ``reward="cost"``::

        r_i = −(w·‖P_i‖ + λ‖u_i‖² + c·κ·mean_c (u_ic − ū_ic)²)

    w = ``tracking_weight`` (1: the density of J itself; > 1 trades smoothness for
    tracking accuracy in training while J stays the comparison); c =
    ``chattering_weight`` (1: J's density; 0 leaves the chattering term out, an ablation).

    ū an exponential moving average of u (time constant ``tau`` = 0.1 s, a causal
    stand-in for the 0.2 s centred average of the chattering index).  The index is an
    RMS, so its per-step density is the linearisation at the baseline's value
    C₀ = 0.11: κ = μ / (2·C₀·horizon).  Summed over an episode (× dt) the reward is
    ≈ −J up to that linearisation."""

    C0 = 0.110

    def __init__(self, batch: int, n: int, input_dim: int, dt: float, horizon: float, tau: float = 0.1,
                 tracking_weight: float = 1.0, chattering_weight: float = 1.0):
        if not (math.isfinite(tracking_weight) and tracking_weight > 0):
            raise ValueError(f"tracking_weight must be finite and > 0, got {tracking_weight!r}")
        if not (math.isfinite(chattering_weight) and chattering_weight >= 0):
            raise ValueError(f"chattering_weight must be finite and >= 0, got {chattering_weight!r}")
        self.tracking_weight = float(tracking_weight)
        self.chattering_weight = float(chattering_weight)
        self.beta = 1.0 - math.exp(-dt / tau)
        self.kappa = self.chattering_weight * MU_CHATTER / (2.0 * self.C0 * horizon)
        self.ema = np.zeros((batch, n, input_dim))
        self.fresh = np.ones(batch, dtype=bool)

    def step_bound(self, divergence_radius: float, input_scale) -> float:
        """c̄: the largest per-step, per-agent cost of a team that has not diverged, for
        any policy: w·R + λ Σ_c s_c² + κ · mean_c (2 s_c)² with ‖P_i‖ ≤ R and the
        normalised command in [−1, 1] (|u_c| ≤ s_c; |u − ū| ≤ 2 s_c)."""
        s = np.asarray(input_scale, dtype=np.float64).reshape(-1)
        return float(self.tracking_weight * float(divergence_radius) + LAMBDA_ENERGY * np.sum(s**2)
                     + self.kappa * np.mean((2 * s) ** 2))

    def reset(self, ids=None):
        if ids is None:
            self.fresh[:] = True
        else:
            self.fresh[np.asarray(ids)] = True

    def __call__(self, pos_err: np.ndarray, u: np.ndarray) -> np.ndarray:
        """pos_err (B,N) after the step, u (B,N,I) commanded physical input of the step."""
        if self.fresh.any():
            self.ema[self.fresh] = u[self.fresh]
            self.fresh[:] = False
        self.ema = self.ema + self.beta * (u - self.ema)
        dev = np.mean((u - self.ema) ** 2, axis=-1)
        return -(self.tracking_weight * pos_err + LAMBDA_ENERGY * np.einsum("bni,bni->bn", u, u) + self.kappa * dev)
