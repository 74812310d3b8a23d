"""Test-only kinematic bicycles behind a leader on a circle (``docs/extending.md``'s short example).

Follower [x, y, θ, v]: ẋ = v cos θ, ẏ = v sin θ, θ̇ = v tan(δ)/L + d_θ, v̇ = a + d_v (inputs a, δ;
wheelbase L a parameter).  Leader p0(t) = r·(cos ωt, sin ωt); slot p0 + δ_i."""
from dataclasses import dataclass
from typing import Union

import numpy as np

from ftform_env._validation import positive
from ftform_env.config import LIMITS, TeamConfig
from ftform_env.disturbances import Disturbance, make_disturbance
from ftform_env.model_registry import register_model
from ftform_env.robot_model import RobotModel

ENV_DOC = r"""
## Description

N kinematic bicycles track a leader on a circle (``radius``, ``omega``) in formation over a graph.

## Action space

``Box(-1, 1, (2 + message_dim,), float32)``: a × ``max_accel`` [m/s²], δ × ``max_steer`` [rad], message.

## Observation space

| Slice | Component |
|---|---|
| own | measured p_i − δ_i − p0 [m], heading θ [rad], speed v [m/s] |
| leader_velocity, pinned, leader_age | ṗ0 as received [m/s], b_i, its age [steps] |
| neighbor k | in-neighbour j's own block, its message, a_ij, age |

## Rewards, start and end

r_i = −(w_position·‖p_i − δ_i − p0‖ + w_effort·‖a_i‖²).  Start: slot + U(±init_spread), heading
along the circle, at rest.  End: ``max_cycles``, or a position error over ``divergence_radius``.
"""


@dataclass
class BicycleConfig(TeamConfig):
    """Options of the kinematic-bicycle env."""
    model_name = "bicycle"
    wheelbase: float = 0.3
    max_accel: float = 1.0
    max_steer: float = 0.5
    radius: float = 1.0
    omega: float = 0.2
    init_spread: float = 0.2
    disturbance: Union[str, Disturbance] = "multisine"
    w_position: float = 1.0
    w_effort: float = 0.01
    divergence_radius: float = 10.0

    def __post_init__(self):
        self._validate_common(2)
        self.disturbance = make_disturbance(self.disturbance, default_amplitude=0.05)
        for f in ("wheelbase", "max_accel", "max_steer", "radius", "divergence_radius"):
            setattr(self, f, positive(f, getattr(self, f), maximum=LIMITS["divergence_radius"]))
        for f in ("omega", "init_spread", "w_position", "w_effort"):
            setattr(self, f, positive(f, getattr(self, f), allow_zero=True, maximum=LIMITS["w_position"]))


def bicycle_rhs(x, u, d, p, out):
    """[ẋ, ẏ, θ̇, v̇] of one bicycle; p = [L]."""
    out[0] = x[3] * np.cos(x[2])
    out[1] = x[3] * np.sin(x[2])
    out[2] = x[3] * np.tan(u[1]) / p[0] + d[0]
    out[3] = u[0] + d[1]


class BicycleModel(RobotModel):
    """Kinematic bicycles (test-only); the core supplies setup, reset, integrate, cost, infos, state."""
    name, title, config_cls, env_doc = "bicycle", "Bicycle", BicycleConfig, ENV_DOC
    summary = "kinematic bicycles tracking a leader on a circle (test-only model)"
    core_methods, inputs = ("formation_error",), ("a [m/s²]", "δ [rad]")
    agent_rhs, state_name, state_size = staticmethod(bicycle_rhs), "x", 4
    own_dim, leader_packet_dim, dist_channels = 4, 4, 2
    observation_blocks = (("own", 4), ("leader_velocity", 2), ("pinned", 1), ("leader_age", 1))

    def parameters(self, config):
        return np.array([config.wheelbase])

    def input_scale(self, core):
        return np.array([core.config.max_accel, core.config.max_steer])

    def leader(self, core, t):  # p0 (B, 2) and ṗ0 (B, 2) at times t (B,)
        c, a = core.config, core.config.omega * t
        return c.radius * np.stack([np.cos(a), np.sin(a)], -1), c.radius * c.omega * np.stack([-np.sin(a), np.cos(a)], -1)

    def initial_state(self, core, rng):
        p = core.config.radius * np.array([1.0, 0.0]) + core.offsets + rng.uniform(-1, 1, (core.n, 2)) * core.config.init_spread
        return np.concatenate([p, np.full((core.n, 1), np.pi / 2), np.zeros((core.n, 1))], axis=1)

    def divergence_error(self, core, x):
        return x[..., :2] - core.offsets - self.leader(core, core.t + core.config.dt)[0][:, None]

    def formation_error(self, core):
        """p_i − δ_i − p0, (B, N, 2)."""
        return core.x[..., :2] - core.offsets - self.leader(core, core.t)[0][:, None]

    def leader_packet(self, core):
        return np.concatenate(self.leader(core, core.t), axis=-1)[:, None, :]

    def own_block(self, core, leader_received):
        m = core.measure(core.x)
        return np.concatenate([m[..., :2] - core.offsets - leader_received[..., :2], m[..., 2:]], axis=-1)

    def observe(self, core):
        return core.assemble_observation(dict(leader_velocity=core.leader_received[..., 2:4]))  # own, pinned, age: the core's

    def render_geometry(self, core, team=0):
        p0 = self.leader(core, core.t)[0][team]
        return dict(positions=core.x[team, :, :2], headings=core.x[team, :, 2], leader=p0, leader_heading=None,
                    slots=p0[None] + core.offsets)


bicycle_formation_v0 = register_model(BicycleModel())
