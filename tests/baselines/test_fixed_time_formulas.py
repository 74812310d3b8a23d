"""Closed forms and contracts of baselines/fixed_time.py, each value computed here by hand:
Theorem 2's two phases in both forms, the rate condition's bound, band and messages, the
slope bound beyond |z| = 1, the observer's state handling and the input checks."""
import math

import numpy as np
import pytest

from baselines.fixed_time import (
    FixedTimeObserver,
    observer_injection,
    observer_slope_bound,
    surface_integrand,
    theorem2_bound,
    theorem2_phases,
)
from baselines.params import ObserverParams

PA = ObserverParams(0.75, 0.5, 0.4, 0.1, 1.0, 0.2, 1.2)
PB = ObserverParams(0.45, 0.3, 0.2, 0.2, 0.9, 0.3, 1.5)


def _L(p, z_max=1.0):
    zm = max(1.0, z_max)
    return (2 * p.l1 / (math.sqrt(math.pi) * p.eps) + p.l2 * (p.gamma1 + p.gamma2) * zm ** (p.gamma1 + p.gamma2 - 1)
            + p.l3 * p.gamma3 * zm ** (p.gamma3 - 1))


# --------------------------------------------------------------------------- Theorem 2
@pytest.mark.parametrize("n", [1, 3, 7])
def test_theorem2_phases_errata_and_tight_by_hand(n):
    a1, a2, a3, b1, b2, b3 = 1.3, 0.7, 0.9, 1.0, 0.25, 1.4
    e = theorem2_phases(a1, a3, b1, b2, b3, n, a2=a2)
    ab1, ab2 = 2 * a3 * n ** (-b3), 2 * a1 * n ** (b2 - b1)
    assert e.abar1 == pytest.approx(ab1, rel=1e-14) and e.abar2 == pytest.approx(ab2, rel=1e-14)
    assert e.t1 == pytest.approx(2 / (ab1 * (b3 - 1)), rel=1e-14)
    assert e.t2 == pytest.approx(2 / (ab2 * (1 - b1 + b2)), rel=1e-14)
    t = theorem2_phases(a1, a3, b1, b2, b3, n, a2=a2, form="tight")
    tb1, tb2 = 2 * a3 * n ** ((1 - b3) / 2), 2 * (a1 + a2 / math.e)
    assert t.abar1 == pytest.approx(tb1, rel=1e-14) and t.abar2 == pytest.approx(tb2, rel=1e-14)
    assert t.t1 == pytest.approx(2 / (tb1 * (b3 - 1)), rel=1e-14)
    assert t.t2 == pytest.approx(2 / (tb2 * (1 - b1 + b2)), rel=1e-14)
    assert t.t0 == pytest.approx(t.t1 + t.t2, rel=1e-14)
    # theorem2_bound passes a2 on (the tight form depends on it) and defaults it to 0
    assert theorem2_bound(a1, a3, b1, b2, b3, n, a2=a2, form="tight") == pytest.approx(t.t0, rel=1e-14)
    t0 = theorem2_phases(a1, a3, b1, b2, b3, n, form="tight")
    assert t0.abar2 == pytest.approx(2 * a1, rel=1e-14)


@pytest.mark.parametrize("kw, message", [
    (dict(n=0), "theorem2_bound: n = 0 must be >= 1"),
    (dict(a1=0.0), "theorem2_bound: need a1 > 0, a3 > 0, a2 >= 0, got a1=0, a2=0, a3=1"),
    (dict(a3=0.0), "theorem2_bound: need a1 > 0, a3 > 0, a2 >= 0, got a1=1, a2=0, a3=0"),
    (dict(a2=-0.1), "theorem2_bound: need a1 > 0, a3 > 0, a2 >= 0, got a1=1, a2=-0.1, a3=1"),
    (dict(b1=1.5, b2=0.5), "theorem2_bound: need b3 > 1 and 0 < b1 - b2 < 1, got b1=1.5, b2=0.5, b3=1.2"),
    (dict(b1=2.0, b2=0.5), "theorem2_bound: need b3 > 1 and 0 < b1 - b2 < 1, got b1=2, b2=0.5, b3=1.2"),
    (dict(b3=1.0), "theorem2_bound: need b3 > 1 and 0 < b1 - b2 < 1, got b1=1, b2=0.2, b3=1"),
    (dict(form="loose"), "theorem2_bound: form must be 'errata' or 'tight', got 'loose'"),
])
def test_theorem2_rejects_bad_constants_naming_them(kw, message):
    args = dict(a1=1.0, a3=1.0, b1=1.0, b2=0.2, b3=1.2, n=3)
    args.update(kw)
    with pytest.raises(ValueError) as exc:
        theorem2_phases(**args)
    assert str(exc.value) == message


