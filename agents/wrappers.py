"""PettingZoo wrappers of the formation envs for learning libraries.  No torch here
(``import agents.wrappers`` loads neither torch nor SB3).

``ResidualParallelEnv(env, baseline, alpha)`` turns a formation env into the residual
task: each agent's action is the residual a_res ∈ [−1, 1]^I on top of the scripted
baseline and its observation is the residual observation ô_i, both exactly as the SB3
adapter has them (one implementation, :class:`agents.residual.ResidualController`).
Any PettingZoo-speaking library (RLlib, BenchMARL/TorchRL, SuperSuit, CleanRL …) can
train a residual on it without knowing about the baseline.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Union

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .residual import DEFAULT_ALPHA, OBS_CLIP, ResidualController

__all__ = ["ResidualParallelEnv"]


class ResidualParallelEnv(ParallelEnv):
    r"""
    ## Description

    The residual task on a formation env (``wmr_formation_v0`` or ``hmas_formation_v0``
    ``parallel_env``): a learner outputs, per agent, a correction of the scripted
    baseline's input.  Inside ``step`` the wrapper applies, for agent i,

        a_i = clip(a_base_i + α ⊙ a_res_i, −1, 1)   (physical inputs)
        a_i[I:] = a_base_i[I:]                      (messages: the baseline's, unchanged)

    and tells the baseline's disturbance observer the input commanded in the end
    (``baseline.observe_applied``), so the observer does not absorb the residual.  With
    α = 0 the rollout is the baseline's bit for bit.  See docs/agents.md ("Residual
    formulation") for the choice of α and of the features.

    Agents, episode ends, rewards, ``state()`` and rendering are those of the wrapped env.

    ## Action space

    ``Box(-1, 1, (I,), float32)`` per agent, I = the env's physical input dimension (2 for
    the WMR, ``dim`` for the HMAS); values outside are clipped.  Non-finite values raise
    ``ValueError`` naming the agent.

    ## Observation space

    ``Box(-10, 10, (O + 4·I,), float32)`` per agent (``OBS_CLIP`` = 10):

    | Slice            | Component                                                      |
    |------------------|----------------------------------------------------------------|
    | 0 … O−1          | the env observation o_i divided by fixed per-slice scales       |
    | O … O+I−1        | the baseline's normalised input a_base_i for this step          |
    | O+I … O+2I−1     | the baseline's sliding variables s_i / 0.1                     |
    | O+2I … O+3I−1    | the baseline's disturbance estimates d̂_i / k̄                   |
    | O+3I … O+4I−1    | the agent's previous final input a_i(t−1) (0 after a reset)    |

    every term clipped to ±10 (``ResidualController.observe``).

    ## Infos

    The env's infos per agent plus ``a_base`` (I,) and ``a_res`` (I,): the baseline's input
    and the (clipped) residual of the step (zeros at reset).

    ## Arguments

    ``env``: a formation ``ParallelEnv`` (B = 1).  ``baseline``: a policy built from that env
    (``FixedTimeWMRPolicy(env)``, ``FixedTimeHMASPolicy(env)``, a linear baseline …; it
    must act on ``(B, N, O)`` arrays and have ``observe_applied``), or None for the env
    family's fixed-time baseline with its defaults.  ``alpha``: one gain or one per input
    component (≥ 0; default 0.3).  ``observer_sees_residual`` (default True): False
    skips ``observe_applied`` (for ablations).

    ## Reset and step

    ``reset(seed=None, options=None)`` resets the env (same seeds, same episode) and
    the baseline's state.  ``step`` takes one residual per live agent (a dict keyed by
    agent name).  Errors of the baseline (e.g. a protocol message beyond the env's
    ``message_bound``) propagate.
    """

    def __init__(self, env, baseline: Any = None, alpha: Union[float, Sequence[float]] = DEFAULT_ALPHA,
                 observer_sees_residual: bool = True):
        core = getattr(env, "core", None)
        if core is None or not hasattr(env, "possible_agents") or getattr(core, "batch", None) != 1:
            raise TypeError(f"ResidualParallelEnv wraps a formation ParallelEnv (wmr_formation_v0.parallel_env(), "
                            f"hmas_formation_v0.parallel_env()), got {type(env).__name__}")
        if baseline is not None:
            from ftform_env.control_spec import same_plant

            spec = getattr(baseline, "spec", None)
            if spec is not None and not same_plant(spec, env.control_spec()):
                raise ValueError("the baseline was built for another env (its control_spec differs): build it from "
                                 "the env being wrapped")
            if not callable(getattr(baseline, "act", None)) or not callable(getattr(baseline, "observe_applied", None)):
                raise TypeError(f"baseline must be a policy with act(obs) and observe_applied(a), got {type(baseline).__name__}")
        self.env = env
        self.controller = ResidualController(env, mode="residual", alpha=alpha, baseline=baseline,
                                             observer_sees_residual=observer_sees_residual)
        c = self.controller
        self.baseline = c.baseline
        self.alpha = c.alpha
        self.possible_agents = list(env.possible_agents)
        self._I = c.input_dim
        self.metadata = dict(getattr(env, "metadata", {}), name=f"residual_{env.metadata.get('name', 'formation')}")
        self.render_mode = getattr(env, "render_mode", None)
        obs_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(c.obs_dim,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(c.input_dim,), dtype=np.float32)
        # one space object per agent (PettingZoo seeds them one by one)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        if hasattr(env, "state_space"):
            self.state_space = env.state_space

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent):
        return self.observation_spaces[self._name(agent)]

    def action_space(self, agent):
        return self.action_spaces[self._name(agent)]

    def _name(self, agent):
        if agent not in self.observation_spaces:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    @property
    def agents(self):
        """The live agents (the wrapped env's list)."""
        return self.env.agents

    # ------------------------------------------------------------------ API
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.controller.reset()
        feats = self.controller.observe(self._stack(obs))
        zeros = np.zeros(self._I)
        return self._rows(feats), {a: dict(infos[a], a_base=zeros.copy(), a_res=zeros.copy()) for a in self.possible_agents}

    def step(self, actions: Dict[str, Any]):
        agents = self.env.agents
        if not agents:
            self.env.step({})  # the env raises its own message (not reset / finished)
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent name, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.action_spaces]
        if unknown:
            raise KeyError(f"unknown agent(s) {unknown} in actions; agents are {self.possible_agents}")
        missing = [a for a in agents if a not in actions]
        if missing:
            raise KeyError(f"missing residual action for agent(s) {missing}")
        a_res = np.empty((1, len(self.possible_agents), self._I))
        for i, a in enumerate(self.possible_agents):
            v = np.asarray(actions[a])
            if v.dtype.kind not in "fiu":
                raise TypeError(f"residual action for {a} must be real numbers, got dtype {v.dtype}")
            v = v.astype(np.float64, copy=False)
            if v.shape != (self._I,):
                raise ValueError(f"residual action for {a} must have shape ({self._I},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"non-finite residual action for {a}: {v}")
            a_res[0, i] = v
        act = self.controller.combine(a_res)
        last = self.controller.last
        obs, rew, term, trunc, infos = self.env.step({a: act[0, i] for i, a in enumerate(self.possible_agents)})
        feats = self.controller.observe(self._stack(obs))
        out_infos = {a: dict(infos[a], a_base=last["a_base"][0, i].copy(), a_res=last["a_res"][0, i].copy())
                     for i, a in enumerate(self.possible_agents) if a in infos}
        return self._rows(feats), rew, term, trunc, out_infos

    def _stack(self, obs: Dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([np.asarray(obs[a], dtype=np.float64) for a in self.possible_agents])[None]

    def _rows(self, feats: np.ndarray) -> Dict[str, np.ndarray]:
        return {a: feats[0, i] for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self, *args, **kwargs):
        return self.env.render(*args, **kwargs)

    def close(self):
        self.env.close()
