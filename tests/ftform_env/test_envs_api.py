"""The envs against PettingZoo's, Gymnasium's and SB3's own checkers and client needs."""
import pickle

import gymnasium
import numpy as np
import pytest
from pettingzoo.test.state_test import test_parallel_env as pz_state_test

import ftform_env
from ftform_env import hmas_formation_v0, wmr_formation_v0

MODULES = [wmr_formation_v0, hmas_formation_v0]


def test_unknown_reset_option_warns_once_and_is_ignored():
    env = wmr_formation_v0.parallel_env()
    ref, _ = wmr_formation_v0.parallel_env().reset(seed=0)
    with pytest.warns(UserWarning, match=r"ignores unknown reset option\(s\) 'initial_stat' \(did you mean 'initial_state'\?\)"):
        obs, _ = env.reset(seed=0, options={"initial_stat": np.zeros((3, 5))})
    for a in obs:
        np.testing.assert_array_equal(obs[a], ref[a])  # ignored: the seeded start, not zeros
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0, options={"initial_stat": 1})  # the same name warns only once
    with pytest.warns(UserWarning, match="'other'"):
        env.reset(seed=0, options={"other": 1})


def test_known_reset_options_stay_strict():
    env = wmr_formation_v0.parallel_env()
    with pytest.raises(ValueError, match=r"options\['initial_state'\] must have shape"):
        env.reset(seed=0, options={"initial_state": np.zeros(4)})
    with pytest.raises(TypeError, match=r"options\['initial_state'\] must be real numbers"):
        env.reset(seed=0, options={"initial_state": np.full((3, 5), "a")})
    with pytest.raises(ValueError, match=r"options\['disturbance_seed'\] must be an integer >= 0"):
        env.reset(seed=0, options={"disturbance_seed": -2})
    with pytest.raises(TypeError, match="options must be None or a dict"):
        env.reset(seed=0, options=[("initial_state", 1)])


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_render_accepts_rllibs_positional_mode(mod):
    env = mod.parallel_env(render_mode="rgb_array", max_cycles=20)
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    frame = env.render("ignored-positional-mode")  # RLlib passes one
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_state(mod):
    env = mod.parallel_env(max_cycles=30)
    pz_state_test(env)
    # state() also holds after every step, not only after reset
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
        s = env.state()
        assert env.state_space.contains(s) and np.all(np.isfinite(s))


def test_human_mode_without_display_says_why_once(monkeypatch):
    import warnings

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = wmr_formation_v0.parallel_env(render_mode="human")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="display"):
        assert env.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.render() is None  # warned once


def test_final_step_has_every_entry_and_agents_list():
    env = wmr_formation_v0.parallel_env(max_cycles=3)
    env.reset(seed=0)
    for k in range(3):
        assert env.agents == env.possible_agents
        out = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        for d in out:
            assert set(d) == set(env.possible_agents)
    assert all(out[3].values()) and not any(out[2].values())
    assert env.agents == []
    assert all(isinstance(r, float) for r in out[1].values())


def test_infos_fixed_at_reset():
    env = wmr_formation_v0.parallel_env(max_cycles=5)
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step({a: np.zeros(2) for a in env.agents})
    for a in env.possible_agents:
        assert info0[a].keys() == info1[a].keys()
        for k in info0[a]:
            assert np.shape(info0[a][k]) == np.shape(info1[a][k])
            assert np.issubdtype(np.asarray(info1[a][k]).dtype, np.number)


def test_fresh_info_dicts_every_step():
    env = wmr_formation_v0.parallel_env(max_cycles=5)
    env.reset(seed=0)
    i1 = env.step({a: np.zeros(2) for a in env.agents})[4]
    i1["follower_0"]["terminal_observation"] = 1
    i2 = env.step({a: np.zeros(2) for a in env.agents})[4]
    assert "terminal_observation" not in i2["follower_0"]


