"""A controller in one file: the example of docs/extending.md ("A new controller").

A proportional law on the WMR own block ``[P_x, P_y, θ−θ0, ω, v]``; the tests register it
with one line, ``baselines.register("proportional", ProportionalPolicy, supports=("wmr",))``.
"""
import numpy as np

from baselines.interface import dispatch
from ftform_env.control_spec import control_spec_of


class ProportionalPolicy:
    """u = K · (θ−θ0, ω, v), clipped to [−1, 1]: turns the heading towards the leader's and
    damps the turn rate and the speed; zero messages."""

    #: rows: the normalised inputs u1 (angular), u2 (linear); columns: θ−θ0 [rad], ω [rad/s], v [m/s]
    GAINS = np.array([[-2.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

    def __init__(self, env):
        spec = control_spec_of(env)
        self.cols = np.arange(spec.layout["own"].start, spec.layout["own"].stop)[2:5]
        self.input_dim, self.action_dim = spec.input_dim, spec.action_dim
        self.agents = [f"follower_{i}" for i in range(spec.n)]

    def reset(self, seed=None, ids=None):
        """Stateless: nothing to forget."""

    def act(self, obs):
        """(B, N, O) observations -> (B, N, A) actions (inputs, then zero messages)."""
        a = np.zeros(np.shape(obs)[:-1] + (self.action_dim,))
        a[..., :self.input_dim] = np.clip(obs[..., self.cols] @ self.GAINS.T, -1.0, 1.0)
        return a

    def __call__(self, observations):
        return dispatch(self.act, self.agents, observations)
