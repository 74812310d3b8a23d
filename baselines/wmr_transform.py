"""WMR formation-error transformation of the paper's §4, eqs. (14)-(19), (24), corrected.

Everything here is pure numpy (float64) and batch-first: every argument may be
an array of any leading shape that broadcasts (typically ``(B, N)`` for B
environments of N followers, with leader quantities passed as ``(B, 1)`` so
they broadcast over the followers).  There are no loops over agents.

Models (paper numbering)
------------------------
Follower i, eq. (14)::

    xdot = v cos(theta), ydot = v sin(theta), thetadot = omega,
    omegadot = u1 + d1,  vdot = u2 + d2.

Virtual leader, eq. (15), with time-varying omega0(t), v0(t) (thetadot0 = omega0).
Follower i's slot is the leader translated by a constant world-frame offset
delta_i: p_i* = p0 + delta_i with heading theta0 -- itself a feasible unicycle
trajectory with the leader's omega0, v0.

Conventions and corrections (each proven in ``tests/baselines/test_derivation_wmr.py``;
the derivation is in ``docs/derivation.md (section C)``)
------------------------------------------------------------------------------
* Errors, CORRECTED (16)-(17): Kanayama, reference-minus-follower,
  ``[x_e, y_e] = R(theta_i)^T (p0 + delta_i - p_i)``, ``theta_e = theta0 - theta_i``.
  The printed (16)-(17) are follower-minus-reference, for which the first
  line of (18) does not hold.
* Error dynamics, CORRECTED (18): ``xdot_e = omega_i y_e - v_i + v0 cos theta_e``
  (printed "omega" without index), ``ydot_e = v0 sin theta_e - omega_i x_e``,
  ``thetadot_e = omega0 - omega_i`` (printed ``omega_i - omega0``, which is
  the follower-minus-reference sign and contradicts ``xdot_1 = x_2`` in (19a)).
* Transformation, CORRECTED (19): x1 = theta_e, x2 = omega0 - omega_i,
  x3 = y_e, x4 = -omega0 x_e,
  ``x5 = -omega0^2 x3 + omega0 (v_i - v0) + (omegadot0/omega0) x4``
  (printed with x2 in the last term).
* (19a) as printed: ``xdot1 = x2``, ``xdot2 = omegadot0 - u1 - d1``.
* (19b), CORRECTED third line: the coefficient of x4 in xdot5 is
  ``omegaddot0/omega0 - omega0^2 - 2 omegadot0^2/omega0^2`` (printed
  ``omegadot0/omega0 ...``; (24) prints it correctly).  The other terms of the
  printed (19b) are confirmed by sympy.

Both typos of (19) vanish when omega0 and v0 are constant (a circle), so only
a time-varying leader exposes them.

Turning requirement
-------------------
Every law of §4 divides by omega0 (x4 = -omega0 x_e, the inverse x_e = -x4/omega0,
x5 and its drift, the position protocol (26)).  The virtual leader must keep
turning: |omega0| >= ``omega0_min`` > 0 at all times.  Each function that
divides by omega0 calls :func:`check_turning` and raises ``ValueError``
otherwise; ``OMEGA0_MIN`` is only a guard against division blow-up, the
control gains of (26) scale like 1/omega0 and a practical leader keeps
|omega0| far above it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "OMEGA0_MIN",
    "check_turning",
    "wrap_angle",
    "kanayama_errors",
    "pose_from_errors",
    "transformed_state",
    "inverse_transform",
    "x34_rates",
    "x5_drift",
    "transformed_rates",
]

#: Default lower bound on |omega0| (rad/s).  A guard against dividing by a
#: vanishing leader turn rate, not a tuning value.
OMEGA0_MIN = 1e-3

_F = np.float64


def _f(a):
    return np.asarray(a, dtype=_F)


def _bcast(*arrs):
    # Broadcast to a common shape and return writable, independent arrays
    # (np.broadcast_arrays gives read-only-ish views that alias the inputs).
    return tuple(np.array(a, dtype=_F) for a in np.broadcast_arrays(*arrs))


def check_turning(omega0, omega0_min: float = OMEGA0_MIN) -> np.ndarray:
    """Raise ``ValueError`` unless every |omega0| >= omega0_min.

    Every law of §4 ((19), (19b), (24), (26)) divides by omega0, so the
    virtual leader must keep turning; a straight-line leader (omega0 = 0) is
    outside the scope of this transformation.  NaN counts as a violation.

    Returns ``omega0`` as a float64 array so callers can reuse it.
    """
    if not (np.isfinite(omega0_min) and omega0_min > 0):
        # omega0_min = 0 would let omega0 = 0 through and divide by zero.
        raise ValueError(f"omega0_min must be a finite number > 0, got {omega0_min!r}")
    w = _f(omega0)
    # ``~(>=)`` rather than ``<`` so that NaN is rejected too.
    if np.any(~(np.abs(w) >= omega0_min)):
        raise ValueError(
            "every law of §4 divides by ω0: the virtual leader must keep turning, "
            f"|ω0| ≥ {omega0_min:g} (got min |ω0| = {np.min(np.abs(w)):g})"
        )
    return w


def wrap_angle(a):
    """Wrap angles to the half-open interval (-pi, pi] (element-wise)."""
    a = _f(a)
    out = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # np.mod can round up to exactly 2*pi for tiny negative arguments, which
    # would give -pi; the interval is open at -pi, so map it to +pi.
    out = np.where(out <= -np.pi, np.pi, out)
    return out[()] if out.ndim == 0 else out


def kanayama_errors(x, y, theta, slot_x, slot_y, theta0):
    """Kanayama (reference-minus-follower) errors, CORRECTED eqs. (16)-(17).

    ``[x_e, y_e]^T = R(theta)^T ([slot_x, slot_y] - [x, y])``,
    ``theta_e = wrap(theta0 - theta)``, with the slot ``p0 + delta_i``.

    The printed (16)-(17) use follower-minus-reference; (18) and (19) hold
    only for this sign (see module docstring).

    Returns ``(x_e, y_e, theta_e)``, broadcast to a common shape.
    """
    x, y, theta, slot_x, slot_y, theta0 = map(_f, (x, y, theta, slot_x, slot_y, theta0))
    dx = slot_x - x
    dy = slot_y - y
    c = np.cos(theta)
    s = np.sin(theta)
    x_e = c * dx + s * dy
    y_e = -s * dx + c * dy
    theta_e = wrap_angle(theta0 - theta)
    return _bcast(x_e, y_e, theta_e)


def pose_from_errors(x_e, y_e, theta_e, slot_x, slot_y, theta0):
    """Inverse of :func:`kanayama_errors`: follower pose from its errors.

    ``theta = wrap(theta0 - theta_e)``, ``p = slot - R(theta) [x_e, y_e]``.
    Useful to build initial conditions from chosen x1..x5 together with
    :func:`inverse_transform`.  Returns ``(x, y, theta)``.
    """
    x_e, y_e, theta_e, slot_x, slot_y, theta0 = map(
        _f, (x_e, y_e, theta_e, slot_x, slot_y, theta0)
    )
    theta = wrap_angle(theta0 - theta_e)
    c = np.cos(theta)
    s = np.sin(theta)
    x = slot_x - (c * x_e - s * y_e)
    y = slot_y - (s * x_e + c * y_e)
    return _bcast(x, y, theta)


def transformed_state(x_e, y_e, theta_e, omega, v, omega0, domega0, v0,
                      omega0_min: float = OMEGA0_MIN):
    """State transformation (19), CORRECTED x5: returns array ``(..., 5)``.

    ::

        x1 = theta_e
        x2 = omega0 - omega
        x3 = y_e
        x4 = -omega0 x_e
        x5 = -omega0^2 x3 + omega0 (v - v0) + (domega0/omega0) x4   # paper: .../omega0 * x2

    ``theta_e`` is used as given (pass the wrapped value of
    :func:`kanayama_errors`); no wrapping here keeps the map exactly
    invertible.  Divides by omega0 -> :func:`check_turning`.
    """
    w0 = check_turning(omega0, omega0_min)
    x_e, y_e, theta_e, omega, v, domega0, v0 = map(
        _f, (x_e, y_e, theta_e, omega, v, domega0, v0)
    )
    x1 = theta_e
    x2 = w0 - omega
    x3 = y_e
    x4 = -w0 * x_e
    # The (domega0/omega0) x4 term is what makes xdot4 = x5 + (x1, x2 coupling)
    # hold for a time-varying omega0: it absorbs the -domega0 x_e part of xdot4.
    x5 = -w0**2 * x3 + w0 * (v - v0) + (domega0 / w0) * x4
    return np.stack(np.broadcast_arrays(x1, x2, x3, x4, x5), axis=-1)


def inverse_transform(xs, omega0, domega0, v0, omega0_min: float = OMEGA0_MIN):
    """Inverse of :func:`transformed_state` given the reference.

    From ``xs = (..., 5)`` returns ``(x_e, y_e, theta_e, omega, v)``::

        theta_e = x1,  omega = omega0 - x2,  y_e = x3,  x_e = -x4/omega0,
        v = v0 + (x5 + omega0^2 x3 - (domega0/omega0) x4) / omega0.
    """
    w0 = check_turning(omega0, omega0_min)
    xs = _f(xs)
    domega0, v0 = _f(domega0), _f(v0)
    x1, x2, x3, x4, x5 = (xs[..., k] for k in range(5))
    theta_e = x1
    omega = w0 - x2
    y_e = x3
    x_e = -x4 / w0
    v = v0 + (x5 + w0**2 * x3 - (domega0 / w0) * x4) / w0
    return _bcast(x_e, y_e, theta_e, omega, v)


def x34_rates(xs, omega0, domega0, v0, omega0_min: float = OMEGA0_MIN):
    """First two lines of (19b) (as printed, confirmed by sympy).

    ::

        xdot3 = x4 - x4 x2 / omega0 + v0 sin x1
        xdot4 = x5 + omega0 x2 x3 - omega0 v0 (cos x1 - 1)

    ``domega0`` is accepted for a uniform signature but does not appear:
    with the corrected x5 the -domega0 x_e part of xdot4 is absorbed into x5.
    The x1, x2 terms are the attitude coupling that (24) drops after T1.
    Returns ``(xdot3, xdot4)``.
    """
    w0 = check_turning(omega0, omega0_min)
    xs = _f(xs)
    v0 = _f(v0)
    del domega0  # not needed in x-coordinates (see docstring)
    x1, x2, x3, x4, x5 = (xs[..., k] for k in range(5))
    dx3 = x4 - x4 * x2 / w0 + v0 * np.sin(x1)
    dx4 = x5 + w0 * x2 * x3 - w0 * v0 * (np.cos(x1) - 1.0)
    return _bcast(dx3, dx4)


def x5_drift(xs, omega0, domega0, ddomega0, v0, dv0, coupling: bool = True,
             omega0_min: float = OMEGA0_MIN):
    """Drift F of the third line of (19b), CORRECTED: ``xdot5 = F + omega0 (u2 + d2)``.

    ::

        F = -omega0 domega0 x3
            + (ddomega0/omega0 - omega0^2 - 2 domega0^2/omega0^2) x4   # paper: domega0/omega0
            + (2 domega0/omega0) x5
            - omega0 dv0                                                # leader acceleration
            + [omega0 x2 x4 - omega0^2 v0 sin x1
               + domega0 x2 x3 - domega0 v0 (cos x1 - 1)]               # coupling with x1, x2

    F contains everything in xdot5 that does not multiply (u2 + d2),
    including ``-omega0 dv0``.  ``coupling=False`` drops the bracket, which
    gives the drift of (24) (valid once x1 = x2 = 0, i.e. after T1).
    The protocol (26) cancels F/omega0 locally; see docs/derivation.md (section C)
    for why ``-omega0 dv0`` inside F is the same law as the paper's separate
    ``b_i dv0`` term.
    """
    w0 = check_turning(omega0, omega0_min)
    xs = _f(xs)
    dw0, ddw0, v0, dv0 = map(_f, (domega0, ddomega0, v0, dv0))
    x1, x2, x3, x4, x5 = (xs[..., k] for k in range(5))
    c4 = ddw0 / w0 - w0**2 - 2.0 * dw0**2 / w0**2
    F = -w0 * dw0 * x3 + c4 * x4 + (2.0 * dw0 / w0) * x5 - w0 * dv0
    if coupling:
        F = F + (w0 * x2 * x4 - w0**2 * v0 * np.sin(x1)
                 + dw0 * x2 * x3 - dw0 * v0 * (np.cos(x1) - 1.0))
    return F


def transformed_rates(xs, u1, d1, u2, d2, omega0, domega0, ddomega0, v0, dv0,
                      omega0_min: float = OMEGA0_MIN):
    """Full right-hand side of (19a) + CORRECTED (19b): array ``(..., 5)``.

    ``xdot1 = x2``, ``xdot2 = domega0 - u1 - d1`` (the input enters (19a)
    with a minus sign), xdot3, xdot4 from :func:`x34_rates`,
    ``xdot5 = x5_drift(...) + omega0 (u2 + d2)``.
    """
    w0 = check_turning(omega0, omega0_min)
    xs = _f(xs)
    u1, d1, u2, d2, dw0 = map(_f, (u1, d1, u2, d2, domega0))
    dx1 = xs[..., 1]
    dx2 = dw0 - u1 - d1
    dx3, dx4 = x34_rates(xs, w0, dw0, v0, omega0_min)
    dx5 = x5_drift(xs, w0, dw0, ddomega0, v0, dv0, True, omega0_min) + w0 * (u2 + d2)
    return np.stack(np.broadcast_arrays(dx1, dx2, dx3, dx4, dx5), axis=-1)
