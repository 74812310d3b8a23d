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
from tests.policy_rollout import policy_actions

torch.set_num_threads(1)


def pz_env(**kw):
    return wmr_formation_v0.parallel_env(**dict(DEFAULT_ENV, **kw))


def rollout_actions(make_policy, steps=200, seed=3, **env_kw):
    env = pz_env(**env_kw)
    return policy_actions(env, make_policy(env), seed, steps), env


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


def _expected_scale(core, wmr):
    """observation_scale written out from its documented rule, slice by slice."""
    L, m = core.layout, core.message_dim
    scale_in = np.asarray(core.input_scale(), dtype=np.float64)
    own = np.array([0.25, 0.25, 0.6, 1.0, 0.5]) if wmr else np.ones(L["own"].stop - L["own"].start)
    parts = [own]
    if wmr:
        parts += [np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0]), [1.0], [AGE]]  # reference, pinned, leader_age
    else:
        n_lead = L["leader"].stop - L["leader"].start
        parts += [np.ones(n_lead), np.ones(L["leader_input"].stop - L["leader_input"].start), [1.0], [AGE]]
    msg = np.array([scale_in[k % scale_in.size] for k in range(m)])
    slot = np.concatenate([own, msg, [1.0, AGE]])
    parts += [slot] * core.K
    return np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])


AGE = 10.0


@pytest.mark.parametrize("kind,kw", [
    ("wmr", dict(DEFAULT_ENV)),
    ("wmr", dict(DEFAULT_ENV, message_dim=3)),
    ("wmr", dict(topology="ring", n_followers=4, message_dim=2)),
    ("hmas", dict(order=2, dim=2, message_dim=7)),
    ("hmas", dict(order=3, dim=1, message_dim=3)),
    ("hmas", dict(order=5, dim=1, message_dim=1)),  # an own block of 5 that is not the WMR's
])
def test_observation_scale_is_the_documented_rule_for_every_slice(kind, kw):
    core = make_core(kw, 1, kind)
    want = _expected_scale(core, kind == "wmr")
    got = observation_scale(core)
    assert got.shape == (core.obs_dim,) == want.shape
    np.testing.assert_array_equal(got, want)


def test_controller_features_are_scaled_and_clipped_blocks():
    core = make_core(DEFAULT_ENV, 2)
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    I, O = core.input_dim, core.obs_dim
    base = np.zeros((2, core.n, core.action_dim))
    base[..., :I] = 0.25
    stub = _StubBaseline(base)
    c = ResidualController(core_env(core), baseline=stub)
    assert c.mode == "residual" and c.env_family == "wmr" and c.baseline is stub
    kb = np.asarray(core.config.disturbance.bound(I))
    np.testing.assert_array_equal(c.dhat_scale, kb)  # the declared bound k̄ (all > 0 here)
    obs = core.observe().astype(np.float64)
    obs[0, 0, 0] = 100.0  # 400 after scaling: clipped to +10
    obs[0, 1, 1] = -100.0  # clipped to −10
    s = np.zeros((2, core.n, 2))
    s[0, 0] = [0.05, -3.0]  # 0.5 and −30 → −10
    s[1, 2] = [2.0, 0.01]
    d = np.zeros((2, core.n, 2))
    d[0, 1] = [0.15, -0.15]
    d[1, 0] = [9.0, -9.0]
    stub.last = {"s": s, "d_hat": d}
    r = c.observe(obs).astype(np.float64)
    np.testing.assert_allclose(r[..., :O], np.clip(obs / _expected_scale(core, True), -10, 10), rtol=1e-6, atol=1e-6)
    assert r[0, 0, 0] == 10.0 and r[0, 1, 1] == -10.0
    np.testing.assert_array_equal(r[..., O:O + I], np.float32(0.25))
    np.testing.assert_allclose(r[..., O + I:O + 2 * I], np.clip(s / 0.1, -10, 10), rtol=1e-6)
    np.testing.assert_allclose(r[..., O + 2 * I:O + 3 * I], np.clip(d / kb, -10, 10), rtol=1e-6)
    assert r[1, 0, O + 2 * I] == 10.0 and r[1, 0, O + 2 * I + 1] == -10.0
    # a zero bound (no disturbance declared) divides by 1
    quiet = make_core(dict(DEFAULT_ENV, disturbance="none"), 1)
    np.testing.assert_array_equal(ResidualController(core_env(quiet), baseline=_StubBaseline(base[:1])).dhat_scale, [1.0, 1.0])
    # bad shapes are named
    for bad in (obs[0], obs[:, :2], obs[..., :-1]):
        with pytest.raises(ValueError, match="observations must have shape"):
            c.observe(bad)
    with pytest.raises(RuntimeError, match="^combine\\(\\) before observe\\(\\)$"):
        ResidualController(core_env(core), baseline=stub).combine(np.zeros((2, core.n, I)))
    c.observe(obs)
    c.combine(np.zeros((2, core.n, I)))
    with pytest.raises(RuntimeError, match="^combine\\(\\) before observe\\(\\)$"):  # one combine per observe
        c.combine(np.zeros((2, core.n, I)))


