"""Native Gymnasium ``VectorEnv`` of the formation envs: B = ``num_envs`` teams of one
batch core (``TeamBatch``) stepped in lock-step, no Python loop over envs
or agents in ``step``.

Each sub-env is the joint single-agent view (``JointFormationEnv``, what
``gymnasium.make("ftform/WMRFormation-v0")`` returns): observation = the agents'
observations concatenated agent-major, ``(N·O,)`` float32; action ``(N·A,)``; reward =
mean of the agents' rewards; infos = per-agent arrays, here with a leading
``num_envs`` axis (``(num_envs, N, …)``).  Sub-env k reset with seed s_k runs exactly the
episode of ``gymnasium.make(id).reset(seed=s_k)`` under the same actions, and an
autoreset continues that sub-env's RNG streams like a seed-less ``reset()`` of the
single env does.

Autoreset is Gymnasium's default ``NEXT_STEP`` mode: after a step in which sub-env k
terminated or truncated, the next ``step`` ignores k's action, resets k and returns its
reset observation with reward 0 and ``terminated = truncated = False``.
"""
from __future__ import annotations

import numbers
from typing import Any, Optional

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validation import check_seed, real_array
from ..config import MAX_STATE
from ..simulation import TeamBatch, spawn_streams
from .parallel import reset_options_dict

__all__ = ["FormationVectorEnv"]


