"""SB3 ``VecEnv`` over ONE batch core: K teams × N followers as K·N rows sharing one
policy (decentralised execution, parameter sharing), and a centralised comparison.

``FormationVecEnv`` (the fast path)
    Row ``k·N + i`` is follower i of team k.  One ``WMRBatch(config, batch=K)`` (or
    ``HMASBatch``) steps every team at once; in residual mode one baseline policy
    computes ``a_base`` for all rows with ``policy.act(obs (K,N,O))``.  No Python loop
    over teams or agents in ``step`` except building SB3's list of info dicts.

    * observation: the residual observation of :mod:`agents.residual`, float32 (R,);
      action: a_res ∈ [−1, 1]^input_dim (residual) or the normalised input (pure RL).
    * reward per row: the agent's env reward (``team_reward=True`` in ``env_kwargs``
      gives the team mean), or ``reward="cost"``: the comparison cost's density
      (:class:`agents.metrics.CostReward`); times ``reward_scale``.
    * episode ends: a team that terminates (diverges) or is truncated (``max_cycles``)
      ends for its N rows, and so does a team whose baseline refuses a protocol message
      beyond the env's ``message_bound`` (a terminal, ``infos[row]["protocol_overflow"]``;
      the other teams go on); ``infos[row]["TimeLimit.truncated"]`` is True only for a
      truncation (never for a divergence), ``infos[row]["terminal_observation"]`` is
      the residual observation of the final state, and the team is reset at once
      (baseline rows too, ``policy.reset(ids=...)``), the others untouched.
    * divergence does not pay: with ``divergence_penalty="bound"`` (the default wherever
      the reward has a per-step bound: the cost reward, and the WMR env reward; the HMAS
      env reward bounds no derivative error, so there the default is ``"none"``) a team
      that terminates early (diverges, or its baseline refuses a message) gets, on its
      terminal step and on each of its N rows, the reward ``−reward_scale · c̄ · n_left``:
      ``n_left`` = max_cycles − steps done, ``c̄`` = :meth:`FormationVecEnv.step_cost_bound`
      the largest per-step, per-row cost any policy can incur while the team has not
      diverged.  Every continuation of the episode returns at least that much (also
      discounted, γ ≤ 1), so ending it early is never better than staying.
      ``"hold"`` (cost reward only): the penalty is how the comparison cost J itself
      scores the rest of a diverged episode — each row's error ‖P_i‖ at the terminal
      step held for the ``n_left`` steps, no input — i.e. ``−reward_scale · w · ‖P_i‖ ·
      n_left``; the return is then −J (up to the chattering linearisation) for every
      episode, diverged or not, so the learner optimises exactly what it is compared
      on, with a penalty far below ``"bound"``'s worst case (which prices the largest
      input for every step left).  ``"none"``: no
      penalty (a truncation never gets one).
    * seeds: ``seed(s)`` makes team k's next episode use ``spawn_streams(s + k)`` —
      the PettingZoo env's ``reset(seed=s + k)`` — and its e-th automatic reset after
      that ``spawn_streams(SeedSequence([s + k, e]))``; SB3 calls ``seed`` with the
      model's seed, so a training run reproduces.  Without a seed the base seeds are
      drawn from fresh entropy.
    * infos also carry ``a_base`` and ``a_res`` (views into per-step (K·N, I) arrays).

``CentralizedResidualEnv`` (the comparison)
    A Gymnasium env over the joint view ``gymnasium.make("ftform/WMRFormation-v0")``:
    observation = the N residual observations concatenated, action = N residuals, the
    same baseline and residual formulation, team reward.  Vectorise with SB3's
    ``DummyVecEnv`` (:func:`make_centralized_vec_env`).
"""
from __future__ import annotations

import copy
from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .common import DEFAULT_ENV, DEFAULT_MODEL, TeamSeeds, check_json_kwargs, core_env, make_core, make_env_kwargs
from .metrics import CostReward, position_error
from .residual import ResidualController

__all__ = ["FormationVecEnv", "TeamStep", "check_reward_options", "CentralizedResidualEnv", "make_centralized_vec_env", "REWARDS", "DIVERGENCE_PENALTIES"]

REWARDS = ("env", "cost")
DIVERGENCE_PENALTIES = ("bound", "hold", "none")


_STATE_MODULES = ("agents.", "baselines.")