# --------------------------------------------------------------------------- slope bound
@pytest.mark.parametrize("z_max", [0.5, 1.0, 2.0, 7.0])
def test_slope_bound_beyond_one_by_hand(z_max):
    assert observer_slope_bound(PB, z_max) == pytest.approx(_L(PB, z_max), rel=1e-14)
    np.testing.assert_allclose(observer_slope_bound((PA, PB), z_max), [_L(PA, z_max), _L(PB, z_max)], rtol=1e-14)
    assert FixedTimeObserver(PB).rate_gain() == pytest.approx(_L(PB), rel=1e-14)


def test_injection_from_a_dict_equals_the_params():
    z = np.linspace(-3, 3, 13)
    d = {n: getattr(PB, n) for n in ObserverParams._NAMES}
    np.testing.assert_array_equal(observer_injection(z, d), observer_injection(z, PB))
    two = {n: [getattr(PA, n), getattr(PB, n)] for n in ObserverParams._NAMES}
    zz = np.stack([z, -z], axis=-1)
    np.testing.assert_array_equal(observer_injection(zz, two), observer_injection(zz, (PA, PB)))


@pytest.mark.parametrize("bad", [[], [PA, "x"], ("x", PA), 3.0])
def test_injection_rejects_other_params(bad):
    with pytest.raises(TypeError) as exc:
        observer_injection(np.zeros(2), bad)
    assert str(exc.value).startswith("observer params must be an ObserverParams, a sequence of ObserverParams "
                                     "(one per channel, last axis) or a dict with keys")
    assert str(exc.value).endswith(f"got {type(bad).__name__}")


# --------------------------------------------------------------------------- rate condition
def test_band_by_hand_and_default_z_max():
    dt = 0.01
    obs = FixedTimeObserver(PB)
    a = PB.gamma1 - PB.gamma2
    prod = dt * _L(PB)
    band = (dt * PB.l2 * a / (2 - prod)) ** (1 / (1 - a))
    assert obs.check_rate(dt) == pytest.approx(band, rel=1e-13)
    assert obs.check_rate(dt, z_max=1.0) == pytest.approx(band, rel=1e-13)
    two = FixedTimeObserver((PA, PB))
    aa = PA.gamma1 - PA.gamma2
    np.testing.assert_allclose(two.check_rate(dt), [(dt * PA.l2 * aa / (2 - dt * _L(PA))) ** (1 / (1 - aa)), band], rtol=1e-13)


def test_rate_limit_is_inclusive_at_two():
    obs = FixedTimeObserver(PB)
    L = _L(PB)
    dt = 2.0 / L
    while dt * L < 2.0:  # the smallest dt with dt * L >= 2 in floating point
        dt = np.nextafter(dt, np.inf)
    with pytest.raises(ValueError, match="discrete-time observer unstable"):
        obs.check_rate(dt)
    obs.check_rate(np.nextafter(dt, 0.0))  # just below: stable
    with pytest.raises(ValueError, match="discrete-time observer unstable"):
        obs.check_rate(2.5 / L)  # between 2 and 3


def test_rate_error_message_in_full():
    dt = 1.0
    L = _L(PB)
    with pytest.raises(ValueError) as exc:
        FixedTimeObserver(PB).check_rate(dt)
    erf_part = 2 * PB.l1 / (math.sqrt(math.pi) * PB.eps)
    assert str(exc.value) == (
        f"FixedTimeObserver: discrete-time observer unstable: dt * L = {dt:g} * {L:.6g} = {dt * L:.6g} >= 2, "
        f"where L = 2*l1/(sqrt(pi)*eps) + l2*(g1+g2) + l3*g3 (erf part 2*{PB.l1:g}/(sqrt(pi)*{PB.eps:g}) = "
        f"{erf_part:.6g}); need dt < {2.0 / L:.6g} s or a larger eps / smaller gains")
    # per channel: the failing channel is named, with its own l1 and eps
    fast = ObserverParams(2.0, 0.5, 0.4, 0.01, 1.0, 0.2, 1.2)
    with pytest.raises(ValueError) as exc:
        FixedTimeObserver((PB, fast)).check_rate(0.01)
    Lf = _L(fast)
    assert str(exc.value).startswith(f"FixedTimeObserver: discrete-time observer unstable (channel 1): dt * L = 0.01 * "
                                     f"{Lf:.6g}")
    assert f"(erf part 2*2/(sqrt(pi)*0.01) = {2 * 2.0 / (math.sqrt(math.pi) * 0.01):.6g})" in str(exc.value)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("inf"), float("nan")])
def test_rate_rejects_a_bad_step(dt):
    with pytest.raises(ValueError) as exc:
        FixedTimeObserver(PB).check_rate(dt)
    assert str(exc.value) == f"FixedTimeObserver.check_rate: dt = {dt!r} must be finite and > 0"