def test_controller_reset_of_some_rows_and_shadow_copies():
    core = make_core(DEFAULT_ENV, 3)
    core.reset(None, [spawn_streams(s) for s in range(3)])
    I = core.input_dim
    c = ResidualController(core_env(core), alpha=0.5)
    c.observe(core.observe())
    act = c.combine(np.full((3, core.n, I), 0.4))
    c.reset(ids=[1])
    r = c.observe(core.observe())
    np.testing.assert_array_equal(r[[0, 2], :, -I:], act[[0, 2], :, :I].astype(np.float32))  # kept
    np.testing.assert_array_equal(r[1, :, -I:], 0.0)  # forgotten
    c.combine(np.zeros((3, core.n, I)))
    twin = c.shadow()
    assert twin.core is c.core and twin.baseline is not c.baseline
    o = core.observe()
    np.testing.assert_array_equal(twin.observe(o), c.observe(o))  # the same state ...
    before = c._prev.copy()
    twin.combine(np.ones((3, core.n, I)))  # ... then evolving on its own
    np.testing.assert_array_equal(c._prev, before)
    assert not np.array_equal(twin._prev, before)
    c.combine(np.zeros((3, core.n, I)))
    c.reset()
    np.testing.assert_array_equal(c.observe(o)[..., -I:], 0.0)


def test_hmas_controller_builds_the_hmas_baseline():
    from baselines.policies import FixedTimeHMASPolicy

    core = make_core(dict(order=2, dim=2, message_dim=7), 2, "hmas")
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    c = ResidualController(core_env(core))
    assert c.env_family == "hmas" and isinstance(c.baseline, FixedTimeHMASPolicy)
    np.testing.assert_array_equal(c.input_scale, np.full(2, core.config.max_input))
    r = c.observe(core.observe())
    assert r.shape == (2, core.n, core.obs_dim + 8)
    assert ResidualController(core_env(core), mode="pure").mode == "pure"


