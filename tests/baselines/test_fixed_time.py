"""Tests of baselines/fixed_time.py: sig, the observer (5)/(6)/(20)/(21), its
discrete-time rate condition, the reaching-law helpers and Theorem 2's bound."""
import copy
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import erf

from baselines.fixed_time import (
    FixedTimeObserver,
    observer_injection,
    observer_slope_bound,
    sig,
    surface_integrand,
    theorem2_bound,
    theorem2_phases,
    var_exp_power,
    variable_gain_reaching,
)
from baselines.params import ObserverParams, SurfaceParams

RNG = np.random.default_rng(1234)


# --------------------------------------------------------------------------- sig / var_exp_power
def test_sig_values():
    assert sig(-8.0, 1.0 / 3.0) == pytest.approx(-2.0)
    assert sig(4.0, 0.5) == pytest.approx(2.0)
    assert sig(0.0, 0.5) == 0.0
    assert sig(0.0, 1.3) == 0.0
    x = np.array([-2.0, 0.0, 3.0])
    np.testing.assert_allclose(sig(x, np.array([2.0, 0.7, 1.0])), [-4.0, 0.0, 3.0])
    # broadcasting of an exponent array over a batch
    assert sig(np.ones((2, 3, 4)), np.array([0.5, 1.0, 1.5, 2.0])).shape == (2, 3, 4)


def test_var_exp_power_values():
    g1, g2 = 1.0, 0.2
    assert var_exp_power(0.5, g1, g2) == pytest.approx(0.5 ** 0.8)
    assert var_exp_power(-0.5, g1, g2) == pytest.approx(-(0.5 ** 0.8))
    assert var_exp_power(2.0, g1, g2) == pytest.approx(2.0 ** 1.2)
    assert var_exp_power(-3.0, g1, g2) == pytest.approx(-(3.0 ** 1.2))
    assert var_exp_power(1.0, g1, g2) == 1.0 and var_exp_power(-1.0, g1, g2) == -1.0
    assert var_exp_power(0.0, g1, g2) == 0.0
    # continuous across the exponent switch at |x| = 1
    assert abs(var_exp_power(1 + 1e-9, g1, g2) - var_exp_power(1 - 1e-9, g1, g2)) < 1e-8


@pytest.mark.parametrize(
    "fn",
    [
        lambda x: sig(x, 0.6),
        lambda x: sig(x, 1.7),
        lambda x: var_exp_power(x, 1.0, 0.2),
        lambda x: observer_injection(x, ObserverParams.default(0.5)),
        lambda x: variable_gain_reaching(x, 1.0, 0.5, 1.0, 0.2),
    ],
)
def test_odd_symmetry(fn):
    x = RNG.normal(scale=2.0, size=(4, 5))
    np.testing.assert_allclose(fn(-x), -fn(x), rtol=1e-13, atol=0)
    assert np.all(np.sign(fn(x)) == np.sign(x))


# --------------------------------------------------------------------------- injection
def test_observer_injection_formula_and_per_channel():
    pa = ObserverParams(0.75, 0.5, 0.4, 0.1, 1.0, 0.2, 1.2)
    pb = ObserverParams(0.45, 0.3, 0.2, 0.2, 0.9, 0.3, 1.5)
    z = RNG.normal(scale=1.5, size=(2, 3, 2))

    def manual(z, p):
        ex = np.where(np.abs(z) >= 1, p.gamma1 + p.gamma2, p.gamma1 - p.gamma2)
        return (p.l1 * erf(z / p.eps) + p.l2 * np.abs(z) ** ex * np.sign(z)
                + p.l3 * np.abs(z) ** p.gamma3 * np.sign(z))

    got = observer_injection(z, [pa, pb])
    np.testing.assert_allclose(got[..., 0], manual(z[..., 0], pa))
    np.testing.assert_allclose(got[..., 1], manual(z[..., 1], pb))
    np.testing.assert_allclose(observer_injection(z, pa), manual(z, pa))


def test_erf_is_the_corrected_lemma4():
    # Lemma 4 as printed uses e^{-2t^2}; the observer must use the standard e^{-t^2}.
    standard = 2 / math.sqrt(math.pi) * quad(lambda t: math.exp(-t * t), 0, 1)[0]
    printed = 2 / math.sqrt(math.pi) * quad(lambda t: math.exp(-2 * t * t), 0, 1)[0]
    p = ObserverParams(1.0, 1e-12, 1e-12, 1.0, 1.0, 0.2, 1.2)
    assert observer_injection(1.0, p) == pytest.approx(standard, abs=1e-9)
    assert abs(observer_injection(1.0, p) - printed) > 0.1
    # slope at 0 is 2 l1/(sqrt(pi) eps), which check_rate relies on
    p2 = ObserverParams(0.8, 1e-12, 1e-12, 0.1, 1.0, 0.2, 1.2)
    h = 1e-6
    slope = (observer_injection(h, p2) - observer_injection(-h, p2)) / (2 * h)
    assert slope == pytest.approx(2 * 0.8 / (math.sqrt(math.pi) * 0.1), rel=1e-5)


