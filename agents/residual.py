"""Residual formulation on top of the scripted fixed-time baseline.

For agent i with observation o_i::

    a_i = clip(a_base_i(o_i) + α ⊙ a_res_i(ô_i), −1, 1)      (physical input components)
    a_i[input_dim:] = a_base_i[input_dim:]                    (messages, unchanged)

``a_base`` is the baseline's normalised action (``FixedTimeWMRPolicy`` in distributed
mode: inputs in [−1, 1], then the messages u_j + d̂_j), ``a_res ∈ [−1, 1]^input_dim``
the network's output, α one gain per input component.  The messages pass through
unchanged, so the neighbours' protocol (10) keeps closing its loop with the baseline's
values and the residual stays a local correction.

α (``DEFAULT_ALPHA = 0.3`` on both WMR inputs): the residual's authority is then
±3 rad/s² and ±1.5 m/s², ten times the disturbance bound k̄ = (0.3, 0.15) and about
ten times the baseline's rms inputs over an episode (0.35 rad/s², 0.20 m/s² measured
on the paper setup), enough to cancel the sign-term chattering (chattering index
≈ 0.11), to compensate link delays, lags or saturation and to reshape the transient;
and a residual moves the input by at most 30 % of full scale, so a poor one perturbs
the sliding-mode law rather than replacing it (the law keeps reacting to the errors
it causes).  α = 0 reproduces the baseline bit for bit (tested).

Residual observation ô_i (``ResidualController.observe``; the choice, and why):

1. the agent's own env observation row o_i / ``observation_scale`` (fixed scales per
   named slice of ``core.layout``: slot error 0.25 m, heading 0.6 rad, ω 1 rad/s,
   v 0.5 m/s, messages by the input scale, message ages 10 steps, the rest 1):
   exactly what agent i may see under the information structure;
2. the baseline's normalised physical action a_base_i (already in [−1, 1]): the
   residual is a correction of that action, and clipping makes the final action
   depend on it;
3. the baseline's sliding variables s_i (``policy.last["s"]``) / ``S_SCALE`` and its
   disturbance estimates d̂_i / k̄ (per channel): the baseline's internal memory (the
   surface integrals, the observer state) is not a function of o_i, so without them
   the residual's input would not determine the baseline's behaviour; d̂ also makes
   the disturbance visible (the residual can compensate the observer's lag);
4. the agent's own previous final input a_i(t−1) (zero after a reset): with it the
   residual can low-pass the sign-term chattering of the protocol, which a memoryless
   function of o_i cannot.  ``prev_input=False`` leaves it out (an ablation: the action
   sets this feature of the next observation directly, which a bootstrapping critic can
   exploit).

5. with ``body_frame=True`` (WMR only; placed before 4.), six features in the robot's own frame: the
   slot error P_i rotated by the measured heading θ_i = θ0 + (θ_i − θ0) (along-track,
   cross-track, / 0.25 m), the heading error as (cos, sin), and the leader's velocity
   relative to the robot's, v0·(cos, −sin)(θ_i − θ0) − (v_i, 0), / 0.5 m/s.  Steering a
   unicycle to its slot needs the error in its own frame, a product of the world-frame
   error and trigonometric functions of two observed angles that an MLP would have to
   learn.  These are −[x_e, y_e], cos/sin of −θ_e and the v0/v_i terms of ẋ_e, ẏ_e of
   the corrected Kanayama errors (16)–(18) the baseline uses (docs/derivation.md, section C).

Every term is a fixed, documented scale followed by a clip to ±``OBS_CLIP`` (no
running statistics), so the features are a pure function of the trajectory and
reproducible bit for bit.  Pure RL (``mode="pure"``) sees 1. and 4. (and 5.) only and its
action, times α (``PURE_ALPHA`` = 1 by default: the whole range), is the normalised
input (messages zero).

The baseline's disturbance observer is told the input really commanded (the final
action), not the baseline's own proposal: ``sigma ← sigma + dt·(u_final − u_base)``
after ``act`` (the observer's documented Euler update is linear in u).  Otherwise
the observer would estimate d + α·a_res and the baseline would cancel the residual in
fixed time.  ``observer_sees_residual=False`` turns that off (for ablations).

A baseline with an input filter (``input_filter_tau`` τ > 0, the tuned presets) low-passes
its own command; the residual goes through the same filter, so the network cannot
reinject the sensor noise the filter removes: the filter's input is a_law + α·a_res,
i.e. a_i = clip(a_filt_i + α·β·a_res_i, −1, 1) with β = 1 − exp(−dt/τ), and the filter
continues from a_i (``continue_filter_from``).  The residual's authority is then α in steady
state and α·β within one step.

The baseline under the residual is the fixed-time law of the env family with a named
WMR parameter set (``baseline_params``: ``"default"``, ``"tuned"`` — the preset of the
env's scenario with its input filter —, ``"tuned:<scenario>"``, ``"alternate"`` …).
:func:`baseline_spec` resolves the name to a full record (every gain, the filter time
constant, the closure); a checkpoint stores that record, so an agent is rebuilt on
exactly the baseline it was trained on even after the presets are re-tuned.
"""
from __future__ import annotations

