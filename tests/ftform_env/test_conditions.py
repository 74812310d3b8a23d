"""Non-ideal conditions: links, switching graphs, actuators, sensing, mismatch, scenarios."""
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from ftform_env import hmas_formation_v0, wmr_formation_v0
from ftform_env.conditions import LinkConfig, QBOT_2E, SwitchingConfig
from ftform_env.config import WMRConfig
from ftform_env.simulation import spawn_streams
from ftform_env.topology import Topology
from ftform_env.wmr import WMR, WMRBatch

ALL_ON = dict(
    links=dict(delay=1, max_delay=3, loss=0.1, burst_enter=0.05, burst_exit=0.3),
    switching=dict(topologies=("paper", Topology.from_edges(3, [(0, 1), (1, 2), (0, 2), (2, 0)], pinned=[0])), dwell_range=(0.05, 0.2)),
    actuators=dict(lag=0.05, saturation=(4.0, 2.0), max_wheel_speed=0.7),
    sensing=dict(noise_std=(1e-3, 1e-3, 5e-3, 2e-2, 1e-2), bias_std=(0, 0, 5e-3, 5e-3, 2e-3)),
    mismatch=dict(gain_error=0.1, disturbance_scale=1.5),
)


def _slots(env, obs_row):
    lay = env.observation_layout
    return obs_row[lay["neighbors"]].reshape(-1, lay["neighbor_size"])


def _rollout(env, steps, seed=0, act_seed=1):
    rng = np.random.default_rng(act_seed)
    obs, _ = env.reset(seed=seed)
    out = [np.stack([obs[a] for a in env.possible_agents])]
    infos = []
    for _ in range(steps):
        acts = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        obs, _, term, trunc, info = env.step(acts)
        out.append(np.stack([obs[a] for a in env.possible_agents]))
        infos.append(info)
    return np.stack(out), infos


# ---------------------------------------------------------------- links
@pytest.mark.parametrize("k", [1, 3])
def test_constant_delay_is_exactly_k_steps_of_staleness(k):
    env = wmr_formation_v0.parallel_env(links={"delay": k}, message_dim=2)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    own_hist = [env.core._own[0].copy()]
    lead_hist = [env.core.leader_packet()[0, 0].copy()]
    for t in range(1, 12):
        env.step({a: rng.uniform(-1, 1, 4) for a in env.agents})
        own_hist.append(env.core._own[0].copy())
        lead_hist.append(env.core.leader_packet()[0, 0].copy())
        obs = env.core.observe()[0]
        lay = env.observation_layout
        # follower_1 receives from follower_0 (paper graph: ring 0 -> 1 -> 2 -> 0)
        slot = _slots(env, obs[1])[0]
        assert slot[-1] == min(t, k)
        np.testing.assert_allclose(slot[:5], own_hist[max(t - k, 0)][0], rtol=0, atol=1e-6)
        # the leader's broadcast travels the same kind of link
        assert obs[1, lay["leader_age"]][0] == min(t, k)
        ref = obs[1, lay["reference"]]
        np.testing.assert_allclose(ref[2], lead_hist[max(t - k, 0)][3], atol=1e-6)


def test_total_loss_holds_the_initial_message_and_age_grows():
    env = wmr_formation_v0.parallel_env(links={"loss": 1.0}, message_dim=2)
    env.reset(seed=0)
    first = _slots(env, env.core.observe()[0][1])[0].copy()
    rng = np.random.default_rng(0)
    for t in range(1, 20):
        env.step({a: rng.uniform(-1, 1, 4) for a in env.agents})
        slot = _slots(env, env.core.observe()[0][1])[0]
        assert slot[-1] == t
        np.testing.assert_array_equal(slot[:-1], first[:-1])


def test_random_loss_holds_last_message_and_ages_by_one():
    env = wmr_formation_v0.parallel_env(links={"loss": 0.5, "burst_enter": 0.1, "burst_exit": 0.3}, message_dim=2)
    env.reset(seed=3)
    prev = env.core.observe()[0].copy()
    rng = np.random.default_rng(0)
    held = fresh = 0
    for _ in range(300):
        env.step({a: rng.uniform(-1, 1, 4) for a in env.agents})
        obs = env.core.observe()[0]
        for i in range(3):
            s_now, s_prev = _slots(env, obs[i])[0], _slots(env, prev[i])[0]
            if s_now[-1] == 0:
                fresh += 1
            else:
                held += 1
                assert s_now[-1] == s_prev[-1] + 1
                np.testing.assert_array_equal(s_now[:-1], s_prev[:-1])
        prev = obs.copy()
    assert held > 100 and fresh > 100


def test_random_delay_stays_in_bounds_and_age_never_jumps_back_past_delivery():
    env = wmr_formation_v0.parallel_env(links={"delay": 1, "max_delay": 4}, message_dim=2)
    env.reset(seed=0)
    ages = []
    for _ in range(200):
        env.step({a: np.zeros(4) for a in env.agents})
        ages.append(env.core.links.age[0].copy())
    ages = np.array(ages)
    assert ages.min() >= 1 and ages.max() <= 4
    assert len(np.unique(ages)) == 4  # every delay in [1, 4] occurs


