"""Compiled batch kernels (numba, ``cache=True``) of the WMR and HMAS steps.

One call advances every team of a batch by one control period: actuation (clip, lag,
gain error, saturation), the RK4 substeps of followers and leader with the disturbance
and the reference evaluated at every stage time, the wheel-speed projection, the
divergence check, messages, time and graph schedule, reward, infos and — when links
and sensing are ideal — the observation.  Loops over teams and agents run inside the
kernel; the Python side (``TeamBatch._step_compiled``) only allocates the outputs.
``wmr_step`` / ``hmas_step`` take a range of whole chunks and release the GIL, so that
threads can share a step (:mod:`ftform_env.threads`).  Their arguments are grouped:
``(lo, hi, check, a, state, team, params, work, out)``.

Every formula follows the NumPy reference (:mod:`ftform_env.dynamics`,
:mod:`ftform_env.wmr`, :mod:`ftform_env.hmas`) operation by operation, so the results
agree to rounding.  Two things differ at the last bit:

* sin/cos come from :func:`sincos` (the fdlibm kernels after a Cody–Waite reduction,
  within 1 ulp of the C library, branch-free so the loops stay fast) instead of libm;
* the multi-sine disturbance is evaluated once per step with sin/cos and carried to the
  other RK4 stage times by rotations (angle addition), instead of one sin per stage.

Both change results by a few units in the last place (≈1e-16), far below the 1e-12 the
tests demand.  Sums that NumPy computes pairwise (means over agents, norms) use the same
pairwise order here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel_layout import (
    DIST_CONST, DIST_GENERIC, DIST_NONE, DIST_SMOOTH, FP_BETA, FP_DSCALE, FP_DT, FP_H, FP_H6, FP_HALF, FP_HH,
    FP_KNOT, FP_MB, FP_R2, FP_TWOHALF, FP_VMAX, FP_W0, FP_W1, FP_W2, IP_C, IP_DIM, IP_DIST, IP_DK, IP_DSCALE,
    IP_GAIN, IP_I, IP_K, IP_LAG, IP_LP, IP_M, IP_MAXC, IP_N, IP_OBS, IP_PINNED, IP_OFF_OFFS, IP_OFF_PIN, IP_OFF_REF, IP_OFF_SAT,
    IP_CHUNK, IP_OFF_SCALE, IP_OFF_SRC, IP_ORDER, IP_OWN, IP_REF, IP_S, IP_SAT, IP_SW, IP_TEAM, IP_WHEEL, MS_AMP, MS_C,
    MS_FIELDS, MS_FREQ, MS_PHASE, MS_RC, MS_RS, MS_S, REF_CONST, REF_SINUSOID, REF_STATIC, REF_VARYING,
)

_TWO_PI = 2 * np.pi
_PI = np.pi
_RND = 6755399441055744.0  # 1.5·2^52: x + _RND − _RND rounds x to the nearest integer


# ------------------------------------------------------------------ elementary
@njit(cache=True, inline="always")
def _sincos_reduced(x):
    """sin and cos for |x| < 1e5: Cody–Waite reduction by π/2 (two 33-bit parts and a
    tail, exact for these |x|) and the fdlibm __kernel_sin/__kernel_cos polynomials."""
    fn = x * 6.36619772367581382433e-01 + _RND
    fn = fn - _RND
    n = np.int64(fn)
    r = x - fn * 1.57079632673412561417e+00
    w = fn * 6.07710050630396597660e-11
    t = r
    r = t - w
    w = fn * 2.02226624879595063154e-21 - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    rs = 8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
        -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))
    ks = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * -1.66666666666666324348e-01)
    w2 = z * z
    rc = z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * 2.48015872894767294178e-05)) + w2 * w2 * (
        -2.75573143513906633035e-07 + z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11))
    hz = 0.5 * z
    w3 = 1.0 - hz
    kc = w3 + (((1.0 - w3) - hz) + (z * rc - y0 * y1))
    swap = (n & 1) != 0
    s = kc if swap else ks
    c = ks if swap else kc
    if (n & 2) != 0:
        s = -s
    if ((n + 1) & 2) != 0:
        c = -c
    return s, c


@njit(cache=True)
def _sincos_libm(x):
    return math.sin(x), math.cos(x)


@njit(cache=True, inline="always")
def sincos(x):
    """(sin x, cos x) within 1 ulp of the C library."""
    if abs(x) < 1.0e5:
        return _sincos_reduced(x)
    return _sincos_libm(x)


@njit(cache=True, inline="always")
def _wrap(a):
    """Angle to [−π, π), as ``(a + π) % 2π − π`` with Python/NumPy float modulo."""
    return (a + _PI) % _TWO_PI - _PI


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    """np.clip for one value (NaN passes through)."""
    if v > hi:
        return hi
    if v < lo:
        return lo
    return v


@njit(cache=True)
def _pairwise_block(a, lo, n):
    """NumPy's ``pairwise_sum_DOUBLE`` of a[lo : lo + n] for n ≤ 128 (no recursion)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a, lo, n):
    """NumPy's pairwise summation of a[lo : lo + n]: halves (rounded down to a multiple
    of 8) summed recursively down to blocks of ≤ 128.  The recursion runs on an explicit
    stack: numba's cache cannot reload self-recursive functions."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    seg_lo = np.empty(64, dtype=np.int64)
    seg_n = np.empty(64, dtype=np.int64)
    stage = np.empty(64, dtype=np.int64)
    left = np.empty(64)
    seg_lo[0] = lo
    seg_n[0] = n
    stage[0] = 0
    sp = 1
    ret = 0.0
    while sp > 0:
        k = sp - 1
        nk = seg_n[k]
        if nk <= 128:
            ret = _pairwise_block(a, seg_lo[k], nk)
            sp -= 1
            continue
        n2 = nk // 2
        n2 -= n2 % 8
        if stage[k] == 0:
            stage[k] = 1
            seg_lo[sp] = seg_lo[k]
            seg_n[sp] = n2
            stage[sp] = 0
            sp += 1
        elif stage[k] == 1:
            left[k] = ret
            stage[k] = 2
            seg_lo[sp] = seg_lo[k] + n2
            seg_n[sp] = nk - n2
            stage[sp] = 0
            sp += 1
        else:
            ret = left[k] + ret
            sp -= 1
    return ret


@njit(cache=True)
def check_finite(a):
    """True when every element of the flat view ``a`` is finite."""
    for v in a:
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def lanes_sincos(arg, s_out, c_out, n):
    """s_out[:n], c_out[:n] = sin, cos of arg[:n]; branch-free (vectorised) unless some
    |arg| ≥ 1e5, whose lanes then take the library functions."""
    nbig = 0
    for j in range(n):
        if abs(arg[j]) >= 1.0e5:
            nbig += 1
    if nbig == 0:
        for j in range(n):
            s, c = _sincos_reduced(arg[j])
            s_out[j] = s
            c_out[j] = c
    else:
        for j in range(n):
            s, c = sincos(arg[j])
            s_out[j] = s
            c_out[j] = c


# ------------------------------------------------------------------ work space
# The kernels process the batch in chunks of whole teams (about ``ip[IP_CHUNK]`` agents,
# the caller's choice): every agent of a chunk is one lane of structure-of-arrays
# scratch rows, so the RK4 stages, sin/cos and rotations run as loops over lanes.  The
# scratch lives in one float64 work vector the caller allocates once (``work_size``);
# concurrent calls on disjoint chunks each need their own.
@njit(cache=True)
def chunk_teams(N, lanes):
    return max(1, lanes // N)


#: below this many lanes a chunk takes the per-lane scalar RK4 and multi-sine (the
#: loops over lanes would be mostly set-up); the operations, hence the bits, are the same.
SMALL_LANES = 16
#: scalar rows per lane besides the state blocks (S0 C0 ARG SN CS NEG TH EFF)
_LANE_ROWS = 8


@njit(cache=True)
def _layout(ip, B):
    """(lanes Lc, teams nbc, lane rows, D rows, team rows, team-vector length) of the work
    vector of a batch of B teams."""
    N = ip[IP_N]
    nbc = min(B, chunk_teams(N, ip[IP_CHUNK]))
    Lc = nbc * N
    nT = 2 * ip[IP_S] + 1
    P = 5 if ip[IP_ORDER] == 0 else ip[IP_ORDER] * ip[IP_DIM]
    PL = 3 if ip[IP_ORDER] == 0 else (ip[IP_ORDER] + 1) * ip[IP_DIM]
    lane_rows = 4 * P + ip[IP_I] + _LANE_ROWS
    d_rows = ip[IP_C] * (nT + 1)
    team_rows = 3 * nT + 5 + 4 * PL + 2
    team_vec = max(2 * (nT + 1), PL) * nbc
    return Lc, nbc, lane_rows, d_rows, team_rows, team_vec


@njit(cache=True)
def work_size(ip, B):
    """Length of the work vector for a batch of B teams."""
    Lc, nbc, lane_rows, d_rows, team_rows, team_vec = _layout(ip, B)
    return (lane_rows + d_rows) * Lc + team_rows * nbc + 3 * team_vec


@njit(cache=True)
def _work_blocks(work, ip, B):
    """The step's scratch as views of ``work``: (teams per chunk nbc, lane rows W
    (lane_rows, Lc), D (C, nT + 1, Lc), team rows WT (team_rows, nbc), three team vectors
    ARGT, SAT, CAT); row blocks are views of these (no per-array reshapes)."""
    Lc, nbc, lane_rows, d_rows, team_rows, team_vec = _layout(ip, B)
    if work.size < work_size(ip, B):
        raise ValueError("work vector too small")
    C = ip[IP_C]
    nT = 2 * ip[IP_S] + 1
    W = work[:lane_rows * Lc].reshape((lane_rows, Lc))
    off = lane_rows * Lc
    D = work[off:off + d_rows * Lc].reshape((C, nT + 1, Lc))
    off += d_rows * Lc
    WT = work[off:off + team_rows * nbc].reshape((team_rows, nbc))
    off += team_rows * nbc
    ARGT = work[off:off + team_vec]
    SAT = work[off + team_vec:off + 2 * team_vec]
    CAT = work[off + 2 * team_vec:off + 3 * team_vec]
    return nbc, W, D, WT, ARGT, SAT, CAT


# ------------------------------------------------------------------ stage inputs
@njit(cache=True)
def _chunk_times(b0, nb, t, S, fp, T, TN):
    """T[j, tb]: the RK4 stage times as ``dynamics.rk4`` forms them (T[2s] = t_s,
    T[2s+1] = t_s + h/2, t_{s+1} = t_s + h); TN[tb] = t + dt."""
    h = fp[FP_H]
    hh = fp[FP_HH]
    dt = fp[FP_DT]
    for tb in range(nb):
        tt = t[b0 + tb]
        TN[tb] = tt + dt
        T[0, tb] = tt
        for s in range(S):
            T[2 * s + 1, tb] = tt + hh
            tt = tt + h
            T[2 * s + 2, tb] = tt


@njit(cache=True)
def _chunk_disturbance(b0, nb, T, TN, D, dpar, fp, ip, scratch):
    """D[c, j, lane] = d_c(T[j]) for j < nT and D[c, nT, lane] = d_c(t + dt) (the info),
    times ``disturbance_scale``; lane = tb·N + i; ``scratch`` = (S0, C0, ARG) lane rows."""
    S0, C0, ARG = scratch
    N = ip[IP_N]
    C = ip[IP_C]
    nT = 2 * ip[IP_S] + 1
    code = ip[IP_DIST]
    L = nb * N
    if code == DIST_NONE:
        for c in range(C):
            for j in range(nT + 1):
                for ln in range(L):
                    D[c, j, ln] = 0.0
        return
    if code == DIST_GENERIC:  # precomputed by the caller, scale included
        for tb in range(nb):
            row = dpar[b0 + tb]
            for i in range(N):
                ln = tb * N + i
                for j in range(nT + 1):
                    for c in range(C):
                        D[c, j, ln] = row[(j * N + i) * C + c]
        return
    if code == DIST_CONST:
        for tb in range(nb):
            row = dpar[b0 + tb]
            for i in range(N):
                ln = tb * N + i
                for c in range(C):
                    v = row[i * C + c]
                    for j in range(nT + 1):
                        D[c, j, ln] = v
    elif code == DIST_SMOOTH:
        nk = ip[IP_DK]
        knot = fp[FP_KNOT]
        for tb in range(nb):
            row = dpar[b0 + tb]
            for j in range(nT + 1):
                tj = T[j, tb] if j < nT else TN[tb]
                xk = tj / knot
                i0 = np.int64(math.floor(xk))
                s = xk - np.float64(i0)
                i0 = i0 % (nk - 1)
                w = s * s * (3.0 - 2.0 * s)
                for i in range(N):
                    ln = tb * N + i
                    for c in range(C):
                        base = (i * C + c) * nk
                        lo = row[base + i0]
                        hi = row[base + i0 + 1]
                        D[c, j, ln] = lo + w * (hi - lo)
    else:  # DIST_MULTISINE
        # dpar rows (field, c, k) × columns b·N + i (lanes contiguous); last row: the time
        # of the cached sin/cos.  sin/cos of each term at T[0] (the last step computed them
        # at its info time, equal to T[0]: reused when every team of the chunk is still at
        # that time — recomputing would give the same bits), carried to the later stage
        # times by rotations through ω·h/2, and computed afresh at t + dt for the info
        # (and the next step).
        K = ip[IP_DK]
        CK = C * K
        trow = MS_FIELDS * CK
        lo = b0 * N
        valid = True
        for tb in range(nb):
            if dpar[trow, b0 + tb] != T[0, tb]:
                valid = False
        if L < SMALL_LANES:
            for tb in range(nb):
                t0 = T[0, tb]
                tn = TN[tb]
                for i in range(N):
                    ln = tb * N + i
                    col = lo + ln
                    for c in range(C):
                        for j in range(nT + 1):
                            D[c, j, ln] = 0.0
                        for k in range(K):
                            q = c * K + k
                            am = dpar[MS_AMP * CK + q, col]
                            frq = dpar[MS_FREQ * CK + q, col]
                            phs = dpar[MS_PHASE * CK + q, col]
                            r_c = dpar[MS_RC * CK + q, col]
                            r_s = dpar[MS_RS * CK + q, col]
                            if valid:
                                sv = dpar[MS_S * CK + q, col]
                                cv = dpar[MS_C * CK + q, col]
                            else:
                                sv, cv = sincos(frq * t0 + phs)
                            D[c, 0, ln] += am * sv
                            for j in range(1, nT):
                                s1 = sv * r_c + cv * r_s
                                cv = cv * r_c - sv * r_s
                                sv = s1
                                D[c, j, ln] += am * s1
                            sv, cv = sincos(frq * tn + phs)
                            D[c, nT, ln] += am * sv
                            dpar[MS_S * CK + q, col] = sv
                            dpar[MS_C * CK + q, col] = cv
        for c in range(C if L >= SMALL_LANES else 0):
            for k in range(K):
                q = c * K + k
                amp = dpar[MS_AMP * CK + q]
                fr = dpar[MS_FREQ * CK + q]
                ph = dpar[MS_PHASE * CK + q]
                rc = dpar[MS_RC * CK + q]
                rs = dpar[MS_RS * CK + q]
                cs = dpar[MS_S * CK + q]
                cc = dpar[MS_C * CK + q]
                if not valid:
                    for tb in range(nb):
                        t0 = T[0, tb]
                        for i in range(N):
                            ln = tb * N + i
                            ARG[ln] = fr[lo + ln] * t0 + ph[lo + ln]
                    lanes_sincos(ARG, S0, C0, L)
                    for ln in range(L):
                        cs[lo + ln] = S0[ln]
                        cc[lo + ln] = C0[ln]
                # the stage times: D = 0 + Σ_k amp·sin, summed in k order as the einsum
                if k == 0:
                    for ln in range(L):
                        sv = cs[lo + ln]
                        cv = cc[lo + ln]
                        am = amp[lo + ln]
                        r_c = rc[lo + ln]
                        r_s = rs[lo + ln]
                        D[c, 0, ln] = 0.0 + am * sv
                        for j in range(1, nT):
                            s1 = sv * r_c + cv * r_s
                            cv = cv * r_c - sv * r_s
                            sv = s1
                            D[c, j, ln] = 0.0 + am * s1
                else:
                    for ln in range(L):
                        sv = cs[lo + ln]
                        cv = cc[lo + ln]
                        am = amp[lo + ln]
                        r_c = rc[lo + ln]
                        r_s = rs[lo + ln]
                        D[c, 0, ln] += am * sv
                        for j in range(1, nT):
                            s1 = sv * r_c + cv * r_s
                            cv = cv * r_c - sv * r_s
                            sv = s1
                            D[c, j, ln] += am * s1
                # t + dt, afresh: the info, and the cache for the next step
                for tb in range(nb):
                    tn = TN[tb]
                    for i in range(N):
                        ln = tb * N + i
                        ARG[ln] = fr[lo + ln] * tn + ph[lo + ln]
                lanes_sincos(ARG, S0, C0, L)
                if k == 0:
                    for ln in range(L):
                        D[c, nT, ln] = 0.0 + amp[lo + ln] * S0[ln]
                else:
                    for ln in range(L):
                        D[c, nT, ln] += amp[lo + ln] * S0[ln]
                for ln in range(L):
                    cs[lo + ln] = S0[ln]
                    cc[lo + ln] = C0[ln]
        for tb in range(nb):
            dpar[trow, b0 + tb] = TN[tb]
    if ip[IP_DSCALE] != 0:
        sc = fp[FP_DSCALE]
        for c in range(C):
            for j in range(nT + 1):
                for ln in range(L):
                    D[c, j, ln] = D[c, j, ln] * sc


@njit(cache=True)
def _chunk_wmr_rates(b0, nb, T, TN, rates, rpar, fp, ip, scratch):
    """``rates`` = (W0, V0, R): W0[j, tb], V0[j, tb] = ω0, v0 at the stage times; R[r, tb]
    the five rates at t + dt; ``scratch`` = (ARG, SA, CA) team vectors."""
    W0, V0, R = rates
    ARG, SA, CA = scratch
    nT = 2 * ip[IP_S] + 1
    code = ip[IP_REF]
    o = ip[IP_OFF_REF]
    if code == REF_CONST:
        om = 0.0 + fp[o]
        sp = 0.0 + fp[o + 1]
        for tb in range(nb):
            for j in range(nT):
                W0[j, tb] = om
                V0[j, tb] = sp
            R[0, tb] = om
            R[1, tb] = 0.0
            R[2, tb] = 0.0
            R[3, tb] = sp
            R[4, tb] = 0.0
    elif code == REF_VARYING:
        om, wa, wf, sm, va, vf, ph = fp[o], fp[o + 1], fp[o + 2], fp[o + 3], fp[o + 4], fp[o + 5], fp[o + 6]
        n = (nT + 1) * nb
        for j in range(nT + 1):
            for tb in range(nb):
                tj = T[j, tb] if j < nT else TN[tb]
                ARG[j * nb + tb] = wf * tj
                ARG[n + j * nb + tb] = vf * tj + ph
        lanes_sincos(ARG, SA, CA, 2 * n)
        for j in range(nT):
            for tb in range(nb):
                W0[j, tb] = om + wa * SA[j * nb + tb]
                V0[j, tb] = sm + va * SA[n + j * nb + tb]
        for tb in range(nb):
            q = nT * nb + tb
            R[0, tb] = om + wa * SA[q]
            R[1, tb] = fp[o + 7] * CA[q]
            R[2, tb] = fp[o + 8] * SA[q]
            R[3, tb] = sm + va * SA[n + q]
            R[4, tb] = fp[o + 9] * CA[n + q]
    else:  # REF_GENERIC: rpar[b] = the 5 rates at each stage time, then at t + dt
        for tb in range(nb):
            row = rpar[b0 + tb]
            for j in range(nT):
                W0[j, tb] = row[5 * j]
                V0[j, tb] = row[5 * j + 3]
            for r in range(5):
                R[r, tb] = row[5 * nT + r]


@njit(cache=True)
def _chunk_actuate(a, b0, nb, fp, ip, io, i_cmd, i_app, U, EFF):
    """Normalised input → commanded → applied (lag, gain error, saturation) as
    ``TeamBatch._actuate``: U[k, lane] applied inputs, EFF[lane] = ‖clipped normalised
    input‖²; messages clipped to the bound.  ``io`` = (msg, cmd, app, lag, gains), the
    step's team-state group as the caller passed it (a tuple built inside the step
    instead slows it: docs/benchmarks.md, "Kernel parameter records").  (Written out: a
    call per agent with these many array arguments would cost more than the work.)"""
    msg, cmd, app, lag, gains = io
    N = ip[IP_N]
    I = ip[IP_I]
    M = ip[IP_M]
    mb = fp[FP_MB]
    osc = ip[IP_OFF_SCALE]
    osat = ip[IP_OFF_SAT]
    has_lag = ip[IP_LAG] != 0
    has_gain = ip[IP_GAIN] != 0
    has_sat = ip[IP_SAT] != 0
    beta = fp[FP_BETA]
    for tb in range(nb):
        b = b0 + tb
        for i in range(N):
            ln = tb * N + i
            e = 0.0
            for k in range(I):
                un = _clip(a[b, i, k], -1.0, 1.0)
                c = un * fp[osc + k]
                cmd[b, i, k] = c
                i_cmd[b, i, k] = c
                u = c
                if has_lag:
                    lv = lag[b, i, k]
                    lv = lv + beta * (c - lv)
                    lag[b, i, k] = lv
                    u = lv
                if has_gain:
                    u = u * gains[b, i, k]
                if has_sat:
                    sat = fp[osat + k]
                    u = _clip(u, -sat, sat)
                app[b, i, k] = u
                i_app[b, i, k] = u
                U[k, ln] = u
                e += un * un
            EFF[ln] = e
            for k in range(M):
                msg[b, i, k] = _clip(a[b, i, I + k], -mb, mb)


@njit(cache=True, inline="always")
def _np_sum_at(v, lo, n):
    """``np.add.reduce(v[lo:lo+n])``: identity 0, then NumPy's pairwise sum (a plain loop
    below 8 terms, without a call)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += v[lo + i]
        return 0.0 + res
    return 0.0 + _pairwise(v, lo, n)