import copy
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Union

import numpy as np

from baselines.interface import dispatch

from ftform_env.wmr import OWN_SCALE as _WMR_OWN_SCALE

from .common import DEFAULT_MODEL, core_env, core_of, family, models_with

__all__ = [
    "DEFAULT_ALPHA",
    "MAX_ALPHA",
    "MAX_BASELINE_PARAM",
    "PURE_ALPHA",
    "OBS_CLIP",
    "S_SCALE",
    "AGE_SCALE",
    "BODY_FRAME_FEATURES",
    "MODES",
    "observation_scale",
    "residual_obs_size",
    "residual_obs_dim",
    "BASELINE_MODE",
    "baseline_spec",
    "build_baseline",
    "ResidualController",
    "ResidualAgent",
    "alpha_vector",
    "zero_init_residual_head",
    "initial_log_std",
]

DEFAULT_ALPHA = 0.3
#: Largest α: at α = 2 the residual moves any baseline input across the whole normalised
#: range [−1, 1] (pure RL: twice the range); beyond, every non-zero residual saturates.
MAX_ALPHA = 2.0
#: Largest gain or exponent of a baseline record (:func:`baseline_spec`): the tuned search
#: spans 0.01 … 20, so this is far beyond use, and a law beyond it saturates every input.
MAX_BASELINE_PARAM = 1e6
OBS_CLIP = 10.0
#: scale of the sliding variables s (attitude, position surface): measured |s| ≤ 0.41
#: during the paper experiment's transient (20 s, 10 seeds), 99th percentile 0.02.
S_SCALE = 0.1
#: scale of message ages (control steps) in the observation, when the env has them.
AGE_SCALE = 10.0
#: fixed scales of the WMR's own observation block [P_x, P_y, θ−θ0, ω, v] (m, m, rad, rad/s, m/s),
#: as the model declares them (``Capabilities.observation_scales``)
WMR_OWN_SCALE = _WMR_OWN_SCALE
#: size of the body-frame features (``body_frame=True``)
BODY_FRAME_FEATURES = 6
MODES = ("residual", "pure")
#: α of pure RL when none is given: the network's action is the whole normalised input.
PURE_ALPHA = 1.0
#: initial log-std of the Gaussian policies: residual starts near the baseline (std 0.135
#: before the α gain), pure RL has to explore from scratch.
LOG_STD_INIT = {"residual": -2.0, "pure": -0.5}


def initial_log_std(mode: str) -> float:
    return LOG_STD_INIT[mode]


