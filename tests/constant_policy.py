"""A test policy with a constant action on the first two inputs (messages zero; inputs
beyond ±1 are clipped by the env)."""
import numpy as np


class ConstantPolicy:
    def __init__(self, env, value):
        self.core, self.value = env.core, np.asarray(value, dtype=float)

    def reset(self, ids=None):
        pass

    def act(self, obs):
        a = np.zeros(obs.shape[:2] + (self.core.action_dim,))
        a[..., :2] = self.value
        return a
