"""The WMR robot model: a team of disturbed unicycles tracking a virtual leader (§4).

State per team: followers ``(N, 5)`` = [x, y, θ, ω, v] (eq 14), leader pose
``(3,)`` = [x0, y0, θ0] (eq 15) with ω0(t), v0(t) from the reference.  Follower i's
desired slot is the leader translated by δ_i (eq 16): p_i* = p0 + δ_i, heading θ0.
"""
from __future__ import annotations

import math
from typing import Dict

import numpy as np

from . import kernels as _kernels
from .config import WMRConfig
from .dynamics import leader_rhs, rk4, wmr_rhs
from .kernels import CompiledStep
from .robot_model import Capabilities, RobotModel
from .simulation import TeamBatch

__all__ = ["PAPER_EXPERIMENT", "OWN_SCALE", "WMR", "WMRModel", "WMRBatch", "wrap", "wmr_observation_layout"]

STATE_DIM = 5
_START_DRAWS = 1000  # redraws of a start whose robots overlap (robot_radius > 0)
REF_KEYS = ("omega0", "domega0", "ddomega0", "v0", "dv0")
#: The env options of the paper's experiment (§5): 3 followers on the paper graph,
#: triangle, 0.4 m circle, multi-sine disturbances, message_dim = 2 (the fixed-time
#: baseline shares u_j + d̂_j in distributed mode); what the project's experiments
#: (``ftform train`` / ``compare`` / ``tune``) run unless told otherwise.
PAPER_EXPERIMENT = dict(topology="paper", formation="triangle", reference="circle", disturbance="multisine", message_dim=2)
#: typical magnitudes of the own observation block [P_x, P_y, θ−θ0, ω, v] (m, m, rad, rad/s, m/s)
OWN_SCALE = (0.25, 0.25, 0.6, 1.0, 0.5)