def _snapshot(controller: ResidualController) -> ResidualController:
    """A copy of the residual controller's state, cheap enough for every step.

    Arrays are copied, and so are the dicts, lists and tuples holding them and the
    project's own objects (the baseline, its observer); everything else is shared: the
    batch core, frozen parameter dataclasses, numbers, strings, compiled kernels.  The
    copy is what ``controller`` was when taken, whatever ``controller`` does next."""
    memo: Dict[int, Any] = {}

    def rec(x):
        i = id(x)
        if i in memo:
            return memo[i]
        if isinstance(x, np.ndarray):
            y = x.copy()
        elif type(x) is dict:
            y = {}
            memo[i] = y
            y.update((k, rec(v)) for k, v in x.items())
            return y
        elif type(x) is list:
            y = []
            memo[i] = y
            y.extend(rec(v) for v in x)
            return y
        elif type(x) is tuple:
            y = tuple(rec(v) for v in x)
        elif (hasattr(x, "__dict__") and type(x).__module__.startswith(_STATE_MODULES)
              and not isinstance(x, type) and not getattr(getattr(x, "__dataclass_params__", None), "frozen", False)):
            y = copy.copy(x)
            memo[i] = y
            y.__dict__.update((k, rec(v)) for k, v in vars(x).items())
            return y
        else:
            y = x
        memo[i] = y
        return y

    memo[id(controller.core)] = controller.core
    return rec(controller)


def _protocol_overflow(e: Exception) -> bool:
    """The baseline refuses a protocol message beyond the env's message_bound (a state
    far outside its design range): treated as a divergence of the batch."""
    return isinstance(e, ValueError) and "message_bound" in str(e)


def check_reward_options(reward: str, divergence_penalty: Optional[str]) -> None:
    """``ValueError`` naming a reward or divergence penalty :class:`FormationVecEnv` does not
    take (``"hold"`` needs ``reward="cost"``); None is the penalty's default."""
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if divergence_penalty is not None and divergence_penalty not in DIVERGENCE_PENALTIES:
        raise ValueError(f"divergence_penalty must be one of {DIVERGENCE_PENALTIES} or None, got {divergence_penalty!r}")
    if divergence_penalty == "hold" and reward != "cost":
        raise ValueError("divergence_penalty='hold' holds the comparison cost's error term: it needs reward='cost'")


class TeamStep(NamedTuple):
    """One step of every team of a :class:`FormationVecEnv` (:meth:`~FormationVecEnv.step_teams`).

    Attributes
    ----------
    obs : ndarray, shape (K, N, R)
        The residual observations the learner acts on next: a restarted team's are
        those of its new episode.
    final_obs : ndarray, shape (K, N, R)
        The observations this step reached (a team that ended: its final ones).
    reward : ndarray, shape (K, N)
        The rewards, ``reward_scale`` and any divergence penalty included.
    terminated, truncated, overflow : ndarray of bool, shape (K,)
        Teams that diverged (or whose baseline refused a message), reached
        ``max_cycles``, and whose baseline refused a message.
    a_base, a_res : ndarray, shape (K, N, I)
        The baseline's input and the (clipped) residual of the step.
    info : dict of ndarray
        The batch core's infos of the step (leading axes (K, N)).
    state : ndarray, shape (K, S), or None
        The core's global state of the step (``keep_state=True``), before any restart.
    """

    obs: np.ndarray
    final_obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    overflow: np.ndarray
    a_base: np.ndarray
    a_res: np.ndarray
    info: Dict[str, np.ndarray]
    state: Optional[np.ndarray]


