"""Proofs-by-test of the corrected WMR transformation of §4 (eqs. 14-26).

sympy proves the symbolic identities with a *time-varying* leader
(omega0(t), v0(t) as sympy Functions); the numeric module
``baselines.wmr_transform`` is then checked against the sympy expressions at
random points and against a scipy integration of (14)+(15).  Each test
asserts an identity that a wrong sign / typo makes fail, and several assert
that the paper's printed forms DO fail where the errata says they do.
See docs/derivation.md (section C) for the derivation these tests back.
"""

import numpy as np
import pytest

from baselines import wmr_transform as wt

sp = pytest.importorskip("sympy")

# --------------------------------------------------------------------------
# Symbolic setup: follower (14) and virtual leader (15) as functions of t.
# --------------------------------------------------------------------------
t = sp.Symbol("t", real=True)


def _fn(name):
    return sp.Function(name, real=True)(t)


X, Y, TH, W, V = (_fn(n) for n in ("x", "y", "theta", "omega", "v"))
X0, Y0, TH0, W0, V0 = (_fn(n) for n in ("x0", "y0", "theta0", "omega0", "v0"))
DX, DY, U1, D1, U2, D2 = sp.symbols("delta_x delta_y u1 d1 u2 d2", real=True)
DW0, DDW0, DV0 = W0.diff(t), W0.diff(t, 2), V0.diff(t)

# (14) and (15); omega0(t), v0(t) stay generic (their derivatives survive).
RATES = {
    X.diff(t): V * sp.cos(TH),
    Y.diff(t): V * sp.sin(TH),
    TH.diff(t): W,
    W.diff(t): U1 + D1,
    V.diff(t): U2 + D2,
    X0.diff(t): V0 * sp.cos(TH0),
    Y0.diff(t): V0 * sp.sin(TH0),
    TH0.diff(t): W0,
}


def ddt(expr):
    """Time derivative along (14)+(15)."""
    return sp.diff(expr, t).subs(RATES)


# Plain symbols standing for the functions (for simplify and lambdify).
s_w0, s_dw0, s_ddw0, s_v0, s_dv0 = sp.symbols("w0 dw0 ddw0 v0 dv0", real=True)
_FUNC2SYM = {
    f: sp.Symbol("s_" + str(f.func), real=True) for f in (X, Y, TH, W, V, X0, Y0, TH0)
}
_FUNC2SYM.update({W0: s_w0, V0: s_v0})
POSE_SYMS = [_FUNC2SYM[f] for f in (X, Y, TH, W, V, X0, Y0, TH0)]


def to_sym(expr):
    # Highest derivative first so that d/dt omega0 is not substituted inside it.
    expr = expr.subs(DDW0, s_ddw0).subs({DW0: s_dw0, DV0: s_dv0})
    return expr.subs(_FUNC2SYM)


def assert_zero(expr):
    """Symbolic proof that expr == 0 identically."""
    simplified = sp.simplify(to_sym(expr))
    assert simplified == 0, f"not identically zero: {simplified}"


def max_abs_at_random_points(expr, n=20, seed=0):
    """max |expr| over random points (all free symbols uniform in [-1.5, 1.5],
    w0 kept away from 0)."""
    e = to_sym(expr)
    syms = sorted(e.free_symbols, key=str)
    f = sp.lambdify(syms, e, "numpy")
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(n):
        args = [
            rng.uniform(0.3, 1.5) * rng.choice([-1, 1]) if s == s_w0 else rng.uniform(-1.5, 1.5)
            for s in syms
        ]
        vals.append(abs(float(f(*args))))
    return max(vals)


# Kanayama (reference-minus-follower) errors, corrected (16)-(17).
EX, EY = X0 + DX - X, Y0 + DY - Y
XE = sp.cos(TH) * EX + sp.sin(TH) * EY
YE = -sp.sin(TH) * EX + sp.cos(TH) * EY
TE = TH0 - TH

