"""Fixed-time disturbance observer and reaching-law helpers, §3.1-3.2 and §4.1-4.3.

Pure numpy/scipy, float64, batch-first: every array may have any leading shape
(typically ``(B, N, c)``: B environments, N followers, c channels); the
per-channel observer parameters broadcast along the LAST axis.  No loops over
agents or environments.

Paper equations implemented (corrected forms in ``docs/derivation.md (section B)``):

* ``sig(x, a) = |x|^a sign(x)`` -- the paper's ``⌈x⌋^a`` (Notation 1).
* ``var_exp_power`` -- ``⌈x⌋^{g1 + g2 sign(|x|-1)}`` of (5), (6), (9), (20), (21), (23), (26).
* :func:`observer_injection` -- the estimate (6)/(21)
  ``d_hat = l1 erf(z/eps) + l2 ⌈z⌋^{g1 + g2 sign(|z|-1)} + l3 ⌈z⌋^{g3}`` with
  the standard erf of the corrected Lemma 4 (kernel ``e^{-t^2}``).
* :class:`FixedTimeObserver` -- ``z = y - sigma``, ``sigma' = u + d_hat(z)``
  (5)/(20), discretised with a zero-order hold.
* :func:`variable_gain_reaching` -- ``W(s)`` of (10).
* :func:`surface_integrand` -- the integrand of the surface (8) (and of s_i1, s_i2 in §4.2-4.3).
* :func:`theorem2_bound` -- reaching-time bound of Theorem 2 with corrected constants.
"""
from __future__ import annotations

import copy as _copy
import math
from typing import NamedTuple, Sequence, Union

import numpy as np
from scipy.special import erf

from .params import ObserverParams

__all__ = [
    "sig",
    "var_exp_power",
    "observer_injection",
    "observer_slope_bound",
    "FixedTimeObserver",
    "variable_gain_reaching",
    "surface_integrand",
    "Theorem2Phases",
    "theorem2_phases",
    "theorem2_bound",
]

_SQRT_PI = math.sqrt(math.pi)


# --------------------------------------------------------------------------- primitives
def sig(x, a):
    """``⌈x⌋^a = |x|^a sign(x)`` (Notation 1), element-wise; 0 at x = 0.

    ``a`` broadcasts against ``x``.  Odd in x for every a > 0.
    """
    x = np.asarray(x, dtype=float)
    # np.sign(0) = 0 is exactly what makes sig continuous at 0 for a > 0.
    return np.abs(x) ** a * np.sign(x)


def var_exp_power(x, g1, g2):
    """Variable-exponent term ``⌈x⌋^{g1 + g2 sign(|x| - 1)}`` of (5)/(6)/(9)/(20).

    The exponent is ``g1 - g2`` for |x| < 1 and ``g1 + g2`` for |x| >= 1
    (Notation 1: sign(0) = +1 for the switch).  Continuous, since both powers
    of |x| = 1 equal 1.
    """
    x = np.asarray(x, dtype=float)
    expo = np.where(np.abs(x) >= 1.0, np.add(g1, g2), np.subtract(g1, g2))
    return sig(x, expo)


def _observer_arrays(params):
    """(l1, l2, l3, eps, g1, g2, g3) as floats, or as (c,) arrays for per-channel params."""
    names = ObserverParams._NAMES
    if isinstance(params, ObserverParams):
        return tuple(getattr(params, n) for n in names)
    if isinstance(params, (list, tuple)) and params and all(isinstance(p, ObserverParams) for p in params):
        return tuple(np.array([getattr(p, n) for p in params], dtype=float) for n in names)
    if isinstance(params, dict):
        return tuple(np.asarray(params[n], dtype=float) for n in names)
    raise TypeError(
        "observer params must be an ObserverParams, a sequence of ObserverParams (one per channel, "
        f"last axis) or a dict with keys {names}; got {type(params).__name__}"
    )


def observer_injection(z, params):
    """Observer estimate, eq. (6) / (21)::

        d_hat = l1 erf(z/eps) + l2 ⌈z⌋^{gamma1 + gamma2 sign(|z|-1)} + l3 ⌈z⌋^{gamma3}

    ``erf`` is the standard error function (corrected Lemma 4, kernel
    ``e^{-t^2}``).  ``params`` is an :class:`ObserverParams` (same gains for
    every element) or a sequence of them, one per channel of the last axis of z.
    """
    l1, l2, l3, eps, g1, g2, g3 = _observer_arrays(params)
    z = np.asarray(z, dtype=float)
    return l1 * erf(z / eps) + l2 * var_exp_power(z, g1, g2) + l3 * sig(z, g3)


