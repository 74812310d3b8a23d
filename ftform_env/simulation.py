"""Shared machinery of the batch-first team simulations (WMR and HMAS).

A ``TeamBatch`` simulates B independent teams of N followers in lock-step.  Actions,
observations, rewards and infos are arrays with leading axes ``(B, N)``; the PettingZoo
env is the B = 1 view of it.  Subclasses provide the model (``_integrate``), what each
agent may know (``_observe``) and the cost (``_errors``).
"""
from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import numpy as np

__all__ = ["TeamBatch", "spawn_streams"]


def spawn_streams(seed) -> Tuple[np.random.Generator, np.random.Generator]:
    """Independent (initial-state, disturbance) generators from one seed.

    Separate streams keep the disturbance realisation of a seed identical whatever the
    initial-state options are, so two policies compared on a seed face the same d(t).
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    a, b = ss.spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


class TeamBatch:
    """Base class.  ``config`` is a validated dataclass with at least ``dt``, ``substeps``,
    ``max_cycles``, ``message_dim``, ``message_bound``, ``team_reward``, ``divergence_radius``."""

    #: physical input components per agent (set by subclasses)
    input_dim: int = 0

    def __init__(self, config, batch: int = 1):
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.config = config
        self.batch = int(batch)
        self.topology = config.topology
        self.n = self.topology.n
        self.message_dim = int(config.message_dim)
        self.action_dim = self.input_dim + self.message_dim
        self.neighbors = self.topology.neighbor_table  # (N, K), -1 padded
        self.neighbor_mask = self.neighbors >= 0
        self._nbr_idx = np.where(self.neighbor_mask, self.neighbors, 0)
        self.t = np.zeros(self.batch)
        self.steps = np.zeros(self.batch, dtype=np.int64)
        self.messages = np.zeros((self.batch, self.n, self.message_dim))
        self.applied = np.zeros((self.batch, self.n, self.input_dim))
        self.last_action = np.zeros((self.batch, self.n, self.action_dim))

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
        self.applied[ids] = 0.0
        self.last_action[ids] = 0.0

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
        u = u_norm * self.input_scale()
        self.last_action = a
        self.applied = u
        diverged = self._integrate(u)
        # Messages sent now are received by out-neighbours in the next observation.
        self.messages = np.clip(a[..., self.input_dim :], -self.config.message_bound, self.config.message_bound)
        self.t = self.t + self.config.dt
        self.steps += 1
        cost = self._cost(u_norm)
        rewards = -cost
        if self.config.team_reward:
            rewards = np.repeat(rewards.mean(axis=1, keepdims=True), self.n, axis=1)
        terminated = diverged
        truncated = (self.steps >= self.config.max_cycles) & ~terminated
        return self.observe(), rewards, terminated, truncated, self.infos(diverged, -cost)

    def observe(self) -> np.ndarray:
        return self._observe().astype(np.float32)

    def received(self, values: np.ndarray) -> np.ndarray:
        """Gather in-neighbour quantities: ``values (B,N,k)`` → ``(B,N,K,k)``, zero in the
        padded slots.  This is the one place where agent i reads another agent."""
        out = values[:, self._nbr_idx, :]
        return np.where(self.neighbor_mask[None, :, :, None], out, 0.0)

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
