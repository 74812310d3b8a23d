"""Typed, validated configurations of the two envs.

Every option is a dataclass field; ``from_options`` rejects unknown names, and
``__post_init__`` resolves names (``topology="paper"``, ``reference="circle"`` …) into
objects and checks every number, so a bad configuration fails at construction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Union

import numpy as np

from ._validation import build_dataclass, check_seed, positive, positive_int
from .channels import GraphSchedule
from .conditions import (ActuatorConfig, CollisionConfig, LinkConfig, MismatchConfig, ObstacleConfig, SensingConfig, SwitchingConfig,
                         check_hmas_reference_feasible, check_reference_feasible, make_collision, make_obstacles, resolve_conditions)
from .disturbances import Disturbance, make_disturbance
from .model_table import get_model
from .threads import check_num_threads
from .references import HMASReference, WMRReference, formation_offsets, make_hmas_reference, make_wmr_reference
from .topology import Topology

__all__ = ["TeamConfig", "WMRConfig", "HMASConfig", "make_topology", "check_leader_access", "LEADER_ACCESS", "LIMITS"]

#: Who receives the leader's / host's packet: every follower, or only the pinned ones
#: (b_i > 0 in the active graph); ``docs/conditions.md#leader-access``.
LEADER_ACCESS = ("broadcast", "pinned")


def check_leader_access(value) -> str:
    """``value`` if it is one of :data:`LEADER_ACCESS`; an error naming the option otherwise."""
    if not isinstance(value, str):
        raise TypeError(f"leader_access must be one of {LEADER_ACCESS}, got {type(value).__name__} {value!r}")
    if value not in LEADER_ACCESS:
        raise ValueError(f"leader_access must be one of {LEADER_ACCESS}, got {value!r}")
    return value

#: Upper bounds of the numeric options (inclusive).  They keep what an option puts into
#: an observation (weights, messages, positions up to the divergence radius) inside the
#: float32 range and every buffer the simulation allocates within reach; see
#: ``docs/reliability.md``.  The scales are far beyond physical use on purpose: the
#: fixed-time studies run with inputs of 1e12 and messages of 1e15.
LIMITS = {
    "n_followers": 1_000_000,
    "dt": 100.0,
    "substeps": 1000,
    "max_cycles": 100_000_000,
    "message_dim": 64,
    "message_bound": 1e30,
    "formation_scale": 1e20,
    "order": 10,
    "dim": 16,
    "max_angular_accel": 1e20,
    "max_linear_accel": 1e20,
    "max_input": 1e20,
    "disturbance_amplitude": 1e20,
    "init_position_spread": 1e20,
    "init_spread": 1e20,
    "divergence_radius": 1e30,
    "w_position": 1e20,
    "w_heading": 1e20,
    "w_derivatives": 1e20,
    "w_effort": 1e20,
    "robot_radius": 1e6,
}

#: Largest magnitude of an explicit initial state component.
MAX_STATE = 1e30


def make_topology(spec, n: Optional[int], seed: int = 0) -> Topology:
    """A ``Topology`` from a preset name (``paper``, ``chain``, ``ring``, ``random``) or
    an instance; presets other than ``paper`` need ``n_followers``."""
    if isinstance(spec, Topology):
        if n is not None and positive_int("n_followers", n) != spec.n:
            raise ValueError(f"n_followers={n} contradicts the given topology with {spec.n} followers")
        return spec
    if not isinstance(spec, str):
        hint = " (build one with Topology(A, b) or Topology.from_adjacency(A, b))" if hasattr(spec, "shape") or isinstance(spec, (list, tuple)) else ""
        raise TypeError(f"topology must be 'paper', 'chain', 'ring', 'random' or a Topology, got {type(spec).__name__}{hint}")
    if n is not None:
        n = positive_int("n_followers", n, maximum=LIMITS["n_followers"])
    if spec == "paper":
        if n not in (None, 3):
            raise ValueError(f"the paper topology has 3 followers, got n_followers={n}")
        return Topology.paper()
    if spec in ("chain", "ring", "random"):
        n = 3 if n is None else n
        if spec == "random":
            return Topology.random(n, seed=check_seed("graph_seed", seed, allow_none=False))
        return getattr(Topology, spec)(n)
    raise ValueError(f"topology must be 'paper', 'chain', 'ring', 'random' or a Topology, got {spec!r}")


@dataclass
class TeamConfig:
    """Options every robot model shares (a model's configuration subclasses it and
    calls ``_validate_common`` in ``__post_init__``).  ``model_name`` names the
    registered robot model the configuration belongs to."""

    model_name = ""  # class attribute, not a field

    topology: Union[str, Topology] = "paper"
    n_followers: Optional[int] = None
    graph_seed: int = 0
    formation: Any = "polygon"
    formation_scale: float = 0.35
    dt: float = 0.01
    substeps: int = 2
    max_cycles: int = 2000
    message_dim: int = 0
    message_bound: float = 100.0
    team_reward: bool = False
    render_mode: Optional[str] = None
    scenario: str = "ideal"
    links: Union[None, dict, LinkConfig] = None
    leader_link: Union[None, dict, LinkConfig] = None
    switching: Union[None, dict, SwitchingConfig] = None
    actuators: Union[None, dict, ActuatorConfig] = None
    sensing: Union[None, dict, SensingConfig] = None
    mismatch: Union[None, dict, MismatchConfig] = None
    leader_access: str = "broadcast"
    robot_radius: float = 0.0
    obstacles: Union[None, list, dict, ObstacleConfig] = None
    collision: Union[None, dict, CollisionConfig] = None
    num_threads: Optional[int] = None

    @property
    def collision_checking(self) -> bool:
        """Whether the core checks collisions: ``robot_radius`` > 0 or obstacles."""
        return self.robot_radius > 0 or self.obstacles is not None

    def _validate_common(self, dim: int):
        self.graph_seed = check_seed("graph_seed", self.graph_seed, allow_none=False)
        self.num_threads = check_num_threads(self.num_threads)
        self.topology = make_topology(self.topology, self.n_followers, self.graph_seed)
        self.n_followers = self.topology.n
        self.dt = positive("dt", self.dt, maximum=LIMITS["dt"])
        self.substeps = positive_int("substeps", self.substeps, maximum=LIMITS["substeps"])
        self.max_cycles = positive_int("max_cycles", self.max_cycles, maximum=LIMITS["max_cycles"])
        self.message_dim = positive_int("message_dim", self.message_dim, minimum=0, maximum=LIMITS["message_dim"])
        self.message_bound = positive("message_bound", self.message_bound, maximum=LIMITS["message_bound"])
        if not isinstance(self.team_reward, (bool, np.bool_)):
            raise TypeError(f"team_reward must be True or False, got {self.team_reward!r}")
        self.team_reward = bool(self.team_reward)
        if not isinstance(self.scenario, str):
            raise TypeError(f"scenario must be a string, got {self.scenario!r}")
        self.leader_access = check_leader_access(self.leader_access)
        self.formation_scale = positive("formation_scale", self.formation_scale, allow_zero=True, maximum=LIMITS["formation_scale"])
        self.offsets = formation_offsets(self.formation, self.topology.n, self.formation_scale, dim)
        if self.render_mode is not None and (not isinstance(self.render_mode, str) or self.render_mode not in ("rgb_array", "human")):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {self.render_mode!r}")
        model = get_model(self.model_name)
        resolve_conditions(self, model)
        collision_given = self.collision is not None
        self.robot_radius = positive("robot_radius", self.robot_radius, allow_zero=True, maximum=LIMITS["robot_radius"])
        self.obstacles = make_obstacles(self.obstacles)
        self.collision = make_collision(self.collision)
        if not model.bodies and (self.collision_checking or collision_given):
            raise ValueError(f"robot_radius, obstacles and collision apply to robots with bodies in the plane (the WMR env), "
                             f"not to the {model.name!r} model")
        if self.switching is None:
            self.schedule = GraphSchedule.single(self.topology)
        else:
            self.schedule = GraphSchedule.from_config(
                self.switching, self.topology.n, lambda spec: make_topology(spec, self.topology.n, self.graph_seed), self.dt
            )

    @classmethod
    def from_options(cls, **options):
        return build_dataclass(cls, options, cls.__name__)


@dataclass
class WMRConfig(TeamConfig):
    """Options of ``wmr_formation_v0`` (see the env docstring for their meaning)."""

    model_name = "wmr"

    reference: Union[str, WMRReference] = "circle"
    disturbance: Union[str, Disturbance] = "multisine"
    max_angular_accel: float = 10.0
    max_linear_accel: float = 5.0
    init_position_spread: float = 0.25
    init_heading_spread: float = 0.6
    w_position: float = 1.0
    w_heading: float = 0.2
    w_effort: float = 0.01
    divergence_radius: float = 5.0

    def __post_init__(self):
        self._validate_common(2)
        self.reference = make_wmr_reference(self.reference)
        self.disturbance = make_disturbance(self.disturbance)
        for f in ("max_angular_accel", "max_linear_accel", "divergence_radius"):
            setattr(self, f, positive(f, getattr(self, f), maximum=LIMITS[f]))
        for f in ("init_position_spread", "init_heading_spread", "w_position", "w_heading", "w_effort"):
            setattr(self, f, positive(f, getattr(self, f), allow_zero=True, maximum=LIMITS.get(f)))
        if self.init_heading_spread > math.pi:
            raise ValueError(f"init_heading_spread must be <= pi, got {self.init_heading_spread}")
        check_reference_feasible(self, self.reference, 2)
        if self.collision_checking:
            from .collisions import check_collision_geometry

            check_collision_geometry(self)


@dataclass
class HMASConfig(TeamConfig):
    """Options of ``hmas_formation_v0`` (see the env docstring for their meaning)."""

    model_name = "hmas"

    order: int = 3
    dim: int = 2
    reference: Union[str, HMASReference] = "sinusoid"
    disturbance: Union[str, Disturbance] = "multisine"
    disturbance_amplitude: float = 0.5
    max_input: float = 50.0
    init_spread: float = 1.0
    w_position: float = 1.0
    w_derivatives: float = 0.1
    w_effort: float = 0.01
    divergence_radius: float = 1e9

    def __post_init__(self):
        self.order = positive_int("order", self.order, maximum=LIMITS["order"])
        self.dim = positive_int("dim", self.dim, maximum=LIMITS["dim"])
        self._validate_common(self.dim)
        self.reference = make_hmas_reference(self.reference)
        self.disturbance_amplitude = positive("disturbance_amplitude", self.disturbance_amplitude, allow_zero=True, maximum=LIMITS["disturbance_amplitude"])
        self.disturbance = make_disturbance(self.disturbance, default_amplitude=self.disturbance_amplitude)
        for f in ("max_input", "divergence_radius"):
            setattr(self, f, positive(f, getattr(self, f), maximum=LIMITS[f]))
        for f in ("init_spread", "w_position", "w_derivatives", "w_effort"):
            setattr(self, f, positive(f, getattr(self, f), allow_zero=True, maximum=LIMITS[f]))
        check_hmas_reference_feasible(self)
