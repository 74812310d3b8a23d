"""The batched TorchRL env of the tasks (``agents.torchrl_batched``): TorchRL's spec
check passes, team k steps exactly as the PettingZoo env (plain or residual) reset with
seed s + k (observations, rewards, state, infos, the episode end), teams restart
through TorchRL's reset mask, misuse is refused by name, and the BenchMARL task gives
the same specs batched or not.  Skipped where the marl extra is not installed (.ci/run runs them
in a venv with .[marl])."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torchrl", exc_type=ImportError)
torch = pytest.importorskip("torch", exc_type=ImportError)

from torchrl.envs.utils import check_env_specs  # noqa: E402

from agents.benchmarl_task import GROUP, FormationTask, make_parallel_env  # noqa: E402
from agents.torchrl_batched import FormationBatchedEnv  # noqa: E402
from baselines.presets import UnknownPresetError  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")


def batched(name="WMR_REALISTIC_RESIDUAL", num_envs=3, seed=5, **config):
    task = FormationTask[name].get_task(dict({"max_cycles": 12}, **config))
    env = task.get_env_fun(num_envs=num_envs, continuous_actions=True, seed=seed, device="cpu")()
    return task, env


def actions(steps, K, N, I, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(K, N, I, generator=g) * 2 - 1 for _ in range(steps)]


@pytest.mark.parametrize("name", ["WMR_REALISTIC_RESIDUAL", "HMAS_IDEAL_RESIDUAL", "WMR_REALISTIC", "HMAS_IDEAL"])
def test_specs_check(name):
    _, env = batched(name)
    assert isinstance(env, FormationBatchedEnv) and env.batch_size == (3,)
    check_env_specs(env, seed=1)


@pytest.mark.parametrize("name, config", [("WMR_REALISTIC_RESIDUAL", {}), ("HMAS_REALISTIC_RESIDUAL", {}),
                                          ("WMR_REALISTIC_RESIDUAL", {"baseline_params": "tuned"}),
                                          ("WMR_REALISTIC", {}), ("HMAS_IDEAL", {"message_dim": 2})])
def test_team_k_is_the_pettingzoo_env_with_seed_s_plus_k(name, config):
    """Every team, to the end of its episode (truncated at max_cycles = 12), gives what the
    residual PettingZoo env reset with seed 5 + k gives for the same actions (on the
    tuned baseline too; the plain task with messages in its action)."""
    task, env = batched(name, num_envs=3, seed=5, **config)
    K, N = 3, env.n_agents
    acts = actions(12, K, N, env.full_action_spec_unbatched[GROUP, "action"].shape[-1], seed=2)
    td = env.reset()
    start = td[GROUP, "observation"].numpy()
    steps = []
    for a in acts:
        td[GROUP, "action"] = a
        full, td = env.step_and_maybe_reset(td)
        steps.append(full["next"])
    for k in range(K):
        par = make_parallel_env(task.settings)
        agents = list(par.possible_agents)
        obs, _ = par.reset(seed=5 + k)
        np.testing.assert_array_equal(start[k], np.stack([obs[x] for x in agents]).astype(np.float32))
        for t, a in enumerate(acts):
            obs, rew, term, trunc, infos = par.step({x: a[k, i].numpy() for i, x in enumerate(agents)})
            nxt = steps[t]
            np.testing.assert_array_equal(nxt[GROUP, "observation"][k].numpy(),
                                          np.stack([obs[x] for x in agents]).astype(np.float32))
            np.testing.assert_array_equal(nxt[GROUP, "reward"][k, :, 0].numpy(),
                                          np.array([rew[x] for x in agents], dtype=np.float32))
            np.testing.assert_array_equal(nxt["state"][k].numpy(), par.state())
            for key, value in nxt[GROUP, "info"].items():
                np.testing.assert_array_equal(value[k].numpy(),
                                              np.stack([np.asarray(infos[x][key], dtype=np.float32) for x in agents]))
            end = t == len(acts) - 1
            assert bool(nxt["truncated"][k]) == end == all(trunc.values())
            assert not bool(nxt["terminated"][k]) and not any(term.values())
            assert bool(nxt[GROUP, "done"][k].all()) == end
    # after the reset of the mask, every team is in its next episode (not its first again)
    assert not np.array_equal(td[GROUP, "observation"].numpy(), start)
    assert not td["done"].any()


def test_same_seed_same_rollout_and_next_episodes():
    def run(seed):
        _, env = batched(num_envs=2, seed=seed, max_cycles=5)
        td = env.reset()
        out = []
        for a in actions(12, 2, env.n_agents, 2, seed=4):
            td[GROUP, "action"] = a
            full, td = env.step_and_maybe_reset(td)
            out.append(full["next", GROUP, "observation"].numpy())
        return np.stack(out)

    a, b, c = run(9), run(9), run(10)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # episode 2 and 3 of a team do not repeat episode 1 (the restarts draw new streams)
    assert not np.array_equal(a[4], a[9])


def test_reset_mask_and_misuse():
    _, env = batched(num_envs=4, max_cycles=3)
    td = env.reset()
    for a in actions(3, 4, env.n_agents, 2):
        td[GROUP, "action"] = a
        td = env.step(td)["next"]
    assert td["done"].all()
    zero = torch.zeros(4, env.n_agents, 2)
    with pytest.raises(ValueError, match=r"team\(s\) \[0, 1, 2, 3\] are done"):
        env.step(td.set((GROUP, "action"), zero))
    mask = torch.tensor([[True], [False], [True], [False]])
    td = env.reset(td.set("_reset", mask))
    assert td["done"].reshape(-1).tolist() == [False, True, False, True]  # the merge keeps the others
    with pytest.raises(ValueError, match=r"team\(s\) \[1, 3\] are done"):
        env.step(td.clone().set((GROUP, "action"), zero))
    td = env.reset(td.set("_reset", ~mask))
    nxt = env.step(td.set((GROUP, "action"), zero))["next"]
    assert not nxt["done"].any()
    with pytest.raises(ValueError, match=r"cannot reset team\(s\) \[1\] while they run"):
        env.reset(nxt.clone().set("_reset", torch.tensor([[False], [True], [False], [False]])))
    bad = zero.clone()
    bad[2, 1, 0] = float("nan")
    with pytest.raises(ValueError, match=r"non-finite action at \(team, agent\) \[\[2, 1\]\]"):
        env.step(nxt.set((GROUP, "action"), bad))
    # a full reset restarts every team, also while they run
    assert not env.reset()["done"].any()


def test_constructor_checks():
    task = FormationTask.WMR_IDEAL_RESIDUAL.get_task({"max_cycles": 5})
    s = task.settings
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="num_envs"):
            FormationBatchedEnv(s.env_options, s.family, s.alpha, bad)


def test_task_specs_do_not_depend_on_batching():
    for name in ("WMR_IDEAL_RESIDUAL", "HMAS_REALISTIC_RESIDUAL", "WMR_REALISTIC", "HMAS_IDEAL"):
        task_b, env_b = batched(name, num_envs=4)
        task_1 = FormationTask[name].get_task({"max_cycles": 12, "batched": False})
        env_1 = task_1.get_env_fun(num_envs=4, continuous_actions=True, seed=5, device="cpu")()
        assert env_1.batch_size == () and env_b.batch_size == (4,)
        for spec in ("observation_spec", "action_spec", "state_spec", "info_spec"):
            a, b = getattr(task_b, spec)(env_b), getattr(task_1, spec)(env_1)
            assert set(a.keys(True, True)) == set(b.keys(True, True)), spec
            for key in b.keys(True, True):
                assert a[key].shape == b[key].shape and a[key].dtype == b[key].dtype, (spec, key)
                if hasattr(b[key], "space") and hasattr(b[key].space, "low"):
                    torch.testing.assert_close(a[key].space.low, b[key].space.low)
                    torch.testing.assert_close(a[key].space.high, b[key].space.high)
        assert task_b.group_map(env_b) == task_1.group_map(env_1)


def test_batched_option_is_validated():
    with pytest.raises(TypeError, match="batched must be true or false"):
        FormationTask.WMR_IDEAL_RESIDUAL.get_task({"batched": "yes"})
    with pytest.raises(TypeError, match="batched must be true or false"):
        FormationTask.HMAS_IDEAL.get_task({"batched": 1})
    assert FormationTask.WMR_IDEAL_RESIDUAL.get_task().settings.batched
    assert FormationTask.WMR_IDEAL.get_task().settings.batched
    assert not FormationTask.WMR_IDEAL.get_task({"batched": False}).settings.batched
    s = FormationTask.WMR_IDEAL.get_task().settings
    with pytest.raises(ValueError, match="reward apply to the residual task only"):
        FormationBatchedEnv(s.env_options, s.family, None, 2, reward="cost")


def test_plain_task_restarts_a_running_team_alone():
    """On the plain task TorchRL may restart any team: the others go on untouched."""
    _, env = batched("WMR_IDEAL", num_envs=2, max_cycles=3)
    zero = torch.zeros(2, env.n_agents, 2)
    td = env.reset()
    first = td[GROUP, "observation"].clone()
    td = env.step(td.set((GROUP, "action"), zero))["next"]
    moved = td[GROUP, "observation"].clone()
    td = env.reset(td.set("_reset", torch.tensor([[False], [True]])))
    assert torch.equal(td[GROUP, "observation"][0], moved[0])  # team 0 untouched
    assert not torch.equal(td[GROUP, "observation"][1], moved[1])  # team 1 in its next episode
    assert not torch.equal(td[GROUP, "observation"][1], first[1])
    ends = []
    for _ in range(3):
        td = env.step(td.set((GROUP, "action"), zero))["next"]
        ends.append(td["truncated"].reshape(-1).tolist())
        if td["done"].any():
            td = env.reset(td.set("_reset", td["done"].clone()))
    assert ends == [[False, False], [True, False], [False, True]]


def test_benchmark_smoke(capsys):
    import importlib.util
    import math
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[2] / "benchmarks" / "bench_torchrl_env.py"
    spec = importlib.util.spec_from_file_location("_bench_torchrl_env", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(["--smoke"])
    out = capsys.readouterr().out
    for task in ("wmr_realistic_residual", "wmr_realistic"):
        for row in (f"{task}: FormationBatchedEnv, K=2", f"{task}: SerialEnv of one-team views, K=2"):
            assert f"| {row} |" in out and all(math.isfinite(v) and v > 0 for v in res.samples[row])
        assert f"| {task}: batched / serial, K=2 |" in out


def test_tuned_baseline_is_not_the_default():
    _, tuned = batched(baseline_params="tuned", num_envs=1)
    _, default = batched(num_envs=1)
    assert tuned.vec.controller.baseline_spec["params_name"] == "tuned"
    a, b = tuned.reset(), default.reset()
    zero = torch.zeros(1, tuned.n_agents, 2)
    a = tuned.step(a.set((GROUP, "action"), zero))["next"]
    b = default.step(b.set((GROUP, "action"), zero))["next"]
    assert not torch.equal(a[GROUP, "info", "a_base"], b[GROUP, "info", "a_base"])


def test_cost_reward_options_reach_the_env():
    _, env = batched(reward="cost", reward_scale=0.5, divergence_penalty="hold")
    assert (env.vec.reward_mode, env.vec.reward_scale, env.vec.divergence_penalty) == ("cost", 0.5, "hold")
    _, plain = batched()
    assert (plain.vec.reward_mode, plain.vec.reward_scale, plain.vec.divergence_penalty) == ("env", 1.0, "none")
    td = env.reset()
    r = env.step(td.set((GROUP, "action"), torch.zeros(3, env.n_agents, 2)))["next", GROUP, "reward"]
    assert torch.all(r < 0) and torch.all(torch.isfinite(r))


@pytest.mark.parametrize("config, error, match", [
    ({"reward": "costs"}, ValueError, "reward must be one of"),
    ({"reward_scale": 0}, ValueError, "reward_scale must be a finite number > 0"),
    ({"reward_scale": float("nan")}, ValueError, "reward_scale"),
    ({"divergence_penalty": "hold"}, ValueError, "needs reward='cost'"),
    ({"divergence_penalty": "always"}, ValueError, "divergence_penalty must be one of"),
    ({"reward": "cost", "batched": False}, ValueError, r"reward need\(s\) the batched env"),
    ({"baseline_params": "tunned"}, UnknownPresetError, "unknown parameter preset 'tunned'"),
    ({"baseline_params": 3}, TypeError, "baseline_params must be a preset name"),
])
def test_learner_options_are_validated(config, error, match):
    with pytest.raises(error, match=match):
        FormationTask.WMR_REALISTIC_RESIDUAL.get_task(config)


def test_hmas_has_no_tuned_preset():
    with pytest.raises(ValueError, match="only its default parameter set"):
        FormationTask.HMAS_IDEAL_RESIDUAL.get_task({"baseline_params": "tuned"})
    with pytest.raises(TypeError, match="reward applies to the residual tasks only"):
        FormationTask.HMAS_IDEAL.get_task({"reward": "cost"})
