"""The BenchMARL tasks (``agents.benchmarl_task``): the TorchRL env of every task has the
specs of our spaces and steps the env it wraps (its vectorised step is TorchRL's
PettingZooWrapper step), the residual task's zero action is the fixed-time baseline's
rollout, configs are validated, a residual policy starts at the baseline, and MAPPO
and IPPO run one iteration.  Skipped where the marl extra is not installed (.ci/run
runs them in a venv with .[marl,test])."""
from __future__ import annotations

import csv
import subprocess
import sys
import warnings

import numpy as np
import pytest

pytest.importorskip("benchmarl", exc_type=ImportError)  # ImportError: also under -p tests.no_torch
torch = pytest.importorskip("torch", exc_type=ImportError)

from agents.benchmarl_task import (GROUP, FormationTask, FormationTaskClass, FormationTaskConfig,  # noqa: E402
                                   main, make_parallel_env, run_experiment)
from agents.wrappers import ResidualParallelEnv  # noqa: E402
from benchmarl.experiment.callback import Callback  # noqa: E402
from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy  # noqa: E402
from ftform_env import hmas_formation_v0, wmr_formation_v0  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

ALL = [t.name for t in FormationTask]
SHORT = {"max_cycles": 12}


def torchrl_env(name, config=None, seed=0):
    """The one-team TorchRL view of a task (the batched env has tests of its own)."""
    config = dict(SHORT if config is None else config)
    config.setdefault("batched", False)
    task = FormationTask[name].get_task(config)
    return task, task.get_env_fun(num_envs=1, continuous_actions=True, seed=seed, device="cpu")()


def test_the_task_set():
    assert ALL == ["WMR_IDEAL", "WMR_REALISTIC", "HMAS_IDEAL", "HMAS_REALISTIC", "WMR_IDEAL_RESIDUAL",
                   "WMR_REALISTIC_RESIDUAL", "HMAS_IDEAL_RESIDUAL", "HMAS_REALISTIC_RESIDUAL"]
    for name in ALL:
        task = FormationTask[name].get_task()
        assert isinstance(task, FormationTaskClass) and task.env_name() == FormationTask.env_name() == "ftform"
        s = task.settings
        assert s.family == name.split("_")[0].lower()
        assert s.scenario == ("qbot_realistic" if "REALISTIC" in name else "ideal")
        assert s.residual == name.endswith("_RESIDUAL")
        assert s.env_options.get("scenario", "ideal") == s.scenario
        assert s.max_cycles == 2000  # the env default
        assert (s.alpha is not None) == s.residual
        assert task.supports_continuous_actions() and not task.supports_discrete_actions()
        # the default of get_from_yaml without a path, and equality by name and config
        assert FormationTask[name].get_from_yaml() == task


def test_config_from_yaml(tmp_path):
    path = tmp_path / "task.yaml"
    path.write_text("max_cycles: 33\nalpha: [0.1, 0.2]\nteam_reward: true\n")
    task = FormationTask.WMR_REALISTIC_RESIDUAL.get_from_yaml(str(path))
    assert task.settings.max_cycles == 33 and task.settings.alpha == (0.1, 0.2)
    assert task.settings.env_options["team_reward"] is True
    path.write_text("max_cycles: 33\nalfa: 0.1\n")
    with pytest.raises(TypeError, match="alfa"):
        FormationTask.WMR_REALISTIC_RESIDUAL.get_from_yaml(str(path))


@pytest.mark.parametrize("name", ALL)
def test_specs_are_our_spaces(name):
    task, env = torchrl_env(name)
    par = make_parallel_env(task.settings)
    agents = list(par.possible_agents)
    assert task.group_map(env) == {GROUP: agents}
    obs = task.observation_spec(env)[GROUP, "observation"]
    act = task.action_spec(env)[GROUP, "action"]
    o, a = par.observation_space(agents[0]), par.action_space(agents[0])
    assert obs.shape == (len(agents),) + o.shape and act.shape == (len(agents),) + a.shape
    assert obs.dtype == act.dtype == torch.float32
    np.testing.assert_array_equal(act.space.low.numpy(), np.broadcast_to(a.low, act.shape))
    np.testing.assert_array_equal(act.space.high.numpy(), np.broadcast_to(a.high, act.shape))
    if task.settings.residual:
        assert isinstance(par, ResidualParallelEnv)
        np.testing.assert_array_equal(obs.space.low.numpy(), np.broadcast_to(o.low, obs.shape))
        assert a.shape == (par.env.core.input_dim,)  # the residual acts on the physical inputs only
    else:
        assert a.shape == (par.core.input_dim,)  # message_dim 0 on the plain tasks
    assert task.state_spec(env)["state"].shape == par.state_space.shape
    info = task.info_spec(env)[GROUP, "info"]
    _, infos = par.reset(seed=0)
    assert set(info.keys()) == set(infos[agents[0]])
    assert task.action_mask_spec(env) is None and task.max_steps(env) == 12 and not task.has_render(env)