def observer_slope_bound(params, z_max: float = 1.0):
    """Upper bound L of |d d_hat / dz| over ``|z| <= z_max`` without the
    fractional term's singular slope at 0 (per channel if params is a sequence)::

        L = 2 l1/(sqrt(pi) eps) + l2 (g1+g2) max(1,z_max)^(g1+g2-1) + l3 g3 max(1,z_max)^(g3-1)

    The first term is the erf slope at 0 (its maximum); the fractional
    ``l2 (g1-g2) |z|^(g1-g2-1)`` for |z| < 1 is accounted for separately by
    the chattering band of :meth:`FixedTimeObserver.check_rate`.
    """
    l1, l2, l3, eps, g1, g2, g3 = _observer_arrays(params)
    zm = max(1.0, float(z_max))
    return 2.0 * l1 / (_SQRT_PI * eps) + l2 * (g1 + g2) * zm ** (g1 + g2 - 1.0) + l3 * g3 * zm ** (g3 - 1.0)


# --------------------------------------------------------------------------- observer
ObserverSpec = Union[ObserverParams, Sequence[ObserverParams]]


class FixedTimeObserver:
    """Fixed-time disturbance observer, eqs. (5)/(6) (HMAS) and (20)/(21) (WMR).

    Plant channel: ``y' = u + d`` with y measured (``q_{i,m}`` for the HMAS,
    ``(omega_i, v_i)`` for the WMR, channel 0 angular / channel 1 linear).
    Observer: ``z = y - sigma``, ``sigma' = u + d_hat(z)``, so
    ``z' = d - d_hat(z)`` and z settles where ``d_hat(z) = d`` (Theorem 1).

    Discrete form (control period dt, zero-order hold on u)::

        d_hat_k  = d_hat(y_k - sigma_k)
        sigma_{k+1} = sigma_k + dt (u_k + d_hat_k)

    Explicit Euler with z frozen at the sample is the consistent choice: y
    between samples is not measured.  With y integrated exactly,
    ``z_{k+1} = z_k + int_{t_k}^{t_k+dt} d - dt d_hat(z_k)``: a constant d is
    a fixed point with ``d_hat = d`` exactly, and the error map has slope
    ``1 - dt d_hat'(z*)``, so the update is stable iff ``0 < dt d_hat' < 2``.

    Parameters
    ----------
    params:
        One :class:`ObserverParams` for every element, or a sequence of c of
        them (one per channel of the last axis; WMR: ``(angular, linear)``).
    dt:
        Optional control period; if given, :meth:`check_rate` runs now.

    Attributes
    ----------
    sigma: ndarray or None
        Observer state, shape of y; ``copy.deepcopy`` / :meth:`copy` clone it.
    """

    def __init__(self, params: ObserverSpec, dt: float | None = None):
        if isinstance(params, ObserverParams):
            self.params = params
            self.n_channels = None
        else:
            self.params = tuple(params)
            if not self.params or not all(isinstance(p, ObserverParams) for p in self.params):
                raise TypeError("FixedTimeObserver: params must be an ObserverParams or a sequence of them")
            self.n_channels = len(self.params)
        self._arrays = _observer_arrays(self.params)
        self.sigma: np.ndarray | None = None
        self._rate_ok_dt: float | None = None
        if dt is not None:
            self.check_rate(dt)

    # -- state
    def _as_y(self, y, what="y") -> np.ndarray:
        y = np.asarray(y, dtype=float)
        if self.n_channels is not None and (y.ndim == 0 or y.shape[-1] != self.n_channels):
            raise ValueError(f"FixedTimeObserver: {what} must have {self.n_channels} channels on its last axis, "
                             f"got shape {y.shape}")
        return y

    def reset(self, y0, mask=None) -> None:
        """Set ``sigma = y0`` so that z = 0 at the start (zero initial estimate).

        ``mask`` (boolean, the leading shape of y0, or y0's shape) resets only
        the selected entries, e.g. the environments that just terminated.
        """
        y0 = self._as_y(y0, "y0")
        if mask is None or self.sigma is None:
            if mask is not None:
                raise ValueError("FixedTimeObserver.reset: a mask needs a previous full reset")
            self.sigma = np.array(y0, dtype=float, copy=True)
            return
        mask = np.asarray(mask, dtype=bool)
        if mask.ndim < self.sigma.ndim:
            mask = mask.reshape(mask.shape + (1,) * (self.sigma.ndim - mask.ndim))
        self.sigma = np.where(mask, np.broadcast_to(y0, self.sigma.shape), self.sigma)

    def _require_state(self):
        if self.sigma is None:
            raise RuntimeError("FixedTimeObserver: call reset(y0) before estimate/update")

    def innovation(self, y) -> np.ndarray:
        """Auxiliary variable ``z = y - sigma`` (z_i of §3.1, varsigma_i of §4.1)."""
        self._require_state()
        return self._as_y(y) - self.sigma

    def estimate(self, y) -> np.ndarray:
        """``d_hat(z)``, eq. (6)/(21), at ``z = y - sigma``; the state is not changed."""
        return observer_injection(self.innovation(y), self.params)

    def update(self, y, u, dt: float) -> np.ndarray:
        """One control period: return ``d_hat_k = d_hat(y_k - sigma_k)`` and
        integrate (5)/(20): ``sigma <- sigma + dt (u_k + d_hat_k)`` (ZOH, explicit Euler).

        ``u`` is the input applied over the period (broadcast to y).  The
        first call with a new dt runs :meth:`check_rate`.
        """
        dt = float(dt)
        if dt != self._rate_ok_dt:
            self.check_rate(dt)
        d_hat = self.estimate(y)
        self.sigma = self.sigma + dt * (np.asarray(u, dtype=float) + d_hat)
        return d_hat

    def copy(self) -> "FixedTimeObserver":
        """Independent clone (parameters shared, state copied)."""
        return _copy.deepcopy(self)

    # -- discrete-time stability
    def rate_gain(self, z_max: float = 1.0):
        """:func:`observer_slope_bound` of this observer (per channel if per-channel params)."""
        return observer_slope_bound(self.params, z_max)

    def check_rate(self, dt: float, z_max: float = 1.0):
        """Check the discrete-time stability condition of the Euler update.

        The error map ``z -> z + dt (d - d_hat(z))`` is stable around its fixed
        point iff ``0 < dt d_hat'(z*) < 2``.  Outside the fractional term's
        singularity at 0 the slope is bounded by ``L`` of
        :func:`observer_slope_bound`; near z = 0 it is dominated by the erf term,
        ``d_hat'(0) = 2 l1/(sqrt(pi) eps) + (fractional term)``, so the condition is::

            dt * L = dt * (2 l1/(sqrt(pi) eps) + l2 (g1+g2) + l3 g3) < 2   (z_max = 1).

        The fractional ``l2 |z|^(g1-g2)`` term (slope -> inf at 0) then only
        causes chattering of z in the band ``|z| <= r_c`` with
        ``r_c = (dt l2 (g1-g2) / (2 - dt L))^(1/(1-g1+g2))``, which is returned
        (per channel).  Raises ``ValueError`` with the numbers when violated.
        """
        dt = float(dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"FixedTimeObserver.check_rate: dt = {dt!r} must be finite and > 0")
        l1, l2, l3, eps, g1, g2, g3 = self._arrays
        L = np.asarray(self.rate_gain(z_max), dtype=float)
        prod = dt * L
        bad = np.atleast_1d(prod >= 2.0)
        if np.any(bad):
            Ls = np.atleast_1d(L)
            ch = int(np.flatnonzero(bad)[0])
            where = f" (channel {ch})" if self.n_channels is not None else ""
            l1c, epsc = np.atleast_1d(l1)[ch % np.size(l1)], np.atleast_1d(eps)[ch % np.size(eps)]
            raise ValueError(
                f"FixedTimeObserver: discrete-time observer unstable{where}: dt * L = {dt:g} * {Ls[ch]:.6g} = "
                f"{dt * Ls[ch]:.6g} >= 2, where L = 2*l1/(sqrt(pi)*eps) + l2*(g1+g2) + l3*g3 "
                f"(erf part 2*{l1c:g}/(sqrt(pi)*{epsc:g}) = {2 * l1c / (_SQRT_PI * epsc):.6g}); "
                f"need dt < {2.0 / Ls[ch]:.6g} s or a larger eps / smaller gains"
            )
        a = g1 - g2
        band = (dt * l2 * a / (2.0 - prod)) ** (1.0 / (1.0 - a))
        self._rate_ok_dt = dt if z_max == 1.0 else self._rate_ok_dt
        return band