# Corrected transformation (19).
X1 = TE
X2 = W0 - W
X3 = YE
X4 = -W0 * XE
X5 = -W0**2 * X3 + W0 * (V - V0) + (DW0 / W0) * X4


def rhs19(x1, x2, x3, x4, x5, w0, dw0, ddw0, v0, dv0, u1, d1, u2, d2, sin=sp.sin, cos=sp.cos):
    """Closed forms: (19a) and corrected (19b)."""
    c4 = ddw0 / w0 - w0**2 - 2 * dw0**2 / w0**2
    return [
        x2,
        dw0 - u1 - d1,
        x4 - x4 * x2 / w0 + v0 * sin(x1),
        x5 + x3 * x2 * w0 - w0 * v0 * (cos(x1) - 1),
        -w0 * dw0 * x3 + c4 * x4 + w0 * u2 + w0 * d2 - w0 * dv0 + x4 * x2 * w0
        + 2 * dw0 / w0 * x5 - w0**2 * v0 * sin(x1) + dw0 * x3 * x2 - dw0 * v0 * (cos(x1) - 1),
    ]


# --------------------------------------------------------------------------
# 1. Kanayama errors satisfy (18) exactly (time-varying leader).
# --------------------------------------------------------------------------
def test_kanayama_errors_give_18():
    assert_zero(ddt(XE) - (W * YE - V + V0 * sp.cos(TE)))
    assert_zero(ddt(YE) - (V0 * sp.sin(TE) - W * XE))
    assert_zero(ddt(TE) - (W0 - W))
    # The printed third line of (18), thetadot_e = omega_i - omega0, is wrong
    # for theta_e = theta0 - theta_i (it is the follower-minus-reference sign).
    assert max_abs_at_random_points(ddt(TE) - (W - W0)) > 1e-2


# --------------------------------------------------------------------------
# 2. Follower-minus-reference errors (printed (16)-(17)) do NOT give (18).
# --------------------------------------------------------------------------
def test_follower_minus_reference_does_not_give_18():
    XF = sp.cos(TH) * (X - X0 - DX) + sp.sin(TH) * (Y - Y0 - DY)
    YF = -sp.sin(TH) * (X - X0 - DX) + sp.cos(TH) * (Y - Y0 - DY)
    TF = TH - TH0
    r1 = ddt(XF) - (W * YF - V + V0 * sp.cos(TF))
    assert max_abs_at_random_points(r1) > 1e-2
    # ...and the residual is exactly the flipped sign of the speed terms.
    assert_zero(r1 - 2 * (V - V0 * sp.cos(TF)))
    # With the (19a) variables x2 = omega0 - omega_i, xdot1 = x2 fails too.
    assert max_abs_at_random_points(ddt(TF) - (W0 - W)) > 1e-2
    # (For the record: the second line happens to hold under both signs, and
    # the printed third line holds only for this follower-minus-reference
    # sign, so the printed (18) is consistent with neither convention.)
    assert_zero(ddt(YF) - (V0 * sp.sin(TF) - W * XF))
    assert_zero(ddt(TF) - (W - W0))


