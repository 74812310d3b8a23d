"""``agents.wrappers.ResidualParallelEnv``: PettingZoo's own API and seed tests, α = 0
is the baseline's rollout bit for bit, the wrapper is the same residual as
``ResidualAgent`` (the controller the SB3 adapter uses), the observer is told the final
input, input validation, and no torch at import."""
from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from agents.common import DEFAULT_ENV
from agents.residual import ResidualAgent, ResidualController, residual_obs_dim
from agents.wrappers import ResidualParallelEnv
from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy, LinearConsensusWMRPolicy
from ftform_env import hmas_formation_v0, wmr_formation_v0

HMAS_M = FixedTimeHMASPolicy.message_dim_for(3, 2)
SCENARIOS = ["ideal", "qbot_realistic"]


def wmr(scenario="ideal", **kw):
    return wmr_formation_v0.parallel_env(**dict(DEFAULT_ENV, scenario=scenario, **kw))


def hmas(scenario="ideal", **kw):
    return hmas_formation_v0.parallel_env(**dict(dict(message_dim=HMAS_M), scenario=scenario, **kw))


MAKERS = {"wmr": (wmr, FixedTimeWMRPolicy), "hmas": (hmas, FixedTimeHMASPolicy)}


def wrapped(name, scenario="ideal", alpha=0.3, **kw):
    make, policy = MAKERS[name]
    env = make(scenario, **kw)
    return ResidualParallelEnv(env, policy(env), alpha)


