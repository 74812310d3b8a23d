"""Tests of baselines/params.py: every constraint rejected with its name, the
homogeneous surface builder, the defaults and the paper's printed list."""
import dataclasses
import re
import warnings
from math import comb

import numpy as np
import pytest

from baselines.params import (
    PAPER_PRINTED,
    HMASParams,
    ObserverParams,
    ParamsWarning,
    ReachingParams,
    SurfaceParams,
    WMRParams,
    homogeneous_exponents,
    paper_printed_violations,
    paper_printed_wmr_params,
)

OBS = dict(l1=0.75, l2=0.5, l3=0.5, eps=0.1, gamma1=1.0, gamma2=0.2, gamma3=1.2)
REACH = dict(a1=1.0, a2=0.5, a3=0.5, b1=1.0, b2=0.2, b3=1.2, rho=0.05)
SURF3 = SurfaceParams.homogeneous(3, bandwidth=1.5)


# --------------------------------------------------------------------------- ObserverParams
@pytest.mark.parametrize(
    "change, needle",
    [
        ({"l1": 0.0}, "l1 = 0 violates l1 > 0"),
        ({"l1": -1.0}, "l1 = -1 violates l1 > 0"),
        ({"l2": 0.0}, "l2 = 0 violates l2 > 0"),
        ({"l3": -0.1}, "l3 = -0.1 violates l3 > 0"),
        ({"eps": 0.0}, "eps = 0 violates eps > 0"),
        ({"gamma1": 0.5, "gamma2": 0.4}, "gamma1 + gamma2 = 0.9 violates gamma1 + gamma2 > 1"),
        ({"gamma1": 1.6, "gamma2": 0.4}, "gamma1 - gamma2 = 1.2 violates 0 < gamma1 - gamma2 < 1"),
        ({"gamma1": 1.0, "gamma2": 1.0}, "gamma1 - gamma2 = 0 violates 0 < gamma1 - gamma2 < 1"),
        ({"gamma3": 1.0}, "gamma3 = 1 violates gamma3 > 1"),
        ({"l1": float("nan")}, "l1 = nan violates l1 > 0"),
    ],
)
def test_observer_constraints(change, needle):
    with pytest.raises(ValueError, match="ObserverParams") as info:
        ObserverParams(**{**OBS, **change})
    assert needle in str(info.value)
    with pytest.warns(ParamsWarning, match=re.escape(needle)):
        p = ObserverParams(**{**OBS, **change}, validate=False)
    assert p.violations()


