"""Every comparison metric of ``agents.metrics`` against values worked out by hand on
small synthetic rollouts (no simulation), plus the rollout recorder on a real core.

The documented definitions (``agents/metrics.py``): IAE = Σ_k mean_i ‖P_i(t_k)‖·dt over
k = 1…T; E = Σ_k mean_i ‖u_i‖²·dt; C = RMS of u minus its 0.2 s centred moving average,
mean over agents and components; settling = last time any ‖P_i‖ > 0.01 m (the horizon,
settled = 0, if still above at the end); residual = RMS of ‖P_i‖ over the last
min(10 s, 20 % of the episode); TV = Σ_t |u(t) − u(t−1)| over components, mean over
agents, per second; saturation = fraction of steps with |a| ≥ 0.999 on any input of
any agent; J = IAE + 0.13·E + 3.8·C.
"""
import math

import numpy as np
import pytest

from agents.metrics import CostReward, episode_metrics, position_error, rollout, summarize, t_interval
from tests.constant_policy import ConstantPolicy

DT = 0.2 / 3  # the 0.2 s window is exactly 3 samples: m_k = (u_{k−1} + u_k + u_{k+1}) / 3
T = 30
N = 2
I = 2


def _synthetic():
    """Two episodes of two agents, two inputs; every value chosen to be easy by hand."""
    t = np.arange(T + 1) * DT
    k = np.arange(T)
    sign = (-1.0) ** k
    pos = np.zeros((2, T + 1, N))
    # episode 0: agent 0 error 0.5 until step 10, then 0.004; agent 1 0.002 throughout
    pos[0, :, 0] = np.where(np.arange(T + 1) <= 10, 0.5, 0.004)
    pos[0, 24:, 0] = 0.001 * np.arange(1, 8)  # the residual window (last 7 samples), each value distinct
    pos[0, 23, 0] = 0.009  # just before the window
    pos[0, :, 1] = 0.002
    # episode 1: agent 1 stays at 0.02 (never settles); agent 0 zero
    pos[1, :, 1] = 0.02
    u = np.zeros((2, T, N, I))
    # episode 0: a ramp (no chattering) plus alternating ±A per component
    amps = np.array([[0.3, 0.0], [0.6, 0.9]])  # (agent, component)
    for i in range(N):
        for c in range(I):
            u[0, :, i, c] = 1.0 + 0.05 * k + amps[i, c] * sign
    # episode 1: constant input (no chattering, no variation)
    u[1] = np.array([[2.0, -1.0], [0.0, 3.0]])
    a = np.zeros((2, T, N, I))
    a[0, :5, 1, 0] = 1.0  # saturated for 5 steps (one input of one agent)
    a[0, 5:8, 0, 1] = -0.9995  # 3 more steps, |a| ≥ 0.999
    a[0, 8:10, 0, 0] = 0.998  # below the level
    a[0, 10, 1, 1] = 0.999  # exactly the level: saturated
    a[1, ::3, 0, 1] = -1.0  # 10 of 30 steps
    return dict(t=t, pos_err=pos, u=u, a=a, diverged=np.array([False, True]), dt=np.array(DT), seeds=np.array([11, 12])), amps