@njit(cache=True)
def _rk4_combine(X, Y, KP, ACC, P, L, stage, coef, h6):
    """After stage k's slopes KP: accumulate ACC (k1 + 2k2 + 2k3 + k4, in that order) and
    form the next stage's argument Y = X + coef·KP, or the new X after stage 4."""
    if stage == 0:
        for r in range(P):
            for ln in range(L):
                ACC[r, ln] = KP[r, ln]
                Y[r, ln] = X[r, ln] + coef * KP[r, ln]
    elif stage < 3:
        for r in range(P):
            for ln in range(L):
                ACC[r, ln] = ACC[r, ln] + 2.0 * KP[r, ln]
                Y[r, ln] = X[r, ln] + coef * KP[r, ln]
    else:
        for r in range(P):
            for ln in range(L):
                X[r, ln] = X[r, ln] + h6 * (ACC[r, ln] + KP[r, ln])


# Per-lane scalar forms of the lane loops, for small chunks: the same operations in the
# same order (hence the same bits), with each lane's RK4 held in registers.
@njit(cache=True)
def _wmr_rk4_scalar(X, U, D, L, S, hh, h, h6):
    """``dynamics.rk4`` of wmr_rhs, one lane at a time (see _wmr_slopes/_rk4_combine);
    the stage positions are not formed: no slope reads them."""
    for ln in range(L):
        x0 = X[0, ln]
        x1 = X[1, ln]
        x2 = X[2, ln]
        x3 = X[3, ln]
        x4 = X[4, ln]
        u0 = U[0, ln]
        u1 = U[1, ln]
        for s in range(S):
            j0 = 2 * s
            sn, cs = sincos(x2)
            k0 = x4 * cs
            k1 = x4 * sn
            k2 = x3
            k3 = u0 + D[0, j0, ln]
            k4 = u1 + D[1, j0, ln]
            a0, a1, a2, a3, a4 = k0, k1, k2, k3, k4
            y2 = x2 + hh * k2
            y3 = x3 + hh * k3
            y4 = x4 + hh * k4
            for st in range(2):  # stages 2 and 3: slopes at the midpoint, then the next argument
                sn, cs = sincos(y2)
                k0 = y4 * cs
                k1 = y4 * sn
                k2 = y3
                k3 = u0 + D[0, j0 + 1, ln]
                k4 = u1 + D[1, j0 + 1, ln]
                a0 = a0 + 2.0 * k0
                a1 = a1 + 2.0 * k1
                a2 = a2 + 2.0 * k2
                a3 = a3 + 2.0 * k3
                a4 = a4 + 2.0 * k4
                c = hh if st == 0 else h
                y2 = x2 + c * k2
                y3 = x3 + c * k3
                y4 = x4 + c * k4
            sn, cs = sincos(y2)
            k0 = y4 * cs
            k1 = y4 * sn
            k2 = y3
            k3 = u0 + D[0, j0 + 2, ln]
            k4 = u1 + D[1, j0 + 2, ln]
            x0 = x0 + h6 * (a0 + k0)
            x1 = x1 + h6 * (a1 + k1)
            x2 = x2 + h6 * (a2 + k2)
            x3 = x3 + h6 * (a3 + k3)
            x4 = x4 + h6 * (a4 + k4)
        X[0, ln] = x0
        X[1, ln] = x1
        X[2, ln] = x2
        X[3, ln] = x3
        X[4, ln] = x4