def test_lemma5_corrected_chain():
    x = np.linspace(-5, 5, 2001)
    for phi in (0.05, 0.3, 2.0):
        a, b = x * np.tanh(x / phi), x * erf(x / phi)
        assert np.all(a <= b + 1e-15) and np.all(b <= np.abs(x) + 1e-15)


# --------------------------------------------------------------------------- observer dynamics
def _exact_increment(t0, t1, phi, amp=0.4, w=0.5, off=0.2):
    return -amp / w * (np.cos(w * t1 + phi) - np.cos(w * t0 + phi)) + off * (t1 - t0)


def test_observer_tracks_sinusoid_batch():
    B, N, c, dt = 2, 3, 2, 0.01
    phi = RNG.uniform(0, 2 * np.pi, size=(B, N, c))
    d = lambda t: 0.4 * np.sin(0.5 * t + phi) + 0.2  # noqa: E731
    obs = FixedTimeObserver([ObserverParams.default(0.6), ObserverParams(1.0, 1.0, 1.0, 0.1, 1.0, 0.2, 1.2)], dt=dt)
    u = RNG.normal(size=(B, N, c))  # random but fixed input
    y = RNG.normal(size=(B, N, c))
    obs.reset(y)
    assert np.all(obs.estimate(y) == 0.0)  # z = 0 at start
    worst = 0.0
    for k in range(int(6.0 / dt)):
        t = k * dt
        d_hat = obs.update(y, u, dt)
        assert d_hat.shape == (B, N, c)
        if t >= 2.0:
            worst = max(worst, float(np.max(np.abs(d(t) - d_hat))))
        y = y + dt * u + _exact_increment(t, t + dt, phi)  # plant y' = u + d, exact between samples
    assert worst < 0.05 * 0.6, worst


def test_observer_constant_disturbance_scalar():
    dt, dist = 0.01, 0.3
    obs = FixedTimeObserver(ObserverParams.default(0.5))
    y, u = 0.7, -0.25
    obs.reset(y)
    for _ in range(int(2.0 / dt)):
        d_hat = obs.update(y, u, dt)
        y = y + dt * (u + dist)
    assert abs(float(d_hat) - dist) < 1e-3
    assert np.ndim(obs.sigma) == 0


def test_observer_state_semantics():
    obs = FixedTimeObserver(ObserverParams.default(0.5))
    with pytest.raises(RuntimeError):
        obs.estimate(np.zeros(3))
    obs.reset(np.zeros((2, 3, 2)))
    s0 = obs.sigma.copy()
    obs.estimate(np.ones((2, 3, 2)))
    np.testing.assert_array_equal(obs.sigma, s0)  # estimate does not change the state
    clone = obs.copy()
    d_hat = obs.update(np.ones((2, 3, 2)), 0.0, 0.01)
    np.testing.assert_array_equal(clone.sigma, s0)  # the clone is independent
    np.testing.assert_allclose(obs.sigma, s0 + 0.01 * d_hat)  # sigma' = u + d_hat, ZOH Euler
    # copy.deepcopy also works and the reset mask only touches selected envs
    other = copy.deepcopy(obs)
    mask = np.array([True, False])
    other.reset(np.full((2, 3, 2), 5.0), mask=mask)
    assert np.all(other.sigma[0] == 5.0)
    np.testing.assert_array_equal(other.sigma[1], obs.sigma[1])


def test_observer_channel_mismatch():
    obs = FixedTimeObserver([ObserverParams.default(0.5), ObserverParams.default(0.3)])
    assert obs.n_channels == 2
    with pytest.raises(ValueError, match="2 channels"):
        obs.reset(np.zeros((2, 3, 3)))


def test_check_rate_rejects_large_dt():
    p = ObserverParams.default(0.5)
    obs = FixedTimeObserver(p)
    L = float(observer_slope_bound(p))
    assert L == pytest.approx(2 * p.l1 / (math.sqrt(math.pi) * p.eps) + p.l2 * 1.2 + p.l3 * 1.2)
    band = obs.check_rate(0.01)
    assert 0 <= band < 1e-9  # the fractional term's chattering band is negligible at 100 Hz
    with pytest.raises(ValueError, match=r"dt \* L = 0.5 \* .* >= 2"):
        obs.check_rate(0.5)
    with pytest.raises(ValueError, match="channel 1"):
        FixedTimeObserver([p, ObserverParams(5.0, 1.0, 1.0, 0.01, 1.0, 0.2, 1.2)], dt=0.01)
    obs.reset(0.0)
    with pytest.raises(ValueError):
        obs.update(0.0, 0.0, 0.5)


@pytest.mark.parametrize("factor, converges", [(0.9, True), (1.1, False)])
def test_rate_condition_is_tight(factor, converges):
    # Essentially erf-only observer: the Euler error map z -> z - dt*d_hat(z) has slope
    # 1 - dt*2 l1/(sqrt(pi) eps) at 0, so dt = 2/L is the stability boundary.
    p = ObserverParams(1.0, 1e-6, 1e-6, 0.1, 1.0, 0.2, 1.2)
    dt = factor * 2.0 / float(observer_slope_bound(p))
    z = 1e-2
    for _ in range(3000):
        z = z - dt * observer_injection(z, p)  # d = 0, exact plant: z_{k+1} = z_k - dt d_hat(z_k)
    assert (abs(z) < 1e-6) == converges


