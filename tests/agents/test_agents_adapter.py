"""The SB3 VecEnv adapter (agents/vec_adapter.py) against SB3's VecEnv contract: shapes
and dtypes, reset/step, ``TimeLimit.truncated`` only on truncation, terminal
observations equal to the final observation, automatic partial resets that leave the
other teams alone, and seeds that reproduce (and match the PettingZoo env's)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from ftform_env import wmr_formation_v0
from ftform_env.simulation import spawn_streams

from agents.common import DEFAULT_ENV, core_env, episode_streams, make_core
from agents.vec_adapter import FormationVecEnv
from baselines.policies import FixedTimeWMRPolicy

torch.set_num_threads(1)


def adapter(max_cycles=50, teams=3, **kw):
    return FormationVecEnv(dict(DEFAULT_ENV, max_cycles=max_cycles, **kw.pop("env_kw", {})), teams=teams, **kw)


def zeros(venv):
    return np.zeros((venv.num_envs,) + venv.action_space.shape, np.float32)


def test_spaces_shapes_and_dtypes():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    venv = adapter(teams=3)
    assert isinstance(venv, VecEnv)
    assert venv.num_envs == 9 and venv.n_agents == 3
    assert venv.observation_space.shape == (venv.core.obs_dim + 8,) and venv.observation_space.dtype == np.float32
    assert venv.action_space.shape == (2,) and np.all(venv.action_space.low == -1) and np.all(venv.action_space.high == 1)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (9, venv.observation_space.shape[0]) and obs.dtype == np.float32
    assert len(venv.reset_infos) == 9
    obs, rew, done, infos = venv.step(zeros(venv))
    assert obs.shape == (9, venv.observation_space.shape[0]) and obs.dtype == np.float32
    assert rew.shape == (9,) and rew.dtype == np.float32 and np.all(rew < 0)
    assert done.shape == (9,) and done.dtype == bool and not done.any()
    assert isinstance(infos, list) and len(infos) == 9
    for inf in infos:
        assert inf["a_base"].shape == (2,) and inf["a_res"].shape == (2,) and inf["TimeLimit.truncated"] is False
        assert "terminal_observation" not in inf
    # rewards per row are the agents' env rewards
    venv2 = adapter(teams=3, env_kw=dict(team_reward=True))
    venv2.seed(0)
    venv2.reset()
    _, rew2, _, _ = venv2.step(zeros(venv2))
    np.testing.assert_allclose(rew2.reshape(3, 3), np.repeat(rew.reshape(3, 3).mean(axis=1, keepdims=True), 3, axis=1), rtol=1e-6)
    # attribute access, SB3 style
    assert venv.get_attr("render_mode") == [None] * 9
    assert venv.get_attr("n_agents", indices=[0, 1]) == [3, 3]
    assert venv.env_is_wrapped(object) == [False] * 9
    venv.set_attr("reward_scale", 2.0)
    assert venv.reward_scale == 2.0
    with pytest.raises(ValueError, match="all rows"):
        venv.set_attr("reward_scale", 1.0, indices=[0])
    assert venv.env_method("seed", 5)[0][:3] == [5, 5, 5]


def test_alpha_zero_adapter_is_the_baseline_on_the_batch_core():
    venv = adapter(max_cycles=200, teams=2, alpha=0.0)
    venv.seed(7)
    venv.reset()
    core = make_core(dict(DEFAULT_ENV, max_cycles=200), 2)
    core.reset(None, [spawn_streams(s) for s in (7, 8)])
    pol = FixedTimeWMRPolicy(core_env(core))
    pol.reset()
    obs = core.observe()
    rng = np.random.default_rng(0)
    for _ in range(120):
        a = pol.act(obs.astype(np.float64))
        _, _, _, infos = venv.step(rng.uniform(-1, 1, size=(6, 2)).astype(np.float32))
        np.testing.assert_array_equal(np.stack([i["a_base"] for i in infos]), a[..., :2].reshape(6, 2))
        obs, *_ = core.step(a)
        np.testing.assert_array_equal(venv.core.observe(), obs)


def test_time_limit_truncation_and_terminal_observation():
    T = 5
    venv = adapter(max_cycles=T, teams=2)
    venv.seed(3)
    venv.reset()
    for k in range(T - 1):
        _, _, done, infos = venv.step(zeros(venv))
        assert not done.any() and not any(i["TimeLimit.truncated"] for i in infos)
    obs, _, done, infos = venv.step(zeros(venv))
    assert done.all()
    assert all(i["TimeLimit.truncated"] is True and "terminal_observation" in i for i in infos)
    assert np.all(venv.core.steps == 0)  # auto-reset
    # the terminal observation is the observation of the final state: a longer run of
    # the same seed returns it (not done) at step T
    longer = adapter(max_cycles=T + 3, teams=2)
    longer.seed(3)
    longer.reset()
    for _ in range(T):
        obs_long, _, done_long, _ = longer.step(zeros(longer))
    assert not done_long.any()
    term = np.stack([i["terminal_observation"] for i in infos])
    np.testing.assert_array_equal(term, obs_long)
    assert term.dtype == np.float32
    # the returned obs is the first of the next episode (a fresh reset, previous input 0)
    assert not np.array_equal(obs, term)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)


def test_divergence_is_termination_not_truncation_and_resets_only_that_team():
    # pure RL with full linear acceleration on team 0 only: it leaves a small divergence
    # radius in a few steps; team 1 (zero input) stays in
    venv = adapter(max_cycles=400, teams=2, mode="pure", env_kw=dict(divergence_radius=0.6))
    venv.seed(0)
    venv.reset()
    act = zeros(venv)
    act[:3, 1] = 1.0
    for k in range(200):
        _, _, done, infos = venv.step(act)
        if done.any():
            break
    assert done[:3].all() and not done[3:].any(), k
    for i in infos[:3]:
        assert i["TimeLimit.truncated"] is False and i["diverged"] is True and "terminal_observation" in i
    assert venv.core.steps[0] == 0 and venv.core.steps[1] == k + 1


def test_partial_reset_leaves_the_other_teams_exactly_alone():
    # residual mode, α = 1 and a full residual on team 0 drives it out of a small
    # radius; team 1 is the baseline and must match an uninterrupted single-team run
    kw = dict(env_kw=dict(divergence_radius=0.5), alpha=1.0)
    venv = adapter(max_cycles=400, teams=2, **kw)
    venv.seed(10)
    venv.reset()
    single = adapter(max_cycles=400, teams=1, **kw)
    single.seed(11)  # team 1 of the pair has seed 10 + 1
    single.reset()
    act = zeros(venv)
    act[:3] = 1.0
    ended_at = None
    for k in range(150):
        obs, _, done, infos = venv.step(act)
        obs1, _, done1, infos1 = single.step(zeros(single))
        np.testing.assert_array_equal(obs[3:], obs1, err_msg=f"step {k}")
        np.testing.assert_array_equal(np.stack([i["a_base"] for i in infos[3:]]), np.stack([i["a_base"] for i in infos1]))
        assert not done[3:].any() and not done1.any()
        if ended_at is not None and k == ended_at + 1:
            # the reset team starts afresh: its episode 1 (SeedSequence([10, 1])) with a new baseline
            fresh = make_core(dict(DEFAULT_ENV, max_cycles=400, divergence_radius=0.5), 1)
            fresh.reset(None, [episode_streams(10, 1)])
            pol = FixedTimeWMRPolicy(core_env(fresh))
            pol.reset()
            a0 = pol.act(fresh.observe().astype(np.float64))
            np.testing.assert_array_equal(np.stack([i["a_base"] for i in infos[:3]]), a0[0, :, :2])
        if done[:3].any() and ended_at is None:
            ended_at = k
            assert all(i["TimeLimit.truncated"] is False for i in infos[:3])
    assert ended_at is not None and ended_at < 148  # team 0 really diverged (and was reset) meanwhile


def test_seeds_reproduce_and_match_the_pettingzoo_env():
    def run(seed, steps=12, T=5):
        venv = adapter(max_cycles=T, teams=2)
        if seed is not None:
            venv.seed(seed)
        out = [venv.reset()]
        rng = np.random.default_rng(1)
        for _ in range(steps):  # crosses two automatic resets
            out.append(venv.step(rng.uniform(-1, 1, size=(6, 2)).astype(np.float32))[0])
        return np.asarray(out), venv

    a, venv = run(4)
    b, _ = run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(5)[0])
    assert not np.array_equal(run(None)[0], run(None)[0])  # unseeded: fresh entropy
    # episode 0 of team k is the PettingZoo env's reset(seed=seed + k)
    venv = adapter(max_cycles=5, teams=2)
    venv.seed(4)
    venv.reset()
    for k in range(2):
        env = wmr_formation_v0.parallel_env(**dict(DEFAULT_ENV, max_cycles=5))
        obs, _ = env.reset(seed=4 + k)
        np.testing.assert_array_equal(venv.core.observe()[k], np.stack([obs[x] for x in env.possible_agents]))
    # the seed is used once: a later reset() starts new episodes, a new seed() repeats
    first = venv.core.observe().copy()
    venv.reset()
    assert not np.array_equal(venv.core.observe(), first)
    venv.seed(4)
    venv.reset()
    np.testing.assert_array_equal(venv.core.observe(), first)


def test_cost_reward_is_negative_and_bad_reward_names_are_rejected():
    venv = adapter(teams=2, reward="cost", reward_scale=0.5)
    venv.seed(0)
    venv.reset()
    for _ in range(3):
        _, rew, _, _ = venv.step(zeros(venv))
    assert rew.shape == (6,) and np.all(np.isfinite(rew)) and np.all(rew < 0)
    with pytest.raises(ValueError, match="reward"):
        adapter(reward="bogus")


def test_sb3_runs_on_it():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(adapter(max_cycles=20, teams=2))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, n_epochs=1, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    model.learn(200)
    assert model.num_timesteps >= 200
    assert len(model.ep_info_buffer) > 0  # episodes ended (truncation) and were logged


def test_hmas_family_on_the_same_adapter():
    from agents.metrics import episode_metrics, rollout
    from baselines.policies import FixedTimeHMASPolicy

    kw = dict(order=2, dim=2, message_dim=FixedTimeHMASPolicy.message_dim_for(2, 2), max_cycles=20)
    venv = FormationVecEnv(kw, teams=2, env="hmas", reward="cost")
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (6, venv.core.obs_dim + 8)
    for _ in range(20):
        obs, rew, done, infos = venv.step(zeros(venv))
        assert np.all(np.isfinite(rew))
    assert done.all() and infos[0]["TimeLimit.truncated"]
    rows = episode_metrics(rollout(lambda e: FixedTimeHMASPolicy(e), kw, [0, 1], env="hmas"))
    assert len(rows) == 2 and all(np.isfinite(r["cost"]) for r in rows)


def test_cost_reward_tracking_weight_scales_only_the_position_term():
    import numpy as np
    import pytest

    from agents.metrics import CostReward, LAMBDA_ENERGY

    pos = np.array([[0.1, 0.2, 0.0]])
    u = np.array([[[1.0, 0.5], [0.0, 0.0], [2.0, -1.0]]])
    r1 = CostReward(1, 3, 2, 0.01, 20.0)(pos, u)
    r4 = CostReward(1, 3, 2, 0.01, 20.0, tracking_weight=4.0)(pos, u)
    np.testing.assert_allclose(r4 - r1, -3.0 * pos)
    np.testing.assert_allclose(r1, -(pos + LAMBDA_ENERGY * (u**2).sum(-1)))  # first step: no deviation from the average
    with pytest.raises(ValueError, match="tracking_weight"):
        CostReward(1, 3, 2, 0.01, 20.0, tracking_weight=0.0)


@pytest.mark.parametrize("reward", ["env", "cost"])
def test_reward_scale_multiplies_every_reward(reward):
    runs = []
    for scale in (1.0, 0.37):
        venv = adapter(teams=2, reward=reward, reward_scale=scale)
        venv.seed(5)
        venv.reset()
        rng = np.random.default_rng(0)
        runs.append([venv.step(rng.uniform(-1, 1, (6, 2)).astype(np.float32))[1].astype(np.float64) for _ in range(8)])
    one, scaled = np.asarray(runs[0]), np.asarray(runs[1])
    assert np.abs(one).min() > 1e-3
    np.testing.assert_allclose(scaled, 0.37 * one, rtol=1e-6)


def test_cost_reward_rows_are_the_cost_density_of_the_step():
    """First step after a reset (the moving average starts at u): r = −s·(‖P_i‖ + λ‖u_i‖²)."""
    venv = adapter(teams=2, reward="cost", reward_scale=0.5)
    venv.seed(2)
    venv.reset()
    a_res = np.random.default_rng(1).uniform(-1, 1, (6, 2)).astype(np.float32)
    _, rew, _, infos = venv.step(a_res)
    act = venv.controller.last["action"]
    u = np.clip(act[..., :2], -1, 1) * np.array([10.0, 5.0])
    fe = venv.core.formation_error()
    pos = np.hypot(fe[..., 0], fe[..., 1])
    want = -0.5 * (pos + 0.13 * (u**2).sum(-1))
    np.testing.assert_allclose(rew, want.reshape(-1), rtol=1e-6)
    np.testing.assert_allclose(np.stack([i["a_res"] for i in infos]), a_res, rtol=0, atol=0)


def test_hmas_adapter_rewards_are_the_env_rewards_of_the_final_action():
    kw = dict(order=2, dim=2, message_dim=7, max_cycles=20)
    venv = FormationVecEnv(kw, teams=2, env="hmas", reward="env", reward_scale=2.0)
    venv.seed(0)
    venv.reset()
    c = venv.core.config
    rng = np.random.default_rng(3)
    for k in range(10):
        a_res = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
        _, rew, done, infos = venv.step(a_res)
        act = venv.controller.last["action"]
        base = np.stack([i["a_base"] for i in infos]).reshape(2, 3, 2)
        np.testing.assert_array_equal(act[..., :2], np.clip(base + 0.3 * np.clip(a_res.astype(np.float64).reshape(2, 3, 2), -1, 1), -1, 1))
        e = venv.core.formation_error()  # (B, N, m, dim), against the analytic leader
        want = -(c.w_position * np.linalg.norm(e[:, :, 0], axis=-1) + c.w_derivatives * np.linalg.norm(e[:, :, 1], axis=-1)
                 + c.w_effort * (np.clip(act[..., :2], -1, 1) ** 2).sum(-1))
        np.testing.assert_allclose(rew, 2.0 * want.reshape(-1), rtol=1e-6)
        assert not done.any()


# ---------------------------------------------------------------- defaults, seeding, protocol overflow
def test_protocol_overflow_is_recognised_by_its_message_only():
    from agents.vec_adapter import _protocol_overflow

    assert _protocol_overflow(ValueError("protocol message |u + d̂| = 3 exceeds the env's message_bound = 1"))
    assert not _protocol_overflow(ValueError("observations must have shape"))
    assert not _protocol_overflow(RuntimeError("message_bound"))


def test_adapter_defaults_and_attributes():
    from ftform_env.topology import Topology

    venv = FormationVecEnv()
    assert venv.teams == 8 and venv.num_envs == 24 and venv.env_kwargs == DEFAULT_ENV and venv.env_family == "wmr"
    assert venv.reward_scale == 1.0 and venv.reward_mode == "env" and venv.mode == "residual"
    assert venv.controller.observer_sees_residual is True and venv.protocol_overflows == 0
    np.testing.assert_array_equal(venv.alpha, [0.3, 0.3])
    assert venv.observation_space.dtype == np.float32 and np.all(venv.observation_space.low == -np.inf)
    assert venv.action_space.dtype == np.float32
    assert FormationVecEnv(dict(DEFAULT_ENV, max_cycles=5), teams=1, observer_sees_residual=False).controller.observer_sees_residual is False
    assert FormationVecEnv(dict(DEFAULT_ENV, max_cycles=5), teams=1, reward="cost", tracking_weight=3.0)._cost.tracking_weight == 3.0
    h = FormationVecEnv(dict(order=2, dim=2, message_dim=7, max_cycles=5), teams=1, env="hmas")
    assert h.env_family == "hmas" and h.controller.env_family == "hmas"
    with pytest.raises((TypeError, ValueError)):
        FormationVecEnv(dict(DEFAULT_ENV, topology=Topology.paper()), teams=1)  # not JSON: cannot be saved with a checkpoint
    with pytest.raises(RuntimeError, match=r"^step_wait\(\) without step_async\(\)$"):
        venv.step_wait()
    venv.seed(0)
    venv.reset()
    venv.step(zeros(venv))
    with pytest.raises(RuntimeError, match=r"^step_wait\(\) without step_async\(\)$"):  # the actions are used once
        venv.step_wait()
    # SB3 attribute access with an int index, kwargs, images
    assert venv.get_attr("n_agents", indices=2) == [3]
    assert venv.env_is_wrapped(object, indices=[0, 5]) == [False, False]
    assert venv.env_method("seed", seed=9, indices=[0, 1]) == [venv._seeds, venv._seeds] and venv._seeds[:4] == [9, 9, 9, 10]
    assert venv.get_images() == [None] * 24
    with pytest.raises(ValueError, match="^the rows share one batch core: set_attr applies to all rows only$"):
        venv.set_attr("reward_scale", 1.0, indices=[0])


def test_unseeded_resets_draw_large_base_seeds_and_start_at_episode_zero():
    venv = adapter(teams=4, max_cycles=5)
    venv.reset()
    base = venv.team_seeds.base.copy()
    assert len(set(base.tolist())) == 4 and base.max() > 2**40
    for k in range(4):
        core = make_core(dict(DEFAULT_ENV, max_cycles=5), 1)
        core.reset(None, [episode_streams(int(base[k]), 0)])
        np.testing.assert_array_equal(venv.core.observe()[k], core.observe()[0])
    seeds = venv.seed()  # drawn from fresh entropy: one base seed, + k per team
    assert len(seeds) == 12 and all(isinstance(s, int) for s in seeds)
    assert seeds[0] == seeds[2] and seeds[3] == seeds[0] + 1 and seeds[0] != venv.seed()[0]


def test_large_seeds_and_the_episode_count_of_automatic_resets():
    s = 2**60 + 1  # above 2**53: must be kept exactly
    venv = adapter(teams=2, max_cycles=3)
    venv.seed(s)
    venv.reset()
    env = wmr_formation_v0.parallel_env(**dict(DEFAULT_ENV, max_cycles=3))
    obs, _ = env.reset(seed=s + 1)
    np.testing.assert_array_equal(venv.core.observe()[1], np.stack([obs[x] for x in env.possible_agents]))
    for episode in (1, 2, 3):  # each truncation starts team k's next episode SeedSequence([s + k, e])
        for _ in range(3):
            venv.step(zeros(venv))
        for k in range(2):
            core = make_core(dict(DEFAULT_ENV, max_cycles=3), 1)
            core.reset(None, [episode_streams(s + k, episode)])
            np.testing.assert_array_equal(venv.core.observe()[k], core.observe()[0], err_msg=f"episode {episode}")


def _overflow_at(controller, calls):
    """Make the baseline refuse its messages on the given act() calls (1-based)."""
    controller.baseline.mode = "jacobi"  # a closure that sends messages (the distributed WMR law sends none)
    act, count = controller.baseline.act, [0]

    def refusing(obs):
        count[0] += 1
        if count[0] in calls:
            raise ValueError("protocol message |u + d̂| = 9 exceeds the env's message_bound = 1")
        return act(obs)

    controller.baseline.act = refusing


def test_partial_termination_observation_and_cost_reward_of_the_other_team():
    """Team 0 diverges while team 1 goes on: team 0's terminal observation is the one a
    run of team 0 alone ends with, and team 1's cost reward is that of a run of team 1
    alone (its moving average is not restarted)."""
    kw = dict(env_kw=dict(divergence_radius=0.5), alpha=1.0, reward="cost")
    pair = adapter(max_cycles=400, teams=2, **kw)
    pair.seed(10)
    pair.reset()
    solo0 = adapter(max_cycles=400, teams=1, **kw)
    solo0.seed(10)
    solo0.reset()
    solo1 = adapter(max_cycles=400, teams=1, **kw)
    solo1.seed(11)
    solo1.reset()
    act = zeros(pair)
    act[:3] = 1.0
    for k in range(150):
        _, rew, done, infos = pair.step(act)
        _, rew0, done0, infos0 = solo0.step(act[:3])
        _, rew1, _, _ = solo1.step(zeros(solo1))
        np.testing.assert_array_equal(rew[3:], rew1, err_msg=f"step {k}")
        assert done[:3].all() == done0.all()
        if done0.all():
            for i in range(3):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], infos0[i]["terminal_observation"])
            break
    assert done0.all(), "team 0 never diverged"
    for _ in range(3):  # and after team 0's reset
        _, rew, _, _ = pair.step(act)
        _, rew1, _, _ = solo1.step(zeros(solo1))
        np.testing.assert_array_equal(rew[3:], rew1)


def test_centralized_env_defaults_options_termination_and_overflow():
    from agents.vec_adapter import CentralizedResidualEnv, make_centralized_vec_env

    env = CentralizedResidualEnv(env_kwargs=dict(DEFAULT_ENV, max_cycles=30))
    assert env.controller.observer_sees_residual is True and env.mode == "residual" and env.render_mode is None
    assert env.observation_space.dtype == np.float32 and np.all(env.observation_space.low == -np.inf)
    assert env.action_space.dtype == np.float32 and np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert CentralizedResidualEnv().env_kwargs == DEFAULT_ENV
    assert CentralizedResidualEnv(mode="pure").controller.mode == "pure"
    assert CentralizedResidualEnv(observer_sees_residual=False).controller.observer_sees_residual is False
    h = CentralizedResidualEnv(dict(order=2, dim=2, message_dim=7), env_id="ftform/HMASFormation-v0")
    assert h.controller.env_family == "hmas"
    init = np.zeros((3, 5))
    init[:, :2] = [[0.3, 0.1], [0.2, 0.5], [-0.1, 0.2]]
    env.reset(seed=0, options={"initial_state": init})
    np.testing.assert_array_equal(env.core.x[0], init)  # options reach the env
    a = np.full(6, 0.5, dtype=np.float32)
    _, _, term, trunc, info = env.step(a)
    np.testing.assert_array_equal(info["a_res"], np.full((3, 2), 0.5))
    assert term is False and trunc is False
    # a divergence is a termination
    far = CentralizedResidualEnv(dict(DEFAULT_ENV, divergence_radius=0.4, max_cycles=400), mode="pure")
    far.reset(seed=0)
    for _ in range(400):
        _, _, term, trunc, _ = far.step(np.tile([0.0, 1.0], 3).astype(np.float32))
        if term or trunc:
            break
    assert term is True and trunc is False
    # a refused protocol message ends the episode as a termination, keeping the last observation
    r0, _ = env.reset(seed=1)
    _overflow_at(env.controller, {1})
    r, rew, term, trunc, _ = env.step(np.zeros(6, np.float32))
    assert term is True and trunc is False and np.isfinite(rew)
    np.testing.assert_array_equal(r, r0)
    venv = make_centralized_vec_env(env_kwargs=dict(DEFAULT_ENV, max_cycles=5), alpha=0.0)
    assert venv.num_envs == 4 and all(e.controller.alpha.tolist() == [0.0, 0.0] for e in venv.envs)


def test_centralized_overflow_after_a_normal_step_keeps_that_step_observation():
    from agents.vec_adapter import CentralizedResidualEnv

    env = CentralizedResidualEnv(env_kwargs=dict(DEFAULT_ENV, max_cycles=30))
    env.reset(seed=2)
    _overflow_at(env.controller, {2})
    r1, *_ = env.step(np.zeros(6, np.float32))
    r2, _, term, trunc, _ = env.step(np.zeros(6, np.float32))
    assert term is True and trunc is False
    np.testing.assert_array_equal(r2, r1)