def alpha_vector(alpha: Union[float, Sequence[float]], input_dim: int) -> np.ndarray:
    """α as one gain in [0, ``MAX_ALPHA``] per physical input component."""
    a = np.asarray(alpha, dtype=np.float64).reshape(-1)
    if a.size == 1:
        a = np.full(input_dim, float(a[0]))
    if a.shape != (input_dim,):
        raise ValueError(f"alpha must be one number or {input_dim} numbers (one per input component), got {a.tolist()}")
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > MAX_ALPHA):
        raise ValueError(f"alpha must be finite, >= 0 and <= {MAX_ALPHA:g} (a larger gain only saturates the input), "
                         f"got {a.tolist()}")
    return a


def observation_scale(core) -> np.ndarray:
    """Fixed per-component scale of an agent's env observation (see the module doc).

    Built from ``core.layout`` by name, so new fields the env adds later fall back to
    scale 1 (and the ±OBS_CLIP clip) instead of shifting the others."""
    L = core.layout
    size = int(L["size"])
    scale = np.ones(size)
    scale_in = np.asarray(core.input_scale(), dtype=np.float64)
    m = int(core.message_dim)
    own_sl = L.get("own")
    own_size = own_sl.stop - own_sl.start if isinstance(own_sl, slice) else 0
    # the model's declared magnitudes (WMR: own block [P_x, P_y, θ−θ0, ω, v] and the
    # reference block); a block without one, or of another size, keeps scale 1
    ref_vals = {k: np.array(v) for k, v in core.model.capabilities.observation_scales.items()}
    own = ref_vals.pop("own", None)
    if own is None or own.size != own_size:
        own = np.ones(own_size)
    for name, sl in L.items():
        if not isinstance(sl, slice):
            continue
        n = sl.stop - sl.start
        if name == "own" and n == own.size:
            scale[sl] = own
        elif name in ref_vals and n == ref_vals[name].size:
            scale[sl] = ref_vals[name]
        elif name.endswith("age"):
            scale[sl] = AGE_SCALE
        elif name == "neighbors":
            per = int(L["neighbor_size"])
            k = n // per if per else 0
            # a slot is [neighbour's own block, its message, a_ij, age] (or [.., flag]
            # without message ages): block and message scaled, a_ij/flag 1, age AGE_SCALE
            slot = np.ones(per)
            if per >= own.size + m:
                slot[: own.size] = own
                # messages carry u_j + d̂_j in physical units: normalise by the input scale
                slot[own.size : own.size + m] = np.resize(scale_in, m)
                if per == own.size + m + 2:
                    slot[-1] = AGE_SCALE
            scale[sl] = np.tile(slot, k)
    return scale


def residual_obs_size(obs_dim: int, input_dim: int, mode: str = "residual", prev_input: bool = True,
                      body_frame: bool = False) -> int:
    """Size of the residual network's observation: O + (I + I + I if residual) + (I if
    ``prev_input``) + (``BODY_FRAME_FEATURES`` if ``body_frame``)."""
    i = int(input_dim)
    return (int(obs_dim) + (3 * i if mode == "residual" else 0) + (i if prev_input else 0)
            + (BODY_FRAME_FEATURES if body_frame else 0))


def residual_obs_dim(core, mode: str = "residual", prev_input: bool = True, body_frame: bool = False) -> int:
    """:func:`residual_obs_size` of a batch core."""
    return residual_obs_size(core.obs_dim, core.input_dim, mode, prev_input, body_frame)


def body_frame_features(obs: np.ndarray, layout, own_scale: Sequence[float] = WMR_OWN_SCALE) -> np.ndarray:
    """Feature 5 of the module doc from the observations ``(..., O)`` of a model with
    ``Capabilities.body_frame`` (the WMR): ``(..., 6)``, scaled by ``own_scale`` (the own
    block's position and speed magnitudes) and clipped to ±OBS_CLIP."""
    own, ref = obs[..., layout["own"]], obs[..., layout["reference"]]
    px, py, e, v = own[..., 0], own[..., 1], own[..., 2], own[..., 4]
    c0, s0, v0 = ref[..., 0], ref[..., 1], ref[..., 5]
    ce, se = np.cos(e), np.sin(e)
    c, s = c0 * ce - s0 * se, s0 * ce + c0 * se  # cos θ_i, sin θ_i
    p_scale, v_scale = own_scale[0], own_scale[4]
    f = np.stack([(c * px + s * py) / p_scale, (c * py - s * px) / p_scale, ce, se,
                  (v0 * ce - v) / v_scale, -v0 * se / v_scale], axis=-1)
    return np.clip(f, -OBS_CLIP, OBS_CLIP)