def test_every_metric_by_hand():
    r, amps = _synthetic()
    m0, m1 = episode_metrics(r)
    horizon = T * DT
    # IAE: steps 1..10 at (0.5 + 0.002)/2, steps 11..23 at (0.004 + 0.002)/2 (23: 0.009), 24..30 at (k/1000 + 0.002)/2
    late = 0.001 * np.arange(1, 8)
    assert m0["iae"] == pytest.approx((10 * 0.251 + 12 * 0.003 + 0.0055 + np.sum((late + 0.002) / 2)) * DT, rel=1e-12)
    assert m1["iae"] == pytest.approx(30 * 0.01 * DT, rel=1e-12)
    # energy: episode 1 is constant: mean_i ‖u_i‖² = (5 + 9) / 2 = 7 per step
    assert m1["energy"] == pytest.approx(7.0 * T * DT, rel=1e-12)
    k = np.arange(T)
    e0 = sum(((1.0 + 0.05 * k + amps[i, c] * (-1.0) ** k) ** 2) for i in range(N) for c in range(I)) / N
    assert m0["energy"] == pytest.approx(e0.sum() * DT, rel=1e-12)
    # chattering: ramp + A(−1)^k minus its 3-sample centred mean is (4A/3)(−1)^k: RMS 4A/3
    assert m0["chattering"] == pytest.approx(np.mean(4 * amps / 3), rel=1e-9)
    assert m1["chattering"] == pytest.approx(0.0, abs=1e-12)
    # settling: last sample above 0.01 m is index 10 (index 23 is 0.009), so t[11]; episode 1 never settles
    assert m0["settling_time_s"] == pytest.approx(11 * DT, rel=1e-12) and m0["settled"] == 1.0
    assert m1["settling_time_s"] == pytest.approx(horizon, rel=1e-12) and m1["settled"] == 0.0
    # residual: the window is 20 % of 2 s = 0.4 s = the last 7 samples (t ≥ t_end − 0.4)
    assert m0["residual_error_m"] == pytest.approx(math.sqrt((np.sum(late**2) + 7 * 0.002**2) / 14), rel=1e-12)
    assert m1["residual_error_m"] == pytest.approx(math.sqrt(0.02**2 / 2), rel=1e-12)
    # total variation: each step changes u_ic by 0.05 ± 2A; summed over components, mean over agents, per s
    tv = 0.0
    for i in range(N):
        for c in range(I):
            tv += np.abs(np.diff(1.0 + 0.05 * k + amps[i, c] * (-1.0) ** k)).sum()
    assert m0["total_variation"] == pytest.approx(tv / N / horizon, rel=1e-12)
    assert m1["total_variation"] == 0.0
    # saturation: 5 + 3 + 1 of 30 steps; 10 of 30
    assert m0["saturation_fraction"] == pytest.approx(9 / 30, rel=1e-12)
    assert m1["saturation_fraction"] == pytest.approx(10 / 30, rel=1e-12)
    assert m0["diverged"] == 0.0 and m1["diverged"] == 1.0
    assert (m0["seed"], m1["seed"]) == (11, 12)
    for m in (m0, m1):  # J with the documented constants
        assert m["cost"] == pytest.approx(m["iae"] + 0.13 * m["energy"] + 3.8 * m["chattering"], rel=1e-12)


def test_residual_window_is_ten_seconds_on_long_episodes():
    dt, steps = 0.1, 1000  # 100 s: window min(10 s, 20 s) = 10 s, the last 101 samples
    pos = np.zeros((1, steps + 1, 1))
    pos[0, -101:, 0] = 0.03
    pos[0, -102, 0] = 5.0  # just outside the window
    r = dict(t=np.arange(steps + 1) * dt, pos_err=pos, u=np.zeros((1, steps, 1, 2)), a=np.zeros((1, steps, 1, 2)),
             diverged=np.array([False]), dt=np.array(dt))
    (m,) = episode_metrics(r)
    assert m["residual_error_m"] == pytest.approx(0.03, rel=1e-12)
    assert m["settling_time_s"] == pytest.approx(100.0, rel=1e-12) and m["settled"] == 0.0


def test_position_error_uses_both_components_and_only_the_position():
    fe = np.zeros((2, 3, 3))
    fe[0, 0] = [3.0, 4.0, 2.5]  # heading error ignored
    fe[1, 2] = [0.0, -0.5, -1.0]
    fe[0, 1] = [-1.0, 0.0, 0.0]
    np.testing.assert_allclose(position_error(fe), [[5.0, 1.0, 0.0], [0.0, 0.0, 0.5]], rtol=0, atol=1e-15)
    q = np.zeros((1, 2, 3, 2))  # HMAS (B, N, m, dim): derivative 0 only
    q[0, 0, 0] = [0.6, -0.8]
    q[0, 0, 1:] = 7.0
    q[0, 1, 2] = 9.0
    np.testing.assert_allclose(position_error(q), [[1.0, 0.0]], rtol=0, atol=1e-15)


def test_summary_and_t_interval_by_hand():
    mean, hw = t_interval([1.0, 2.0, 6.0])
    assert mean == pytest.approx(3.0)
    assert hw == pytest.approx(4.302652729911275 * math.sqrt(7.0) / math.sqrt(3.0), rel=1e-9)  # t_{0.975,2} · s / √n
    assert t_interval([2.5]) == (2.5, 0.0)
    assert all(math.isnan(v) for v in t_interval([]))
    s = summarize([{"cost": 1.0, "iae": 0.0}, {"cost": 3.0, "iae": 0.0}], keys=("cost", "iae"))
    assert s["cost"]["mean"] == 2.0 and s["cost"]["n"] == 2
    assert s["cost"]["ci95"] == pytest.approx(12.706204736174707 * math.sqrt(2.0) / math.sqrt(2.0), rel=1e-9)
    assert s["iae"]["ci95"] == 0.0