@njit(cache=True)
def _leader_rk4_scalar(XL, W0, V0, nb, S, hh, h, h6):
    """``dynamics.rk4`` of leader_rhs, one team at a time (see _leader_slopes); the
    stage positions are not formed: no slope reads them."""
    for tb in range(nb):
        x0 = XL[0, tb]
        x1 = XL[1, tb]
        x2 = XL[2, tb]
        for s in range(S):
            j0 = 2 * s
            v0 = V0[j0, tb]
            sn, cs = sincos(x2)
            k0 = v0 * cs
            k1 = v0 * sn
            k2 = W0[j0, tb]
            a0, a1, a2 = k0, k1, k2
            y2 = x2 + hh * k2
            v0 = V0[j0 + 1, tb]
            for st in range(2):  # stages 2 and 3: slopes at the midpoint, then the next argument
                sn, cs = sincos(y2)
                k0 = v0 * cs
                k1 = v0 * sn
                k2 = W0[j0 + 1, tb]
                a0 = a0 + 2.0 * k0
                a1 = a1 + 2.0 * k1
                a2 = a2 + 2.0 * k2
                y2 = x2 + (hh if st == 0 else h) * k2
            v0 = V0[j0 + 2, tb]
            sn, cs = sincos(y2)
            k0 = v0 * cs
            k1 = v0 * sn
            k2 = W0[j0 + 2, tb]
            x0 = x0 + h6 * (a0 + k0)
            x1 = x1 + h6 * (a1 + k1)
            x2 = x2 + h6 * (a2 + k2)
        XL[0, tb] = x0
        XL[1, tb] = x1
        XL[2, tb] = x2