# --------------------------------------------------------------------------- protocol helpers
def test_variable_gain_reaching_formula():
    s = np.array([-2.0, -0.3, 0.0, 0.4, 1.0, 3.0])
    a1, a2, b1, b2 = 1.2, 0.7, 1.0, 0.2
    ex = np.where(np.abs(s) >= 1, b1 + b2, b1 - b2)
    want = (a1 + a2 * np.exp(-np.abs(s))) * np.abs(s) ** ex * np.sign(s)
    np.testing.assert_allclose(variable_gain_reaching(s, a1, a2, b1, b2), want)


def test_surface_integrand_forms():
    sp = SurfaceParams.homogeneous(3, bandwidth=1.5)
    e = RNG.normal(size=(2, 3, 3))
    got = surface_integrand(e, sp.k, sp.p, sp.q)
    assert got.shape == (2, 3)
    want = sum(sp.k[j] * (sig(e[..., j], sp.p[j]) + sig(e[..., j], sp.q[j])) for j in range(3))
    np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(surface_integrand([e[..., 0], e[..., 1], e[..., 2]], sp.k, sp.p, sp.q), want)
    # near |e| = 1 every term is ~ 2 k_j e_j (the linearisation used for the Hurwitz rule)
    one = np.array([1.0, 0.0, 0.0])
    assert surface_integrand(one, sp.k, sp.p, sp.q) == pytest.approx(2 * sp.k[0])
    with pytest.raises(ValueError):
        surface_integrand(np.zeros((2, 4)), sp.k, sp.p, sp.q)


def test_homogeneous_sliding_chain_settles_in_bounded_time():
    # On s = 0 the chain e' = (e2, -integrand) must settle in a time that barely
    # grows with the initial error (fixed-time), unlike a linear chain (log growth).
    sp = SurfaceParams.homogeneous(2, bandwidth=2.5)
    dirs = RNG.normal(size=(16, 2))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dt = 2e-3
    times = []
    for scale in (1.0, 100.0):
        e = dirs * scale
        hit = np.full(16, np.nan)
        for k in range(4000):
            e = e + dt * np.stack([e[:, 1], -surface_integrand(e, sp.k, sp.p, sp.q)], axis=-1)
            done = (np.linalg.norm(e, axis=1) < 1e-3) & np.isnan(hit)
            hit[done] = k * dt
        assert not np.any(np.isnan(hit))
        times.append(np.max(hit))
    assert times[1] < 1.6 * times[0], times


# --------------------------------------------------------------------------- Theorem 2
def test_theorem2_bound_positive_and_monotone():
    base = dict(a1=1.0, a3=0.5, b1=1.0, b2=0.2, b3=1.2, n=3)
    t = theorem2_bound(**base)
    assert math.isfinite(t) and t > 0
    assert theorem2_bound(**{**base, "a1": 2.0}) < t
    assert theorem2_bound(**{**base, "a3": 1.0}) < t
    ph = theorem2_phases(**base)
    assert ph.abar1 == pytest.approx(2 * 0.5 * 3 ** -1.2)  # errata: driven by a3, N^{-b3}
    assert ph.abar2 == pytest.approx(2 * 1.0 * 3 ** (0.2 - 1.0))
    assert ph.t0 == pytest.approx(t)
    tight = theorem2_bound(**base, a2=0.5, form="tight")
    assert 0 < tight < t
    # with n = 1 and a2 = 0 the two forms coincide
    one = {**base, "n": 1}
    assert theorem2_bound(**one, form="tight") == pytest.approx(theorem2_bound(**one))
    with pytest.raises(ValueError):
        theorem2_bound(**{**base, "b3": 1.0})
    with pytest.raises(ValueError):
        theorem2_bound(**{**base, "b2": 1.0})


def test_theorem2_tight_bound_holds_in_simulation():
    # s' = -W(s) - a3 sig(s, b3) (rho0 dominating H d_tilde), n = 3 from ||s|| = 50.
    a1, a2, a3, b1, b2, b3, n = 1.0, 0.5, 0.5, 1.0, 0.2, 1.2, 3
    bound = theorem2_bound(a1, a3, b1, b2, b3, n, a2=a2, form="tight")
    s = RNG.normal(size=(8, n))
    s *= 50.0 / np.linalg.norm(s, axis=1, keepdims=True)
    dt, t = 1e-3, 0.0
    reached = np.zeros(8, bool)
    while t < bound and not reached.all():
        s = s - dt * (variable_gain_reaching(s, a1, a2, b1, b2) + a3 * sig(s, b3))
        t += dt
        reached |= np.linalg.norm(s, axis=1) < 1e-6
    assert reached.all(), (t, bound)