#: the env class docstring (Gymnasium-style), given to the generated env class
ENV_DOC = r"""
## Description

N unicycle robots with dynamic extension (eq 14) track a virtual leader (eq 15) in
a formation: follower i's slot is the leader's position shifted by a constant
world-frame offset δ_i (eq 16), with the leader's heading.  Followers talk over a
directed graph (a_ij = 1 when i receives from j) with leader pinning b_i.  Who
receives the host's leader packet (pose [x0, y0, θ0] and the reference's rates ω0,
v0 and derivatives) is the option ``leader_access``:

| ``leader_access``       | who holds the leader packet                                    |
|-------------------------|----------------------------------------------------------------|
| ``"broadcast"`` (default) | every follower, as in the paper's experiment (a central host with motion capture), because its error transformation (17)–(19) and law (26) need the leader at every follower; the graph then carries no leader information |
| ``"pinned"``            | only the followers with b_i > 0 in the current graph; the others learn of the leader only through their in-neighbours' packets (neighbour slots), over the links' delays and losses |

Bounded disturbances d_i1 (rad/s²) and d_i2 (m/s²) act on the angular and linear
accelerations.

Agents: ``follower_0 … follower_{N-1}`` (the paper's followers 1 … N).

## Action space

``Box(-1, 1, (2 + message_dim,), float32)`` per agent; values outside are clipped.

| Num | Action                        | Physical value                          |
|-----|-------------------------------|-----------------------------------------|
| 0   | u_i1, angular acceleration    | a·``max_angular_accel`` rad/s² (10)     |
| 1   | u_i2, linear acceleration     | a·``max_linear_accel`` m/s² (5)         |
| 2…  | message to out-neighbours     | in [−``message_bound``, ``message_bound``] |

With ``message_dim = 0`` (default) the action is the plain physical input.  A
message sent at step t appears in the out-neighbours' observations at step t + 1
(the fixed-time baseline shares u_j + d̂_j this way; it needs ``message_dim=2``).

## Observation space

``Box(-inf, inf, (14 + P + K·(7 + message_dim) + 3·S,), float32)``, K = max in-degree
over the graph schedule (same size for every agent; unused neighbour slots are all
zero), P = 0 under broadcast access and 2 under pinned access (``leader_position``),
S = ``obstacles.sensed`` with obstacles and 0 without (the default layout has no
``obstacles`` slice).
``env.observation_layout`` gives the slices by name.

| Slice        | Component                                             | Unit      |
|--------------|-------------------------------------------------------|-----------|
| own 0–1      | broadcast: P_i = p_i − p0 − δ_i (world-frame slot error, eq 16); pinned access: p_i − δ_i | m |
| own 2        | broadcast: θ_i − θ0; pinned access: θ_i; wrapped to [−π, π) | rad  |
| own 3–4      | ω_i, v_i                                              | rad/s, m/s|
| reference 0–1| cos θ0, sin θ0 (pinned access, b_i = 0: 0, 0)         |           |
| reference 2–4| ω0, ω̇0, ω̈0 (pinned access, b_i = 0: 0)                | rad/s, /s², /s³ |
| reference 5–6| v0, v̇0 (pinned access, b_i = 0: 0)                    | m/s, m/s² |
| pinned       | b_i of the current graph (> 0: follower i is pinned)  |           |
| leader_age   | age of the held leader packet, ≥ 0; −1 = none (pinned access, b_i = 0) | steps |
| leader_position | pinned access only: x0, y0 as held (b_i = 0: 0, 0); absent (width 0) under broadcast | m |
| neighbor k   | in-neighbour j's own block (5), its last message      |           |
|              | (message_dim), a_ij of the current graph, age         | –, steps  |
| obstacles s  | with ``obstacles`` only, last: the s-th nearest obstacle c_k − p_i (world frame, from the measured position) and its clearance ‖c_k − p_i‖ − r_k − ``robot_radius``; zeros where there are fewer than S obstacles or one is beyond ``obstacles.sensing_range`` | m, m, m |

Neighbour slots follow the in-neighbours of the current graph in ascending j.
Nothing of a follower that is not an in-neighbour of i enters i's observation.
Own blocks are *measured* (sensor noise and bias of ``sensing``); under broadcast
access they are relative to the leader packet the agent holds, under pinned access
they are world-frame for every follower, so that no leader data enters an own or a
neighbour block and the leader reaches an unpinned follower only through message
components (a relay needs ``message_dim`` > 0); neighbour blocks are what j sent, ``age``
control steps ago (0 with ideal links: j's block of this step, its message of the
previous step).

## Non-ideal conditions (``docs/conditions.md``)

``scenario="ideal"`` (default, the paper's assumptions) or ``"qbot_realistic"``
(also the id ``ftform/WMRFormationRealistic-v0``) sets: ``links`` / ``leader_link``
(delay in steps, random delay, Bernoulli / Gilbert–Elliott loss; the host's
leader packet reaches each follower that holds it over a leader link),
``switching`` (graph schedule, time-triggered or random dwell), ``actuators`` (lag,
saturation of the applied accelerations, QBot 2e wheel-speed limit), ``sensing``
(noise and bias on [x, y, θ, ω, v]) and ``mismatch`` (gain error, disturbance beyond
its declared bound).  Each takes a dataclass or a dict that overrides the scenario
field by field.  The reward always uses the true state.

## Rewards

r_i = −(w_position·‖P_i‖ + w_heading·|θ_i − θ0| + w_effort·‖a_i[:2]‖²) with
defaults (1 m⁻¹, 0.2 rad⁻¹, 0.01), a_i the clipped normalised input;
``team_reward=True`` gives every agent the team mean (also in ``info["team_reward"]``).
With collision checking (``robot_radius`` > 0 or ``obstacles``) and
``collision={"rule": "penalty"}`` (the default rule), r_i loses ``collision.weight``
(1) per contact follower i is in (another robot closer than 2·``robot_radius``, an
obstacle closer than its r + ``robot_radius``), before the team mean.

## Starting state

The leader starts at the reference's start pose (the circle: (0.4, 0), heading +y).
Follower i starts uniformly within ``init_position_spread`` (0.25 m) of its slot,
heading θ0 ± ``init_heading_spread`` (0.6 rad), at rest; with ``robot_radius`` > 0 a
draw in which two robots overlap is drawn again.  Drawn obstacles are placed after the
robots, clear of every start.  ``reset(options=
{"initial_state": (N, 5) array})`` sets [x, y, θ, ω, v] explicitly and
``{"disturbance_seed": s}`` redraws only the disturbance.

## Episode end

All agents are truncated together after ``max_cycles`` (2000) control steps of
``dt`` (0.01 s).  If any follower leaves its slot by more than
``divergence_radius`` (5 m) or the state becomes non-finite, all agents terminate
with ``info["diverged"] = 1``; the observation then repeats the last finite state.
With ``collision={"rule": "terminate"}`` all agents terminate at the first contact
(``info["diverged"]`` stays 0; the contact counts tell why).  Obstacles and robots are
not physical: without termination a robot drives through what it touches.

## Infos (per agent, fixed shapes, present at reset)

``tracking_error`` (3,) Kanayama [x_e, y_e, θ_e]; ``formation_error`` (3,)
[P_x, P_y, θ_i − θ0] (true state); ``disturbance`` (2,) true d_i(t);
``commanded_input`` (2,) the clipped action in physical units; ``applied_input`` (2,)
what reached the robot after lag, gain error and saturation; ``diverged``;
``team_reward``.  With collision checking also (true state, m and counts):
``robot_clearance`` min_j ‖p_i − p_j‖ − 2·``robot_radius`` (+inf for one follower),
``obstacle_clearance`` min_k ‖p_i − c_k‖ − r_k − ``robot_radius`` (+inf without
obstacles), ``robot_contacts`` and ``obstacle_contacts`` (how many robots / obstacles
follower i touches).

## Arguments

``topology`` ("paper" | "chain" | "ring" | "random" | Topology), ``n_followers``,
``graph_seed``, ``formation`` ("polygon" | "triangle" | "line" | "wedge" | "none" |
(N, 2) array), ``formation_scale`` (0.35 m), ``reference`` ("circle" | "varying" |
"straight" | WMRReference), ``disturbance`` ("multisine" | "smooth_random" |
"constant" | "none" | Disturbance), ``dt`` (0.01 s), ``substeps`` (2 RK4 steps per
period), ``max_cycles``, ``max_angular_accel``, ``max_linear_accel``,
``message_dim``, ``message_bound``, ``init_position_spread``,
``init_heading_spread``, ``w_position``, ``w_heading``, ``w_effort``,
``team_reward``, ``divergence_radius``, ``render_mode`` (None | "rgb_array" |
"human"), ``scenario``, ``links``, ``leader_link``, ``switching``, ``actuators``,
``sensing``, ``mismatch``, ``leader_access`` ("broadcast" | "pinned"),
``robot_radius`` (0 m: point robots, no collision checking), ``obstacles`` (None | list
of (x, y, r) | dict of ``ftform_env.conditions.ObstacleConfig`` fields: ``fixed``,
``count``, ``radius``, ``along``, ``lateral``, ``on``, ``start_clearance``, ``sensed``,
``sensing_range``), ``collision`` (dict: ``rule`` "penalty" | "terminate", ``weight``),
``num_threads``.  Unknown arguments raise ``TypeError``;
numeric arguments must be real numbers (not strings or booleans) within the bounds of
``ftform_env.config.LIMITS`` (``docs/reliability.md``).

## Threads

``num_threads`` (None | integer 1 … 256, default None) sets how many threads the
compiled step runs on; None defers to the environment variable
``FTFORM_NUM_THREADS`` (an integer or ``auto``), and ``auto`` uses every available
CPU once the batch has at least 2048 agents (B·N) and one thread below that.  The
teams are split into fixed chunks, so results are bit-identical for every count; a
count above the number of chunks (one for this B = 1 env) is capped; the NumPy
backend is serial.  It matters for the batch views (``vector_env(num_envs)``,
``WMRBatch(config, batch)``).  Bad values raise ``TypeError``/``ValueError``.

## Reset and step

``reset(seed=None | int >= 0, options=None | dict)``: known options are checked;
unknown ones warn once per env and are ignored (reset options are advisory).
``step`` takes one real-valued action per live agent; bool, complex or string
actions raise ``TypeError`` naming the agent.

## Rendering

``render_mode="rgb_array"``: ``render()`` returns a 480×480×3 uint8 frame (Pillow) of
the robots, their headings and slots, the leader, the graph, the trails and the
obstacles (grey disks to scale; robots to scale when ``robot_radius`` > 0), in the
colours of ``ftform_env.palette`` (those of the figures).  ``"human"`` shows it in a
pygame window; with no display ``render()`` warns once and returns ``None``.  Both need
the ``render`` extra (``pip install "ftform[render]"``).
"""