class FormationVecEnv(VecEnv):
    """K teams × N followers as K·N SB3 rows on one batch core (see the module doc)."""

    def __init__(self, env_kwargs: Optional[Mapping[str, Any]] = None, teams: int = 8, mode: str = "residual",
                 alpha: Union[float, Sequence[float], None] = None, env: str = DEFAULT_MODEL, reward: str = "env",
                 reward_scale: float = 1.0, observer_sees_residual: bool = True, tracking_weight: float = 1.0,
                 chattering_weight: float = 1.0,
                 divergence_penalty: Optional[str] = None, baseline_params: Union[str, Mapping[str, Any], None] = None,
                 prev_input: bool = True, body_frame: bool = False):
        check_reward_options(reward, divergence_penalty)
        self.divergence_penalty = divergence_penalty
        self.tracking_weight = float(tracking_weight)
        self.env_kwargs = dict(make_env_kwargs("ideal", env) if env_kwargs is None else env_kwargs)
        check_json_kwargs(self.env_kwargs)
        self.env_family = env
        self.teams = int(teams)
        self.core = make_core(self.env_kwargs, self.teams, env)
        self.n_agents = self.core.n
        self.controller = ResidualController(core_env(self.core), mode=mode, alpha=alpha, env_family=env,
                                             observer_sees_residual=observer_sees_residual, baseline_params=baseline_params,
                                             prev_input=prev_input, body_frame=body_frame)
        self.mode = mode
        self.alpha = self.controller.alpha
        self.reward_mode = reward
        self.reward_scale = float(reward_scale)
        self.render_mode = None
        I = self.core.input_dim
        obs_space = spaces.Box(-np.inf, np.inf, shape=(self.controller.obs_dim,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(I,), dtype=np.float32)
        super().__init__(self.teams * self.n_agents, obs_space, act_space)
        self.team_seeds = TeamSeeds(self.teams)
        self._cost = (CostReward(self.teams, self.n_agents, I, self.core.config.dt, self.core.horizon, tracking_weight=tracking_weight,
                                  chattering_weight=chattering_weight)
                      if reward == "cost" else None)
        self._actions: Optional[np.ndarray] = None
        self._obs: Optional[np.ndarray] = None
        self.protocol_overflows = 0  # team episodes ended because the baseline refused a message
        if self.divergence_penalty is None:  # the bound where the reward has one (HMAS env reward: none)
            self.divergence_penalty = "bound" if self._has_cost_bound() else "none"
        self._penalty_per_step = self.step_cost_bound() if self.divergence_penalty == "bound" else 0.0
        self._reset_obs: Optional[np.ndarray] = None

    # ------------------------------------------------------------------ divergence
    def _has_cost_bound(self) -> bool:
        return self.reward_mode == "cost" or self._env_reward_bound() is not None

    def _env_reward_bound(self) -> Optional[float]:
        """The model's per-step bound of its env reward (``RobotModel.reward_bound``), or None."""
        return self.core.model.reward_bound(self.core.config, int(self.core.input_dim))

    def step_cost_bound(self) -> float:
        """c̄: the largest per-step, per-row cost (−reward / reward_scale) of a team that has
        not diverged, for any policy.  With ‖P_i‖ ≤ R (the divergence radius) and the
        normalised command in [−1, 1] (physical |u_c| ≤ s_c, the input scale):

        * ``reward="cost"``: w·R + λ Σ_c s_c² + κ · mean_c (2 s_c)²  (|u − ū| ≤ 2 s, the
          moving average ū staying in the same box; w the tracking weight, κ of
          :class:`agents.metrics.CostReward`);
        * ``reward="env"``: the model's ``reward_bound`` (WMR: w_position·R + w_heading·π +
          w_effort·I, |θ̃| ≤ π wrapped; the HMAS env reward has none).
        """
        cfg = self.core.config
        R = float(cfg.divergence_radius)
        s = np.asarray(self.controller.input_scale, dtype=np.float64).reshape(-1)[: self.core.input_dim]
        if self.reward_mode == "cost":
            return self._cost.step_bound(R, s)
        bound = self._env_reward_bound()
        if bound is not None:
            return float(bound)
        raise ValueError(f"no per-step cost bound of the {self.env_family} env reward; use reward='cost' or "
                         "divergence_penalty='none'")

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: Optional[int] = None) -> List[Optional[int]]:
        """Team k's next episode uses ``seed + k`` (stored for the next ``reset``)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seeds = [int(seed) + k for k in range(self.teams) for _ in range(self.n_agents)]
        return self._seeds

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> np.ndarray:
        ids = np.arange(self.teams)
        seeds = [self._seeds[k * self.n_agents] for k in ids]
        streams = self.team_seeds.streams(ids, seeds)
        self.core.reset(None, streams)
        self.controller.reset()
        if self._cost is not None:
            self._cost.reset()
        self._reset_obs = np.array(self.core.observe(), dtype=np.float64)
        r = self.controller.observe(self._reset_obs)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._obs = r
        return r.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        K, N, I = self.teams, self.n_agents, self.core.input_dim
        a_res = self._actions.reshape(K, N, I)
        self._actions = None
        out = self.step_teams(a_res)
        done = out.terminated | out.truncated
        a_base = out.a_base.reshape(K * N, I)
        a_r = out.a_res.reshape(K * N, I)
        rew_rows = out.reward.reshape(-1).astype(np.float32)
        done_rows = np.repeat(done, N)
        infos: List[Dict[str, Any]] = [{"a_base": a_base[j], "a_res": a_r[j], "TimeLimit.truncated": False}
                                       for j in range(K * N)]
        if done.any():
            tl = out.truncated & ~out.terminated
            for k in np.flatnonzero(done):
                for i in range(N):
                    inf = infos[k * N + i]
                    inf["terminal_observation"] = out.final_obs[k, i].copy()
                    inf["TimeLimit.truncated"] = bool(tl[k])
                    inf["diverged"] = bool(out.terminated[k])
                    inf["protocol_overflow"] = bool(out.overflow[k])
        return out.obs.reshape(K * N, -1), rew_rows, done_rows, infos

    def step_teams(self, a_res: np.ndarray, keep_state: bool = False) -> TeamStep:
        """One step of every team with residuals ``a_res (K, N, I)``, as arrays.

        Teams that end (diverge, are truncated, or their baseline refuses a message) are
        reset at once, as in :meth:`step_wait`, which this feeds.

        Parameters
        ----------
        a_res : ndarray, shape (K, N, I)
            The learner's actions (residuals, or the normalised input in pure mode).
        keep_state : bool
            Whether to return the core's global state ``(K, S)`` of this step, taken
            before the ended teams restart (for centralised critics).

        Returns
        -------
        TeamStep
        """
        K, I = self.teams, self.core.input_dim
        prev_obs = self._obs
        act = self.controller.combine(a_res)
        last = self.controller.last
        a_base = last["a_base"].copy()
        a_r = last["a_res"].copy()
        obs, rew, term, trunc, cinfo = self.core.step(act)
        state = np.asarray(self.core.state(), dtype=np.float32).copy() if keep_state else None
        steps_done = np.asarray(self.core.steps, dtype=np.int64).copy()
        if self._cost is not None:
            pos = position_error(np.asarray(cinfo["formation_error"]))
            u = np.clip(act[..., :I], -1.0, 1.0) * self.controller.input_scale
            rew = self._cost(pos, u)
        term = np.asarray(term, dtype=bool).copy()
        trunc = np.asarray(trunc, dtype=bool).copy()
        done = term | trunc
        # the state before this observation, to go back to when teams end (only a distributed
        # baseline refuses messages, so otherwise a step without an ending needs none)
        pre = _snapshot(self.controller) if (self._may_refuse or done.any()) else None
        r_all = self._observe_or_none(self.controller, obs)
        overflow = np.zeros(K, dtype=bool)
        if r_all is None and pre is None:
            raise RuntimeError("the baseline refused a protocol message but declares that it sends none")
        if r_all is None:  # the baseline refused a message: find the teams that sent one
            overflow = self._overflowing_teams(pre, obs, done)
            self.protocol_overflows += int(overflow.sum())
            term |= overflow
            trunc &= ~overflow
            done |= overflow
        rew = np.array(rew, dtype=np.float64)
        if self.divergence_penalty != "none" and term.any():
            n_left = np.maximum(int(self.core.config.max_cycles) - steps_done, 0)
            if self.divergence_penalty == "bound":
                rew[term] -= (self._penalty_per_step * n_left[term])[:, None]
            else:  # "hold": J's own continuation, the error held at its last value, no input
                rew[term] -= self._cost.tracking_weight * pos[term] * n_left[term][:, None]
        if not done.any():
            r = r_term = r_all
        else:
            ended = np.flatnonzero(done)
            if r_all is not None:
                r_term = r_all
            else:  # final observations of the others, with the overflowing teams masked out
                c = _snapshot(pre)
                o = obs.copy()
                o[overflow] = self._reset_obs[overflow]
                c.reset(ids=np.flatnonzero(overflow))
                r_term = self._observe_or_none(c, o)
                if r_term is None:  # a diverged state the baseline refuses: any finite placeholder
                    r_term = prev_obs.copy()
                r_term[overflow] = prev_obs[overflow]
            self.controller = pre  # the ended teams restart, the others observe once from here
            self.core.reset(ended, self.team_seeds.streams(ended))
            if ended.size == K:
                self.controller.reset()
            else:
                self.controller.reset(ids=ended)
            if self._cost is not None:
                self._cost.reset(ended)
            r = self._observe_or_none(self.controller, self.core.observe())
            if r is None:
                raise RuntimeError("the baseline refused the observation right after a reset")
        self._obs = r
        return TeamStep(obs=r, final_obs=r_term, reward=rew * self.reward_scale, terminated=term, truncated=trunc,
                        overflow=overflow, a_base=a_base, a_res=a_r, info=cinfo, state=state)

    @property
    def observations(self) -> Optional[np.ndarray]:
        """The residual observations ``(K, N, R)`` the learner acts on next (None before
        the first reset)."""
        return self._obs

    @property
    def _may_refuse(self) -> bool:
        """Whether the baseline sends messages it may refuse (``message_bound``)."""
        base = self.controller.baseline
        return base is not None and bool(getattr(base, "sends_messages", True))

    def _overflowing_teams(self, pre: ResidualController, obs: np.ndarray, done: np.ndarray) -> np.ndarray:
        """Teams whose baseline refuses a protocol message on ``obs`` from state ``pre``.

        The baseline treats the batch rows independently, so team k is tested alone:
        from a copy of ``pre`` with every other team restarted on its reset observation
        (which the baseline accepted).  Teams that ended anyway are not tested.  If no
        single team is found (the refusal needs several), every team that has not ended
        is reported."""
        K = self.teams
        flags = np.zeros(K, dtype=bool)
        for k in np.flatnonzero(~done):
            c = _snapshot(pre)
            c.reset(ids=np.array([j for j in range(K) if j != k], dtype=np.int64))
            o = self._reset_obs.copy()
            o[k] = obs[k]
            flags[k] = self._observe_or_none(c, o) is None
        if not flags.any() and not done.all():
            c = _snapshot(pre)
            o = obs.copy()
            o[done] = self._reset_obs[done]
            c.reset(ids=np.flatnonzero(done))
            if self._observe_or_none(c, o) is None:
                flags = ~done
        return flags

    @staticmethod
    def _observe_or_none(controller, obs):
        try:
            return controller.observe(obs)
        except ValueError as e:
            if _protocol_overflow(e):
                return None
            raise

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ attributes
    def _indices(self, indices) -> List[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices=None) -> List[Any]:
        """Attributes of the adapter (the rows share one env): the same value per row."""
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        idx = self._indices(indices)
        if len(idx) != self.num_envs:
            raise ValueError("the rows share one batch core: set_attr applies to all rows only")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> List[Any]:
        idx = self._indices(indices)
        out = getattr(self, method_name)(*method_args, **method_kwargs)
        return [out for _ in idx]

    def env_is_wrapped(self, wrapper_class, indices=None) -> List[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]


# --------------------------------------------------------------------------- centralised
class CentralizedResidualEnv(gym.Env):
    """Joint-view residual env (one team, one centralised policy; see the module doc)."""

    metadata = {"render_modes": []}

    def __init__(self, env_kwargs: Optional[Mapping[str, Any]] = None, mode: str = "residual",
                 alpha: Union[float, Sequence[float], None] = None, env_id: str = "ftform/WMRFormation-v0",
                 observer_sees_residual: bool = True):
        import ftform_env  # noqa: F401  (registers the ids)

        self.env_kwargs = dict(DEFAULT_ENV if env_kwargs is None else env_kwargs)
        self.env = gym.make(env_id, **self.env_kwargs)
        self.parallel = self.env.unwrapped.parallel
        self.core = self.parallel.core
        self.controller = ResidualController(self.parallel, mode=mode, alpha=alpha,
                                             env_family=self.core.model.name,
                                             observer_sees_residual=observer_sees_residual)
        self.mode = mode
        self.render_mode = None
        n, I, R = self.core.n, self.core.input_dim, self.controller.obs_dim
        self._shape = (1, n, self.core.obs_dim)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n * R,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n * I,), dtype=np.float32)
        self._last_r = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=seed, options=options)
        self.controller.reset()
        r = self.controller.observe(np.asarray(obs).reshape(self._shape))
        self._last_r = r
        return r.reshape(-1), info

    def step(self, action):
        n, I = self.core.n, self.core.input_dim
        act = self.controller.combine(np.asarray(action, dtype=np.float64).reshape(1, n, I))
        last = self.controller.last
        obs, rew, term, trunc, info = self.env.step(act.reshape(-1))
        try:
            r = self.controller.observe(np.asarray(obs).reshape(self._shape))
        except ValueError as e:
            if not _protocol_overflow(e):
                raise
            r, term, trunc = self._last_r, True, False
        self._last_r = r
        info = dict(info)
        info["a_base"] = last["a_base"][0].copy()
        info["a_res"] = last["a_res"][0].copy()
        return r.reshape(-1), float(rew), bool(term), bool(trunc), info

    def close(self):
        self.env.close()


def make_centralized_vec_env(n_envs: int = 4, env_kwargs: Optional[Mapping[str, Any]] = None, **kwargs):
    """SB3 ``DummyVecEnv`` of ``n_envs`` independent :class:`CentralizedResidualEnv`."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make():
        return CentralizedResidualEnv(env_kwargs=env_kwargs, **kwargs)

    return DummyVecEnv([make for _ in range(int(n_envs))])
