"""The disturbed wheeled-mobile-robot team (§4 of the paper) as a PettingZoo env."""
from __future__ import annotations

import numpy as np

from ..config import WMRConfig
from ..wmr import WMRBatch
from .parallel import FormationParallelEnv

__all__ = ["WMRFormationEnv"]


class WMRFormationEnv(FormationParallelEnv):
    r"""
    ## Description

    N unicycle robots with dynamic extension (eq 14) track a virtual leader (eq 15) in
    a formation: follower i's slot is the leader's position shifted by a constant
    world-frame offset δ_i (eq 16), with the leader's heading.  Followers talk over a
    directed graph (a_ij = 1 when i receives from j) and only the pinned followers
    (b_i = 1) hear the leader's state; every follower receives the host's broadcast of
    the reference (θ0, ω0, v0 and derivatives), as in the paper's experiment, because
    the error transformation (17)–(19) needs it.  Bounded disturbances d_i1 (rad/s²)
    and d_i2 (m/s²) act on the angular and linear accelerations.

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

    ``Box(-inf, inf, (14 + K·(7 + message_dim),), float32)``, K = max in-degree over the
    graph schedule (same size for every agent; unused neighbour slots are all zero).
    ``env.observation_layout`` gives the slices by name.

    | Slice        | Component                                             | Unit      |
    |--------------|-------------------------------------------------------|-----------|
    | own 0–1      | P_i = p_i − p0 − δ_i (world-frame slot error, eq 16)  | m         |
    | own 2        | θ_i − θ0, wrapped to [−π, π)                          | rad       |
    | own 3–4      | ω_i, v_i                                              | rad/s, m/s|
    | reference 0–1| cos θ0, sin θ0                                        |           |
    | reference 2–4| ω0, ω̇0, ω̈0                                            | rad/s, /s², /s³ |
    | reference 5–6| v0, v̇0                                                | m/s, m/s² |
    | pinned       | b_i of the current graph (1 if follower i hears the leader) |     |
    | leader_age   | age of the held leader broadcast                      | steps     |
    | neighbor k   | in-neighbour j's own block (5), its last message      |           |
    |              | (message_dim), a_ij of the current graph, age         | –, steps  |

    Neighbour slots follow the in-neighbours of the current graph in ascending j.
    Nothing of a follower that is not an in-neighbour of i enters i's observation.
    Own blocks are *measured* (sensor noise and bias of ``sensing``) and relative to
    the leader broadcast the agent holds; neighbour blocks are what j sent, ``age``
    control steps ago (0 with ideal links: j's block of this step, its message of the
    previous step).

    ## Non-ideal conditions (``docs/conditions.md``)

    ``scenario="ideal"`` (default, the paper's assumptions) or ``"qbot_realistic"``
    (also the id ``ftform/WMRFormationRealistic-v0``) sets: ``links`` / ``leader_link``
    (delay in steps, random delay, Bernoulli / Gilbert–Elliott loss; the host's
    broadcast of the reference reaches every follower over a leader link),
    ``switching`` (graph schedule, time-triggered or random dwell), ``actuators`` (lag,
    saturation of the applied accelerations, QBot 2e wheel-speed limit), ``sensing``
    (noise and bias on [x, y, θ, ω, v]) and ``mismatch`` (gain error, disturbance beyond
    its declared bound).  Each takes a dataclass or a dict that overrides the scenario
    field by field.  The reward always uses the true state.

    ## Rewards

    r_i = −(w_position·‖P_i‖ + w_heading·|θ_i − θ0| + w_effort·‖a_i[:2]‖²) with
    defaults (1 m⁻¹, 0.2 rad⁻¹, 0.01), a_i the clipped normalised input;
    ``team_reward=True`` gives every agent the team mean (also in ``info["team_reward"]``).

    ## Starting state

    The leader starts at the reference's start pose (the circle: (0.4, 0), heading +y).
    Follower i starts uniformly within ``init_position_spread`` (0.25 m) of its slot,
    heading θ0 ± ``init_heading_spread`` (0.6 rad), at rest.  ``reset(options=
    {"initial_state": (N, 5) array})`` sets [x, y, θ, ω, v] explicitly and
    ``{"disturbance_seed": s}`` redraws only the disturbance.

    ## Episode end

    All agents are truncated together after ``max_cycles`` (2000) control steps of
    ``dt`` (0.01 s).  If any follower leaves its slot by more than
    ``divergence_radius`` (5 m) or the state becomes non-finite, all agents terminate
    with ``info["diverged"] = 1``; the observation then repeats the last finite state.

    ## Infos (per agent, fixed shapes, present at reset)

    ``tracking_error`` (3,) Kanayama [x_e, y_e, θ_e]; ``formation_error`` (3,)
    [P_x, P_y, θ_i − θ0] (true state); ``disturbance`` (2,) true d_i(t);
    ``commanded_input`` (2,) the clipped action in physical units; ``applied_input`` (2,)
    what reached the robot after lag, gain error and saturation; ``diverged``;
    ``team_reward``.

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
    ``sensing``, ``mismatch``, ``num_threads``.  Unknown arguments raise ``TypeError``;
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
    the robots, their headings and slots, the leader, the graph and the trails, in the
    colours of ``ftform_env.palette`` (those of the figures).  ``"human"`` shows it in a
    pygame window; with no display ``render()`` warns once and returns ``None``.  Both need
    the ``render`` extra (``pip install "ftform[render]"``).
    """

    metadata = {"name": "wmr_formation_v0", "render_modes": ["human", "rgb_array"], "render_fps": 30, "is_parallelizable": True}
    config_cls = WMRConfig
    batch_cls = WMRBatch

    def _render_points(self):
        c = self.core
        return np.concatenate([c.x[0, :, :2], c.leader[0, None, :2]], axis=0)

    def _frame(self):
        from ..render import render_formation

        c = self.core
        trail = np.asarray(self._trail)
        slots = c.leader[0, None, :2] + c.offsets
        return render_formation(
            positions=c.x[0, :, :2], headings=c.x[0, :, 2], leader=c.leader[0, :2], leader_heading=c.leader[0, 2],
            slots=slots, edges=c.topology.edges, pinned=c.topology.pinned,
            trails=trail[:, :-1] if len(trail) > 1 else None, leader_trail=trail[:, -1] if len(trail) > 1 else None,
        )
