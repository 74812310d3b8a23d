"""The batch-first team simulation every robot model runs in.

A ``TeamBatch(model, config, batch)`` simulates B independent teams of N followers in
lock-step.  Actions, observations, rewards and infos are arrays with leading axes
``(B, N)``; the PettingZoo env is the B = 1 view of it.  The robot model
(:class:`ftform_env.robot_model.RobotModel`) gives the state, the dynamics, what each
agent measures and the cost; the core gives links, delays, losses, graph switching,
actuation, sensing, rewards and resets, the same for every model.
"""
from __future__ import annotations

from typing import Dict, NamedTuple, Optional, Sequence

import numpy as np

from . import kernels as _kernels
from . import threads as _threads
from ._validation import check_seed, real_array
from .channels import LinkChannel
from .collisions import make_collisions
from .counter_rng import normal
from .dynamics import rk4

__all__ = ["TeamBatch", "Streams", "spawn_streams"]


class Streams(NamedTuple):
    """A team's independent random streams: initial state, disturbance, conditions
    (link delays/losses, sensor noise and bias, gain errors, switching times)."""

    init: np.random.Generator
    disturbance: np.random.Generator
    conditions: np.random.Generator


def spawn_streams(seed) -> Streams:
    """Independent generators from one seed.

    Separate streams keep the disturbance realisation of a seed identical whatever the
    initial-state or condition options are, so two policies compared on a seed face the
    same d(t), delays, losses and noise.
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(check_seed("seed", seed))
    return Streams(*(np.random.default_rng(c) for c in ss.spawn(3)))


#: order of the per-team keys drawn from the conditions stream at every reset
_KEYS = ("links", "leader_link", "noise", "bias", "gains", "switching")


class TeamBatch:
    """B teams of one robot model.

    Parameters
    ----------
    model : RobotModel
        The robot model (a registered one: ``ftform_env.model_registry.get_model(name)``).
    config : TeamConfig
        A validated configuration of that model (``model.config_cls``).
    batch : int
        Number of teams B >= 1.
    """

    def __init__(self, model, config, batch: int = 1):
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        if model.config_cls is not None and not isinstance(config, model.config_cls):
            raise TypeError(f"the {model.name!r} model needs a {model.config_cls.__name__}, got {type(config).__name__}")
        self.model = model
        self.input_dim = int(model.input_dim(config))
        self.config = config
        self.batch = int(batch)
        self.topology = config.topology
        self.schedule = config.schedule
        self.n = self.topology.n
        self.K = self.schedule.K
        self.message_dim = int(config.message_dim)
        # pinned access: only followers with b_i > 0 in the active graph hold the leader packet
        self.pinned_access = config.leader_access == "pinned"
        self.action_dim = self.input_dim + self.message_dim
        self.t = np.zeros(self.batch)
        self.steps = np.zeros(self.batch, dtype=np.int64)
        self.messages = np.zeros((self.batch, self.n, self.message_dim))
        self.commanded = np.zeros((self.batch, self.n, self.input_dim))
        self.applied = np.zeros((self.batch, self.n, self.input_dim))
        self.last_action = np.zeros((self.batch, self.n, self.action_dim))
        self._backend = _kernels.resolve()
        self._kmod = None  # compiled kernels (ftform_env.kernels_numba) when the backend is numba
        self._kargs = None
        self._comm_stale = False  # the compiled step skipped communicate(): materialise on demand
        self._kobs_valid = False  # the compiled observation kernel reproduces the last step's obs
        self._threads_req = _threads.requested(getattr(config, "num_threads", None))  # None: auto
        self._kthreads = 1
        self._dist = None  # disturbance realisation, dict of (B, N, channels, ...) arrays
        #: the model's parameter vector (``model.parameters(config)``), passed to its ``agent_rhs``
        self.parameters = np.ascontiguousarray(model.parameters(config), dtype=np.float64).reshape(-1)
        model.setup(self)
        # robot bodies and obstacles (robot_radius > 0 or obstacles): None by default
        self.collisions = make_collisions(self)
        if self.collisions is not None:
            self.collisions.extend_layout(self)
        self._setup_conditions()

    def __getattr__(self, name):
        # the model's extra methods (``core_methods``), bound to this core
        if name.startswith("__") or name == "model":
            raise AttributeError(name)
        model = self.__dict__.get("model")
        if model is not None and name in model.core_methods:
            method = getattr(model, name)
            return lambda *args, **kwargs: method(self, *args, **kwargs)
        raise AttributeError(f"{type(self).__name__} of the {getattr(model, 'name', '?')!r} model has no attribute {name!r}")

    # ------------------------------------------------------------------ conditions
    def _setup_conditions(self, force_general: bool = False) -> None:
        c, B, N = self.config, self.batch, self.n
        self.graph_index = np.zeros(B, dtype=np.int64)
        S = self.schedule.max_switches(c.max_cycles)
        self._switch_at = np.full((B, S), np.iinfo(np.int64).max, dtype=np.int64)
        self._switch_seq = np.zeros((B, S + 1), dtype=np.int64)
        self.links = LinkChannel(c.links, B, self.schedule.src, self.packet_dim, force_general)
        self.leader_channel = LinkChannel(c.leader_link, B, np.zeros(N, dtype=np.int64), self.leader_packet_dim, force_general)
        act = c.actuators
        self._lag_beta = None if act.lag == 0 else 1.0 - np.exp(-c.dt / act.lag)
        self.lagged = None if self._lag_beta is None else np.zeros((B, N, self.input_dim))
        self._saturation = act.saturation_vector(self.input_dim)
        self.gains = None if c.mismatch.gain_error == 0 else np.ones((B, N, self.input_dim))
        self._noise_std, bias_std = self._sensing_vectors()
        self._bias_std = bias_std
        self.bias = None if not np.any(bias_std) else np.zeros((B, N, self.measured_components))
        self._noisy = bool(np.any(self._noise_std))
        self._keys = {k: np.zeros(B, dtype=np.uint64) for k in _KEYS}
        self._prepare_backend()

    def _reset_conditions(self, ids, streams) -> None:
        c = self.config
        for j, b in enumerate(ids):
            keys = streams[j].conditions.integers(0, 2**63, size=len(_KEYS), dtype=np.uint64)
            for k, key in zip(_KEYS, keys):
                self._keys[k][b] = key
            if self.gains is not None:
                g = c.mismatch.gain_error
                self.gains[b] = np.random.default_rng(int(self._keys["gains"][b])).uniform(1 - g, 1 + g, size=(self.n, self.input_dim))
            if self.bias is not None:
                z = np.random.default_rng(int(self._keys["bias"][b])).standard_normal((self.n, self.measured_components))
                self.bias[b] = z * self._bias_std
            if self.schedule.switching:
                at, seq = self.schedule.draw(np.random.default_rng(int(self._keys["switching"][b])), c.max_cycles)
                self._switch_at[b] = np.iinfo(np.int64).max
                self._switch_at[b, : at.size] = at
                self._switch_seq[b, : seq.size] = seq
        self.graph_index[ids] = self._switch_seq[ids, 0]
        if self.lagged is not None:
            self.lagged[ids] = 0.0

    def _sensing_vectors(self):
        return self.model.sensing_vectors(self)

    def _actuate(self, u_cmd: np.ndarray) -> np.ndarray:
        """Commanded → applied input: lag, gain error, saturation."""
        u = u_cmd
        if self._lag_beta is not None:
            self.lagged = self.lagged + self._lag_beta * (u_cmd - self.lagged)
            u = self.lagged
        if self.gains is not None:
            u = u * self.gains
        if self._saturation is not None:
            u = np.clip(u, -self._saturation, self._saturation)
        return u

    def measure(self, true_state: np.ndarray) -> np.ndarray:
        """Measured state (B, N, C) = true + bias + noise (noise drawn from the team's
        key and the step, so it is the same whenever the step is observed)."""
        if self.bias is None and not self._noisy:
            return true_state
        m = true_state if self.bias is None else true_state + self.bias
        if self._noisy:
            z = normal(self._keys["noise"], self.steps, self.n * self.measured_components)
            m = m + z.reshape(self.batch, self.n, -1) * self._noise_std
        return m

    def _advance_schedule(self) -> None:
        if self.schedule.switching:
            k = (self._switch_at <= self.steps[:, None]).sum(axis=1)
            self.graph_index = self._switch_seq[np.arange(self.batch), k]

    def current_graph(self):
        """(slot_edge (B,N,K), slot_mask (B,N,K), a_ij (B,N,K), b (B,N)) of each team's current graph."""
        g, s = self.graph_index, self.schedule
        return s.slot_edge_safe[g], s.slot_mask[g], s.slot_weight[g], s.b[g]

    def leader_heard(self) -> np.ndarray:
        """(B, N) bool: whether each follower holds the leader packet now — every
        follower under ``leader_access="broadcast"``, those with b_i > 0 in their team's
        current graph under ``"pinned"``."""
        if not self.pinned_access:
            return np.ones((self.batch, self.n), dtype=bool)
        return self.schedule.b[self.graph_index] > 0

    def _held(self, received: np.ndarray) -> np.ndarray:
        """The leader packets (B, N, Lp) the followers hold: zero where one holds none."""
        if not self.pinned_access:
            return received
        return np.where(self.leader_heard()[..., None], received, 0.0)

    @property
    def leader_age(self) -> np.ndarray:
        """(B, N) age in control steps of the leader packet each follower holds; −1.0
        where it holds none (pinned access, b_i = 0)."""
        age = self.leader_channel.age
        if not self.pinned_access:
            return age
        return np.where(self.leader_heard(), age, -1.0)

    def communicate(self, rows=None) -> None:
        """Run the links for the current step: the leader's broadcast, then the
        followers' packets; stores what each agent holds for its observation.
        ``rows``: only those teams exchange (a partial reset)."""
        self._comm_stale = False  # rebuilt below (under ideal links for every team)
        self._kobs_valid = False
        lead = self.leader_packet()  # (B, 1, Lp)
        self.leader_received = self._held(self.leader_channel.transmit(self.steps, lead, rows))  # (B, N, Lp)
        own = self.own_block(self.leader_received)
        self.own = own
        packet = np.concatenate([own, self.messages], axis=-1)
        self.link_received = self.links.transmit(self.steps, packet, rows)  # (B, E, P)

    def disturbance_at(self, t: np.ndarray) -> np.ndarray:
        """True disturbance at times ``t (B,)``, (B, N, channels)."""
        d = self.disturbance.evaluate(self._dist, t)
        scale = self.config.mismatch.disturbance_scale
        return d if scale == 1.0 else d * scale

    def disturbance_stages(self) -> np.ndarray:
        """The disturbance at the distinct RK4 stage times of the coming step,
        (2·substeps + 1, B, N, channels)."""
        return np.stack([self.disturbance_at(t) for t in self._stage_times()])

    def integrate_agents(self, x: np.ndarray, u: np.ndarray, agent_rhs) -> np.ndarray:
        """Every agent's state ``x`` (B, N, S) after one control period of
        ẋ = ``agent_rhs``(x, u, d(t), p) with ``u`` (B, N, I) held, by ``substeps`` RK4
        steps; ``p`` is :attr:`parameters` for a five-argument
        ``agent_rhs(x, u, d, p, out)`` (a four-argument ``agent_rhs(x, u, d, out)`` takes none).

        On the numba backend the integrator generated from ``agent_rhs`` runs
        (:mod:`ftform_env.kernel_factory`); on the NumPy backend the same function runs on
        component-major arrays (row k holds component k of every agent) inside
        ``dynamics.rk4``.  Both give the same result to rounding."""
        from .kernel_factory import takes_parameters

        c = self.config
        h = c.dt / c.substeps
        if self._backend == "numba":
            from .kernel_factory import compiled_rk4

            out = np.empty_like(x)
            compiled_rk4(agent_rhs)(x, u, self.disturbance_stages(), self.parameters, h, c.substeps, out)
            return out
        B, N, S = x.shape
        uT = u.reshape(B * N, -1).T
        extra = (self.parameters,) if takes_parameters(agent_rhs) else ()

        def f(t, y):
            out = np.empty((S, B * N))
            agent_rhs(y[0].reshape(B * N, S).T, uT, self.disturbance_at(t).reshape(B * N, -1).T, *extra, out)
            return (out.T.reshape(B, N, S),)

        (x1,) = rk4(f, self.t, (x,), h, c.substeps)
        return x1

    def keep_finite(self, name: str, new: np.ndarray, error: Optional[np.ndarray] = None) -> np.ndarray:
        """Accept the integrated state ``new`` (B, N, …) into ``self.<name>`` for the
        teams that have not diverged, and return diverged (B,) bool: a non-finite
        component, or an agent whose ``error`` (B, N, k) (such as its distance from its
        slot) is longer than ``config.divergence_radius``.  A diverged team keeps its last
        finite state."""
        bad = ~np.isfinite(new).reshape(self.batch, -1).all(axis=1)
        if error is not None:
            bad |= (np.einsum("bnk,bnk->bn", error, error) > self.config.divergence_radius**2).any(axis=1)
        getattr(self, name)[~bad] = new[~bad]
        return bad

    def declare_observation(self, blocks) -> None:
        """Set :attr:`layout` and :attr:`obs_dim` from the model's own blocks
        ``[(name, size), …]`` followed by the K neighbour slots (each ``packet_dim + 2``:
        the in-neighbour's own block and message, a_ij, age); ``packet_dim`` must be set."""
        layout, pos = {}, 0
        for name, size in blocks:
            layout[name] = slice(pos, pos + int(size))
            pos += int(size)
        per = self.packet_dim + 2
        layout["neighbors"] = slice(pos, pos + self.K * per)
        layout["neighbor_size"] = per
        layout["size"] = pos + self.K * per
        self.layout, self.obs_dim = layout, layout["size"]

    def assemble_observation(self, blocks) -> np.ndarray:
        """(B, N, obs_dim): the model's blocks ``{name: (B, N, size) array}`` in the order
        of :meth:`declare_observation`, then :meth:`neighbor_slots`.  The core fills the
        blocks ``own`` (:attr:`own`), ``pinned`` (b_i of the current graph) and
        ``leader_age`` (the age of the held leader message) where ``blocks`` omits them."""
        blocks = dict(blocks)
        if "own" not in blocks:
            blocks["own"] = self.own
        if "pinned" in self.layout and "pinned" not in blocks:
            blocks["pinned"] = self.current_graph()[3]
        if "leader_age" in self.layout and "leader_age" not in blocks:
            blocks["leader_age"] = self.leader_channel.age
        parts = [np.broadcast_to(np.asarray(blocks[name], dtype=np.float64).reshape(self.batch, self.n, -1),
                                 (self.batch, self.n, self.layout[name].stop - self.layout[name].start))
                 for name in self.layout if isinstance(self.layout[name], slice) and name not in ("neighbors", "obstacles")]
        return np.concatenate(parts + [self.neighbor_slots().reshape(self.batch, self.n, -1)], axis=-1)

    def standard_infos(self, diverged: np.ndarray, rewards: np.ndarray, tracking_error: np.ndarray,
                       formation_error: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
        """The info arrays every model reports, with leading axes (B, N):
        ``tracking_error``, ``formation_error`` (default: a copy of the tracking error),
        ``disturbance`` (now), ``commanded_input``, ``applied_input``, ``diverged`` and
        ``team_reward`` (the mean of ``rewards`` over the team)."""
        b, n = self.batch, self.n
        return {
            "tracking_error": tracking_error,
            "formation_error": tracking_error.copy() if formation_error is None else formation_error,
            "disturbance": self.disturbance_at(self.t),
            "commanded_input": self.commanded.copy(),
            "applied_input": self.applied.copy(),
            "diverged": np.broadcast_to(diverged[:, None], (b, n)).astype(np.float64),
            "team_reward": np.broadcast_to(rewards.mean(axis=1, keepdims=True), (b, n)).copy(),
        }

    def neighbor_slots(self) -> np.ndarray:
        """(B, N, K, P + 2): in-neighbour packets [block, message], a_ij, age; zero in
        unused slots.  This is the one place where agent i reads another agent."""
        edge, mask, w, _ = self.current_graph()
        if self.schedule.src.size == 0:  # no follower edges at all (e.g. one follower)
            return np.zeros((self.batch, self.n, self.K, self.packet_dim + 2))
        rows = np.arange(self.batch)[:, None, None]
        held = self.link_received[rows, edge]
        age = self.links.age[rows, edge]
        out = np.concatenate([held, w[..., None], age[..., None]], axis=-1)
        return np.where(mask[..., None], out, 0.0)

    # ------------------------------------------------------------------ interface
    @property
    def horizon(self) -> float:
        return self.config.max_cycles * self.config.dt

    def input_scale(self) -> np.ndarray:
        """Physical value of action +1 for each input component."""
        return self.model.input_scale(self)

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """One team's initial state drawn from ``rng``."""
        return self.model.initial_state(self, rng)

    def control_spec(self):
        """What a controller may know about this plant (:class:`ftform_env.control_spec.ControlSpec`)."""
        from .control_spec import control_spec

        return control_spec(self)

    def reset(self, ids: Optional[Sequence[int]], streams, initial_states=None) -> None:
        """Reset the teams ``ids`` (all when None) with one :class:`Streams`
        ``(init, disturbance, conditions)`` per team (see :func:`spawn_streams`), and
        optional explicit initial states."""
        ids = np.arange(self.batch) if ids is None else np.asarray(ids, dtype=np.int64)
        if len(streams) != len(ids):
            raise ValueError("one Streams (init, disturbance, conditions) per reset team is required")
        self.model.reset(self, ids, streams, initial_states)
        self.t[ids] = 0.0
        self.steps[ids] = 0
        self.messages[ids] = 0.0
        self.commanded[ids] = 0.0
        self.applied[ids] = 0.0
        self.last_action[ids] = 0.0
        self._reset_conditions(ids, streams)
        if self.collisions is not None:
            self.collisions.reset(self, ids)
        lead = self.leader_packet()
        self.leader_channel.reset(ids, self._keys["leader_link"][ids], lead)
        own = self.own_block(self._held(self.leader_channel.transmit(self.steps, lead, ids)))
        self.links.reset(ids, self._keys["links"][ids], np.concatenate([own, self.messages], axis=-1))
        self.communicate(ids)
        if self._kmod is not None:
            self._pack_disturbance(ids)
            self._kargs = None  # state arrays may have been (re)allocated

    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        a = real_array("actions", actions)
        want = (self.batch, self.n, self.action_dim)
        if a.shape != want:
            raise ValueError(f"actions must have shape {want} (batch, followers, {self.input_dim} inputs + {self.message_dim} message), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            b, i, k = np.argwhere(bad)[0]
            raise ValueError(f"non-finite action for follower_{i} (team {b}, component {k}): {a[b, i, k]!r}")
        return a

    def step(self, actions: np.ndarray):
        """Advance every team by one control period.  Returns
        ``obs (B,N,O) float32, rewards (B,N), terminated (B,), truncated (B,), infos``."""
        if self._kmod is not None:
            a = real_array("actions", actions)
            if a.shape != self._act_shape:
                self.check_actions(a)  # raises with the shape
            out = self._step_compiled(a)
            if out is None:
                self.check_actions(a)  # raises naming the non-finite action
            return out if self.collisions is None else self._collide(out)
        out = self._step_numpy(actions)
        return out if self.collisions is None else self._collide(out)

    def _try_step(self, a: np.ndarray):
        """Step with float64 actions of the right shape; None (nothing changed) when an
        action is not finite.  The PettingZoo layer uses it to raise its own message."""
        if self._kmod is not None:
            out = self._step_compiled(a)
        elif not np.isfinite(a).all():
            return None
        else:
            out = self._step_numpy(a)
        return out if out is None or self.collisions is None else self._collide(out)

    def _collide(self, out):
        """The step's outputs with the contacts of the new state applied (the compiled
        step with ideal links leaves the ``obstacles`` block for here)."""
        if self.collisions.sensed and self._kobs_valid:
            self.collisions.fill_observation(self, out[0])
        return self.collisions.after_step(self, out)

    def _step_numpy(self, actions: np.ndarray):
        """The NumPy reference step (``FTFORM_BACKEND=numpy``)."""
        self._kobs_valid = False
        a = self.check_actions(actions)
        u_norm = np.clip(a[..., : self.input_dim], -1.0, 1.0)
        self.commanded = u_norm * self.input_scale()
        u = self._actuate(self.commanded)
        self.last_action = a
        self.applied = u
        diverged = self.model.integrate(self, u)
        # Messages sent now are received by out-neighbours in the next observation.
        self.messages = np.clip(a[..., self.input_dim :], -self.config.message_bound, self.config.message_bound)
        self.t = self.t + self.config.dt
        self.steps += 1
        self._advance_schedule()
        self.communicate()
        cost = self.model.cost(self, u_norm)
        rewards = -cost
        if self.config.team_reward:
            rewards = np.repeat(rewards.mean(axis=1, keepdims=True), self.n, axis=1)
        terminated = diverged
        truncated = (self.steps >= self.config.max_cycles) & ~terminated
        return self.observe(), rewards, terminated, truncated, self.model.infos(self, diverged, -cost)

    def observe(self) -> np.ndarray:
        if self._kobs_valid:
            obs = np.empty(self._obs_shape, dtype=np.float32)
            self._kobserve(self._kown, self.messages, self._klp, self.graph_index, self._kip, self._ksi, self._ksf, obs)
            if self.collisions is not None and self.collisions.sensed:
                self.collisions.fill_observation(self, obs)
            return obs
        obs = self.model.observe(self)
        if self.collisions is not None and self.collisions.sensed:
            obs = np.concatenate([obs, self.collisions.observation_block(self)], axis=-1)
        return obs.astype(np.float32)

    # ------------------------------------------------------------------ compiled path
    @property
    def backend(self) -> str:
        """``"numba"`` (compiled kernels) or ``"numpy"`` (the reference); settable."""
        return self._backend

    @backend.setter
    def backend(self, name: str) -> None:
        want = _kernels.resolve(name)
        if want == self._backend:
            return
        if self._comm_stale:
            self._materialize_comm()
        # The NumPy step rebinds (and may alias) these; the kernels update them in place.
        for k in ("t", "commanded", "applied", "messages", "graph_index"):
            setattr(self, k, np.array(getattr(self, k)))
        if getattr(self, "lagged", None) is not None:
            self.lagged = np.array(self.lagged)
        self._backend = want
        self._prepare_backend()
        if self._kmod is not None and getattr(self, "_dist", None) is not None:
            self._pack_disturbance(np.arange(self.batch))

    def __getstate__(self):
        d = self.__dict__.copy()
        for k in ("_kmod", "_kstep", "_kstep_teams", "_kobserve", "_kargs", "_kargs_w"):
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._kargs = None
        self._kmod = _kernels.load() if self._backend == "numba" else None
        if self._kmod is None:
            if self._backend == "numba":  # unpickled where numba is missing
                if self._comm_stale:
                    self._materialize_comm()
                self._backend = "numpy"
            self._kobs_valid = False
            self._kthreads = 1
        else:
            self._bind_kernels()

    # Communication products (what ``communicate`` stores).  The compiled step with ideal
    # links and sensing does not build them; they are derived from the kernel's own
    # blocks and leader packets when first read.
    @property
    def leader_received(self):
        if self._comm_stale:
            self._materialize_comm()
        return self._leader_rx

    @leader_received.setter
    def leader_received(self, value):
        self._leader_rx = value

    @property
    def link_received(self):
        if self._comm_stale:
            self._materialize_comm()
        return self._link_rx

    @link_received.setter
    def link_received(self, value):
        self._link_rx = value

    @property
    def own(self) -> np.ndarray:
        """(B, N, own_dim): each agent's measured own block at the current step (what
        ``model.own_block`` gave for the leader data it holds; the first part of the
        packet its out-neighbours receive)."""
        if self._comm_stale:
            self._materialize_comm()
        return self._own_rx

    @own.setter
    def own(self, value):
        self._own_rx = value

    _own = own  # the former name, still read by the built-in models and their tests

    def _materialize_comm(self) -> None:
        """``communicate()``'s products under ideal links (transmit = gather)."""
        self._comm_stale = False
        lead = self._klp[:, None, :]
        self._leader_rx = self._held(lead[:, self.leader_channel.src])
        own = self._kown.copy()
        self._own_rx = own
        self._link_rx = np.concatenate([own, self.messages], axis=-1)[:, self.links.src]

    def _bind_kernels(self) -> None:
        import importlib

        form = self.model.compiled
        mod = importlib.import_module(form.module)
        self._kstep = getattr(mod, form.step)
        self._kstep_teams = self._kstep  # the threads' calls (a seam for tests and benchmarks)
        self._kobserve = getattr(mod, form.observe)

    def _prepare_backend(self) -> None:
        """Pack the parameters the compiled kernels read (called by ``_setup_conditions``)."""
        self._kargs = None
        self._kobs_valid = False
        self._kmod = _kernels.load() if self._backend == "numba" else None
        if self._kmod is not None and self.model.compiled is None:
            self._kmod = None
            self._kthreads = 1
            if self.model.agent_rhs is not None:
                return  # "numba": the generated integrator runs, the rest of the step in NumPy
            _notice_numpy(self.model)
        if self._kmod is None:
            self._backend = "numpy"
            self._kthreads = 1
            return
        self._bind_kernels()
        B, N = self.batch, self.n
        self._act_shape = (B, N, self.action_dim)
        self._obs_shape = (B, N, self.obs_dim)
        self._fast_obs = bool(self.links.ideal and self.leader_channel.ideal and self.bias is None and not self._noisy)
        self._kip, self._kfp = self._kernel_params()
        s = self.schedule
        self._ksi = np.concatenate([s.slot_edge.reshape(-1), s.src]).astype(np.int64)
        self._ksf = np.concatenate([s.slot_weight.reshape(-1), s.b.reshape(-1)]).astype(np.float64)
        self._kown = np.zeros((B, N, self.own_dim))
        self._klp = np.zeros((B, self.leader_packet_dim))
        self._kdummy = np.zeros((1, 1, 1))
        self._kwork = np.zeros(self._kmod.work_size(self._kip, B))
        self._setup_threads()
        generic_ref = self._kip[_kernels.IP_REF] == _kernels.REF_GENERIC
        self._krpar = np.zeros((B, self.model.generic_reference_width(self)) if generic_ref else (1, 1))
        self._kdpar = None
        self._kgeneric = bool(self._kip[_kernels.IP_DIST] == _kernels.DIST_GENERIC or generic_ref)
        if getattr(self, "_dist", None) is not None:
            self._pack_disturbance(np.arange(B))
        w = self.model.info_widths(self)
        self._kshapes = ((B, N, w[0]), (B, N, w[1]), (B, N, w[2]), (B, N, self.input_dim), (B, N), B)
        self._kstate_attr = self.model.compiled.state[0]

    def _setup_threads(self) -> None:
        """Thread count and per-thread scratch vectors of the compiled step."""
        self._kargs = None
        if self._kmod is None:
            self._kthreads = 1
            return
        nbc = min(self.batch, max(1, self._chunk_lanes // self.n))  # teams per chunk, as the kernels' _layout
        k = _threads.effective(self._threads_req, self.batch, self.n, nbc)
        self._kthreads = k
        self._kworks = [self._kwork] + [np.zeros_like(self._kwork) for _ in range(k - 1)]
        self._kbounds = _threads.team_groups(self.batch, nbc, k)

    @property
    def num_threads(self) -> int:
        """Threads the compiled step runs on (1 with the NumPy backend).  Set it to an
        integer >= 1, or to None for the default (``FTFORM_NUM_THREADS``, else ``auto``;
        see :mod:`ftform_env.threads`); the results do not depend on it."""
        return self._kthreads

    @num_threads.setter
    def num_threads(self, value) -> None:
        self._threads_req = _threads.requested(value)
        self._setup_threads()

    def _kernel_params(self):
        K = _kernels
        c, N = self.config, self.n
        ip = np.zeros(K.IP_SIZE, dtype=np.int64)
        fp = [0.0] * K.FP_FIXED
        h = c.dt / c.substeps
        fp[K.FP_DT] = c.dt
        fp[K.FP_H] = h
        fp[K.FP_HH] = 0.5 * h
        fp[K.FP_H6] = h / 6.0
        fp[K.FP_R2] = c.divergence_radius**2
        fp[K.FP_MB] = c.message_bound
        fp[K.FP_BETA] = 0.0 if self._lag_beta is None else float(self._lag_beta)
        fp[K.FP_DSCALE] = float(c.mismatch.disturbance_scale)
        ip[K.IP_N] = N
        ip[K.IP_K] = self.K
        ip[K.IP_M] = self.message_dim
        ip[K.IP_E] = self.schedule.src.size
        ip[K.IP_S] = c.substeps
        ip[K.IP_I] = self.input_dim
        ip[K.IP_LAG] = self._lag_beta is not None
        ip[K.IP_GAIN] = self.gains is not None
        ip[K.IP_SAT] = self._saturation is not None
        ip[K.IP_TEAM] = bool(c.team_reward)
        ip[K.IP_MAXC] = c.max_cycles
        ip[K.IP_SW] = self.schedule.switching
        ip[K.IP_T] = self.schedule.T
        ip[K.IP_OBS] = self._fast_obs
        ip[K.IP_O] = self.obs_dim
        ip[K.IP_PACKET] = self.packet_dim
        ip[K.IP_LP] = self.leader_packet_dim
        ip[K.IP_OWN] = self.own_dim
        ip[K.IP_CHUNK] = self._chunk_lanes
        ip[K.IP_PINNED] = self.pinned_access
        ip[K.IP_C] = self.dist_channels
        ip[K.IP_OFF_SCALE] = len(fp)
        fp += [float(v) for v in self.input_scale()]
        ip[K.IP_OFF_SAT] = len(fp)
        fp += [float(v) for v in (self._saturation if self._saturation is not None else np.zeros(self.input_dim))]
        ip[K.IP_OFF_PIN] = self.schedule.slot_weight.size
        ip[K.IP_OFF_SRC] = self.schedule.slot_edge.size
        # disturbance model
        from .disturbances import ConstantDisturbance, MultiSineDisturbance, NoDisturbance, SmoothRandomDisturbance

        kind = type(self.disturbance)
        code = {NoDisturbance: K.DIST_NONE, ConstantDisturbance: K.DIST_CONST, MultiSineDisturbance: K.DIST_MULTISINE,
                SmoothRandomDisturbance: K.DIST_SMOOTH}.get(kind, K.DIST_GENERIC)
        ip[K.IP_DIST] = code
        ip[K.IP_DSCALE] = code != K.DIST_GENERIC and c.mismatch.disturbance_scale != 1.0
        if code == K.DIST_SMOOTH:
            fp[K.FP_KNOT] = float(self.disturbance.knot_interval)
        self.model.kernel_params(self, fp, ip)
        return ip, np.asarray(fp, dtype=np.float64)

    def _pack_disturbance(self, ids) -> None:
        """Copy the disturbance realisation of teams ``ids`` into the kernels' rows."""
        K = _kernels
        ip, B, N, C = self._kip, self.batch, self.n, self.dist_channels
        code = ip[K.IP_DIST]
        ids = np.asarray(ids, dtype=np.int64)
        d = self._dist
        if code == K.DIST_MULTISINE:
            nk = d["freq"].shape[-1]
            ip[K.IP_DK] = nk
            shape = (K.MS_FIELDS * C * nk + 1, B * N)  # rows (field, c, k), columns b·N + i
        elif code == K.DIST_SMOOTH:
            nk = d["knots"].shape[-1]
            ip[K.IP_DK] = nk
            shape = (B, N * C * nk)
        elif code == K.DIST_CONST:
            shape = (B, N * C)
        elif code == K.DIST_GENERIC:
            shape = (B, (2 * self.config.substeps + 2) * N * C)
        else:
            shape = (B, 1)
        if self._kdpar is None or self._kdpar.shape != shape:
            self._kdpar = np.zeros(shape)
            self._kargs = None
            ids = np.arange(B)
        n = ids.size
        if code == K.DIST_MULTISINE:
            fr = d["freq"][ids]  # (n, N, C, nk)
            ang = fr * self._kfp[K.FP_HH]
            fields = {K.MS_AMP: d["amp"][ids], K.MS_FREQ: fr, K.MS_PHASE: d["phase"][ids],
                      K.MS_RC: np.cos(ang), K.MS_RS: np.sin(ang), K.MS_S: np.zeros_like(fr), K.MS_C: np.zeros_like(fr)}
            cols = (ids[:, None] * N + np.arange(N)).reshape(-1)
            ck = C * nk
            for f, v in fields.items():
                self._kdpar[f * ck:(f + 1) * ck, cols] = v.transpose(2, 3, 0, 1).reshape(ck, n * N)
            self._kdpar[-1, ids] = np.nan  # no cached sin/cos yet
        elif code == K.DIST_SMOOTH:
            self._kdpar[ids] = d["knots"][ids].reshape(n, -1)
        elif code == K.DIST_CONST:
            self._kdpar[ids] = d["value"][ids].reshape(n, -1)

    def _stage_times(self):
        """The RK4 stage times of the coming step, as ``dynamics.rk4`` forms them."""
        c = self.config
        h = c.dt / c.substeps
        tt = self.t
        times = [tt]
        for _ in range(c.substeps):
            times.append(tt + 0.5 * h)
            tt = tt + h
            times.append(tt)
        return times

    def _fill_generic_inputs(self) -> None:
        """Stage inputs of disturbance models / references the kernels do not know
        (user subclasses): evaluated here, once per distinct stage time."""
        K = _kernels
        times = self._stage_times()
        t_new = self.t + self.config.dt
        if self._kip[K.IP_DIST] == K.DIST_GENERIC:
            w = self.n * self.dist_channels
            for j, tj in enumerate(times + [t_new]):
                self._kdpar[:, j * w:(j + 1) * w] = self.disturbance_at(tj).reshape(self.batch, w)
        if self._kip[K.IP_REF] == K.REF_GENERIC:
            self.model.fill_generic_reference(self, times, t_new)

    def _kernel_args(self):
        """(model state, team state, parameters): the step kernel's grouped arguments
        (``kernels_numba.wmr_step``), rebuilt when an array is reallocated."""
        lag = self.lagged if self.lagged is not None else self._kdummy
        gains = self.gains if self.gains is not None else self._kdummy
        state = tuple(getattr(self, k) for k in self.model.compiled.state)
        # (messages, inputs, lag, gains) as one group: the actuation helper takes it as is
        team = (self.t, self.steps, (self.messages, self.commanded, self.applied, lag, gains), self.graph_index,
                self._switch_at, self._switch_seq, self._kown, self._klp)
        params = (self._kfp, self._kip, self._ksi, self._ksf, self._kdpar, self._krpar)
        self._kargs = (state, team, params)
        if self._kthreads > 1:  # the same arguments with each thread's own scratch vector
            self._kargs_w = [self._kargs + (w,) for w in self._kworks]
        return self._kargs

    def _step_compiled(self, a: np.ndarray):
        """One step through the compiled kernel; None (nothing changed) on a non-finite action."""
        if not (a.flags.c_contiguous and a.flags.aligned):
            a = np.array(a, order="C")
        args = self._kargs
        if args is None or args[0][0] is not getattr(self, self._kstate_attr) or args[1][0] is not self.t:
            args = self._kernel_args()
        if self._kgeneric:
            self._fill_generic_inputs()
        s_te, s_fe, s_d, s_in, s_bn, B = self._kshapes
        empty = np.empty
        obs = empty(self._obs_shape, np.float32)
        rew = empty(s_bn)
        term = empty(B, np.bool_)
        trunc = empty(B, np.bool_)
        te = empty(s_te)
        fe = empty(s_fe)
        d = empty(s_d)
        cmd = empty(s_in)
        app = empty(s_in)
        div = empty(s_bn)
        team = empty(s_bn)
        out = (obs, rew, term, trunc, te, fe, d, cmd, app, div, team)
        if self._kthreads > 1:
            if not self._kmod.check_finite(a.reshape(-1)):
                return None
            _threads.run_groups(self._kstep_teams, self._kbounds, [(False, a) + w for w in self._kargs_w], (out,))
        elif self._kstep(0, self.batch, True, a, *args, self._kwork, out):
            return None
        self.last_action = a
        if self._fast_obs:
            self._comm_stale = True
            self._kobs_valid = True
        else:
            self.communicate()
            obs = self.observe()
        return obs, rew, term, trunc, {"tracking_error": te, "formation_error": fe, "disturbance": d, "commanded_input": cmd,
                                       "applied_input": app, "diverged": div, "team_reward": team}

    def draw_disturbance(self, b: int, rng: np.random.Generator, channels: int) -> None:
        """Draw team b's disturbance realisation from its own stream into ``self._dist``."""
        params = self.disturbance.sample(rng, 1, self.n, channels, self.horizon)
        if getattr(self, "_dist", None) is None:
            self._dist = {k: np.zeros((self.batch,) + v.shape[1:]) for k, v in params.items()}
        for k, v in params.items():
            self._dist[k][b] = v[0]

    # ------------------------------------------------------------------ model
    def leader_packet(self) -> np.ndarray:
        """(B, 1, Lp): what the leader / host broadcasts at the current step."""
        return self.model.leader_packet(self)

    def own_block(self, leader_received: np.ndarray) -> np.ndarray:
        """(B, N, k): each agent's measured own block given the leader data it holds."""
        return self.model.own_block(self, leader_received)

    def infos(self, diverged: np.ndarray, rewards: np.ndarray) -> Dict[str, np.ndarray]:
        """Per-agent info arrays with leading axes (B, N)."""
        infos = self.model.infos(self, diverged, rewards)
        if self.collisions is not None:
            infos.update(self.collisions.infos(self.collisions.evaluate(self)))
        return infos

    def state(self) -> np.ndarray:
        """(B, S) global state for centralised critics; with obstacles their [x, y, r]
        (M · 3) follow the model's state."""
        s = self.model.state(self)
        if self.collisions is None or not self.collisions.obstacles.shape[1]:
            return s
        return np.concatenate([s, self.collisions.obstacles.reshape(self.batch, -1)], axis=1)

    _chunk_lanes = _kernels.CHUNK_LANES  # agents per chunk of whole teams in the compiled step


_noticed = set()


def _notice_numpy(model) -> None:
    """Once per model: it has no compiled kernels, so the numba backend runs its NumPy step."""
    if model.name not in _noticed:
        _noticed.add(model.name)
        import warnings

        warnings.warn(f"the {model.name!r} robot model has no compiled kernels; its teams run the NumPy step "
                      "(the results are the same, only slower)", UserWarning, stacklevel=4)
