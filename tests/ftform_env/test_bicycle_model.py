"""The test-only kinematic-bicycle model (tests/ftform_env/bicycle_model.py): a model that
writes only its own part (the right-hand side with its parameter vector, the leader, the
own block and the observation blocks) and takes setup, reset, integration, the divergence
check, cost, infos and state from the core."""
import pathlib

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from ftform_env import kernels
from ftform_env.model_registry import get_model
from ftform_env.robot_model import RobotModel
from ftform_env.simulation import TeamBatch, spawn_streams
from tests.ftform_env.bicycle_model import BicycleConfig, bicycle_formation_v0


def test_the_model_file_is_short():
    lines = pathlib.Path(__file__).with_name("bicycle_model.py").read_text(encoding="utf-8").count("\n")
    assert lines <= 120, f"bicycle_model.py has {lines} lines"


@pytest.mark.parametrize("message_dim", [0, 1])
def test_parallel_api(message_dim):
    parallel_api_test(bicycle_formation_v0.parallel_env(max_cycles=60, message_dim=message_dim), num_cycles=60)


def test_gymnasium_checker_and_layout():
    from gymnasium.utils.env_checker import check_env

    check_env(gymnasium.make("ftform/BicycleFormation-v0", max_cycles=20).unwrapped, skip_render_check=True)
    env = bicycle_formation_v0.parallel_env(n_followers=4, topology="ring", message_dim=1)
    obs, _ = env.reset(seed=0)
    lay, core = env.core.layout, env.core
    assert (lay["own"], lay["leader_velocity"], lay["pinned"], lay["leader_age"]) == (slice(0, 4), slice(4, 6), slice(6, 7), slice(7, 8))
    assert lay["neighbor_size"] == 4 + 1 + 2 and core.obs_dim == 8 + core.K * 7
    np.testing.assert_array_equal(obs["follower_0"][:4], core.own[0, 0].astype(np.float32))
    assert env.state().shape == (4 * 4 + 4 + 1,) and get_model("bicycle").input_names(core.config) == ("a [m/s²]", "δ [rad]")


def _roll(seed, steps=50, **kw):
    env = bicycle_formation_v0.parallel_env(max_cycles=steps, **kw)
    env.reset(seed=seed)
    out = []
    for _ in range(steps):
        o, r, *_ = env.step({a: np.array([0.3, 0.2], np.float32) for a in env.agents})
        out.append(np.concatenate([o["follower_1"], [r["follower_1"]]]))
    return np.array(out)


def test_same_seed_same_rollout_and_seeds_differ():
    np.testing.assert_array_equal(_roll(5), _roll(5))
    assert not np.array_equal(_roll(5), _roll(6))


def test_the_wheelbase_enters_through_the_parameter_vector():
    def turn(wheelbase):
        core = TeamBatch(get_model("bicycle"), BicycleConfig(wheelbase=wheelbase, disturbance="none"), batch=2)
        core.reset(None, [spawn_streams(b) for b in range(2)])
        th0 = core.x[..., 2].copy()
        for _ in range(5):
            core.step(np.tile([1.0, 0.5], (2, core.n, 1)))
        np.testing.assert_array_equal(core.parameters, [wheelbase])
        return core.x[..., 2] - th0

    turn_short, turn_long = turn(0.3), turn(0.6)
    assert turn_short.min() > 1e-3
    np.testing.assert_allclose(turn_short, 2.0 * turn_long, rtol=1e-12)  # θ̇ = v tan δ / L


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
@pytest.mark.parametrize("conditions", [{}, dict(sensing=dict(noise_std=0.01, bias_std=0.005), actuators=dict(lag=0.05))])
def test_generated_integrator_matches_numpy(conditions):
    def run(backend):
        with kernels.use(backend):
            return _roll(3, n_followers=4, topology="ring", **conditions)

    np.testing.assert_allclose(run("numba"), run("numpy"), rtol=1e-9, atol=1e-9)


def test_a_model_that_declares_nothing_is_refused_by_name():
    class Bare(RobotModel):
        name = "bare"

    for hook, args in (("setup", (None,)), ("input_dim", (None,)), ("reset", (None, [], [], None)),
                       ("integrate", (None, None)), ("state", (None,))):
        with pytest.raises(NotImplementedError, match="Bare"):
            getattr(Bare(), hook)(*args)