# ------------------------------------------------------------------ WMR
@njit(cache=True)
def _wmr_slopes(Ysrc, KP, U, D, jt, SN, CS, L):
    """wmr_rhs for every lane: [v cos θ, v sin θ, ω, u1 + d1, u2 + d2]."""
    lanes_sincos(Ysrc[2], SN, CS, L)
    for ln in range(L):
        v = Ysrc[4, ln]
        KP[0, ln] = v * CS[ln]
        KP[1, ln] = v * SN[ln]
        KP[2, ln] = Ysrc[3, ln]
        KP[3, ln] = U[0, ln] + D[0, jt, ln]
        KP[4, ln] = U[1, ln] + D[1, jt, ln]


@njit(cache=True)
def _leader_slopes(Ysrc, KP, W0, V0, jt, SN, CS, nb):
    """leader_rhs for every team: [v0 cos θ0, v0 sin θ0, ω0]."""
    lanes_sincos(Ysrc[2], SN, CS, nb)
    for tb in range(nb):
        v0 = V0[jt, tb]
        KP[0, tb] = v0 * CS[tb]
        KP[1, tb] = v0 * SN[tb]
        KP[2, tb] = W0[jt, tb]


@njit(cache=True, nogil=True)
def wmr_step(lo, hi, check, a, state, team, params, work, out):
    """One control step of the WMR teams lo … hi−1 (all: 0, B); with ``check``, returns 1
    and changes nothing when an action of the batch is not finite, else 0.

    ``lo`` is a multiple of the chunk size and ``hi`` one or B, so the chunks are the
    same for any split; calls on disjoint team ranges may run concurrently (the GIL is
    released), each with its own ``work`` vector and without ``check`` (the caller
    checks the whole batch first).

    Parameters
    ----------
    a : (B, N, I + M) normalised actions.
    state : (x (B, N, 5), leader (B, 3)), updated in place.
    team : the team state, updated in place: (t (B,), steps (B,), (msg, cmd, app, lag,
        gains) (B, N, ·) — the actuation's group —, gidx (B,), sw_at, sw_seq (B, ·),
        own (B, N, ·), lp (B, ·)).
    params : (fp, ip, si, sf, dpar, rpar): packed float and int parameters, graph slots
        and weights, disturbance and reference rows (:mod:`ftform_env.kernel_layout`).
    work : float64 scratch vector of ``work_size(ip, B)``.
    out : (obs, rew, term, trunc, tracking error, formation error, disturbance,
        commanded, applied, diverged, team reward), written.
    """
    if check and not check_finite(a.ravel()):
        return 1
    x, leader = state
    t, steps, io, gidx, sw_at, sw_seq, own, lp = team
    msg, cmd, app, lag, gains = io
    fp, ip, si, sf, dpar, rpar = params
    obs, rew, term, trunc, i_te, i_fe, i_d, i_cmd, i_app, i_div, i_team = out
    B = x.shape[0]
    N = ip[IP_N]
    I = ip[IP_I]
    S = ip[IP_S]
    C = ip[IP_C]
    nT = 2 * S + 1
    h = fp[FP_H]
    hh = fp[FP_HH]
    h6 = fp[FP_H6]
    oo = ip[IP_OFF_OFFS]
    nbc, W, D, WT, ARGT, SAT, CAT = _work_blocks(work, ip, B)
    X = W[0:5]
    Y = W[5:10]
    KP = W[10:15]
    ACC = W[15:20]
    U = W[20:20 + I]
    r = 20 + I
    S0, C0, ARG, SN, CS, NEG, TH, EFF = W[r], W[r + 1], W[r + 2], W[r + 3], W[r + 4], W[r + 5], W[r + 6], W[r + 7]
    T = WT[0:nT]
    W0 = WT[nT:2 * nT]
    V0 = WT[2 * nT:3 * nT]
    r = 3 * nT
    R = WT[r:r + 5]
    XL = WT[r + 5:r + 8]
    YL = WT[r + 8:r + 11]
    KL = WT[r + 11:r + 14]
    AL = WT[r + 14:r + 17]
    TN = WT[r + 17]
    BAD = WT[r + 18]
    for b0 in range(lo, hi, nbc):
        nb = min(nbc, hi - b0)
        L = nb * N
        # ---- actuation and messages
        _chunk_actuate(a, b0, nb, fp, ip, io, i_cmd, i_app, U, EFF)
        # ---- stage inputs
        _chunk_times(b0, nb, t, S, fp, T, TN)
        _chunk_disturbance(b0, nb, T, TN, D, dpar, fp, ip, (S0, C0, ARG))
        _chunk_wmr_rates(b0, nb, T, TN, (W0, V0, R), rpar, fp, ip, (ARGT, SAT, CAT))
        # ---- RK4 of followers (lanes) and leaders (teams): dynamics.rk4
        for tb in range(nb):
            b = b0 + tb
            for i in range(N):
                ln = tb * N + i
                for r in range(5):
                    X[r, ln] = x[b, i, r]
            for r in range(3):
                XL[r, tb] = leader[b, r]
        if L < SMALL_LANES:
            _wmr_rk4_scalar(X, U, D, L, S, hh, h, h6)
            _leader_rk4_scalar(XL, W0, V0, nb, S, hh, h, h6)
        for s in range(S if L >= SMALL_LANES else 0):
            j0 = 2 * s
            _wmr_slopes(X, KP, U, D, j0, SN, CS, L)
            _leader_slopes(XL, KL, W0, V0, j0, SN, CS, nb)
            _rk4_combine(X, Y, KP, ACC, 5, L, 0, hh, h6)
            _rk4_combine(XL, YL, KL, AL, 3, nb, 0, hh, h6)
            _wmr_slopes(Y, KP, U, D, j0 + 1, SN, CS, L)
            _leader_slopes(YL, KL, W0, V0, j0 + 1, SN, CS, nb)
            _rk4_combine(X, Y, KP, ACC, 5, L, 1, hh, h6)
            _rk4_combine(XL, YL, KL, AL, 3, nb, 1, hh, h6)
            _wmr_slopes(Y, KP, U, D, j0 + 1, SN, CS, L)
            _leader_slopes(YL, KL, W0, V0, j0 + 1, SN, CS, nb)
            _rk4_combine(X, Y, KP, ACC, 5, L, 2, h, h6)
            _rk4_combine(XL, YL, KL, AL, 3, nb, 2, h, h6)
            _wmr_slopes(Y, KP, U, D, j0 + 2, SN, CS, L)
            _leader_slopes(YL, KL, W0, V0, j0 + 2, SN, CS, nb)
            _rk4_combine(X, Y, KP, ACC, 5, L, 3, h, h6)
            _rk4_combine(XL, YL, KL, AL, 3, nb, 3, h, h6)
        # ---- wheel speeds, divergence, keep the last finite state, time, schedule
        if ip[IP_WHEEL] != 0:
            vmax = fp[FP_VMAX]
            half = fp[FP_HALF]
            twohalf = fp[FP_TWOHALF]
            for ln in range(L):
                w = X[3, ln]
                v = X[4, ln]
                right = _clip(v + w * half, -vmax, vmax)
                left = _clip(v - w * half, -vmax, vmax)
                X[3, ln] = (right - left) / twohalf
                X[4, ln] = (right + left) / 2.0
        r2 = fp[FP_R2]
        for tb in range(nb):
            b = b0 + tb
            bad = False
            for r in range(3):
                if not math.isfinite(XL[r, tb]):
                    bad = True
            for i in range(N):
                ln = tb * N + i
                for r in range(5):
                    if not math.isfinite(X[r, ln]):
                        bad = True
            if not bad:
                for i in range(N):
                    ln = tb * N + i
                    px = X[0, ln] - XL[0, tb] - fp[oo + 2 * i]
                    py = X[1, ln] - XL[1, tb] - fp[oo + 2 * i + 1]
                    if px * px + py * py > r2:
                        bad = True
            BAD[tb] = 1.0 if bad else 0.0
            if not bad:
                for i in range(N):
                    ln = tb * N + i
                    for r in range(5):
                        x[b, i, r] = X[r, ln]
                for r in range(3):
                    leader[b, r] = XL[r, tb]
            t[b] = TN[tb]
            steps[b] += 1
            if ip[IP_SW] != 0:
                ksw = 0
                for qs in range(sw_at.shape[1]):
                    if sw_at[b, qs] <= steps[b]:
                        ksw += 1
                gidx[b] = sw_seq[b, ksw]
            for i in range(N):
                TH[tb * N + i] = x[b, i, 2]
            YL[0, tb] = leader[b, 2]
        lanes_sincos(TH, SN, CS, L)  # θ_i for the Kanayama errors
        lanes_sincos(YL[0], KL[0], KL[1], nb)  # θ0 for the observation
        # ---- errors, reward, infos, own block, leader packet, observation
        shared_reward = ip[IP_TEAM] != 0
        maxc = ip[IP_MAXC]
        w0 = fp[FP_W0]
        w1 = fp[FP_W1]
        w2 = fp[FP_W2]
        world = ip[IP_PINNED] != 0  # pinned access: world-frame own blocks
        for tb in range(nb):
            b = b0 + tb
            bad = BAD[tb] != 0.0
            l0 = leader[b, 0]
            l1 = leader[b, 1]
            l2 = leader[b, 2]
            for i in range(N):
                ln = tb * N + i
                fx = x[b, i, 0] - l0 - fp[oo + 2 * i]
                fy = x[b, i, 1] - l1 - fp[oo + 2 * i + 1]
                fth = _wrap(x[b, i, 2] - l2)
                NEG[ln] = -(w0 * math.sqrt(fx * fx + fy * fy) + w1 * abs(fth) + w2 * EFF[ln])
                i_fe[b, i, 0] = fx
                i_fe[b, i, 1] = fy
                i_fe[b, i, 2] = fth
                sn = SN[ln]
                cs = CS[ln]
                i_te[b, i, 0] = -(cs * fx + sn * fy)
                i_te[b, i, 1] = -(-sn * fx + cs * fy)
                i_te[b, i, 2] = -fth
                for c in range(C):
                    i_d[b, i, c] = D[c, nT, ln]
                i_div[b, i] = 1.0 if bad else 0.0
                if world:
                    own[b, i, 0] = x[b, i, 0] - fp[oo + 2 * i]
                    own[b, i, 1] = x[b, i, 1] - fp[oo + 2 * i + 1]
                    own[b, i, 2] = _wrap(x[b, i, 2])
                else:
                    own[b, i, 0] = fx
                    own[b, i, 1] = fy
                    own[b, i, 2] = fth
                own[b, i, 3] = x[b, i, 3]
                own[b, i, 4] = x[b, i, 4]
            mean = _np_sum_at(NEG, tb * N, N) / N
            for i in range(N):
                i_team[b, i] = mean
                rew[b, i] = mean if shared_reward else NEG[tb * N + i]
            term[b] = bad
            trunc[b] = (steps[b] >= maxc) and not bad
            lp[b, 0] = l0
            lp[b, 1] = l1
            lp[b, 2] = l2
            for r in range(5):
                lp[b, 3 + r] = R[r, tb]
        if ip[IP_OBS] != 0:
            _wmr_obs((b0, nb), own, msg, lp, gidx, ip, si, sf, obs, KL)  # KL[0], KL[1]: sin, cos θ0
    return 0


