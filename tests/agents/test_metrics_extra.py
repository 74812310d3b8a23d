"""The applied-input terms of ``agents.metrics`` (``energy_applied``, ``chattering_applied``,
``cost_applied``), their summary keys, the rollout's record of the applied input, and
short episodes, against values worked out by hand.

Definitions (``agents/metrics.py``): the applied terms are E and C of the comparison cost
computed on ``u_applied`` instead of u, and ``cost_applied`` = IAE + 0.13·E_applied +
3.8·C_applied (the same IAE).  C is the RMS of u minus its centred moving average over
0.2 s (``round(0.2 / dt)`` samples, zero-padded at the ends, the ``half = w // 2 + 1``
samples at each end dropped when the episode is longer than twice that).
"""
import math

import numpy as np
import pytest

from agents.metrics import APPLIED_KEYS, METRIC_KEYS, episode_metrics, rollout, summarize
from tests.constant_policy import ConstantPolicy

DT = 0.2 / 3  # a 3-sample window: ramp + A(−1)^k minus its centred mean is (4A/3)(−1)^k
T = 30


def _episode(u, ua=None, pos=None, dt=DT):
    B, steps = u.shape[:2]
    r = dict(t=np.arange(steps + 1) * dt, pos_err=np.full((B, steps + 1, u.shape[2]), 0.05) if pos is None else pos,
             u=u, a=np.zeros_like(u), diverged=np.zeros(B, dtype=bool), dt=np.array(dt), seeds=np.arange(B))
    if ua is not None:
        r["u_applied"] = ua
    return r


def test_applied_energy_chattering_and_cost_by_hand():
    """Episode 0: commanded u constant (no chattering), applied u a ramp plus ±A (4A/3 of
    chattering); episode 1: commanded alternating, applied constant.  Two agents, two
    inputs."""
    k = np.arange(T)
    amps = np.array([[0.3, 0.0], [0.6, 0.9]])
    u = np.zeros((2, T, 2, 2))
    ua = np.zeros((2, T, 2, 2))
    u[0] = np.array([[2.0, -1.0], [0.0, 3.0]])
    for i in range(2):
        for c in range(2):
            ua[0, :, i, c] = 0.5 + 0.02 * k + amps[i, c] * (-1.0) ** k
            u[1, :, i, c] = 1.0 + amps[i, c] * (-1.0) ** k
    ua[1] = np.array([[1.0, 1.0], [2.0, 0.0]])
    m0, m1 = episode_metrics(_episode(u, ua))
    iae = 0.05 * T * DT
    for m in (m0, m1):
        assert m["iae"] == pytest.approx(iae, rel=1e-12)
    # commanded: episode 0 constant, mean_i ‖u_i‖² = (5 + 9) / 2 = 7; no chattering
    assert m0["energy"] == pytest.approx(7.0 * T * DT, rel=1e-12)
    assert m0["chattering"] == pytest.approx(0.0, abs=1e-12)
    # applied: the ramp + ±A of episode 0; episode 1 constant, mean_i ‖ua_i‖² = (2 + 4) / 2 = 3
    e0 = sum((0.5 + 0.02 * k + amps[i, c] * (-1.0) ** k) ** 2 for i in range(2) for c in range(2)) / 2
    assert m0["energy_applied"] == pytest.approx(e0.sum() * DT, rel=1e-12)
    assert m0["chattering_applied"] == pytest.approx(np.mean(4 * amps / 3), rel=1e-9)
    assert m1["energy_applied"] == pytest.approx(3.0 * T * DT, rel=1e-12)
    assert m1["chattering_applied"] == pytest.approx(0.0, abs=1e-12)
    # commanded chattering of episode 1: 1 + A(−1)^k has the centred mean 1 − (A/3)(−1)^k, so u − mean = (4A/3)(−1)^k
    assert m1["chattering"] == pytest.approx(np.mean(4 * amps / 3), rel=1e-9)
    for m in (m0, m1):
        assert m["cost_applied"] == pytest.approx(iae + 0.13 * m["energy_applied"] + 3.8 * m["chattering_applied"], rel=1e-12)
        assert m["cost"] == pytest.approx(iae + 0.13 * m["energy"] + 3.8 * m["chattering"], rel=1e-12)
        assert m["cost_applied"] != pytest.approx(m["cost"], rel=1e-3)
    # without u_applied in the rollout there are no applied keys
    (plain,) = episode_metrics(_episode(u[:1]))
    assert not any(k in plain for k in APPLIED_KEYS)
    assert plain["cost"] == pytest.approx(m0["cost"], rel=1e-12)