def test_update_checks_the_rate_once_per_new_step(monkeypatch):
    obs = FixedTimeObserver(PB)
    calls = []
    real = obs.check_rate
    monkeypatch.setattr(obs, "check_rate", lambda dt, z_max=1.0: calls.append((dt, z_max)) or real(dt, z_max))
    obs.reset(np.zeros(3))
    for _ in range(3):
        obs.update(np.ones(3), np.zeros(3), 0.01)
    assert calls == [(0.01, 1.0)]
    obs.update(np.ones(3), np.zeros(3), 0.02)
    assert calls == [(0.01, 1.0), (0.02, 1.0)]
    obs.update(np.ones(3), np.zeros(3), 0.02)
    assert calls == [(0.01, 1.0), (0.02, 1.0)]
    real(0.03, z_max=3.0)  # a bound for another |z| range does not count as the checked step
    obs.update(np.ones(3), np.zeros(3), 0.03)
    assert calls == [(0.01, 1.0), (0.02, 1.0), (0.03, 1.0)]


def test_estimate_before_reset_is_refused():
    with pytest.raises(RuntimeError) as exc:
        FixedTimeObserver(PB).estimate(np.zeros(2))
    assert str(exc.value) == "FixedTimeObserver: call reset(y0) before estimate/update"


# --------------------------------------------------------------------------- observer state
def test_observer_rejects_empty_or_foreign_params():
    for bad in ((), [PA, 1.0]):
        with pytest.raises(TypeError) as exc:
            FixedTimeObserver(bad)
        assert str(exc.value) == "FixedTimeObserver: params must be an ObserverParams or a sequence of them"


def test_reset_copies_converts_and_replaces():
    obs = FixedTimeObserver((PA, PB))
    y0 = np.array([1.0, 2.0])  # one agent: a 1-D y with the two channels is accepted
    obs.reset(y0)
    y0[0] = 99.0
    np.testing.assert_array_equal(obs.sigma, [1.0, 2.0])  # a copy, not a view
    obs.reset(np.array([[3, 4], [5, 6]]))  # a second full reset replaces the state
    assert obs.sigma.dtype == np.float64
    np.testing.assert_array_equal(obs.sigma, [[3.0, 4.0], [5.0, 6.0]])
    # a mask of the full shape, and a mask of the leading shape
    obs.reset(np.full((2, 2), 7.0), mask=np.array([[True, False], [False, True]]))
    np.testing.assert_array_equal(obs.sigma, [[7.0, 4.0], [5.0, 7.0]])
    obs.reset(np.full((2, 2), 8.0), mask=np.array([False, True]))
    np.testing.assert_array_equal(obs.sigma, [[7.0, 4.0], [8.0, 8.0]])
    with pytest.raises(ValueError) as exc:
        obs.reset(np.zeros(3))
    assert str(exc.value) == "FixedTimeObserver: y0 must have 2 channels on its last axis, got shape (3,)"
    with pytest.raises(ValueError) as exc:
        obs.estimate(np.zeros((2, 3)))
    assert str(exc.value) == "FixedTimeObserver: y must have 2 channels on its last axis, got shape (2, 3)"


def test_mask_before_a_full_reset_is_refused():
    with pytest.raises(ValueError) as exc:
        FixedTimeObserver(PB).reset(np.zeros(2), mask=np.array([True, False]))
    assert str(exc.value) == "FixedTimeObserver.reset: a mask needs a previous full reset"


# --------------------------------------------------------------------------- surface integrand
@pytest.mark.parametrize("e, k", [
    (np.zeros((4, 3)), (1.0, 2.0)),            # chain of 3, gains of 2
    (np.zeros((4, 3)), np.ones((3, 1))),       # gains not a vector
    (np.float64(1.0), (1.0,)),                 # no chain axis
])
def test_surface_integrand_shape_errors_name_the_shapes(e, k):
    with pytest.raises(ValueError) as exc:
        surface_integrand(e, k, 0.5, 1.5)
    kk = np.asarray(k, dtype=float)
    assert str(exc.value) == (f"surface_integrand: chain length mismatch, e shape {np.shape(e)}, k {kk.shape}, "
                              f"p (), q ()")


def test_surface_integrand_accepts_scalar_and_matching_gains():
    e = np.array([[0.5, -2.0, 1.0]])
    out = surface_integrand(e, (1.0, 2.0, 3.0), (0.5, 0.6, 0.7), 1.5)
    by_hand = sum(kj * (np.sign(x) * abs(x) ** pj + np.sign(x) * abs(x) ** 1.5)
                  for kj, pj, x in zip((1.0, 2.0, 3.0), (0.5, 0.6, 0.7), e[0]))
    assert out.shape == (1,) and out[0] == pytest.approx(by_hand, rel=1e-14)


def test_rate_gain_passes_its_range_on_and_copy_is_independent():
    obs = FixedTimeObserver(PB)
    assert obs.rate_gain(2.0) == pytest.approx(_L(PB, 2.0), rel=1e-14)
    assert obs.rate_gain(2.0) > obs.rate_gain()
    obs.reset(np.array([1.0, 2.0]))
    twin = obs.copy()
    obs.sigma[...] = 5.0  # the compiled policy paths write sigma in place
    np.testing.assert_array_equal(twin.sigma, [1.0, 2.0])
