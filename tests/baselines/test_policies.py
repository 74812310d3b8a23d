"""Closed-loop tests of the scripted baselines in ``baselines.policies``.

The fixed-time observer + integral-sliding-mode protocol (and its linear comparison)
driving ``wmr_formation_v0`` and ``hmas_formation_v0``: observer convergence, tracking,
bounded settling, parameter checks at construction, locality, distributed vs
centralised closure, the reaching law in closed loop, batching and determinism.

Horizons are kept short (the whole file runs in well under a minute on two cores);
long loops drive ``env.core`` (a ``TeamBatch``) with arrays to skip dict conversion.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ftform_env
from ftform_env.disturbances import ConstantDisturbance, MultiSineDisturbance
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch

from baselines.fixed_time import sig, variable_gain_reaching
from baselines.params import (
    HMASParams,
    ParamsWarning,
    WMRParams,
    paper_printed_wmr_params,
)
from baselines.experiments import period3_amplitude
from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy, LinearConsensusPolicy
from baselines.wmr_transform import x5_drift
from tests.policy_rollout import policy_actions

PAPER = dict(topology="paper", formation="triangle", reference="circle", message_dim=2)


def wmr_env(**kw):
    opts = dict(PAPER)
    opts.update(kw)
    return ftform_env.wmr_formation_v0.parallel_env(**opts)


def hmas_env(**kw):
    opts = dict(order=2, dim=2)
    opts.update(kw)
    opts.setdefault("message_dim", FixedTimeHMASPolicy.message_dim_for(opts["order"], opts["dim"]))
    return ftform_env.hmas_formation_v0.parallel_env(**opts)


def roll_core(core, policy, steps, record=None):
    """Drive a TeamBatch with a policy in array mode; ``record(obs, actions)`` before each step."""
    obs = core.observe()
    info = None
    for _ in range(steps):
        act = policy(obs)
        if record is not None:
            record(obs, act)
        obs, _, term, _, info = core.step(act)
        assert not term.any(), "a team diverged"
    return obs, info


def settling_time(t, err, tol=0.01):
    """Last time at which ``err`` (T,) exceeds tol, +1 sample; inf if it still does at the end."""
    over = np.flatnonzero(err > tol)
    if over.size == 0:
        return 0.0
    if over[-1] == len(err) - 1:
        return float("inf")
    return float(t[over[-1] + 1])


# --------------------------------------------------------------------------- 1. observer
def test_wmr_observer_converges_in_closed_loop():
    dt, T = 0.01, 8.0
    env = wmr_env(max_cycles=int(round(T / dt)))
    policy = FixedTimeWMRPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.reset(seed=0)
    d, d_hat, t = [], [], []
    while env.agents:
        t.append(float(env.core.t[0]))
        d.append(env.core.disturbance_at(env.core.t)[0].copy())  # d over the coming step
        act = policy(obs)
        d_hat.append(policy.last["d_hat"][0].copy())
        obs, _, term, _, _ = env.step(act)
        assert not any(term.values())
    d, d_hat, t = np.asarray(d), np.asarray(d_hat), np.asarray(t)
    assert d.shape == d_hat.shape == (800, 3, 2)
    late = t >= 3.0
    err_rms = np.sqrt(np.mean((d[late] - d_hat[late]) ** 2, axis=(0, 1)))
    d_rms = np.sqrt(np.mean(d[late] ** 2, axis=(0, 1)))
    assert np.all(d_rms > 0.02)  # a real disturbance on both channels
    ratio = err_rms / d_rms  # measured ≈ (0.033, 0.061)
    assert np.all(ratio < 0.15), ratio
    # the observer starts from z = 0, i.e. from d_hat = 0: the convergence is genuine
    assert np.abs(d_hat[0]).max() < 1e-12
    early = np.sqrt(np.mean((d[:20] - d_hat[:20]) ** 2, axis=(0, 1))) / d_rms
    assert np.all(early > ratio)


# --------------------------------------------------------------------------- 2. HMAS m = 1..3
@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("cls", [FixedTimeHMASPolicy, LinearConsensusPolicy])
def test_hmas_converges(m, cls):
    dt, T = 0.01, 8.0
    env = hmas_env(order=m, max_cycles=int(round(T / dt)))
    policy = cls(env)
    obs, info = env.reset(seed=0)
    policy.reset(seed=0)
    err = [max(np.abs(info[a]["tracking_error"]).max() for a in env.possible_agents)]
    while env.agents:
        obs, _, term, _, info = env.step(policy(obs))
        assert not any(term.values())
        err.append(max(np.abs(info[a]["tracking_error"]).max() for a in info))
    err = np.asarray(err)
    t = np.arange(len(err)) * dt
    assert err[0] > 0.3  # init_spread = 1: a real initial error
    # below 0.05 for good well within 10 s (measured: 2.1 to 4.3 s)
    ts = settling_time(t, err, 0.05)
    assert ts < 6.0, ts
    assert err[-1] < err[0] / 10.0
    assert err[-1] < 0.01


# --------------------------------------------------------------------------- 3. WMR tracking
@pytest.mark.parametrize("reference, T", [("circle", 12.0), ("varying", 15.0)])
def test_wmr_converges(reference, T):
    dt, seeds = 0.01, (0, 1, 2)
    env = wmr_env(reference=reference, max_cycles=int(round(T / dt)))
    core = WMRBatch(env.config, batch=len(seeds))
    core.reset(None, [spawn_streams(s) for s in seeds])
    policy = FixedTimeWMRPolicy(env)
    policy.reset()
    e0 = np.abs(core.tracking_error()).max(axis=(1, 2))
    assert np.all(e0 > 0.1)
    _, info = roll_core(core, policy, int(round(T / dt)))
    np.testing.assert_allclose(core.t, T)
    e = np.abs(info["tracking_error"])  # (B, N, 3): [x_e, y_e, θ_e]
    assert e.shape == (3, 3, 3)
    # measured max at T: circle 7.5e-3 (12 s), varying 3.4e-3 (15 s)
    assert np.all(e < 0.01), e.max(axis=(1, 2))


# --------------------------------------------------------------------------- 4. bounded settling
def _hmas_scaled_settling(cls, scales, T=20.0, message_bound=1e12, params=None, mode="relay"):
    """Settling time (last max position error > 0.01) of HMAS m = 2 for initial offsets
    leader + δ_i + scale·(fixed random unit vectors), derivatives at rest."""
    dt = 0.01
    out = []
    for scale in scales:
        env = hmas_env(order=2, max_cycles=int(round(T / dt)), max_input=1e9, divergence_radius=1e12,
                       message_bound=message_bound, message_dim=FixedTimeHMASPolicy.message_dim_for(2, 2, mode))
        core = env.core
        policy = cls(env, params=params, mode=mode)
        q0, _ = core.reference.evaluate(np.zeros(1), 2, 2)
        rng = np.random.default_rng(1)
        v = rng.normal(size=(core.n, 2))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        q = np.zeros((core.n, 2, 2))
        q[:, 0, :] = q0[0, 0] + core.shift[:, 0, :] + scale * v
        env.reset(seed=0, options={"initial_state": q})
        policy.reset(seed=0)
        obs = core.observe()
        err = [np.abs(core.formation_error()[0, :, 0, :]).max()]
        for _ in range(int(round(T / dt))):
            obs, _, term, _, info = core.step(policy(obs))
            assert not term.any()
            err.append(np.abs(info["tracking_error"]).max())
        err = np.asarray(err)
        assert err[0] > 0.9 * scale
        out.append(settling_time(np.arange(len(err)) * dt, err))
    return out


SCALES = (1.0, 100.0, 1e4)


def test_hmas_fixed_time_settling_bounded_across_scales():
    # message_bound raised with max_input: the default 100 clips the messages u_j + d̂_j
    # (see the xfail test below).  Measured: 4.44, 6.71, 10.10 s (ratio 2.27).
    ts = _hmas_scaled_settling(FixedTimeHMASPolicy, SCALES)
    assert all(np.isfinite(ts)), ts
    assert max(ts) / min(ts) <= 3.0, ts


def test_hmas_linear_settling_grows_with_scale():
    # Measured: 4.67, 7.74, 11.86 s: exponential convergence, t ~ log(scale)/λ.
    ts = _hmas_scaled_settling(LinearConsensusPolicy, SCALES)
    assert all(np.isfinite(ts)), ts
    assert ts[0] < ts[1] < ts[2], ts
    assert ts[2] > ts[0] + 2.0, ts


def test_message_beyond_message_bound_is_an_error_not_a_silent_clip():
    # The env clips messages to ±message_bound; the policy must refuse to run a protocol
    # whose u + d̂ would be clipped (a clipped message closes the loop with wrong values).
    with pytest.raises(ValueError, match=r"\|u \+ d̂\| = .* exceeds the env's message_bound"):
        _hmas_scaled_settling(FixedTimeHMASPolicy, (1e4,), message_bound=100.0, mode="jacobi")
    # the distributed mode sends leader estimates: bounded by the leader, not by the errors
    assert np.isfinite(_hmas_scaled_settling(FixedTimeHMASPolicy, (1e4,), message_bound=100.0)[0])
    with pytest.raises(ValueError, match=r"\|leader estimate\| = .* exceeds the env's message_bound"):
        _hmas_scaled_settling(FixedTimeHMASPolicy, (1.0,), message_bound=0.1)


# --------------------------------------------------------------------------- 5. constraints
def test_paper_printed_params_build_only_without_validation():
    with pytest.raises(ValueError, match=r"gamma3 = 1 violates gamma3 > 1"):
        paper_printed_wmr_params()
    with pytest.warns(ParamsWarning, match="unvalidated parameters"):
        params = paper_printed_wmr_params(validate=False)
    env = wmr_env(max_cycles=10)
    policy = FixedTimeWMRPolicy(env, params=params)  # builds: validation was skipped
    obs, _ = env.reset(seed=0)
    policy.reset()
    act = policy(obs)
    assert set(act) == set(env.possible_agents)
    assert all(np.all(np.isfinite(a)) and a.shape == (4,) for a in act.values())


@pytest.mark.parametrize("amplitude, channel", [((1.0, 0.1), 0), ((0.1, 0.6), 1)])
def test_wmr_observer_bound_violation_names_l1(amplitude, channel):
    # WMRParams.default(): l1 = 0.75 (angular), 0.45 (linear)
    env = wmr_env(disturbance=ConstantDisturbance(amplitude=amplitude), max_cycles=10)
    with pytest.raises(ValueError, match=r"l1 = [0-9.]+ violates l1 > k_bar") as exc:
        FixedTimeWMRPolicy(env)
    assert f"k_bar = {amplitude[channel]:g}" in str(exc.value)
    FixedTimeWMRPolicy(env, observer=False)  # no observer, no Assumption 4 to check


def test_hmas_observer_bound_violation_names_l1():
    env = hmas_env(disturbance_amplitude=0.5, max_cycles=10)
    params = HMASParams.default(m=2, k_bar=0.2)  # l1 = 0.3 < 0.5
    with pytest.raises(ValueError, match=r"l1 = 0.3 violates l1 > k_bar = 0.5"):
        FixedTimeHMASPolicy(env, params=params)
    with pytest.raises(ValueError, match=r"l1"):
        LinearConsensusPolicy(env, params=params)
    FixedTimeHMASPolicy(env)  # the default params are sized from the env's bound


def test_hmas_default_params_with_per_axis_disturbance_bound():
    env = hmas_env(disturbance=MultiSineDisturbance(amplitude=(0.1, 0.8)), max_cycles=10)
    policy = FixedTimeHMASPolicy(env)
    assert policy.params.observer.l1 > 0.8


def test_hmas_params_order_mismatch():
    env = hmas_env(order=3, max_cycles=10)
    with pytest.raises(ValueError, match=r"order m = 2.*order 3"):
        FixedTimeHMASPolicy(env, params=HMASParams.default(m=2))


def test_wmr_straight_reference_rejected():
    env = wmr_env(reference="straight", max_cycles=10)
    with pytest.raises(ValueError, match=r"ω0.*turning"):
        FixedTimeWMRPolicy(env)
    with pytest.raises(ValueError, match=r"omega0_min"):
        FixedTimeWMRPolicy(env, mode="centralized", observer=False)


@pytest.mark.parametrize("make_env, cls, mode, need", [
    (lambda md: wmr_env(message_dim=md, max_cycles=5), FixedTimeWMRPolicy, "jacobi", 2),
    (lambda md: hmas_env(order=2, message_dim=md, max_cycles=5), FixedTimeHMASPolicy, "jacobi", 2),
    (lambda md: hmas_env(order=2, message_dim=md, max_cycles=5), FixedTimeHMASPolicy, "relay", 7),
    (lambda md: hmas_env(order=1, message_dim=md, max_cycles=5), LinearConsensusPolicy, "relay", 5),
])
def test_message_dim_required(make_env, cls, mode, need):
    for md in range(need):
        with pytest.raises(ValueError, match=rf"mode='{mode}'.*message_dim >= {need}.*got {md}"):
            cls(make_env(md), mode=mode)
    env = make_env(0)
    policy = cls(env, mode="centralized")
    obs, _ = env.reset(seed=0)
    policy.reset()
    act = policy(obs)
    assert all(a.shape == (2,) and np.all(np.isfinite(a)) for a in act.values())
    env.step(act)  # the env accepts them
    cls(make_env(need), mode=mode)  # enough channels: builds


def test_wmr_distributed_needs_no_message_channel():
    env = wmr_env(message_dim=0, max_cycles=5)
    policy = FixedTimeWMRPolicy(env)
    obs, _ = env.reset(seed=0)
    act = policy(obs)
    assert all(a.shape == (2,) and np.all(np.isfinite(a)) for a in act.values())
    # with a message channel it sends nothing (zeros): no algebraic loop to close
    env = wmr_env(max_cycles=5)
    obs, _ = env.reset(seed=0)
    act = FixedTimeWMRPolicy(env)(obs)
    assert all(np.all(a[2:] == 0.0) and np.any(a[:2] != 0.0) for a in act.values())


@pytest.mark.parametrize("kw, match", [
    (dict(relaxation=0.0), r"relaxation = 0.0 violates 0 < relaxation <= 1"),
    (dict(relaxation=1.5, mode="jacobi"), r"relaxation = 1.5 violates"),
    (dict(relaxation=float("nan"), mode="jacobi"), r"relaxation = nan violates"),
    (dict(relaxation=0.5), r"relaxation = 0.5 applies to mode='jacobi' only"),
])
def test_bad_relaxation_rejected_naming_it(kw, match):
    with pytest.raises(ValueError, match=match):
        FixedTimeWMRPolicy(wmr_env(max_cycles=5), **kw)
    with pytest.raises(TypeError, match="relaxation must be a number"):
        FixedTimeWMRPolicy(wmr_env(max_cycles=5), mode="jacobi", relaxation="0.5")


def test_bad_mode_rejected():
    with pytest.raises(ValueError, match="mode"):
        FixedTimeWMRPolicy(wmr_env(max_cycles=5), mode="exact")


# --------------------------------------------------------------------------- 6. locality
LOCALITY_ENVS = [
    pytest.param(lambda: wmr_env(max_cycles=5), FixedTimeWMRPolicy, id="wmr-paper"),
    pytest.param(lambda: wmr_env(topology="random", n_followers=6, graph_seed=1, formation="polygon", max_cycles=5),
                 FixedTimeWMRPolicy, id="wmr-random6"),
    pytest.param(lambda: hmas_env(order=2, topology="random", n_followers=6, graph_seed=1, max_cycles=5),
                 FixedTimeHMASPolicy, id="hmas-random6"),
]


def _fresh_action(policy, obs):
    policy.reset()
    return policy(obs)


@pytest.mark.parametrize("make_env, cls", LOCALITY_ENVS)
def test_perturbing_one_observation_row_changes_only_that_action(make_env, cls):
    env = make_env()
    env.reset(seed=0)
    obs = env.core.observe().astype(np.float64)
    n = env.core.n
    policy = cls(env)
    a0 = _fresh_action(policy, obs)
    assert a0.shape == (1, n, env.core.action_dim)
    rng = np.random.default_rng(0)
    for j in range(n):
        pert = obs.copy()
        pert[0, j] += 0.01 * rng.uniform(0.5, 1.0, size=obs.shape[-1])
        a1 = _fresh_action(policy, pert)
        others = np.arange(n) != j
        np.testing.assert_array_equal(a1[0, others], a0[0, others])
        assert np.abs(a1[0, j] - a0[0, j]).max() > 1e-6
    # the centralised reference solves H⁻¹ r: it is not local, and the check above sees it
    central = cls(env, mode="centralized")
    c0 = _fresh_action(central, obs)
    changed_others = False
    for j in range(n):
        pert = obs.copy()
        pert[0, j] += 0.01
        c1 = _fresh_action(central, pert)
        changed_others |= bool(np.any(c1[0, np.arange(n) != j] != c0[0, np.arange(n) != j]))
    assert changed_others


@pytest.mark.parametrize("mode", [None, "jacobi"])  # None: the default (WMR broadcast, HMAS relay)
@pytest.mark.parametrize("make_env, cls", LOCALITY_ENVS)
def test_non_neighbour_state_does_not_reach_agent(make_env, cls, mode):
    env = make_env()
    env.reset(seed=0)
    core = env.core
    n = core.n
    A = np.asarray(core.topology.A)
    policy = cls(env, mode=mode)
    a0 = _fresh_action(policy, core.observe())
    state = core.x if hasattr(core, "x") else core.q
    saved = state.copy()
    checked = 0
    core.communicate()
    for j in range(n):
        state[...] = saved
        state[0, j] += 0.05  # every component of follower j's state
        core.communicate()  # re-run this step's exchange on the edited state
        a1 = _fresh_action(policy, core.observe())
        for i in range(n):
            if i == j and mode is None and cls is FixedTimeHMASPolicy and core.topology.b[i] == 0:
                # right after reset an unpinned follower has no leader estimate yet: no input
                np.testing.assert_array_equal(a1[0, i, :core.dim], 0.0)
            elif i == j:
                assert np.abs(a1[0, i] - a0[0, i]).max() > 1e-6
            elif A[i, j] > 0 and mode == "jacobi":  # j is an in-neighbour of i, whose state enters e_i
                assert np.abs(a1[0, i] - a0[0, i]).max() > 1e-6, (i, j)
            elif A[i, j] > 0:  # distributed: i closes on its own error; j reaches it only by messages
                np.testing.assert_array_equal(a1[0, i], a0[0, i])
            else:
                np.testing.assert_array_equal(a1[0, i], a0[0, i], err_msg=f"follower_{j} reached follower_{i}")
                checked += 1
    state[...] = saved
    assert checked > 0


# --------------------------------------------------------------------------- 7. modes agree
def _wmr_modes(params=None, T=15.0, seed=0, modes=("broadcast", "centralized")):
    dt = 0.01
    out = {}
    for mode in modes:
        env = wmr_env(max_cycles=int(round(T / dt)))
        policy = FixedTimeWMRPolicy(env, params=params, mode=mode)
        obs, _ = env.reset(seed=seed)
        policy.reset(seed=seed)
        acts, us = [], []
        while env.agents:
            act = policy(obs)
            acts.append(np.stack([act[a] for a in env.possible_agents]))
            us.append(policy.last["u"][0].copy())
            obs, _, term, _, info = env.step(act)
            assert not any(term.values())
        out[mode] = dict(actions=np.asarray(acts), u=np.asarray(us), error=env.core.tracking_error()[0])
    return out


@pytest.fixture(scope="module")
def wmr_modes_default():
    # the closures compared on the same gains (params=None would give the coupled closures
    # their own defaults, WMRParams.coupled)
    return _wmr_modes(params=WMRParams.default(), modes=("broadcast", "jacobi", "centralized"))


def test_modes_agree_after_convergence_on_average(wmr_modes_default):
    d, c = wmr_modes_default["broadcast"], wmr_modes_default["centralized"]
    assert np.abs(d["error"]).max() < 0.01 and np.abs(c["error"]).max() < 0.01
    # Mean input over the last 0.5 s: measured max |difference| 0.0006 (rad/s², m/s²).
    ud, uc = d["u"][-50:].mean(axis=0), c["u"][-50:].mean(axis=0)
    assert np.abs(ud - uc).max() < 0.003, np.abs(ud - uc).max()
    assert np.abs(uc).max() > 0.1  # the inputs are not trivially zero (they cancel d)


def test_modes_agree_at_every_step_without_sign_terms():
    # With ρ1 = ρ2 = 0: measured final max |Δu| 0.003 distributed vs centralized.
    W = WMRParams.default()
    W0 = dataclasses.replace(W, reaching_attitude=dataclasses.replace(W.reaching_attitude, rho=0.0),
                             reaching_position=dataclasses.replace(W.reaching_position, rho=0.0))
    r = _wmr_modes(params=W0)
    d, c = r["broadcast"], r["centralized"]
    assert np.abs(d["error"]).max() < 0.01 and np.abs(c["error"]).max() < 0.01
    ad, ac = d["actions"][-1, :, :2], c["actions"][-1, :, :2]
    assert np.linalg.norm(ad - ac) < 0.05 * np.linalg.norm(ac)
    assert np.abs(d["u"][-1] - c["u"][-1]).max() < 0.015


def test_modes_agree_at_the_final_step(wmr_modes_default):
    # the default distributed mode with its sign terms: measured final max |Δu| 0.031
    # (rad/s², m/s²; the one-round Jacobi closure: 0.16), both errors below 1 cm
    d, c, j = (wmr_modes_default[m] for m in ("broadcast", "centralized", "jacobi"))
    assert np.abs(d["error"]).max() < 0.01 and np.abs(c["error"]).max() < 0.01
    assert np.abs(d["u"][-1] - c["u"][-1]).max() < 0.05
    assert np.abs(j["u"][-1] - c["u"][-1]).max() > 0.05  # the old closure would not pass


def test_jacobi_closure_has_a_period3_mode_and_the_default_has_none(wmr_modes_default):
    # D⁻¹A of the paper ring has eigenvalues 0.794∠±120°: the one-round Jacobi closure
    # rings at period 3 steps, excited by ρ·sign(s).  Last 5 s, measured max amplitude:
    # jacobi 0.082, distributed 0.0020, centralized 0.0045.
    amp = {m: period3_amplitude(r["u"][-500:]).max() for m, r in wmr_modes_default.items()}
    assert amp["jacobi"] > 0.04, amp
    assert amp["broadcast"] < 0.01, amp
    assert amp["centralized"] < 0.01, amp


def test_period3_amplitude_reads_a_known_signal():
    k = np.arange(300)
    u = 0.3 + 0.07 * np.cos(2 * np.pi * k / 3 + 0.4) + 0.02 * np.sin(2 * np.pi * k / 50)
    np.testing.assert_allclose(period3_amplitude(u[:, None])[0], 0.07, rtol=1e-2)
    assert period3_amplitude(np.full((30, 1), 5.0))[0] < 1e-12


def test_jacobi_messages_are_u_plus_d_hat():
    env = wmr_env(max_cycles=200)
    core = env.core
    policy = FixedTimeWMRPolicy(env, mode="jacobi")
    obs, _ = env.reset(seed=4)
    policy.reset()
    L = core.layout
    nbr = core.topology.neighbor_table
    prev_msg = None
    for k in range(150):
        obs_arr = np.stack([obs[a] for a in env.possible_agents]).astype(np.float64)
        if prev_msg is not None:  # what the neighbours sent last step arrives now (float32)
            nb = obs_arr[:, L["neighbors"]].reshape(core.n, core.K, -1)
            for i in range(core.n):
                for slot, j in enumerate(nbr[i]):
                    if j >= 0:
                        np.testing.assert_array_equal(nb[i, slot, 5:7], prev_msg[j].astype(np.float32))
        act = policy(obs)
        a = np.stack([act[x] for x in env.possible_agents])
        last = policy.last
        msg, u, d_hat = a[:, 2:4], last["u"][0], last["d_hat"][0]
        np.testing.assert_array_equal(msg, last["message"][0])
        np.testing.assert_allclose(msg[:, 0], u[:, 0] + d_hat[:, 0], rtol=1e-12, atol=1e-12)
        # channel 1 carries w = u2 + d̂2 + F/ω0 (the drift of ẋ5, x5_drift of the transform)
        ref = obs_arr[:, L["reference"]]
        w0, dw0, ddw0, v0, dv0 = (ref[:, q] for q in range(2, 7))
        F = x5_drift(last["xs"][0], w0, dw0, ddw0, v0, dv0)
        np.testing.assert_allclose(msg[:, 1], u[:, 1] + d_hat[:, 1] + F / w0, rtol=1e-10, atol=1e-12)
        if k > 20:
            assert np.abs(d_hat).max() > 0.0
        prev_msg = msg.copy()
        obs, *_ = env.step(act)


# --------------------------------------------------------------------------- 8. reaching law
def test_sliding_variable_follows_reaching_law_with_true_disturbance():
    dt = 1e-3
    env = hmas_env(order=2, disturbance="none", dt=dt, max_cycles=400)
    core = env.core
    policy = FixedTimeHMASPolicy(env, mode="centralized", observer=False)
    r = policy.params.reaching
    q0, _ = core.reference.evaluate(np.zeros(1), 2, 2)
    rng = np.random.default_rng(0)
    q = np.zeros((core.n, 2, 2))
    q[:, 0, :] = q0[0, 0] + core.shift[:, 0, :] + rng.uniform(-1, 1, (core.n, 2))
    q[:, 1, :] = rng.uniform(-1.5, 1.5, (core.n, 2))  # s(0) = e_2(0) away from 0 for everyone
    env.reset(seed=0, options={"initial_state": q})
    policy.reset()
    s = []
    roll_core(core, policy, 300, record=lambda o, a: (s.append(policy.last["s"][0].copy()),
                                                      assert_unsaturated(a)))
    s = np.asarray(s)  # (300, N, dim)
    ds = (s[1:] - s[:-1]) / dt
    sk = s[:-1]
    pred = -(variable_gain_reaching(sk, r.a1, r.a2, r.b1, r.b2) + r.a3 * sig(sk, r.b3) + r.rho * np.sign(sk))
    mask = np.abs(sk) > 0.05
    assert mask.mean() > 0.9
    rel = np.abs(ds - pred)[mask] / np.abs(pred)[mask]
    assert rel.max() < 1e-2, rel.max()  # measured max ≈ 2.4e-4 (first-order in dt)
    # s really moved along the law (not a trivial fixed point)
    assert np.all(np.abs(s[-1]) < np.abs(s[0]))


def assert_unsaturated(a):
    assert np.abs(a[..., :2]).max() < 1.0


# --------------------------------------------------------------------------- 9. batching
@pytest.mark.parametrize("mode", ["broadcast", "centralized"])
def test_batched_policy_matches_single_envs_bit_for_bit(mode):
    seeds, steps = (0, 1, 2, 3), 50
    env = wmr_env(max_cycles=100)
    core = WMRBatch(env.config, batch=len(seeds))
    core.reset(None, [spawn_streams(s) for s in seeds])
    policy = FixedTimeWMRPolicy(env, mode=mode)
    policy.reset()
    batched = []
    roll_core(core, policy, steps, record=lambda o, a: batched.append(a.copy()))
    batched = np.asarray(batched)  # (steps, B, N, A)
    assert not np.array_equal(batched[:, 0], batched[:, 1])  # the seeds differ
    for b, seed in enumerate(seeds):
        single_env = wmr_env(max_cycles=100)
        single = FixedTimeWMRPolicy(single_env, mode=mode)
        single_env.reset(seed=seed)
        single.reset(seed=seed)
        acts = []
        roll_core(single_env.core, single, steps, record=lambda o, a: acts.append(a[0].copy()))
        np.testing.assert_array_equal(np.asarray(acts), batched[:, b], err_msg=f"row {b} (seed {seed})")


# --------------------------------------------------------------------------- 10. determinism
@pytest.mark.parametrize("make_env, cls", [
    (lambda: wmr_env(max_cycles=300), FixedTimeWMRPolicy),
    (lambda: hmas_env(order=3, max_cycles=300), FixedTimeHMASPolicy),
    (lambda: hmas_env(order=2, max_cycles=300), LinearConsensusPolicy),
])
def test_same_seed_same_actions(make_env, cls):
    def run(seed, steps=200):
        env = make_env()
        return policy_actions(env, cls(env), seed, steps)

    a, b = run(7), run(7)
    assert a.shape[0] == 200
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(8))


def test_reset_forgets_policy_state():
    # the same policy object, reset between episodes, repeats its action sequence
    env = wmr_env(max_cycles=300)
    policy = FixedTimeWMRPolicy(env)
    runs = [policy_actions(env, policy, 5, 100) for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])


def test_jacobi_iteration_matrix_of_the_paper_graph():
    # docs/derivation.md D.2: D⁻¹A of the paper graph has eigenvalues 0.5^(1/3)∠{0, ±120°};
    # relaxing by λ = 1/2 moves the oscillatory pair to 0.457∠±48.7°
    topo = ftform_env.Topology.paper()
    A, b = np.asarray(topo.A), np.asarray(topo.b)
    D = np.diag(A.sum(axis=1) + b)
    M = np.linalg.solve(D, A)
    ev = np.linalg.eigvals(M)
    np.testing.assert_allclose(np.abs(ev), 0.5 ** (1 / 3), rtol=1e-12)
    np.testing.assert_allclose(np.sort(np.angle(ev, deg=True)), [-120.0, 0.0, 120.0], atol=1e-9)
    ev_r = np.linalg.eigvals(0.5 * np.eye(3) + 0.5 * M)
    osc = ev_r[np.abs(ev_r.imag) > 1e-9]
    np.testing.assert_allclose(np.abs(osc), 0.45724, atol=1e-5)
    np.testing.assert_allclose(np.abs(np.angle(osc, deg=True)), 48.734, atol=1e-3)
