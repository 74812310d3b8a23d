"""A test-only robot model: single-integrator point robots behind a leader on a circle.

It is the worked example of ``docs/extending.md``: one module holding the model and its
configuration, and one registration line at the bottom.  ``PointModel`` has no compiled
kernels, so its teams run the NumPy step on every backend; ``FastPointModel`` adds a
per-agent right-hand side, which gives it a generated compiled integrator.

Follower i: ṗ_i = u_i + d_i in the plane (u_i in m/s).  Leader: p0(t) = r·(cos ωt, sin ωt).
Slot: p0 + δ_i.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from ftform_env._validation import positive
from ftform_env.config import LIMITS, TeamConfig
from ftform_env.disturbances import Disturbance, make_disturbance
from ftform_env.dynamics import rk4
from ftform_env.model_registry import register_model
from ftform_env.robot_model import RobotModel

ENV_DOC = r"""
## Description

N single-integrator point robots (ṗ_i = u_i + d_i) track a leader moving on a circle of
radius ``radius`` at angular rate ``omega``, in formation, over a directed graph.

## Action space

``Box(-1, 1, (2 + message_dim,), float32)``: the velocity scaled by ``max_speed`` [m/s],
then a message to out-neighbours.

## Observation space

| Slice      | Component                                          |
|------------|----------------------------------------------------|
| own        | measured p_i − δ_i − p0 (held leader position) [m] |
| leader_velocity | ṗ0 as last received [m/s]                     |
| pinned     | b_i                                                |
| leader_age | age of the held leader message [steps]             |
| neighbor k | in-neighbour j's own block, its message, a_ij, age |

## Rewards

r_i = −(w_position·‖p_i − δ_i − p0‖ + w_effort·‖a_i‖²).

## Starting state

p_i = p0(0) + δ_i + U(±init_spread) per axis.

## Episode end

Truncation after ``max_cycles``; termination if a position error exceeds
``divergence_radius``.

## Arguments

``radius``, ``omega``, ``max_speed``, ``init_spread``, ``disturbance``, ``w_position``,
``w_effort``, ``divergence_radius`` and the common options of ``TeamConfig``.
"""


@dataclass
class PointConfig(TeamConfig):
    """Options of the point-robot env."""

    model_name = "point"

    radius: float = 1.0
    omega: float = 0.2
    max_speed: float = 2.0
    init_spread: float = 0.3
    disturbance: Union[str, Disturbance] = "multisine"
    w_position: float = 1.0
    w_effort: float = 0.01
    divergence_radius: float = 10.0

    def __post_init__(self):
        self._validate_common(2)
        self.disturbance = make_disturbance(self.disturbance, default_amplitude=0.1)
        for f in ("radius", "max_speed", "divergence_radius"):
            setattr(self, f, positive(f, getattr(self, f), maximum=LIMITS["divergence_radius"]))
        for f in ("omega", "init_spread", "w_position", "w_effort"):
            setattr(self, f, positive(f, getattr(self, f), allow_zero=True, maximum=LIMITS["w_position"]))


class PointModel(RobotModel):
    """Single-integrator point robots (test-only)."""

    name = "point"
    title = "Point"
    config_cls = PointConfig
    summary = "single-integrator point robots tracking a leader on a circle (test-only model)"
    realistic_summary = "the point team with scenario='qbot_realistic' (test-only model)"
    env_doc = ENV_DOC
    core_methods = ("leader_position", "formation_error")

    def input_dim(self, config):
        return 2

    # the default setup: state core.p (B, N, 2), every component measured, the observation blocks
    state_name, state_size, own_dim, leader_packet_dim, dist_channels = "p", 2, 2, 4, 2
    observation_blocks = (("own", 2), ("leader_velocity", 2), ("pinned", 1), ("leader_age", 1))

    def input_scale(self, core):
        return np.full(2, core.config.max_speed)

    def realistic_plant(self, config, qbot):
        from ftform_env.conditions import ActuatorConfig, SensingConfig

        return dict(actuators=ActuatorConfig(lag=qbot["lag"], saturation=config.max_speed),
                    sensing=SensingConfig(noise_std=0.005, bias_std=0.0))

    def leader_position(self, core, t=None):
        """p0 (B, 2) and ṗ0 (B, 2) at ``t`` (default: now)."""
        c = core.config
        t = core.t if t is None else t
        a = c.omega * t
        p0 = c.radius * np.stack([np.cos(a), np.sin(a)], axis=-1)
        v0 = c.radius * c.omega * np.stack([-np.sin(a), np.cos(a)], axis=-1)
        return p0, v0

    def initial_state(self, core, rng):
        p0, _ = self.leader_position(core, np.zeros(1))
        return p0[0] + core.offsets + rng.uniform(-1, 1, size=(core.n, 2)) * core.config.init_spread

    def integrate(self, core, u):  # the NumPy RK4 (no agent_rhs: no compiled integrator)
        h = core.config.dt / core.config.substeps
        (p,) = rk4(lambda t, y: (u + core.disturbance_at(t),), core.t, (core.p,), h, core.config.substeps)
        return core.keep_finite("p", p, self.divergence_error(core, p))

    def divergence_error(self, core, p):
        p0, _ = self.leader_position(core, core.t + core.config.dt)
        return p - core.offsets - p0[:, None]

    def formation_error(self, core):
        """p_i − δ_i − p0, (B, N, 2)."""
        p0, _ = self.leader_position(core)
        return core.p - core.offsets - p0[:, None]

    def leader_packet(self, core):
        p0, v0 = self.leader_position(core)
        return np.concatenate([p0, v0], axis=-1)[:, None, :]

    def own_block(self, core, leader_received):
        return core.measure(core.p) - core.offsets - leader_received[..., :2]

    def observe(self, core):
        return core.assemble_observation(dict(leader_velocity=core.leader_received[..., 2:4]))  # own, pinned, age: the core's

    def render_geometry(self, core, team=0):
        p0, _ = self.leader_position(core)
        return dict(positions=core.p[team], headings=None, leader=p0[team], leader_heading=None,
                    slots=p0[team][None] + core.offsets)


def point_rhs(x, u, d, out):
    """ṗ = u + d for one agent (or, component-major, for all)."""
    out[0] = u[0] + d[0]
    out[1] = u[1] + d[1]


@dataclass
class FastPointConfig(PointConfig):
    """Options of the point-robot env with the generated integrator."""

    model_name = "fast_point"


class FastPointModel(PointModel):
    """The point robots with ``agent_rhs``: their integration is compiled."""

    name = "fast_point"
    title = "FastPoint"
    config_cls = FastPointConfig
    realistic_summary = None
    agent_rhs = staticmethod(point_rhs)
    integrate = RobotModel.integrate  # core.integrate_agents with agent_rhs, then the divergence check


point_formation_v0 = register_model(PointModel())
fast_point_formation_v0 = register_model(FastPointModel())