# --------------------------------------------------------------------------- protocol helpers
def variable_gain_reaching(s, a1, a2, b1, b2):
    """``W(s) = (a1 + a2 e^{-|s|}) ⌈s⌋^{b1 + b2 sign(|s|-1)}`` of (10), element-wise.

    Same term in (23) with ``(m2, m1, alpha1, alpha2)`` and in (26) with
    ``(m5, m4, beta1, beta2)``.
    """
    s = np.asarray(s, dtype=float)
    return (a1 + a2 * np.exp(-np.abs(s))) * var_exp_power(s, b1, b2)


def surface_integrand(e_list, k, p, q):
    """``sum_j k_j (⌈e_j⌋^{p_j} + ⌈e_j⌋^{q_j})``, the integrand of the surface (8).

    ``e_list``: array with the chain index j on the LAST axis, shape
    ``(..., m)``, or a list/tuple of m arrays of equal shape (stacked on a new
    last axis).  ``k, p, q``: length-m sequences (or scalars).  Returns shape ``(...)``.
    """
    if isinstance(e_list, (list, tuple)):
        e = np.stack([np.asarray(x, dtype=float) for x in e_list], axis=-1)
    else:
        e = np.asarray(e_list, dtype=float)
    k, p, q = (np.asarray(v, dtype=float) for v in (k, p, q))
    if e.ndim == 0 or any(v.ndim > 1 or (v.ndim == 1 and v.shape[0] != e.shape[-1]) for v in (k, p, q)):
        raise ValueError(f"surface_integrand: chain length mismatch, e shape {e.shape}, "
                         f"k {k.shape}, p {p.shape}, q {q.shape}")
    return np.sum(k * (sig(e, p) + sig(e, q)), axis=-1)