def test_agent_act_calls_the_network_on_rows_and_records_everything():
    env = pz_env(max_cycles=20)
    seen = []

    def net(rows):
        seen.append(rows.copy())
        return np.tile([[0.5, -0.25]], (rows.shape[0], 1))

    agent = ResidualAgent(env, residual_fn=net, alpha=[0.2, 0.4], metadata={"k": 1})
    assert agent.metadata == {"k": 1} and agent.agents == ["follower_0", "follower_1", "follower_2"]
    assert agent.mode == "residual" and agent.n == 3 and agent.baseline is agent.controller.baseline
    np.testing.assert_array_equal(agent.alpha, [0.2, 0.4])
    obs, _ = env.reset(seed=0)
    arr = np.stack([obs[k] for k in env.possible_agents])[None].repeat(2, axis=0)
    act = agent.act(arr)
    (rows,) = seen
    assert rows.shape == (6, agent.controller.obs_dim) and rows.dtype == np.float32
    base = agent.last["a_base"]
    np.testing.assert_array_equal(act[..., :2], np.clip(base + np.array([0.2, 0.4]) * np.array([0.5, -0.25]), -1, 1))
    np.testing.assert_array_equal(agent.last["a_res"], np.tile([0.5, -0.25], (2, 3, 1)))
    np.testing.assert_array_equal(agent.last["u_applied"], act[..., :2] * np.array([10.0, 5.0]))
    np.testing.assert_array_equal(agent.last["action"], act)
    for k in ("d_hat", "s"):
        np.testing.assert_array_equal(agent.last[k], agent.baseline.last[k])
    pure = ResidualAgent(env, residual_fn=lambda r: np.full((r.shape[0], 2), 0.3), mode="pure")
    a = pure.act(arr)
    np.testing.assert_array_equal(a[..., :2], 0.3)
    for k in ("d_hat", "s"):
        assert pure.last[k].shape == (2, 3, 2) and pure.last[k].dtype == np.float64
        np.testing.assert_array_equal(pure.last[k], 0.0)
    # defaults, and a baseline handed in is the one used
    assert agent.controller.observer_sees_residual is True
    stub = _StubBaseline(np.zeros((2, 3, 4)))
    assert ResidualAgent(env, baseline=stub).baseline is stub
    assert ResidualAgent(env, observer_sees_residual=False).controller.observer_sees_residual is False
    assert pure.baseline is None and pure.last["u_applied"].shape == (2, 3, 2)
    # reset(ids) forgets the previous input of those rows only
    agent.reset(ids=[0])
    r = agent.controller.observe(arr)
    np.testing.assert_array_equal(r[0, :, -2:], 0.0)
    np.testing.assert_array_equal(r[1, :, -2:], act[1, :, :2].astype(np.float32))


def test_zero_init_head_on_ppo_and_sac_and_unknown_policies():
    from stable_baselines3 import PPO, SAC

    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=20), teams=1)
    ppo = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    before = ppo.policy.log_std.detach().clone()
    zero_init_residual_head(ppo)  # no log_std given: left alone
    assert torch.all(ppo.policy.action_net.weight == 0) and torch.all(ppo.policy.action_net.bias == 0)
    assert torch.equal(ppo.policy.log_std, before)
    zero_init_residual_head(ppo, log_std_init=-1.5)
    assert torch.all(ppo.policy.log_std == -1.5)
    sac = SAC("MlpPolicy", venv, buffer_size=100, learning_starts=0, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    ls_before = [p.detach().clone() for p in sac.policy.actor.log_std.parameters()]
    zero_init_residual_head(sac)
    assert torch.all(sac.policy.actor.mu.weight == 0) and torch.all(sac.policy.actor.mu.bias == 0)
    assert all(torch.equal(a, b) for a, b in zip(sac.policy.actor.log_std.parameters(), ls_before))
    zero_init_residual_head(sac, log_std_init=-2.5)
    assert torch.all(sac.policy.actor.log_std.weight == 0) and torch.all(sac.policy.actor.log_std.bias == -2.5)
    from stable_baselines3 import TD3

    td3 = TD3("MlpPolicy", venv, buffer_size=100, learning_starts=0, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    zero_init_residual_head(td3)
    assert torch.all(td3.policy.actor.mu[0].weight == 0)
    tgt = td3.policy.actor_target.state_dict()
    for k, v in td3.policy.actor.state_dict().items():
        assert torch.equal(tgt[k], v), k

    class Odd:
        policy = torch.nn.Linear(2, 2)

    with pytest.raises(TypeError, match="residual head of Linear"):
        zero_init_residual_head(Odd())


def test_alpha_vector_is_float_per_component():
    a = alpha_vector([1, 0], 2)
    assert a.dtype == np.float64 and a.shape == (2,)
    np.testing.assert_array_equal(alpha_vector(np.array([[0.5]]), 3), [0.5, 0.5, 0.5])
    for bad in ([np.nan, 0.1], [np.inf, 0.1]):
        with pytest.raises(ValueError, match="finite"):
            alpha_vector(bad, 2)