def test_cost_reward_by_hand_over_three_steps():
    dt, horizon, tau = 0.01, 20.0, 0.1
    beta = 1 - math.exp(-dt / tau)
    kappa = 3.8 / (2 * 0.110 * horizon)
    rew = CostReward(1, 1, 2, dt, horizon, tau=tau, tracking_weight=2.0)
    us = [np.array([1.0, -2.0]), np.array([3.0, 0.0]), np.array([-1.0, 1.0])]
    pos = [0.1, 0.2, 0.05]
    ema = us[0].copy()  # initialised with the first input
    for p, u in zip(pos, us):
        ema = ema + beta * (u - ema)
        want = -(2.0 * p + 0.13 * float(u @ u) + kappa * float(np.mean((u - ema) ** 2)))
        got = rew(np.array([[p]]), u[None, None])
        assert got.shape == (1, 1)
        assert got[0, 0] == pytest.approx(want, rel=1e-12)
    rew.reset()  # the average restarts from the next input
    u = np.array([0.5, 0.5])
    assert rew(np.array([[0.0]]), u[None, None])[0, 0] == pytest.approx(-0.13 * 0.5, rel=1e-12)


def test_rollout_records_errors_and_inputs_and_holds_a_diverged_team():
    from ftform_env.config import WMRConfig
    from ftform_env.simulation import spawn_streams
    from ftform_env.wmr import WMRBatch

    kw = dict(divergence_radius=0.5, max_cycles=80)
    r = rollout(lambda e: ConstantPolicy(e, np.array([0.0, 1.7])), kw, [3, 4], steps=80)
    # replay seed 3 by hand on a fresh core
    core = WMRBatch(WMRConfig.from_options(**kw), batch=1)
    core.reset(None, [spawn_streams(3)])
    scale = np.array([10.0, 5.0])
    np.testing.assert_allclose(r["pos_err"][0, 0], position_error(core.formation_error())[0], rtol=0, atol=1e-15)
    stop = int(r["diverged_step"][0])
    assert r["diverged"][0] and 0 < stop < 80
    for k in range(stop):
        _, _, term, _, _ = core.step(np.tile([0.0, 1.7, 0.0, 0.0][: core.action_dim], (1, core.n, 1)))
        np.testing.assert_allclose(r["pos_err"][0, k + 1], position_error(core.formation_error())[0], rtol=0, atol=1e-12)
    assert term[0]
    np.testing.assert_array_equal(r["a"][0, :stop], np.tile([0.0, 1.0], (stop, core.n, 1)))
    np.testing.assert_array_equal(r["u"][0, :stop], np.tile([0.0, 1.0] * scale, (stop, core.n, 1)))
    # after divergence: error held, input zero
    np.testing.assert_array_equal(r["pos_err"][0, stop:], np.tile(r["pos_err"][0, stop], (81 - stop, 1)))
    np.testing.assert_array_equal(r["u"][0, stop:], 0.0)
    m = episode_metrics(r)[0]
    assert m["diverged"] == 1.0 and m["saturation_fraction"] == pytest.approx(stop / 80)
    np.testing.assert_allclose(r["t"], np.arange(81) * 0.01)


def test_one_and_two_step_episodes():
    """T = 1: no chattering and no variation; T = 2: one input change (window 1 sample)."""
    one = dict(t=np.array([0.0, 0.01]), pos_err=np.full((1, 2, 1), 0.2), u=np.array([[[[1.0, 2.0]]]]),
               a=np.zeros((1, 1, 1, 2)), diverged=np.array([False]), dt=np.array(0.01))
    (m,) = episode_metrics(one)  # (a 0.2 s window is longer than the episode: no index at all)
    assert m["chattering"] == 0.0 and m["total_variation"] == 0.0
    assert m["energy"] == pytest.approx(5.0 * 0.01) and m["iae"] == pytest.approx(0.002)
    two = dict(t=np.array([0.0, 0.5, 1.0]), pos_err=np.zeros((1, 3, 1)), u=np.array([[[[1.0, 2.0]]], [[[4.0, 0.0]]]])[None, :, 0],
               a=np.zeros((1, 2, 1, 2)), diverged=np.array([False]), dt=np.array(0.5))
    (m,) = episode_metrics(two)
    assert m["total_variation"] == pytest.approx((3.0 + 2.0) / 1.0)  # |Δu| summed over components, per second
    assert m["chattering"] == 0.0  # a 1-sample average is the signal itself