def test_observer_check_bound_and_default():
    p = ObserverParams(**OBS)
    assert p.check_bound(0.5) is p
    with pytest.raises(ValueError, match=r"l1 = 0.75 violates l1 > k_bar = 0.8"):
        p.check_bound(0.8)
    d = ObserverParams.default(0.5)
    assert (d.l1, d.l2, d.l3, d.eps, d.gamma1, d.gamma2, d.gamma3) == (0.75, 0.5, 0.5, 0.1, 1.0, 0.2, 1.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.l1 = 2.0
    with pytest.raises(TypeError):
        ObserverParams(**{**OBS, "l1": "big"})


# --------------------------------------------------------------------------- SurfaceParams
@pytest.mark.parametrize(
    "kpq, needle",
    [
        (((-1.0, 3.375, 2.25), SURF3.p, SURF3.q), "k_1 = -1 violates k_j > 0"),
        (((1.6875, 0.0, 2.25), SURF3.p, SURF3.q), "k_2 = 0 violates k_j > 0"),
        ((SURF3.k, (0.7, 0.78, 1.0), SURF3.q), "p_3 = 1 violates 0 < p_j < 1"),
        ((SURF3.k, (0.0, 0.78, 0.87), SURF3.q), "p_1 = 0 violates 0 < p_j < 1"),
        ((SURF3.k, SURF3.p, (1.3, 1.0, 1.08)), "q_2 = 1 violates q_j > 1"),
        ((SURF3.k, (0.53, 0.53, 0.53), SURF3.q), "p = (0.53, 0.53, 0.53) is not a homogeneous chain"),
        ((SURF3.k, SURF3.p, (1.3, 1.3, 1.3)), "q = (1.3, 1.3, 1.3) is not a homogeneous chain"),
        # p_m fixes kappa, but p_1 does not follow the Bhat-Bernstein rule
        ((SURF3.k, (0.71,) + SURF3.p[1:], SURF3.q), "p = (0.71, "),
        # 2k polynomial lambda^3 + 0.2 lambda^2 + 0.2 lambda + 20 is not Hurwitz
        (((10.0, 0.1, 0.1), SURF3.p, SURF3.q), "violates Hurwitz linearised sliding polynomial"),
        # 2k polynomial Hurwitz (2*1*1 > 1.5) but k polynomial not (1*1 < 1.5)
        (((1.5, 1.0, 1.0), SURF3.p, SURF3.q), "violates Hurwitz homogeneous-approximation polynomial"),
    ],
)
def test_surface_constraints(kpq, needle):
    k, p, q = kpq
    with pytest.raises(ValueError, match="SurfaceParams") as info:
        SurfaceParams(k, p, q)
    assert needle in str(info.value)
    with pytest.warns(ParamsWarning):
        SurfaceParams(k, p, q, validate=False)


def test_surface_structure_always_raises():
    with pytest.raises(ValueError, match="same length"):
        SurfaceParams((1.0, 2.0), (0.8,), (1.2, 1.1), validate=False)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
@pytest.mark.parametrize("lam", [0.5, 1.5, 3.0])
def test_homogeneous_builder(m, lam):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # must not even warn
        sp = SurfaceParams.homogeneous(m, bandwidth=lam)
    assert sp.m == m and not sp.violations()
    np.testing.assert_allclose(sp.k, [comb(m, j - 1) * lam ** (m - j + 1) / 2 for j in range(1, m + 1)])
    np.testing.assert_allclose(np.sort(sp.linear_poles(2).real), -lam, atol=1e-3 * lam)
    assert np.all(sp.linear_poles(1).real < 0)
    assert sp.kappa_p == pytest.approx(-0.1) and sp.kappa_q == pytest.approx(0.1)
    # Bhat-Bernstein rule: with weights r_j = 1 + (j-1) kappa, alpha_j r_j = r_m + kappa
    for kappa, alpha in ((-0.1, sp.p), (0.1, sp.q)):
        r = [1 + (j - 1) * kappa for j in range(1, m + 1)]
        np.testing.assert_allclose([a * rj for a, rj in zip(alpha, r)], r[-1] + kappa)
    assert all(0 < pj < 1 < qj for pj, qj in zip(sp.p, sp.q))


def test_homogeneous_builder_poles_and_kappa():
    sp = SurfaceParams.homogeneous(3, poles=(-1.0, -1.0 + 1.0j, -1.0 - 1.0j), kappa_p=-0.2, kappa_q=0.2)
    got = np.round(sp.linear_poles(2), 9)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex([-1.0, -1 - 1j, -1 + 1j]), atol=1e-8)
    assert sp.p[0] == pytest.approx(1 - 0.6) and sp.q[0] == pytest.approx(1 + 0.6)
    with pytest.raises(ValueError, match="kappa_p"):
        SurfaceParams.homogeneous(3, bandwidth=1.0, kappa_p=-0.5)  # -0.5 < -1/3: p_1 < 0
    with pytest.raises(ValueError, match="kappa_q"):
        SurfaceParams.homogeneous(3, bandwidth=1.0, kappa_q=-0.05)
    with pytest.raises(ValueError):
        SurfaceParams.homogeneous(3, bandwidth=1.0, poles=(-1, -1, -1))
    assert homogeneous_exponents(1, -0.4) == (0.6,)