#: The closure of the residual's baseline (the WMR law on the leader broadcast).
BASELINE_MODE = "broadcast"
#: the same closure's name in records written before the WMR modes were named for what they need
_LEGACY_MODES = {"distributed": BASELINE_MODE}


def baseline_spec(core, params: Union[str, Mapping[str, Any], None] = None,
                  env_family: Optional[str] = None) -> Optional[Dict[str, Any]]:
    """The full, JSON-able record of the residual's fixed-time baseline.

    Parameters
    ----------
    core : WMRBatch or HMASBatch
        The batch core the baseline will drive (its scenario picks ``"tuned"``).
    params : str, dict or None
        A preset name (:mod:`baselines.presets`; None = ``"default"``), or a record
        returned earlier by this function (validated again).
    env_family : str, optional
        The registered robot model; taken from the core when omitted.

    Returns
    -------
    dict or None
        ``{"law": "fixed-time", "mode", "params_name", "params", "input_filter_tau"}``
        for a model with ``Capabilities.tuned_presets`` (the WMR); None for one whose
        baseline has one parameter set (the HMAS).
    """
    fam = family(env_family or core.model.name)
    if not fam.capabilities.tuned_presets:
        if params not in (None, "default"):
            raise ValueError(f"baseline_params: the {fam.name} baseline has only its default parameter set, got {params!r}")
        return None
    from baselines.presets import resolve_wmr, wmr_params_from_dict, wmr_params_to_dict

    if isinstance(params, Mapping):
        missing = [k for k in ("law", "mode", "params", "input_filter_tau") if k not in params]
        if missing:
            raise ValueError(f"baseline record lacks {', '.join(missing)}: {dict(params)}")
        if params["law"] != "fixed-time" or _LEGACY_MODES.get(params["mode"], params["mode"]) != BASELINE_MODE:
            raise ValueError(f"baseline record: law {params['law']!r} / mode {params['mode']!r} is not "
                             f"'fixed-time' / {BASELINE_MODE!r}")
        p, tau = wmr_params_from_dict(params["params"]), float(params["input_filter_tau"])
        name = str(params.get("params_name", "custom"))
    else:
        name = "default" if params is None else params
        p, tau = resolve_wmr(name, scenario=core.config.scenario, law="fixed-time")
    if not (tau >= 0.0 and np.isfinite(tau)):
        raise ValueError(f"baseline record: input_filter_tau = {tau!r} must be finite and >= 0")
    record = wmr_params_to_dict(p)
    for where, v in _numbers(record):
        if not abs(v) <= MAX_BASELINE_PARAM:
            raise ValueError(f"baseline record: params.{where} = {v!r} exceeds {MAX_BASELINE_PARAM:g} (a law beyond it "
                             f"saturates every input)")
    return {"law": "fixed-time", "mode": BASELINE_MODE, "params_name": name, "params": record,
            "input_filter_tau": tau}


def _numbers(node, where: str = ""):
    """(dotted path, value) of every number in a nested params record."""
    if isinstance(node, Mapping):
        for k, v in node.items():
            yield from _numbers(v, f"{where}.{k}" if where else str(k))
    elif isinstance(node, (list, tuple)):
        for i, v in enumerate(node):
            yield from _numbers(v, f"{where}[{i}]")
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield where, float(node)


