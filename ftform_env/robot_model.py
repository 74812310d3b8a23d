"""The robot-model interface that :class:`ftform_env.simulation.TeamBatch` composes.

A model says everything that differs between robot teams: its configuration class, the
state it keeps, the right-hand side and integration, what an agent measures of itself and
what the leader broadcasts, the observation, the cost and infos, the global state, the
render geometry and what the realistic scenario does to its actuators and sensors.  The
core does everything else (links, delays, losses, graph switching, actuation, noise,
rewards, resets, the batch layout) the same way for every model.

A model is one object (an instance of a :class:`RobotModel` subclass, held by the core as
``core.model``); every method takes the core, whose arrays it reads and writes.  The
attributes the model's :meth:`RobotModel.setup` puts on the core (state arrays such as
``core.x``) are the model's public state.  Methods listed in ``core_methods`` are
reachable on the core as well (``core.tracking_error()`` calls
``model.tracking_error(core)``).

A model writes only what is its own: declared sizes (``inputs``, ``state_name``,
``state_size``, ``own_dim``, ``leader_packet_dim``, ``dist_channels``,
``observation_blocks``), ``agent_rhs`` with its ``parameters``, ``divergence_error`` and
``formation_error`` give the default ``setup``, ``reset``, ``integrate``, ``cost``,
``infos`` and ``state``; a model overrides any of them where it needs more.

Adding a model is one module holding a subclass and one call of
:func:`ftform_env.model_registry.register_model`; ``docs/extending.md`` walks through it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

__all__ = ["Capabilities", "RobotModel"]


@dataclass(frozen=True)
class Capabilities:
    """What a robot model offers the layers above it (agents, baselines, the CLI), so
    that they query the model instead of branching on its name.

    Parameters
    ----------
    laws : tuple of str
        The scripted laws of :mod:`baselines` that have a meaning for the model
        (``"fixed-time"``, ``"linear"``, ``"tracking"``).  ``"fixed-time"`` is also the
        baseline under the residual of ``ftform train``: a model without it trains pure
        RL only (``--pure-rl``).
    tuned_presets : bool
        Whether those laws have named and tuned parameter sets (``baselines/presets``:
        ``fixed_time:tuned`` …, the residual's ``--baseline-params``, ``ftform tune``).
    body_frame : bool
        Whether the observation holds a heading to rotate by, so the residual's
        body-frame features apply (``ftform train --body-frame``): the own block
        ``[P_x, P_y, θ−θ0, ω, v]`` and the ``reference`` block ``[cos θ0, sin θ0, …, v0 (5), …]``.
    leader_prediction : bool
        Whether the held leader packet is a reference state a law may advance over its
        age (the laws' ``leader_prediction`` option).
    qbot_limits : bool
        Whether the QBot 2e limits (wheel speed, accelerations) bind the model's inputs,
        so a law's peak inputs are checked against them (``ftform tune``, the benchmark's
        reference selection); without them every law counts as inside.
    observation_scales : mapping of str to tuple of float
        Typical magnitude of each component of named observation blocks (keys of
        ``core.layout``, in the units of the env doc), by which the residual normalises
        its input; a block not named (or of another size) is scaled by 1.
    """

    laws: Tuple[str, ...] = ()
    tuned_presets: bool = False
    body_frame: bool = False
    leader_prediction: bool = False
    qbot_limits: bool = False
    observation_scales: Mapping[str, Tuple[float, ...]] = field(default_factory=dict)

    def __post_init__(self):
        laws = self.laws
        if isinstance(laws, str) or not all(isinstance(x, str) and x for x in laws):
            raise TypeError(f"Capabilities.laws must be a tuple of law names, got {laws!r}")
        object.__setattr__(self, "laws", tuple(laws))
        for f in ("tuned_presets", "body_frame", "leader_prediction", "qbot_limits"):
            if not isinstance(getattr(self, f), bool):
                raise TypeError(f"Capabilities.{f} must be True or False, got {getattr(self, f)!r}")
        scales = {}
        for k, v in dict(self.observation_scales).items():
            vals = tuple(float(x) for x in np.reshape(v, -1))
            if not isinstance(k, str) or not vals or not all(np.isfinite(x) and x > 0 for x in vals):
                raise ValueError(f"Capabilities.observation_scales[{k!r}] must be finite positive numbers, got {v!r}")
            scales[k] = vals
        object.__setattr__(self, "observation_scales", scales)

    def has_law(self, law: str) -> bool:
        """Whether the scripted ``law`` applies to the model."""
        return law in self.laws

    @property
    def residual(self) -> bool:
        """Whether the residual formulation applies (a fixed-time law to correct)."""
        return "fixed-time" in self.laws


class RobotModel:
    """Base class of a robot model (override every method that raises).

    Class attributes
    ----------------
    name : str
        Short name (``"wmr"``), used for the ``<name>_formation_v0`` module.
    title : str
        CamelCase prefix of the env ids and classes (``"WMR"`` gives
        ``ftform/WMRFormation-v0`` and ``WMRFormationEnv``).
    config_cls : type
        The validated configuration dataclass (a subclass of
        :class:`ftform_env.config.TeamConfig`).
    summary, realistic_summary : str
        One-line descriptions of the env ids; ``realistic_summary=None`` registers no
        ``…Realistic-v0`` id.
    env_doc : str
        The env class docstring (Gymnasium-style markdown).
    wheeled : bool
        Whether ``actuators.max_wheel_speed`` applies.
    bodies : bool
        Whether the robots are bodies in the plane (``robot_radius``, ``obstacles`` and
        ``collision`` apply; the model gives :meth:`body_positions`).
    core_methods : tuple of str
        Model methods that are also reachable on the core.
    agent_rhs : callable or None
        ``agent_rhs(x, u, d, p, out)``: ẋ of one agent, written with component indexing
        (``x[k]``, ``p[k]``) and NumPy functions, so that numba compiles it for one agent
        and NumPy runs it on component-major arrays of all agents; ``p`` is the model's
        parameter vector (:meth:`parameters`; ``agent_rhs(x, u, d, out)`` takes none).  A
        model that integrates with ``core.integrate_agents(x, u, self.agent_rhs)`` (the
        default :meth:`integrate`) gets a compiled integrator on the numba backend
        (:mod:`ftform_env.kernel_factory`) with the rest of its step in NumPy.
    inputs : tuple of str
        What each physical input component means, with its unit (``("a [m/s²]", "δ [rad]")``):
        the default :meth:`input_dim` (its length) and :meth:`input_names`.
    state_name : str
        The core attribute holding the follower state (B, N, S) that the default
        :meth:`setup` allocates and :meth:`reset` and :meth:`integrate` fill and advance
        (``"p"``: ``core.p``).
    state_size, own_dim, leader_packet_dim, dist_channels : int
        For the default :meth:`setup`: S, the own block's width, the leader packet's width
        and the disturbance channels (the measured components are the S state components).
    observation_blocks : tuple of (str, int)
        For the default :meth:`setup`: the model's observation blocks before the
        neighbour slots (``core.declare_observation``); ``observe`` fills them by name
        with ``core.assemble_observation``.
    capabilities : Capabilities
        What the model offers the layers above (scripted laws, presets, body-frame
        features, leader prediction, the QBot limits, observation scales); the default
        offers nothing beyond the env itself: the zero policy and pure RL.
    compiled : :class:`ftform_env.kernels.CompiledStep` or None
        Hand-written kernels of the whole step.  A model with neither ``compiled`` nor
        ``agent_rhs`` runs the NumPy step on every backend (after a one-time notice).  A
        model with kernels also overrides ``kernel_params``, ``info_widths``,
        ``generic_reference_width`` and ``fill_generic_reference``.
    """

    name: str = ""
    title: str = ""
    config_cls: Any = None
    summary: str = ""
    realistic_summary: Optional[str] = None
    env_doc: str = ""
    wheeled: bool = False
    bodies: bool = False
    core_methods: Tuple[str, ...] = ()
    agent_rhs: Any = None
    inputs: Tuple[str, ...] = ()
    state_name: str = ""
    state_size: int = 0
    own_dim: int = 0
    leader_packet_dim: int = 0
    dist_channels: int = 0
    observation_blocks: Tuple[Tuple[str, int], ...] = ()
    compiled: Any = None
    capabilities: Capabilities = Capabilities()

    # ------------------------------------------------------------------ sizes and state
    def input_dim(self, config) -> int:
        """Physical input components per agent (default: the length of ``inputs``)."""
        if not self.inputs:
            raise NotImplementedError(f"{type(self).__name__} declares no inputs: it must override input_dim")
        return len(self.inputs)

    def setup(self, core) -> None:
        """Allocate the model's state on ``core`` and set its sizes: ``layout`` and
        ``obs_dim``, ``packet_dim`` (own block + message), ``leader_packet_dim``,
        ``measured_components``, ``own_dim``, ``dist_channels``, and ``reference`` and
        ``disturbance`` (from the config).

        Default, for a model that declares ``state_name``, ``state_size``, ``own_dim``,
        ``leader_packet_dim``, ``dist_channels`` and ``observation_blocks``: no reference
        object, the config's disturbance, ``core.offsets`` (N, dim) from the formation,
        the zero state ``core.<state_name>`` (B, N, S), every state component measured,
        ``packet_dim = own_dim + message_dim`` and the declared observation layout."""
        if not (self.state_name and self.state_size and self.own_dim and self.observation_blocks):
            raise NotImplementedError(f"{type(self).__name__} declares no state and observation blocks: it must override setup")
        c = core.config
        core.reference, core.disturbance = None, c.disturbance
        core.offsets = np.asarray(c.offsets, dtype=np.float64)
        setattr(core, self.state_name, np.zeros((core.batch, core.n, int(self.state_size))))
        core.measured_components, core.own_dim = int(self.state_size), int(self.own_dim)
        core.leader_packet_dim, core.dist_channels = int(self.leader_packet_dim), int(self.dist_channels)
        core.packet_dim = core.own_dim + core.message_dim
        core.declare_observation(self.observation_blocks)

    def input_scale(self, core) -> np.ndarray:
        """Physical value of action +1 for each input component, (input_dim,)."""
        raise NotImplementedError

    def input_names(self, config) -> Tuple[str, ...]:
        """What each physical input component means, with its unit (``"u1 [rad/s²]"``),
        for messages and tables; default ``inputs``, else ``u0, u1, …``."""
        if self.inputs:
            return tuple(self.inputs)
        return tuple(f"u{k}" for k in range(self.input_dim(config)))

    def default_options(self, options: Mapping[str, Any]) -> Dict[str, Any]:
        """Env options the project's experiments (``ftform train``, ``compare``, ``tune``)
        use for this model unless the user's ``options`` set them; default none."""
        return {}

    def reward_bound(self, config, input_dim: int) -> Optional[float]:
        """The largest per-step cost (minus the env reward) of an agent of a team that
        has not diverged, for any action in [−1, 1]; None where the reward has no such
        bound (a divergence penalty on the env reward then needs the cost reward)."""
        return None

    def parameters(self, config) -> np.ndarray:
        """The model's parameter vector, read by ``agent_rhs`` as ``p`` (a wheelbase, a
        mass …), from the validated ``config``; it is ``core.parameters``.  Default: none."""
        return np.zeros(0)

    def sensing_vectors(self, core) -> Tuple[np.ndarray, np.ndarray]:
        """Noise and bias standard deviations per measured component."""
        return core.config.sensing.vectors(core.measured_components)

    def initial_state(self, core, rng: np.random.Generator) -> np.ndarray:
        """One team's initial state drawn from ``rng`` (its shape is the shape of the
        ``initial_state`` reset option)."""
        raise NotImplementedError

    def reset(self, core, ids: np.ndarray, streams: Sequence, initial_states) -> None:
        """Reset the model state of teams ``ids``; draw each team's disturbance with
        ``core.draw_disturbance(b, streams[j].disturbance, core.dist_channels)``.

        Default: each team's state ``core.<state_name>[b]`` is the given initial state or
        :meth:`initial_state` drawn from its ``init`` stream, then its disturbance."""
        if not self.state_name:
            raise NotImplementedError(f"{type(self).__name__} sets no state_name: it must override reset")
        x = getattr(core, self.state_name)
        for j, (b, st) in enumerate(zip(ids, streams)):
            given = None if initial_states is None else initial_states[j]
            x[b] = self.initial_state(core, st.init) if given is None else given
            core.draw_disturbance(b, st.disturbance, core.dist_channels)

    # ------------------------------------------------------------------ dynamics
    def integrate(self, core, u: np.ndarray) -> np.ndarray:
        """Advance the state over one control period with the applied input ``u``
        (B, N, input_dim) held; returns diverged (B,) bool.  A diverged team keeps its
        last finite state.

        Default: ``core.integrate_agents`` of ``core.<state_name>`` with ``agent_rhs``, then
        ``core.keep_finite`` with :meth:`divergence_error` of the new state."""
        if self.agent_rhs is None or not self.state_name:
            raise NotImplementedError(f"{type(self).__name__} has no agent_rhs and state_name: it must override integrate")
        x = core.integrate_agents(getattr(core, self.state_name), u, self.agent_rhs)
        return core.keep_finite(self.state_name, x, self.divergence_error(core, x))

    def divergence_error(self, core, x_new: np.ndarray) -> Optional[np.ndarray]:
        """(B, N, k) error of the state ``x_new`` reached at ``core.t + dt`` whose length
        beyond ``config.divergence_radius`` ends the episode (the default
        :meth:`integrate`); None: only a non-finite state does."""
        return None

    # ------------------------------------------------------------------ information
    def leader_packet(self, core) -> np.ndarray:
        """(B, 1, leader_packet_dim): what the leader / host broadcasts now."""
        raise NotImplementedError

    def own_block(self, core, leader_received: np.ndarray) -> np.ndarray:
        """(B, N, own_dim): each agent's measured own block given the leader data it holds."""
        raise NotImplementedError

    def observe(self, core) -> np.ndarray:
        """(B, N, obs_dim) observations of the current step (float64)."""
        raise NotImplementedError

    def cost(self, core, u_norm: np.ndarray) -> np.ndarray:
        """(B, N) per-step cost of the current state and the normalised input.

        Default: w_position·‖e_i‖ + w_effort·‖u_i‖² with e_i the model's
        ``formation_error(core)`` and the weights the config's ``w_position`` and ``w_effort``."""
        c = core.config
        if getattr(self, "formation_error", None) is None or not hasattr(c, "w_position") or not hasattr(c, "w_effort"):
            raise NotImplementedError(f"{type(self).__name__} has no formation_error and weights: it must override cost")
        e = self.formation_error(core)
        return c.w_position * np.linalg.norm(e, axis=-1) + c.w_effort * np.einsum("bnk,bnk->bn", u_norm, u_norm)

    def infos(self, core, diverged: np.ndarray, rewards: np.ndarray) -> Dict[str, np.ndarray]:
        """Per-agent info arrays with leading axes (B, N).

        Default: ``core.standard_infos`` with the model's ``tracking_error(core)`` (or, without
        one, its ``formation_error(core)``) and its ``formation_error(core)``."""
        fe = getattr(self, "formation_error", None)
        te = getattr(self, "tracking_error", fe)
        if te is None:
            raise NotImplementedError(f"{type(self).__name__} has no formation_error: it must override infos")
        e = te(core)
        return core.standard_infos(diverged, rewards, e, None if te is fe else fe(core))

    def state(self, core) -> np.ndarray:
        """(B, S) global state for centralised critics.

        Default: ``core.<state_name>`` flattened per team, the leader packet
        (``leader_packet(core)``) and the time."""
        if not self.state_name:
            raise NotImplementedError(f"{type(self).__name__} sets no state_name: it must override state")
        x = getattr(core, self.state_name)
        return np.concatenate([x.reshape(core.batch, -1), self.leader_packet(core)[:, 0], core.t[:, None]], axis=1)

    # ------------------------------------------------------------------ scenario and rendering
    def realistic_plant(self, config, qbot: Dict[str, Any]) -> Dict[str, Any]:
        """``actuators`` and ``sensing`` of the ``qbot_realistic`` scenario for this model
        (:class:`~ftform_env.conditions.ActuatorConfig`,
        :class:`~ftform_env.conditions.SensingConfig`), given the QBot 2e constants."""
        raise NotImplementedError

    def body_positions(self, core) -> np.ndarray:
        """(B, N, 2) true positions of the robots in the plane (models with ``bodies``)."""
        raise NotImplementedError

    def render_geometry(self, core, team: int = 0) -> Dict[str, Any]:
        """One team in the plane: ``positions`` (N, 2), ``headings`` (N,) or None,
        ``leader`` (2,), ``leader_heading`` or None, ``slots`` (N, 2)."""
        raise NotImplementedError

    def control_spec_fields(self, core) -> Dict[str, Any]:
        """Model-specific fields of the :class:`~ftform_env.control_spec.ControlSpec`
        (``omega0_min``, ``order``, ``dim``); None where they do not apply."""
        return {}

    def __repr__(self) -> str:
        return f"<robot model {self.name!r}>"

    # ------------------------------------------------------------------ compiled path
    def kernel_params(self, core, fp: list, ip: np.ndarray) -> None:
        """Append the model's parameters (weights, offsets, reference) to the packed
        float list ``fp`` and set its slots of the integer vector ``ip``."""
        raise NotImplementedError

    def info_widths(self, core) -> Tuple[int, ...]:
        """Trailing width of each info array the kernel writes (0: shape (B, N))."""
        raise NotImplementedError

    def generic_reference_width(self, core) -> int:
        """Per-team width of the reference inputs of a reference the kernels do not know."""
        raise NotImplementedError

    def fill_generic_reference(self, core, times, t_new) -> None:
        """Evaluate such a reference at the coming step's stage ``times`` into ``core._krpar``."""
        raise NotImplementedError
