"""The simulated dynamics against references written here from the paper's equations,
not from ``ftform_env.dynamics``: a bug made the same way in the NumPy path and the
compiled kernels fails these.

* WMR follower, unicycle with dynamic extension (eq 14):
  ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω, ω̇ = u1 + d1, v̇ = u2 + d2.
* Virtual leader (eq 15): ẋ0 = v0 cos θ0, ẏ0 = v0 sin θ0, θ̇0 = ω0(t), with the varying
  reference's documented ω0(t), v0(t).
* HMAS follower (eq 1): q̇_k = q_{k+1}, q̇_m = u + d.

Closed forms: zero input from (ω, v) ≠ 0 traces an arc of radius v/ω; a constant input
makes (θ, ω, v) and the whole integrator chain polynomials in t (which RK4 integrates
exactly up to degree 4).  Each check runs on both backends.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ftform_env import kernels
from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.hmas import HMASBatch
from ftform_env.references import VaryingReference
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch

BACKENDS = ["numpy"] + (["numba"] if kernels.available() else [])


def _core(cls, backend, initial=None, seed=0, **options):
    cfg = (WMRConfig if cls is WMRBatch else HMASConfig).from_options(**options)
    with kernels.use(backend):
        core = cls(cfg, batch=1)
    assert core.backend == backend
    core.reset(None, [spawn_streams(seed)], None if initial is None else [initial])
    return core


def _unicycle(t, y, u, d):
    """Eq (14) for one follower y = [x, y, θ, ω, v]."""
    _, _, th, w, v = y
    return [v * math.cos(th), v * math.sin(th), w, u[0] + d[0], u[1] + d[1]]


def _varying_rates(ref, t):
    """ω0(t), v0(t) of VaryingReference as its docstring defines them."""
    w0 = ref.omega_mean + ref.omega_amp * math.sin(ref.omega_freq * t)
    v0 = ref.speed_mean + ref.speed_amp * math.sin(ref.speed_freq * t + math.pi / 3)
    return w0, v0


def _wmr_and_leader(t, y, u, dist, ref, n):
    out = []
    d = dist(t)
    for i in range(n):
        out += _unicycle(t, y[5 * i:5 * i + 5], u[i], d[i])
    x0, y0, th0 = y[5 * n:]
    w0, v0 = _varying_rates(ref, t)
    return out + [v0 * math.cos(th0), v0 * math.sin(th0), w0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_wmr_matches_the_paper_unicycle_under_varying_reference_and_disturbance(backend):
    ref = VaryingReference()
    core = _core(WMRBatch, backend, seed=4, reference=ref, disturbance="multisine", substeps=2, max_cycles=400)
    n = core.n
    rng = np.random.default_rng(0)
    y = np.concatenate([core.x[0].ravel(), core.leader[0]])
    scale = np.array([core.config.max_angular_accel, core.config.max_linear_accel])
    worst = 0.0
    for k in range(150):
        a = rng.uniform(-0.2, 0.2, (n, 2))
        u = a * scale  # held over the control period
        dist = lambda t: core.disturbance.evaluate(core._dist, np.array([t]))[0]  # noqa: E731  (the input d(t))
        t0 = k * core.config.dt
        sol = solve_ivp(_wmr_and_leader, (t0, t0 + core.config.dt), y, args=(u, dist, ref, n), method="DOP853",
                        rtol=1e-12, atol=1e-13)
        y = sol.y[:, -1]
        core.step(a[None])
        got = np.concatenate([core.x[0].ravel(), core.leader[0]])
        worst = max(worst, float(np.max(np.abs(got - y))))
    # measured: 2.8e-13 (RK4, h = 5 ms, 1.5 s); a sign or RK4-weight error gives > 1e-6
    assert worst < 1e-12, worst
    assert np.ptp(core.x[0, :, 4]) > 0 or np.abs(core.x[0, :, 4]).max() > 0.01  # the robots did move


@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_input_traces_an_arc_of_radius_v_over_omega(backend):
    init = np.array([[0.3, -0.2, 0.4, 0.5, 0.2],
                     [-0.4, 0.1, -1.0, -0.8, 0.1],
                     [0.0, 0.5, 2.0, 1.2, -0.15]])
    core = _core(WMRBatch, backend, initial=init, disturbance="none", reference="circle", max_cycles=600)
    x0, y0, th0, w, v = init.T
    cx, cy = x0 - (v / w) * np.sin(th0), y0 + (v / w) * np.cos(th0)
    a = np.zeros((1, 3, 2))
    for k in range(1, 301):
        core.step(a)
        t = k * core.config.dt
        th = th0 + w * t
        want = np.stack([cx + (v / w) * np.sin(th), cy - (v / w) * np.cos(th), th, w, v], axis=1)
        np.testing.assert_allclose(core.x[0], want, rtol=0, atol=1e-9, err_msg=f"step {k}")
    radius = np.hypot(core.x[0, :, 0] - cx, core.x[0, :, 1] - cy)
    np.testing.assert_allclose(radius, np.abs(v / w), rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_constant_input_gives_polynomial_heading_and_rates(backend):
    init = np.array([[0.3, -0.2, 0.4, 0.5, 0.2],
                     [-0.4, 0.1, -1.0, -0.8, 0.1],
                     [0.0, 0.5, 2.0, 1.2, -0.15]])
    core = _core(WMRBatch, backend, initial=init, disturbance="none", reference="circle", max_cycles=600)
    a = np.array([[[0.3, -0.2], [-0.5, 0.1], [0.05, 0.4]]])
    u = a[0] * np.array([core.config.max_angular_accel, core.config.max_linear_accel])
    for k in range(1, 101):
        core.step(a)
    t = 100 * core.config.dt
    th0, w0, v0 = init[:, 2], init[:, 3], init[:, 4]
    np.testing.assert_allclose(core.x[0, :, 3], w0 + u[:, 0] * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.x[0, :, 4], v0 + u[:, 1] * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.x[0, :, 2], th0 + w0 * t + 0.5 * u[:, 0] * t * t, rtol=0, atol=1e-12)
    # positions: the Fresnel-type integrals by quadrature of the closed-form θ(t), v(t)
    from scipy.integrate import quad

    for i in range(3):
        th = lambda s: th0[i] + w0[i] * s + 0.5 * u[i, 0] * s * s  # noqa: E731
        vv = lambda s: v0[i] + u[i, 1] * s  # noqa: E731
        xi = init[i, 0] + quad(lambda s: vv(s) * math.cos(th(s)), 0, t, epsabs=1e-13)[0]
        yi = init[i, 1] + quad(lambda s: vv(s) * math.sin(th(s)), 0, t, epsabs=1e-13)[0]
        np.testing.assert_allclose(core.x[0, i, :2], [xi, yi], rtol=0, atol=1e-9)


def _chain_poly(q0, u, t):
    """Integrator chain from q0 (m, dim) under a constant input u (dim,): exact q(t)."""
    m = q0.shape[0]
    out = np.zeros_like(q0)
    for k in range(m):
        for j in range(k, m):
            out[k] += q0[j] * t ** (j - k) / math.factorial(j - k)
        out[k] += u * t ** (m - k) / math.factorial(m - k)
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("order", [1, 3, 4])
def test_hmas_constant_input_gives_the_chain_polynomial(backend, order):
    rng = np.random.default_rng(order)
    init = rng.uniform(-1, 1, (3, order, 2))
    core = _core(HMASBatch, backend, initial=init, order=order, dim=2, disturbance="none", max_cycles=600)
    a = rng.uniform(-0.02, 0.02, (1, 3, 2))
    u = a[0] * core.config.max_input
    for _ in range(200):
        core.step(a)
    t = 200 * core.config.dt
    for i in range(3):
        np.testing.assert_allclose(core.q[0, i], _chain_poly(init[i], u[i], t), rtol=1e-12, atol=1e-11)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hmas_matches_the_paper_chain_under_disturbance(backend):
    core = _core(HMASBatch, backend, seed=2, order=3, dim=2, disturbance="multisine", substeps=2, max_cycles=400)
    rng = np.random.default_rng(1)
    m, dim, n = 3, 2, core.n

    def chain(t, y, u):
        q = y.reshape(n, m, dim)
        d = core.disturbance.evaluate(core._dist, np.array([t]))[0]
        dq = np.zeros_like(q)
        for k in range(m - 1):
            dq[:, k] = q[:, k + 1]
        dq[:, m - 1] = u + d
        return dq.ravel()

    y = core.q[0].ravel().copy()
    worst = 0.0
    for k in range(150):
        a = rng.uniform(-0.05, 0.05, (n, dim))
        t0 = k * core.config.dt
        y = solve_ivp(chain, (t0, t0 + core.config.dt), y, args=(a * core.config.max_input,), method="DOP853",
                      rtol=1e-12, atol=1e-13).y[:, -1]
        core.step(a[None])
        worst = max(worst, float(np.max(np.abs(core.q[0].ravel() - y))))
    # measured: 4.8e-13; a wrong chain link or RK4 weight gives > 1e-6
    assert worst < 2e-12, worst
