"""MAPPO residual runs (``agents.benchmarl_train``): the exported checkpoint's
deterministic residual is the BenchMARL actor's, a tiny run writes an evaluation
history and checkpoints that ``ftform compare``'s loader reads, and bad settings and an
occupied run directory are refused.  Skipped where the marl extra is not installed
(.ci/run runs them in a venv with .[marl])."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("benchmarl", exc_type=ImportError)
torch = pytest.importorskip("torch", exc_type=ImportError)

from agents.benchmarl_task import GROUP, FormationTask, run_experiment  # noqa: E402
from agents.benchmarl_train import actor_state, export_actor, main, train_benchmarl  # noqa: E402
from agents.loading import load_agent, load_policy, predictor  # noqa: E402
from baselines.io import OutputExistsError  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

TINY = {"teams": 2, "frames_per_batch": 200, "n_minibatch_iters": 1, "minibatch_size": 100}


def test_exported_actor_is_the_benchmarl_actor(tmp_path):
    from benchmarl.algorithms import MappoConfig
    from benchmarl.models.mlp import MlpConfig
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.train import agent_metadata

    task = FormationTask.WMR_REALISTIC_RESIDUAL.get_task({"max_cycles": 20})
    algo = MappoConfig.get_from_yaml()
    algo.use_tanh_normal = False
    model = MlpConfig.get_from_yaml()
    model.num_cells, model.activation_class = [16, 8], torch.nn.Tanh
    exp = run_experiment(task, "mappo", seed=3, run=False, baseline_start=False, algorithm_config=algo, model_config=model,
                         experiment_overrides=dict(max_n_iters=1, max_n_frames=None, on_policy_collected_frames_per_batch=20,
                                                   on_policy_n_envs_per_worker=2, evaluation=False, loggers=[],
                                                   create_json=False, save_folder=str(tmp_path)))
    env = exp.test_env
    vec = env.base_env.vec if hasattr(env, "base_env") else env.vec
    meta = agent_metadata(vec, "ppo", {"training": {"engine": "benchmarl", "algorithm": "mappo"}})
    export_actor(actor_state(exp.policy), tmp_path / "ckpt", meta, -3.0)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        det = exp.policy(td)[GROUP, "action"].numpy()
    obs = td[GROUP, "observation"].numpy()
    fn = predictor(load_policy(tmp_path / "ckpt"))
    ours = fn(obs.reshape(-1, obs.shape[-1])).reshape(det.shape)
    assert np.abs(det).max() > 1e-3  # a random actor, not the zero start
    np.testing.assert_allclose(ours, np.clip(det, -1, 1), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="expected 40 -> 2 x 2"):
        export_actor(actor_state(exp.policy)[:-2] + [np.zeros((6, 8), np.float32), np.zeros(6, np.float32)],
                     tmp_path / "bad", meta, -3.0)


def test_tiny_run_writes_history_and_checkpoints(tmp_path, capsys):
    out = tmp_path / "run"
    cfg = train_benchmarl("qbot_realistic", frames=400, seed=0, out=out, hyperparams=TINY, eval_seeds=1, eval_every=200,
                      progress=False)
    hist = json.loads((out / "eval.json").read_text())
    assert [h["frames"] for h in hist] == [0, 200, 400]
    assert [h["timesteps"] for h in hist] == [0, 600, 1200]  # agent transitions: 3 followers
    assert all(np.isfinite(h["cost"]) and h["cost"] > 0 for h in hist)
    assert cfg["trained_frames"] == 400 and cfg["baseline"]["params_name"] == "tuned"
    assert cfg["baseline_eval_cost"] == hist[0]["cost"]
    agent = load_agent(out / "last")
    assert agent.metadata["training"]["engine"] == "benchmarl" and agent.metadata["training"]["algorithm"] == "mappo"
    assert agent.controller.baseline_spec["params_name"] == "tuned"
    assert (out / "best").is_dir() and (out / "benchmarl").is_dir()
    with pytest.raises(OutputExistsError, match="--overwrite"):
        train_benchmarl("qbot_realistic", frames=200, out=out, hyperparams=TINY, eval_seeds=1, progress=False)
    assert main(["--out", str(out), "--frames", "200", "--teams", "2", "--frames-per-batch", "200", "--eval-seeds", "1",
                 "--epochs", "1", "--minibatch", "100", "--no-progress"]) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("kwargs, match", [
    ({"hyperparams": {"lr_": 1e-3}}, "unknown MAPPO hyperparameter"),
    ({"algorithm": "qmix"}, "algorithm must be one of"),
    ({"hyperparams": {"teams": 3, "frames_per_batch": 200}}, "multiple of teams"),
    ({"hyperparams": {"teams": 0}}, "teams must be an integer >= 1"),
    ({"frames": 0}, "frames must be an integer >= 1"),
    ({"scenario": "moon"}, "scenario must be one of"),
])
def test_bad_settings_are_refused_before_anything_is_written(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        train_benchmarl(out=tmp_path / "x", progress=False, **kwargs)
    assert not (tmp_path / "x").exists()


def test_command_line_checks(capsys):
    for argv in (["--frames", "0", "--out", "x"], ["--lr", "-1", "--out", "x"], ["--scenario", "moon", "--out", "x"],
                 ["--algorithm", "qmix", "--out", "x"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_ippo_run_has_a_critic_per_agent(tmp_path):
    out = tmp_path / "ippo"
    cfg = train_benchmarl("ideal", frames=200, out=out, hyperparams=TINY, eval_seeds=1, eval_every=200, progress=False,
                          algorithm="ippo")
    assert cfg["algo"] == "ippo"
    agent = load_agent(out / "last")
    assert agent.metadata["training"]["algorithm"] == "ippo" and "per agent" in agent.metadata["training"]["critic"]