def test_cost_reward_per_agent_deviation_and_partial_reset():
    dt, horizon, tau = 0.01, 20.0, 0.1
    beta = 1 - math.exp(-dt / tau)
    kappa = 3.8 / (2 * 0.110 * horizon)
    assert CostReward(1, 1, 2, dt, horizon).beta == pytest.approx(beta, rel=1e-12)  # τ = 0.1 s by default
    assert CostReward(1, 1, 2, dt, horizon).kappa == pytest.approx(kappa, rel=1e-12)
    rew = CostReward(2, 2, 2, dt, horizon, tau=tau)
    u0 = np.array([[[1.0, 0.0], [0.0, 2.0]], [[-1.0, 1.0], [3.0, 3.0]]])
    u1 = np.array([[[2.0, 0.0], [0.0, -2.0]], [[-1.0, 1.0], [0.0, 3.0]]])
    zero = np.zeros((2, 2))
    rew(zero, u0)
    ema = u0 + beta * (u1 - u0)
    want = -(0.13 * (u1**2).sum(-1) + kappa * ((u1 - ema) ** 2).mean(-1))  # per agent, per team
    np.testing.assert_allclose(rew(zero, u1), want, rtol=1e-12)
    rew.reset(ids=[1])  # team 1 restarts its average from its next input; team 0 goes on
    ema0 = ema[0] + beta * (u0[0] - ema[0])
    got = rew(zero, u0)
    np.testing.assert_allclose(got[0], -(0.13 * (u0[0] ** 2).sum(-1) + kappa * ((u0[0] - ema0) ** 2).mean(-1)), rtol=1e-12)
    np.testing.assert_allclose(got[1], -0.13 * (u0[1] ** 2).sum(-1), rtol=1e-12)


class _Counter:
    """Team 0 drives straight out at full linear acceleration (it diverges); the other
    teams follow a stateful open-loop schedule that restarts on reset(ids)."""

    def __init__(self, env):
        self.core = env.core
        self.k = np.zeros(self.core.batch, dtype=np.int64)

    def reset(self, ids=None):
        if ids is None:
            self.k[:] = 0
        else:
            self.k[np.asarray(ids)] = 0

    def act(self, obs):
        a = np.zeros(obs.shape[:2] + (self.core.action_dim,))
        a[..., 0] = -1.7  # clipped to −1
        a[..., 1] = 0.05 * np.sin(0.3 * self.k)[:, None]
        a[0, :, 1] = 1.0
        self.k += 1
        return a


