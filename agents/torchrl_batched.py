"""A batched TorchRL env of the formation tasks (needs the ``marl`` extra).

:class:`FormationBatchedEnv` is K teams on one batch core, stepped at once, as a TorchRL
``EnvBase`` of ``batch_size = [K]``: the layout of TorchRL's ``VmasEnv`` and the keys of
the per-team ``PettingZooWrapper`` view (:class:`agents.benchmarl_task.FormationTorchRLEnv`),
so BenchMARL, and any TorchRL collector, uses it as it is, without a ``SerialEnv`` of K
one-team envs around it.

* Plain (``residual=False``): the learner's action is the env's action, its observation
  the env's; the batch core itself, seeded per team by :class:`agents.common.TeamSeeds`.
* Residual: the residual formulation, the seeding and the episode ends of
  :class:`agents.vec_adapter.FormationVecEnv` (one implementation).

In both, team k's first episode after ``set_seed(s)`` is the PettingZoo env's
``reset(seed=s + k)`` (so it equals that env stepped with the same actions), its e-th
restart after that ``episode_streams(s + k, e)``.  The rewards are the env's, no
divergence penalty (the per-team task's), unless ``reward``, ``reward_scale`` and
``divergence_penalty`` (residual only) say otherwise (then they are ``FormationVecEnv``'s:
the comparison cost's density, the hold or the bound penalty).  A team that ends
(diverges, is truncated, or its baseline refuses a protocol message) is marked done; the
next ``reset`` (TorchRL's ``step_and_maybe_reset`` sends the ``"_reset"`` mask) starts its
next episode while the others go on.
"""
from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

try:
    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("agents.torchrl_batched needs TorchRL: "
                      "pip install torch==2.13.0 && pip install -e \".[marl]\"") from exc

from .common import TeamSeeds, make_core
from .residual import OBS_CLIP

__all__ = ["FormationBatchedEnv"]


class _Residual:
    """The residual task on a :class:`~agents.vec_adapter.FormationVecEnv`: it restarts a
    team as the team ends, and cannot restart a running one alone."""

    restarts_running = False

    def __init__(self, env_options, family, num_envs, alpha, **learner):
        from .vec_adapter import FormationVecEnv

        self.vec = FormationVecEnv(env_kwargs=dict(env_options), teams=int(num_envs), mode="residual",
                                   alpha=list(alpha), env=family, **learner)
        self.core = self.vec.core

    def seed(self, seed):
        self.vec.seed(seed)

    def reset_all(self):
        self.vec.reset()

    def restart(self, ids):  # the env restarted them as they ended
        pass

    def observation(self):
        return self.vec.observations

    def step(self, a, keep_state):
        out = self.vec.step_teams(a, keep_state=keep_state)
        return (out.final_obs, out.reward, out.terminated, out.truncated,
                dict(out.info, a_base=out.a_base, a_res=out.a_res), out.state)

    def reset_infos(self, infos):
        zeros = np.zeros((self.core.batch, self.core.n, self.core.input_dim))
        return dict(infos, a_base=zeros, a_res=zeros)


class _Plain:
    """The plain task on the batch core: teams restart when TorchRL resets them."""

    restarts_running = True

    def __init__(self, env_options, family, num_envs):
        self.core = make_core(dict(env_options), int(num_envs), family)
        self.seeds = TeamSeeds(int(num_envs))
        self._fresh = None

    def seed(self, seed):
        self._fresh = None if seed is None else [int(seed) + k for k in range(self.core.batch)]

    def reset_all(self):
        ids = np.arange(self.core.batch)
        self.core.reset(None, self.seeds.streams(ids, self._fresh))
        self._fresh = None

    def restart(self, ids):
        self.core.reset(ids, self.seeds.streams(ids))

    def observation(self):
        return self.core.observe()

    def step(self, a, keep_state):
        obs, rew, term, trunc, info = self.core.step(a)
        state = np.asarray(self.core.state(), dtype=np.float32) if keep_state else None
        return obs, rew, np.asarray(term, bool), np.asarray(trunc, bool), info, state

    def reset_infos(self, infos):
        return infos