# --------------------------------------------------------------------------
# 3. (19a) and the derived (19b) by the chain rule; numeric code = sympy.
# --------------------------------------------------------------------------
def test_19ab_chain_rule_and_numeric_code():
    xs_pose = [X1, X2, X3, X4, X5]
    closed = rhs19(*xs_pose, W0, DW0, DDW0, V0, DV0, U1, D1, U2, D2)
    for k in range(5):
        assert_zero(ddt(xs_pose[k]) - closed[k])

    # Numeric module vs the sympy closed forms at random x-points.
    xsym = sp.symbols("x1:6", real=True)
    ref = (s_w0, s_dw0, s_ddw0, s_v0, s_dv0)
    closed_x = rhs19(*xsym, *ref, U1, D1, U2, D2)
    args = (*xsym, *ref, U1, D1, U2, D2)
    f_closed = sp.lambdify(args, closed_x, "numpy")
    f_drift = sp.lambdify(args, closed_x[4] - s_w0 * (U2 + D2), "numpy")

    rng = np.random.default_rng(3)
    B, N = 7, 4
    xs = rng.uniform(-1.5, 1.5, (B, N, 5))
    w0 = rng.uniform(0.2, 1.5, (B, 1)) * rng.choice([-1.0, 1.0], (B, 1))
    dw0, ddw0, v0, dv0 = (rng.uniform(-1.0, 1.0, (B, 1)) for _ in range(4))
    u1, d1, u2, d2 = (rng.uniform(-1.0, 1.0, (B, N)) for _ in range(4))
    cols = [xs[..., k] for k in range(5)]
    want = np.stack(np.broadcast_arrays(*f_closed(*cols, w0, dw0, ddw0, v0, dv0, u1, d1, u2, d2)), -1)

    F = wt.x5_drift(xs, w0, dw0, ddw0, v0, dv0)
    assert F.shape == (B, N)
    np.testing.assert_allclose(F, f_drift(*cols, w0, dw0, ddw0, v0, dv0, u1, d1, u2, d2),
                               rtol=0, atol=1e-10)
    dx3, dx4 = wt.x34_rates(xs, w0, dw0, v0)
    np.testing.assert_allclose(dx3, want[..., 2], rtol=0, atol=1e-10)
    np.testing.assert_allclose(dx4, want[..., 3], rtol=0, atol=1e-10)
    got = wt.transformed_rates(xs, u1, d1, u2, d2, w0, dw0, ddw0, v0, dv0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)

    # (24) is (19b) with the coupling dropped: equal once x1 = x2 = 0.
    xs0 = xs.copy()
    xs0[..., :2] = 0.0
    np.testing.assert_allclose(wt.x5_drift(xs0, w0, dw0, ddw0, v0, dv0, coupling=False),
                               wt.x5_drift(xs0, w0, dw0, ddw0, v0, dv0), rtol=0, atol=1e-12)
    assert np.max(np.abs(wt.x5_drift(xs, w0, dw0, ddw0, v0, dv0, coupling=False) - F)) > 1e-2

    # Numeric pipeline (pose -> errors -> x -> rates) vs the chain-rule
    # derivative computed by sympy directly from the pose.
    pose_args = (*POSE_SYMS, DX, DY, s_w0, s_dw0, s_ddw0, s_v0, s_dv0, U1, D1, U2, D2)
    f_chain = sp.lambdify(pose_args, [to_sym(ddt(e)) for e in xs_pose], "numpy")
    px, py, pth = (rng.uniform(-2, 2, (B, N)) for _ in range(3))
    pw, pv = rng.uniform(-1, 1, (B, N)), rng.uniform(-1, 1, (B, N))
    lx, ly, lth = (rng.uniform(-2, 2, (B, 1)) for _ in range(3))
    dlx, dly = rng.uniform(-1, 1, (1, N)), rng.uniform(-1, 1, (1, N))
    chain = np.stack(np.broadcast_arrays(*f_chain(px, py, pth, pw, pv, lx, ly, lth, dlx, dly,
                                                  w0, dw0, ddw0, v0, dv0, u1, d1, u2, d2)), -1)
    xe, ye, te = wt.kanayama_errors(px, py, pth, lx + dlx, ly + dly, lth)
    xs_num = wt.transformed_state(xe, ye, te, pw, pv, w0, dw0, v0)
    got = wt.transformed_rates(xs_num, u1, d1, u2, d2, w0, dw0, ddw0, v0, dv0)
    np.testing.assert_allclose(got, chain, rtol=0, atol=1e-10)


# --------------------------------------------------------------------------
# 4. "A circle alone hides two typos": printed x5 and printed x4 coefficient.
# --------------------------------------------------------------------------
def _constant_reference(expr):
    return to_sym(expr).subs({s_dw0: 0, s_ddw0: 0, s_dv0: 0})


