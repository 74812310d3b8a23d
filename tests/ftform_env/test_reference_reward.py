"""The per-agent reward against the formula the env docstrings document, term by term,
computed here from the true state, on both backends, for WMR and HMAS:

* WMR:  r_i = −(w_position·‖P_i‖ + w_heading·|wrap(θ_i − θ0)| + w_effort·‖a_i[:2]‖²),
  P_i = p_i − p0 − δ_i, a_i the clipped normalised input;
* HMAS: r_i = −(w_position·‖q̃_i,1 − q0,1‖ + w_derivatives·‖q̃_i,2..m − q0,2..m‖ + w_effort·‖a_i‖²);
* ``team_reward=True``: every agent gets the team mean.

Each weight is also switched on alone, so a dropped or mis-weighted term fails on its
own; sensing noise and bias make the measured state differ from the truth, which the
reward must use; an actuator saturation makes the applied input differ from the command.
"""
import math

import numpy as np
import pytest

from ftform_env import kernels
from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.hmas import HMASBatch
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch

BACKENDS = ["numpy"] + (["numba"] if kernels.available() else [])
B = 3
STEPS = 60


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _wmr_expected(core, a, w_pos, w_head, w_eff):
    u = np.clip(a[..., :2], -1.0, 1.0)
    P = core.x[..., :2] - core.leader[:, None, :2] - np.asarray(core.config.offsets)[None]
    dth = _wrap(core.x[..., 2] - core.leader[:, None, 2])
    return -(w_pos * np.hypot(P[..., 0], P[..., 1]) + w_head * np.abs(dth) + w_eff * (u[..., 0] ** 2 + u[..., 1] ** 2))


def _sinusoid(t, amp, w, order, dim):
    """q0 (B, m, dim) of SinusoidReference: amp·wᵏ·sin(w t + φ_a + kπ/2), φ = 0, π/2, …"""
    out = np.zeros((t.size, order, dim))
    for k in range(order):
        for ax in range(dim):
            out[:, k, ax] = amp * w**k * np.sin(w * t + (ax % 2) * math.pi / 2 + k * math.pi / 2)
    return out


def _hmas_expected(core, a, w_pos, w_der, w_eff):
    c = core.config
    m, dim = c.order, c.dim
    q0 = _sinusoid(core.t, c.reference.amplitude, c.reference.frequency, m, dim)
    e = core.q.copy()
    e[:, :, 0, :] -= np.asarray(c.offsets)[None]
    e -= q0[:, None]
    pos = np.sqrt((e[:, :, 0, :] ** 2).sum(-1))
    der = np.sqrt((e[:, :, 1:, :] ** 2).sum(axis=(-1, -2)))
    u = np.clip(a[..., :dim], -1.0, 1.0)
    return -(w_pos * pos + w_der * der + w_eff * (u**2).sum(-1))


WMR_WEIGHTS = [(1.0, 0.2, 0.01), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.7, 0.3, 0.5)]
HMAS_WEIGHTS = [(1.0, 0.1, 0.01), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.7, 0.3, 0.5)]
NOISY = dict(sensing=dict(noise_std=0.05, bias_std=0.05), actuators=dict(saturation=1.5))


def _run(cls, backend, options, expected, weights):
    cfg = (WMRConfig if cls is WMRBatch else HMASConfig).from_options(**options)
    with kernels.use(backend):
        core = cls(cfg, batch=B)
    assert core.backend == backend
    core.reset(None, [spawn_streams(s) for s in range(B)])
    rng = np.random.default_rng(5)
    terms_seen = np.zeros(3)
    for k in range(STEPS):
        a = rng.uniform(-1.6, 1.6, (B, core.n, core.action_dim))
        _, rew, term, _, info = core.step(a)
        assert not term.any()
        want = expected(core, a, *weights)
        if cfg.team_reward:
            want = np.repeat(want.mean(axis=1, keepdims=True), core.n, axis=1)
        np.testing.assert_allclose(rew, want, rtol=1e-12, atol=1e-12, err_msg=f"step {k}")
        np.testing.assert_allclose(info["team_reward"], np.repeat(want.mean(axis=1, keepdims=True), core.n, axis=1),
                                   rtol=1e-12, atol=1e-12)
        for j in range(3):  # each term alone is non-zero in this run
            w = [0.0, 0.0, 0.0]
            w[j] = 1.0
            terms_seen[j] = max(terms_seen[j], np.abs(expected(core, a, *w)).min())
    assert np.all(terms_seen > 1e-3), terms_seen


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("weights", WMR_WEIGHTS, ids=lambda w: "w=" + ",".join(map(str, w)))
@pytest.mark.parametrize("extra", [dict(), dict(NOISY, team_reward=True)], ids=["ideal", "noisy-team"])
def test_wmr_reward_is_the_documented_formula(backend, weights, extra):
    opts = dict(extra, w_position=weights[0], w_heading=weights[1], w_effort=weights[2], message_dim=1,
                init_heading_spread=3.0, reference="varying")
    _run(WMRBatch, backend, opts, _wmr_expected, weights)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("weights", HMAS_WEIGHTS, ids=lambda w: "w=" + ",".join(map(str, w)))
@pytest.mark.parametrize("extra", [dict(), dict(NOISY, team_reward=True)], ids=["ideal", "noisy-team"])
def test_hmas_reward_is_the_documented_formula(backend, weights, extra):
    opts = dict(extra, w_position=weights[0], w_derivatives=weights[1], w_effort=weights[2], order=3, dim=2, message_dim=1)
    _run(HMASBatch, backend, opts, _hmas_expected, weights)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cls", [WMRBatch, HMASBatch], ids=["wmr", "hmas"])
def test_reward_uses_the_true_state_not_the_measurement(backend, cls):
    """With noise and bias on, the reward equals the truth's formula and differs from
    the same formula on the measured state."""
    cfg = (WMRConfig if cls is WMRBatch else HMASConfig).from_options(sensing=dict(noise_std=0.05, bias_std=0.1))
    with kernels.use(backend):
        core = cls(cfg, batch=2)
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    a = np.zeros((2, core.n, core.action_dim))
    _, rew, *_ = core.step(a)
    measured = core.measure(core.x if cls is WMRBatch else core.q.reshape(2, core.n, -1))
    assert np.abs(measured - (core.x if cls is WMRBatch else core.q.reshape(2, core.n, -1))).max() > 1e-3
    if cls is WMRBatch:
        want = _wmr_expected(core, a, cfg.w_position, cfg.w_heading, cfg.w_effort)
        fake = core.x.copy()
        core.x[:] = measured
        wrong = _wmr_expected(core, a, cfg.w_position, cfg.w_heading, cfg.w_effort)
        core.x[:] = fake
    else:
        want = _hmas_expected(core, a, cfg.w_position, cfg.w_derivatives, cfg.w_effort)
        fake = core.q.copy()
        core.q[:] = measured.reshape(core.q.shape)
        wrong = _hmas_expected(core, a, cfg.w_position, cfg.w_derivatives, cfg.w_effort)
        core.q[:] = fake
    np.testing.assert_allclose(rew, want, rtol=1e-12, atol=1e-12)
    assert np.abs(rew - wrong).max() > 1e-3