def test_uniform_paper_exponents_rejected_for_m3():
    with pytest.raises(ValueError, match="not a homogeneous chain"):
        SurfaceParams(SURF3.k, (0.53,) * 3, (1.3,) * 3)
    # m = 1 has no chain: any 0 < p < 1 < q is homogeneous
    assert not SurfaceParams((1.0,), (0.53,), (1.3,)).violations()


# --------------------------------------------------------------------------- ReachingParams
@pytest.mark.parametrize(
    "change, needle",
    [
        ({"a1": 0.0}, "a1 = 0 violates a1 > 0"),
        ({"a2": -1.0}, "a2 = -1 violates a2 > 0"),
        ({"a3": 0.0}, "a3 = 0 violates a3 > 0"),
        ({"b1": 0.5, "b2": 0.2}, "b1 + b2 = 0.7 violates b1 + b2 > 1"),
        ({"b1": 1.5, "b2": 0.2}, "b1 - b2 = 1.3 violates 0 < b1 - b2 < 1"),
        ({"b1": 1.0, "b2": 1.0}, "b1 - b2 = 0 violates 0 < b1 - b2 < 1"),
        ({"b3": 0.9}, "b3 = 0.9 violates b3 > 1"),
        ({"rho": -0.1}, "rho = -0.1 violates rho >= 0"),
    ],
)
def test_reaching_constraints(change, needle):
    with pytest.raises(ValueError, match="ReachingParams") as info:
        ReachingParams(**{**REACH, **change})
    assert needle in str(info.value)
    with pytest.warns(ParamsWarning):
        ReachingParams(**{**REACH, **change}, validate=False)


def test_reaching_wmr_mapping_and_names():
    att = ReachingParams.from_wmr_attitude(m1=0.3, m2=2.0, m3=1.1, alpha1=1.0, alpha2=0.2, alpha3=1.3, rho1=0.05)
    assert (att.a1, att.a2, att.a3, att.b3, att.rho) == (2.0, 0.3, 1.1, 1.3, 0.05)
    pos = ReachingParams.from_wmr_position(m4=0.4, m5=1.0, m6=0.6, beta1=1.0, beta2=0.2, beta3=1.4, rho2=0.02)
    assert (pos.a1, pos.a2, pos.a3, pos.b3, pos.rho) == (1.0, 0.4, 0.6, 1.4, 0.02)
    assert att == ReachingParams(2.0, 0.3, 1.1, 1.0, 0.2, 1.3, 0.05)  # source only renames messages
    with pytest.raises(ValueError, match="alpha1 \\+ alpha2 = 0.02 violates"):
        ReachingParams.from_wmr_attitude(1, 1, 1, 0.01, 0.01, 1.2)
    with pytest.raises(ValueError, match="beta1 - beta2 = 0 violates"):
        ReachingParams.from_wmr_position(1, 1, 1, 1.0, 1.0, 1.2)
    with pytest.raises(ValueError, match="m6 = 0 violates"):
        ReachingParams.from_wmr_position(1, 1, 0, 1.0, 0.2, 1.2)


# --------------------------------------------------------------------------- composite sets
def _wmr_kwargs():
    d = WMRParams.default()
    return {f.name: getattr(d, f.name) for f in dataclasses.fields(d) if f.name != "validate"}


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"surface_attitude": SurfaceParams.homogeneous(3, bandwidth=2.0)}, "surface_attitude.m = 3 violates m = 2"),
        ({"surface_position": SurfaceParams.homogeneous(2, bandwidth=2.0)}, "surface_position.m = 2 violates m = 3"),
        ({"omega0_min": 0.0}, "omega0_min = 0 violates omega0_min > 0"),
    ],
)
def test_wmr_constraints(change, needle):
    with pytest.raises(ValueError, match="WMRParams") as info:
        WMRParams(**{**_wmr_kwargs(), **change})
    assert needle in str(info.value)
    with pytest.warns(ParamsWarning):
        WMRParams(**{**_wmr_kwargs(), **change}, validate=False)


