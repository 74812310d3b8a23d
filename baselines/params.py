"""Typed, validated parameter sets of the fixed-time observer and protocols.

Every class is a frozen dataclass whose ``__post_init__`` checks the paper's
constraints (as corrected in ``docs/derivation.md (section B)`` and the errata)
and raises ``ValueError`` naming the first violated constraint, e.g.::

    ObserverParams: gamma3 = 1 violates gamma3 > 1 (eq. 5, Theorem 1)

Each class takes ``validate: bool = True``; with ``validate=False`` the same
checks run but only emit a :class:`ParamsWarning` (for experts reproducing the
paper's printed, inconsistent list).  Structural errors (wrong types, chains of
mismatched length) always raise, because no object could be used.

Classes
-------
* :class:`ObserverParams` -- the observer (5)/(6) and (20)/(21).
* :class:`SurfaceParams` -- the integral sliding surface (8), (22)-(25):
  positive gains, ``0 < p_j < 1 < q_j``, Bhat-Bernstein homogeneous
  exponents and Hurwitz linearised gains (errata, §3).
* :class:`ReachingParams` -- the reaching law of (9)/(10) (HMAS names a, b);
  the WMR laws (23)/(26) reuse it with the documented renaming.
* :class:`HMASParams`, :class:`WMRParams` -- the complete sets, with
  ``default(...)`` constructors.
* :func:`paper_printed_wmr_params` -- the Section 5 list as printed.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from math import comb
from types import MappingProxyType
from typing import List, Sequence, Tuple

import numpy as np

__all__ = [
    "ParamsWarning",
    "ObserverParams",
    "SurfaceParams",
    "ReachingParams",
    "HMASParams",
    "WMRParams",
    "COUPLED_MODES",
    "homogeneous_exponents",
    "PAPER_PRINTED",
    "PAPER_FILLED",
    "paper_printed_wmr_params",
    "paper_printed_violations",
]

#: Tolerance of the homogeneity check on the exponents of (8).
HOMOGENEITY_TOL = 1e-9

#: WMR closures that solve the coupled law (10), H (u + d̂) = r, on the consensus errors
#: (one Jacobi sweep, or exactly); their default gains are :meth:`WMRParams.coupled`.
COUPLED_MODES = ("jacobi", "centralized")


class ParamsWarning(UserWarning):
    """Emitted instead of ``ValueError`` when a params class has ``validate=False``."""


def _fmt(x) -> str:
    if isinstance(x, tuple):
        return "(" + ", ".join(_fmt(v) for v in x) + ")"
    return f"{x:.10g}"


def _as_float(owner: str, name: str, value) -> float:
    if isinstance(value, bool):
        raise TypeError(f"{owner}: {name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{owner}: {name} must be a number, got {value!r}") from None


def _finalise(obj, violations: List[str]) -> None:
    # One shared policy so that every class behaves identically under validate=False.
    if not violations:
        return
    msg = violations[0]
    if len(violations) > 1:
        msg += " [further violations: " + "; ".join(violations[1:]) + "]"
    if obj.validate:
        raise ValueError(msg)
    warnings.warn(f"unvalidated parameters ({len(violations)} violation(s)): {msg}", ParamsWarning, stacklevel=4)


def _exponent_triple(owner: str, names: Tuple[str, str, str], g1: float, g2: float, g3: float, ref: str) -> List[str]:
    """Constraints shared by (5), (9), (20), (23), (26) on a variable exponent
    ``g1 + g2 sign(|x|-1)`` and the high power ``g3``."""
    n1, n2, n3 = names
    out = []
    if not g1 + g2 > 1:
        out.append(f"{owner}: {n1} + {n2} = {_fmt(g1 + g2)} violates {n1} + {n2} > 1 ({ref})")
    if not 0 < g1 - g2 < 1:
        out.append(f"{owner}: {n1} - {n2} = {_fmt(g1 - g2)} violates 0 < {n1} - {n2} < 1 ({ref})")
    if not g3 > 1:
        out.append(f"{owner}: {n3} = {_fmt(g3)} violates {n3} > 1 ({ref})")
    return out


# --------------------------------------------------------------------------- observer
@dataclass(frozen=True)
class ObserverParams:
    """Gains of the fixed-time disturbance observer, eqs. (5)/(6) and (20)/(21).

    ``d_hat = l1 erf(z/eps) + l2 sig(z, gamma1 + gamma2 sign(|z|-1)) + l3 sig(z, gamma3)``.

    Constraints (eq. 5, Theorem 1): ``l1, l2, l3, eps > 0``,
    ``gamma1 + gamma2 > 1``, ``0 < gamma1 - gamma2 < 1``, ``gamma3 > 1``;
    ``l1 > k_bar`` (Assumption 2/4) depends on the disturbance bound and is
    checked by :meth:`check_bound`.  For the WMR, channel 0 (angular) uses
    ``l_{11..13}, eps_1, gamma_{11..13}`` and channel 1 (linear) the
    ``l_{21..23}, eps_2, gamma_{21..23}`` of (20).
    """

    l1: float
    l2: float
    l3: float
    eps: float
    gamma1: float
    gamma2: float
    gamma3: float
    validate: bool = True

    _NAMES = ("l1", "l2", "l3", "eps", "gamma1", "gamma2", "gamma3")

    def __post_init__(self):
        for n in self._NAMES:
            object.__setattr__(self, n, _as_float("ObserverParams", n, getattr(self, n)))
        _finalise(self, self.violations())

    def violations(self) -> List[str]:
        """All violated constraints, in the order the error would report them."""
        out = []
        for n in ("l1", "l2", "l3", "eps"):
            v = getattr(self, n)
            if not (v > 0 and math.isfinite(v)):
                out.append(f"ObserverParams: {n} = {_fmt(v)} violates {n} > 0 (eq. 5)")
        out += _exponent_triple(
            "ObserverParams", ("gamma1", "gamma2", "gamma3"), self.gamma1, self.gamma2, self.gamma3, "eq. 5, Theorem 1"
        )
        return out

    def check_bound(self, k_bar: float) -> "ObserverParams":
        """Enforce ``l1 > k_bar`` (Assumption 2 for (5), Assumption 4 for (20)).

        ``k_bar`` bounds |d| of the channel; the erf term saturates at ``l1``,
        so ``l1 <= k_bar`` leaves the Lyapunov derivative of Theorem 1
        without the ``(l1 - k_bar)||z||_1 >= 0`` margin.  Returns ``self``.
        """
        k_bar = float(k_bar)
        if not k_bar >= 0:
            raise ValueError(f"ObserverParams.check_bound: k_bar = {_fmt(k_bar)} must be >= 0")
        if not self.l1 > k_bar:
            raise ValueError(
                f"ObserverParams: l1 = {_fmt(self.l1)} violates l1 > k_bar = {_fmt(k_bar)} "
                "(disturbance bound, Assumption 2/4)"
            )
        return self

    @classmethod
    def default(cls, k_bar: float, eps: float = 0.1, validate: bool = True) -> "ObserverParams":
        """A well-behaved observer for a channel with ``|d| <= k_bar``.

        ``l1 = 1.5 k_bar`` (50 % margin over Assumption 2/4), ``l2 = l3 = k_bar``,
        ``eps = 0.1``, ``gamma = (1.0, 0.2, 1.2)`` (exponent 0.8 for |z| < 1,
        1.2 above, 1.2 for the high power): close to 1 so that the explicit
        100 Hz update stays far from its rate limit (``dt * L ~ 0.1 < 2`` for
        ``k_bar = 0.5``, see ``FixedTimeObserver.check_rate``).
        """
        k_bar = float(k_bar)
        if not k_bar > 0:
            raise ValueError(f"ObserverParams.default: k_bar = {_fmt(k_bar)} must be > 0")
        p = cls(1.5 * k_bar, k_bar, k_bar, eps, 1.0, 0.2, 1.2, validate=validate)
        if validate:
            p.check_bound(k_bar)
        return p


# --------------------------------------------------------------------------- surface
def homogeneous_exponents(m: int, kappa: float) -> Tuple[float, ...]:
    """Bhat-Bernstein exponents ``alpha_j = (1 + m kappa) / (1 + (j-1) kappa)``, j = 1..m.

    With weights ``r_j = 1 + (j-1) kappa`` the chain ``e_j' = e_{j+1}``,
    ``e_m' = -sum_j k_j sig(e_j, alpha_j)`` is homogeneous of degree kappa
    (derivation in ``docs/derivation.md (section B)``).
    """
    if m < 1:
        raise ValueError(f"homogeneous_exponents: m = {m} must be >= 1")
    if not kappa > -1.0 / m:
        raise ValueError(f"homogeneous_exponents: kappa = {_fmt(kappa)} violates kappa > -1/m = {_fmt(-1.0 / m)}")
    return tuple((1.0 + m * kappa) / (1.0 + (j - 1) * kappa) for j in range(1, m + 1))


def _kappa_of(alpha: Sequence[float]) -> float:
    """kappa reproducing alpha_m; the other alpha_j are then predicted from it."""
    m = len(alpha)
    a = alpha[-1]
    den = a * (m - 1) - m
    if den == 0:
        return math.inf
    return (1.0 - a) / den


def _hurwitz_roots(coeffs_low_to_high: Sequence[float]) -> np.ndarray:
    """Roots of lambda^m + c_m lambda^(m-1) + ... + c_1 with c_j = coeffs[j-1]."""
    poly = np.concatenate(([1.0], np.asarray(coeffs_low_to_high, dtype=float)[::-1]))
    return np.roots(poly)


@dataclass(frozen=True)
class SurfaceParams:
    """Integral sliding surface (8): ``s = e_m + int sum_j k_j (sig(e_j,p_j) + sig(e_j,q_j))``.

    ``k, p, q`` are tuples of length m (the chain order; j = 1 multiplies the
    lowest derivative e_1).  On ``s = 0`` the chain is
    ``e_j' = e_{j+1}``, ``e_m' = -sum_j k_j (sig(e_j,p_j) + sig(e_j,q_j))``.

    Constraints (eq. 8 and the errata): ``k_j > 0``, ``0 < p_j < 1 < q_j``;
    ``p`` and ``q`` are homogeneous chains
    ``p_j = (1 + m kp)/(1 + (j-1) kp)``, kp in (-1/m, 0) and
    ``q_j = (1 + m kq)/(1 + (j-1) kq)``, kq > 0 (tolerance 1e-9); the
    linearised polynomial ``lambda^m + 2k_m lambda^(m-1) + ... + 2k_1`` (each
    ``k_j(sig^p + sig^q) ~ 2 k_j e_j`` where |e_j| ~ 1) and the
    polynomial of the homogeneous approximations at 0 and infinity
    ``lambda^m + k_m lambda^(m-1) + ... + k_1`` are both Hurwitz.

    WMR: the attitude surface s_i1 uses (k1, k2) with m = 2, the position
    surface s_i2 uses (k3, k4, k5) with m = 3 (paper's global numbering).
    """

    k: Tuple[float, ...]
    p: Tuple[float, ...]
    q: Tuple[float, ...]
    validate: bool = True

    def __post_init__(self):
        for n in ("k", "p", "q"):
            v = getattr(self, n)
            if np.ndim(v) == 0:
                v = (v,)
            object.__setattr__(self, n, tuple(_as_float("SurfaceParams", f"{n}_{j + 1}", x) for j, x in enumerate(v)))
        if not (len(self.k) == len(self.p) == len(self.q) >= 1):
            raise ValueError(
                f"SurfaceParams: k, p, q must have the same length m >= 1, got {len(self.k)}, {len(self.p)}, {len(self.q)}"
            )
        _finalise(self, self.violations())

    @property
    def m(self) -> int:
        """Order of the chain."""
        return len(self.k)

    @property
    def kappa_p(self) -> float:
        """Homogeneity degree of the p-chain inferred from p_m (meaningful when homogeneous)."""
        return _kappa_of(self.p)

    @property
    def kappa_q(self) -> float:
        """Homogeneity degree of the q-chain inferred from q_m (meaningful when homogeneous)."""
        return _kappa_of(self.q)

    def linear_poles(self, factor: float = 2.0) -> np.ndarray:
        """Roots of ``lambda^m + factor k_m lambda^(m-1) + ... + factor k_1``.

        ``factor = 2`` is the linearised sliding dynamics (|e| ~ 1),
        ``factor = 1`` the kappa -> 0 limit of the approximations at 0 and infinity.
        """
        return _hurwitz_roots([factor * kj for kj in self.k])

    def violations(self) -> List[str]:
        m = self.m
        out = []
        for j, kj in enumerate(self.k, 1):
            if not (kj > 0 and math.isfinite(kj)):
                out.append(f"SurfaceParams: k_{j} = {_fmt(kj)} violates k_j > 0 (eq. 8)")
        for j, pj in enumerate(self.p, 1):
            if not 0 < pj < 1:
                out.append(f"SurfaceParams: p_{j} = {_fmt(pj)} violates 0 < p_j < 1 (eq. 8)")
        for j, qj in enumerate(self.q, 1):
            if not (qj > 1 and math.isfinite(qj)):
                out.append(f"SurfaceParams: q_{j} = {_fmt(qj)} violates q_j > 1 (eq. 8)")
        out += self._homogeneity("p", self.p, lo=-1.0 / m, hi=0.0)
        out += self._homogeneity("q", self.q, lo=0.0, hi=math.inf)
        if all(math.isfinite(kj) for kj in self.k):
            for factor, what in ((2.0, "linearised sliding polynomial lambda^m + 2k_m lambda^(m-1) + ... + 2k_1"),
                                 (1.0, "homogeneous-approximation polynomial lambda^m + k_m lambda^(m-1) + ... + k_1")):
                roots = self.linear_poles(factor)
                if not np.all(roots.real < 0):
                    out.append(
                        f"SurfaceParams: k = {_fmt(self.k)} violates Hurwitz {what} "
                        f"(max Re root = {_fmt(float(roots.real.max()))}; errata §3, fixed-time surface)"
                    )
        return out

    def _homogeneity(self, name: str, alpha: Tuple[float, ...], lo: float, hi: float) -> List[str]:
        m = len(alpha)
        kappa = _kappa_of(alpha)
        rule = f"{name}_j = (1 + m*kappa_{name})/(1 + (j-1)*kappa_{name})"
        rng = f"kappa_{name} in ({_fmt(lo)}, {'inf' if hi == math.inf else _fmt(hi)})"
        if not (math.isfinite(kappa) and lo < kappa < hi):
            return [
                f"SurfaceParams: {name} = {_fmt(alpha)} is not a homogeneous chain: {rule} needs {rng}, "
                f"{name}_m = {_fmt(alpha[-1])} gives kappa_{name} = {_fmt(kappa)} (errata §3, Bhat-Bernstein)"
            ]
        expected = homogeneous_exponents(m, kappa)
        err = max(abs(a - b) for a, b in zip(alpha, expected))
        if err > HOMOGENEITY_TOL:
            return [
                f"SurfaceParams: {name} = {_fmt(alpha)} is not a homogeneous chain: {rule} with "
                f"kappa_{name} = {_fmt(kappa)} gives {_fmt(expected)} (max error {err:.3g} > {HOMOGENEITY_TOL:g}; "
                "errata §3, Bhat-Bernstein)"
            ]
        return []

    @classmethod
    def homogeneous(
        cls,
        m: int,
        bandwidth: float | None = None,
        poles: Sequence[float] | None = None,
        kappa_p: float = -0.1,
        kappa_q: float = 0.1,
        validate: bool = True,
    ) -> "SurfaceParams":
        """A fixed-time surface of order m with homogeneous exponents.

        Gains place the roots of the linearised polynomial
        ``lambda^m + 2k_m lambda^(m-1) + ... + 2k_1`` at ``poles`` (negative
        reals or conjugate pairs), or all at ``-bandwidth``:
        ``k_j = C(m, j-1) bandwidth^(m-j+1) / 2``.  Exponents follow
        :func:`homogeneous_exponents` with ``kappa_p`` and ``kappa_q``.
        """
        m = int(m)
        if m < 1:
            raise ValueError(f"SurfaceParams.homogeneous: m = {m} must be >= 1")
        if not -1.0 / m < kappa_p < 0:
            raise ValueError(f"SurfaceParams.homogeneous: kappa_p = {_fmt(kappa_p)} violates -1/m = {_fmt(-1.0 / m)} "
                             "< kappa_p < 0 (needed for 0 < p_j < 1)")
        if not (kappa_q > 0 and math.isfinite(kappa_q)):
            raise ValueError(f"SurfaceParams.homogeneous: kappa_q = {_fmt(kappa_q)} violates kappa_q > 0 "
                             "(needed for q_j > 1)")
        if (bandwidth is None) == (poles is None):
            raise ValueError("SurfaceParams.homogeneous: give exactly one of bandwidth or poles")
        if poles is None:
            lam = float(bandwidth)
            if not lam > 0:
                raise ValueError(f"SurfaceParams.homogeneous: bandwidth = {_fmt(lam)} must be > 0")
            k = tuple(comb(m, j - 1) * lam ** (m - j + 1) / 2.0 for j in range(1, m + 1))
        else:
            poles = np.asarray(poles, dtype=complex).ravel()
            if poles.size != m:
                raise ValueError(f"SurfaceParams.homogeneous: need {m} poles, got {poles.size}")
            poly = np.poly(poles)  # [1, c_m, ..., c_1]
            if np.max(np.abs(poly.imag)) > 1e-9 * max(1.0, np.max(np.abs(poly))):
                raise ValueError("SurfaceParams.homogeneous: complex poles must come in conjugate pairs")
            k = tuple(float(c) / 2.0 for c in poly.real[1:][::-1])
        return cls(k, homogeneous_exponents(m, kappa_p), homogeneous_exponents(m, kappa_q), validate=validate)


# --------------------------------------------------------------------------- reaching law
@dataclass(frozen=True)
class ReachingParams:
    """Reaching law of (9)/(10):
    ``-(a1 + a2 e^{-|s|}) sig(s, b1 + b2 sign(|s|-1)) - a3 sig(s, b3) - rho sign(s)``.

    Constraints (Theorem 2): ``a1, a2, a3 > 0``, ``b1 + b2 > 1``,
    ``0 < b1 - b2 < 1``, ``b3 > 1``, ``rho >= 0`` (theory wants
    ``rho >= ||H|| ||d_tilde||``, which depends on the graph and the observer).

    The WMR uses the same class twice (see :meth:`from_wmr_attitude`,
    :meth:`from_wmr_position`):

    * (23), attitude: ``m2 -> a1, m1 -> a2, m3 -> a3, alpha_k -> b_k, rho1 -> rho``;
    * (26), position: ``m5 -> a1, m4 -> a2, m6 -> a3, beta_k -> b_k, rho2 -> rho``.
    """

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    b3: float
    rho: float = 0.0
    validate: bool = True
    #: "" (HMAS, (9)), "attitude" ((23)) or "position" ((26)); only changes
    #: the names quoted in error messages.
    source: str = field(default="", compare=False)

    _NAMES = ("a1", "a2", "a3", "b1", "b2", "b3", "rho")
    _ALIASES = MappingProxyType({
        "": {},
        "attitude": {"a1": "m2", "a2": "m1", "a3": "m3", "b1": "alpha1", "b2": "alpha2", "b3": "alpha3", "rho": "rho1"},
        "position": {"a1": "m5", "a2": "m4", "a3": "m6", "b1": "beta1", "b2": "beta2", "b3": "beta3", "rho": "rho2"},
    })

    def __post_init__(self):
        for n in self._NAMES:
            object.__setattr__(self, n, _as_float("ReachingParams", n, getattr(self, n)))
        if self.source not in self._ALIASES:
            raise ValueError(f"ReachingParams: source must be '', 'attitude' or 'position', got {self.source!r}")
        _finalise(self, self.violations())

    def _name(self, n: str) -> str:
        return self._ALIASES[self.source].get(n, n)

    def violations(self) -> List[str]:
        ref = {"": "Theorem 2",
               "attitude": "Theorem 2 via (23); stored as m2->a1, m1->a2, m3->a3, alpha->b, rho1->rho",
               "position": "Theorem 2 via (26); stored as m5->a1, m4->a2, m6->a3, beta->b, rho2->rho"}[self.source]
        out = []
        for n in ("a1", "a2", "a3"):
            v = getattr(self, n)
            if not (v > 0 and math.isfinite(v)):
                out.append(f"ReachingParams: {self._name(n)} = {_fmt(v)} violates {self._name(n)} > 0 ({ref})")
        out += _exponent_triple("ReachingParams", tuple(self._name(n) for n in ("b1", "b2", "b3")),
                                self.b1, self.b2, self.b3, ref)
        if not (self.rho >= 0 and math.isfinite(self.rho)):
            out.append(f"ReachingParams: {self._name('rho')} = {_fmt(self.rho)} violates {self._name('rho')} >= 0 ({ref})")
        return out

    @classmethod
    def from_wmr_attitude(cls, m1, m2, m3, alpha1, alpha2, alpha3, rho1=0.0, validate=True) -> "ReachingParams":
        """(23): ``(m2 + m1 e^{-|s|}) sig(s, alpha1 + alpha2 sign(|s|-1)) + m3 sig(s, alpha3) + rho1 sign(s)``."""
        return cls(m2, m1, m3, alpha1, alpha2, alpha3, rho1, validate=validate, source="attitude")

    @classmethod
    def from_wmr_position(cls, m4, m5, m6, beta1, beta2, beta3, rho2=0.0, validate=True) -> "ReachingParams":
        """(26): ``(m5 + m4 e^{-|s|}) sig(s, beta1 + beta2 sign(|s|-1)) + m6 sig(s, beta3) + rho2 sign(s)``."""
        return cls(m5, m4, m6, beta1, beta2, beta3, rho2, validate=validate, source="position")


# --------------------------------------------------------------------------- complete sets
def _check_type(owner, name, value, cls):
    if not isinstance(value, cls):
        raise TypeError(f"{owner}: {name} must be a {cls.__name__}, got {type(value).__name__}")


def _sub_violations(owner: str, parts) -> List[str]:
    # A part built with validate=False must not slip silently into a validated set.
    out = []
    for name, part in parts:
        out += [f"{owner}.{name}: {v}" for v in part.violations()]
    return out


@dataclass(frozen=True)
class HMASParams:
    """Complete parameters of the HMAS scheme, §3: observer (5)/(6), surface (8), protocol (9)/(10)."""

    observer: ObserverParams
    surface: SurfaceParams
    reaching: ReachingParams
    validate: bool = True

    def __post_init__(self):
        _check_type("HMASParams", "observer", self.observer, ObserverParams)
        _check_type("HMASParams", "surface", self.surface, SurfaceParams)
        _check_type("HMASParams", "reaching", self.reaching, ReachingParams)
        _finalise(self, self.violations())

    def violations(self) -> List[str]:
        return _sub_violations("HMASParams", (("observer", self.observer), ("surface", self.surface),
                                              ("reaching", self.reaching)))

    @property
    def m(self) -> int:
        return self.surface.m

    @classmethod
    def default(cls, m: int = 3, k_bar: float = 0.5, bandwidth: float = 1.5, eps: float = 0.1) -> "HMASParams":
        """Observer ``ObserverParams.default(k_bar, eps)``, homogeneous surface of
        order m with all linearised poles at ``-bandwidth`` (kappa_p = -0.1,
        kappa_q = 0.1), reaching law ``a = (1, 0.5, 0.5)``, ``b = (1.0, 0.2, 1.2)``,
        ``rho = 0.05``."""
        return cls(
            ObserverParams.default(k_bar, eps=eps),
            SurfaceParams.homogeneous(m, bandwidth=bandwidth),
            ReachingParams(1.0, 0.5, 0.5, 1.0, 0.2, 1.2, 0.05),
        )


@dataclass(frozen=True)
class WMRParams:
    """Complete parameters of the WMR scheme, §4.

    * ``observer_angular``: (20)/(21) with iota = 1, channel 0 (omega_i, d_i1);
    * ``observer_linear``: iota = 2, channel 1 (v_i, d_i2);
    * ``surface_attitude``: s_i1 over (e_i1, e_i2), gains (k1, k2), m = 2;
    * ``surface_position``: s_i2 over (e_i3, e_i4, e_i5), gains (k3, k4, k5), m = 3;
    * ``reaching_attitude``: (23) (m1, m2, m3, alpha, rho1) mapped as in ReachingParams;
    * ``reaching_position``: (26) (m4, m5, m6, beta, rho2);
    * ``omega0_min``: every WMR law divides by omega0; the leader must keep
      ``|omega0| >= omega0_min > 0``.
    """

    observer_angular: ObserverParams
    observer_linear: ObserverParams
    surface_attitude: SurfaceParams
    surface_position: SurfaceParams
    reaching_attitude: ReachingParams
    reaching_position: ReachingParams
    omega0_min: float = 0.05
    validate: bool = True

    def __post_init__(self):
        for name, cls in (("observer_angular", ObserverParams), ("observer_linear", ObserverParams),
                          ("surface_attitude", SurfaceParams), ("surface_position", SurfaceParams),
                          ("reaching_attitude", ReachingParams), ("reaching_position", ReachingParams)):
            _check_type("WMRParams", name, getattr(self, name), cls)
        object.__setattr__(self, "omega0_min", _as_float("WMRParams", "omega0_min", self.omega0_min))
        _finalise(self, self.violations())

    def violations(self) -> List[str]:
        out = _sub_violations("WMRParams", (
            ("observer_angular", self.observer_angular), ("observer_linear", self.observer_linear),
            ("surface_attitude", self.surface_attitude), ("surface_position", self.surface_position),
            ("reaching_attitude", self.reaching_attitude), ("reaching_position", self.reaching_position)))
        if self.surface_attitude.m != 2:
            out.append(f"WMRParams: surface_attitude.m = {self.surface_attitude.m} violates m = 2 (subsystem 19a)")
        if self.surface_position.m != 3:
            out.append(f"WMRParams: surface_position.m = {self.surface_position.m} violates m = 3 (subsystem 19b/24)")
        if not (self.omega0_min > 0 and math.isfinite(self.omega0_min)):
            out.append(f"WMRParams: omega0_min = {_fmt(self.omega0_min)} violates omega0_min > 0 (laws divide by omega0)")
        return out

    @property
    def observers(self) -> Tuple[ObserverParams, ObserverParams]:
        """Per-channel observer parameters in channel order (0: angular, 1: linear)."""
        return (self.observer_angular, self.observer_linear)

    @classmethod
    def default(
        cls,
        k_bar_angular: float = 0.5,
        k_bar_linear: float = 0.3,
        bandwidth_attitude: float = 1.4,
        bandwidth_position: float = 0.76,
        eps: float = 0.05,
        omega0_min: float = 0.05,
    ) -> "WMRParams":
        """Defaults a QBot 2e can execute, for a robot on a 0.4 m circle at ~0.15 m/s.

        * observers: ``ObserverParams.default(k_bar)`` per channel
          (l1 = 1.5 k_bar, l2 = l3 = k_bar, eps = 0.05, gamma = (1.0, 0.2, 1.2));
        * surfaces: homogeneous (kappa_p = -0.1, kappa_q = 0.1), linearised
          poles all at -1.4 rad/s (attitude, m = 2: k = (0.98, 1.4)) and
          -0.76 rad/s (position, m = 3: k = (0.2195, 0.8664, 1.14)); the
          attitude loop is faster because §4 assumes it settles first (T1);
        * reaching (23): m1 = 0.5, m2 = 1, m3 = 0.5, alpha = (1.0, 0.2, 1.2),
          rho1 = 0.015;  (26): m4 = 0.25, m5 = 0.5, m6 = 0.25,
          beta = (1.0, 0.2, 1.2), rho2 = 0.005 (s_i2 is scaled by omega0 ~ 0.375).

        The bandwidths are the largest that keep the paper's experiment inside the
        QBot 2e limits (|u1| <= 4 rad/s^2, |u2| <= 2 m/s^2, |v| <= 0.7 m/s) without
        clipping, from every corner of the +-0.5 m, +-1 rad box of initial errors
        (``ftform limits``; docs/results.md); the position poles set u2, which the law
        divides by omega0.  The sign gains meet the sufficient condition of Theorem 2
        for the distributed law (H = I), rho1 >= |d_tilde_1| and rho2 >= |omega0| |d_tilde_2|,
        at every step after 8 s of the paper's experiment (needed 0.0114 and 0.0034;
        docs/results.md); the condition depends on the observer error, so it is measured,
        not guaranteed, for other disturbances.
        """
        return cls(
            ObserverParams.default(k_bar_angular, eps=eps),
            ObserverParams.default(k_bar_linear, eps=eps),
            SurfaceParams.homogeneous(2, bandwidth=bandwidth_attitude),
            SurfaceParams.homogeneous(3, bandwidth=bandwidth_position),
            ReachingParams.from_wmr_attitude(0.5, 1.0, 0.5, 1.0, 0.2, 1.2, 0.015),
            ReachingParams.from_wmr_position(0.25, 0.5, 0.25, 1.0, 0.2, 1.2, 0.005),
            omega0_min=omega0_min,
        )

    @classmethod
    def coupled(cls, omega0_min: float = 0.05) -> "WMRParams":
        """Defaults of the coupled closures of (10) (``mode="jacobi"`` and
        ``"centralized"``): :meth:`default` with the linearised poles at -1.3 rad/s
        (attitude, k = (0.845, 1.3)) and -0.62 rad/s (position, k = (0.119164, 0.5766, 0.93)).

        The coupled laws act on the consensus errors e = H x (H = L + B), which are larger
        than the leader-relative errors x of the law on H = I: one Jacobi sweep from zero
        messages applies r_i / D_i, up to (row sum of |H|) / D_i times the broadcast input
        (2 on the paper graph's followers 1 and 2), and the exact H⁻¹ closure meets the
        super-linear branch of the fixed-time terms at |e| > 1 (docs/derivation.md D.1-D.2).
        With :meth:`default`'s poles the paper's experiment peaks at 4.42 rad/s², 2.72 m/s²,
        0.613 m/s (jacobi) and 3.91, 2.24, 0.602 (centralized) from the corners of the
        +-0.5 m, +-1 rad box; these poles are the largest on a 0.01 rad/s grid that keep
        both closures inside the QBot 2e limits (jacobi 3.98, 1.98, 0.520; centralized
        3.55, 1.74, 0.522; -1.31 gives 4.02 rad/s², -0.63 gives 2.03 m/s² in jacobi), for
        the linear law too.  The slowest settling from the corners grows from 17.4 s to
        22.1 s.
        """
        return cls.default(bandwidth_attitude=1.3, bandwidth_position=0.62, omega0_min=omega0_min)

    @classmethod
    def for_mode(cls, mode: str, omega0_min: float = 0.05) -> "WMRParams":
        """The default set of a WMR closure: :meth:`coupled` for the coupled closures of
        (10) (:data:`COUPLED_MODES`), :meth:`default` for the laws on H = I (``"broadcast"``,
        ``"distributed"``, ``"observer"``)."""
        from .policies import WMR_MODES  # the closures are defined with the policies

        if not isinstance(mode, str):
            raise TypeError(f"WMRParams.for_mode: mode must be a string, got {type(mode).__name__}")
        if mode not in WMR_MODES:
            raise ValueError(f"WMRParams.for_mode: mode must be one of {WMR_MODES}, got {mode!r}")
        return cls.coupled(omega0_min) if mode in COUPLED_MODES else cls.default(omega0_min=omega0_min)

    @classmethod
    def aggressive(cls, omega0_min: float = 0.05) -> "WMRParams":
        """Faster gains that exceed the QBot 2e's limits (peaks of about 6.5 rad/s^2 and
        4.4 m/s^2 on the paper's experiment): linearised poles at -2.5 (attitude) and
        -1.5 rad/s (position), reaching (23) m = (1, 2, 1), rho1 = 0.01 and (26)
        m = (0.5, 1, 0.5), rho2 = 0.005, observers as :meth:`default`.  For comparisons
        with an idealised actuator only."""
        return cls(
            ObserverParams.default(0.5, eps=0.05),
            ObserverParams.default(0.3, eps=0.05),
            SurfaceParams.homogeneous(2, bandwidth=2.5),
            SurfaceParams.homogeneous(3, bandwidth=1.5),
            ReachingParams.from_wmr_attitude(1.0, 2.0, 1.0, 1.0, 0.2, 1.2, 0.01),
            ReachingParams.from_wmr_position(0.5, 1.0, 0.5, 1.0, 0.2, 1.2, 0.005),
            omega0_min=omega0_min,
        )

    @classmethod
    def alternate(cls, omega0_min: float = 0.05) -> "WMRParams":
        """A second valid set, used to check that results do not hinge on one tuning:
        linearised poles at -1.5 (attitude) and -1.0 rad/s (position), observers with
        eps = 0.1 and l1 = 0.5 (l2 = l3 = k_bar as in :meth:`ObserverParams.default`),
        reaching (23) m = (1, 2, 1), rho1 = 0.01 and (26) m = (0.5, 1, 0.5),
        rho2 = 0.005.  Faster in position than :meth:`default`, so it exceeds the QBot 2e
        input limits from large initial errors."""
        return cls(
            ObserverParams(0.5, 0.5, 0.5, 0.1, 1.0, 0.2, 1.2),
            ObserverParams(0.5, 0.3, 0.3, 0.1, 1.0, 0.2, 1.2),
            SurfaceParams.homogeneous(2, bandwidth=1.5),
            SurfaceParams.homogeneous(3, bandwidth=1.0),
            ReachingParams.from_wmr_attitude(1.0, 2.0, 1.0, 1.0, 0.2, 1.2, 0.01),
            ReachingParams.from_wmr_position(0.5, 1.0, 0.5, 1.0, 0.2, 1.2, 0.005),
            omega0_min=omega0_min,
        )


# --------------------------------------------------------------------------- paper's list
#: Section 5 values exactly as printed (names as in the paper).
PAPER_PRINTED = MappingProxyType({
    "gamma1": 1.0, "gamma2": 0.01, "gamma3": 1.0, "gamma4": 0.01,
    "eps1": 0.1, "eps2": 0.1,
    "k1": 4.5, "k2": 4.0, "k3": 2.0, "k4": 74.0, "k5": 4.0,
    "alpha1": 0.01, "alpha2": 0.01, "beta1": 1.0, "beta2": 1.0,
    "p1": 0.53, "q1": 1.3, "p2": 0.53, "q2": 1.3,
})

#: Values the paper does not print, filled so that they violate nothing
#: themselves (every violation reported comes from the printed list).
#: gamma4 is taken as gamma_{12} of a second observer identical to the first.
PAPER_FILLED = MappingProxyType({
    "l11": 0.75, "l12": 1.0, "l13": 1.0,            # angular observer, l11 = 1.5 * 0.5
    "l21": 0.45, "l22": 1.0, "l23": 1.0,            # linear observer, l21 = 1.5 * 0.3
    "gamma21": 1.0, "gamma22": 0.01, "gamma23": 1.0,  # linear observer = angular one as printed
    "p_j, q_j": "p = 0.53, q = 1.3 for every j of both surfaces",
    "alpha3": 1.2, "beta3": 1.2,
    "m1": 1.0, "m2": 1.0, "m3": 1.0, "m4": 1.0, "m5": 1.0, "m6": 1.0,
    "rho1": 0.05, "rho2": 0.05,
})


def paper_printed_wmr_params(validate: bool = True) -> WMRParams:
    """The Section 5 list as printed, completed with :data:`PAPER_FILLED`.

    With ``validate=True`` raises ``ValueError`` at the first violated
    constraint, which is the angular observer's ``gamma3 = 1 violates
    gamma3 > 1``; the others are ``alpha1 + alpha2 = 0.02 > 1``,
    ``beta1 - beta2 = 0 in (0, 1)``, both surfaces' uniform p, q not being
    homogeneous chains, and the linear observer's gamma3 (see
    :func:`paper_printed_violations`).  With ``validate=False`` it builds and
    emits :class:`ParamsWarning`.
    """
    P, F = PAPER_PRINTED, PAPER_FILLED
    p, q = P["p1"], P["q1"]
    return WMRParams(
        ObserverParams(F["l11"], F["l12"], F["l13"], P["eps1"], P["gamma1"], P["gamma2"], P["gamma3"], validate=validate),
        ObserverParams(F["l21"], F["l22"], F["l23"], P["eps2"], F["gamma21"], F["gamma22"], F["gamma23"],
                       validate=validate),
        SurfaceParams((P["k1"], P["k2"]), (p, p), (q, q), validate=validate),
        SurfaceParams((P["k3"], P["k4"], P["k5"]), (p, p, p), (q, q, q), validate=validate),
        ReachingParams.from_wmr_attitude(F["m1"], F["m2"], F["m3"], P["alpha1"], P["alpha2"], F["alpha3"], F["rho1"],
                                         validate=validate),
        ReachingParams.from_wmr_position(F["m4"], F["m5"], F["m6"], P["beta1"], P["beta2"], F["beta3"], F["rho2"],
                                         validate=validate),
        validate=validate,
    )


def paper_printed_violations() -> List[str]:
    """Every constraint the printed Section 5 list violates (no warning, no error)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParamsWarning)
        return paper_printed_wmr_params(validate=False).violations()
