"""The test-only point-robot model (tests/ftform_env/point_model.py): a model added as one module
plus one registration line gets its env ids, module, env classes and vector env, and
runs on the default backend."""
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import ftform_env
from ftform_env import simulation
from ftform_env.model_registry import get_model, model_names, register_model
from ftform_env.robot_model import RobotModel
from ftform_env.simulation import TeamBatch
from tests.ftform_env.point_model import PointConfig, PointModel, point_formation_v0

IDS = ("ftform/PointFormation-v0", "ftform/PointFormationRealistic-v0")


def test_registration_generates_module_ids_and_classes():
    assert "point" in model_names() and isinstance(get_model("point"), PointModel)
    assert ftform_env.point_formation_v0 is point_formation_v0
    for env_id in IDS:
        assert env_id in gymnasium.registry and env_id in ftform_env.ENV_IDS
    env = point_formation_v0.parallel_env()
    assert type(env).__name__ == "PointFormationEnv" and type(env).__module__ == "ftform_env.point_formation_v0"
    assert "single-integrator" in type(env).__doc__
    vec = point_formation_v0.vector_env(2)
    assert type(vec).__name__ == "PointFormationVectorEnv" and vec.core.batch == 2
    assert gymnasium.make(IDS[1]).unwrapped.parallel.config.scenario == "qbot_realistic"


@pytest.mark.parametrize("scenario", ["ideal", "qbot_realistic"])
def test_parallel_api(scenario):
    parallel_api_test(point_formation_v0.parallel_env(scenario=scenario, max_cycles=60, message_dim=1), num_cycles=60)


def test_default_backend_runs_numpy_with_one_notice(monkeypatch):
    monkeypatch.setattr(simulation, "_noticed", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        envs = [point_formation_v0.parallel_env(scenario="qbot_realistic") for _ in range(2)]
    notices = [w for w in caught if "no compiled kernels" in str(w.message)]
    assert len(notices) == 1 and "'point'" in str(notices[0].message)
    env = envs[0]
    assert env.core.backend == "numpy"
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(200):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        assert all(np.isfinite(o).all() for o in obs.values())
        total += sum(rew.values())
        if any(term.values()) or any(trunc.values()):
            break
    assert np.isfinite(total) and total < 0
    err = info["follower_0"]["formation_error"]
    assert err.shape == (2,) and np.isfinite(err).all()


def test_vector_env_matches_single_envs():
    B, steps = 3, 40
    vec = gymnasium.make_vec(IDS[1], num_envs=B, vectorization_mode="vector_entry_point", max_cycles=30)
    singles = [gymnasium.make(IDS[1], max_cycles=30) for _ in range(B)]
    obs, _ = vec.reset(seed=11)
    for k, e in enumerate(singles):
        o, _ = e.reset(seed=11 + k)
        np.testing.assert_array_equal(obs[k], o)
    rng = np.random.default_rng(1)
    done = [False] * B
    for _ in range(steps):
        act = rng.uniform(-1, 1, size=vec.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, _ = vec.step(act)
        for k, e in enumerate(singles):
            if done[k]:  # NEXT_STEP autoreset: this step resets sub-env k
                o, _ = e.reset()
                r, t, tr = 0.0, False, False
            else:
                o, r, t, tr, _ = e.step(act[k])
            done[k] = t or tr
            np.testing.assert_array_equal(obs[k], o)
            assert rew[k] == r and term[k] == t and trunc[k] == tr


def test_same_seed_same_rollout_and_seeds_differ():
    def roll(seed):
        env = point_formation_v0.parallel_env(scenario="qbot_realistic", max_cycles=50)
        env.reset(seed=seed)
        out = []
        for _ in range(50):
            o, *_ = env.step({a: np.full(2, 0.1, np.float32) for a in env.agents})
            out.append(o["follower_1"])
        return np.array(out)

    np.testing.assert_array_equal(roll(5), roll(5))
    assert not np.array_equal(roll(5), roll(6))


def test_control_spec_and_state():
    env = point_formation_v0.parallel_env(n_followers=4, topology="ring")
    env.reset(seed=0)
    spec = env.control_spec()
    assert spec.family == "point" and spec.n == 4 and spec.input_dim == 2 and spec.omega0_min is None
    np.testing.assert_array_equal(spec.input_scale, [2.0, 2.0])
    assert env.state().shape == (4 * 2 + 5,)


def test_render_frame():
    pytest.importorskip("PIL")
    env = point_formation_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_registry_rejects_bad_models():
    assert register_model(get_model("point")) is point_formation_v0  # the same instance again: its module
    with pytest.raises(ValueError, match="already registered"):
        register_model(PointModel())
    with pytest.raises(TypeError, match="RobotModel instance"):
        register_model(PointModel)

    class BadName(PointModel):
        name = "Bad-Name"

    with pytest.raises(ValueError, match="model name"):
        register_model(BadName())

    class WrongConfig(PointModel):
        name = "wrong_config"

    with pytest.raises(ValueError, match="model_name is 'point'"):
        register_model(WrongConfig())
    with pytest.raises(KeyError, match="no robot model 'nope'"):
        get_model("nope")


def test_core_rejects_a_config_of_another_model():
    with pytest.raises(TypeError, match="needs a PointConfig"):
        TeamBatch(get_model("point"), ftform_env.WMRConfig())
    assert isinstance(TeamBatch(get_model("point"), PointConfig(), batch=2), TeamBatch)


def test_unimplemented_hook_names_itself():
    class Empty(RobotModel):
        name = "empty"

    with pytest.raises(NotImplementedError):
        Empty().input_dim(None)