@njit(cache=True)
def _wmr_obs(chunk, own, msg, lp, gidx, ip, si, sf, obs, SC):
    """Observations of teams b0 … b0+nb−1, ``chunk`` = (b0, nb), under ideal links and
    sensing (``WMRBatch._observe`` with ``leader_received`` = the packet, link ages 0);
    ``links`` = (own, msg, lp, gidx), ``graph`` = (ip, si, sf); SC[0, tb], SC[1, tb] =
    sin, cos of θ0."""
    b0, nb = chunk
    SNL, CSL = SC[0], SC[1]
    N = ip[IP_N]
    K = ip[IP_K]
    M = ip[IP_M]
    osrc = ip[IP_OFF_SRC]
    opin = ip[IP_OFF_PIN]
    per = 5 + M + 2
    pinned_access = ip[IP_PINNED] != 0
    first = 16 if pinned_access else 14  # [x0, y0] after the age under pinned access
    for tb in range(nb):
        b = b0 + tb
        g = gidx[b]
        for i in range(N):
            for k in range(5):
                obs[b, i, k] = own[b, i, k]
            pin = sf[opin + g * N + i]
            if pinned_access and not pin > 0:  # holds no leader packet
                for k in range(5, 12):
                    obs[b, i, k] = 0.0
                obs[b, i, 12] = pin
                obs[b, i, 13] = -1.0
                obs[b, i, 14] = 0.0
                obs[b, i, 15] = 0.0
            else:
                obs[b, i, 5] = CSL[tb]
                obs[b, i, 6] = SNL[tb]
                for r in range(5):
                    obs[b, i, 7 + r] = lp[b, 3 + r]
                obs[b, i, 12] = pin
                obs[b, i, 13] = 0.0
                if pinned_access:
                    obs[b, i, 14] = lp[b, 0]
                    obs[b, i, 15] = lp[b, 1]
            for k in range(K):
                base = first + k * per
                slot = (g * N + i) * K + k
                e = si[slot]
                if e >= 0:
                    j = si[osrc + e]
                    for q in range(5):
                        obs[b, i, base + q] = own[b, j, q]
                    for q in range(M):
                        obs[b, i, base + 5 + q] = msg[b, j, q]
                    obs[b, i, base + 5 + M] = sf[slot]
                    obs[b, i, base + 6 + M] = 0.0
                else:
                    for q in range(per):
                        obs[b, i, base + q] = 0.0


