"""A batched TorchRL env of the residual formation task (needs the ``marl`` extra).

:class:`FormationBatchedEnv` is K teams on one batch core, stepped at once, as a TorchRL
``EnvBase`` of ``batch_size = [K]``: the layout of TorchRL's ``VmasEnv`` and the keys of
the per-team ``PettingZooWrapper`` view (:class:`agents.benchmarl_task.FormationTorchRLEnv`),
so BenchMARL, and any TorchRL collector, uses it as it is, without a ``SerialEnv`` of K
one-team envs around it.  The residual formulation, the seeding and the episode ends are
:class:`agents.vec_adapter.FormationVecEnv`'s (one implementation):

* team k's first episode after ``set_seed(s)`` is the PettingZoo env's ``reset(seed=s + k)``
  (so it equals the per-team view seeded with ``s + k``), its e-th restart after that
  ``episode_streams(s + k, e)``;
* the rewards are the env's, no divergence penalty (the per-team task's), unless
  ``reward``, ``reward_scale`` and ``divergence_penalty`` say otherwise (then they are
  ``FormationVecEnv``'s: the comparison cost's density, the hold or the bound penalty);
* a team that ends (diverges, is truncated, or its baseline refuses a protocol message)
  is marked done; the next ``reset`` (TorchRL's ``step_and_maybe_reset`` sends the
  ``"_reset"`` mask) starts its next episode while the others go on.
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

from .residual import OBS_CLIP
from .vec_adapter import FormationVecEnv

__all__ = ["FormationBatchedEnv"]


class FormationBatchedEnv(EnvBase):
    r"""
    ## Description

    K teams of the residual formation task (``wmr_formation_v0`` or ``hmas_formation_v0``
    inside :class:`agents.wrappers.ResidualParallelEnv`) in one TorchRL env of
    ``batch_size = [K]``, stepped by one call of the compiled batch core.  Team k with
    seed s + k steps exactly as the one-team view seeded with s + k.

    ## Action space

    ``(group, "action")``: ``Bounded(-1, 1, (K, N, I), float32)``, the residual a_res of
    each follower (I = 2 for the WMR, ``dim`` for the HMAS); values outside are clipped,
    a non-finite value raises ``ValueError``.

    ## Observation space

    | key | shape | meaning |
    |-----|-------|---------|
    | ``(group, "observation")`` | (K, N, R) in [−10, 10] | the residual observation (``ResidualParallelEnv``'s table) |
    | ``(group, "info", key)`` | (K, N, …) | the env's infos, ``a_base`` and ``a_res`` |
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
    or its baseline refuses a protocol message, ``truncated`` at ``max_cycles``.

    ## Arguments

    ``env_options``: the ``parallel_env`` options (``scenario``, ``max_cycles`` …).
    ``family``: ``"wmr"`` or ``"hmas"``.  ``alpha``: the residual gain, one or one per
    input (≥ 0).  ``num_envs``: K ≥ 1.  ``seed``: the seed of the first reset (None:
    fresh entropy).  ``device``: the tensors' device.  ``return_state``: whether to
    return ``"state"`` (MAPPO's critic reads it).  ``group``: the group's name.
    ``baseline_params``: the fixed-time baseline's preset (``"default"``, ``"tuned"``).
    ``reward``, ``reward_scale``, ``divergence_penalty``: as ``FormationVecEnv``'s
    (defaults ``"env"``, 1, ``"none"``).

    ## Reset

    ``reset()`` starts every team.  With a ``"_reset"`` mask (or the group's), it starts
    the masked teams that are done; the env restarts an ended team as it ends, so the
    reset returns that new episode.  Masking a team that is still running raises
    ``ValueError`` (the baseline's state cannot go back to a reset alone), and so does
    stepping a team that is done without a reset.
    """

    _batch_locked = True

    def __init__(self, env_options: Mapping[str, Any], family: str, alpha: Sequence[float], num_envs: int,
                 seed: Optional[int] = None, device="cpu", return_state: bool = True, group: str = "agents",
                 baseline_params: Optional[str] = None, reward: str = "env", reward_scale: float = 1.0,
                 divergence_penalty: str = "none"):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.vec = FormationVecEnv(env_kwargs=dict(env_options), teams=int(num_envs), mode="residual",
                                   alpha=list(alpha), env=family, reward=reward, reward_scale=reward_scale,
                                   divergence_penalty=divergence_penalty, baseline_params=baseline_params)
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.group = str(group)
        self.return_state = bool(return_state)
        self.n_agents = self.vec.n_agents
        agents, info_shapes, state_dim = self._probe()
        self.agent_names = agents
        self.group_map = {self.group: self.agent_names}
        self._done = np.ones(int(num_envs), dtype=bool)  # no episode started yet
        self._started = False
        self._make_specs(info_shapes, state_dim)
        if seed is not None:
            self.set_seed(int(seed))

    def _probe(self):
        """The agents, the shapes of one agent's infos and the state size, from one team."""
        from ftform_env import hmas_formation_v0, wmr_formation_v0

        module = wmr_formation_v0 if self.vec.env_family == "wmr" else hmas_formation_v0
        env = module.parallel_env(**self.vec.env_kwargs)
        try:
            _, infos = env.reset(seed=0)
            agents = list(env.possible_agents)
            shapes = {k: tuple(np.shape(v)) for k, v in infos[agents[0]].items()}
            return agents, shapes, int(np.shape(env.state())[-1])
        finally:
            env.close()

    # ------------------------------------------------------------------ specs
    def _make_specs(self, info_shapes: Dict[str, tuple], state_dim: int) -> None:
        N, I, R = self.n_agents, self.vec.core.input_dim, self.vec.controller.obs_dim
        dev = self.device
        info_shapes = dict(info_shapes, a_base=(I,), a_res=(I,))
        self._info_keys = tuple(sorted(info_shapes))
        info = Composite({k: Unbounded(shape=(N,) + info_shapes[k], dtype=torch.float32, device=dev)
                          for k in self._info_keys}, shape=(N,), device=dev)
        group_obs = Composite(observation=Bounded(-OBS_CLIP, OBS_CLIP, shape=(N, R), dtype=torch.float32, device=dev),
                              info=info, shape=(N,), device=dev)
        obs = Composite({self.group: group_obs}, device=dev)
        if self.return_state:
            obs["state"] = Unbounded(shape=(state_dim,), dtype=torch.float32, device=dev)
        self.full_observation_spec_unbatched = obs
        self.full_action_spec_unbatched = Composite(
            {self.group: Composite(action=Bounded(-1.0, 1.0, shape=(N, I), dtype=torch.float32, device=dev),
                                   shape=(N,), device=dev)}, device=dev)
        self.full_reward_spec_unbatched = Composite(
            {self.group: Composite(reward=Unbounded(shape=(N, 1), dtype=torch.float32, device=dev),
                                   shape=(N,), device=dev)}, device=dev)

        def flags(shape):
            return {k: Categorical(n=2, shape=shape, dtype=torch.bool, device=dev)
                    for k in ("done", "terminated", "truncated")}

        self.full_done_spec_unbatched = Composite(
            {**flags((1,)), self.group: Composite(flags((N, 1)), shape=(N,), device=dev)}, device=dev)

    def _core_infos(self) -> Dict[str, np.ndarray]:
        core = self.vec.core
        return core.infos(np.zeros(core.batch, dtype=bool), np.zeros((core.batch, core.n)))

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: Optional[int]) -> None:
        self.vec.seed(seed)

    def _reset(self, tensordict=None, **kwargs) -> TensorDict:
        mask = self._reset_mask(tensordict)
        running = mask & ~self._done
        if not self._started or (running.any() and mask.all()):
            self.vec.reset()  # every team, with the seeds of set_seed (then the next episodes)
            self._started = True
            self._done[:] = False
        elif running.any():
            raise ValueError(f"cannot reset team(s) {np.flatnonzero(running).tolist()} while they run: only "
                             "teams that are done restart alone (reset every team instead)")
        else:  # the env restarted them as they ended
            self._done &= ~mask
        zeros = np.zeros((self.batch_size[0], self.n_agents, self.vec.core.input_dim))
        infos = dict(self._core_infos(), a_base=zeros, a_res=zeros)
        state = self.vec.core.state() if self.return_state else None
        false = np.zeros(self.batch_size[0], dtype=bool)
        return self._output(self.vec._obs, infos, state, false, false, reward=None)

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
            raise ValueError(f"non-finite residual action at (team, agent) {bad[:5].tolist()}")
        out = self.vec.step_teams(a, keep_state=self.return_state)
        self._done = out.terminated | out.truncated
        infos = dict(out.info, a_base=out.a_base, a_res=out.a_res)
        return self._output(out.final_obs, infos, out.state, out.terminated, out.truncated, reward=out.reward)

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