def test_rollout_trajectories_steps_and_a_divergence_that_leaves_the_others_alone():
    kw = dict(divergence_radius=0.6, max_cycles=120)
    r = rollout(_Counter, kw, [5, 6], steps=90)
    assert r["pos_err"].shape == (2, 91, 3) and r["u"].shape == (2, 90, 3, 2)
    np.testing.assert_array_equal(r["seeds"], [5, 6])
    assert r["diverged"].tolist() == [True, False] and r["diverged_step"][1] == 90
    np.testing.assert_array_equal(r["a"][1, :, :, 0], -1.0)  # clipped below at −1
    # team 1 is the same as when it runs alone (team 0's divergence and reset did not touch it)
    alone = rollout(lambda e: _Shifted(e), kw, [6], steps=90)
    np.testing.assert_array_equal(r["pos_err"][1], alone["pos_err"][0])
    np.testing.assert_array_equal(r["u"][1], alone["u"][0])
    # trajectories of team 0 (the default): positions and slots p0 + δ_i, until its divergence
    from ftform_env.config import WMRConfig
    from ftform_env.simulation import spawn_streams
    from ftform_env.wmr import WMRBatch

    core = WMRBatch(WMRConfig.from_options(**kw), batch=1)
    core.reset(None, [spawn_streams(5)])
    assert r["xy"].shape == (91, 3, 2) and r["slots"].shape == (91, 3, 2)
    pol = _Counter(type("E", (), {"core": core})())
    for k in range(int(r["diverged_step"][0])):
        np.testing.assert_allclose(r["xy"][k], core.x[0, :, :2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r["slots"][k], core.leader[0, :2] + core.offsets, rtol=0, atol=1e-12)
        core.step(pol.act(core.observe().astype(np.float64)))
    # another team's trajectory, and none
    r1 = rollout(_Counter, kw, [5, 6], steps=20, trajectory_team=1)
    rr = rollout(_Counter, kw, [6], steps=20)
    assert not np.array_equal(r1["xy"], rollout(_Counter, kw, [5, 6], steps=20)["xy"])
    assert r1["xy"].shape == (21, 3, 2)
    for team in (None, 2, -1):
        assert "xy" not in rollout(_Counter, kw, [5, 6], steps=5, trajectory_team=team)
    assert rr["pos_err"].shape == (1, 21, 3)
    # HMAS: the plane of the first two position axes, from the model's geometry
    hm = rollout(lambda e: ConstantPolicy(e, 0.0), dict(max_cycles=10), [0], env="hmas", steps=5)
    from ftform_env.config import HMASConfig
    from ftform_env.hmas import HMASBatch

    hcore = HMASBatch(HMASConfig.from_options(max_cycles=10), batch=1)
    hcore.reset(None, [spawn_streams(0)])
    assert hm["xy"].shape == (6, 3, 2)
    np.testing.assert_allclose(hm["xy"][0], hcore.q[0, :, 0, :2], rtol=0, atol=1e-12)
    q0, _ = hcore.leader_state()
    np.testing.assert_allclose(hm["slots"][0], q0[0, 0, :2] + hcore.shift[:, 0, :2], rtol=0, atol=1e-12)
    for bad in (0, 121):
        with pytest.raises(ValueError, match="steps must be in 1"):
            rollout(_Counter, kw, [5], steps=bad)
    assert rollout(_Counter, kw, [5], steps=1)["u"].shape == (1, 1, 3, 2)


class _Shifted(_Counter):
    """_Counter as team 1 sees it, on a batch of one."""

    def act(self, obs):
        a = np.zeros(obs.shape[:2] + (self.core.action_dim,))
        a[..., 0] = -1.7
        a[..., 1] = 0.05 * np.sin(0.3 * self.k)[:, None]
        self.k += 1
        return a


def test_batch_settling_times_equal_the_single_team_settling_time():
    from baselines.experiments import batch_settling_times, settling_time

    dt = 0.01
    t = np.arange(8) * dt
    err = np.array([[0.5, 0.0, 0.5, 0.5],
                    [0.5, 0.0, 0.005, 0.5],
                    [0.02, 0.0, 0.005, 0.5],
                    [0.005, 0.0, 0.02, 0.5],
                    [0.005, 0.0, 0.005, 0.5],
                    [0.005, 0.0, 0.005, 0.5],
                    [0.005, 0.0, 0.005, 0.5],
                    [0.005, 0.0, 0.005, 0.5]])
    got = batch_settling_times(err, dt)
    # by hand: last sample above 0.01 is index 2 (→ t[3]), never, index 3 (→ t[4]), the end (→ inf)
    np.testing.assert_allclose(got[:3], [0.03, 0.0, 0.04], rtol=1e-12)
    assert got[3] == np.inf
    for b in range(4):
        assert got[b] == pytest.approx(settling_time(t, err[:, b]), rel=1e-12)


def test_cost_reward_chattering_weight_scales_only_its_term():
    dt, horizon = 0.01, 20.0
    us = [np.array([1.0, -2.0]), np.array([3.0, 0.0]), np.array([-1.0, 1.0])]
    pos = [0.1, 0.2, 0.05]
    full, off, half = (CostReward(1, 1, 2, dt, horizon, chattering_weight=c) for c in (1.0, 0.0, 0.5))
    beta = 1.0 - np.exp(-dt / 0.1)
    ema, devs = us[0].copy(), []
    for p, u in zip(pos, us):
        ema = ema + beta * (u - ema)
        dev = float(np.mean((u - ema) ** 2))
        devs.append(dev)
        r1, r0, rh = (f(np.array([[p]]), u[None, None])[0, 0] for f in (full, off, half))
        assert r0 == pytest.approx(-(p + 0.13 * float(u @ u)), rel=1e-12)  # no chattering term at all
        assert r1 - r0 == pytest.approx(-full.kappa * dev, rel=1e-12, abs=1e-15)
        assert rh - r0 == pytest.approx(0.5 * (r1 - r0), rel=1e-12, abs=1e-15)
    assert devs[0] == 0.0 and min(devs[1:]) > 0  # the average starts at the first input
    assert off.step_bound(1.0, [10.0, 5.0]) < full.step_bound(1.0, [10.0, 5.0])
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="chattering_weight"):
            CostReward(1, 1, 2, dt, horizon, chattering_weight=bad)
