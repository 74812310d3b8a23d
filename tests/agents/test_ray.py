"""Ray runs of the sweeps: identical to the serial runs, failures named by task.  Local
Ray with one CPU.  Skipped where the ray extra is not installed (.ci/run runs them in
a venv with .[ray,test])."""
import json

import pytest

ray = pytest.importorskip("ray")

pytestmark = pytest.mark.ray


@pytest.fixture(scope="module")
def local_ray():
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, logging_level="WARNING")
    yield ray
    if started:
        ray.shutdown()


def _same(a, b):
    """Exact equality of JSON-able results (NaN equal to NaN; floats by repr)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_robustness_on_ray_is_the_serial_run(local_ray):
    from baselines.robustness import robustness_study

    kw = dict(seeds=range(2), duration=1.0, grid={"delay_steps": [0, 2]}, preset_cell=False, progress=False)
    serial = robustness_study(**kw)
    on_ray = robustness_study(use_ray=True, **kw)
    assert len(serial["rows"]) == 2 * 3  # 2 cells × 3 policies
    assert [(r["factor"], r["level"], r["policy"]) for r in on_ray["rows"]] == \
        [(r["factor"], r["level"], r["policy"]) for r in serial["rows"]]
    assert _same(on_ray, serial)
    # the cells differ from each other, so the check is not vacuous
    assert serial["rows"][0]["iae_m_s"] != serial["rows"][3]["iae_m_s"]


def test_a_failing_ray_task_is_named(local_ray):
    from baselines.robustness import POLICIES, cell_row
    from baselines.tasks import TaskError, map_tasks

    ft = POLICIES["fixed-time"]
    tasks = [("delay_steps", 0, "fixed-time", ft, [0], 0.5), ("no_such_factor", 1, "fixed-time", ft, [3], 0.5)]
    with pytest.raises(TaskError) as ei:
        map_tasks(cell_row, tasks, ["delay_steps=0 / fixed-time (seed 0)", "no_such_factor=1 / fixed-time (seed 3)"],
                  use_ray=True, progress=False)
    assert [f[0] for f in ei.value.failures] == ["no_such_factor=1 / fixed-time (seed 3)"]
    assert "unknown factor 'no_such_factor'" in str(ei.value)


TINY = ["--timesteps", "1", "--env-kwargs", '{"max_cycles": 60}', "--hp", "train_batch_size=120",
        "--hp", "minibatch_size=120", "--hp", "num_epochs=1", "--eval-seeds", "2", "--no-progress"]


@pytest.fixture(scope="module")
def rllib_run(local_ray, tmp_path_factory):
    """One RLlib PPO iteration with one remote env runner, exported."""
    from agents.cli import main

    out = tmp_path_factory.mktemp("rllib") / "run"
    assert main(["train", "--engine", "rllib", "--num-env-runners", "1", "--out", str(out), *TINY]) == 0
    return out


def test_rllib_weights_map_onto_the_sb3_policy():
    """A default PPO module of random weights and the SB3 policy the export builds give the same mean action."""
    import numpy as np
    import torch
    from gymnasium import spaces
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from agents.rllib import sb3_policy

    O, I, net = 31, 2, [16, 8]
    spec = RLModuleSpec(module_class=DefaultPPOTorchRLModule,
                        observation_space=spaces.Box(-10, 10, (O,), np.float32), action_space=spaces.Box(-1, 1, (I,), np.float32),
                        model_config=DefaultModelConfig(fcnet_hiddens=net, fcnet_activation="tanh", vf_share_layers=False,
                                                        free_log_std=True))
    torch.manual_seed(0)
    module = spec.build()
    with torch.no_grad():
        for p in module.parameters():
            p.normal_(0.0, 0.5)
    state = {k: v.detach().numpy() for k, v in module.state_dict().items()}
    policy, _ = sb3_policy(state, O, I, net, log_std_init=-2.0)
    obs = torch.as_tensor(np.random.default_rng(1).normal(0, 2, (64, O)), dtype=torch.float32)
    with torch.no_grad():
        out = module.forward_inference({"obs": obs})
        mean_rllib = out["action_dist_inputs"][:, :I]
        dist = policy.get_distribution(obs).distribution
        values_rllib = module.compute_values({"obs": obs})
        values_sb3 = policy.predict_values(obs)[:, 0]
    assert float(mean_rllib.abs().max()) > 0.1  # a non-trivial map
    assert torch.allclose(dist.mean, mean_rllib, atol=1e-6, rtol=0)
    assert torch.allclose(dist.stddev, torch.exp(module.pi.log_std).expand_as(dist.stddev), atol=1e-7, rtol=0)
    assert torch.allclose(values_sb3, values_rllib, atol=1e-5, rtol=0)


def test_sb3_state_dict_names_a_wrong_layout():
    import numpy as np

    from agents.rllib import sb3_state_dict

    with pytest.raises(ValueError, match="missing .*pi.log_std"):
        sb3_state_dict({"pi.net.mlp.0.weight": np.zeros((2, 4))}, 1)


def test_rllib_run_is_an_ordinary_checkpoint(rllib_run):
    from agents.loading import load_agent, read_metadata

    cfg = json.loads((rllib_run / "config.json").read_text())
    assert cfg["engine"] == "rllib" and cfg["iterations"] == 1 and cfg["num_env_runners"] == 1
    assert cfg["trained_timesteps"] >= 120 * 3
    hist = json.loads((rllib_run / "eval.json").read_text())
    assert [h["iteration"] for h in hist] == [0, 1]
    assert hist[0]["cost"] == pytest.approx(cfg["baseline_eval_cost"])  # the zero head is the baseline
    for name in ("best", "last"):
        meta = read_metadata(rllib_run / name)
        assert meta["algo"] == "ppo" and meta["training"]["engine"] == "rllib"
        agent = load_agent(rllib_run / name)  # safetensors + JSON only
        assert agent is not None


def test_train_rllib_refuses_a_used_out(rllib_run, capsys):
    from agents.cli import main

    with pytest.raises(SystemExit) as ei:
        main(["train", "--engine", "rllib", "--num-env-runners", "0", "--out", str(rllib_run), *TINY])
    assert ei.value.code == 2 and "--overwrite" in capsys.readouterr().err


def test_compare_cli_on_ray_is_the_serial_run(local_ray, rllib_run, tmp_path, capsys):
    """ftform compare of the scripted rows and the RLlib agent, serially and on Ray."""
    from agents.cli import main

    docs = []
    for name, extra in (("serial", []), ("ray", ["--ray"])):
        out = tmp_path / name
        assert main(["compare", str(rllib_run / "last"), "--out", str(out), "--seeds", "2", "--no-plots", "--no-progress",
                     *extra]) == 0
        doc = json.loads((out / "compare.json").read_text())
        for k in ("wall_time_s", "versions"):
            doc.pop(k)
        for row in doc["policies"].values():
            row.pop("wall_s")
        docs.append(doc)
    assert "ppo residual (rllib)" in docs[0]["policies"] and len(docs[0]["policies"]) >= 3
    assert _same(docs[1], docs[0])


def test_benchmark_on_ray_is_the_serial_run(local_ray, tmp_path):
    from agents.benchmark import benchmark

    kw = dict(suite_version="v0-smoke", tasks=["wmr3-paper-ideal", "hmas5-ring-m3"], progress=False, plots=False)
    serial = benchmark("fixed_time", tmp_path / "s", **kw)
    on_ray = benchmark("fixed_time", tmp_path / "r", use_ray=True, **kw)
    for tid in kw["tasks"]:
        a, b = serial["tasks"][tid], on_ray["tasks"][tid]
        assert _same(a["episodes"], b["episodes"]) and a["score"] == b["score"]
    assert _same(serial["aggregate"], on_ray["aggregate"])
    assert serial["tasks"]["wmr3-paper-ideal"]["score"] != serial["tasks"]["hmas5-ring-m3"]["score"]


def test_the_ray_overhead_benchmark_reports_every_part(capsys):
    """benchmarks/bench_ray_overhead.py: one round, five positive times (a fresh process
    with its own local Ray, so no fixture)."""
    import importlib.util
    import math
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[2] / "benchmarks" / "bench_ray_overhead.py"
    spec = importlib.util.spec_from_file_location("_bench_ray_overhead", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--rounds", "1"])
    row = capsys.readouterr().out.strip().splitlines()[-1]
    times = [float(v) for v in row.strip("|").split("|")]
    assert len(times) == 5 and all(math.isfinite(t) and t > 0 for t in times), row