# --------------------------------------------------------------------------- Theorem 2
class Theorem2Phases(NamedTuple):
    """Reaching-time bound of Theorem 2 split in its two phases."""

    t1: float      #: ||s|| > 1 -> ||s|| <= 1, driven by a3 (eq. 12, corrected)
    t2: float      #: ||s|| <= 1 -> s = 0, driven by a1 (eq. 13)
    abar1: float
    abar2: float

    @property
    def t0(self) -> float:
        return self.t1 + self.t2


def theorem2_phases(a1, a3, b1, b2, b3, n, *, a2=0.0, form: str = "errata") -> Theorem2Phases:
    """Both phases of the Theorem 2 reaching-time bound (see :func:`theorem2_bound`)."""
    a1, a2, a3, b1, b2, b3 = (float(v) for v in (a1, a2, a3, b1, b2, b3))
    n = int(n)
    if n < 1:
        raise ValueError(f"theorem2_bound: n = {n} must be >= 1")
    if not (a1 > 0 and a3 > 0 and a2 >= 0):
        raise ValueError(f"theorem2_bound: need a1 > 0, a3 > 0, a2 >= 0, got a1={a1:g}, a2={a2:g}, a3={a3:g}")
    if not (b3 > 1 and 0 < b1 - b2 < 1):
        raise ValueError(f"theorem2_bound: need b3 > 1 and 0 < b1 - b2 < 1, got b1={b1:g}, b2={b2:g}, b3={b3:g}")
    if form == "errata":
        abar1 = 2.0 * a3 * n ** (-b3)
        abar2 = 2.0 * a1 * n ** (b2 - b1)
    elif form == "tight":
        abar1 = 2.0 * a3 * n ** ((1.0 - b3) / 2.0)
        abar2 = 2.0 * (a1 + a2 * math.exp(-1.0))
    else:
        raise ValueError(f"theorem2_bound: form must be 'errata' or 'tight', got {form!r}")
    t1 = 2.0 / (abar1 * (b3 - 1.0))
    t2 = 2.0 / (abar2 * (1.0 - b1 + b2))
    return Theorem2Phases(t1, t2, abar1, abar2)


def theorem2_bound(a1, a3, b1, b2, b3, n, *, a2=0.0, form: str = "errata") -> float:
    """Reaching-time bound of Theorem 2: ``t0 <= 2/(abar1 (b3-1)) + 2/(abar2 (1-b1+b2))``.

    Bounds the time for the sliding variable s in R^n (n followers) to reach
    s = 0 under ``s' = -W(s) - a3 ⌈s⌋^{b3} - rho0 sign(s) + H d_tilde`` with
    ``rho0 >= ||H|| ||d_tilde||`` (errata (11)); it does NOT include the
    sliding phase nor the observer's T_d0.  V2 = s^T s:

    * ``form="errata"`` (default): ``abar1 = 2 a3 n^{-b3}``,
      ``abar2 = 2 a1 n^{b2-b1}`` -- the errata's corrected constants;
    * ``form="tight"``: ``abar1 = 2 a3 n^{(1-b3)/2}`` (Lemma 2 applied to
      x_i = s_i^2 with exponent (b3+1)/2) and ``abar2 = 2 (a1 + a2/e)`` (for
      |s_i| <= 1 the power (1+b1-b2)/2 < 1 is subadditive, so no n factor,
      and ``e^{-|s_i|} >= 1/e``).  Both are valid; "tight" is never larger.
    """
    return theorem2_phases(a1, a3, b1, b2, b3, n, a2=a2, form=form).t0