@njit(cache=True)
def wmr_observe(own, msg, lp, gidx, ip, si, sf, obs):
    """The last step's observation again (from the stored own blocks and packets)."""
    B = obs.shape[0]
    sc = np.empty((2, B))
    for b in range(B):
        sc[0, b] = lp[b, 2]
    lanes_sincos(sc[0].copy(), sc[0], sc[1], B)
    _wmr_obs((0, B), own, msg, lp, gidx, ip, si, sf, obs, sc)


# ------------------------------------------------------------------ HMAS
@njit(cache=True)
def _chunk_hmas_leader(b0, nb, TN, Q0, rpar, fp, ip, scratch):
    """Q0[k·dim + a, tb] for k ≤ m (row block m = u0) at t + dt (``reference.evaluate``);
    ``scratch`` = (ARG, SA, CA) team vectors."""
    ARG, SA, CA = scratch
    m = ip[IP_ORDER]
    dim = ip[IP_DIM]
    code = ip[IP_REF]
    nq = (m + 1) * dim
    if code == REF_STATIC:
        for r in range(nq):
            for tb in range(nb):
                Q0[r, tb] = 0.0
    elif code == REF_SINUSOID:
        o = ip[IP_OFF_REF]
        w = fp[o]
        oc = o + 1
        ok = oc + m + 1
        oph = ok + m + 1
        for k in range(m + 1):
            for d in range(dim):
                for tb in range(nb):
                    ARG[(k * dim + d) * nb + tb] = w * TN[tb] + fp[oph + d] + fp[ok + k]
        lanes_sincos(ARG, SA, CA, nq * nb)
        for k in range(m + 1):
            for d in range(dim):
                for tb in range(nb):
                    Q0[k * dim + d, tb] = fp[oc + k] * SA[(k * dim + d) * nb + tb]
    else:
        for tb in range(nb):
            row = rpar[b0 + tb]
            for r in range(nq):
                Q0[r, tb] = row[r]


