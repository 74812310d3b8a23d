"""Compiled (numba ``njit(cache=True)``, serial) parts of :class:`FixedTimeWMRPolicy`.act.

Two serial passes over the (b, i) rows of the batch per control step, with NumPy in
between for the batch-wide transcendental parts (one ``np.power(X, E)`` over all the
powers, SciPy's ``erf``, ``np.exp``, and ``np.arctan2`` of the reference headings —
the reference's own functions):

* :func:`wmr_geom` — the observation checks (before any state change), attitude and
  position consensus errors, transformation (19) and its drift F, observer innovation,
  sliding variables, fresh-row resets, and the bases / exponents of the powers;
* :func:`wmr_finish` (distributed) or :func:`wmr_laws` + NumPy solve + :func:`wmr_post`
  (centralized) — observer estimate (21), surface and reaching laws (23)/(26)
  (nonlinear or linearised), closure of the compact law, input clip, observer and
  surface-integral updates, the action rows.

The arithmetic is the reference's, in the same order; sin/cos are the fdlibm polynomials
of ``ftform_env.kernels_numba`` (within 1 ulp of libm).  ``tests/baselines/test_policy_speed_paths.py``
checks both paths agree to 1e-12 over closed-loop rollouts.

Imported lazily (by the policy, on its first act with the numba backend), so
``import baselines`` does not import numba.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ftform_env.kernel_layout import slots
from ftform_env.kernels_numba import (
    sincos,  # fdlibm sin/cos, one reduction, within 1 ulp of libm
)

#: the int64 parameter vector of the act kernels (``ip``): (name, size, meaning)
INT_PARAMS = (
    ("N", 1, "followers per team"),
    ("K", 1, "neighbour slots per follower"),
    ("OWN", 1, "observation offset of the own block"),
    ("REF", 1, "observation offset of the reference block"),
    ("PIN", 1, "observation offset of the pinning weight b_i"),
    ("NB", 1, "observation offset of the first neighbour slot"),
    ("PER", 1, "observation entries per neighbour slot"),
    ("LINEAR", 1, "1: the linearised laws"),
    ("OBS", 1, "1: the disturbance observer (21) is on"),
    ("DIST", 1, "1: the jacobi closure (mode='jacobi')"),
)
#: the float64 parameter vector (``fp``), fields laid end to end
FLOAT_PARAMS = (
    ("W0MIN", 1, "omega0_min"),
    ("DT", 1, "control step dt"),
    ("OBS", 14, "observer: 2 channels x (l1, l2, l3, eps, gamma1, gamma2, gamma3)"),
    ("SA_K", 2, "attitude surface k"),
    ("SA_P", 2, "attitude surface p"),
    ("SA_Q", 2, "attitude surface q"),
    ("SP_K", 3, "position surface k"),
    ("SP_P", 3, "position surface p"),
    ("SP_Q", 3, "position surface q"),
    ("RA", 7, "attitude reaching law a1, a2, a3, b1, b2, b3, rho"),
    ("RP", 7, "position reaching law a1, a2, a3, b1, b2, b3, rho"),
    ("SCALE", 2, "input scale"),
)
_I, I_SIZE = slots("I_", INT_PARAMS)
_F, F_SIZE = slots("F_", FLOAT_PARAMS)
# module constants I_N … and F_W0MIN …: numba reads them as compile-time literals
globals().update(_I)
globals().update(_F)

_PI = np.pi
_TWO_PI = 2 * np.pi


@njit(cache=True, inline="always")
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 / -0.0 (np.sign gives 0.0 for both; only multiplied, so |.| matters)


@njit(cache=True, inline="always")
def _wrap(d):
    # numba's float % has Python / NumPy semantics (fmod, then the divisor's sign)
    x = d + _PI
    if 0.0 <= x < _TWO_PI:  # fmod(x, 2π) = x exactly here (the common case)
        return x - _PI
    return x % _TWO_PI - _PI


@njit(cache=True)
def wmr_check(obs, ip, fp):
    """0: fine; 1: a non-finite observation; 2: |ω0| below omega0_min (or NaN)."""
    B, N, O = obs.shape
    for b in range(B):
        for i in range(N):
            for k in range(O):
                if not math.isfinite(obs[b, i, k]):
                    return 1
    w0min = fp[F_W0MIN]
    o = ip[I_REF] + 2
    for b in range(B):
        for i in range(N):
            if not (abs(obs[b, i, o]) >= w0min):
                return 2
    return 0


@njit(cache=True)
def wmr_geom(obs, fresh, prm, state, X, E, T, geo, TH0, have_th0):
    """Check the observation (return wmr_check's code, changing nothing, when bad); then
    the consensus errors, transformation, drift, innovation and sliding variables (fresh
    rows' state reset), and the bases X, exponents E of every power of the laws, with
    T = (z/eps per channel, -|s1|, -|s2|) for erf and exp.

    ``prm`` = (ip, fp); ``state`` = (sigma, I1, I2), the policy state; X, E, T written;
    ``geo`` = (Z, Fw, e12, e345, s, xs), written; ``TH0`` the reference headings θ0
    (B, N) where ``have_th0``, else unused."""
    ip, fp = prm
    sigma, I1, I2 = state
    Z, Fw, e12, e345, s, xs = geo
    code = wmr_check(obs, ip, fp)
    if code:
        return code
    B, N = obs.shape[0], obs.shape[1]
    K, o_own, o_ref, o_pin, o_nb, per = ip[I_K], ip[I_OWN], ip[I_REF], ip[I_PIN], ip[I_NB], ip[I_PER]
    linear, use_obs = ip[I_LINEAR] != 0, ip[I_OBS] != 0
    xsn = np.empty(5)
    for b in range(B):
        fr = fresh[b]
        for i in range(N):
            ob = obs[b, i]
            px, py, th, om, v = ob[o_own], ob[o_own + 1], ob[o_own + 2], ob[o_own + 3], ob[o_own + 4]
            if have_th0:  # θ0 = arctan2 of the reference heading, by NumPy over the batch
                th0 = TH0[b, i]
            else:
                th0 = math.atan2(ob[o_ref + 1], ob[o_ref])
            w0, dw0, ddw0, v0, dv0 = ob[o_ref + 2], ob[o_ref + 3], ob[o_ref + 4], ob[o_ref + 5], ob[o_ref + 6]
            bi = ob[o_pin]
            # own transformed state (19)
            sn, c = sincos(th0 + th)
            xe = -(c * px + sn * py)
            ye = sn * px - c * py
            x1 = -th
            x2 = w0 - om
            x3 = ye
            x4 = -w0 * xe
            x5 = -(w0 * w0) * x3 + w0 * (v - v0) + (dw0 / w0) * x4
            xs[b, i, 0] = x1
            xs[b, i, 1] = x2
            xs[b, i, 2] = x3
            xs[b, i, 3] = x4
            xs[b, i, 4] = x5
            tw1 = om - w0
            # consensus sums over the neighbour slots (sequential, as numpy's axis sums)
            ea = 0.0
            eb = 0.0
            p3 = 0.0
            p4 = 0.0
            p5 = 0.0
            for k in range(K):
                base = o_nb + k * per
                aw = ob[base + per - 2]
                nth = ob[base + 2]
                d_th = _wrap(th - nth)
                d_om = tw1 - (ob[base + 3] - w0)
                if k == 0:
                    ea = aw * d_th
                    eb = aw * d_om
                else:
                    ea = ea + aw * d_th
                    eb = eb + aw * d_om
                if aw > 0.0:
                    npx, npy, nv = ob[base], ob[base + 1], ob[base + 4]
                    ns, nc = sincos(th0 + nth)
                    nxe = -(nc * npx + ns * npy)
                    nye = ns * npx - nc * npy
                    xsn[2] = nye
                    xsn[3] = -w0 * nxe
                    xsn[4] = -(w0 * w0) * nye + w0 * (nv - v0) + (dw0 / w0) * xsn[3]
                else:
                    xsn[2] = 0.0
                    xsn[3] = 0.0
                    xsn[4] = 0.0
                q3 = aw * (x3 - xsn[2])
                q4 = aw * (x4 - xsn[3])
                q5 = aw * (x5 - xsn[4])
                if k == 0:
                    p3, p4, p5 = q3, q4, q5
                else:
                    p3 = p3 + q3
                    p4 = p4 + q4
                    p5 = p5 + q5
            e1 = ea + bi * th
            e2 = eb + bi * tw1
            e3 = p3 + bi * x3
            e4 = p4 + bi * x4
            e5 = p5 + bi * x5
            e12[b, i, 0] = e1
            e12[b, i, 1] = e2
            e345[b, i, 0] = e3
            e345[b, i, 1] = e4
            e345[b, i, 2] = e5
            # drift F of (19b), corrected, with the coupling terms
            c4 = ddw0 / w0 - w0 * w0 - 2.0 * (dw0 * dw0) / (w0 * w0)
            F = -w0 * dw0 * x3 + c4 * x4 + (2.0 * dw0 / w0) * x5 - w0 * dv0
            s1x, c1x = sincos(x1)
            F = F + (w0 * x2 * x4 - (w0 * w0) * v0 * s1x + dw0 * x2 * x3 - dw0 * v0 * (c1x - 1.0))
            Fw[b, i] = F / w0
            # observer innovation z = y - sigma; the powers of (21), (23), (26) are taken
            # afterwards by NumPy over the whole batch (X ** E), as the reference does
            for ch in range(2):
                q = F_OBS + 7 * ch
                if use_obs:
                    y = ob[o_own + 3 + ch]
                    if fr:
                        sigma[b, i, ch] = y
                    z = y - sigma[b, i, ch]
                    az = abs(z)
                    X[b, i, 2 * ch] = az
                    E[b, i, 2 * ch] = fp[q + 4] + fp[q + 5] if az >= 1.0 else fp[q + 4] - fp[q + 5]
                    X[b, i, 2 * ch + 1] = az
                    E[b, i, 2 * ch + 1] = fp[q + 6]
                    Z[b, i, ch] = z
                    T[b, i, ch] = z / fp[q + 3]
                else:
                    X[b, i, 2 * ch] = 0.0
                    E[b, i, 2 * ch] = 1.0
                    X[b, i, 2 * ch + 1] = 0.0
                    E[b, i, 2 * ch + 1] = 1.0
                    Z[b, i, ch] = 0.0
                    T[b, i, ch] = 0.0
            if fr:
                I1[b, i] = 0.0
                I2[b, i] = 0.0
            s1 = e2 + I1[b, i]
            s2 = e5 + I2[b, i]
            s[b, i, 0] = s1
            s[b, i, 1] = s2
            if linear:
                for c_ in range(4, 18):
                    X[b, i, c_] = 0.0
                    E[b, i, c_] = 1.0
                T[b, i, 2] = 0.0
                T[b, i, 3] = 0.0
            else:
                X[b, i, 4] = abs(e1)
                X[b, i, 5] = abs(e1)
                X[b, i, 6] = abs(e2)
                X[b, i, 7] = abs(e2)
                E[b, i, 4] = fp[F_SA_P]
                E[b, i, 5] = fp[F_SA_Q]
                E[b, i, 6] = fp[F_SA_P + 1]
                E[b, i, 7] = fp[F_SA_Q + 1]
                X[b, i, 8] = abs(e3)
                X[b, i, 9] = abs(e3)
                X[b, i, 10] = abs(e4)
                X[b, i, 11] = abs(e4)
                X[b, i, 12] = abs(e5)
                X[b, i, 13] = abs(e5)
                for j in range(3):
                    E[b, i, 8 + 2 * j] = fp[F_SP_P + j]
                    E[b, i, 9 + 2 * j] = fp[F_SP_Q + j]
                for j in range(2):
                    o = F_RA if j == 0 else F_RP
                    sv = abs(s1) if j == 0 else abs(s2)
                    X[b, i, 14 + 2 * j] = sv
                    X[b, i, 15 + 2 * j] = sv
                    E[b, i, 14 + 2 * j] = fp[o + 3] + fp[o + 4] if sv >= 1.0 else fp[o + 3] - fp[o + 4]
                    E[b, i, 15 + 2 * j] = fp[o + 5]
                    T[b, i, 2 + j] = -sv
    return 0


@njit(cache=True)
def wmr_laws(obs, prm, PW, ERF, EX, geo, la):
    """From the powers PW = X ** E, ERF = erf(z/eps), EX = exp(-|s|) and ``geo`` (as
    wmr_geom wrote it): the observer estimate (21), the surface integrands and r = (r1, r2)
    of the compact law, into the first three of ``la`` = (r, dhat, g, w, out, u, ua, a)."""
    ip, fp = prm
    Z, e12, e345, s = geo[0], geo[2], geo[3], geo[4]
    r, dhat, g = la[0], la[1], la[2]
    B, N = obs.shape[0], obs.shape[1]
    o_ref, o_pin = ip[I_REF], ip[I_PIN]
    linear, use_obs = ip[I_LINEAR] != 0, ip[I_OBS] != 0
    for b in range(B):
        for i in range(N):
            ob = obs[b, i]
            w0, dw0, bi = ob[o_ref + 2], ob[o_ref + 3], ob[o_pin]
            for ch in range(2):
                if use_obs:
                    q = F_OBS + 7 * ch
                    sz = _sign(Z[b, i, ch])
                    dhat[b, i, ch] = fp[q] * ERF[b, i, ch] + fp[q + 1] * (PW[b, i, 2 * ch] * sz) + fp[q + 2] * (PW[b, i, 2 * ch + 1] * sz)
                else:
                    dhat[b, i, ch] = 0.0
            e1, e2 = e12[b, i, 0], e12[b, i, 1]
            e3, e4, e5 = e345[b, i, 0], e345[b, i, 1], e345[b, i, 2]
            s1, s2 = s[b, i, 0], s[b, i, 1]
            if linear:
                ga = (2.0 * fp[F_SA_K]) * e1 + (2.0 * fp[F_SA_K + 1]) * e2
                gp = (2.0 * fp[F_SP_K]) * e3 + (2.0 * fp[F_SP_K + 1]) * e4 + (2.0 * fp[F_SP_K + 2]) * e5
                ra = (fp[F_RA] + fp[F_RA + 1] + fp[F_RA + 2]) * s1
                rp = (fp[F_RP] + fp[F_RP + 1] + fp[F_RP + 2]) * s2
            else:
                sg = _sign(e1)
                ga = fp[F_SA_K] * (PW[b, i, 4] * sg + PW[b, i, 5] * sg)
                sg = _sign(e2)
                ga = ga + fp[F_SA_K + 1] * (PW[b, i, 6] * sg + PW[b, i, 7] * sg)
                sg = _sign(e3)
                gp = fp[F_SP_K] * (PW[b, i, 8] * sg + PW[b, i, 9] * sg)
                sg = _sign(e4)
                gp = gp + fp[F_SP_K + 1] * (PW[b, i, 10] * sg + PW[b, i, 11] * sg)
                sg = _sign(e5)
                gp = gp + fp[F_SP_K + 2] * (PW[b, i, 12] * sg + PW[b, i, 13] * sg)
                sg = _sign(s1)
                o = F_RA
                ra = (fp[o] + fp[o + 1] * EX[b, i, 0]) * (PW[b, i, 14] * sg) + fp[o + 2] * (PW[b, i, 15] * sg) + fp[o + 6] * sg
                sg = _sign(s2)
                o = F_RP
                rp = (fp[o] + fp[o + 1] * EX[b, i, 1]) * (PW[b, i, 16] * sg) + fp[o + 2] * (PW[b, i, 17] * sg) + fp[o + 6] * sg
            g[b, i, 0] = ga
            g[b, i, 1] = gp
            r[b, i, 0] = bi * dw0 - ga - ra
            r[b, i, 1] = -(gp + rp) / w0


@njit(cache=True)
def wmr_close(obs, ip, r, w):
    """Distributed closure: w_i = (r_i + Σ_j a_ij msg_j) / D_i, 0 where D_i = 0."""
    B, N = obs.shape[0], obs.shape[1]
    K, o_pin, o_nb, per = ip[I_K], ip[I_PIN], ip[I_NB], ip[I_PER]
    for b in range(B):
        for i in range(N):
            ob = obs[b, i]
            D = 0.0
            for k in range(K):
                if k == 0:
                    D = ob[o_nb + per - 2]
                else:
                    D = D + ob[o_nb + k * per + per - 2]
            D = D + ob[o_pin]
            for ch in range(2):
                m = 0.0
                for k in range(K):
                    base = o_nb + k * per
                    t = ob[base + per - 2] * ob[base + 5 + ch]
                    m = t if k == 0 else m + t
                if D > 0.0:
                    w[b, i, ch] = (r[b, i, ch] + m) / D
                else:
                    w[b, i, ch] = 0.0


@njit(cache=True)
def wmr_post(prm, geo, state, la):
    """Inputs, clip, observer and surface-integral updates (``state``), the action rows:
    of ``la`` = (r, dhat, g, w, out, u, ua, a) dhat, g and w (the closed law) read, out,
    u, ua, a written."""
    ip, fp = prm
    Fw = geo[1]
    sigma, I1, I2 = state
    r, dhat, g, w, out, u, ua, a = la
    B, N = w.shape[0], w.shape[1]
    use_obs = ip[I_OBS] != 0
    dt = fp[F_DT]
    A = out.shape[2]
    for b in range(B):
        for i in range(N):
            for ch in range(2):
                off = Fw[b, i] if ch == 1 else 0.0
                uu = w[b, i, ch] - dhat[b, i, ch] - off
                sc = fp[F_SCALE + ch]
                x = uu / sc
                if x < -1.0:
                    x = -1.0
                elif x > 1.0:
                    x = 1.0
                up = x * sc
                u[b, i, ch] = uu
                a[b, i, ch] = x
                ua[b, i, ch] = up
                if use_obs:
                    sigma[b, i, ch] = sigma[b, i, ch] + dt * (up + dhat[b, i, ch])
                out[b, i, ch] = x
            I1[b, i] = I1[b, i] + dt * g[b, i, 0]
            I2[b, i] = I2[b, i] + dt * g[b, i, 1]
            if A > 2:
                out[b, i, 2] = w[b, i, 0]
                out[b, i, 3] = w[b, i, 1]
                for k in range(4, A):
                    out[b, i, k] = 0.0


@njit(cache=True)
def wmr_finish(obs, fresh, prm, PW, ERF, EX, geo, state, la):
    """Distributed mode after the powers: laws, closure, inputs and state updates (the
    arguments as in wmr_geom, wmr_laws and wmr_post); returns max |w| (for the
    message-bound check)."""
    wmr_laws(obs, prm, PW, ERF, EX, geo, la)
    w = la[3]
    wmr_close(obs, prm[0], la[0], w)
    wmr_post(prm, geo, state, la)
    mx = 0.0
    B, N = w.shape[0], w.shape[1]
    for b in range(B):
        fresh[b] = False
        for i in range(N):
            for ch in range(2):
                t = abs(w[b, i, ch])
                mx = max(mx, t)
    return mx