class FormationVectorEnv(VectorEnv):
    """Base class; the generated subclass of a model sets ``model`` and ``metadata``.

    ``FormationVectorEnv(num_envs, **config)``: ``config`` takes the same options as the
    single env (unknown ones are rejected).  ``render_mode`` must be None.
    ``num_threads`` (None | int >= 1) sets the threads of the compiled step over the
    ``num_envs`` teams (None: ``FTFORM_NUM_THREADS``, else every CPU from 2048 agents
    on); results are bit-identical for every count (see :mod:`ftform_env.threads`).

    ``reset(seed=None | int | list, options=None)``:

    * ``seed=None``: sub-envs that were never reset get fresh entropy
      (``np.random.SeedSequence()``); the others continue their own RNG streams.
    * ``seed=s`` (int): sub-env k is seeded with ``s + k`` (as ``SyncVectorEnv`` does).
    * ``seed=[s_0, …]`` (length ``num_envs``): sub-env k gets ``s_k``; a ``None`` entry
      continues that sub-env's streams (fresh entropy on its first reset).

    ``options``: ``reset_mask`` (bool ``(num_envs,)``, reset only those sub-envs; the
    others keep running and their current observation is returned) and
    ``initial_state`` (``(num_envs,) + state shape``, as the single env's
    ``initial_state`` per sub-env; rows of sub-envs not reset are ignored).  Unknown
    options warn once and are ignored.  Actions must be real numbers (float or int).
    """

    model: Any = None
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    reset_options = ("reset_mask", "initial_state")

    def __init__(self, num_envs: int = 1, **config):
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or int(num_envs) < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.config = self.model.config_cls.from_options(**config)
        if self.config.render_mode is not None:
            raise ValueError(
                f"{type(self).__name__} does not render (render_mode={self.config.render_mode!r}); "
                "use render_mode=None, or gymnasium.make(id, render_mode='rgb_array') for a single rendered env"
            )
        self.render_mode = None
        self.num_envs = int(num_envs)
        self.core = TeamBatch(self.model, self.config, batch=self.num_envs)
        c = self.core
        self.n_agents = c.n
        self._act_shape = (c.n, c.action_dim)
        lo = np.concatenate([-np.ones(c.input_dim), -np.full(c.message_dim, self.config.message_bound)]).astype(np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(c.n * c.obs_dim,), dtype=np.float32)
        self.single_action_space = spaces.Box(np.tile(lo, c.n), np.tile(-lo, c.n), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._state_shape = c.initial_state(np.random.default_rng(0)).shape
        self._streams = [None] * self.num_envs  # opaque per-sub-env stream objects
        self._needs_reset = np.ones(self.num_envs, dtype=bool)  # never reset yet
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    # ------------------------------------------------------------------ helpers
    @property
    def observation_layout(self):
        """Named slices of one agent's block; sub-env observation = N such blocks."""
        return dict(self.core.layout)

    def _seeds(self, seed):
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, numbers.Integral) and not isinstance(seed, (bool, np.bool_)):
            return [check_seed("seed", seed) + k for k in range(self.num_envs)]
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list must have num_envs = {self.num_envs} entries, got {len(seeds)}")
            return [check_seed(f"seed[{k}]", s) for k, s in enumerate(seeds)]
        raise TypeError(f"seed must be None, an int or a list of num_envs ints/None, got {type(seed).__name__}")

    def _mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.arange(self.num_envs)
        m = np.asarray(mask)
        if m.dtype != np.bool_ or m.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {m.dtype} {m.shape}")
        if not m.any():
            raise ValueError("options['reset_mask'] selects no sub-env")
        return np.flatnonzero(m)

    def _initial_states(self, init, ids):
        if init is None:
            return None
        want = (self.num_envs,) + self._state_shape
        arr = real_array("options['initial_state']", init)
        if arr.shape != want:
            raise ValueError(f"options['initial_state'] must have shape {want} (num_envs, state), got {arr.shape}")
        sel = arr[ids]
        if not np.all(np.isfinite(sel)) or np.abs(sel).max(initial=0.0) > MAX_STATE:
            raise ValueError(f"options['initial_state'] must be finite and at most {MAX_STATE:g} in magnitude")
        return [arr[k] for k in ids]

    # ------------------------------------------------------------------ API
    def reset(self, *, seed=None, options: Optional[dict] = None):
        seeds = self._seeds(seed)
        options = reset_options_dict(self, options, self.reset_options)
        ids = self._mask(options.get("reset_mask"))
        init = self._initial_states(options.get("initial_state"), ids)
        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            super().reset(seed=int(seed))  # the VectorEnv's own np_random, unused by the sim
        fresh = [k for k in ids.tolist() if seeds[k] is None and self._streams[k] is None]
        children = iter(np.random.SeedSequence().spawn(len(fresh))) if fresh else iter(())
        for k in ids.tolist():
            if seeds[k] is not None:
                self._streams[k] = spawn_streams(seeds[k])
            elif self._streams[k] is None:
                self._streams[k] = spawn_streams(next(children))
        self.core.reset(ids, [self._streams[k] for k in ids.tolist()], init)
        self._needs_reset[ids] = False
        self._autoreset[ids] = False
        b = self.num_envs
        infos = self.core.infos(np.zeros(b, dtype=bool), np.zeros((b, self.core.n)))
        return self.core.observe().reshape(b, -1), infos

    def step(self, actions):
        if self._needs_reset.any():
            raise RuntimeError(
                f"step() called before reset() of sub-env(s) {np.flatnonzero(self._needs_reset)[:8].tolist()}; call reset() first"
            )
        b = self.num_envs
        a = real_array("actions", actions)
        want = (b, self._act_shape[0] * self._act_shape[1])
        if a.shape != want:
            raise ValueError(f"actions must have shape {want} (num_envs, N*A = {self._act_shape[0]}*{self._act_shape[1]}), got {a.shape}")
        a = a.reshape((b,) + self._act_shape)
        ids = np.flatnonzero(self._autoreset)
        if ids.size:
            # NEXT_STEP: these sub-envs ignore their action this step and are reset below.
            a = a.copy()
            a[ids] = 0.0
        obs, rew, term, trunc, infos = self.core.step(a)
        reward = rew.mean(axis=1)
        if ids.size:
            self.core.reset(ids, [self._streams[k] for k in ids.tolist()])
            obs = self.core.observe()
            reward[ids] = 0.0
            term = term.copy()
            trunc = trunc.copy()
            term[ids] = False
            trunc[ids] = False
            fresh = self.core.infos(np.zeros(b, dtype=bool), np.zeros((b, self.core.n)))
            for k, v in infos.items():
                if not (isinstance(v, np.ndarray) and v.flags.writeable):
                    v = infos[k] = np.array(v)
                v[ids] = fresh[k][ids]
        self._autoreset = term | trunc
        return obs.reshape(b, -1), reward, term, trunc, infos

    def control_spec(self):
        """What a controller may know about the plant (:class:`ftform_env.control_spec.ControlSpec`)."""
        return self.core.control_spec()

    def render(self):
        raise NotImplementedError(f"{type(self).__name__} does not render; use gymnasium.make(id, render_mode='rgb_array')")

    def state(self) -> np.ndarray:
        """Global states of all sub-envs, ``(num_envs, S)`` float32 (as ``ParallelEnv.state``)."""
        return self.core.state().astype(np.float32)