def test_printed_typos_hidden_by_constant_leader():
    # Typo 1: printed x5 with (omegadot0/omega0) x2.
    X5p = -W0**2 * X3 + W0 * (V - V0) + (DW0 / W0) * X2
    r4 = ddt(X4) - (X5p + X3 * X2 * W0 - W0 * V0 * (sp.cos(X1) - 1))
    assert max_abs_at_random_points(r4) > 1e-2            # fails for time-varying omega0
    assert_zero(r4 - (DW0 / W0) * (X4 - X2))               # residual, exactly
    assert sp.simplify(_constant_reference(r4)) == 0       # vanishes on a circle

    # Typo 2: printed coefficient omegadot0/omega0 (instead of omegaddot0/omega0)
    # of x4 in xdot5, with the corrected x5.
    def printed_f5(x1, x2, x3, x4, x5):
        c4p = DW0 / W0 - W0**2 - 2 * DW0**2 / W0**2
        return (-W0 * DW0 * x3 + c4p * x4 + W0 * U2 + W0 * D2 - W0 * DV0 + x4 * x2 * W0
                + 2 * DW0 / W0 * x5 - W0**2 * V0 * sp.sin(x1) + DW0 * x3 * x2
                - DW0 * V0 * (sp.cos(x1) - 1))

    r5 = ddt(X5) - printed_f5(X1, X2, X3, X4, X5)
    assert max_abs_at_random_points(r5) > 1e-2
    assert_zero(r5 - (DDW0 - DW0) / W0 * X4)
    assert sp.simplify(_constant_reference(r5)) == 0

    # Both typos together (printed x5 inside printed xdot5): still wrong for a
    # time-varying leader, still invisible on a circle.
    r5p = ddt(X5p) - printed_f5(X1, X2, X3, X4, X5p)
    assert max_abs_at_random_points(r5p) > 1e-2
    assert sp.simplify(_constant_reference(r5p)) == 0


# --------------------------------------------------------------------------
# 5. Numeric: integrate (14)+(15) with a time-varying leader.
# --------------------------------------------------------------------------
def _leader(tt, a0, ph):
    w0 = a0 + 0.1 * np.sin(0.3 * tt + ph)
    dw0 = 0.03 * np.cos(0.3 * tt + ph)
    ddw0 = -0.009 * np.sin(0.3 * tt + ph)
    v0 = 0.15 + 0.03 * np.cos(0.2 * tt + ph)
    dv0 = -0.006 * np.sin(0.2 * tt + ph)
    return w0, dw0, ddw0, v0, dv0


