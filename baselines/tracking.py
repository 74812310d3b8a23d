"""A simple tracking law for the WMR team: a Kanayama kinematic outer loop, a rate PI inner
loop, and the leader-age predictor (docs/derivation.md, section E).

Each follower tracks its own slot, the leader translated by δ_i (eq 16), which moves as a
unicycle with the leader's rates: speed v_r = v0, turn rate ω_r = ω0, heading θ0.  No
disturbance observer.  Two modes, named for where the leader state comes from:

* ``mode="broadcast"`` (default under ``leader_access="broadcast"``): every follower closes
  the law on the leader packet it holds (as the fixed-time law's ``broadcast`` mode does,
  docs/derivation.md §D); no messages, no graph.
* ``mode="distributed"`` (default under ``leader_access="pinned"``): the min-hop relay of
  the leader state over the directed graph (:class:`baselines.leader_relay.WMRLeaderRelay`,
  the one the fixed-time law's ``distributed`` mode runs), then the same law on each
  follower's estimate.  It sends the 9-float relay message (``message_dim >= 9``); a
  follower without an estimate yet applies no input.

It needs no turning leader (nothing is divided by ω0), only v0 > 0 for the cross-track
error to converge.

Per control step, for every agent of the batch at once (B, N):

1. **Leader-age prediction.**  The leader packet a follower holds is ``leader_age``
   steps old; :func:`baselines.leader_prediction.predict_leader` advances it over
   τ = age·dt along the leader model, and the slot error and heading error of the
   observation are re-referred to the predicted leader (``predict=True``).
2. **Kanayama error** of the robot against its slot, in the robot frame::

       [x_e, y_e] = R(θ_i)ᵀ (p0 + δ_i − p_i),    θ_e = θ0 − θ_i.

3. **Kinematic outer loop** (Kanayama et al. 1990), the rates the robot should have::

       v_c = sat_V( v_r cos θ_e + k_x x_e ),
       ω_c = ω_r + v_r (k_y y_e + k_θ sin θ_e).

4. **Rate inner loop** (the WMR has dynamic extension: its inputs are the accelerations
   u1 = ω̇, u2 = v̇, eq 14)::

       u1 = sat_A1( f·ω̇_c + k_ω (ω_c − ω) + k_ωi ∫(ω_c − ω) dt ),
       u2 = sat_A2( f·v̇_c + k_v (v_c − v) + k_vi ∫(v_c − v) dt ),

   with the feed-forward ω̇_c, v̇_c the time derivatives of step 3 along the error
   dynamics ẋ_e = ω y_e − v + v_r cos θ_e, ẏ_e = −ω x_e + v_r sin θ_e, θ̇_e = ω_r − ω
   (no differentiation of measurements), f ∈ [0, 1] its weight, sat_A the robot's
   acceleration limits and sat_V its speed limit.  The integrators run only while the
   command is not held at a limit by them (conditional integration), and each integral
   term stays within ±c·k̄ (k̄ the declared disturbance bound of its channel, c =
   ``integral_bound``): it is there to cancel the disturbance, and the bound keeps it from
   winding up in a transient.

An optional first-order low-pass ``input_filter_tau`` smooths the command, as for the
other scripted laws.

**Obstacle avoidance** (:meth:`TrackingWMRPolicy.avoidance`, docs/derivation.md §E): a
bounded repulsive term from the observation's ``obstacles`` slice (S sensed obstacles,
nearest first: d_k = c_k − p_i in the world frame and the clearance c_k, m), added to the
kinematic commands before the speed limit.  With b_k = R(θ_i)ᵀ d_k/‖d_k‖ the obstacle's
direction in the robot frame, D = ``avoid_distance`` the influence distance and the weight
w_k = clip((D − c_k)/D, 0, 1) · max(b_kx, 0) (only obstacles ahead and within D count)::

    Δω_c = −sat_{K_ω}( K_ω Σ_k w_k sgn(b_ky) ),     Δv_c = −sat_{K_v}( K_v Σ_k w_k ),

(turn away from the side the obstacle is on, sgn(0) = +1, and slow down), K_ω =
``avoid_turn`` [rad/s], K_v = ``avoid_slow`` [m/s]: |Δω_c| ≤ K_ω, 0 ≤ −Δv_c ≤ K_v.
Without an ``obstacles`` slice (no obstacles in the env, or ``sensed=0``), with no obstacle
within D, or with K_ω = K_v = 0, the term is exactly zero and the law is the one above bit
for bit.  Robot–robot avoidance is left out: a follower observes only its in-neighbours
(through their neighbour blocks), not every robot it may touch, so the scene's formation
spacing has to keep the robots apart.

Use::

    policy = TrackingWMRPolicy(env)                       # TrackingParams() defaults
    policy = TrackingWMRPolicy(env, params="tuned")       # the preset of the env's scenario
    actions = policy(observations)                        # dict, (N, O) or (B, N, O)
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import numpy as np

from ftform_env.benchmarks import NotApplicable

from .experiments import QBOT_LIMITS
from .interface import dispatch
from .leader_prediction import predict_leader
from .leader_relay import RELAY_MESSAGE_DIM, WMRLeaderRelay

__all__ = ["TrackingParams", "TrackingWMRPolicy", "resolve_tracking", "LAW", "TRACKING_MODES"]

#: the law's name in the preset files and in ``ftform tune --law``
LAW = "tracking"

#: where the leader state comes from (module doc)
TRACKING_MODES = ("broadcast", "distributed")

#: |u| of a commanded acceleration, as a fraction of its limit, from which the conditional
#: integration counts it as held at the limit
AT_LIMIT = 0.999


@dataclass(frozen=True)
class TrackingParams:
    """Gains and limits of :class:`TrackingWMRPolicy` (validated at construction).

    Parameters
    ----------
    k_x : float
        Along-track gain [1/s] of v_c = v_r cos θ_e + k_x x_e; > 0.
    k_y : float
        Cross-track gain [1/m²] of ω_c = ω_r + v_r (k_y y_e + k_θ sin θ_e); > 0.
    k_theta : float
        Heading gain [1/m] of the same; > 0.  Linearised about the slot on a straight
        path (ω_r = 0), the cross-track pair has the characteristic polynomial
        s² + v_r k_θ s + v_r² k_y: k_y = k_θ²/4 is critically damped.
    k_omega, k_v : float
        Proportional rate gains [1/s] of the inner loop; > 0.
    ki_omega, ki_v : float
        Integral rate gains [1/s²]; >= 0 (0: a P inner loop).
    feedforward : float
        Weight f ∈ [0, 1] of the feed-forward ω̇_c, v̇_c (1: the exact derivative of the
        kinematic commands along the error dynamics).
    accel_limit : tuple of float
        (|u1| rad/s², |u2| m/s²) the command never exceeds; > 0.  Default: the QBot 2e's
        (4, 2), ``baselines.experiments.QBOT_LIMITS``.
    speed_limit : float
        |v_c| [m/s] the kinematic loop never asks for; > 0.  Default 0.6, below the QBot
        2e's 0.7 m/s so that the inner loop's overshoot stays inside it.
    input_filter_tau : float
        Time constant [s] of a first-order low-pass on the command; >= 0 (0: none).
    predict : bool
        Advance the held leader packet over its age (:mod:`baselines.leader_prediction`).
    integral_bound : float
        The integral terms are held within ±``integral_bound``·k̄ (k̄ the env's declared
        disturbance bound per channel, ``control_spec().disturbance_bound``): the integral
        is there to cancel the disturbance, and a bound keeps it from winding up during a
        transient (the speed overshoot it causes); > 0.
    avoid_distance : float
        Influence distance D [m] of the obstacle-avoidance term: an obstacle whose clearance
        is at least D adds nothing; > 0.
    avoid_turn : float
        Bound K_ω [rad/s] of the avoidance turn-rate correction (weight 1: clearance 0,
        obstacle straight ahead); >= 0 (0: no turning away).
    avoid_slow : float
        Bound K_v [m/s] of the avoidance slow-down; >= 0 (0: none).  The three act only on
        the env's sensed obstacles (module doc): without obstacles they change nothing.

    Raises
    ------
    TypeError
        A value of the wrong type (naming the field).
    ValueError
        A value out of range (naming the field and the bound).
    """

    k_x: float = 1.0
    k_y: float = 20.0
    k_theta: float = 8.0
    k_omega: float = 6.0
    k_v: float = 6.0
    ki_omega: float = 10.0
    ki_v: float = 10.0
    feedforward: float = 1.0
    accel_limit: Tuple[float, float] = (QBOT_LIMITS["angular_accel"], QBOT_LIMITS["linear_accel"])
    speed_limit: float = 0.6
    input_filter_tau: float = 0.0
    predict: bool = True
    integral_bound: float = 2.0
    avoid_distance: float = 0.5
    avoid_turn: float = 8.0
    avoid_slow: float = 0.0

    #: fields that must be > 0, >= 0 or in [0, 1]
    _POSITIVE = ("k_x", "k_y", "k_theta", "k_omega", "k_v", "speed_limit", "integral_bound", "avoid_distance")
    _NONNEGATIVE = ("ki_omega", "ki_v", "input_filter_tau", "avoid_turn", "avoid_slow")

    def __post_init__(self):
        def num(name, v):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"TrackingParams: {name} must be a real number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"TrackingParams: {name} = {v!r} must be finite")
            return v

        for name in self._POSITIVE + self._NONNEGATIVE + ("feedforward",):
            object.__setattr__(self, name, num(name, getattr(self, name)))
        for name in self._POSITIVE:
            if not getattr(self, name) > 0:
                raise ValueError(f"TrackingParams: {name} = {getattr(self, name):g} violates {name} > 0")
        for name in self._NONNEGATIVE:
            if not getattr(self, name) >= 0:
                raise ValueError(f"TrackingParams: {name} = {getattr(self, name):g} violates {name} >= 0")
        if not 0.0 <= self.feedforward <= 1.0:
            raise ValueError(f"TrackingParams: feedforward = {self.feedforward:g} violates 0 <= feedforward <= 1")
        lim = self.accel_limit
        if isinstance(lim, (str, bytes)) or not hasattr(lim, "__len__") or len(lim) != 2:
            raise TypeError(f"TrackingParams: accel_limit must be a pair (|u1| rad/s², |u2| m/s²), got {lim!r}")
        lim = tuple(num("accel_limit", v) for v in lim)
        if not all(v > 0 for v in lim):
            raise ValueError(f"TrackingParams: accel_limit = {lim} violates accel_limit > 0")
        object.__setattr__(self, "accel_limit", lim)
        if not isinstance(self.predict, (bool, np.bool_)):
            raise TypeError(f"TrackingParams: predict must be a bool, got {self.predict!r}")
        object.__setattr__(self, "predict", bool(self.predict))

    @classmethod
    def default(cls) -> "TrackingParams":
        """The default set (the fields' defaults)."""
        return cls()

    @classmethod
    def field_names(cls) -> Tuple[str, ...]:
        """The fields, in order (the keys :meth:`from_dict` accepts)."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def to_dict(self) -> Dict[str, Any]:
        """Every field, JSON-able (the preset files' ``params``)."""
        d = dataclasses.asdict(self)
        d["accel_limit"] = [float(v) for v in self.accel_limit]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "TrackingParams":
        """Inverse of :meth:`to_dict`; a missing field takes its default, an unknown key is
        refused (``ValueError`` naming it)."""
        if not isinstance(d, Mapping):
            raise TypeError(f"TrackingParams.from_dict needs a mapping, got {type(d).__name__}")
        unknown = sorted(set(d) - set(cls.field_names()))
        if unknown:
            raise ValueError(f"TrackingParams: unknown field(s) {', '.join(map(repr, unknown))}; "
                             f"known: {', '.join(cls.field_names())}")
        kw = dict(d)
        if "accel_limit" in kw and isinstance(kw["accel_limit"], list):
            kw["accel_limit"] = tuple(kw["accel_limit"])
        return cls(**kw)


def resolve_tracking(name: str, scenario: str = "ideal", directory=None) -> TrackingParams:
    """The parameter set named ``name``: ``"default"``, ``"tuned"`` (the preset of
    ``scenario``) or ``"tuned:<scenario>"`` (``baselines/presets/<scenario>.json``, law
    ``"tracking"``); :class:`baselines.presets.UnknownPresetError` otherwise."""
    from .presets import UnknownPresetError, load_preset

    if not isinstance(name, str):
        raise TypeError(f"a preset name must be a string, got {type(name).__name__}")
    if name == "default":
        return TrackingParams.default()
    if name == "tuned" or name.startswith("tuned:"):
        scen = name.split(":", 1)[1] if ":" in name else str(scenario)
        return TrackingParams.from_dict(load_preset(scen, LAW, directory)["params"])
    raise UnknownPresetError(f"unknown tracking parameter preset {name!r}; known: default, tuned, tuned:<scenario>")


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class TrackingWMRPolicy:
    """The Kanayama + rate-PI tracking law with the leader-age predictor for the WMR env
    (module doc; docs/derivation.md, section E).

    Parameters
    ----------
    env
        The env (anything with ``control_spec()``: a PettingZoo env, a view, a core).
    params : TrackingParams or str or None
        The gains, or a preset name (:func:`resolve_tracking`); None: ``TrackingParams.default()``.
    mode : {"broadcast", "distributed"} or None
        Where the leader state comes from (module doc); None: ``"distributed"`` under
        ``leader_access="pinned"``, else ``"broadcast"``.

    Notes
    -----
    ``act`` takes (B, N, O) observations and returns (B, N, 2 + message_dim) normalised
    actions (messages zero in ``"broadcast"`` mode; the relay message in the first 9 slots
    in ``"distributed"`` mode, where ``last`` also holds ``leader_estimate`` (B, N, 8) and
    ``hop`` (B, N)).  ``last`` holds the step's ``u`` (the
    law's command [rad/s², m/s²] after the acceleration limits, before the input filter),
    ``u_applied`` (what is sent, physical), ``a`` (normalised), ``integral_term``
    (B, N, 2) [k_ωi ∫(ω_c − ω), k_vi ∫(v_c − v)] for the next step, ``tracking_error``
    (B, N, 3) [x_e, y_e, θ_e] against the predicted leader and ``rates_cmd`` (B, N, 2)
    [ω_c, v_c].
    """

    input_dim = 2
    #: the robot model (``ftform_env.model_registry``) the law drives
    family = "wmr"

    def __init__(self, env, params: Union[TrackingParams, str, None] = None, mode: Optional[str] = None):
        from ftform_env.control_spec import control_spec_of

        self.spec = spec = control_spec_of(env)
        if spec.family != self.family:
            raise NotApplicable(f"{type(self).__name__} drives the WMR env, got a {spec.family} env")
        access = getattr(spec, "leader_access", "broadcast")
        if mode is None:
            mode = "distributed" if access == "pinned" else "broadcast"
        if mode not in TRACKING_MODES:
            raise ValueError(f"mode must be one of {TRACKING_MODES}, got {mode!r}")
        if access != "broadcast" and mode == "broadcast":
            raise ValueError(f"mode='broadcast' closes the law on the leader packet every follower holds, but the env "
                             f"has leader_access={access!r}; use mode='distributed' (the leader state relayed over the graph)")
        if mode == "distributed" and spec.message_dim < RELAY_MESSAGE_DIM:
            raise ValueError(f"{type(self).__name__} in mode='distributed' sends its leader estimate and hop count and "
                             f"needs message_dim >= {RELAY_MESSAGE_DIM}; build the env with message_dim={RELAY_MESSAGE_DIM} "
                             f"(got {spec.message_dim})")
        #: where the leader state comes from (module doc)
        self.mode = mode
        if isinstance(params, str):
            params = resolve_tracking(params, scenario=spec.scenario)
        self.params = TrackingParams.default() if params is None else params
        if not isinstance(self.params, TrackingParams):
            raise TypeError(f"params must be a TrackingParams or a preset name, got {type(self.params).__name__}")
        self.n, self.dt, self.layout = spec.n, float(spec.dt), spec.layout
        self.message_dim = spec.message_dim
        self.input_scale = np.array(spec.input_scale, dtype=np.float64)
        self.agents = [f"follower_{i}" for i in range(self.n)]
        P = self.params
        self.input_filter_tau = P.input_filter_tau
        self._beta = 1.0 - math.exp(-self.dt / P.input_filter_tau) if P.input_filter_tau > 0 else 1.0
        self._limit = np.minimum(np.asarray(P.accel_limit, dtype=np.float64), self.input_scale)
        # the integral terms' bound [rad/s², m/s²] (a channel without integral gain: unused)
        ki = np.array([P.ki_omega, P.ki_v])
        kbar = P.integral_bound * np.asarray(spec.disturbance_bound, dtype=np.float64)
        self._I_max = np.where(ki > 0, kbar / np.where(ki > 0, ki, 1.0), 0.0)
        self._state: Optional[Dict[str, np.ndarray]] = None
        self.last: Dict[str, np.ndarray] = {}
        self._relay = WMRLeaderRelay(spec, P.predict) if mode == "distributed" else None

    # ------------------------------------------------------------------ interface
    def reset(self, seed: Optional[int] = None, ids=None) -> None:
        """Forget the integrators and the filter (all teams, or the batch rows ``ids``).
        The law is deterministic; ``seed`` is accepted for the uniform interface."""
        if ids is None or self._state is None:
            self._state = None
            return
        for v in self._state.values():
            v[np.asarray(ids)] = 0.0

    def __call__(self, observations):
        return dispatch(self.act, self.agents, observations)

    def avoidance(self, obs: np.ndarray, err: np.ndarray) -> np.ndarray:
        """Corrections (B, N, 2) [Δv_c m/s, Δω_c rad/s] to the kinematic commands, added
        before the speed limit: the bounded repulsive term of the module doc on the
        observation's ``obstacles`` slice (``err``, the tracking error [x_e, y_e, θ_e], is
        not used by this term).  Exactly zero without an ``obstacles`` slice and for
        obstacles beyond ``avoid_distance`` or behind the robot."""
        corr = np.zeros(obs.shape[:2] + (2,))
        sl = self.layout.get("obstacles")
        P = self.params
        if sl is None or sl.stop <= sl.start or (P.avoid_turn == 0.0 and P.avoid_slow == 0.0):
            return corr
        ob = obs[..., sl].reshape(obs.shape[:2] + (-1, 3))         # (B, N, S, [dx, dy, c])
        own, ref = obs[..., self.layout["own"]], obs[..., self.layout["reference"]]
        th = (own[..., 2] + np.arctan2(ref[..., 1], ref[..., 0]))[..., None]   # θ_i (measured)
        dx, dy, clear = ob[..., 0], ob[..., 1], ob[..., 2]
        dist = np.hypot(dx, dy)
        present = dist > 0.0                                         # an empty slot is all zeros
        safe = np.where(present, dist, 1.0)
        c, s = np.cos(th), np.sin(th)
        bx, by = (c * dx + s * dy) / safe, (c * dy - s * dx) / safe   # R(θ_i)ᵀ d/‖d‖
        D = P.avoid_distance
        w = np.where(present, np.clip((D - clear) / D, 0.0, 1.0), 0.0) * np.maximum(bx, 0.0)
        side = np.where(by >= 0.0, 1.0, -1.0)
        corr[..., 0] = -np.minimum(P.avoid_slow * w.sum(axis=-1), P.avoid_slow)
        corr[..., 1] = -np.clip(P.avoid_turn * (w * side).sum(axis=-1), -P.avoid_turn, P.avoid_turn)
        return corr

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(B, N, O) observations → (B, N, 2 + message_dim) normalised actions."""
        obs = np.asarray(obs, dtype=np.float64)
        L, P = self.layout, self.params
        if obs.ndim != 3 or obs.shape[1:] != (self.n, L["size"]):
            raise ValueError(f"observations must have shape (B, {self.n}, {L['size']}), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("non-finite observation given to the policy")
        if self._relay is None:
            return self._law(obs)
        relay = self._relay
        est, hop, own = relay.estimate(obs)
        valid = hop > 0
        out = self._law(relay.law_observation(obs, est, valid, own, 1.0))
        if not np.all(valid):  # no estimate yet: no input, integrators and filter at rest
            inv = ~valid
            out[inv, :2] = 0.0
            self._state["I"][inv] = 0.0
            self._state["filt"][inv] = 0.0
            for k in ("u", "u_applied", "a", "integral_term"):
                self.last[k][inv] = 0.0
        out[..., 2:2 + RELAY_MESSAGE_DIM] = relay.message(est, hop)
        self.last.update(leader_estimate=est, hop=hop)
        return out

    def _law(self, obs: np.ndarray) -> np.ndarray:
        """The law on broadcast-access observations (checked by :meth:`act`)."""
        L, P = self.layout, self.params
        B = obs.shape[0]
        if self._state is None or self._state["I"].shape[0] != B:
            self._state = {"I": np.zeros((B, self.n, 2)), "filt": np.zeros((B, self.n, 2))}
        st = self._state
        own, ref = obs[..., L["own"]], obs[..., L["reference"]]
        th0 = np.arctan2(ref[..., 1], ref[..., 0])
        w0, dw0, v0, dv0 = ref[..., 2], ref[..., 3], ref[..., 5], ref[..., 6]
        px, py, dth = own[..., 0], own[..., 1], own[..., 2]
        w, v = own[..., 3], own[..., 4]
        if P.predict:
            px, py, dth, th0, w0, dw0, v0, dv0 = self._predict(obs, px, py, dth, th0, ref)
        # Kanayama error [x_e, y_e] = R(θ_i)ᵀ(p_slot − p_i), θ_e = θ0 − θ_i
        th = th0 + dth
        c, s = np.cos(th), np.sin(th)
        xe, ye, te = -(c * px + s * py), s * px - c * py, -dth
        ste, cte = np.sin(te), np.cos(te)
        # outer loop: the rates the robot should have, plus the avoidance hook
        corr = self.avoidance(obs, np.stack([xe, ye, te], axis=-1))
        v_raw = v0 * cte + P.k_x * xe + corr[..., 0]
        wc = w0 + v0 * (P.k_y * ye + P.k_theta * ste) + corr[..., 1]
        V = P.speed_limit
        vc = np.clip(v_raw, -V, V)
        # feed-forward: d/dt of the commands along the error dynamics (measured ω, v only)
        dxe = w * ye - v + v0 * cte
        dye = -w * xe + v0 * ste
        dte = w0 - w
        dvc = np.where(np.abs(v_raw) < V, dv0 * cte - v0 * ste * dte + P.k_x * dxe, 0.0)
        dwc = dw0 + dv0 * (P.k_y * ye + P.k_theta * ste) + v0 * (P.k_y * dye + P.k_theta * cte * dte)
        # inner loop: rate PI with conditional integration and a bounded integral
        e = np.stack([wc - w, vc - v], axis=-1)
        kp = np.array([P.k_omega, P.k_v])
        ki = np.array([P.ki_omega, P.ki_v])
        ff = P.feedforward * np.stack([dwc, dvc], axis=-1)
        raw = ff + kp * e + ki * st["I"]
        lim = self._limit
        u = np.clip(raw, -lim, lim)
        held = (np.abs(raw) >= AT_LIMIT * lim) & (np.sign(e) == np.sign(raw))
        st["I"] = np.clip(st["I"] + np.where(held, 0.0, self.dt * e), -self._I_max, self._I_max)
        a = u / self.input_scale
        if P.input_filter_tau > 0:
            st["filt"] += self._beta * (a - st["filt"])
            a = st["filt"].copy()
        a = np.clip(a, -1.0, 1.0)
        out = np.zeros((B, self.n, self.input_dim + self.message_dim))
        out[..., :2] = a
        self.last = {"u": u, "u_applied": a * self.input_scale, "a": a, "integral_term": ki * st["I"],
                     "tracking_error": np.stack([xe, ye, te], axis=-1), "rates_cmd": np.stack([wc, vc], axis=-1)}
        return out

    # ------------------------------------------------------------------ helpers
    def _predict(self, obs, px, py, dth, th0, ref):
        """The slot error, heading error, θ0 and rates re-referred to the leader packet
        advanced over its age (leader position taken as the origin of the held packet)."""
        age = obs[..., self.layout["leader_age"]][..., 0]
        w0, dw0, ddw0, v0, dv0 = (ref[..., k] for k in range(2, 7))
        if not np.any(age > 0):
            return px, py, dth, th0, w0, dw0, v0, dv0
        zero = np.zeros_like(px)
        packet = np.stack([zero, zero, th0, w0, dw0, ddw0, v0, dv0], axis=-1)
        q = predict_leader(packet, age, self.dt)
        # p_i − p0(now) − δ_i = P_held − Δp0;  θ_i − θ0(now) = (θ_i − θ0_held) − Δθ0
        return (px - q[..., 0], py - q[..., 1], _wrap(dth - (q[..., 2] - th0)), q[..., 2],
                q[..., 3], q[..., 4], q[..., 6], q[..., 7])