def build_baseline(env, spec: Optional[Mapping[str, Any]], env_family: str = DEFAULT_MODEL):
    """The fixed-time policy a :func:`baseline_spec` record describes (None: the family default)."""
    fam = family(env_family)
    if spec is None:
        return fam.fixed_time_cls(env)
    from baselines.presets import wmr_params_from_dict

    # the baseline as it was trained against: no leader-age prediction unless the record says so
    return fam.fixed_time_cls(env, params=wmr_params_from_dict(spec["params"]),
                              mode=_LEGACY_MODES.get(spec["mode"], spec["mode"]),
                              input_filter_tau=float(spec["input_filter_tau"]),
                              leader_prediction=bool(spec.get("leader_prediction", False)))


class ResidualController:
    """The residual formulation on a batch ``(B, N, ·)``, shared by the SB3 VecEnv
    adapter, the centralised Gymnasium wrapper and the loaded agents.

    ``observe(obs (B,N,O))`` runs the baseline (residual mode) and returns the residual
    observation ``(B,N,R) float32``; ``combine(a_res (B,N,I))`` returns the env action
    ``(B,N,A) float64`` and records ``last`` = {a_base, a_res, action}.  Call them
    alternately, once per control step."""

    def __init__(self, env, mode: str = "residual", alpha: Union[float, Sequence[float], None] = None,
                 baseline: Any = None, env_family: Optional[str] = None, observer_sees_residual: bool = True,
                 baseline_params: Union[str, Mapping[str, Any], None] = None, prev_input: bool = True,
                 body_frame: bool = False):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        core = core_of(env)
        if body_frame and (not core.model.capabilities.body_frame or "reference" not in core.layout):
            from ftform_env.model_registry import get_model

            raise ValueError(f"body_frame applies to the {' / '.join(get_model(m).title for m in models_with('body_frame'))} "
                             f"(a heading to rotate by); the {core.model.name} model has none")
        self.core = core
        self.mode = mode
        self.n, self.input_dim, self.action_dim = core.n, int(core.input_dim), int(core.action_dim)
        # None: DEFAULT_ALPHA on the residual, PURE_ALPHA (the whole range) for pure RL
        self.alpha = alpha_vector((PURE_ALPHA if mode == "pure" else DEFAULT_ALPHA) if alpha is None else alpha, self.input_dim)
        self.input_scale = np.asarray(core.input_scale(), dtype=np.float64)
        self.env_family = env_family or core.model.name
        self.observer_sees_residual = bool(observer_sees_residual)
        self.baseline_spec: Optional[Dict[str, Any]] = None
        if mode == "residual":
            if baseline is None and not core.model.capabilities.residual:
                raise ValueError(f"the residual mode corrects a fixed-time law, and the {core.model.name} model has none "
                                 f"(its scripted laws: {', '.join(core.model.capabilities.laws) or 'none'}); use the pure "
                                 "mode (ftform train --pure-rl)")
            if baseline is not None:
                if baseline_params is not None:
                    raise ValueError("give a baseline object or baseline_params, not both")
                self.baseline = baseline
            else:
                self.baseline_spec = baseline_spec(core, baseline_params, self.env_family)
                self.baseline = build_baseline(core_env(core), self.baseline_spec, self.env_family)
        else:
            if baseline_params is not None:
                raise ValueError("baseline_params applies to the residual mode only (pure RL has no baseline)")
            self.baseline = None
        # the residual enters before the baseline's input filter: α·β per step, accumulated
        # by the filter (the filter continues from the input really sent)
        self.residual_gain = self.alpha * float(getattr(self.baseline, "filter_gain", 1.0))
        self.obs_scale = observation_scale(core)
        kb = np.asarray(core.config.disturbance.bound(self.input_dim), dtype=np.float64).reshape(-1)
        self.dhat_scale = np.where(kb > 0, kb, 1.0)
        #: whether feature 4 (the previous final input) is in the observation
        self.prev_input = bool(prev_input)
        #: whether feature 5 (the body-frame features) is in the observation
        self.body_frame = bool(body_frame)
        self._own_scale = core.model.capabilities.observation_scales.get("own", WMR_OWN_SCALE)
        self.obs_dim = residual_obs_dim(core, mode, self.prev_input, self.body_frame)
        self._prev: Optional[np.ndarray] = None
        self._base: Optional[np.ndarray] = None
        self.last: Dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ state
    def reset(self, ids=None) -> None:
        """Forget the baseline's state and the previous input (all rows, or batch rows ``ids``)."""
        if self.baseline is not None:
            self.baseline.reset(ids=ids)
        if ids is None or self._prev is None:
            self._prev = None
        else:
            self._prev[np.asarray(ids)] = 0.0

    def shadow(self) -> "ResidualController":
        """An independent copy of the state (the core is shared, not copied)."""
        return copy.deepcopy(self, {id(self.core): self.core})

    # ------------------------------------------------------------------ the two halves
    def observe(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[1:] != (self.n, self.core.obs_dim):
            raise ValueError(f"observations must have shape (B, {self.n}, {self.core.obs_dim}), got {obs.shape}")
        B = obs.shape[0]
        if self._prev is None or self._prev.shape[0] != B:
            self._prev = np.zeros((B, self.n, self.input_dim))
        feats = [np.clip(obs / self.obs_scale, -OBS_CLIP, OBS_CLIP)]
        if self.baseline is not None:
            base = self.baseline.act(obs)
            last = self.baseline.last
            feats += [base[..., : self.input_dim],
                      np.clip(np.asarray(last["s"]) / S_SCALE, -OBS_CLIP, OBS_CLIP),
                      np.clip(np.asarray(last["d_hat"]) / self.dhat_scale, -OBS_CLIP, OBS_CLIP)]
        else:
            base = np.zeros((B, self.n, self.action_dim))
        if self.body_frame:
            feats.append(body_frame_features(obs, self.core.layout, self._own_scale))
        if self.prev_input:
            feats.append(self._prev)
        self._base = base
        return np.concatenate(feats, axis=-1).astype(np.float32)

    def combine(self, a_res: np.ndarray) -> np.ndarray:
        if self._base is None:
            raise RuntimeError("combine() before observe()")
        base = self._base
        a_res = np.clip(np.asarray(a_res, dtype=np.float64).reshape(base.shape[0], self.n, self.input_dim), -1.0, 1.0)
        I = self.input_dim
        if self.baseline is not None:
            act = base.copy()
            act[..., :I] = np.clip(base[..., :I] + self.residual_gain * a_res, -1.0, 1.0)
            if self.observer_sees_residual:
                self._feed_applied_input(base[..., :I], act[..., :I])
            elif hasattr(self.baseline, "continue_filter_from"):
                self.baseline.continue_filter_from(act[..., :I])
        else:
            act = np.zeros_like(base)
            act[..., :I] = self.alpha * a_res
        self._prev = act[..., :I].copy()
        self.last = {"a_base": base[..., :I], "a_res": a_res, "action": act}
        self._base = None
        return act

    def _feed_applied_input(self, a_base: np.ndarray, a_final: np.ndarray) -> None:
        """Tell the baseline's observer the input commanded in the end (see the module doc)."""
        self.baseline.observe_applied(a_final)


class ResidualAgent:
    """A residual (or pure-RL) agent with the interface of the scripted baselines:
    ``reset(seed=None, ids=None)``, ``__call__(dict | (N,O) | (B,N,O))``, ``act(obs)``.

    ``residual_fn`` maps residual observations ``(M, R) float32`` to ``(M, I)`` in
    [−1, 1] (a trained network's deterministic action; ``None`` = exactly zero); the rows
    are ``b·N + i``.  A residual function with a memory (a recurrent network) has a
    ``reset(rows=None)``, which :meth:`reset` calls with the rows of the batch rows it
    resets."""

    def __init__(self, env, residual_fn: Optional[Callable[[np.ndarray], np.ndarray]] = None, mode: str = "residual",
                 alpha: Union[float, Sequence[float], None] = None, baseline: Any = None, metadata: Optional[dict] = None,
                 observer_sees_residual: bool = True, baseline_params: Union[str, Mapping[str, Any], None] = None,
                 prev_input: bool = True, body_frame: bool = False):
        self.controller = ResidualController(env, mode=mode, alpha=alpha, baseline=baseline,
                                             observer_sees_residual=observer_sees_residual, baseline_params=baseline_params,
                                             prev_input=prev_input, body_frame=body_frame)
        c = self.controller
        self.core, self.mode, self.alpha = c.core, c.mode, c.alpha
        self.n = c.n
        self.residual_fn = residual_fn
        self.metadata = dict(metadata or {})
        self.agents = [f"follower_{i}" for i in range(self.n)]
        self.last: Dict[str, np.ndarray] = {}

    @property
    def baseline(self):
        return self.controller.baseline

    def reset(self, seed: Optional[int] = None, ids=None) -> None:
        """Forget the internal state (the network is deterministic; ``seed`` is accepted
        for a uniform interface).  ``ids``: only those batch rows."""
        self.controller.reset(ids=ids)
        fn_reset = getattr(self.residual_fn, "reset", None)
        if fn_reset is not None:
            if ids is None:
                fn_reset()
            else:
                ids = np.atleast_1d(np.asarray(ids, dtype=np.int64))
                fn_reset((ids[:, None] * self.n + np.arange(self.n)[None, :]).reshape(-1))

    def __call__(self, observations):
        return dispatch(self.act, self.agents, observations)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(B, N, O) observations → (B, N, A) actions."""
        c = self.controller
        r = c.observe(obs)
        B = r.shape[0]
        if self.residual_fn is None:
            a_res = np.zeros((B, self.n, c.input_dim))
        else:
            a_res = np.asarray(self.residual_fn(r.reshape(B * self.n, -1)), dtype=np.float64).reshape(B, self.n, c.input_dim)
        act = c.combine(a_res)
        last = dict(c.baseline.last) if c.baseline is not None else {}
        last.update(c.last)
        last["u_applied"] = act[..., : c.input_dim] * c.input_scale
        last.setdefault("d_hat", np.zeros_like(last["u_applied"]))
        last.setdefault("s", np.zeros_like(last["u_applied"]))
        self.last = last
        return act


# --------------------------------------------------------------------------- torch heads
def zero_init_residual_head(model, log_std_init: Optional[float] = None) -> None:
    """Zero the last layer of an SB3 PPO/SAC actor so the deterministic residual is
    exactly 0 at the start (PPO: ``action_net``; SAC: ``actor.mu``, and the state-
    dependent ``actor.log_std`` layer set to the constant ``log_std_init``)."""
    import torch

    pol = model.policy
    with torch.no_grad():
        if hasattr(pol, "action_net"):  # PPO / A2C ActorCriticPolicy
            pol.action_net.weight.zero_()
            pol.action_net.bias.zero_()
            if log_std_init is not None and isinstance(getattr(pol, "log_std", None), torch.nn.Parameter):
                pol.log_std.fill_(float(log_std_init))
        elif hasattr(pol, "actor") and hasattr(pol.actor, "mu"):  # SAC / TD3
            mu = pol.actor.mu
            mu = mu[0] if isinstance(mu, torch.nn.Sequential) else mu
            mu.weight.zero_()
            mu.bias.zero_()
            ls = getattr(pol.actor, "log_std", None)
            if log_std_init is not None and isinstance(ls, torch.nn.Linear):
                ls.weight.zero_()
                ls.bias.fill_(float(log_std_init))
            tgt = getattr(pol, "actor_target", None)
            if tgt is not None:
                tgt.load_state_dict(pol.actor.state_dict())
        else:
            raise TypeError(f"do not know the residual head of {type(pol).__name__}")
