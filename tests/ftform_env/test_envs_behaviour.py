"""Determinism, locality, integration accuracy and bad input of the formation envs."""
import numpy as np
import pytest

from ftform_env import Topology, hmas_formation_v0, wmr_formation_v0


def _rollout(env, seed, steps, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [np.concatenate([obs[a] for a in env.possible_agents])]
    dist = [np.concatenate([info[a]["disturbance"] for a in env.possible_agents])]
    for _ in range(steps):
        acts = {a: rng.uniform(-0.3, 0.3, env.action_space(a).shape) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        out.append(np.concatenate([obs[a] for a in env.possible_agents]))
        dist.append(np.concatenate([info[a]["disturbance"] for a in env.possible_agents]))
    return np.array(out), np.array(dist)


@pytest.mark.parametrize("mod", [wmr_formation_v0, hmas_formation_v0], ids=["wmr", "hmas"])
@pytest.mark.parametrize("disturbance", ["multisine", "smooth_random", "constant"])
def test_same_seed_same_rollout_over_200_steps(mod, disturbance):
    o1, d1 = _rollout(mod.parallel_env(disturbance=disturbance, message_dim=1), 7, 200)
    o2, d2 = _rollout(mod.parallel_env(disturbance=disturbance, message_dim=1), 7, 200)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(d1, d2)
    assert np.abs(d1).max() > 0
    o3, d3 = _rollout(mod.parallel_env(disturbance=disturbance, message_dim=1), 8, 200)
    assert not np.allclose(o1[0], o3[0]) and not np.allclose(d1, d3)


def test_disturbance_seed_option_redraws_only_the_disturbance():
    env = wmr_formation_v0.parallel_env()
    o1, i1 = env.reset(seed=1)
    o2, i2 = env.reset(seed=1, options={"disturbance_seed": 99})
    np.testing.assert_array_equal(o1["follower_0"], o2["follower_0"])
    assert not np.allclose(i1["follower_0"]["disturbance"], i2["follower_0"]["disturbance"])


def test_unseeded_reset_continues_the_stream():
    env = wmr_formation_v0.parallel_env()
    a, _ = env.reset(seed=0)
    b, _ = env.reset()
    assert not np.allclose(a["follower_0"], b["follower_0"])
    env2 = wmr_formation_v0.parallel_env()
    env2.reset(seed=0)
    c, _ = env2.reset()
    np.testing.assert_array_equal(b["follower_0"], c["follower_0"])


def test_disturbance_respects_declared_bound():
    for name in ("multisine", "smooth_random", "constant"):
        env = wmr_formation_v0.parallel_env(disturbance=name, max_cycles=300)
        _, d = _rollout(env, 0, 299)
        bound = env.config.disturbance.bound(2)
        assert np.all(np.abs(d.reshape(len(d), -1, 2)) <= bound + 1e-12), name


# ----------------------------------------------------------------------------- locality
def _line_graph():
    # follower_0 pinned; 0 -> 1 -> 2 -> 3; follower_3 also hears follower_0.
    return Topology.from_edges(4, [(0, 1), (1, 2), (2, 3), (0, 3)], pinned=[0])


@pytest.mark.parametrize("mod,state_len", [(wmr_formation_v0, 5), (hmas_formation_v0, 6)], ids=["wmr", "hmas"])
def test_locality(mod, state_len):
    env = mod.parallel_env(topology=_line_graph(), message_dim=2)
    env.reset(seed=0)
    core = env.core
    base = core.observe()[0].copy()
    arr = core.x if mod is wmr_formation_v0 else core.q
    # follower_1 is an in-neighbour of follower_2 only; follower_3 of nobody.
    arr[0, 3] += 0.37
    core.communicate()  # re-run this step's exchange on the edited state
    after = core.observe()[0]
    np.testing.assert_array_equal(after[:3], base[:3])
    assert not np.allclose(after[3], base[3])
    arr[0, 3] -= 0.37
    arr[0, 1] += 0.37
    core.communicate()
    after = core.observe()[0]
    np.testing.assert_array_equal(after[[0, 3]], base[[0, 3]])
    assert not np.allclose(after[1], base[1]) and not np.allclose(after[2], base[2])
    # messages of follower_1 reach follower_2 only, one step later
    env.reset(seed=0)
    acts = {a: np.zeros(env.action_space(a).shape) for a in env.agents}
    acts["follower_1"][-2:] = [3.0, -4.0]
    obs = env.step(acts)[0]
    lay = env.observation_layout
    nb2 = obs["follower_2"][lay["neighbors"]].reshape(-1, lay["neighbor_size"])
    np.testing.assert_allclose(nb2[0, -4:-2], [3.0, -4.0])
    for a in ("follower_0", "follower_1", "follower_3"):
        nb = obs[a][lay["neighbors"]].reshape(-1, lay["neighbor_size"])
        assert not np.any(np.isclose(nb[:, -4:-2], [3.0, -4.0]).all(axis=1))


def test_unpinned_hmas_follower_does_not_see_leader():
    env = hmas_formation_v0.parallel_env(topology=_line_graph())
    obs, _ = env.reset(seed=0)
    lay = env.observation_layout
    assert np.any(obs["follower_0"][lay["leader"]] != 0)
    assert np.all(obs["follower_2"][lay["leader"]] == 0) and np.all(obs["follower_2"][lay["leader_input"]] == 0)


# Integration accuracy against independent references: tests/ftform_env/test_reference_dynamics.py.


# ----------------------------------------------------------------------------- bad input
@pytest.fixture
def wmr():
    env = wmr_formation_v0.parallel_env()
    env.reset(seed=0)
    return env


def _zeros(env):
    return {a: np.zeros(env.action_space(a).shape) for a in env.agents}


def test_nan_action_names_agent(wmr):
    acts = _zeros(wmr)
    acts["follower_1"][0] = np.nan
    with pytest.raises(ValueError, match="follower_1"):
        wmr.step(acts)


def test_inf_action_names_agent(wmr):
    acts = _zeros(wmr)
    acts["follower_2"][1] = np.inf
    with pytest.raises(ValueError, match="follower_2"):
        wmr.step(acts)


def test_wrong_shape_action_names_agent(wmr):
    acts = _zeros(wmr)
    acts["follower_0"] = np.zeros(3)
    with pytest.raises(ValueError, match="follower_0"):
        wmr.step(acts)


def test_missing_and_unknown_agents(wmr):
    acts = _zeros(wmr)
    del acts["follower_2"]
    with pytest.raises(KeyError, match="follower_2"):
        wmr.step(acts)
    acts = _zeros(wmr)
    acts["follower_9"] = np.zeros(2)
    with pytest.raises(KeyError, match="follower_9"):
        wmr.step(acts)
    with pytest.raises(KeyError, match="follower_7"):
        wmr.observation_space("follower_7")


def test_unknown_config_option_is_rejected():
    with pytest.raises(TypeError, match="max_cycle.*did you mean 'max_cycles'"):
        wmr_formation_v0.parallel_env(max_cycle=10)


@pytest.mark.parametrize("field,value", [("dt", 0.0), ("dt", -0.01), ("dt", float("nan")), ("substeps", 0), ("max_cycles", 0), ("message_dim", -1), ("max_linear_accel", 0.0)])
def test_bad_numbers_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        wmr_formation_v0.parallel_env(**{field: value})


def test_invalid_graph_names_unreachable_followers():
    A = np.zeros((3, 3))
    A[1, 0] = 1  # 0 -> 1, nobody reaches 2
    with pytest.raises(ValueError, match="follower_2"):
        wmr_formation_v0.parallel_env(topology=Topology(A, np.array([1.0, 0, 0])))


def test_bad_initial_state_and_step_after_end():
    env = wmr_formation_v0.parallel_env(max_cycles=1)
    with pytest.raises(ValueError, match="initial_state"):
        env.reset(options={"initial_state": np.zeros((2, 5))})
    with pytest.raises(ValueError, match="initial_state"):
        env.reset(options={"initial_state": np.full((3, 5), np.nan)})
    env.reset(seed=0)
    env.step(_zeros(env))
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: np.zeros(2) for a in env.possible_agents})


def test_divergence_terminates_without_nan():
    env = wmr_formation_v0.parallel_env(divergence_radius=0.5, max_cycles=5000)
    env.reset(seed=0)
    acts = {a: np.array([0.0, 1.0]) for a in env.agents}
    for k in range(5000):
        obs, rew, term, trunc, info = env.step(acts)
        assert all(np.all(np.isfinite(o)) for o in obs.values())
        if any(term.values()):
            break
    assert all(term.values()) and not any(trunc.values())
    assert info["follower_0"]["diverged"] == 1.0
    assert env.agents == []


def test_actions_are_clipped_to_physical_limits(wmr):
    acts = {a: np.array([5.0, -7.0]) for a in wmr.agents}
    info = wmr.step(acts)[4]
    np.testing.assert_allclose(info["follower_0"]["applied_input"], [10.0, -5.0])