def test_composites_reject_unvalidated_parts_and_types():
    with pytest.warns(ParamsWarning):
        bad_obs = ObserverParams(**{**OBS, "gamma3": 1.0}, validate=False)
    with pytest.raises(ValueError, match=r"WMRParams.observer_linear: ObserverParams: gamma3 = 1"):
        WMRParams(**{**_wmr_kwargs(), "observer_linear": bad_obs})
    d = HMASParams.default()
    with pytest.raises(ValueError, match=r"HMASParams.observer: ObserverParams: gamma3"):
        HMASParams(bad_obs, d.surface, d.reaching)
    with pytest.raises(TypeError, match="surface"):
        HMASParams(d.observer, d.reaching, d.reaching)
    with pytest.raises(TypeError, match="observer_angular"):
        WMRParams(**{**_wmr_kwargs(), "observer_angular": OBS})


def test_defaults_are_valid_and_sensible():
    w = WMRParams.default()
    assert not w.violations() and w.omega0_min == 0.05
    w.observer_angular.check_bound(0.5)
    w.observer_linear.check_bound(0.3)
    assert w.observers == (w.observer_angular, w.observer_linear)
    assert w.surface_attitude.m == 2 and w.surface_position.m == 3
    att_poles, pos_poles = w.surface_attitude.linear_poles(2), w.surface_position.linear_poles(2)
    # attitude faster than position (§4: the attitude settles first); values of the docstring
    np.testing.assert_allclose(att_poles.real, -1.4, atol=1e-6)
    np.testing.assert_allclose(pos_poles.real, -0.76, atol=1e-4)
    assert (w.reaching_attitude.rho, w.reaching_position.rho) == (0.015, 0.005)
    a = WMRParams.alternate()
    assert not a.violations()
    np.testing.assert_allclose(a.surface_attitude.linear_poles(2).real, -1.5, atol=1e-6)
    np.testing.assert_allclose(a.surface_position.linear_poles(2).real, -1.0, atol=1e-4)
    assert a.observer_angular.eps == a.observer_linear.eps == 0.1 and a.observer_angular.l1 == 0.5
    for r in (w.reaching_attitude, w.reaching_position):
        assert 0 < r.b1 - r.b2 < 1 < r.b1 + r.b2 and r.b3 > 1
    h = HMASParams.default(m=4)
    assert h.m == 4 and not h.violations()


# --------------------------------------------------------------------------- paper's printed list
def test_paper_printed_raises_first_violation():
    with pytest.raises(ValueError, match=r"ObserverParams: gamma3 = 1 violates gamma3 > 1"):
        paper_printed_wmr_params()
    assert PAPER_PRINTED["gamma3"] == 1.0 and PAPER_PRINTED["k4"] == 74.0


def test_paper_printed_unvalidated_builds_and_warns():
    with pytest.warns(ParamsWarning) as rec:
        p = paper_printed_wmr_params(validate=False)
    assert len(rec) >= 6
    assert isinstance(p, WMRParams) and p.surface_position.k == (2.0, 74.0, 4.0)
    # k4 = 74: Hurwitz but with a pole near -0.027 (time constant ~37 s): a very slow sliding mode
    assert -0.03 < p.surface_position.linear_poles(2).real.max() < -0.02
    msgs = paper_printed_violations()
    joined = "\n".join(msgs)
    for needle in ("observer_angular: ObserverParams: gamma3 = 1",
                   "observer_linear: ObserverParams: gamma3 = 1",
                   "surface_attitude: SurfaceParams: p = (0.53, 0.53) is not a homogeneous chain",
                   "surface_position: SurfaceParams: q = (1.3, 1.3, 1.3) is not a homogeneous chain",
                   "alpha1 + alpha2 = 0.02 violates alpha1 + alpha2 > 1",
                   "alpha1 - alpha2 = 0 violates",
                   "beta1 - beta2 = 0 violates 0 < beta1 - beta2 < 1"):
        assert needle in joined, needle
    assert len(msgs) == 9