class FormationBatchedEnv(EnvBase):
    r"""
    ## Description

    K teams of a formation task (``wmr_formation_v0`` or ``hmas_formation_v0``, plain or
    inside :class:`agents.wrappers.ResidualParallelEnv`) in one TorchRL env of
    ``batch_size = [K]``, stepped by one call of the compiled batch core.  Team k after
    ``set_seed(s)`` steps exactly as that PettingZoo env reset with seed s + k.

    ## Action space

    ``(group, "action")``: ``Bounded(-1, 1, (K, N, A), float32)``: on the residual task
    the residual a_res of each follower (A = I, 2 for the WMR, ``dim`` for the HMAS), on
    the plain task the env's action (the normalised input, then ``message_dim``
    message components); values outside are clipped, a non-finite value raises
    ``ValueError``.

    ## Observation space

    | key | shape | meaning |
    |-----|-------|---------|
    | ``(group, "observation")`` | (K, N, O) | the env's observation (plain), or the residual observation in [−10, 10] (``ResidualParallelEnv``'s table) |
    | ``(group, "info", key)`` | (K, N, …) | the env's infos (and on the residual task ``a_base``, ``a_res``) |
    | ``"state"`` | (K, S) | the env's global ``state()`` (``return_state=True``) |

    ## Rewards

    ``(group, "reward")`` (K, N, 1): the env's per-agent reward (``team_reward`` in the
    env options gives the team mean) by default; ``reward="cost"``: the comparison cost's
    density (:class:`agents.metrics.CostReward`), times ``reward_scale``, with the
    ``divergence_penalty`` of :class:`agents.vec_adapter.FormationVecEnv` on a team that
    ends early.

    ## Episode end

    ``"done"``, ``"terminated"``, ``"truncated"`` (K, 1) and the same under the group
    (K, N, 1), all followers of a team together: ``terminated`` when the team diverges
    or (residual) its baseline refuses a protocol message, ``truncated`` at ``max_cycles``.

    ## Arguments

    ``env_options``: the ``parallel_env`` options (``scenario``, ``max_cycles`` …).
    ``family``: a registered robot model (``"wmr"``, ``"hmas"``).  ``alpha``: the residual gain, one or one per
    input (≥ 0); None: the plain task.  ``num_envs``: K ≥ 1.  ``seed``: the seed of the first reset (None:
    fresh entropy).  ``device``: the tensors' device.  ``return_state``: whether to
    return ``"state"`` (MAPPO's critic reads it).  ``group``: the group's name.
    Residual only: ``baseline_params``, the fixed-time baseline's preset (``"default"``,
    ``"tuned"``); ``reward``, ``reward_scale``, ``divergence_penalty``, as
    ``FormationVecEnv``'s (defaults ``"env"``, 1, ``"none"``).

    ## Reset

    ``reset()`` starts every team.  With a ``"_reset"`` mask (or the group's), it starts
    the masked teams' next episodes, the others untouched.  On the residual task the env
    restarts an ended team as it ends (the reset returns that new episode), and masking a
    team that is still running raises ``ValueError`` (the baseline's state cannot go
    back to a reset alone).  Stepping a team that is done without a reset raises
    ``ValueError``.
    """

    _batch_locked = True

    def __init__(self, env_options: Mapping[str, Any], family: str, alpha: Optional[Sequence[float]], num_envs: int,
                 seed: Optional[int] = None, device="cpu", return_state: bool = True, group: str = "agents",
                 baseline_params: Optional[str] = None, reward: str = "env", reward_scale: float = 1.0,
                 divergence_penalty: str = "none"):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.residual = alpha is not None
        if self.residual:
            self.task = _Residual(env_options, family, num_envs, alpha, baseline_params=baseline_params, reward=reward,
                                  reward_scale=reward_scale, divergence_penalty=divergence_penalty)
            self.vec = self.task.vec
        else:
            given = [k for k, v, d in (("baseline_params", baseline_params, None), ("reward", reward, "env"),
                                       ("reward_scale", reward_scale, 1.0), ("divergence_penalty", divergence_penalty, "none"))
                     if v != d]
            if given:
                raise ValueError(f"{', '.join(given)} apply to the residual task only (alpha given)")
            self.task = _Plain(env_options, family, num_envs)
        self.core = self.task.core
        self.family = family
        self.env_options = dict(env_options)
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.group = str(group)
        self.return_state = bool(return_state)
        self.n_agents = self.core.n
        agents, spaces, info_shapes, state_dim = self._probe()
        self.agent_names = agents
        self.group_map = {self.group: self.agent_names}
        self._done = np.ones(int(num_envs), dtype=bool)  # no episode started yet
        self._started = False
        self._make_specs(spaces, info_shapes, state_dim)
        if seed is not None:
            self.set_seed(int(seed))

    def _probe(self):
        """The agents, one agent's observation and action spaces, the shapes of its infos
        and the state size, from one team of the PettingZoo env."""
        from ftform_env.model_registry import v0_module

        module = v0_module(self.family)
        env = module.parallel_env(**self.env_options)
        try:
            _, infos = env.reset(seed=0)
            agents = list(env.possible_agents)
            shapes = {k: tuple(np.shape(v)) for k, v in infos[agents[0]].items()}
            spaces = (env.observation_space(agents[0]), env.action_space(agents[0]))
            return agents, spaces, shapes, int(np.shape(env.state())[-1])
        finally:
            env.close()

    # ------------------------------------------------------------------ specs
    def _make_specs(self, spaces, info_shapes: Dict[str, tuple], state_dim: int) -> None:
        N, dev = self.n_agents, self.device
        if self.residual:
            I, R = self.core.input_dim, self.vec.controller.obs_dim
            info_shapes = dict(info_shapes, a_base=(I,), a_res=(I,))
            obs_spec = Bounded(-OBS_CLIP, OBS_CLIP, shape=(N, R), dtype=torch.float32, device=dev)
            act_spec = Bounded(-1.0, 1.0, shape=(N, I), dtype=torch.float32, device=dev)
        else:
            obs_space, act_space = spaces
            obs_spec = _box_spec(obs_space, N, dev)
            act_spec = _box_spec(act_space, N, dev)
        self._info_keys = tuple(sorted(info_shapes))
        info = Composite({k: Unbounded(shape=(N,) + info_shapes[k], dtype=torch.float32, device=dev)
                          for k in self._info_keys}, shape=(N,), device=dev)
        group_obs = Composite(observation=obs_spec, info=info, shape=(N,), device=dev)
        obs = Composite({self.group: group_obs}, device=dev)
        if self.return_state:
            obs["state"] = Unbounded(shape=(state_dim,), dtype=torch.float32, device=dev)
        self.full_observation_spec_unbatched = obs
        self.full_action_spec_unbatched = Composite(
            {self.group: Composite(action=act_spec, shape=(N,), device=dev)}, device=dev)
        self.full_reward_spec_unbatched = Composite(
            {self.group: Composite(reward=Unbounded(shape=(N, 1), dtype=torch.float32, device=dev),
                                   shape=(N,), device=dev)}, device=dev)

        def flags(shape):
            return {k: Categorical(n=2, shape=shape, dtype=torch.bool, device=dev)
                    for k in ("done", "terminated", "truncated")}

        self.full_done_spec_unbatched = Composite(
            {**flags((1,)), self.group: Composite(flags((N, 1)), shape=(N,), device=dev)}, device=dev)

    def _core_infos(self) -> Dict[str, np.ndarray]:
        core = self.core
        return core.infos(np.zeros(core.batch, dtype=bool), np.zeros((core.batch, core.n)))

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: Optional[int]) -> None:
        self.task.seed(seed)

    def _reset(self, tensordict=None, **kwargs) -> TensorDict:
        mask = self._reset_mask(tensordict)
        running = mask & ~self._done
        if not self._started or (running.any() and mask.all()):
            self.task.reset_all()  # every team, with the seeds of set_seed (then the next episodes)
            self._started = True
            self._done[:] = False
        elif running.any() and not self.task.restarts_running:
            raise ValueError(f"cannot reset team(s) {np.flatnonzero(running).tolist()} while they run: only "
                             "teams that are done restart alone (reset every team instead)")
        else:
            self.task.restart(np.flatnonzero(mask))
            self._done &= ~mask
        infos = self.task.reset_infos(self._core_infos())
        state = self.core.state() if self.return_state else None
        false = np.zeros(self.batch_size[0], dtype=bool)
        return self._output(self.task.observation(), infos, state, false, false, reward=None)

    def _reset_mask(self, tensordict) -> np.ndarray:
        K = self.batch_size[0]
        if tensordict is not None:
            for key in ("_reset", (self.group, "_reset")):
                m = tensordict.get(key, None)
                if m is not None:
                    return m.reshape(K, -1).any(-1).cpu().numpy()
        return np.ones(K, dtype=bool)

    def _step(self, tensordict) -> TensorDict:
        if self._done.any():
            raise ValueError(f"team(s) {np.flatnonzero(self._done).tolist()} are done: reset them first "
                             "(step_and_maybe_reset does)")
        a = tensordict.get((self.group, "action")).detach().to("cpu", torch.float64).numpy()
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a).all(-1))
            raise ValueError(f"non-finite action at (team, agent) {bad[:5].tolist()}")
        obs, rew, term, trunc, infos, state = self.task.step(a, self.return_state)
        self._done = term | trunc
        return self._output(obs, infos, state, term, trunc, reward=rew)

    def _output(self, obs, infos, state, term, trunc, reward) -> TensorDict:
        K, N, dev = self.batch_size[0], self.n_agents, self.device

        def t(x, dtype=torch.float32):
            return torch.as_tensor(np.ascontiguousarray(x), dtype=dtype).to(dev)

        term_t = t(term.reshape(K, 1), torch.bool)
        trunc_t = t(trunc.reshape(K, 1), torch.bool)
        done_t = term_t | trunc_t
        group = {"observation": t(obs),
                 "info": TensorDict({k: t(infos[k]) for k in self._info_keys}, batch_size=[K, N], device=dev),
                 "done": done_t.unsqueeze(1).expand(K, N, 1).clone(),
                 "terminated": term_t.unsqueeze(1).expand(K, N, 1).clone(),
                 "truncated": trunc_t.unsqueeze(1).expand(K, N, 1).clone()}
        if reward is not None:
            group["reward"] = t(np.asarray(reward).reshape(K, N, 1))
        out = {self.group: TensorDict(group, batch_size=[K, N], device=dev),
               "done": done_t, "terminated": term_t, "truncated": trunc_t}
        if state is not None:
            out["state"] = t(state)
        return TensorDict(out, batch_size=[K], device=dev)


def _box_spec(space, n: int, device):
    """A gymnasium ``Box`` of one agent as the (n, …) spec of the group."""
    low = np.broadcast_to(np.asarray(space.low, np.float32), (n,) + space.shape)
    high = np.broadcast_to(np.asarray(space.high, np.float32), (n,) + space.shape)
    if np.all(np.isinf(low)) and np.all(np.isinf(high)):
        return Unbounded(shape=(n,) + space.shape, dtype=torch.float32, device=device)
    return Bounded(torch.as_tensor(low.copy()), torch.as_tensor(high.copy()), shape=(n,) + space.shape,
                   dtype=torch.float32, device=device)