@njit(cache=True)
def _hmas_slopes(Ysrc, KP, U, D, jt, m, dim, L):
    """hmas_rhs for every lane: q̇_k = q_{k+1}, q̇_m = u + d (rows k·dim + a)."""
    for k in range(m - 1):
        for d in range(dim):
            for ln in range(L):
                KP[k * dim + d, ln] = Ysrc[(k + 1) * dim + d, ln]
    for d in range(dim):
        for ln in range(L):
            KP[(m - 1) * dim + d, ln] = U[d, ln] + D[d, jt, ln]


@njit(cache=True, nogil=True)
def hmas_step(lo, hi, check, a, state, team, params, work, out):
    """One control step of the HMAS teams lo … hi−1, ``state`` = (q (B, N, m, dim),); the
    other arguments as in ``wmr_step``."""
    if check and not check_finite(a.ravel()):
        return 1
    (q,) = state
    t, steps, io, gidx, sw_at, sw_seq, own, lp = team
    msg, cmd, app, lag, gains = io
    fp, ip, si, sf, dpar, rpar = params
    obs, rew, term, trunc, i_te, i_fe, i_d, i_cmd, i_app, i_div, i_team = out
    B = q.shape[0]
    N = ip[IP_N]
    I = ip[IP_I]
    S = ip[IP_S]
    C = ip[IP_C]
    m = ip[IP_ORDER]
    dim = ip[IP_DIM]
    P = m * dim
    nq = (m + 1) * dim
    nT = 2 * S + 1
    hh = fp[FP_HH]
    h = fp[FP_H]
    h6 = fp[FP_H6]
    osh = ip[IP_OFF_OFFS]  # shift (N, m, dim) flattened
    nbc, W, D, WT, ARGT, SAT, CAT = _work_blocks(work, ip, B)
    X = W[0:P]
    Y = W[P:2 * P]
    KP = W[2 * P:3 * P]
    ACC = W[3 * P:4 * P]
    U = W[4 * P:4 * P + I]
    r = 4 * P + I
    S0, C0, ARG, NEG, EFF = W[r], W[r + 1], W[r + 2], W[r + 5], W[r + 7]
    T = WT[0:nT]
    TN = WT[nT]
    Q0 = WT[nT + 1:nT + 1 + nq]
    E = np.empty(max(P, 1))
    PS = np.empty(max(dim, 1))
    for b0 in range(lo, hi, nbc):
        nb = min(nbc, hi - b0)
        L = nb * N
        _chunk_actuate(a, b0, nb, fp, ip, io, i_cmd, i_app, U, EFF)
        _chunk_times(b0, nb, t, S, fp, T, TN)
        _chunk_disturbance(b0, nb, T, TN, D, dpar, fp, ip, (S0, C0, ARG))
        for tb in range(nb):
            b = b0 + tb
            for i in range(N):
                ln = tb * N + i
                for k in range(m):
                    for d in range(dim):
                        X[k * dim + d, ln] = q[b, i, k, d]
        for s in range(S):
            j0 = 2 * s
            _hmas_slopes(X, KP, U, D, j0, m, dim, L)
            _rk4_combine(X, Y, KP, ACC, P, L, 0, hh, h6)
            _hmas_slopes(Y, KP, U, D, j0 + 1, m, dim, L)
            _rk4_combine(X, Y, KP, ACC, P, L, 1, hh, h6)
            _hmas_slopes(Y, KP, U, D, j0 + 1, m, dim, L)
            _rk4_combine(X, Y, KP, ACC, P, L, 2, h, h6)
            _hmas_slopes(Y, KP, U, D, j0 + 2, m, dim, L)
            _rk4_combine(X, Y, KP, ACC, P, L, 3, h, h6)
        _chunk_hmas_leader(b0, nb, TN, Q0, rpar, fp, ip, (ARGT, SAT, CAT))
        r2 = fp[FP_R2]
        shared_reward = ip[IP_TEAM] != 0
        maxc = ip[IP_MAXC]
        w0 = fp[FP_W0]
        w1 = fp[FP_W1]
        w2 = fp[FP_W2]
        for tb in range(nb):
            b = b0 + tb
            bad = False
            for i in range(N):
                ln = tb * N + i
                for r in range(P):
                    if not math.isfinite(X[r, ln]):
                        bad = True
            if not bad:
                for i in range(N):
                    ln = tb * N + i
                    acc = 0.0
                    for d in range(dim):
                        er = (X[d, ln] - fp[osh + (i * m) * dim + d]) - Q0[d, tb]
                        acc += er * er
                    if acc > r2:
                        bad = True
            if not bad:
                for i in range(N):
                    ln = tb * N + i
                    for k in range(m):
                        for d in range(dim):
                            q[b, i, k, d] = X[k * dim + d, ln]
            t[b] = TN[tb]
            steps[b] += 1
            if ip[IP_SW] != 0:
                ksw = 0
                for qs in range(sw_at.shape[1]):
                    if sw_at[b, qs] <= steps[b]:
                        ksw += 1
                gidx[b] = sw_seq[b, ksw]
            for i in range(N):
                ln = tb * N + i
                for k in range(m):
                    for d in range(dim):
                        sh = q[b, i, k, d] - fp[osh + (i * m + k) * dim + d]
                        own[b, i, k * dim + d] = sh
                        er = sh - Q0[k * dim + d, tb]
                        i_fe[b, i, k * dim + d] = er
                        if k == 0:
                            i_te[b, i, d] = er
                            PS[d] = er * er
                        else:
                            E[(k - 1) * dim + d] = er * er
                # norms as np.linalg.norm: sqrt of an add.reduce of the squares
                pos = math.sqrt(_np_sum_at(PS, 0, dim))
                der = math.sqrt(_np_sum_at(E, 0, (m - 1) * dim)) if m > 1 else 0.0
                NEG[ln] = -(w0 * pos + w1 * der + w2 * EFF[ln])
                for c in range(C):
                    i_d[b, i, c] = D[c, nT, ln]
                i_div[b, i] = 1.0 if bad else 0.0
            mean = _np_sum_at(NEG, tb * N, N) / N
            for i in range(N):
                i_team[b, i] = mean
                rew[b, i] = mean if shared_reward else NEG[tb * N + i]
            term[b] = bad
            trunc[b] = (steps[b] >= maxc) and not bad
            for r in range(nq):
                lp[b, r] = Q0[r, tb]
        if ip[IP_OBS] != 0:
            _hmas_obs(b0, nb, own, msg, lp, gidx, ip, si, sf, obs)
    return 0