def wrap(a: np.ndarray) -> np.ndarray:
    """Angle to [−π, π)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def wmr_observation_layout(max_in_degree: int, message_dim: int, leader_access: str = "broadcast") -> Dict[str, slice]:
    """Named slices of one agent's observation vector (see the env docstring).
    A neighbour slot is [block (5), message (message_dim), a_ij, age].
    ``leader_position`` [x0, y0] has width 2 under ``leader_access="pinned"`` and 0
    under broadcast (where the own block is relative to the leader)."""
    layout, pos = {}, 0
    lp = 2 if leader_access == "pinned" else 0
    for name, size in (("own", 5), ("reference", 7), ("pinned", 1), ("leader_age", 1), ("leader_position", lp)):
        layout[name] = slice(pos, pos + size)
        pos += size
    per = 5 + message_dim + 2
    layout["neighbors"] = slice(pos, pos + max_in_degree * per)
    layout["neighbor_size"] = per  # type: ignore[assignment]
    layout["size"] = pos + max_in_degree * per  # type: ignore[assignment]
    return layout


class WMRModel(RobotModel):
    """The disturbed unicycle with dynamic extension (eq 14) behind a virtual leader (eq 15).

    State on the core: ``x`` (B, N, 5) = [x, y, θ, ω, v] and ``leader`` (B, 3) =
    [x0, y0, θ0]; ``offsets`` (N, 2) are the slots δ_i (eq 16).  The inputs [u1, u2] are
    the angular and linear accelerations.
    """

    name = "wmr"
    title = "WMR"
    config_cls = WMRConfig
    summary = "disturbed unicycle team (eq 14-15) tracking a virtual leader in formation over a directed graph"
    realistic_summary = ("the WMR team with scenario='qbot_realistic': delayed lossy links, switching graph, "
                         "QBot 2e limits, noise, mismatch")
    wheeled = True
    bodies = True
    core_methods = ("reference_rates", "wheel_speeds", "formation_error", "tracking_error")
    env_doc = ENV_DOC
    compiled = CompiledStep("wmr_step", "wmr_observe", ("x", "leader"))
    capabilities = Capabilities(
        laws=("fixed-time", "linear", "tracking"), tuned_presets=True, body_frame=True, leader_prediction=True,
        qbot_limits=True,
        # reference block [cos θ0, sin θ0, ω0, ω̇0, ω̈0, v0, v̇0]: v0 of the circle ~0.5 m/s
        observation_scales={"own": OWN_SCALE, "reference": (1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0)})

    def input_dim(self, config) -> int:
        return 2

    def input_names(self, config):
        return ("u1 angular acceleration [rad/s²]", "u2 linear acceleration [m/s²]")

    def default_options(self, options):
        return dict(PAPER_EXPERIMENT)

    def reward_bound(self, config, input_dim):
        """w_position·R + w_heading·π + w_effort·I (‖P_i‖ ≤ R the divergence radius,
        |θ̃| ≤ π wrapped, ‖a‖² ≤ I)."""
        return float(config.w_position * config.divergence_radius + config.w_heading * np.pi
                     + config.w_effort * input_dim)

    def setup(self, core) -> None:
        c = core.config
        core.reference = c.reference
        core.disturbance = c.disturbance
        core.offsets = np.asarray(c.offsets, dtype=np.float64)  # (N, 2)
        core.layout = wmr_observation_layout(core.K, core.message_dim, c.leader_access)
        core.obs_dim = core.layout["size"]
        core.x = np.zeros((core.batch, core.n, STATE_DIM))
        core.leader = np.tile(np.asarray(core.reference.start_pose, dtype=np.float64), (core.batch, 1))
        core.packet_dim = 5 + core.message_dim
        core.leader_packet_dim = 8
        core.measured_components = STATE_DIM
        core.own_dim = 5
        core.dist_channels = 2
        core._scale = np.array([c.max_angular_accel, c.max_linear_accel])
        act = c.actuators
        core._wheel = None if act.max_wheel_speed is None else (act.max_wheel_speed, act.wheel_base / 2)

    def input_scale(self, core):
        return core._scale

    def realistic_plant(self, config, qbot):
        from .conditions import ActuatorConfig, SensingConfig

        q = qbot
        return dict(actuators=ActuatorConfig(lag=q["lag"], saturation=q["saturation"], max_wheel_speed=q["max_wheel_speed"],
                                             wheel_base=q["wheel_base"]),
                    sensing=SensingConfig(noise_std=q["noise_std"], bias_std=q["bias_std"]))

    # ------------------------------------------------------------------ reset
    def initial_state(self, core, rng: np.random.Generator) -> np.ndarray:
        """Followers near their slots at t = 0 (an irregular polygon): position offset
        uniform in a disk of radius ``init_position_spread``, heading θ0 + U(±spread),
        at rest (ω = v = 0).  With ``robot_radius`` R > 0 a draw in which two robots
        overlap (closer than 2R) is drawn again from the same ``rng``, so a draw without
        overlap is the one of R = 0."""
        c = core.config
        for _ in range(_START_DRAWS):
            s = self._draw_start(core, rng)
            if c.robot_radius == 0 or core.n < 2:
                return s
            d = s[:, None, :2] - s[None, :, :2]
            d = np.einsum("ijk,ijk->ij", d, d) + np.diag(np.full(core.n, np.inf))
            if d.min() > (2 * c.robot_radius) ** 2:
                return s
        raise ValueError(f"robot_radius = {c.robot_radius:g} m: no start without overlapping robots in {_START_DRAWS} draws "
                         f"of init_position_spread = {c.init_position_spread:g} m around the slots; lower one of them")

    def _draw_start(self, core, rng):
        c = core.config
        x0, y0, th0 = core.reference.start_pose
        r = c.init_position_spread * np.sqrt(rng.uniform(size=core.n))
        phi = rng.uniform(0, 2 * np.pi, size=core.n)
        s = np.zeros((core.n, STATE_DIM))
        s[:, 0] = x0 + core.offsets[:, 0] + r * np.cos(phi)
        s[:, 1] = y0 + core.offsets[:, 1] + r * np.sin(phi)
        s[:, 2] = th0 + rng.uniform(-c.init_heading_spread, c.init_heading_spread, size=core.n)
        return s

    def reset(self, core, ids, streams, initial_states):
        for j, (b, st) in enumerate(zip(ids, streams)):
            s = self.initial_state(core, st.init) if initial_states is None or initial_states[j] is None else initial_states[j]
            core.x[b] = s
            core.draw_disturbance(b, st.disturbance, 2)
        core.leader[ids] = np.asarray(core.reference.start_pose, dtype=np.float64)

    # ------------------------------------------------------------------ dynamics
    def reference_rates(self, core, t=None) -> Dict[str, np.ndarray]:
        """ω0, its derivatives, v0 and v̇0 at ``t`` (default: now), each (B,)."""
        return core.reference.rates(core.t if t is None else t)

    def integrate(self, core, u):
        def rhs(t, y):
            x, lead = y
            r = core.reference.rates(t)
            return wmr_rhs(x, u, core.disturbance_at(t)), leader_rhs(lead, r["omega0"], r["v0"])

        h = core.config.dt / core.config.substeps
        x, lead = rk4(rhs, core.t, (core.x, core.leader), h, core.config.substeps)
        if core._wheel is not None:
            x = self.limit_wheel_speeds(core, x)
        p_err = x[..., :2] - lead[:, None, :2] - core.offsets
        bad = ~np.isfinite(x).all(axis=(1, 2)) | ~np.isfinite(lead).all(axis=1)
        bad |= (np.einsum("bnk,bnk->bn", p_err, p_err) > core.config.divergence_radius**2).any(axis=1)
        # A diverged team keeps its last finite state so no NaN/inf ever reaches a learner.
        keep = ~bad
        core.x[keep] = x[keep]
        core.leader[keep] = lead[keep]
        return bad

    def limit_wheel_speeds(self, core, x):
        """Project (ω, v) so that both rim speeds v ± ω·L/2 stay within the limit."""
        vmax, half = core._wheel
        w, v = x[..., 3], x[..., 4]
        right = np.clip(v + w * half, -vmax, vmax)
        left = np.clip(v - w * half, -vmax, vmax)
        x = x.copy()
        x[..., 3] = (right - left) / (2 * half)
        x[..., 4] = (right + left) / 2
        return x

    def wheel_speeds(self, core) -> np.ndarray:
        """(B, N, 2) rim speeds [right, left] = v ± ω·L/2 with the configured wheel base."""
        half = core.config.actuators.wheel_base / 2
        return np.stack([core.x[..., 4] + core.x[..., 3] * half, core.x[..., 4] - core.x[..., 3] * half], axis=-1)

    # ------------------------------------------------------------------ errors
    def formation_error(self, core) -> np.ndarray:
        """World-frame slot error P_i = p_i − p0 − δ_i and heading error θ_i − θ0, (B,N,3)."""
        p = core.x[..., :2] - core.leader[:, None, :2] - core.offsets
        th = wrap(core.x[..., 2] - core.leader[:, None, 2])
        return np.concatenate([p, th[..., None]], axis=-1)

    def tracking_error(self, core) -> np.ndarray:
        """Kanayama errors [x_e, y_e, θ_e] = [R(θ_i)ᵀ(p0 + δ_i − p_i), θ0 − θ_i], (B,N,3)."""
        fe = self.formation_error(core)
        th = core.x[..., 2]
        c, s = np.cos(th), np.sin(th)
        xe = -(c * fe[..., 0] + s * fe[..., 1])
        ye = -(-s * fe[..., 0] + c * fe[..., 1])
        return np.stack([xe, ye, -fe[..., 2]], axis=-1)

    def cost(self, core, u_norm):
        c = core.config
        fe = self.formation_error(core)
        pos = np.sqrt(np.einsum("bnk,bnk->bn", fe[..., :2], fe[..., :2]))
        return c.w_position * pos + c.w_heading * np.abs(fe[..., 2]) + c.w_effort * np.einsum("bnk,bnk->bn", u_norm, u_norm)

    # ------------------------------------------------------------------ observation
    def leader_packet(self, core) -> np.ndarray:
        """The host's broadcast [x0, y0, θ0, ω0, ω̇0, ω̈0, v0, v̇0], (B, 1, 8)."""
        r = self.reference_rates(core)
        return np.concatenate([core.leader, np.stack([r[k] for k in REF_KEYS], axis=-1)], axis=-1)[:, None, :]

    def own_block(self, core, leader_received: np.ndarray) -> np.ndarray:
        """[P_i, θ_i − θ0, ω_i, v_i] (B,N,5) from the measured pose and the leader
        data the agent holds (equal to the true errors under ideal conditions); under
        pinned access the world-frame [p_i − δ_i, wrap(θ_i), ω_i, v_i] of every
        follower, which no leader data enters."""
        x = core.measure(core.x)
        if core.pinned_access:
            p = x[..., :2] - core.offsets
            th = wrap(x[..., 2])
        else:
            p = x[..., :2] - leader_received[..., :2] - core.offsets
            th = wrap(x[..., 2] - leader_received[..., 2])
        return np.concatenate([p, th[..., None], x[..., 3:5]], axis=-1)

    def observe(self, core):
        L = core.leader_received  # (B, N, 8); zero where a follower holds none (pinned access)
        ref = np.concatenate([np.cos(L[..., 2:3]), np.sin(L[..., 2:3]), L[..., 3:8]], axis=-1)
        _, _, _, b = core.current_graph()
        nb = core.neighbor_slots().reshape(core.batch, core.n, -1)
        if not core.pinned_access:
            return np.concatenate([core._own, ref, b[..., None], core.leader_channel.age[..., None], nb], axis=-1)
        ref = np.where(core.leader_heard()[..., None], ref, 0.0)  # cos 0 = 1: zeroed explicitly
        return np.concatenate([core._own, ref, b[..., None], core.leader_age[..., None], L[..., :2], nb], axis=-1)

    def infos(self, core, diverged, rewards):
        b = core.batch
        return {
            "tracking_error": self.tracking_error(core),
            "formation_error": self.formation_error(core),
            "disturbance": core.disturbance_at(core.t),
            "commanded_input": core.commanded.copy(),
            "applied_input": core.applied.copy(),
            "diverged": np.broadcast_to(diverged[:, None], (b, core.n)).astype(np.float64),
            "team_reward": np.broadcast_to(rewards.mean(axis=1, keepdims=True), (b, core.n)).copy(),
        }

    def state(self, core) -> np.ndarray:
        """Global state for centralised critics, (B, 5N + 6): followers' [x, y, θ, ω, v]
        (θ wrapped), leader [x0, y0, θ0 (wrapped)], ω0, v0 and t (the core appends the
        obstacles' [x, y, r] when there are any)."""
        x = core.x.copy()
        x[..., 2] = wrap(x[..., 2])
        r = self.reference_rates(core)
        lead = core.leader.copy()
        lead[:, 2] = wrap(lead[:, 2])
        return np.concatenate([x.reshape(core.batch, -1), lead, r["omega0"][:, None], r["v0"][:, None], core.t[:, None]], axis=1)

    def body_positions(self, core) -> np.ndarray:
        return core.x[..., :2]

    def render_geometry(self, core, team=0):
        b = int(team)
        return dict(positions=core.x[b, :, :2], headings=core.x[b, :, 2], leader=core.leader[b, :2],
                    leader_heading=core.leader[b, 2], slots=core.leader[b, None, :2] + core.offsets)

    def control_spec_fields(self, core):
        return dict(omega0_min=float(core.config.reference.omega0_min))

    # ------------------------------------------------------------------ compiled path
    def info_widths(self, core):
        return (3, 3, 2, core.input_dim, core.input_dim, 0, 0)

    def generic_reference_width(self, core):
        return 5 * (2 * core.config.substeps + 2)

    def kernel_params(self, core, fp, ip):
        from .references import CircleReference, StraightReference, VaryingReference

        K, c = _kernels, core.config
        fp[K.FP_W0], fp[K.FP_W1], fp[K.FP_W2] = c.w_position, c.w_heading, c.w_effort
        if core._wheel is not None:
            vmax, half = core._wheel
            ip[K.IP_WHEEL] = 1
            fp[K.FP_VMAX], fp[K.FP_HALF], fp[K.FP_TWOHALF] = vmax, half, 2 * half
        ip[K.IP_OFF_OFFS] = len(fp)
        fp += core.offsets.reshape(-1).tolist()
        ip[K.IP_OFF_REF] = len(fp)
        ref, kind = core.reference, type(core.reference)
        if kind is CircleReference:
            ip[K.IP_REF] = K.REF_CONST
            fp += [float(ref.omega), float(ref.speed)]
        elif kind is StraightReference:
            ip[K.IP_REF] = K.REF_CONST
            fp += [0.0, float(ref.speed)]
        elif kind is VaryingReference:
            ip[K.IP_REF] = K.REF_VARYING
            wa, wf, va, vf = ref.omega_amp, ref.omega_freq, ref.speed_amp, ref.speed_freq
            fp += [ref.omega_mean, wa, wf, ref.speed_mean, va, vf, math.pi / 3, wa * wf, -wa * wf * wf, va * vf]
        else:
            ip[K.IP_REF] = K.REF_GENERIC

    def fill_generic_reference(self, core, times, t_new):
        for j, tj in enumerate(times + [t_new]):
            r = core.reference.rates(tj)
            for k, key in enumerate(REF_KEYS):
                core._krpar[:, 5 * j + k] = r[key]


#: the registered WMR model
WMR = WMRModel()


def WMRBatch(config: WMRConfig, batch: int = 1) -> TeamBatch:
    """B teams of the WMR model: ``TeamBatch(WMR, config, batch)``."""
    return TeamBatch(WMR, config, batch)
