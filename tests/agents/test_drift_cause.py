"""scripts/drift_cause.py on a tiny budget: the probe records the critic and the update,
each variant's factor is applied, and the command line refuses bad input."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("drift_cause", ROOT / "scripts" / "drift_cause.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    work = tmp_path_factory.mktemp("drift_cause")
    mod = _script()
    # 2 teams × 3 agents × 256 steps = 1536 transitions per rollout, 4 rollouts
    return mod, work, mod.study(["fixed_adv_scale", "lr_linear", "critic_pretrain", "shuffled_adv"], work, timesteps=6144,
                                eval_every=3072, teams=2, max_cycles=200, heldout=1, progress=False)


def test_records_and_factors(doc):
    mod, work, d = doc
    assert list(d["variants"]) == ["fixed_adv_scale", "lr_linear", "critic_pretrain", "shuffled_adv"]
    for name, r in d["variants"].items():
        ro = r["rollouts"]
        assert len(ro) == 4, name
        for x in ro:
            for k in ("explained_variance", "value_loss", "approx_kl", "adv_std", "grad_dot", "grad_noise", "mean_abs_mu",
                      "grad_dot_lambda1", "grad_noise_lambda1", "raw_dot", "raw_dot_lambda1", "raw_cross", "adv_std_lambda1"):
                assert np.isfinite(x[k]), (name, k)
            assert x["grad_noise"] >= 0 and x["grad_noise_lambda1"] >= 0
            assert x["grad_dot"] != x["grad_dot_lambda1"]  # GAE's λ = 0.95 and λ = 1 advantages differ
        assert [x["timesteps"] for x in ro] == [1536, 3072, 4608, 6144]
        # the episode window of each rollout (the teams reset together every 200 steps)
        assert [x["episode_step"] for x in ro] == [0, 56, 112, 168]
        s = r["summary"]
        assert s["J_eval_best"] <= s["J_eval_0"] and s["best_timesteps"] <= r["timesteps"]
        assert s["J_last"] == pytest.approx(r["heldout"]["last"]["J"])
        assert r["heldout"]["best"]["alpha"] == [0.3, 0.3]
        o = r["heldout"]["objective"]
        # the deterministic rollout of the objective check is the probe's
        assert o["J_last"] == pytest.approx(s["J_last"], rel=1e-9)
        assert all(np.isfinite(o[k]) and o[k] > 0 for k in ("reward_cost_last", "reward_cost_baseline",
                                                           "J_stochastic_last", "J_stochastic_baseline"))
        assert o["J_stochastic_baseline"] != o["J_baseline"]  # the sampled noise reaches the env
    # each follower's cost depends on its own residual only (ideal task: no coupling)
    c = d["coupling"]["change_per_follower"]
    assert all(abs(v[0]) > 1e-4 and v[1:] == [0.0, 0.0] for v in c.values())
    fixed = d["variants"]["fixed_adv_scale"]
    assert fixed["hyperparameters"]["normalize_advantage"] is False
    assert json.loads((work / "fixed_adv_scale" / "config.json").read_text())["sb3_resolved"]["normalize_advantage"] is False
    scales = [x["adv_scale"] for x in fixed["rollouts"]]
    assert scales == pytest.approx([1.0 / fixed["rollouts"][0]["adv_std"]] * 4, rel=1e-5)
    lrs = [x["learning_rate"] for x in d["variants"]["lr_linear"]["rollouts"]]
    assert lrs == pytest.approx([3e-4 * (1 - k / 4) for k in range(1, 5)])
    assert all(x["learning_rate"] == pytest.approx(3e-4) for x in d["variants"]["shuffled_adv"]["rollouts"])
    # the actor is frozen for the first quarter: the first update moves only the critic
    pre = d["variants"]["critic_pretrain"]["rollouts"]
    assert pre[0]["actor_frozen"] and pre[0]["approx_kl"] == 0.0 and pre[1]["mean_abs_mu"] == 0.0
    assert not pre[1]["actor_frozen"] and pre[1]["approx_kl"] > 0 and pre[2]["mean_abs_mu"] > 0


def test_outputs_and_rerun(doc, tmp_path):
    mod, work, d = doc
    md = mod.markdown(dict(d, command="python scripts/drift_cause.py"))
    assert md.count("\n| ") >= 2 * len(d["variants"]) + 2 and "critic_pretrain" in md
    mod.figure(d, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000
    # a complete run is not retrained: the same records come back
    again = mod.run_variant("lr_linear", work, 6144, 3072, 0, 2, 200, 1, False)
    assert again["rollouts"] == d["variants"]["lr_linear"]["rollouts"]


def test_command_line_errors(tmp_path, capsys):
    mod = _script()
    (tmp_path / "drift_cause.json").write_text("{}")
    for argv, flag in ((["--variants", "nope"], "--variants"), (["--timesteps", "0"], "--timesteps"),
                       (["--scenario", "nope"], "--scenario"),
                       ([], "--overwrite")):
        with pytest.raises(SystemExit) as e:
            mod.main(["--out", str(tmp_path), "--work", str(tmp_path / "w"), *argv])
        assert e.value.code == 2
        assert flag in capsys.readouterr().err
    assert not (tmp_path / "w").exists()


def test_normalize_advantage_hyperparameter():
    from agents.train import hyperparameters

    assert hyperparameters("ppo", "residual", {"normalize_advantage": False})["normalize_advantage"] is False
    with pytest.raises(ValueError, match="normalize_advantage must be true or false"):
        hyperparameters("ppo", "residual", {"normalize_advantage": 0})
    with pytest.raises(ValueError, match="unknown sac hyperparameter 'normalize_advantage'"):
        hyperparameters("sac", "residual", {"normalize_advantage": False})


def test_recipe_variants(tmp_path):
    """Each recipe candidate is mc_episode (λ = 1, whole-episode rollouts) plus its own
    factor, and it trains: one tiny run records the factor in its config."""
    from agents.train import hyperparameters

    mod = _script()
    recipe = [n for n in mod.VARIANTS if n.startswith("mc_") and not n.startswith("mc_episode") and "patience" not in n]
    factors = {"mc_lr_1e-4": ("learning_rate", 1e-4), "mc_lr_3e-5": ("learning_rate", 3e-5),
               "mc_target_kl_0.001": ("target_kl", 0.001), "mc_epochs_1": ("n_epochs", 1),
               "mc_clip_0.05": ("clip_range", 0.05), "mc_clip_0.02": ("clip_range", 0.02),
               "mc_batch_8192": ("batch_size", 8192)}
    assert sorted(recipe) == sorted(factors)
    from agents.train import PPO_V0_HYPERPARAMS

    default = hyperparameters("ppo", "residual", PPO_V0_HYPERPARAMS)  # the study's defaults
    for name, (key, value) in factors.items():
        hp = hyperparameters("ppo", "residual", {**PPO_V0_HYPERPARAMS, **mod.VARIANTS[name]["hp"]})
        assert hp["gae_lambda"] == 1.0 and hp["n_steps"] == 2048 and hp[key] == value, name
        assert default[key] != value
        assert {k for k in hp if hp[k] != default[k]} == {"gae_lambda", "n_steps", key}, name
    # ftform train's PPO default is the recipe measured as mc_clip_0.05 (docs/drift.md)
    assert hyperparameters("ppo", "residual") == hyperparameters(
        "ppo", "residual", {**PPO_V0_HYPERPARAMS, **mod.VARIANTS["mc_clip_0.05"]["hp"]})
    pure = hyperparameters("ppo", "pure")  # pure RL keeps the earlier settings
    assert {k: pure[k] for k in PPO_V0_HYPERPARAMS} == PPO_V0_HYPERPARAMS
    # one rollout of 2048 steps × 1 team × 3 agents
    r = mod.run_variant("mc_target_kl_0.001", tmp_path, 6144, 6144, 0, 1, 100, 1, False)
    cfg = json.loads((tmp_path / "mc_target_kl_0.001" / "config.json").read_text())
    assert cfg["sb3_resolved"]["target_kl"] == 0.001 and cfg["sb3_resolved"]["gae_lambda"] == 1.0
    assert cfg["hyperparameters"]["clip_range"] == 0.2  # PPO_V0_HYPERPARAMS under the variant's factor
    assert len(r["rollouts"]) == 1 and r["rollouts"][0]["timesteps"] == 6144
    assert np.isfinite(r["heldout"]["last"]["J"])


def test_patience_stops_training(tmp_path):
    """ftform train's validation-based early stopping: with the actor frozen no evaluation
    improves on the first, so training stops after `patience` of them; `last` is the
    policy of the stop and config.json says where it stopped."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.train import train

    class Freeze(BaseCallback):
        def _on_training_start(self):
            pol = self.model.policy
            for p in [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters()]:
                p.requires_grad_(False)

        def _on_step(self):
            return True

    kw = dict(algo="ppo", scenario="ideal", timesteps=960, seed=0, teams=1, env_overrides={"max_cycles": 40},
              hyperparams={"n_steps": 32, "batch_size": 96, "n_epochs": 1}, eval_every=96, eval_seeds=1, progress=False,
              tensorboard=False, baseline_params="tuned")
    cfg = train(out=tmp_path / "stop", patience=2, callbacks=[Freeze()], **kw)
    ev = json.loads((tmp_path / "stop" / "eval.json").read_text())
    assert [e["timesteps"] for e in ev] == [0, 96, 192]
    assert [e.get("best", False) for e in ev] == [True, False, False]
    assert cfg["patience"] == 2 and cfg["stopped_early_at"] == 192 and cfg["trained_timesteps"] < 960
    assert (tmp_path / "stop" / "last").is_dir()
    full = train(out=tmp_path / "full", callbacks=[Freeze()], **kw)
    assert full["patience"] is None and full["stopped_early_at"] is None and full["trained_timesteps"] == 960
    with pytest.raises(ValueError, match="patience must be an integer >= 1"):
        train(out=tmp_path / "bad", patience=0, **kw)


def test_collect_table(doc, tmp_path, capsys):
    """--collect: one row per variant, task and seed of the studies under DIR, and each
    variant's worst drift."""
    mod, work, d = doc
    for seed in (0, 1):
        (tmp_path / f"ideal_seed{seed}").mkdir()
        (tmp_path / f"ideal_seed{seed}" / "drift_cause.json").write_text(json.dumps(mod.rounded(dict(d, seed=seed))))
    assert mod.main(["--collect", str(tmp_path)]) == 0
    table = (tmp_path / "recipe.md").read_text()
    rows = [x for x in table.splitlines() if x.startswith("| lr_linear |")]
    assert len(rows) == 3 and "| ideal | 0 |" in rows[0] and "| ideal | 1 |" in rows[1]
    drift = d["variants"]["lr_linear"]["summary"]["drift"]
    assert f"{100 * drift:+.2f} %" in rows[0] and rows[2].startswith("| lr_linear | 2 |")
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        mod.main(["--collect", str(tmp_path / "empty")])
    assert e.value.code == 2 and "--collect" in capsys.readouterr().err
