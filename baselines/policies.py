"""Distributed scripted policies: the paper's fixed-time observer + integral sliding mode
protocol (§3 eq 8–10, §4 eq 22–26 corrected, see docs/derivation.md) and a linear
consensus protocol with the same observer and the same linearisation.

A policy is built from the env it controls and called with that env's observations::

    policy = FixedTimeWMRPolicy(env, params=WMRParams.default())
    policy.reset(seed=0)
    actions = policy(observations)        # dict in, dict out (PettingZoo)
    actions = policy(obs_array)           # (B, N, O) in, (B, N, A) out (batched)

Agent i's action uses row i of the observation only; its link weights a_ij and b_i
come with it (neighbour slots and the pinned field), so switching graphs work.

The compact protocol (10) is implicit: u_i + d̂_i depends on the neighbours' u_j + d̂_j.
The closures of that loop (``mode=``; docs/derivation.md, section D), and what each needs:

* WMR ``mode="broadcast"`` (default under the env's ``leader_access="broadcast"``): no
  algebraic loop and no message.  Every follower holds the host's leader packet and
  closes the observer + ISMC on its own tracking error against it (the law (10) on
  H = I); the graph is unused (a_ij and b_i are ignored).
* WMR ``mode="distributed"`` (default under ``leader_access="pinned"``): the same law on
  H = I against a leader estimate relayed over the directed graph: a min-hop relay with
  (pose, rates, hop) messages, each advanced along the leader model over its age
  (:mod:`baselines.leader_prediction`); only the pinned followers need the leader.
* WMR ``mode="observer"``: the same law on H = I against the estimate of a fixed-time
  distributed leader observer (:mod:`baselines.leader_observer`): every follower
  integrates the leader model with the consensus correction −k1⌈e_i⌋^α − k2⌈e_i⌋^β,
  e_i = Σ_j a_ij (x̂_i − x̂_j) + b_i (x̂_i − x0), exchanging (estimate, flag) messages;
  only the pinned followers need the leader (under broadcast access every follower is
  pinned to its packet, b_i = 1).
* HMAS ``mode="relay"`` (default; ``"distributed"`` is its deprecated former name): the
  same min-hop relay with messages (q̂0, û0, hop count), each predicted forward by the
  leader chain over the message's age, so the estimate is exact after at most (graph
  depth) steps on ideal links and a stale message is a slightly old estimate.
* ``mode="jacobi"``: one Jacobi sweep per step on the neighbours' previous-step messages
  u_j + d̂_j, optionally relaxed (``relaxation`` λ ∈ (0, 1]).  Its error dynamics have the
  eigenvalues of D⁻¹A (a period-3 mode on the paper ring) and it loses the fixed-time
  property at large errors; kept for comparison.
* ``mode="centralized"``: u + d̂ = H⁻¹ r exactly with everybody's r (what the paper's
  experiment ran on the host; a reference, not a distributed controller).

The WMR jacobi and centralized closures need the leader packet at every follower
(broadcast access).  The WMR option ``leader_prediction`` advances a delayed leader
packet over its age (:class:`FixedTimeWMRPolicy`).

Options of every policy: ``input_filter_tau`` τ [s] low-passes the command (first order,
from rest; the observer is told the filtered input; docs/derivation.md, section D), 0 =
none.  The WMR policies also take ``params`` as a name (``"default"``, ``"alternate"``,
``"aggressive"``, ``"tuned"``: the preset of the env's scenario and the law, with its τ
unless ``input_filter_tau`` is given; :mod:`baselines.presets`).
"""
from __future__ import annotations

from typing import Dict, Optional, Union

import warnings

import numpy as np

from .fixed_time import FixedTimeObserver, sig, variable_gain_reaching
from .fixed_time import erf as _erf
from .interface import dispatch
from .leader_prediction import predict_chain as _predict_chain
from .leader_prediction import predict_leader
from .leader_observer import OBSERVER_MESSAGE_DIM, LeaderObserverParams, observer_step
from .leader_relay import RELAY_MESSAGE_DIM, WMRLeaderRelay, min_hop, relay_hops
from .params import HMASParams, WMRParams
from .wmr_transform import check_turning, transformed_state, x5_drift

__all__ = ["FixedTimeHMASPolicy", "FixedTimeWMRPolicy", "LinearConsensusPolicy", "LinearConsensusWMRPolicy"]


_KERNELS = None
_TRIG_NUMPY_MIN = 16  # agents in a batch from which NumPy takes the arctan2


