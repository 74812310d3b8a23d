"""Joint single-agent Gymnasium view of a formation env (centralised control).

Gymnasium cannot register a PettingZoo ``ParallelEnv``; this view concatenates the
agents' observations and actions (agent-major) and returns the team reward (mean of
the agents' rewards), so ``gymnasium.make("ftform/WMRFormation-v0")`` works in
single-agent benchmark suites and with SB3.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validation import check_seed, real_array

__all__ = ["JointFormationEnv"]


class JointFormationEnv(gym.Env):
    """Observation ``(N·O,)`` float32, action ``(N·A,)`` float32 in the per-agent bounds,
    reward = team mean, info = per-agent info arrays stacked on a leading N axis."""

    def __init__(self, parallel_cls, **options):
        self.parallel = parallel_cls(**options)
        self.metadata = dict(self.parallel.metadata)
        self.render_mode = self.parallel.render_mode
        a0 = self.parallel.possible_agents[0]
        n = len(self.parallel.possible_agents)
        o, a = self.parallel.observation_space(a0), self.parallel.action_space(a0)
        self.n_agents = n
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n * o.shape[0],), dtype=np.float32)
        self.action_space = spaces.Box(np.tile(a.low, n), np.tile(a.high, n), dtype=np.float32)
        self._act_shape = (n, a.shape[0])

    @property
    def core(self):
        """The batch simulation (B = 1) behind the view; scripted baselines are built from it."""
        return self.parallel.core

    def reset(self, *, seed=None, options=None):
        super().reset(seed=check_seed("seed", seed))
        obs, infos = self.parallel.reset_arrays(seed, options)
        return obs.reshape(-1), {k: v.copy() for k, v in infos.items()}

    def step(self, action):
        act = real_array("action", action)
        if act.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {act.shape}")
        obs, rew, term, trunc, infos = self.parallel.step_arrays(act.reshape(self._act_shape))
        return obs.reshape(-1), float(rew.mean()), term, trunc, {k: v.copy() for k, v in infos.items()}

    def control_spec(self):
        """What a controller may know about the plant (:class:`ftform_env.control_spec.ControlSpec`)."""
        return self.parallel.control_spec()

    def render(self):
        return self.parallel.render()

    def close(self):
        self.parallel.close()