def test_general_link_path_with_zero_delay_equals_ideal_path():
    cfg = WMRConfig.from_options(message_dim=2)
    fast, general = WMRBatch(cfg, batch=2), WMRBatch(cfg, batch=2)
    general._setup_conditions(force_general=True)
    assert fast.links.ideal and not general.links.ideal
    for core in (fast, general):
        core.reset(None, [spawn_streams(s) for s in (0, 1)])
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(fast.observe(), general.observe())
    for _ in range(50):
        a = rng.uniform(-1, 1, (2, 3, 4))
        o1, o2 = fast.step(a)[0], general.step(a)[0]
        np.testing.assert_array_equal(o1, o2)


# ---------------------------------------------------------------- switching
def test_time_triggered_switching_changes_graph_at_the_right_step():
    g2 = Topology.from_edges(3, [(0, 1), (0, 2)], pinned=[0, 1])
    env = wmr_formation_v0.parallel_env(switching={"topologies": ("paper", g2), "dwell": 0.05}, message_dim=2)
    lay = env.observation_layout
    env.reset(seed=0)
    pinned = [env.core.observe()[0][:, lay["pinned"]][:, 0].copy()]
    for _ in range(12):
        env.step({a: np.zeros(4) for a in env.agents})
        pinned.append(env.core.observe()[0][:, lay["pinned"]][:, 0].copy())
    pinned = np.array(pinned)
    paper, other = np.array([1.0, 0, 0]), np.array([1.0, 1, 0])
    for t in range(13):
        want = paper if (t // 5) % 2 == 0 else other
        np.testing.assert_array_equal(pinned[t], want, err_msg=f"step {t}")
    # follower_2 hears follower_1 in the paper graph and follower_0 in g2: weights follow
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: np.zeros(4) for a in env.agents})
    assert env.core.graph_index[0] == 1


def test_random_dwell_times_are_seeded_and_within_range():
    sw = {"topologies": ("paper", "ring"), "dwell_range": (0.1, 0.3)}
    g2 = Topology.from_edges(3, [(0, 1), (1, 2), (0, 2), (2, 0)], pinned=[0])
    sw["topologies"] = ("paper", g2)
    seqs = []
    for seed in (0, 0, 1):
        env = wmr_formation_v0.parallel_env(switching=sw)
        env.reset(seed=seed)
        idx = []
        for _ in range(150):
            env.step({a: np.zeros(2) for a in env.agents})
            idx.append(int(env.core.graph_index[0]))
        seqs.append(np.array(idx))
    assert np.array_equal(seqs[0], seqs[1]) and not np.array_equal(seqs[0], seqs[2])
    change = np.flatnonzero(np.diff(seqs[0])) + 1
    dwell = np.diff(change)
    assert dwell.size >= 3 and dwell.min() >= 10 and dwell.max() <= 30


def test_switching_schedule_validation():
    bad = (np.zeros((3, 3)), np.array([1.0, 0, 0]))  # followers 1, 2 unreachable
    with pytest.raises(ValueError, match=r"switching.topologies\[1\].*spanning tree"):
        wmr_formation_v0.parallel_env(switching={"topologies": ("paper", bad), "dwell": 1.0})
    with pytest.raises(ValueError, match=r"switching.topologies\[0\].*4 followers"):
        wmr_formation_v0.parallel_env(switching={"topologies": (Topology.ring(4),), "dwell": 1.0})
    # jointly connected: neither half reaches everybody, the union does
    half1 = (np.array([[0, 0, 0], [1.0, 0, 0], [0, 0, 0]]), np.array([1.0, 0, 0]))
    half2 = (np.array([[0, 0, 0], [0, 0, 0], [0, 1.0, 0]]), np.array([1.0, 0, 0]))
    with pytest.raises(ValueError, match="spanning tree"):
        wmr_formation_v0.parallel_env(switching={"topologies": (half1, half2), "dwell": 1.0})
    env = wmr_formation_v0.parallel_env(switching={"topologies": (half1, half2), "dwell": 1.0, "connectivity": "joint"})
    env.reset(seed=0)
    lonely = (np.zeros((3, 3)), np.array([1.0, 0, 0]))
    with pytest.raises(ValueError, match="not jointly connected.*follower_1"):
        wmr_formation_v0.parallel_env(switching={"topologies": (lonely, half2), "dwell": 1.0, "connectivity": "joint"})
    with pytest.raises(ValueError, match="exactly one of dwell"):
        wmr_formation_v0.parallel_env(switching={"topologies": ("paper",)})


@pytest.mark.parametrize("mode", ["broadcast", "jacobi"])
def test_baseline_follows_a_switching_graph(mode):
    import functools

    from baselines.experiments import run_wmr, wmr_metrics
    from baselines.policies import FixedTimeWMRPolicy

    g2 = Topology.from_edges(3, [(0, 1), (1, 2), (0, 2), (2, 0)], pinned=[0])
    r = run_wmr(functools.partial(FixedTimeWMRPolicy, mode=mode), seed=0, duration=30,
                env_options={"switching": {"topologies": ("paper", g2), "dwell_range": (1.0, 3.0)}})
    m = wmr_metrics(r)
    # measured residual over the last 10 s: 7.3e-5 m (broadcast), 2.1e-3 m (jacobi, whose default
    # gains WMRParams.coupled have slower poles: 2.7e-4 m with WMRParams.default())
    assert m["diverged"] == 0 and m["residual_position_error_max_m"] < {"broadcast": 3.5e-4, "jacobi": 4e-3}[mode]