def test_two_step_episode_has_a_chattering_index():
    """T = 2 with dt = 0.1 (a 2-sample window, w = 2): the zero-padded centred mean of
    (x0, x1) is (x0/2, (x0 + x1)/2), the episode is too short to drop its ends, so
    C = √(((x0/2)² + ((x1 − x0)/2)²) / 2) per component."""
    u = np.array([[[[1.0, 2.0]], [[3.0, -2.0]]]])  # (1, 2, 1, 2)
    ua = np.array([[[[0.0, 4.0]], [[2.0, 4.0]]]])
    (m,) = episode_metrics(_episode(u, ua, dt=0.1))

    def c(x0, x1):
        return math.sqrt(((x0 / 2) ** 2 + ((x1 - x0) / 2) ** 2) / 2)

    assert m["chattering"] == pytest.approx((c(1.0, 3.0) + c(2.0, -2.0)) / 2, rel=1e-12)
    assert m["chattering_applied"] == pytest.approx((c(0.0, 2.0) + c(4.0, 4.0)) / 2, rel=1e-12)
    assert m["total_variation"] == pytest.approx((2.0 + 4.0) / 0.2, rel=1e-12)
    assert m["energy_applied"] == pytest.approx((16.0 + 20.0) * 0.1, rel=1e-12)


def test_one_step_episode_applied_terms():
    u = np.array([[[[1.0, 2.0]]]])
    ua = np.array([[[[3.0, 0.0]]]])
    (m,) = episode_metrics(_episode(u, ua, dt=0.01))
    assert m["chattering_applied"] == 0.0 and m["chattering"] == 0.0
    assert m["energy_applied"] == pytest.approx(9.0 * 0.01, rel=1e-12)
    assert m["cost_applied"] == pytest.approx(0.05 * 0.01 + 0.13 * 9.0 * 0.01, rel=1e-12)


def test_summary_includes_the_applied_keys_only_when_every_row_has_them():
    rows_a = [dict({k: 1.0 for k in METRIC_KEYS}, cost_applied=2.0, energy_applied=3.0, chattering_applied=4.0),
              dict({k: 3.0 for k in METRIC_KEYS}, cost_applied=4.0, energy_applied=5.0, chattering_applied=6.0)]
    s = summarize(rows_a)
    assert tuple(s) == METRIC_KEYS + APPLIED_KEYS
    assert s["cost_applied"]["mean"] == 3.0 and s["chattering_applied"]["n"] == 2
    assert s["energy_applied"]["ci95"] == pytest.approx(12.706204736174707 * math.sqrt(2.0) / math.sqrt(2.0), rel=1e-9)
    mixed = [rows_a[0], {k: 1.0 for k in METRIC_KEYS}]
    assert tuple(summarize(mixed)) == METRIC_KEYS
    one = [dict({k: 1.0 for k in METRIC_KEYS}, cost_applied=2.0)]  # only some of the applied keys
    assert tuple(summarize(one)) == METRIC_KEYS + ("cost_applied",)
    empty = summarize([])
    assert tuple(empty) == METRIC_KEYS and empty["cost"]["n"] == 0 and math.isnan(empty["cost"]["mean"])


def test_rollout_records_the_saturated_applied_input():
    """Command (−0.2, 1) of the scales (10, 5): u = (−2, 5); saturation 1.5 on each
    component gives the applied (−1.5, 1.5).  Team 0 drives out of a small radius; after
    its divergence both its records are zero."""
    kw = dict(divergence_radius=0.5, max_cycles=80, actuators=dict(saturation=1.5))
    r = rollout(lambda e: ConstantPolicy(e, [-0.2, 1.0]), kw, [3, 4], steps=80)
    stop = int(r["diverged_step"][0])
    assert r["diverged"][0] and 0 < stop < 80
    np.testing.assert_allclose(r["u"][0, :stop], np.tile([-2.0, 5.0], (stop, 3, 1)), rtol=1e-12)
    np.testing.assert_allclose(r["u_applied"][0, :stop], np.tile([-1.5, 1.5], (stop, 3, 1)), rtol=1e-12)
    np.testing.assert_array_equal(r["u_applied"][0, stop:], 0.0)
    np.testing.assert_array_equal(r["u"][0, stop:], 0.0)
    m = episode_metrics(r)[0]
    assert m["energy_applied"] == pytest.approx(4.5 * stop * 0.01, rel=1e-12)
    assert m["energy"] == pytest.approx(29.0 * stop * 0.01, rel=1e-12)


def test_rollout_applied_input_of_a_first_order_lag():
    """lag τ = 0.05 s, a constant command c from rest: the exact discretisation gives
    u_a(k) = c·(1 − e^{−(k+1)·dt/τ}) after step k (dt = 0.01 s)."""
    kw = dict(max_cycles=20, actuators=dict(lag=0.05))
    r = rollout(lambda e: ConstantPolicy(e, [0.1, -0.2]), kw, [1], steps=20)
    c = np.array([1.0, -1.0])  # (0.1, −0.2) · (10, 5)
    k = np.arange(20)
    want = c * (1 - np.exp(-(k + 1) * 0.01 / 0.05))[:, None]
    np.testing.assert_allclose(r["u_applied"][0], np.repeat(want[:, None], 3, axis=1), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r["u"][0], np.tile(c, (20, 3, 1)), rtol=1e-12)
