"""The residual formulation (agents/residual.py): α = 0 is the baseline bit for bit, a
zero-initialised network's residual is exactly zero, the residual observation, the
observer fed with the final input, pure RL, and the light package import."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from ftform_env import wmr_formation_v0
from ftform_env.simulation import spawn_streams

from agents.common import DEFAULT_ENV, core_env, make_core, scenario_kwargs
from agents.residual import (
    ResidualAgent,
    ResidualController,
    alpha_vector,
    observation_scale,
    residual_obs_dim,
    zero_init_residual_head,
)
from baselines.policies import FixedTimeWMRPolicy

torch.set_num_threads(1)


def pz_env(**kw):
    return wmr_formation_v0.parallel_env(**dict(DEFAULT_ENV, **kw))


def rollout_actions(make_policy, steps=200, seed=3, **env_kw):
    env = pz_env(**env_kw)
    pol = make_policy(env)
    obs, _ = env.reset(seed=seed)
    pol.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = pol(obs)
        out.append(np.stack([a[k] for k in env.possible_agents]))
        obs, *_ = env.step(a)
    return np.asarray(out), env


@pytest.fixture(scope="module")
def baseline_200():
    return rollout_actions(FixedTimeWMRPolicy)[0]


def test_alpha_zero_reproduces_the_baseline_bit_for_bit(baseline_200):
    rng = np.random.default_rng(0)
    noisy = lambda r: rng.uniform(-1, 1, size=(r.shape[0], 2))  # noqa: E731  a wild residual, gated by α = 0
    acts, _ = rollout_actions(lambda e: ResidualAgent(e, residual_fn=noisy, alpha=0.0))
    assert acts.shape == (200, 3, 4)
    np.testing.assert_array_equal(acts, baseline_200)
    # and the residual does act when α > 0
    acts, _ = rollout_actions(lambda e: ResidualAgent(e, residual_fn=noisy, alpha=0.3), steps=20)
    assert np.abs(acts - baseline_200[:20]).max() > 0.05


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_zero_initialised_network_gives_exactly_zero_residual(algo, baseline_200):
    from stable_baselines3 import PPO, SAC

    from agents.loading import predictor
    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=50), teams=1)
    cls = PPO if algo == "ppo" else SAC
    kw = dict(n_steps=16, batch_size=16) if algo == "ppo" else dict(buffer_size=100, learning_starts=0)
    model = cls("MlpPolicy", venv, policy_kwargs=dict(net_arch=[8, 8]), seed=0, device="cpu", **kw)
    zero_init_residual_head(model, log_std_init=-2.0)
    venv.seed(0)
    obs = venv.reset()
    a, _ = model.predict(obs, deterministic=True)
    assert a.dtype == np.float32 and np.all(a == 0.0)  # step 0: exactly zero
    if algo == "ppo":
        assert torch.all(model.policy.log_std == -2.0)
    else:
        assert torch.all(model.policy.actor.log_std.bias == -2.0)
    # exactly zero for any input, so with α = 0.3 the whole rollout is the baseline's
    acts, _ = rollout_actions(lambda e: ResidualAgent(e, residual_fn=predictor(model), alpha=0.3))
    np.testing.assert_array_equal(acts, baseline_200)


def test_residual_observation_layout_and_scales():
    core = make_core(DEFAULT_ENV, 2)
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    c = ResidualController(core_env(core))
    assert c.obs_dim == residual_obs_dim(core) == core.obs_dim + 4 * core.input_dim
    r = c.observe(core.observe())
    assert r.shape == (2, core.n, c.obs_dim) and r.dtype == np.float32
    O, I = core.obs_dim, core.input_dim
    base = c._base
    np.testing.assert_array_equal(r[..., O : O + I], base[..., :I].astype(np.float32))  # a_base
    np.testing.assert_array_equal(r[..., -I:], 0.0)  # previous input, zero after reset
    assert np.all(np.abs(r) <= 10.0)
    scale = observation_scale(core)
    assert scale.shape == (O,) and np.all(scale > 0) and np.all(np.isfinite(scale))
    L = core.layout
    np.testing.assert_array_equal(scale[L["own"]], [0.25, 0.25, 0.6, 1.0, 0.5])
    act = c.combine(np.full((2, core.n, I), 0.5))
    r2 = c.observe(core.step(act)[0])
    np.testing.assert_array_equal(r2[..., -I:], act[..., :I].astype(np.float32))  # previous final input
    # pure RL: env observation and previous input only, messages zero
    p = ResidualController(core_env(core), mode="pure")
    assert p.obs_dim == O + I and p.baseline is None
    p.observe(core.observe())
    a = p.combine(np.full((2, core.n, I), 0.7))
    np.testing.assert_array_equal(a[..., :I], 0.7)
    np.testing.assert_array_equal(a[..., I:], 0.0)


def test_alpha_vector_validation():
    np.testing.assert_array_equal(alpha_vector(0.3, 2), [0.3, 0.3])
    np.testing.assert_array_equal(alpha_vector([0.1, 0.2], 2), [0.1, 0.2])
    with pytest.raises(ValueError, match="one per input component"):
        alpha_vector([0.1, 0.2, 0.3], 2)
    with pytest.raises(ValueError, match=">= 0"):
        alpha_vector(-0.1, 2)
    with pytest.raises(ValueError, match="mode"):
        ResidualController(pz_env(), mode="bogus")


def _dhat_error(sees: bool, steps=500):
    """A constant residual on the linear input: d̂ vs the true disturbance, late."""
    env = pz_env(max_cycles=steps)
    agent = ResidualAgent(env, residual_fn=lambda r: np.tile([0.0, 0.5], (r.shape[0], 1)), alpha=0.3,
                          observer_sees_residual=sees)
    obs, _ = env.reset(seed=1)
    agent.reset()
    err = []
    for k in range(steps):
        d = env.core.disturbance_at(env.core.t)[0].copy()
        act = agent(obs)
        if k >= steps - 100:
            err.append(agent.last["d_hat"][0] - d)
        obs, *_ = env.step(act)
    return np.mean(err, axis=0)  # (N, 2)


def test_the_observer_is_told_the_final_input():
    # with the correction d̂ tracks d; without it d̂ absorbs the residual α·0.5·5 = 0.75 m/s²
    # and the baseline cancels it
    good = _dhat_error(True)
    bad = _dhat_error(False)
    assert np.abs(good).max() < 0.05, good
    np.testing.assert_allclose(bad[:, 1], 0.75, atol=0.05)


def test_agent_interface_on_arrays_and_dicts():
    env = pz_env(max_cycles=20)
    agent = ResidualAgent(env)
    obs, _ = env.reset(seed=0)
    agent.reset(seed=0)
    a = agent(obs)
    assert set(a) == set(env.possible_agents) and all(v.shape == (4,) for v in a.values())
    arr = np.stack([obs[k] for k in env.possible_agents])
    agent.reset()
    np.testing.assert_array_equal(agent(arr), np.stack([a[k] for k in env.possible_agents]))
    assert agent.act(arr[None]).shape == (1, 3, 4)
    for k in ("a_base", "a_res", "u_applied", "d_hat", "s"):
        assert k in agent.last


def test_centralized_env_alpha_zero_matches_baseline(baseline_200):
    from agents.vec_adapter import CentralizedResidualEnv, make_centralized_vec_env

    env = CentralizedResidualEnv(dict(DEFAULT_ENV, max_cycles=60), alpha=0.0)
    r, _ = env.reset(seed=3)
    assert r.shape == env.observation_space.shape and r.dtype == np.float32
    acts = []
    for _ in range(50):
        r, rew, term, trunc, info = env.step(env.action_space.sample())
        acts.append(env.controller.last["action"][0].copy())
        assert np.isfinite(rew) and info["a_base"].shape == (3, 2)
    np.testing.assert_array_equal(np.asarray(acts), baseline_200[:50])
    venv = make_centralized_vec_env(2, dict(DEFAULT_ENV, max_cycles=5))
    venv.seed(0)
    o = venv.reset()
    assert o.shape == (2, env.observation_space.shape[0])
    for k in range(5):
        o, rew, done, infos = venv.step(np.zeros((2, 6), np.float32))
    assert done.all() and all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)


def test_scenario_kwargs_is_the_one_mapping():
    import dataclasses

    from ftform_env.config import WMRConfig

    assert scenario_kwargs("ideal") == {}
    with pytest.raises(ValueError, match="ideal"):
        scenario_kwargs("mars")
    if "scenario" in {f.name for f in dataclasses.fields(WMRConfig)}:
        assert scenario_kwargs("qbot_realistic") == {"scenario": "qbot_realistic"}
    else:
        with pytest.raises(ValueError, match="non-ideal conditions"):
            scenario_kwargs("qbot_realistic")


def test_importing_agents_and_ftform_env_stays_light():
    code = ("import sys, ftform_env, agents, agents.common, agents.residual, agents.metrics, agents.loading, agents.cli; "
            "bad = [m for m in ('torch', 'stable_baselines3', 'matplotlib') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


class _StubBaseline:
    """A baseline with a prescribed action (inputs and messages) and a record of what
    its observer is told."""

    def __init__(self, base):
        self.base = np.asarray(base, dtype=np.float64)
        self.last = {"s": np.zeros(self.base.shape[:2] + (2,)), "d_hat": np.zeros(self.base.shape[:2] + (2,))}
        self.applied = []

    def reset(self, ids=None):
        pass

    def act(self, obs):
        return self.base.copy()

    def observe_applied(self, a_final):
        self.applied.append(np.array(a_final, copy=True))


def test_combine_clips_scales_by_alpha_exactly_and_leaves_messages_alone():
    core = make_core(DEFAULT_ENV, 2)
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    I = core.input_dim
    base = np.zeros((2, core.n, core.action_dim))
    base[..., 0] = [[0.95, -0.2, 0.1], [-0.9, 0.0, 0.6]]
    base[..., 1] = [[0.1, 0.8, -0.97], [0.3, -0.5, 0.0]]
    base[..., I:] = np.arange(2 * core.n * (core.action_dim - I)).reshape(2, core.n, -1) * 1.5 - 4.0  # messages, beyond ±1
    stub = _StubBaseline(base)
    alpha = np.array([0.2, 0.7])
    c = ResidualController(core_env(core), alpha=alpha, baseline=stub)
    c.observe(core.observe())
    a_res = np.zeros((2, core.n, I))
    a_res[..., 0] = [[0.5, -1.0, 3.0], [-0.5, 0.25, 1.0]]  # 3.0: outside [−1, 1], taken as 1
    a_res[..., 1] = [[1.0, 0.5, -0.5], [-2.0, 0.75, -0.125]]
    act = c.combine(a_res)
    res = np.clip(a_res, -1.0, 1.0)
    want = np.clip(base[..., :I] + alpha * res, -1.0, 1.0)
    np.testing.assert_array_equal(act[..., :I], want)
    assert act[0, 0, 0] == 1.0 and act[0, 2, 1] == -1.0 and act[1, 0, 0] == -1.0  # clipped: 0.95 + 0.1, −0.97 − 0.35, −0.9 − 0.1
    assert act[0, 2, 0] == base[0, 2, 0] + 0.2  # the out-of-range residual counts as 1
    np.testing.assert_array_equal(act[..., I:], base[..., I:])  # messages untouched (not clipped, not scaled)
    np.testing.assert_array_equal(c.last["a_res"], res)
    np.testing.assert_array_equal(c.last["a_base"], base[..., :I])
    np.testing.assert_array_equal(stub.applied[-1], want)  # the observer hears the final input
    # exact α scaling where nothing clips: the step from the base is α·a_res
    unclipped = np.abs(base[..., :I] + alpha * res) < 1
    np.testing.assert_allclose((act[..., :I] - base[..., :I])[unclipped], (alpha * res)[unclipped], rtol=1e-12, atol=1e-15)
    # the previous final input is fed back in the next residual observation
    r = c.observe(core.observe())
    np.testing.assert_array_equal(r[..., -I:], want.astype(np.float32))
    # α = 0: the baseline's action, bit for bit, whatever the residual
    c0 = ResidualController(core_env(core), alpha=0.0, baseline=_StubBaseline(base))
    c0.observe(core.observe())
    np.testing.assert_array_equal(c0.combine(np.full((2, core.n, I), 5.0)), base)