@pytest.mark.parametrize("name", ["WMR_IDEAL", "HMAS_REALISTIC", "WMR_REALISTIC_RESIDUAL", "HMAS_IDEAL_RESIDUAL"])
def test_rollout_steps_the_wrapped_env(name):
    """A TorchRL rollout of random actions gives the observations, rewards and state of
    the PettingZoo env stepped directly with the same actions."""
    task, env = torchrl_env(name)
    torch.manual_seed(3)
    td = env.rollout(6, auto_reset=False, tensordict=env.reset(seed=11))
    assert td.batch_size == (6,)
    par = make_parallel_env(task.settings)
    agents = list(par.possible_agents)
    obs, _ = par.reset(seed=11)
    np.testing.assert_array_equal(td[GROUP, "observation"][0].numpy(), np.stack([obs[a] for a in agents]).astype(np.float32))
    for t in range(6):
        action = td[GROUP, "action"][t].numpy()
        assert np.all(np.abs(action) <= 1)
        obs, rew, term, trunc, infos = par.step({a: action[i] for i, a in enumerate(agents)})
        nxt = td["next"]
        np.testing.assert_array_equal(nxt[GROUP, "observation"][t].numpy(),
                                      np.stack([obs[a] for a in agents]).astype(np.float32))
        np.testing.assert_array_equal(nxt[GROUP, "reward"][t, :, 0].numpy(),
                                      np.array([rew[a] for a in agents], dtype=np.float32))
        np.testing.assert_array_equal(nxt["state"][t].numpy(), par.state())
        for key, value in nxt[GROUP, "info"][t].items():
            np.testing.assert_array_equal(value.numpy(), np.stack([np.asarray(infos[a][key], dtype=np.float32) for a in agents]))
        assert not nxt["done"][t].item() and not any(term.values()) and not any(trunc.values())
    assert np.all(np.isfinite(td["next", GROUP, "reward"].numpy()))
    assert np.any(td["next", GROUP, "reward"].numpy() != 0)