# ---------------------------------------------------------------- actuators
def test_saturation_and_wheel_speed_limits_are_never_exceeded():
    env = wmr_formation_v0.parallel_env(actuators={"saturation": (3.0, 1.5), "max_wheel_speed": 0.3}, init_position_spread=1.0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    hit = 0
    for _ in range(300):
        _, _, _, _, info = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        applied = np.stack([info[a]["applied_input"] for a in env.possible_agents])
        assert np.all(np.abs(applied) <= np.array([3.0, 1.5]) + 1e-12)
        hit += np.sum(np.isclose(np.abs(applied), [3.0, 1.5]))
        wheels = env.core.wheel_speeds()
        assert np.all(np.abs(wheels) <= 0.3 + 1e-12)
    assert hit > 50  # the limits were active, not vacuous


def test_actuator_lag_is_a_first_order_step_response():
    tau = 0.1
    env = wmr_formation_v0.parallel_env(actuators={"lag": tau}, disturbance="none")
    env.reset(seed=0)
    for k in range(1, 31):
        _, _, _, _, info = env.step({a: np.array([0.5, -0.5]) for a in env.agents})
        want = np.array([5.0, -2.5]) * (1 - np.exp(-k * 0.01 / tau))
        np.testing.assert_allclose(info["follower_0"]["applied_input"], want, rtol=1e-12)
        np.testing.assert_allclose(info["follower_0"]["commanded_input"], [5.0, -2.5])


def test_gain_error_and_disturbance_beyond_the_bound():
    env = wmr_formation_v0.parallel_env(mismatch={"gain_error": 0.2, "disturbance_scale": 1.5})
    ref = wmr_formation_v0.parallel_env()
    _, i0 = env.reset(seed=4)
    _, r0 = ref.reset(seed=4)
    _, _, _, _, info = env.step({a: np.array([0.3, 0.4]) for a in env.agents})
    gains = env.core.gains[0]
    assert np.all(np.abs(gains - 1) <= 0.2) and np.std(gains) > 0.01
    for i, a in enumerate(env.possible_agents):
        np.testing.assert_allclose(info[a]["applied_input"], gains[i] * np.array([3.0, 2.0]), rtol=1e-12)
        np.testing.assert_allclose(i0[a]["disturbance"], 1.5 * r0[a]["disturbance"], rtol=1e-12)
    # the declared bound (what observers are tuned for) is unchanged, the true disturbance exceeds it
    assert np.allclose(env.config.disturbance.bound(2), ref.config.disturbance.bound(2))


# ---------------------------------------------------------------- sensing
def test_measurement_noise_has_the_configured_statistics_and_reward_uses_truth():
    sigma = np.array([2e-3, 1e-3, 5e-3, 2e-2, 1e-2])
    cfg = WMRConfig.from_options(sensing={"noise_std": tuple(sigma)})
    core = WMRBatch(cfg, batch=256)
    clean = WMRBatch(WMRConfig.from_options(), batch=256)
    seeds = range(256)
    core.reset(None, [spawn_streams(s) for s in seeds])
    clean.reset(None, [spawn_streams(s) for s in seeds])
    errs = []
    for _ in range(20):
        a = np.zeros((256, 3, 2))
        o, r, *_ = core.step(a)
        oc, rc, *_ = clean.step(a)
        np.testing.assert_array_equal(r, rc)  # reward from the true state
        errs.append(o[..., :5].astype(np.float64) - oc[..., :5])
    e = np.concatenate(errs).reshape(-1, 5)
    np.testing.assert_allclose(e.std(axis=0), sigma, rtol=0.05)
    assert np.all(np.abs(e.mean(axis=0)) < 4 * sigma / np.sqrt(len(e)) + 1e-6)


def test_bias_is_constant_within_an_episode_and_redrawn_at_reset():
    env = wmr_formation_v0.parallel_env(sensing={"bias_std": 0.01})
    env.reset(seed=0)
    b0 = env.core.bias.copy()
    for _ in range(5):
        env.step({a: np.zeros(2) for a in env.agents})
    np.testing.assert_array_equal(env.core.bias, b0)
    env.reset()
    assert not np.allclose(env.core.bias, b0)
    err = env.core._own[0] - np.concatenate([env.core.formation_error()[0], env.core.x[0, :, 3:5]], axis=-1)
    np.testing.assert_allclose(err, env.core.bias[0], atol=1e-12)


# ---------------------------------------------------------------- scenarios, determinism
def test_ideal_preset_reproduces_the_env_without_options_bit_for_bit():
    a, ia = _rollout(wmr_formation_v0.parallel_env(scenario="ideal"), 100)
    b, ib = _rollout(wmr_formation_v0.parallel_env(), 100)
    np.testing.assert_array_equal(a, b)
    zero = dict(links={"delay": 0, "loss": 0.0}, actuators={"lag": 0.0}, sensing={"noise_std": 0.0}, mismatch={"gain_error": 0.0})
    c, _ = _rollout(wmr_formation_v0.parallel_env(**zero), 100)
    np.testing.assert_array_equal(a, c)


@pytest.mark.parametrize("mod", [wmr_formation_v0, hmas_formation_v0])
def test_realistic_preset_turns_every_condition_on(mod):
    env = mod.parallel_env(scenario="qbot_realistic")
    c = env.config
    assert not c.links.ideal and not c.leader_link.ideal and c.switching is not None
    assert c.actuators.lag > 0 and c.actuators.saturation is not None
    assert any(c.sensing.noise_std) and c.mismatch.gain_error > 0 and c.mismatch.disturbance_scale > 1
    if mod is wmr_formation_v0:
        assert c.actuators.max_wheel_speed == QBOT_2E["max_wheel_speed"]
    # explicit options override the preset field by field
    env2 = mod.parallel_env(scenario="qbot_realistic", sensing={"bias_std": 0.0})
    assert env2.config.sensing.noise_std == c.sensing.noise_std and not any(env2.config.sensing.bias_std)


@pytest.mark.parametrize("mod, opts", [(wmr_formation_v0, ALL_ON), (hmas_formation_v0, {"scenario": "qbot_realistic"}), (wmr_formation_v0, {"scenario": "qbot_realistic"})])
def test_determinism_with_all_options_on(mod, opts):
    a, ia = _rollout(mod.parallel_env(message_dim=2, **opts), 200, seed=7)
    b, ib = _rollout(mod.parallel_env(message_dim=2, **opts), 200, seed=7)
    np.testing.assert_array_equal(a, b)
    for x, y in zip(ia, ib):
        for agent in x:
            for k in x[agent]:
                np.testing.assert_array_equal(x[agent][k], y[agent][k])
    c, _ = _rollout(mod.parallel_env(message_dim=2, **opts), 200, seed=8)
    assert not np.array_equal(a, c)
    assert np.all(np.isfinite(a))


def test_a_team_is_the_same_in_any_batch_with_all_options_on():
    cfg = WMRConfig.from_options(message_dim=2, **ALL_ON)
    one, many = WMRBatch(cfg, batch=1), WMRBatch(cfg, batch=4)
    one.reset(None, [spawn_streams(11)])
    many.reset(None, [spawn_streams(s) for s in (3, 11, 5, 6)])
    rng = np.random.default_rng(0)
    for _ in range(100):
        a = rng.uniform(-1, 1, (4, 3, 4))
        o1 = one.step(a[1:2])[0]
        o4 = many.step(a)[0]
        np.testing.assert_array_equal(o1[0], o4[1])


def test_partial_reset_keeps_other_teams_untouched():
    cfg = WMRConfig.from_options(message_dim=2, **ALL_ON)
    a_core, b_core = WMRBatch(cfg, batch=2), WMRBatch(cfg, batch=1)
    a_core.reset(None, [spawn_streams(1), spawn_streams(2)])
    b_core.reset(None, [spawn_streams(2)])
    rng = np.random.default_rng(0)
    for k in range(60):
        act = rng.uniform(-1, 1, (2, 3, 4))
        if k == 30:
            a_core.reset([0], [spawn_streams(9)])
        oa = a_core.step(act)[0]
        ob = b_core.step(act[1:2])[0]
        np.testing.assert_array_equal(oa[1], ob[0])


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "opts, match",
    [
        ({"links": {"delay": -1}}, "links.delay"),
        ({"links": {"delay": 3, "max_delay": 1}}, "links.max_delay"),
        ({"links": {"loss": 1.5}}, r"links.loss must be a probability in \[0, 1\]"),
        ({"leader_link": {"loss": -0.1}}, "links.loss"),
        ({"links": {"burst_enter": 0.1, "burst_exit": 0.0}}, "burst_exit"),
        ({"links": {"dely": 1}}, "did you mean 'delay'"),
        ({"actuators": {"lag": -0.1}}, "actuators.lag"),
        ({"actuators": {"saturation": (1.0, 0.0)}}, "actuators.saturation"),
        ({"actuators": {"saturation": (1.0, 2.0, 3.0)}}, "3 limits for 2 input"),
        ({"sensing": {"noise_std": -1.0}}, "sensing.noise_std"),
        ({"sensing": {"noise_std": (1.0, 2.0)}}, "sensing.noise_std has 2 entries"),
        ({"mismatch": {"gain_error": 1.0}}, "mismatch.gain_error"),
        ({"scenario": "lab"}, "scenario must be one of"),
        ({"links": 3}, "links must be a LinkConfig"),
    ],
)
def test_bad_condition_options_name_the_field(opts, match):
    with pytest.raises((ValueError, TypeError), match=match):
        wmr_formation_v0.parallel_env(**opts)