def _wrap(a):
    """Angle to [−π, π) (as the env wraps θ_i − θ0)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def _fast_kernels():
    """baselines._kernels_numba, imported on first use (it imports numba)."""
    global _KERNELS
    if _KERNELS is None:
        from . import _kernels_numba

        _KERNELS = _kernels_numba
    return _KERNELS


def _chain_term(e, surface, linear: bool):
    """Σ_j k_j (⌈e_j⌋^{p_j} + ⌈e_j⌋^{q_j}) over the chain axis (axis −2 of e (..., m, c)),
    or its linearisation Σ_j 2 k_j e_j."""
    k = np.asarray(surface.k)[:, None]
    if linear:
        return np.sum(2.0 * k * e, axis=-2)
    p, q = np.asarray(surface.p)[:, None], np.asarray(surface.q)[:, None]
    return np.sum(k * (sig(e, p) + sig(e, q)), axis=-2)


def _reaching_term(s, reaching, linear: bool):
    """W(s) + a3⌈s⌋^{b3} + ρ sign(s) of (10), or the linear −c·s with c = a1 + a2 + a3
    (the nonlinear law's magnitude at |s| = 1 without the e^{-1} factor)."""
    r = reaching
    if linear:
        return (r.a1 + r.a2 + r.a3) * s
    return variable_gain_reaching(s, r.a1, r.a2, r.b1, r.b2) + r.a3 * sig(s, r.b3) + r.rho * np.sign(s)


#: the closures of each family (docs/derivation.md, section D); the first is not the default
#: everywhere: see :func:`default_mode`
WMR_MODES = ("broadcast", "distributed", "observer", "jacobi", "centralized")
HMAS_MODES = ("relay", "jacobi", "centralized")
MODES = tuple(dict.fromkeys(WMR_MODES + HMAS_MODES))
#: the closures that run the law on H = I against a leader estimate (no algebraic loop)
_LOCAL = ("broadcast", "distributed", "observer", "relay")


def default_mode(family: str, leader_access: str = "broadcast") -> str:
    """The default closure of a ``family`` (``"wmr"``, ``"hmas"``) under ``leader_access``,
    as its fixed-time law declares it (``default_modes``): WMR ``"broadcast"`` (every
    follower holds the leader packet) or ``"distributed"`` (``leader_access="pinned"``: the
    leader estimate is relayed over the graph); HMAS ``"relay"`` under both."""
    from .registry import law_class

    return law_class(family, "fixed-time").default_modes[leader_access]


def _spec(env):
    """The env's :class:`ftform_env.control_spec.ControlSpec` (what a policy may know)."""
    from ftform_env.control_spec import control_spec_of

    return control_spec_of(env)


class _DistributedPolicy:
    """Shared machinery: obs parsing, per-agent link weights, message loop, batching."""

    input_dim: int = 0
    #: the robot model (``ftform_env.model_registry``) the law drives
    family: str = ""
    #: the default closure per ``leader_access``
    default_modes: dict = {}
    #: the leader's state reaches every follower (WMR host broadcast): the distributed mode
    #: needs no relay estimator
    tracks_broadcast: bool = False

    #: the closures this family offers, and deprecated names -> the current one
    modes: tuple = MODES
    mode_aliases: dict = {}

    def __init__(self, env, mode: Optional[str] = None, observer: bool = True, linear: bool = False,
                 relaxation: float = 1.0, input_filter_tau: float = 0.0):
        spec0 = _spec(env)
        if spec0.family != self.family:  # before the mode check: another model's default mode is not one of ours
            raise TypeError(f"{type(self).__name__} drives the {self.family.upper()} env, got a {spec0.family} env")
        if mode is None:
            mode = self.default_modes[spec0.leader_access]
        if mode in self.mode_aliases:
            new = self.mode_aliases[mode]
            warnings.warn(f"{type(self).__name__}: mode={mode!r} is deprecated, it is mode={new!r} (the same closure)",
                          FutureWarning, stacklevel=3)
            mode = new
        if mode not in self.modes:
            raise ValueError(f"mode must be one of {self.modes}, got {mode!r}")
        if isinstance(relaxation, bool) or not isinstance(relaxation, (int, float, np.floating)):
            raise TypeError(f"relaxation must be a number in (0, 1], got {relaxation!r}")
        relaxation = float(relaxation)
        if not 0.0 < relaxation <= 1.0:
            raise ValueError(f"relaxation = {relaxation!r} violates 0 < relaxation <= 1 (the Jacobi sweep is "
                             "w <- (1 - relaxation) w_prev + relaxation (r + A msg) / D)")
        if relaxation != 1.0 and mode != "jacobi":
            raise ValueError(f"relaxation = {relaxation:g} applies to mode='jacobi' only (got mode={mode!r})")
        self.relaxation = relaxation
        #: what the policy knows about the plant (ftform_env.control_spec): nothing else is read
        self.spec = spec = spec0
        self.mode, self.use_observer, self.linear = mode, bool(observer), bool(linear)
        self.n, self.dt = spec.n, spec.dt
        # a_ij and b_i come with each observation; H (dense N×N) only serves the centralised reference
        self.H = np.array(spec.H, dtype=np.float64) if mode == "centralized" else None
        self.K = spec.neighbor_slots
        self.layout = spec.layout
        self.message_dim = spec.message_dim
        self.input_scale = np.array(spec.input_scale, dtype=np.float64)
        self.agents = [f"follower_{i}" for i in range(self.n)]
        if mode == "centralized" and spec.switching:
            raise ValueError("mode='centralized' solves with one fixed H = L + B; it is not defined for a switching graph schedule")
        need = self.required_message_dim(mode)
        if self.message_dim < need:
            what = "u_j + d̂_j" if mode == "jacobi" else "its leader estimate and hop count"
            raise ValueError(
                f"{type(self).__name__} in mode={mode!r} shares {what} over the message channel and needs "
                f"message_dim >= {need}; build the env with message_dim={need} (got {self.message_dim})"
            )
        self.last: Dict[str, np.ndarray] = {}
        self._state = None
        self._set_input_filter(input_filter_tau)

    # ------------------------------------------------------------------ public API
    @property
    def closure(self) -> str:
        """How the compact law (10) is closed: ``"local"`` (H = I on a leader estimate:
        modes broadcast, distributed, relay), ``"jacobi"`` or ``"centralized"``."""
        return "local" if self.mode in _LOCAL else self.mode

    @property
    def sends_messages(self) -> bool:
        """Whether the policy sends protocol messages (which it refuses to send clipped)."""
        return self.mode in ("jacobi", "distributed", "observer", "relay")

    def required_message_dim(self, mode: str) -> int:
        """Message slots the policy needs in ``mode`` (0: it sends nothing)."""
        return self.input_dim if mode == "jacobi" else 0

    def reset(self, seed: Optional[int] = None, ids=None) -> None:
        """Forget the internal state (observer σ, surface integrals).  The policies are
        deterministic; ``seed`` is accepted for a uniform interface.  ``ids`` resets only
        those batch rows (they re-initialise from their next observation)."""
        if ids is None or self._state is None:
            self._state = None
            self._fresh = None
        else:
            self._fresh[np.asarray(ids)] = True
        if ids is None or self._filt is None:
            self._filt = None
        else:
            self._filt[np.asarray(ids)] = 0.0  # those rows restart from rest

    def __call__(self, observations):
        return dispatch(self.act, self.agents, observations)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(B, N, O) observations → (B, N, A) actions (normalised inputs, then messages).

        The law runs in float64 whatever the observations' dtype (the env's are float32,
        and NumPy keeps float32 operands in float32)."""
        out = self._act_unfiltered(np.asarray(obs, dtype=np.float64))
        if self.input_filter_tau > 0:
            out = self._filter_input(out)
        return out

    def _set_input_filter(self, tau) -> None:
        """First-order low-pass on the commanded input, time constant ``tau`` [s] (0: none)."""
        if isinstance(tau, bool) or not isinstance(tau, (int, float, np.floating, np.integer)):
            raise TypeError(f"input_filter_tau must be a number >= 0 [s], got {tau!r}")
        tau = float(tau)
        if not (tau >= 0.0 and np.isfinite(tau)):
            raise ValueError(f"input_filter_tau = {tau!r} violates 0 <= input_filter_tau < inf [s]")
        self.input_filter_tau = tau
        #: a_k = a_{k-1} + beta (a_law - a_{k-1}): the exact discretisation of tau·ȧ = a_law − a
        #: with a_law held over the control period
        self._filter_beta = 1.0 - float(np.exp(-self.dt / tau)) if tau > 0 else 1.0
        self._filt = None

    def _filter_input(self, out: np.ndarray) -> np.ndarray:
        """Low-pass the normalised inputs of ``out`` and tell the observer the filtered
        (applied) input instead of the law's; a team starts from rest (input 0)."""
        I = self.input_dim
        a = out[..., :I].copy()
        prev = self._filt if self._filt is not None and self._filt.shape == a.shape else np.zeros_like(a)
        af = prev + self._filter_beta * (a - prev)
        self._filt = af.copy()
        if self.use_observer and getattr(getattr(self, "_observer", None), "sigma", None) is not None:
            # the observer integrated the law's input over the period: replace it by the filtered one
            self._observer.sigma = self._observer.sigma + self.dt * (af - a) * self.input_scale[:I]
        out[..., :I] = af
        self.last.update(a=af, u_applied=af * self.input_scale[:I], a_law=a)
        return out

    def _act_unfiltered(self, obs: np.ndarray) -> np.ndarray:
        """The law's actions, before the optional input filter."""
        if obs.ndim != 3 or obs.shape[1:] != (self.n, self.layout["size"]):
            raise ValueError(f"observations must have shape (B, {self.n}, {self.layout['size']}), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("non-finite observation given to the policy")
        B = obs.shape[0]
        if self._state is None or self._state["B"] != B:
            self._state = {"B": B}
            self._fresh = np.ones(B, dtype=bool)
        # this step's graph row of each agent, as its observation carries it
        self._a = self._neighbors(obs, self.layout["neighbor_size"])[..., -2]  # (B, N, K) a_ij
        self._b = obs[..., self.layout["pinned"]][..., 0]  # (B, N) b_i
        if self.closure == "local" and self.tracks_broadcast:
            # the law runs on H = I against the leader packet (or estimate) in the observation
            self._a = np.zeros_like(self._a)
            self._b = np.ones_like(self._b)
        self._Dv = self._a.sum(axis=-1) + self._b
        self._msg_out = None
        w, d_hat, y = self._protocol(obs)  # w = u + d̂ (plus the local drift for the WMR)
        u = w - d_hat - self._local_offset()
        a = np.clip(u / self.input_scale, -1.0, 1.0)
        u_applied = a * self.input_scale
        if self.use_observer:
            self._observer.update(y, u_applied, self.dt)
        self._integrate_surfaces()
        msg = self._msg_out if self.closure == "local" else w  # (centralized: informative only)
        if self.mode != "centralized" and msg is not None and np.any(np.abs(msg) > self.spec.message_bound):
            # The env clips messages to ±message_bound; a clipped message would close
            # the protocol with wrong values, so say so instead of degrading silently.
            raise ValueError(
                f"protocol message |{'u + d̂' if self.mode == 'jacobi' else 'leader estimate'}| = "
                f"{np.abs(msg).max():.3g} exceeds the env's message_bound = "
                f"{self.spec.message_bound:g}; build the env with a larger message_bound"
            )
        out = np.zeros((B, self.n, self.input_dim + self.message_dim))
        out[..., : self.input_dim] = a
        if self.message_dim and msg is not None:
            out[..., self.input_dim : self.input_dim + msg.shape[-1]] = msg
        self.last.update(u=u, u_applied=u_applied, d_hat=d_hat, message=w, a=a)
        return out

    def observe_applied(self, a_final: np.ndarray) -> None:
        """Tell the policy that the normalised input sent this step was ``a_final``
        (B, N, input_dim) rather than its own proposal (e.g. a learned residual was
        added).  The observer integrates the input it believes was applied; without this
        correction d̂ absorbs the difference and the law cancels it in fixed time.

        The input filter (if on) also continues from ``a_final``
        (:meth:`continue_filter_from`)."""
        self.continue_filter_from(a_final)
        if not self.use_observer or getattr(self._observer, "sigma", None) is None:
            return
        delta = (np.asarray(a_final, dtype=np.float64) - self.last["a"]) * self.input_scale
        if np.any(delta):
            self._observer.sigma = self._observer.sigma + self.dt * delta

    @property
    def filter_gain(self) -> float:
        """β = 1 − exp(−dt/τ) of the input filter (1.0 without one): an addition of β·x to
        this step's filtered input, kept in the filter's state, is exactly x added to the
        filter's input."""
        return float(self._filter_beta) if self.input_filter_tau > 0 else 1.0

    def continue_filter_from(self, a_final: np.ndarray) -> None:
        """With the input filter on (``input_filter_tau > 0``), continue it from the
        normalised input really sent, ``a_final`` (B, N, input_dim): what was added to the
        filtered input stays in the filter's state and decays with τ, i.e. it went through
        the filter.  No-op without a filter."""
        if self.input_filter_tau > 0 and self._filt is not None:
            self._filt = np.asarray(a_final, dtype=np.float64).copy()

    # ------------------------------------------------------------------ helpers
    def _neighbors(self, obs, size):
        """In-neighbour blocks (B, N, K, neighbor_size) from agent i's own observation."""
        return obs[..., self.layout["neighbors"]].reshape(obs.shape[0], self.n, self.K, size)

    def _consensus(self, own, nbr, leader_term):
        """e_i = Σ_j a_ij (x_i − x_j) + b_i (x_i − x_0) with x_0 given via leader_term
        (= x_i − x_0).  own (B,N,k), nbr (B,N,K,k)."""
        w = self._a[..., None]
        return np.sum(w * (own[:, :, None, :] - nbr), axis=2) + self._b[..., None] * leader_term

    def _close_loop(self, r, msg):
        """u + d̂ from r of the compact law: local (distributed, H = I), one relaxed Jacobi
        sweep on previous-step messages (jacobi), or exact (centralized)."""
        if self.closure == "local":
            return r
        if self.mode == "centralized":
            B, N, c = r.shape
            sol = np.linalg.solve(self.H, r.transpose(1, 0, 2).reshape(N, B * c))
            return sol.reshape(N, B, c).transpose(1, 0, 2)
        D = self._Dv[..., None]
        # D_i = 0 (no neighbour, no leader in this graph of a jointly connected schedule): no information, no action
        w = np.where(D > 0, (r + np.sum(self._a[..., None] * msg, axis=2)) / np.where(D > 0, D, 1.0), 0.0)
        if self.relaxation != 1.0:
            prev = self._integral("w_prev", w.shape)
            w = (1.0 - self.relaxation) * prev + self.relaxation * w
            prev[...] = w
        return w

    def _init_observer(self, y, params):
        if not self.use_observer:
            return
        if self._fresh.all() or not hasattr(self, "_observer"):
            self._observer = FixedTimeObserver(params, dt=self.dt)
            self._observer.reset(y)
        elif self._fresh.any():
            self._observer.reset(y, mask=self._fresh)

    def _d_hat(self, y):
        return self._observer.estimate(y) if self.use_observer else np.zeros_like(y)

    def _integral(self, name, shape):
        st = self._state
        if name not in st:
            st[name] = np.zeros(shape)
        st[name][self._fresh] = 0.0
        return st[name]

    def _integrate_surfaces(self):
        for name, rate in self._pending.items():
            self._state[name] += self.dt * rate
        self._pending = {}
        self._fresh[:] = False


class FixedTimeHMASPolicy(_DistributedPolicy):
    """Fixed-time protocol (9)/(10) with observer (5)/(6) for ``hmas_formation_v0``.

    s_i = e_{i,m} + ∫ Σ_j k_j(⌈e_{i,j}⌋^{p_j} + ⌈e_{i,j}⌋^{q_j}) (8), and
    u_i + d̂_i = (1/D_i)[Σ_j a_ij (u_j + d̂_j) + b_i u0 − Σ_j k_j(…) − W(s_i) − a3⌈s_i⌋^{b3}
    − ρ0 sign(s_i)], the element-wise form of (10) (the printed (9) omits d̂_j).

    ``mode="relay"`` (default; ``"distributed"`` is its deprecated name) runs the same law on H = I against a relayed
    estimate of the leader: e_i = q̃_i − q̂0_i and u_i + d̂_i = û0_i − Σ_j k_j(…) − W(s_i)
    − a3⌈s_i⌋^{b3} − ρ0 sign(s_i).  Pinned followers take (q0, u0) from their leader
    message; the others take the a_ij-weighted mean of the estimates of their in-neighbours
    with the smallest hop count, each advanced by the leader chain over 1 + its age.  A
    follower without an estimate yet (the first steps after reset) applies no input.
    Messages: (q̂0 (m·dim), û0 (dim), hop), ``message_dim >= (m + 1)·dim + 1``.
    """

    modes = HMAS_MODES
    mode_aliases = {"distributed": "relay"}
    family = "hmas"
    default_modes = {"broadcast": "relay", "pinned": "relay"}

    def __init__(self, env, params: Optional[HMASParams] = None, mode: Optional[str] = None, observer=True,
                 linear=False, relaxation: float = 1.0, input_filter_tau: float = 0.0):
        spec = _spec(env)
        if spec.family != self.family:
            raise TypeError(f"{type(self).__name__} drives the HMAS env, got a {spec.family} env")
        self.input_dim = spec.dim
        self.m, self.dim = spec.order, spec.dim
        super().__init__(env, mode, observer, linear, relaxation, input_filter_tau)
        k_bar = float(np.max(spec.disturbance_bound))
        self.params = params if params is not None else HMASParams.default(m=self.m, k_bar=max(k_bar, 1e-3))
        if self.params.m != self.m:
            raise ValueError(f"params are for order m = {self.params.m}, the env has order {self.m}")
        if observer:
            self.params.observer.check_bound(k_bar)

    def required_message_dim(self, mode: str) -> int:
        return self.message_dim_for(self.m, self.dim, mode)

    @staticmethod
    def message_dim_for(order: int, dim: int, mode: str = "relay") -> int:
        """``message_dim`` an HMAS env needs for this policy in ``mode`` (``"distributed"``:
        the former name of ``"relay"``)."""
        relay = (order + 1) * dim + 1
        return {"relay": relay, "distributed": relay, "jacobi": dim, "centralized": 0}[mode]

    def _local_offset(self):
        return 0.0

    def _leader_estimate(self, obs, nb):
        """(q̂0 (B,N,m,c), û0 (B,N,c), hop (B,N)) of the min-hop relay; hop 0: no estimate."""
        L, B, m, c = self.layout, obs.shape[0], self.m, self.dim
        b = self._b
        pinned = b > 0
        inv_b = np.where(pinned, 1.0 / np.where(pinned, b, 1.0), 0.0)[..., None]
        lq = (obs[..., L["leader"]] * inv_b).reshape(B, self.n, m, c)  # the leader block is b_i·q0
        lu = obs[..., L["leader_input"]] * inv_b
        q_lead = _predict_chain(lq, lu, obs[..., L["leader_age"]][..., 0], self.dt)
        mc = m * c
        msg = nb[..., mc: mc + mc + c + 1]
        hop_j = msg[..., mc + c]
        wn, hmin, have = min_hop(self._a, hop_j)
        wn = wn[..., None, None]
        q_nb = _predict_chain(msg[..., :mc].reshape(B, self.n, self.K, m, c), msg[..., mc: mc + c],
                              1.0 + nb[..., -1], self.dt)
        q_hat = np.where(pinned[..., None, None], q_lead, np.sum(wn * q_nb, axis=2))
        u_hat = np.where(pinned[..., None], lu, np.sum(wn[..., 0] * msg[..., mc: mc + c], axis=2))
        return q_hat, u_hat, relay_hops(pinned, have, hmin)

    def _protocol(self, obs):
        L, B, m, c = self.layout, obs.shape[0], self.m, self.dim
        own = obs[..., L["own"]].reshape(B, self.n, m, c)
        nb = self._neighbors(obs, L["neighbor_size"])
        if self.mode == "relay":
            q_hat, u_hat, hop = self._leader_estimate(obs, nb)
            valid = (hop > 0)[..., None, None]
            e = np.where(valid, own - q_hat, 0.0)
            lead_u = np.where(valid[..., 0], u_hat, 0.0)
            msg = None
            self._msg_out = np.concatenate([q_hat.reshape(B, self.n, m * c), u_hat, hop[..., None]], axis=-1)
        else:
            q0 = obs[..., L["leader"]].reshape(B, self.n, m, c)
            lead_u = self._b[..., None] * obs[..., L["leader_input"]]
            nq = nb[..., : m * c].reshape(B, self.n, self.K, m, c)
            msg = nb[..., m * c : m * c + c] if self.mode == "jacobi" else None
            e = self._consensus(own.reshape(B, self.n, -1), nq.reshape(B, self.n, self.K, -1), (own - q0).reshape(B, self.n, -1))
            e = e.reshape(B, self.n, m, c)
        y = own[:, :, m - 1, :]
        self._init_observer(y, self.params.observer)
        d_hat = self._d_hat(y)
        I = self._integral("I", (B, self.n, c))
        g = _chain_term(e, self.params.surface, self.linear)
        s = e[:, :, m - 1, :] + I
        r = lead_u - g - _reaching_term(s, self.params.reaching, self.linear)
        w = self._close_loop(r, msg)
        if self.mode == "relay":  # no estimate yet: no input (w = d̂ gives u = 0)
            w = np.where(valid[..., 0], w, d_hat)
        self._pending = {"I": g}
        self.last.update(e=e, s=s)
        return w, d_hat, y


class FixedTimeWMRPolicy(_DistributedPolicy):
    """Fixed-time formation protocol for ``wmr_formation_v0``: observers (20)/(21),
    attitude law (23) and position law (26), both corrected (docs/derivation.md).

    Attitude (19a), with θ̃ = θ_i − θ0 and ω̃ = ω_i − ω0 (the consensus errors of §4.2):
    e1 = Σ a_ij(θ̃_i − θ̃_j) + b_i θ̃_i, e2 likewise with ω̃, s1 = e2 + ∫Σ_{j=1,2}k_j(…),
    u_i1 + d̂_i1 = (1/D_i)[Σ_j a_ij (u_j1 + d̂_j1) + b_i ω̇0 − Σk(…) − W(s1) − m3⌈s1⌋^{α3} − ρ1 sign s1].

    Position (19b) with x3…x5 of the corrected transformation, e3..5 = Σ a_ij(x_i − x_j)
    + b_i x_i, s2 = e5 + ∫Σ_{j=3..5}k_j(…), drift F_i (ẋ5 = F_i + ω0(u_i2 + d_i2), the
    full (19b) coupling included, so the law is exact before the attitude has settled),
    w_i = u_i2 + d̂_i2 + F_i/ω0 = (1/D_i)[Σ_j a_ij w_j − (Σk(…) + W(s2) + m6⌈s2⌋^{β3}
    + ρ2 sign s2)/ω0].  Messages carry (u_j1 + d̂_j1, w_j).

    Modes (what each follower needs; docs/derivation.md, section D):

    * ``"broadcast"`` (default under ``leader_access="broadcast"``): the law on H = I
      against the leader packet every follower holds (the host's broadcast).  No message,
      and the graph is unused: a_ij and b_i are ignored.
    * ``"distributed"`` (default under ``leader_access="pinned"``): a min-hop relay of the
      leader state over the directed graph, then the same law on the estimate.  Pinned
      followers (b_i > 0 holding a packet) take the packet; every other follower takes the
      a_ij-weighted mean of its in-neighbours' estimates with the smallest hop count, each
      advanced along the leader model over 1 + the link age.  Messages (9 floats, so
      ``message_dim >= 9``): [x̂0, ŷ0, θ̂0 (wrapped), ω̂0, ω̂̇0, ω̂̈0, v̂0, v̂̇0, hop].  A follower
      without an estimate yet applies no input.  Under broadcast access the relay runs the
      same way in the leader-relative frame of the own blocks (exact where the followers'
      leader packets have equal ages); the unpinned followers' own packets are not used.
    * ``"observer"``: a fixed-time distributed leader observer over the directed graph
      (:mod:`baselines.leader_observer`, docs/derivation.md D.4), then the same law on its
      estimate.  Each follower integrates the leader model from its own estimate and
      corrects it by −k1⌈e_i⌋^α − k2⌈e_i⌋^β, e_i = Σ_j a_ij (x̂_i − x̂_j) + b_i (x̂_i − x0),
      with the in-neighbour estimates the channel delivered (advanced over 1 + their age)
      and, where held, the packet (pinned access: b_i > 0 only; broadcast access: every
      follower, b_i = 1).  Messages (9 floats, ``message_dim >= 9``): [x̂0, ŷ0, θ̂0, ω̂0,
      ω̂̇0, ω̂̈0, v̂0, v̂̇0, flag]; the flag is 1 once |ω̂0| >= omega0_min (an estimate of a
      turning leader), and only flagged estimates are used and acted on (no input
      before).  ``observer_params``: :class:`baselines.leader_observer.LeaderObserverParams`
      (gains, and ``initial_estimate`` of the followers without the packet: their own pose
      as the leader's, "own", or the origin, "zero").
    * ``"jacobi"``, ``"centralized"``: the coupled protocol (10) (one Jacobi sweep on
      previous-step messages, or the exact H⁻¹ closure); both need the leader's heading and
      rates at every follower (transformation (19)), so broadcast access.  Their default
      gains (``params=None``) are :meth:`WMRParams.coupled` (slower poles, so that the
      inputs on e = H x stay inside the QBot 2e limits); the other modes default to
      :meth:`WMRParams.default`.

    ``leader_prediction`` (bool or None): advance the held leader packet over its age
    (``leader_age`` steps) along the leader model (:func:`baselines.leader_prediction.predict_leader`)
    before the law uses it; in ``"distributed"`` mode it also advances the relayed
    estimates (``"observer"``: the delivered estimates and the packet).  None (default): on
    in ``"distributed"`` and ``"observer"``; in ``"broadcast"``,
    ``"jacobi"`` and ``"centralized"`` the setting of a tuned preset (``params="tuned"…``;
    the committed presets: off) and otherwise off, so that every law ftform-bench v0, the
    presets and the committed results measured behaves exactly as measured.  Pass
    ``leader_prediction=True`` to compensate a delayed leader link in those modes
    (docs/results.md: it is what makes the law settle from 3 steps of leader-link delay).
    With ideal leader links the age is 0 and both settings give bit-identical actions.
    """

    input_dim = 2
    tracks_broadcast = True
    modes = WMR_MODES
    family = "wmr"
    default_modes = {"broadcast": "broadcast", "pinned": "distributed"}
    #: floats of one relay message: the leader packet (8) and the hop count
    RELAY_MESSAGE_DIM = RELAY_MESSAGE_DIM

    def __init__(self, env, params: Union[WMRParams, str, None] = None, mode: Optional[str] = None, observer=True,
                 linear=False, relaxation: float = 1.0, input_filter_tau: Optional[float] = None,
                 leader_prediction: Optional[bool] = None, observer_params: Optional[LeaderObserverParams] = None):
        super().__init__(env, mode, observer, linear, relaxation)
        if observer_params is not None and not isinstance(observer_params, LeaderObserverParams):
            raise TypeError(f"observer_params must be a LeaderObserverParams, got {type(observer_params).__name__}")
        if observer_params is not None and self.mode != "observer":
            raise ValueError(f"observer_params apply to mode='observer' only (got mode={self.mode!r})")
        #: gains of the fixed-time distributed leader observer (mode='observer')
        self.observer_params = observer_params if observer_params is not None else LeaderObserverParams()
        spec = self.spec
        if spec.leader_access == "pinned" and self.mode not in ("distributed", "observer"):
            raise ValueError(f"mode={self.mode!r} needs the leader's heading and rates at every follower, but the env has "
                             "leader_access='pinned' (only pinned followers hold the leader packet); use "
                             "mode='distributed' (the leader estimate relayed over the graph) or mode='observer' "
                             "(a fixed-time distributed leader observer over the graph)")
        if leader_prediction is not None and not isinstance(leader_prediction, (bool, np.bool_)):
            raise TypeError(f"leader_prediction must be True, False or None, got {leader_prediction!r}")
        preset_lp = None
        if isinstance(params, str):  # a named set: "default", "alternate", "aggressive", "tuned"
            from .presets import preset_leader_prediction, resolve_wmr

            law = "linear" if self.linear else "fixed-time"
            preset_lp = preset_leader_prediction(params, scenario=spec.scenario, law=law)
            params, preset_tau = resolve_wmr(params, scenario=spec.scenario, law=law)
            if input_filter_tau is None:
                input_filter_tau = preset_tau
        #: whether the held leader packet is advanced over its age (see the class doc)
        if leader_prediction is None:
            leader_prediction = self.mode in ("distributed", "observer") or bool(preset_lp)
        self.leader_prediction = bool(leader_prediction)
        if input_filter_tau is not None:
            self._set_input_filter(input_filter_tau)
        # the coupled closures act on e = H x, larger than x: their own defaults keep the
        # QBot 2e limits (WMRParams.coupled; the laws on H = I: WMRParams.default)
        self.params = params if params is not None else WMRParams.for_mode(self.mode)
        if not isinstance(self.params, WMRParams):
            raise TypeError(f"params must be a WMRParams or a preset name, got {type(self.params).__name__}")
        from ftform_env import kernels as _kb  # light: imports no numba

        self.backend = _kb.get_backend()
        if spec.omega0_min < self.params.omega0_min:
            raise ValueError(
                f"the reference's |ω0| can fall to {spec.omega0_min:g} rad/s, below omega0_min = {self.params.omega0_min:g}: "
                "every law of §4 divides by ω0 (transformation (19), law (26)), so the virtual leader must keep turning; "
                "use a circle or the 'varying' reference"
            )
        if observer:
            kb = spec.disturbance_bound
            self.params.observer_angular.check_bound(float(kb[0]))
            self.params.observer_linear.check_bound(float(kb[1]))

    def required_message_dim(self, mode: str) -> int:
        return self.message_dim_for(mode)

    @classmethod
    def message_dim_for(cls, mode: str) -> int:
        """``message_dim`` a WMR env needs for this policy in ``mode`` (0: it sends nothing)."""
        return {"jacobi": cls.input_dim, "distributed": cls.RELAY_MESSAGE_DIM, "observer": OBSERVER_MESSAGE_DIM}.get(mode, 0)

    # ------------------------------------------------------------------ leader estimate
    def _act_unfiltered(self, obs: np.ndarray) -> np.ndarray:
        ok = obs.ndim == 3 and obs.shape[1:] == (self.n, self.layout["size"]) and np.all(np.isfinite(obs))
        if not ok:  # the law's own checks and error messages
            return self._law_act(obs)
        if self.mode == "distributed":
            return self._relay_act(obs)
        if self.mode == "observer":
            return self._observer_act(obs)
        if self.leader_prediction:
            obs = self._advance_held_leader(obs)
        return self._law_act(obs)

    def _held_leader(self, obs):
        """(packet, own, age, holds) of :meth:`baselines.leader_relay.WMRLeaderRelay.held_leader`."""
        relay = self._relay()
        self._world_frame = relay.world_frame
        return relay.held_leader(obs)

    def _relay(self):
        relay = getattr(self, "_leader_relay", None)
        if relay is None or relay.predict != self.leader_prediction:
            self._leader_relay = WMRLeaderRelay(self.spec, self.leader_prediction)
        return self._leader_relay

    def _advance_held_leader(self, obs):
        """Broadcast-access observation with each follower's leader packet advanced over its
        age: the own and neighbour blocks re-expressed relative to the predicted leader,
        the reference entries replaced by the predicted ones (rows of age 0 unchanged)."""
        L = self.layout
        age = obs[..., L["leader_age"]][..., 0]
        adv = age > 0
        if not np.any(adv):
            return obs
        ref = obs[..., L["reference"]]
        th0 = np.arctan2(ref[..., 1], ref[..., 0])
        held = np.concatenate([np.zeros(obs.shape[:2] + (2,)), th0[..., None], ref[..., 2:7]], axis=-1)
        pred = predict_leader(held, age, self.dt)
        dp, dth = pred[..., :2], pred[..., 2] - th0
        out = obs.copy()
        o, r = L["own"].start, L["reference"].start
        m2 = adv[..., None]
        out[..., o:o + 2] = np.where(m2, obs[..., o:o + 2] - dp, obs[..., o:o + 2])
        out[..., o + 2] = np.where(adv, _wrap(obs[..., o + 2] - dth), obs[..., o + 2])
        out[..., r] = np.where(adv, np.cos(pred[..., 2]), obs[..., r])
        out[..., r + 1] = np.where(adv, np.sin(pred[..., 2]), obs[..., r + 1])
        out[..., r + 2:r + 7] = np.where(m2, pred[..., 3:8], obs[..., r + 2:r + 7])
        if self.K:
            per, n0 = self.layout["neighbor_size"], L["neighbors"].start
            nb = out[..., L["neighbors"]].reshape(obs.shape[0], self.n, self.K, per)  # a copy's view
            sel = adv[..., None] & (nb[..., per - 2] > 0)
            nb[..., 0:2] = np.where(sel[..., None], nb[..., 0:2] - dp[:, :, None], nb[..., 0:2])
            nb[..., 2] = np.where(sel, _wrap(nb[..., 2] - dth[:, :, None]), nb[..., 2])
            out[..., n0:n0 + self.K * per] = nb.reshape(obs.shape[0], self.n, -1)
        return out

    def _relay_act(self, obs):
        """mode='distributed': relay, then the H = I law on the estimate, then the message."""
        relay = self._relay()
        self._world_frame = relay.world_frame
        est, hop, own = relay.estimate(obs)
        out = self._act_on_estimate(obs, est, hop > 0, own)
        out[..., 2:2 + RELAY_MESSAGE_DIM] = relay.message(est, hop)
        self.last.update(leader_estimate=est, hop=hop)
        return out

    def _act_on_estimate(self, obs, est, valid, own):
        """The H = I law on each follower's own block ``own`` (frame of ``est``, world
        heading) against its leader estimate ``est`` (B, N, 8); rows not ``valid`` apply
        no input (their observer and surface integrals are left as at rest)."""
        v1 = valid[..., None]
        syn = self._relay().law_observation(obs, est, valid, own, max(1.0, 2.0 * self.params.omega0_min))
        out = self._law_act(syn)
        if not np.all(valid):
            inv = ~valid
            if self.use_observer:  # it integrated the discarded input: it was 0
                self._observer.sigma[inv] -= self.dt * self.last["u_applied"][inv]
            for name in ("I1", "I2"):
                self._state[name][inv] = 0.0
            out[..., :2] = np.where(v1, out[..., :2], 0.0)
            for k in ("a", "u_applied", "u"):  # no estimate: no input
                self.last[k] = np.where(v1, self.last[k], 0.0)
        return out

    def _observer_estimate(self, obs):
        """The fixed-time distributed leader observer (:mod:`baselines.leader_observer`):
        (estimate (B, N, 8), local error e (B, N, 8)) and the own blocks in the estimate's
        frame.  Reads the own block, the held packet where b_i > 0 (broadcast access:
        everybody, b_i = 1) and the in-neighbour slots' messages, weights and ages."""
        packet, own, age, holds = self._held_leader(obs)
        if not self._world_frame:  # broadcast access: every follower holding a packet is pinned to it (b_i = 1)
            holds = age >= 0
        predict = self.leader_prediction
        lead = predict_leader(packet, age, self.dt) if predict else packet
        B, D = obs.shape[0], OBSERVER_MESSAGE_DIM
        if self._state is None or self._state["B"] != B:
            self._state, self._fresh = {"B": B}, np.ones(B, dtype=bool)
        st = self._state
        if "leader_hat" not in st:
            st["leader_hat"] = np.zeros((B, self.n, 8))
        prev = st["leader_hat"]
        prior = predict_leader(prev, 1.0, self.dt)
        if not self._world_frame:  # broadcast access: the own frame moves with the leader (as in the relay)
            prior[..., :2] = prev[..., :2]
        if self._fresh.any():
            # x̂_i(0): the packet where held, else (initial_estimate="own") the follower's own
            # pose as the leader's (it assumes it sits at its slot) or ("zero") the origin,
            # with no rate information
            guess = np.zeros((B, self.n, 8))
            if self.observer_params.initial_estimate == "own":
                guess[..., :3] = own[..., :3]
            guess[..., 2] = _wrap(guess[..., 2])
            init = np.where(holds[..., None], lead, guess)
            prior = np.where(self._fresh[:, None, None], init, prior)
        if self.K:
            per = self.layout["neighbor_size"]
            nb = self._neighbors(obs, per)
            msg = nb[..., 5:5 + D]
            a, lag = nb[..., per - 2], nb[..., per - 1]
            w = np.where((a > 0) & (msg[..., D - 1] > 0), a, 0.0)
            est_j = predict_leader(msg[..., :8], 1.0 + lag, self.dt) if predict else msg[..., :8].copy()
            if not self._world_frame:
                est_j[..., :2] = msg[..., :2]
        else:
            w, est_j = np.zeros((B, self.n, 0)), np.zeros((B, self.n, 0, 8))
        b = np.where(holds, obs[..., self.layout["pinned"]][..., 0] if self._world_frame else 1.0, 0.0)
        x, e = observer_step(prior, est_j, w, lead, b, self.observer_params, self.dt)
        st["leader_hat"] = x
        return x, e, own

    def _observer_act(self, obs):
        """mode='observer': the observer, then the H = I law on its estimate, then the message."""
        est, e, own = self._observer_estimate(obs)
        # the leader keeps |ω0| >= omega0_min (every law of §4 divides by ω0): an estimate
        # below it is not the leader's yet, and the follower waits
        valid = np.abs(est[..., 3]) >= self.params.omega0_min
        out = self._act_on_estimate(obs, est, valid, own)
        # the flag says "an estimate of a turning leader": before that the (rate-less) guess
        # is not sent, so it cannot pull the neighbours' estimates off the leader
        msg = np.concatenate([est, valid[..., None].astype(np.float64)], axis=-1)
        if np.any(np.abs(msg) > self.spec.message_bound):
            raise ValueError(f"protocol message |leader estimate| = {np.abs(msg).max():.3g} exceeds the env's "
                             f"message_bound = {self.spec.message_bound:g}; build the env with a larger message_bound")
        out[..., 2:2 + OBSERVER_MESSAGE_DIM] = msg
        self.last.update(leader_estimate=est, observer_error=e, acting=valid)
        return out

    def _local_offset(self):
        off = np.zeros_like(self._F_over_w0)
        off[..., 1] = self._F_over_w0[..., 1]
        return off

    # ------------------------------------------------------------------ compiled path
    # ``backend`` is "numba" (one compiled call per act, baselines/_kernels_numba.py) or
    # "numpy" (the reference array code above); it follows ftform_env.kernels
    # (FTFORM_BACKEND, set_backend, use) when the policy is built and may be set later.
    # Both give the same results (tests/baselines/test_policy_speed_paths.py: 1e-12).
    backend: str = "numpy"

    def _fast_setup(self):
        """Packed parameters of the compiled act, or None where it does not apply."""
        P, L = self.params, self.layout
        if self.message_dim == 1 or self.relaxation != 1.0:  # the reference path handles these
            return None
        if len(P.surface_attitude.k) != 2 or len(P.surface_position.k) != 3:
            return None
        from ftform_env import kernels as _kb

        if _kb.load() is None:
            return None
        K = _fast_kernels()
        ip = np.zeros(K.I_SIZE, dtype=np.int64)
        ip[K.I_N], ip[K.I_K] = self.n, self.K
        ip[K.I_OWN], ip[K.I_REF], ip[K.I_PIN], ip[K.I_NB] = L["own"].start, L["reference"].start, L["pinned"].start, L["neighbors"].start
        ip[K.I_PER], ip[K.I_LINEAR], ip[K.I_OBS] = L["neighbor_size"], int(self.linear), int(self.use_observer)
        ip[K.I_DIST] = int(self.mode == "jacobi")
        fp = np.zeros(K.F_SIZE)
        fp[K.F_W0MIN], fp[K.F_DT] = P.omega0_min, self.dt
        for ch, op in enumerate(P.observers):
            fp[K.F_OBS + 7 * ch: K.F_OBS + 7 * ch + 7] = [op.l1, op.l2, op.l3, op.eps, op.gamma1, op.gamma2, op.gamma3]
        sa, sp = P.surface_attitude, P.surface_position
        fp[K.F_SA_K:K.F_SA_K + 2], fp[K.F_SA_P:K.F_SA_P + 2], fp[K.F_SA_Q:K.F_SA_Q + 2] = sa.k, sa.p, sa.q
        fp[K.F_SP_K:K.F_SP_K + 3], fp[K.F_SP_P:K.F_SP_P + 3], fp[K.F_SP_Q:K.F_SP_Q + 3] = sp.k, sp.p, sp.q
        for o, rp in ((K.F_RA, P.reaching_attitude), (K.F_RP, P.reaching_position)):
            fp[o:o + 7] = [rp.a1, rp.a2, rp.a3, rp.b1, rp.b2, rp.b3, rp.rho]
        fp[K.F_SCALE:K.F_SCALE + 2] = self.input_scale[:2]
        return ip, fp, np.empty((1, 1, 2))

    def _law_act(self, obs: np.ndarray) -> np.ndarray:
        """The law on an observation whose leader entries it takes as they are."""
        if self.backend != "numba":
            return super()._act_unfiltered(obs)
        key = (self.params, self.mode, self.use_observer, self.linear, self.dt, self.message_dim, self.relaxation)
        cached = self.__dict__.get("_fast")
        if cached is None or cached[0] is not key[0] or cached[1:-1] != key[1:]:
            cached = self._fast = key + (self._fast_setup(),)
        fast = cached[-1]
        if fast is None or obs.ndim != 3 or obs.shape[1:] != (self.n, self.layout["size"]):
            return super()._act_unfiltered(obs)  # the reference path (and its error messages)
        ip, fp, dummy = fast
        K = _fast_kernels()
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        B, n = obs.shape[0], self.n
        if B == 0:
            return super()._act_unfiltered(obs)
        if self.closure == "local":  # the law on H = I: pinned to the broadcast, no neighbour weights
            obs = obs.copy()
            obs[..., self.layout["pinned"]] = 1.0
            per = self.layout["neighbor_size"]
            nb0 = self.layout["neighbors"].start
            obs[..., nb0 + per - 2: nb0 + self.K * per: per] = 0.0
        e = np.empty
        X, E, T, Z = e((B, n, 18)), e((B, n, 18)), e((B, n, 4)), e((B, n, 2))
        Fw, e12, e345, s, xs = e((B, n)), e((B, n, 2)), e((B, n, 3)), e((B, n, 2)), e((B, n, 5))
        # (state set up as the reference does; wmr_geom checks the observation before it
        # changes anything and the reference path then raises its own error)
        new_state = self._state is None or self._state["B"] != B
        st = {"B": B} if new_state else self._state
        fresh = np.ones(B, dtype=bool) if new_state else self._fresh
        if "I1" not in st:
            st["I1"], st["I2"] = np.zeros((B, n)), np.zeros((B, n))
        new_obs = self.use_observer and (fresh.all() or not hasattr(self, "_observer"))
        if not self.use_observer:
            sigma = dummy
        elif new_obs:
            o = self.layout["own"].start
            sigma = obs[..., o + 3:o + 5].copy()
        else:
            sigma = self._observer.sigma
            if sigma.dtype != np.float64 or not sigma.flags.c_contiguous or sigma.shape != (B, n, 2):
                sigma = self._observer.sigma = np.ascontiguousarray(np.broadcast_to(sigma, (B, n, 2)), dtype=np.float64)
        I1, I2 = st["I1"], st["I2"]
        if B * n >= _TRIG_NUMPY_MIN:  # θ0 by NumPy's arctan2 over the batch (SIMD)
            rf = self.layout["reference"].start
            TH0, have_th0 = np.arctan2(obs[..., rf + 1], obs[..., rf]), True
        else:  # small batches: libm atan2 in the kernel
            TH0, have_th0 = Fw, False
        prm, state, geo = (ip, fp), (sigma, I1, I2), (Z, Fw, e12, e345, s, xs)
        if K.wmr_geom(obs, fresh, prm, state, X, E, T, geo, TH0, have_th0):
            return super()._act_unfiltered(obs)  # raises the reference's error (nothing was changed)
        if new_state:
            self._state, self._fresh = st, fresh
        if new_obs:
            self._observer = FixedTimeObserver(self.params.observers, dt=self.dt)
            self._observer.sigma = sigma
        PW = np.power(X, E)
        ERF = _erf(T[..., :2]) if self.use_observer else T[..., :2]
        EX = np.exp(T[..., 2:])
        r, d_hat, g = e((B, n, 2)), e((B, n, 2)), e((B, n, 2))
        w, out = e((B, n, 2)), e((B, n, self.input_dim + self.message_dim))
        u, ua, a = e((B, n, 2)), e((B, n, 2)), e((B, n, 2))
        la = (r, d_hat, g, w, out, u, ua, a)
        if self.mode == "jacobi":
            mx = K.wmr_finish(obs, fresh, prm, PW, ERF, EX, geo, state, la)
        else:
            K.wmr_laws(obs, prm, PW, ERF, EX, geo, la)
            if self.mode == "centralized":
                N, c = n, 2
                sol = np.linalg.solve(self.H, r.transpose(1, 0, 2).reshape(N, B * c))
                w[...] = sol.reshape(N, B, c).transpose(1, 0, 2)
            else:
                w[...] = r
            K.wmr_post(prm, geo, state, la)
            if self.closure == "local":
                out[..., 2:] = 0.0  # nothing to send (a relay's message is added by the caller)
            fresh[:] = False
            mx = 0.0
        self.last.update(e_attitude=e12, e_position=e345, s=s, xs=xs)
        if self.mode == "jacobi" and mx > self.spec.message_bound:
            raise ValueError(
                f"protocol message |u + d̂| = {mx:.3g} exceeds the env's message_bound = "
                f"{self.spec.message_bound:g}; build the env with a larger message_bound"
            )
        self.last.update(u=u, u_applied=ua, d_hat=d_hat, message=w, a=a)
        return out

    def _xs(self, block, th0, rates):
        """Transformed state x1..x5 from an agent block [P_x, P_y, θ−θ0, ω, v]."""
        th = th0 + block[..., 2]
        c, s = np.cos(th), np.sin(th)
        xe = -(c * block[..., 0] + s * block[..., 1])
        ye = s * block[..., 0] - c * block[..., 1]
        w0, dw0, v0 = rates
        return transformed_state(xe, ye, -block[..., 2], block[..., 3], block[..., 4], w0, dw0, v0)

    def _protocol(self, obs):
        L, B, P = self.layout, obs.shape[0], self.params
        own = obs[..., L["own"]]
        ref = obs[..., L["reference"]]
        th0 = np.arctan2(ref[..., 1], ref[..., 0])
        w0, dw0, ddw0, v0, dv0 = (ref[..., k] for k in range(2, 7))
        check_turning(w0, P.omega0_min)
        nb = self._neighbors(obs, L["neighbor_size"])
        nblk = nb[..., :5]
        msg = nb[..., 5:7] if self.mode == "jacobi" else None
        # attitude subsystem (19a): consensus of θ̃ and ω̃
        tw_own = np.stack([own[..., 2], own[..., 3] - w0], axis=-1)
        tw_nb = np.stack([nblk[..., 2], nblk[..., 3] - w0[..., None]], axis=-1)
        diff = own[:, :, None, 2] - nblk[..., 2]
        tw_diff = np.stack([(diff + np.pi) % (2 * np.pi) - np.pi, tw_own[:, :, None, 1] - tw_nb[..., 1]], axis=-1)
        e12 = np.sum(self._a[..., None] * tw_diff, axis=2) + self._b[..., None] * tw_own
        # position subsystem (19b): consensus of x3, x4, x5
        rates = (w0, dw0, v0)
        xs = self._xs(own, th0, rates)
        xs_nb = self._xs(nblk, th0[..., None], (w0[..., None], dw0[..., None], v0[..., None]))
        xs_nb = np.where(self._a[..., None] > 0, xs_nb, 0.0)
        e345 = self._consensus(xs[..., 2:5], xs_nb[..., 2:5], xs[..., 2:5])
        F = x5_drift(xs, w0, dw0, ddw0, v0, dv0)
        y = own[..., 3:5]
        self._init_observer(y, P.observers)
        d_hat = self._d_hat(y)
        I1 = self._integral("I1", (B, self.n))
        I2 = self._integral("I2", (B, self.n))
        g1 = _chain_term(e12[..., None], P.surface_attitude, self.linear)[..., 0]
        g2 = _chain_term(e345[..., None], P.surface_position, self.linear)[..., 0]
        s1 = e12[..., 1] + I1
        s2 = e345[..., 2] + I2
        r1 = self._b * dw0 - g1 - _reaching_term(s1, P.reaching_attitude, self.linear)
        r2 = -(g2 + _reaching_term(s2, P.reaching_position, self.linear)) / w0
        w = self._close_loop(np.stack([r1, r2], axis=-1), msg)
        self._F_over_w0 = np.stack([np.zeros_like(F), F / w0], axis=-1)
        self._pending = {"I1": g1, "I2": g2}
        self.last.update(e_attitude=e12, e_position=e345, s=np.stack([s1, s2], axis=-1), xs=xs)
        return w, d_hat, y


class LinearConsensusPolicy(FixedTimeHMASPolicy):
    """HMAS comparison: the same observer and structure with the linearised laws
    (surface Σ 2k_j e_j, reaching (a1 + a2 + a3)·s, no sign term)."""

    def __init__(self, env, params: Optional[HMASParams] = None, mode: Optional[str] = None, observer=True,
                 relaxation: float = 1.0, input_filter_tau: float = 0.0):
        super().__init__(env, params, mode, observer, linear=True, relaxation=relaxation,
                         input_filter_tau=input_filter_tau)


class LinearConsensusWMRPolicy(FixedTimeWMRPolicy):
    """WMR comparison: the same observers, transformation and structure with the
    linearised surface and reaching laws."""

    def __init__(self, env, params: Union[WMRParams, str, None] = None, mode: Optional[str] = None, observer=True,
                 relaxation: float = 1.0, input_filter_tau: Optional[float] = None,
                 leader_prediction: Optional[bool] = None):
        super().__init__(env, params, mode, observer, linear=True, relaxation=relaxation,
                         input_filter_tau=input_filter_tau, leader_prediction=leader_prediction)