@njit(cache=True)
def _hmas_obs(b0, nb, own, msg, lp, gidx, ip, si, sf, obs):
    """Observations of teams b0 … b0+nb−1 under ideal links and sensing
    (``HMASBatch._observe``: the leader block times b_i, link ages 0); ``links`` and
    ``graph`` as in ``_wmr_obs``."""
    N = ip[IP_N]
    K = ip[IP_K]
    M = ip[IP_M]
    P = ip[IP_OWN]  # m·dim
    Lp = ip[IP_LP]  # m·dim + dim
    osrc = ip[IP_OFF_SRC]
    opin = ip[IP_OFF_PIN]
    per = P + M + 2
    first = P + Lp + 2
    pinned_access = ip[IP_PINNED] != 0
    for tb in range(nb):
        b = b0 + tb
        g = gidx[b]
        for i in range(N):
            pin = sf[opin + g * N + i]
            for k in range(P):
                obs[b, i, k] = own[b, i, k]
            if pinned_access and not pin > 0:  # holds no leader packet
                for k in range(Lp):
                    obs[b, i, P + k] = 0.0
                obs[b, i, P + Lp + 1] = -1.0
            else:
                for k in range(Lp):
                    obs[b, i, P + k] = lp[b, k] * pin
                obs[b, i, P + Lp + 1] = 0.0
            obs[b, i, P + Lp] = pin
            for k in range(K):
                base = first + k * per
                slot = (g * N + i) * K + k
                e = si[slot]
                if e >= 0:
                    j = si[osrc + e]
                    for r in range(P):
                        obs[b, i, base + r] = own[b, j, r]
                    for r in range(M):
                        obs[b, i, base + P + r] = msg[b, j, r]
                    obs[b, i, base + P + M] = sf[slot]
                    obs[b, i, base + P + M + 1] = 0.0
                else:
                    for r in range(per):
                        obs[b, i, base + r] = 0.0


@njit(cache=True)
def hmas_observe(own, msg, lp, gidx, ip, si, sf, obs):
    """The last step's observation again (from the stored own blocks and packets)."""
    _hmas_obs(0, obs.shape[0], own, msg, lp, gidx, ip, si, sf, obs)