def test_wheel_limit_is_wmr_only():
    with pytest.raises(ValueError, match="max_wheel_speed applies to wheeled robot models"):
        hmas_formation_v0.parallel_env(actuators={"max_wheel_speed": 1.0})


def test_saturation_below_what_the_reference_needs_warns_with_numbers():
    with pytest.warns(UserWarning, match=r"max_wheel_speed = 0.1 m/s is below the wheel speed the reference itself needs.*0.194"):
        wmr_formation_v0.parallel_env(actuators={"max_wheel_speed": 0.1})
    with pytest.warns(UserWarning, match=r"saturation / max_linear_accel = 0.001 m/s² is below the reference's own peak"):
        wmr_formation_v0.parallel_env(reference="varying", actuators={"saturation": (5.0, 0.001)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wmr_formation_v0.parallel_env(scenario="qbot_realistic")


def test_link_config_instances_are_accepted():
    env = wmr_formation_v0.parallel_env(links=LinkConfig(delay=2), switching=SwitchingConfig(topologies=("paper",), dwell=1.0))
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    assert env.core.links.age.max() == 1


def test_hmas_saturation_below_the_leader_input_warns():
    with pytest.warns(UserWarning, match=r"saturation / max_input = 0.01 is below the leader's own peak input"):
        hmas_formation_v0.parallel_env(actuators={"saturation": 0.01})


@pytest.mark.parametrize("env_id", ["ftform/WMRFormationRealistic-v0", "ftform/HMASFormationRealistic-v0"])
def test_realistic_ids_in_both_registries(env_id):
    import gymnasium
    import pettingzoo

    env = gymnasium.make(env_id, sensing={"bias_std": 0.0})
    cfg = env.unwrapped.parallel.config
    assert cfg.scenario == "qbot_realistic" and not cfg.links.ideal and not any(cfg.sensing.bias_std)
    venv = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert venv.core.config.scenario == "qbot_realistic"
    if hasattr(pettingzoo, "make"):
        penv = pettingzoo.make("parallel", env_id)
        assert penv.config.scenario == "qbot_realistic"
    ideal = gymnasium.make(env_id.replace("Realistic", ""))
    assert ideal.unwrapped.parallel.config.scenario == "ideal"


@pytest.mark.parametrize("mod", [wmr_formation_v0, hmas_formation_v0])
@pytest.mark.parametrize("scenario", ["ideal", "qbot_realistic"])
def test_a_single_follower_without_edges_works(mod, scenario):
    env = mod.parallel_env(topology=Topology.chain(1), scenario=scenario)
    obs, _ = env.reset(seed=0)
    lay = env.observation_layout
    for _ in range(5):
        obs, *_ = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
    row = obs["follower_0"]
    assert np.all(np.isfinite(row)) and not np.any(row[lay["neighbors"]])  # the empty slot stays zero


# ---------------------------------------------------------------- each field alone
from ftform_env.conditions import ActuatorConfig, MismatchConfig, SensingConfig  # noqa: E402


@pytest.mark.parametrize("cls,field,value", [
    (LinkConfig, "delay", 1), (LinkConfig, "max_delay", 1), (LinkConfig, "loss", 0.1), (LinkConfig, "burst_enter", 0.1),
    (ActuatorConfig, "lag", 0.05), (ActuatorConfig, "saturation", 3.0), (ActuatorConfig, "max_wheel_speed", 0.7),
    (SensingConfig, "noise_std", 1e-3), (SensingConfig, "bias_std", 1e-3),
    (SensingConfig, "noise_std", (0, 0, 0, 0, 1e-3)), (SensingConfig, "bias_std", (0, 0, 1e-3, 0, 0)),
    (MismatchConfig, "gain_error", 0.1), (MismatchConfig, "disturbance_scale", 1.5), (MismatchConfig, "disturbance_scale", 0.0),
])
def test_each_field_alone_makes_the_condition_non_ideal(cls, field, value):
    assert cls().ideal
    assert not cls(**{field: value}).ideal


@pytest.mark.parametrize("cls,field,value", [
    (LinkConfig, "burst_exit", 0.5), (LinkConfig, "burst_loss", 0.5),  # inert without burst_enter
    (ActuatorConfig, "wheel_base", 0.3),  # only matters with a wheel-speed limit
])
def test_inert_fields_alone_keep_the_condition_ideal(cls, field, value):
    assert cls(**{field: value}).ideal


@pytest.mark.parametrize("name,opts", [
    ("links", dict(links=dict(delay=1))),
    ("links", dict(links=dict(max_delay=2))),
    ("links", dict(links=dict(loss=0.3))),
    ("links", dict(links=dict(burst_enter=0.2, burst_exit=0.3))),  # burst-only loss: loss = 0 in the good state
    ("leader_link", dict(leader_link=dict(burst_enter=0.2, burst_exit=0.3))),
    ("actuators", dict(actuators=dict(lag=0.05))),
    ("actuators", dict(actuators=dict(saturation=1.0))),
    ("actuators", dict(actuators=dict(max_wheel_speed=0.05))),
    ("sensing", dict(sensing=dict(noise_std=1e-3))),
    ("sensing", dict(sensing=dict(bias_std=1e-2))),
    ("mismatch", dict(mismatch=dict(gain_error=0.2))),
    ("mismatch", dict(mismatch=dict(disturbance_scale=2.0))),
])
@pytest.mark.filterwarnings("ignore:actuators")
def test_each_field_alone_changes_the_rollout(name, opts):
    ideal, _ = _rollout(wmr_formation_v0.parallel_env(message_dim=2, max_cycles=80), 60)
    other, infos = _rollout(wmr_formation_v0.parallel_env(message_dim=2, max_cycles=80, **opts), 60)
    assert not np.array_equal(ideal, other), name
    if name in ("links", "leader_link"):
        env = wmr_formation_v0.parallel_env(message_dim=2, **opts)
        chan = env.core.links if name == "links" else env.core.leader_channel
        assert not chan.ideal


@pytest.mark.parametrize("leader", [False, True])
def test_burst_only_loss_loses_messages_in_bursts(leader):
    key = "leader_link" if leader else "links"
    env = wmr_formation_v0.parallel_env(message_dim=2, max_cycles=400, **{key: dict(burst_enter=0.05, burst_exit=0.2)})
    env.reset(seed=0)
    chan = env.core.leader_channel if leader else env.core.links
    assert not chan.ideal
    ages = []
    for _ in range(300):
        env.step({a: np.zeros(4) for a in env.agents})
        ages.append(chan.age[0].copy())
    ages = np.asarray(ages)
    assert ages.max() >= 3  # a burst of lost messages (all messages of the bad state lost)
    assert (ages == 0).mean() > 0.5  # and most of the time in the good state, no loss
    # ages grow by one per step while a burst lasts, and fall back to 0 on delivery
    step = np.diff(ages, axis=0)
    assert np.all((step == 1) | (ages[1:] == 0))


# ---------------------------------------------------------------- messages name the field, edges of validity
from ftform_env.conditions import _preset  # noqa: E402


@pytest.mark.parametrize("make,match", [
    (lambda: LinkConfig(loss="often"), r"^links.loss must be a probability, got 'often'$"),
    (lambda: LinkConfig(delay=-1), r"^links.delay must be >= 0"),
    (lambda: LinkConfig(max_delay=-1), r"^links.max_delay must be >= 0"),
    (lambda: LinkConfig(delay=3, max_delay=2), r"^links.max_delay = 2 must be >= links.delay = 3$"),
    (lambda: LinkConfig(burst_enter=0.1, burst_exit=0.0), r"^links.burst_exit must be > 0 when links.burst_enter > 0 \(a burst would never end\)$"),
    (lambda: SwitchingConfig(topologies=()), r"^switching.topologies must list at least one graph$"),
    (lambda: SwitchingConfig(topologies=("paper",)), r"^switching needs exactly one of dwell \(time-triggered\) or dwell_range \(random dwell times\)$"),
    (lambda: SwitchingConfig(topologies=("paper",), dwell=-1.0), r"^switching.dwell must be finite"),
    (lambda: SwitchingConfig(topologies=("paper", "ring"), dwell_range=(-1.0, 2.0)), r"^switching.dwell_range must be finite"),
    (lambda: SwitchingConfig(topologies=("paper", "ring"), dwell_range=(3.0, 2.0)), r"^switching.dwell_range must be \(low, high\) with low <= high, got \(3.0, 2.0\)$"),
    (lambda: SwitchingConfig(topologies=("paper",), dwell_range=(1.0, 2.0)), r"^random switching \(dwell_range\) needs at least 2 graphs$"),
    (lambda: SwitchingConfig(topologies=("paper",), dwell=1.0, connectivity="some"), r"^switching.connectivity must be 'each' or 'joint', got 'some'$"),
    (lambda: ActuatorConfig(lag=-1.0), r"^actuators.lag must be finite"),
    (lambda: ActuatorConfig(saturation=[[1.0, 2.0]]), r"^actuators.saturation must be positive finite"),
    (lambda: ActuatorConfig(saturation=(1.0, float("nan"))), r"^actuators.saturation must be positive finite"),
    (lambda: ActuatorConfig(max_wheel_speed=-1.0), r"^actuators.max_wheel_speed must be finite"),
    (lambda: ActuatorConfig(wheel_base=0.0), r"^actuators.wheel_base must be finite"),
    (lambda: SensingConfig(noise_std=[[0.1]]), r"^sensing.noise_std must be finite and >= 0"),
    (lambda: SensingConfig(bias_std=float("inf")), r"^sensing.bias_std must be finite and >= 0"),
    (lambda: MismatchConfig(gain_error=-0.1), r"^mismatch.gain_error must be finite"),
    (lambda: MismatchConfig(disturbance_scale=-1.0), r"^mismatch.disturbance_scale must be finite"),
    (lambda: wmr_formation_v0.parallel_env(links=3), r"^links must be a LinkConfig, a dict of its fields or None, got int$"),
    (lambda: hmas_formation_v0.parallel_env(actuators={"max_wheel_speed": 1.0}), r"^actuators.max_wheel_speed applies to wheeled robot models \(the WMR env\) only, not 'hmas'$"),
])
def test_condition_errors_name_the_field_exactly(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


def test_condition_values_at_the_edges_are_valid():
    assert LinkConfig(max_delay=0).ideal  # a random delay in [0, 0]
    assert LinkConfig(delay=2, max_delay=2).longest_delay == 2
    assert LinkConfig(burst_exit=0.0).ideal  # no bursts: burst_exit does not matter
    assert SwitchingConfig(topologies=("paper", "ring"), dwell_range=(2.0, 2.0)).dwell_range == (2.0, 2.0)
    assert ActuatorConfig(saturation=2).saturation == (2.0,)
    np.testing.assert_array_equal(ActuatorConfig(saturation=2).saturation_vector(3), [2.0, 2.0, 2.0])


def test_the_realistic_preset_values():
    topo = Topology.from_edges(3, [(0, 1), (1, 2), (2, 0)], pinned=[0])
    p = _preset("qbot_realistic", WMR, SimpleNamespace(topology=topo))
    q = QBOT_2E
    assert p["links"] == LinkConfig(delay=q["delay"], max_delay=q["max_delay"], loss=q["loss"], burst_enter=q["burst_enter"],
                                    burst_exit=q["burst_exit"])
    assert p["actuators"] == ActuatorConfig(lag=q["lag"], saturation=q["saturation"], max_wheel_speed=q["max_wheel_speed"],
                                            wheel_base=q["wheel_base"])
    assert p["sensing"] == SensingConfig(noise_std=q["noise_std"], bias_std=q["bias_std"]) and any(p["sensing"].bias_std)
    assert p["mismatch"] == MismatchConfig(gain_error=q["gain_error"], disturbance_scale=q["disturbance_scale"])
    assert p["switching"].dwell_range == q["dwell_range"] and len(p["switching"].topologies) == 2
    symmetric = Topology.from_edges(3, [(0, 1), (1, 0), (1, 2), (2, 1)], pinned=[0])
    assert _preset("qbot_realistic", WMR, SimpleNamespace(topology=symmetric))["switching"] is None  # its own closure: nothing to switch to
    env = hmas_formation_v0.parallel_env(scenario="qbot_realistic", order=3)
    assert env.config.actuators.saturation == (20.0,) and env.config.actuators.lag == q["lag"]
    np.testing.assert_allclose(env.config.sensing.noise_std, (2e-3, 1e-2, 5e-2), rtol=1e-12)
    assert not any(env.config.sensing.bias_std)


def test_feasibility_warnings_at_the_exact_limits():
    from ftform_env.config import HMASConfig
    from ftform_env.references import make_wmr_reference

    ref = make_wmr_reference("varying")
    t = np.linspace(0.0, 20.0, 2001)
    need_w = float(np.abs(ref.rates(t)["domega0"]).max())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # exactly the need: no warning
        wmr_formation_v0.parallel_env(reference="varying", actuators={"saturation": (need_w, 5.0)})
    with pytest.warns(UserWarning, match=r"^actuators.saturation / max_angular_accel = 0.001 rad/s² is below the reference's own peak angular acceleration"):
        wmr_formation_v0.parallel_env(reference="varying", actuators={"saturation": (0.001, 5.0)})
    circ = make_wmr_reference("circle").rates(t)
    need_v = float(np.max(np.abs(circ["v0"]) + np.abs(circ["omega0"]) * 0.235 / 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wmr_formation_v0.parallel_env(actuators={"max_wheel_speed": need_v})
    cfg = HMASConfig.from_options()
    _, u0 = cfg.reference.evaluate(np.linspace(0.0, cfg.max_cycles * cfg.dt, 2001), cfg.order, cfg.dim)
    need_u = float(np.abs(u0).max())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hmas_formation_v0.parallel_env(actuators={"saturation": need_u})
    with pytest.warns(UserWarning, match=r"is below the leader's own peak input \|u0\| = .*: the formation cannot be tracked exactly$"):
        hmas_formation_v0.parallel_env(actuators={"saturation": 0.9 * need_u})


# ---------------------------------------------------------------- the graph schedule and the link channel, directly
from ftform_env.channels import GraphSchedule, LinkChannel  # noqa: E402


def test_graph_schedule_of_one_graph():
    topo = Topology.from_edges(4, [(0, 1), (0, 2), (1, 2), (2, 3)], pinned=[0])
    s = GraphSchedule.single(topo)
    assert s.n == 4 and s.T == 1 and not s.switching and s.K == 2
    # union edges j -> i ordered by receiver, then sender
    assert s.dst.tolist() == [1, 2, 2, 3] and s.src.tolist() == [0, 0, 1, 2]
    assert s.src.dtype == np.int64 and s.dst.dtype == np.int64
    assert s.slot_edge[0].tolist() == [[-1, -1], [0, -1], [1, 2], [3, -1]]
    assert s.slot_edge_safe[0].tolist() == [[0, 0], [0, 0], [1, 2], [3, 0]]
    np.testing.assert_array_equal(s.slot_weight[0], [[0, 0], [1, 0], [1, 1], [1, 0]])
    at, seq = s.draw(np.random.default_rng(0), 100)
    assert at.shape == (0,) and at.dtype == np.int64 and seq.tolist() == [0] and seq.dtype == np.int64
    assert s.max_switches(100) == 0
    chain = GraphSchedule.single(Topology.chain(3))
    assert chain.K == 1  # in-degree 1 everywhere
    lone = GraphSchedule.single(Topology.chain(1))
    assert lone.K == 1 and lone.src.size == 0  # at least one (empty) slot


@pytest.mark.parametrize("max_cycles,want", [(9, [5]), (10, [5, 10]), (14, [5, 10])])
def test_time_triggered_draw(max_cycles, want):
    s = GraphSchedule([(Topology.paper().A, Topology.paper().b)] * 3, dwell_steps=5)
    at, seq = s.draw(np.random.default_rng(0), max_cycles)
    assert at.tolist() == want and at.dtype == np.int64
    assert seq.tolist() == [k % 3 for k in range(len(want) + 1)] and seq.dtype == np.int64
    assert s.max_switches(max_cycles) == max_cycles // 5 + 1


def test_random_dwell_draw_with_equal_bounds_and_max_switches():
    g = (Topology.paper().A, Topology.paper().b)
    s = GraphSchedule([g, g, g], dwell_range_steps=(2, 2))
    at, seq = s.draw(np.random.default_rng(1), 10)
    assert s.max_switches(10) == 10 // 2 + 1 == at.size and seq.size == at.size + 1
    assert at.tolist() == [2, 4, 6, 8, 10, 12] and at.dtype == np.int64 and seq.dtype == np.int64
    assert np.all(np.diff(seq) % 3 != 0)  # always to another graph
    wide = GraphSchedule([g, g], dwell_range_steps=(3, 7))
    assert wide.max_switches(20) == 20 // 3 + 1


def test_schedule_from_config_rounding_and_validation():
    ring, paper = Topology.ring(3), Topology.paper()

    def build(**kw):
        return GraphSchedule.from_config(SwitchingConfig(**kw), 3, lambda spec: Topology.paper() if spec == "paper" else spec, 0.01)

    assert build(topologies=(paper, ring), dwell=0.004).dwell_steps == 1  # under one step: every step
    assert build(topologies=(paper, ring), dwell_range=(0.004, 0.004)).dwell_range_steps == (1, 1)
    assert build(topologies=(paper, ring), dwell_range=(0.02, 0.05)).dwell_range_steps == (2, 5)
    two = (np.zeros((2, 2)), np.ones(2))
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] has 2 followers, the env has 3$"):
        build(topologies=(paper, two), dwell=1.0, connectivity="joint")
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] has 3 followers, the env has 3$"):
        build(topologies=(paper, (np.zeros((3, 3)), np.ones(2))), dwell=1.0, connectivity="joint")  # b of the wrong size
    bad = "must have finite non-negative weights and no self-loops$"
    for A, b in [(-np.eye(3)[[1, 2, 0]], np.ones(3)), (np.eye(3), np.ones(3)), (np.zeros((3, 3)), np.array([1.0, np.nan, 0])),
                 (np.zeros((3, 3)), np.array([1.0, -1.0, 0])), (np.where(np.eye(3, k=1) > 0, np.inf, 0.0), np.ones(3))]:
        with pytest.raises(ValueError, match=r"^switching.topologies\[1\] " + bad):
            build(topologies=(paper, (A, b)), dwell=1.0, connectivity="joint")
    A0 = np.zeros((3, 3))
    with pytest.raises(ValueError, match=r"^switching schedule is not jointly connected: in the union of its graphs the leader cannot reach follower_1, follower_2$"):
        build(topologies=((A0, np.array([1.0, 0, 0])), (A0, np.array([1.0, 0, 0]))), dwell=1.0, connectivity="joint")


def test_link_channel_is_ideal_unless_forced():
    src = np.array([0, 1, 2])
    assert LinkChannel(LinkConfig(), 2, src, 3).ideal is True
    assert LinkChannel(LinkConfig(), 2, src, 3, force_general=True).ideal is False
    ch = LinkChannel(LinkConfig(delay=1), 2, [0, 1], 3)
    assert ch.src.dtype == np.int64 and ch.H == 2 and ch.E == 2


def test_link_channel_starts_in_the_good_state_with_exact_keys():
    # bursts that (practically) never start: nothing is lost, whatever the bad state would do
    env = wmr_formation_v0.parallel_env(message_dim=2, links=dict(burst_enter=1e-9, burst_exit=1e-9))
    env.reset(seed=0)
    ch = env.core.links
    assert ch.key.dtype == np.uint64 and ch.key[0] == env.core._keys["links"][0] and int(ch.key[0]) > 2**53
    for _ in range(20):
        env.step({a: np.zeros(4) for a in env.agents})
        assert not ch.bad.any() and np.all(ch.age == 0)


def test_feasibility_uses_each_axis_own_limit_and_merge_names_the_group():
    with pytest.warns(UserWarning, match=r"^actuators.saturation / max_angular_accel = 0.01 rad/s²"):
        wmr_formation_v0.parallel_env(reference="varying", max_angular_accel=0.01)
    with pytest.warns(UserWarning, match=r"^actuators.saturation / max_linear_accel = 0.001 m/s²"):
        wmr_formation_v0.parallel_env(reference="varying", max_linear_accel=0.001)
    with pytest.raises(TypeError, match=r"^unknown links option\(s\): 'dely' \(did you mean 'delay'\?\)"):
        wmr_formation_v0.parallel_env(links={"dely": 1})