def test_the_seed_fixes_the_episodes():
    def first_obs(seed):
        _, env = torchrl_env("WMR_REALISTIC_RESIDUAL", seed=seed)
        return [env.reset()[GROUP, "observation"].numpy() for _ in range(2)]

    a, b, c = first_obs(4), first_obs(4), first_obs(5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_episode_is_truncated_at_max_cycles():
    task, env = torchrl_env("WMR_IDEAL_RESIDUAL", {"max_cycles": 7})
    assert task.max_steps(env) == 7
    td = env.rollout(20, break_when_any_done=True)
    assert td.batch_size == (7,)
    assert td["next", "truncated"][-1].item() and not td["next", "terminated"][-1].item()
    assert not td["next", "done"][:-1].any()


@pytest.mark.parametrize("name,make,policy", [
    ("WMR_IDEAL_RESIDUAL", wmr_formation_v0.parallel_env, FixedTimeWMRPolicy),
    ("HMAS_REALISTIC_RESIDUAL", hmas_formation_v0.parallel_env, FixedTimeHMASPolicy),
])
def test_zero_residual_is_the_baseline(name, make, policy):
    """Zero actions on the residual task: the team is driven by the fixed-time baseline
    (its rollout on the plain env, step for step), and the observations are those of
    ResidualParallelEnv on the same env and baseline."""
    steps, alpha = 25, 0.3
    task, env = torchrl_env(name, {"max_cycles": 40, "alpha": alpha})
    td = env.reset(seed=5)
    zeros = torch.zeros(task.action_spec(env)[GROUP, "action"].shape)
    out = []
    for _ in range(steps):
        td[GROUP, "action"] = zeros.clone()
        td = env.step(td)
        out.append(td["next"].clone())
        td = td["next"]
    opts = task.settings.env_options
    # the baseline alone on the plain env
    plain = make(**opts)
    base = policy(plain)
    obs, _ = plain.reset(seed=5)
    base.reset()
    # the wrapper directly, on its own env and baseline
    inner = make(**opts)
    wrapper = ResidualParallelEnv(inner, policy(inner), alpha)
    wobs, _ = wrapper.reset(seed=5)
    agents = list(plain.possible_agents)
    moved = False
    for t in range(steps):
        act = base(obs)
        obs, rew, _, _, infos = plain.step(act)
        wobs, wrew, _, _, winfos = wrapper.step({a: np.zeros(wrapper.action_space(a).shape) for a in agents})
        info = out[t][GROUP, "info"]
        for i, a in enumerate(agents):
            a_base = np.asarray(act[a][: len(winfos[a]["a_base"])])
            np.testing.assert_array_equal(winfos[a]["a_base"], a_base)   # the wrapper's a_base is the baseline's action
            np.testing.assert_array_equal(info["a_base"][i].numpy(), a_base.astype(np.float32))
            np.testing.assert_array_equal(info["a_res"][i].numpy(), 0.0)
            np.testing.assert_array_equal(info["commanded_input"][i].numpy(),
                                          np.asarray(infos[a]["commanded_input"], dtype=np.float32))
            np.testing.assert_array_equal(info["formation_error"][i].numpy(),
                                          np.asarray(infos[a]["formation_error"], dtype=np.float32))
            moved |= bool(np.any(a_base != 0))
        np.testing.assert_array_equal(out[t][GROUP, "observation"].numpy(), np.stack([wobs[a] for a in agents]).astype(np.float32))
        np.testing.assert_array_equal(out[t][GROUP, "reward"][:, 0].numpy(), np.array([rew[a] for a in agents], dtype=np.float32))
    assert moved  # the baseline acted, so the comparison is not of zeros


def test_residual_action_moves_the_input_by_alpha():
    task, env = torchrl_env("WMR_IDEAL_RESIDUAL", {"max_cycles": 10, "alpha": [0.2, 0.1]})
    td = env.reset(seed=2)
    res = torch.tensor([[0.5, -1.0], [0.0, 0.25], [-0.5, 1.0]])
    td[GROUP, "action"] = res
    info = env.step(td)["next", GROUP, "info"]
    want = np.clip(info["a_base"].numpy() + np.array([0.2, 0.1], dtype=np.float32) * res.numpy(), -1, 1)
    scale = np.array([10.0, 5.0], dtype=np.float32)  # max angular / linear acceleration
    np.testing.assert_allclose(info["commanded_input"].numpy(), want * scale, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(info["a_res"].numpy(), res.numpy())


def test_config_options_reach_the_env():
    task, env = torchrl_env("HMAS_IDEAL", {"n_followers": 5, "topology": "ring", "order": 2, "dim": 3, "max_cycles": 9})
    assert len(task.group_map(env)[GROUP]) == 5
    assert task.action_spec(env)[GROUP, "action"].shape == (5, 3)
    assert task.max_steps(env) == 9
    task = FormationTask.HMAS_REALISTIC_RESIDUAL.get_task({"dim": 3, "alpha": [0.1, 0.2, 0.3]})
    assert task.settings.alpha == (0.1, 0.2, 0.3) and task.settings.env_options["scenario"] == "qbot_realistic"
    # the residual env carries the baseline's message channel, the plain one none unless asked
    assert FormationTask.WMR_IDEAL_RESIDUAL.get_task().settings.env_options["message_dim"] == 2
    assert FormationTask.WMR_IDEAL.get_task().settings.env_options["message_dim"] == 0
    _, env = torchrl_env("WMR_IDEAL", {"message_dim": 2, "max_cycles": 5})
    assert env.full_action_spec[GROUP, "action"].shape == (3, 4)


def test_bad_configs_are_rejected_by_name():
    with pytest.raises(TypeError, match=r"max_cycle \(did you mean 'max_cycles'\?\), n_follower \(did you mean 'n_followers'\?\)"):
        FormationTask.WMR_IDEAL.get_task({"n_follower": 4, "max_cycle": 10})
    with pytest.raises(TypeError, match="alpha applies to the residual tasks only"):
        FormationTask.HMAS_IDEAL.get_task({"alpha": 0.2})
    with pytest.raises(TypeError, match="scenario is fixed by the task"):
        FormationTask.WMR_IDEAL_RESIDUAL.get_task({"scenario": "qbot_realistic"})
    with pytest.raises(TypeError, match="render_mode is fixed by the task"):
        FormationTask.WMR_IDEAL.get_task({"render_mode": "rgb_array"})
    with pytest.raises(TypeError, match="must be a dict"):
        FormationTask.WMR_IDEAL.get_task([("max_cycles", 3)])
    with pytest.raises(ValueError, match="max_cycles"):
        FormationTask.WMR_IDEAL.get_task({"max_cycles": 0})
    with pytest.raises(ValueError, match="alpha"):
        FormationTask.WMR_IDEAL_RESIDUAL.get_task({"alpha": -0.1})
    with pytest.raises(ValueError, match="alpha"):
        FormationTask.WMR_IDEAL_RESIDUAL.get_task({"alpha": [0.1, 0.2, 0.3]})
    with pytest.raises(TypeError, match="alpha"):
        FormationTask.WMR_IDEAL_RESIDUAL.get_task({"alpha": "0.3"})
    with pytest.raises(ValueError, match="unknown ftform task"):
        FormationTaskConfig.from_dict("WMR_PERFECT", {})
    task = FormationTask.WMR_IDEAL.get_task({"max_cycles": 5})
    with pytest.raises(ValueError, match="continuous actions only"):
        task.get_env_fun(1, False, 0, "cpu")


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_one_iteration_trains(algorithm, tmp_path):
    """One iteration of 40 frames (2 serial envs of 20), evaluation on one episode: the
    policy's weights change, the frames are counted and the logged returns are finite."""
    task = FormationTask.WMR_IDEAL_RESIDUAL.get_task({"max_cycles": 10})
    exp = run_experiment(task, algorithm, seed=0, run=False, experiment_overrides=dict(
        max_n_iters=1, max_n_frames=None, on_policy_collected_frames_per_batch=40, on_policy_n_envs_per_worker=2,
        on_policy_n_minibatch_iters=2, on_policy_minibatch_size=20, evaluation=True, evaluation_interval=40,
        evaluation_episodes=1, loggers=["csv"], create_json=False, save_folder=str(tmp_path), checkpoint_at_end=False))
    assert exp.max_steps == 10 and exp.group_map == {GROUP: ["follower_0", "follower_1", "follower_2"]}
    # MAPPO's critic is centralised (one value for the team, from the state), IPPO's per agent
    assert exp.algorithm_config.__class__.__name__.lower().startswith(algorithm)
    assert exp.state_spec is not None
    policy = exp.policy
    before = _params(policy)
    exp.run()
    after = _params(policy)
    assert exp.total_frames == 40 and exp.n_iters_performed == 1
    assert any(not torch.equal(b, a) for b, a in zip(before, after))
    assert np.isfinite(float(exp.mean_return)) and float(exp.mean_return) < 0  # rewards are costs
    scalars = list(tmp_path.rglob("eval_reward_episode_reward_mean.csv"))
    assert len(scalars) == 1
    with open(scalars[0]) as f:
        rows = list(csv.reader(f))
    assert len(rows) == 1 and np.isfinite(float(rows[0][1])) and float(rows[0][1]) < 0


def test_command_line(tmp_path, capsys):
    rc = main(["--algorithm", "ippo", "--task", "hmas_ideal", "--option", "max_cycles=8", "--out", str(tmp_path),
               "--set", "max_n_iters=1", "--set", "max_n_frames=null", "--set", "on_policy_collected_frames_per_batch=16",
               "--set", "on_policy_n_envs_per_worker=2", "--set", "on_policy_minibatch_size=8",
               "--set", "on_policy_n_minibatch_iters=1", "--set", "evaluation=false", "--set", "create_json=false"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "ippo on hmas_ideal: 16 frames, 1 iterations" in out
    assert main(["--task", "wmr_ideal", "--option", "alpha=0.3"]) == 2
    assert "alpha applies to the residual tasks only" in capsys.readouterr().err
    assert main(["--task", "wmr_ideal", "--set", "max_n_framez=10"]) == 2
    assert "max_n_framez" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["--task", "wmr_perfect"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["--task", "wmr_ideal", "--seed", "-1"])
    assert e.value.code == 2 and "--seed" in capsys.readouterr().err


def test_the_packages_do_not_import_benchmarl():
    code = ("import sys, agents, ftform_env, agents.wrappers, agents.residual, agents.common\n"
            "bad = [m for m in ('benchmarl', 'torchrl', 'tensordict') if m in sys.modules]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_warnings_free_validation():
    """Making a task warns about nothing (BenchMARL warns when a task has no config class)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        FormationTask.HMAS_REALISTIC_RESIDUAL.get_task({"max_cycles": 3})


class Recorder(Callback):
    """Keeps the residuals of every collected batch."""

    def __init__(self):
        super().__init__()
        self.a_res = []

    def on_batch_collected(self, batch):
        self.a_res.append(batch["next", GROUP, "info", "a_res"].numpy().copy())


TINY = dict(max_n_iters=1, max_n_frames=None, on_policy_collected_frames_per_batch=60, on_policy_n_envs_per_worker=2,
            on_policy_n_minibatch_iters=1, on_policy_minibatch_size=30, evaluation=False, loggers=[], create_json=False,
            checkpoint_at_end=False)


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_residual_policy_starts_at_the_baseline(algorithm, tmp_path):
    """On a residual task the experiment's policy starts at the zero residual: its
    deterministic action is exactly 0 (the baseline drives the team) and the collected
    residuals have the small initial noise (tanh of N(0, e^-2)); BenchMARL's own
    initialisation (baseline_start=False) has neither."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.benchmarl_task import BASELINE_START_SCALE

    task = FormationTask.WMR_REALISTIC_RESIDUAL.get_task({"max_cycles": 30})
    spread = {}
    for start in (True, False):
        rec = Recorder()
        exp = run_experiment(task, algorithm, seed=1, run=False, baseline_start=start, callbacks=[rec],
                             experiment_overrides=dict(TINY, save_folder=str(tmp_path)))
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            td = exp.test_env.rollout(8, policy=exp.policy)
        det = td["next", GROUP, "info", "a_res"].numpy()
        assert np.all(det == 0) == start
        exp.run()
        (a_res,) = rec.a_res
        assert a_res.shape == (2, 30, 3, 2)  # 60 frames = 2 envs x 30 steps, 3 followers, 2 inputs
        spread[start] = float(a_res.std())
    assert 0.5 * BASELINE_START_SCALE < spread[True] < 1.5 * BASELINE_START_SCALE
    assert spread[False] > 3 * BASELINE_START_SCALE


def test_start_at_baseline_checks(tmp_path):
    from agents.benchmarl_task import BaselineStart, start_at_baseline

    with pytest.raises(ValueError, match="scale"):
        BaselineStart(0.0)
    with pytest.raises(ValueError, match="scale"):
        BaselineStart(float("nan"))
    task = FormationTask.WMR_IDEAL.get_task({"max_cycles": 5})
    exp = run_experiment(task, "ippo", run=False, experiment_overrides=dict(TINY, save_folder=str(tmp_path)))
    assert start_at_baseline(exp.policy, 0.5) == 1
    loc_scale = exp.policy.module[0].module[0]  # the actor before the sampler
    with torch.no_grad():
        out = loc_scale(exp.test_env.reset())
    np.testing.assert_array_equal(out[GROUP, "loc"].numpy(), 0.0)
    np.testing.assert_allclose(out[GROUP, "scale"].numpy(), 0.5, rtol=1e-6)


@pytest.mark.parametrize("name", ["WMR_REALISTIC", "HMAS_IDEAL_RESIDUAL"])
def test_fast_step_is_pettingzoo_wrappers_step(name):
    """The vectorised step gives exactly what TorchRL's own PettingZooWrapper step
    gives (every key, dtype and value), to the end of an episode."""
    from torchrl.envs import PettingZooWrapper

    from agents.benchmarl_task import FormationTorchRLEnv

    task = FormationTask[name].get_task({"max_cycles": 9})
    ours, ref = (cls(env=make_parallel_env(task.settings), return_state=True, group_map={GROUP: [f"follower_{i}" for i in range(3)]},
                     categorical_actions=True, seed=7, device="cpu", done_on_any=True)
                 for cls in (FormationTorchRLEnv, PettingZooWrapper))
    assert type(ours) is FormationTorchRLEnv and type(ref) is PettingZooWrapper
    torch.manual_seed(0)
    a, b = ours.reset(seed=3), ref.reset(seed=3)
    for t in range(9):
        action = ours.full_action_spec.rand()[GROUP, "action"]
        a[GROUP, "action"], b[GROUP, "action"] = action.clone(), action.clone()
        a, b = ours.step(a), ref.step(b)
        na, nb = a["next"], b["next"]
        assert set(na.keys(True, True)) == set(nb.keys(True, True))
        for key in nb.keys(True, True):
            assert na[key].dtype == nb[key].dtype and na[key].shape == nb[key].shape, key
            torch.testing.assert_close(na[key], nb[key], rtol=0, atol=0, msg=str(key))
        a, b = na, nb
    assert bool(a["done"]) and bool(a["truncated"])
