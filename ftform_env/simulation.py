"""Shared machinery of the batch-first team simulations (WMR and HMAS).

A ``TeamBatch`` simulates B independent teams of N followers in lock-step.  Actions,
observations, rewards and infos are arrays with leading axes ``(B, N)``; the PettingZoo
env is the B = 1 view of it.  Subclasses provide the model (``_integrate``), what each
agent may know (``_observe``) and the cost (``_errors``).
"""
from __future__ import annotations

from typing import Dict, NamedTuple, Optional, Sequence

import numpy as np

from .channels import LinkChannel
from .counter_rng import normal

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
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return Streams(*(np.random.default_rng(c) for c in ss.spawn(3)))


#: order of the per-team keys drawn from the conditions stream at every reset
_KEYS = ("links", "leader_link", "noise", "bias", "gains", "switching")


class TeamBatch:
    """Base class.  ``config`` is a validated dataclass with at least ``dt``, ``substeps``,
    ``max_cycles``, ``message_dim``, ``message_bound``, ``team_reward``, ``divergence_radius``."""

    #: physical input components per agent (set by subclasses)
    input_dim: int = 0
    #: sizes set by subclasses: follower packet (own block + message), leader packet,
    #: measured state components per agent
    packet_dim: int = 0
    leader_packet_dim: int = 0
    measured_components: int = 0

    def __init__(self, config, batch: int = 1):
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.config = config
        self.batch = int(batch)
        self.topology = config.topology
        self.schedule = config.schedule
        self.n = self.topology.n
        self.K = self.schedule.K
        self.message_dim = int(config.message_dim)
        self.action_dim = self.input_dim + self.message_dim
        self.t = np.zeros(self.batch)
        self.steps = np.zeros(self.batch, dtype=np.int64)
        self.messages = np.zeros((self.batch, self.n, self.message_dim))
        self.commanded = np.zeros((self.batch, self.n, self.input_dim))
        self.applied = np.zeros((self.batch, self.n, self.input_dim))
        self.last_action = np.zeros((self.batch, self.n, self.action_dim))
        # subclasses call self._setup_conditions() once their sizes are known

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
        self._saturation = act.saturation_vector(self.input_dim)
        self.gains = None if c.mismatch.gain_error == 0 else np.ones((B, N, self.input_dim))
        self._noise_std, bias_std = self._sensing_vectors()
        self._bias_std = bias_std
        self.bias = None if not np.any(bias_std) else np.zeros((B, N, self.measured_components))
        self._noisy = bool(np.any(self._noise_std))
        self._keys = {k: np.zeros(B, dtype=np.uint64) for k in _KEYS}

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
        self.lagged = getattr(self, "lagged", None)
        if self._lag_beta is not None:
            if self.lagged is None:
                self.lagged = np.zeros((self.batch, self.n, self.input_dim))
            self.lagged[ids] = 0.0

    def _sensing_vectors(self):
        return self.config.sensing.vectors(self.measured_components)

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

    def communicate(self, rows=None) -> None:
        """Run the links for the current step: the leader's broadcast, then the
        followers' packets; stores what each agent holds for its observation.
        ``rows``: only those teams exchange (a partial reset)."""
        lead = self.leader_packet()  # (B, 1, Lp)
        self.leader_received = self.leader_channel.transmit(self.steps, lead, rows)  # (B, N, Lp)
        own = self.own_block(self.leader_received)
        self._own = own
        packet = np.concatenate([own, self.messages], axis=-1)
        self.link_received = self.links.transmit(self.steps, packet, rows)  # (B, E, P)

    def disturbance_at(self, t: np.ndarray) -> np.ndarray:
        """True disturbance at times ``t (B,)``, (B, N, channels)."""
        d = self.disturbance.evaluate(self._dist, t)
        scale = self.config.mismatch.disturbance_scale
        return d if scale == 1.0 else d * scale

    def neighbor_slots(self) -> np.ndarray:
        """(B, N, K, P + 2): in-neighbour packets [block, message], a_ij, age; zero in
        unused slots.  This is the one place where agent i reads another agent."""
        edge, mask, w, _ = self.current_graph()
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
        raise NotImplementedError

    def reset(self, ids: Optional[Sequence[int]], streams, initial_states=None) -> None:
        """Reset the teams ``ids`` (all when None) with one (init, disturbance) generator
        pair per team, and optional explicit initial states."""
        ids = np.arange(self.batch) if ids is None else np.asarray(ids, dtype=np.int64)
        if len(streams) != len(ids):
            raise ValueError("one RNG stream pair per reset team is required")
        self._reset_model(ids, streams, initial_states)
        self.t[ids] = 0.0
        self.steps[ids] = 0
        self.messages[ids] = 0.0
        self.commanded[ids] = 0.0
        self.applied[ids] = 0.0
        self.last_action[ids] = 0.0
        self._reset_conditions(ids, streams)
        lead = self.leader_packet()
        self.leader_channel.reset(ids, self._keys["leader_link"][ids], lead)
        own = self.own_block(self.leader_channel.transmit(self.steps, lead, ids))
        self.links.reset(ids, self._keys["links"][ids], np.concatenate([own, self.messages], axis=-1))
        self.communicate(ids)

    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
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
        a = self.check_actions(actions)
        u_norm = np.clip(a[..., : self.input_dim], -1.0, 1.0)
        self.commanded = u_norm * self.input_scale()
        u = self._actuate(self.commanded)
        self.last_action = a
        self.applied = u
        diverged = self._integrate(u)
        # Messages sent now are received by out-neighbours in the next observation.
        self.messages = np.clip(a[..., self.input_dim :], -self.config.message_bound, self.config.message_bound)
        self.t = self.t + self.config.dt
        self.steps += 1
        self._advance_schedule()
        self.communicate()
        cost = self._cost(u_norm)
        rewards = -cost
        if self.config.team_reward:
            rewards = np.repeat(rewards.mean(axis=1, keepdims=True), self.n, axis=1)
        terminated = diverged
        truncated = (self.steps >= self.config.max_cycles) & ~terminated
        return self.observe(), rewards, terminated, truncated, self.infos(diverged, -cost)

    def observe(self) -> np.ndarray:
        return self._observe().astype(np.float32)

    def _draw_disturbance(self, b: int, rng: np.random.Generator, channels: int) -> None:
        """Draw team b's disturbance realisation from its own stream into ``self._dist``."""
        params = self.disturbance.sample(rng, 1, self.n, channels, self.horizon)
        if getattr(self, "_dist", None) is None:
            self._dist = {k: np.zeros((self.batch,) + v.shape[1:]) for k, v in params.items()}
        for k, v in params.items():
            self._dist[k][b] = v[0]

    # ------------------------------------------------------------------ hooks
    def _reset_model(self, ids, streams, initial_states):
        raise NotImplementedError

    def leader_packet(self) -> np.ndarray:
        """(B, 1, Lp): what the leader / host broadcasts at the current step."""
        raise NotImplementedError

    def own_block(self, leader_received: np.ndarray) -> np.ndarray:
        """(B, N, k): each agent's measured own block given the leader data it holds."""
        raise NotImplementedError

    def _integrate(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def _cost(self, u_norm: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def infos(self, diverged: np.ndarray, rewards: np.ndarray) -> Dict[str, np.ndarray]:
        raise NotImplementedError

    def state(self) -> np.ndarray:
        raise NotImplementedError