def test_numeric_trajectory_matches_19ab():
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    rng = np.random.default_rng(11)
    B, N = 2, 3
    a0 = np.array([0.4, -0.35])        # one counter-clockwise, one clockwise leader
    ph = np.array([0.0, 1.0])
    delta = np.array([[0.0, 0.4], [-0.35, -0.2], [0.35, -0.2]])   # (N, 2) world offsets
    u1, d1, u2, d2 = (rng.uniform(-0.005, 0.005, (B, N)) for _ in range(4))

    def unpack(z):
        z = z.reshape(B, 3 + 5 * N)
        return z[:, :3], z[:, 3:].reshape(B, N, 5)

    def rhs(tt, z):
        lead, fol = unpack(z)
        w0, _, _, v0, _ = _leader(tt, a0, ph)
        dlead = np.stack([v0 * np.cos(lead[:, 2]), v0 * np.sin(lead[:, 2]), w0], -1)
        th, om, v = fol[..., 2], fol[..., 3], fol[..., 4]
        dfol = np.stack([v * np.cos(th), v * np.sin(th), om, u1 + d1, u2 + d2], -1)
        return np.concatenate([dlead, dfol.reshape(B, -1)], 1).ravel()

    w00, _, _, v00, _ = _leader(0.0, a0, ph)
    lead0 = np.stack([np.zeros(B), np.zeros(B), ph], -1)
    fol0 = np.empty((B, N, 5))
    fol0[..., 0] = delta[:, 0] + rng.uniform(-0.3, 0.3, (B, N))
    fol0[..., 1] = delta[:, 1] + rng.uniform(-0.3, 0.3, (B, N))
    fol0[..., 2] = ph[:, None] + rng.uniform(-0.3, 0.3, (B, N))
    fol0[..., 3] = w00[:, None] + rng.uniform(-0.05, 0.05, (B, N))
    fol0[..., 4] = v00[:, None] + rng.uniform(-0.05, 0.05, (B, N))
    z0 = np.concatenate([lead0, fol0.reshape(B, -1)], 1).ravel()
    sol = solve_ivp(rhs, (0.0, 8.0), z0, method="DOP853", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    assert sol.success

    def ref(tt):
        return tuple(q[:, None] for q in _leader(tt, a0, ph))   # (B, 1): broadcast over N

    def xs_at(tt):
        lead, fol = unpack(sol.sol(tt))
        w0, dw0, _, v0, _ = ref(tt)
        xe, ye, te = wt.kanayama_errors(fol[..., 0], fol[..., 1], fol[..., 2],
                                        lead[:, :1] + delta[:, 0], lead[:, 1:2] + delta[:, 1],
                                        lead[:, 2:3])
        return wt.transformed_state(xe, ye, te, fol[..., 3], fol[..., 4], w0, dw0, v0)

    h = 1e-2
    err = err_x5_printed = err_c4_printed = 0.0
    for tk in np.linspace(1.0, 7.0, 25):
        xs = xs_at(tk)
        assert np.max(np.abs(xs[..., 0])) < 3.0        # no wrap of theta_e inside the stencil
        fd = (-xs_at(tk + 2 * h) + 8 * xs_at(tk + h) - 8 * xs_at(tk - h) + xs_at(tk - 2 * h)) / (12 * h)
        w0, dw0, ddw0, v0, dv0 = ref(tk)
        rates = wt.transformed_rates(xs, u1, d1, u2, d2, w0, dw0, ddw0, v0, dv0)
        err = max(err, np.max(np.abs(fd - rates)))
        # The printed forms fail on the same trajectory (the test can tell):
        x5_printed = xs[..., 4] + (dw0 / w0) * (xs[..., 1] - xs[..., 3])
        dx4_printed = rates[..., 3] - xs[..., 4] + x5_printed
        err_x5_printed = max(err_x5_printed, np.max(np.abs(fd[..., 3] - dx4_printed)))
        dx5_printed = rates[..., 4] + (dw0 - ddw0) / w0 * xs[..., 3]
        err_c4_printed = max(err_c4_printed, np.max(np.abs(fd[..., 4] - dx5_printed)))
    assert err < 1e-6, err
    assert err_x5_printed > 1e-4, err_x5_printed
    assert err_c4_printed > 1e-4, err_c4_printed


# --------------------------------------------------------------------------
# 6. Round trips, wrap_angle, check_turning.
# --------------------------------------------------------------------------
def test_inverse_roundtrip_and_turning_guard():
    rng = np.random.default_rng(6)
    B, N = 4, 5
    xe, ye, om, v = (rng.uniform(-2, 2, (B, N)) for _ in range(4))
    te = rng.uniform(-np.pi, np.pi, (B, N))
    w0 = rng.uniform(0.1, 1.0, (B, 1)) * rng.choice([-1.0, 1.0], (B, 1))
    dw0, v0 = rng.uniform(-1, 1, (B, 1)), rng.uniform(-1, 1, (B, 1))

    xs = wt.transformed_state(xe, ye, te, om, v, w0, dw0, v0)
    assert xs.shape == (B, N, 5) and xs.dtype == np.float64
    back = wt.inverse_transform(xs, w0, dw0, v0)
    for a, b in zip(back, (xe, ye, te, om, v)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    xs2 = rng.uniform(-2, 2, (B, N, 5))
    np.testing.assert_allclose(wt.transformed_state(*wt.inverse_transform(xs2, w0, dw0, v0),
                                                    w0, dw0, v0), xs2, rtol=0, atol=1e-12)

    # kanayama_errors / pose_from_errors round trip.
    px, py = rng.uniform(-3, 3, (B, N)), rng.uniform(-3, 3, (B, N))
    pth = rng.uniform(-np.pi, np.pi, (B, N))
    sx, sy, th0 = rng.uniform(-3, 3, (B, N)), rng.uniform(-3, 3, (B, N)), rng.uniform(-4, 4, (B, 1))
    e = wt.kanayama_errors(px, py, pth, sx, sy, th0)
    assert np.all(e[2] > -np.pi) and np.all(e[2] <= np.pi)
    qx, qy, qth = wt.pose_from_errors(*e, sx, sy, th0)
    np.testing.assert_allclose(qx, px, atol=1e-12)
    np.testing.assert_allclose(qy, py, atol=1e-12)
    np.testing.assert_allclose(wt.wrap_angle(qth - pth), 0.0, atol=1e-12)
    # Sign convention: a follower exactly behind its slot has x_e > 0.
    xe1, ye1, te1 = wt.kanayama_errors(0.0, 0.0, 0.0, 1.0, 0.0, 0.2)
    assert xe1 == 1.0 and ye1 == 0.0 and np.isclose(te1, 0.2)

    # wrap_angle: (-pi, pi], 2pi-periodic.
    assert wt.wrap_angle(np.pi) == np.pi and wt.wrap_angle(-np.pi) == np.pi
    assert wt.wrap_angle(3 * np.pi) == pytest.approx(np.pi)
    a = rng.uniform(-20, 20, 1000)
    wa = wt.wrap_angle(a)
    assert np.all(wa > -np.pi) and np.all(wa <= np.pi)
    np.testing.assert_allclose(np.cos(wa), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(wa), np.sin(a), atol=1e-12)

    # check_turning.
    msg = "every law of §4 divides by ω0: the virtual leader must keep turning"
    with pytest.raises(ValueError, match=msg):
        wt.check_turning(np.array([0.5, 1e-4, -0.3]), 1e-3)
    with pytest.raises(ValueError, match=msg):
        wt.check_turning(np.nan)
    with pytest.raises(ValueError, match="omega0_min"):
        wt.check_turning(0.5, 0.0)
    np.testing.assert_array_equal(wt.check_turning([0.5, -0.2], 0.1), [0.5, -0.2])
    w0_bad = w0.copy()
    w0_bad[1, 0] = 0.0
    for call in (lambda: wt.transformed_state(xe, ye, te, om, v, w0_bad, dw0, v0),
                 lambda: wt.inverse_transform(xs, w0_bad, dw0, v0),
                 lambda: wt.x34_rates(xs, w0_bad, dw0, v0),
                 lambda: wt.x5_drift(xs, w0_bad, dw0, dw0, v0, v0)):
        with pytest.raises(ValueError, match=msg):
            call()
    with pytest.raises(ValueError, match=msg):
        wt.transformed_state(xe, ye, te, om, v, 0.05, dw0, v0, omega0_min=0.1)


# --------------------------------------------------------------------------
# 7. Protocol algebra of docs/derivation.md (section C) (corrected (23) and (26)).
# --------------------------------------------------------------------------
# Directed graph with a cycle 1->2->3->1 and a spanning tree rooted at the
# leader (only follower 0 hears the leader).  a_ij = 1: i receives from j.
_A = np.array([[0, 0, 0, 0],
               [1, 0, 0, 1],
               [0, 1, 0, 0],
               [0, 0, 1, 0]], dtype=float)
_b = np.array([1.0, 0.0, 0.0, 0.0])
_D = _A.sum(1) + _b
_H = np.diag(_D) - _A


def _Hmul(vec):
    return np.einsum("ij,bj->bi", _H, vec)


def _Hsolve(vec):
    return np.linalg.solve(_H, vec.T).T


def test_protocol_algebra_attitude_and_position():
    rng = np.random.default_rng(7)
    B, N = 3, 4
    assert np.allclose(_H @ np.ones(N), _b)              # H 1 = b (L 1 = 0)

    # Attitude, compact corrected (23): u1 + d1hat = H^-1 (b dw0 - K1 - R1),
    # with K1 = sum_j k_j(...) and R1 = W(s1) + m3 [s1]^a3 + rho1 sign(s1).
    dw0 = rng.uniform(-1, 1, (B, 1))
    d1, d1hat, K1, R1 = (rng.normal(size=(B, N)) for _ in range(4))
    r1 = _b * dw0 - K1 - R1
    u1 = _Hsolve(r1) - d1hat
    # s1dot = H(u1 + d1) - b dw0 + K1 with e1 = H theta_tilde, e2 = H omega_tilde:
    s1dot = _Hmul(u1 + d1) - _b * dw0 + K1
    np.testing.assert_allclose(s1dot, -R1 + _Hmul(d1 - d1hat), atol=1e-12)
    # Element-wise form: neighbours share u_j1 + d1hat_j.
    elem = -d1hat + (np.einsum("ij,bj->bi", _A, u1 + d1hat) + r1) / _D
    np.testing.assert_allclose(elem, u1, atol=1e-12)
    literal23 = -d1hat + (np.einsum("ij,bj->bi", _A, u1) + r1) / _D   # shares u_j1 only
    assert np.max(np.abs(literal23 - u1)) > 1e-3
    # Built from x1, x2 (= -theta_tilde, -omega_tilde) the same law pushes s
    # away: s1dot = +R1 + 2 K1 - H dtilde.
    s1dot_x = _b * dw0 - _Hmul(u1 + d1) + K1
    np.testing.assert_allclose(s1dot_x, R1 + 2 * K1 - _Hmul(d1 - d1hat), atol=1e-12)

    # Position, corrected (26), two groupings of the same law.
    xs = rng.uniform(-1, 1, (B, N, 5))
    w0 = rng.uniform(0.2, 1.0, (B, 1))
    dw0, ddw0, v0, dv0 = (rng.uniform(-1, 1, (B, 1)) for _ in range(4))
    d2, d2hat, K2, R2 = (rng.normal(size=(B, N)) for _ in range(4))
    F = wt.x5_drift(xs, w0, dw0, ddw0, v0, dv0)      # contains -w0 dv0
    G = F + w0 * dv0                                  # drift without the leader acceleration
    # (A) w = u2 + d2hat + F/w0 = H^-1 ( -(K2 + R2)/w0 )
    w = _Hsolve(-(K2 + R2) / w0)
    u2_A = w - d2hat - F / w0
    # (B) w' = u2 + d2hat + G/w0 = H^-1 ( b dv0 - (K2 + R2)/w0 )   (b_i dv0 NOT / w0)
    wp = _Hsolve(_b * dv0 - (K2 + R2) / w0)
    u2_B = wp - d2hat - G / w0
    np.testing.assert_allclose(u2_A, u2_B, atol=1e-12)
    np.testing.assert_allclose(wp, w + dv0, atol=1e-12)
    # Element-wise forms.
    np.testing.assert_allclose(
        (np.einsum("ij,bj->bi", _A, w) - (K2 + R2) / w0) / _D, w, atol=1e-12)
    np.testing.assert_allclose(
        (np.einsum("ij,bj->bi", _A, wp) + _b * dv0 - (K2 + R2) / w0) / _D, wp, atol=1e-12)
    # Closed loop: s2dot = H(F + w0 (u2 + d2)) + K2 = -R2 + w0 H dtilde2.
    s2dot = _Hmul(F + w0 * (u2_A + d2)) + K2
    np.testing.assert_allclose(s2dot, -R2 + w0 * _Hmul(d2 - d2hat), atol=1e-12)
    # Printed (26) divides b_i dv0 by w0 -- a different (wrong) input.
    wp_printed = _Hsolve(_b * dv0 / w0 - (K2 + R2) / w0)
    assert np.max(np.abs(wp_printed - d2hat - G / w0 - u2_A)) > 1e-3