@pytest.mark.parametrize("env_id", list(ftform_env.ENV_IDS))
def test_gymnasium_joint_view_checkers(env_id):
    from gymnasium.utils.env_checker import check_env

    try:  # the RL extra is optional for the core env tests
        from stable_baselines3.common.env_checker import check_env as sb3_check_env
    except ImportError:
        sb3_check_env = None

    env = gymnasium.make(env_id, max_cycles=50, render_mode="rgb_array")
    # 'human' needs a display, so the render check runs on the rgb_array env only.
    check_env(env.unwrapped, skip_render_check=True)
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    env.reset(seed=0)
    env_render_passive_checker(env.unwrapped)
    if sb3_check_env is not None:
        sb3_check_env(gymnasium.make(env_id, max_cycles=50).unwrapped)
    assert "rgb_array" in env.metadata["render_modes"]


def test_make_passes_config_and_no_import_form():
    env = gymnasium.make("ftform_env:ftform/WMRFormation-v0", topology="chain", n_followers=4, message_dim=2)
    assert env.observation_space.shape[0] == 4 * env.unwrapped.parallel.core.obs_dim
    assert env.action_space.shape == (16,)


def test_make_vec_sync_reset_reproducible():
    venv = gymnasium.make_vec("ftform/WMRFormation-v0", num_envs=4, vectorization_mode="sync")
    o1, _ = venv.reset(seed=0)
    o2, _ = venv.reset(seed=0)
    np.testing.assert_array_equal(o1, o2)
    assert not np.allclose(o1[0], o1[1])  # each sub-env gets its own seed
    venv.close()


def test_pettingzoo_registry():
    import pettingzoo

    if not hasattr(pettingzoo, "make"):
        pytest.skip("pettingzoo without registry")
    env = pettingzoo.make("parallel", "ftform/WMRFormation-v0", max_cycles=10)
    assert env.metadata["name"] == "wmr_formation_v0"
    assert env.config.max_cycles == 10


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_pickle_round_trip(mod):
    env = mod.parallel_env(max_cycles=20, render_mode="rgb_array")
    env.reset(seed=3)
    acts = {a: np.full(env.action_space(a).shape, 0.3) for a in env.agents}
    env.step(acts)
    clone = pickle.loads(pickle.dumps(env))
    o1 = env.step(acts)[0]
    o2 = clone.step(acts)[0]
    for a in o1:
        np.testing.assert_array_equal(o1[a], o2[a])
    pickle.loads(pickle.dumps(env.observation_space("follower_0")))
    g = gymnasium.make("ftform/HMASFormation-v0").unwrapped
    pickle.loads(pickle.dumps(g))


def test_returned_arrays_are_copies():
    env = wmr_formation_v0.parallel_env()
    obs, info = env.reset(seed=0)
    obs["follower_0"][:] = 123.0
    info["follower_0"]["disturbance"][:] = 5.0
    s = env.state()
    s[:] = 7.0
    o2 = env.step({a: np.zeros(2) for a in env.agents})[0]
    assert not np.any(o2["follower_0"] == 123.0)
    assert not np.any(env.state() == 7.0)


def test_observations_inside_space_and_float32():
    env = hmas_formation_v0.parallel_env(message_dim=3, topology="random", n_followers=5)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        for a, o in obs.items():
            assert o.dtype == np.float32 and env.observation_space(a).contains(o)
        obs = env.step({a: env.action_space(a).sample() for a in env.agents})[0]


def test_import_is_light():
    import subprocess
    import sys

    code = "import sys, ftform_env; bad=[m for m in ('torch','stable_baselines3','matplotlib') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_joint_view_exposes_the_core_for_baselines():
    import gymnasium

    from baselines import FixedTimeWMRPolicy

    env = gymnasium.make("ftform/WMRFormation-v0", message_dim=2, max_cycles=5)
    policy = FixedTimeWMRPolicy(env.unwrapped)
    obs, _ = env.reset(seed=0)
    policy.reset()
    n = env.unwrapped.n_agents
    for _ in range(3):
        act = policy(obs.reshape(n, -1))
        obs, *_ = env.step(act.reshape(-1).astype(np.float32))
    assert env.unwrapped.core is env.unwrapped.parallel.core