@pytest.mark.parametrize("name", ["wmr", "hmas"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_api_and_seed_tests(name, scenario):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the probe's unknown reset option
        parallel_api_test(wrapped(name, scenario, max_cycles=60), num_cycles=100)
        parallel_api_test(wrapped(name, scenario, max_cycles=150), num_cycles=100)
    parallel_seed_test(lambda: wrapped(name, scenario, max_cycles=80), num_cycles=100)


@pytest.mark.parametrize("name", ["wmr", "hmas"])
def test_spaces(name):
    env = wrapped(name)
    core = env.env.core
    o, a = env.observation_space("follower_0"), env.action_space("follower_0")
    assert o.shape == (residual_obs_dim(core),) and o.dtype == np.float32
    assert np.all(o.low == -10) and np.all(o.high == 10)
    assert a.shape == (core.input_dim,) and np.all(a.low == -1) and np.all(a.high == 1)
    obs, infos = env.reset(seed=1)
    assert all(o.contains(v) for v in obs.values())
    assert set(infos["follower_0"]) >= {"a_base", "a_res", "tracking_error"}
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("leader")


def _baseline_rollout(make, policy_cls, seed, steps):
    env = make()
    pol = policy_cls(env)
    obs, _ = env.reset(seed=seed)
    pol.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = pol(obs)
        obs, rew, term, trunc, infos = env.step(a)
        out.append((np.stack([a[k] for k in env.possible_agents]), rew, infos, env.core.state().copy()))
        if not env.agents:
            break
    return out


@pytest.mark.parametrize("name,scenario", [("wmr", "ideal"), ("wmr", "qbot_realistic"), ("hmas", "ideal"),
                                           ("hmas", "qbot_realistic")])
def test_alpha_zero_is_the_baseline_bit_for_bit(name, scenario):
    make, policy = MAKERS[name]
    steps, seed = 150, 7
    ref = _baseline_rollout(lambda: make(scenario), policy, seed, steps)
    inner = make(scenario)
    env = ResidualParallelEnv(inner, policy(inner), alpha=0.0)
    env.reset(seed=seed)
    rng = np.random.default_rng(0)
    for k, (acts, rew, infos, state) in enumerate(ref):
        res = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}  # gated by α = 0
        _, r, _, _, i = env.step(res)
        assert r == rew, k
        np.testing.assert_array_equal(inner.core.state(), state, err_msg=f"state, step {k}")
        np.testing.assert_array_equal(inner.core.last_action[0], acts, err_msg=f"actions, step {k}")
        for a in env.possible_agents:
            for key, v in infos[a].items():
                np.testing.assert_array_equal(i[a][key], v, err_msg=f"{key}, step {k}")
            np.testing.assert_array_equal(i[a]["a_res"], np.clip(res[a], -1, 1))
    assert len(ref) == steps


def test_the_wrapper_is_the_residual_agent():
    """A fixed linear residual through the wrapper and through ``ResidualAgent`` (the
    controller of the SB3 adapter) gives the same observations and actions."""
    R = residual_obs_dim(wmr(scenario="qbot_realistic").core)
    W = np.random.default_rng(5).normal(0, 0.3, (R, 2))
    fn = lambda r: np.tanh(r.astype(np.float64) @ W)  # noqa: E731
    plain = wmr(scenario="qbot_realistic")
    agent = ResidualAgent(plain, residual_fn=fn, alpha=0.3)
    inner = wmr(scenario="qbot_realistic")
    env = ResidualParallelEnv(inner, FixedTimeWMRPolicy(inner), 0.3)
    obs_p, _ = plain.reset(seed=11)
    agent.reset()
    obs_w, _ = env.reset(seed=11)
    for k in range(120):
        a = agent(obs_p)
        feats = agent.controller.last  # the residual of this step
        r = np.stack([obs_w[ag] for ag in env.possible_agents])
        res = fn(r)  # all agents in one call, as ResidualAgent does
        act_w = {ag: res[i] for i, ag in enumerate(env.possible_agents)}
        np.testing.assert_array_equal(np.stack(list(act_w.values())), feats["a_res"][0], err_msg=f"residual, step {k}")
        obs_p, *_ = plain.step(a)
        obs_w, *_ = env.step(act_w)
        np.testing.assert_array_equal(inner.core.last_action, plain.core.last_action, err_msg=f"action, step {k}")
    assert np.abs(inner.core.last_action[0, :, :2] - env.controller.last["a_base"][0]).max() > 0  # the residual acted


def test_the_observer_is_told_the_final_input():
    inner = wmr()
    base = FixedTimeWMRPolicy(inner)
    env = ResidualParallelEnv(inner, base, alpha=0.5)
    told = []
    orig = base.observe_applied
    base.observe_applied = lambda a: (told.append(np.array(a)), orig(a))
    env.reset(seed=2)
    env.step({a: np.array([0.7, -0.4], np.float32) for a in env.agents})
    assert len(told) == 1
    np.testing.assert_array_equal(told[0], inner.core.last_action[..., :2])
    quiet = ResidualParallelEnv(wmr(), None, alpha=0.5, observer_sees_residual=False)
    quiet.baseline.observe_applied = lambda a: told.append(a)
    quiet.reset(seed=2)
    quiet.step({a: np.array([0.7, -0.4], np.float32) for a in quiet.agents})
    assert len(told) == 1


def test_default_baseline_alpha_and_other_baselines():
    env = ResidualParallelEnv(wmr())
    assert isinstance(env.baseline, FixedTimeWMRPolicy) and env.alpha.tolist() == [0.3, 0.3]
    inner = wmr()
    lin = ResidualParallelEnv(inner, LinearConsensusWMRPolicy(inner), alpha=[0.1, 0.2])
    assert lin.alpha.tolist() == [0.1, 0.2]
    lin.reset(seed=0)
    lin.step({a: np.zeros(2) for a in lin.agents})
    h = ResidualParallelEnv(hmas())
    assert isinstance(h.baseline, FixedTimeHMASPolicy)
    assert isinstance(h.controller, ResidualController)


def test_input_validation():
    inner = wmr()
    with pytest.raises(ValueError, match="another env"):
        ResidualParallelEnv(inner, FixedTimeWMRPolicy(wmr(n_followers=4, topology="ring", formation="polygon")))
    # a baseline holds no env: built from an identical env it drives this one the same
    assert ResidualParallelEnv(inner, FixedTimeWMRPolicy(wmr())).baseline.spec.n == 3
    with pytest.raises(TypeError, match="formation ParallelEnv"):
        ResidualParallelEnv(wmr_formation_v0.vector_env(2, message_dim=2))
    with pytest.raises(TypeError, match="observe_applied"):
        ResidualParallelEnv(inner, type("P", (), {"core": inner.core, "act": lambda self, o: o})())
    with pytest.raises(ValueError, match="alpha"):
        ResidualParallelEnv(inner, alpha=-1)
    env = ResidualParallelEnv(inner)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({a: np.zeros(2) for a in env.possible_agents})
    env.reset(seed=0)
    good = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(KeyError, match="missing residual action"):
        env.step(dict(list(good.items())[:2]))
    with pytest.raises(KeyError, match="unknown agent"):
        env.step(dict(good, follower_9=np.zeros(2)))
    with pytest.raises(ValueError, match=r"follower_1 must have shape \(2,\)"):
        env.step(dict(good, follower_1=np.zeros(3)))
    with pytest.raises(ValueError, match="non-finite residual action for follower_0"):
        env.step(dict(good, follower_0=np.array([np.nan, 0.0])))
    with pytest.raises(TypeError, match="real numbers"):
        env.step(dict(good, follower_2=np.array(["a", "b"])))
    with pytest.raises(TypeError, match="dict"):
        env.step([np.zeros(2)] * 3)
    env.step(good)  # nothing above changed the episode
    assert inner.core.steps[0] == 1


def test_episode_end_and_state():
    env = wrapped("wmr", max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        obs, rew, term, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    assert set(obs) == set(env.possible_agents)
    np.testing.assert_array_equal(env.state(), env.env.state())
    with pytest.raises(RuntimeError, match="finished episode"):
        env.step({a: np.zeros(2) for a in env.possible_agents})


def test_importing_the_wrapper_loads_no_torch():
    code = ("import sys, agents.wrappers; bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
