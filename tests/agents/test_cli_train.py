"""``ftform train`` output directories and timesteps: the default directory is one per
configuration, a used one is refused without ``--overwrite``, and the trained
timesteps, the report and the progress bar agree."""
from __future__ import annotations

import json

from agents.cli import main
from agents.train import default_out, effective_timesteps, hyperparameters
from tests.cli_exit import exit2 as _exit2

TINY = ["--timesteps", "300", "--teams", "2", "--env-kwargs", '{"max_cycles": 40}', "--eval-seeds", "1",
        "--eval-every", "300", "--hp", "net_arch=[8]", "--hp", "n_steps=16", "--hp", "batch_size=96", "--hp", "n_epochs=1"]




def test_default_out_is_one_directory_per_configuration(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["train", "--seed", "1", "--no-progress", *TINY]) == 0
    first = tmp_path / default_out("ppo", "residual", "ideal", 1)
    assert first == tmp_path / "out" / "train" / "ppo_residual_ideal_seed1"
    assert (first / "best" / "ftform_agent.json").exists() and (first / "last" / "ftform_agent.json").exists()
    assert main(["train", "--seed", "2", "--no-progress", *TINY]) == 0
    assert (tmp_path / default_out("ppo", "residual", "ideal", 2) / "config.json").exists()
    assert len({default_out(a, m, s, 0) for a in ("ppo", "sac") for m in ("residual", "pure")
                for s in ("ideal", "qbot_realistic")}) == 8
    before = (first / "config.json").read_bytes()
    err = _exit2(["train", "--seed", "1", "--no-progress", *TINY], capsys)
    assert "already holds results of `ftform train`" in err and "--overwrite" in err
    assert (first / "config.json").read_bytes() == before


def test_overwrite_replaces_the_whole_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--no-progress", *TINY]) == 0
    (out / "best.zip").write_bytes(b"an old checkpoint")
    (out / "tb" / "stale.txt").write_text("old log")
    _exit2(["train", "--out", str(out), "--no-progress", *TINY], capsys)
    assert (out / "best.zip").exists()
    assert main(["train", "--out", str(out), "--overwrite", "--no-progress", *TINY]) == 0
    assert not (out / "best.zip").exists() and not (out / "tb" / "stale.txt").exists()
    assert (out / "best" / "policy.safetensors").exists()


def test_timesteps_rounding_is_stated_and_the_bar_agrees(tmp_path, capsys):
    hp = hyperparameters("ppo", "residual", {"n_steps": 16})
    want = effective_timesteps("ppo", 300, 6, hp)
    assert want == 384  # whole rollouts of 16 steps × 6 rows
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *TINY]) == 0
    err = capsys.readouterr().err
    assert "300 requested, 384 trained" in err
    assert "384/384" in err  # the progress bar counts to what is trained
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["timesteps_requested"] == 300 and cfg["timesteps"] == cfg["trained_timesteps"] == 384
    assert effective_timesteps("ppo", 384, 6, hp) == 384  # an exact request is not rounded
    assert effective_timesteps("sac", 301, 6, {"train_freq": 1}) == 306


def test_reward_scale_chattering_weight_and_body_frame_flags(tmp_path, capsys):
    for bad in ("0", "-1", "nan"):
        err = _exit2(["train", "--out", str(tmp_path / "bad"), "--reward-scale", bad, *TINY], capsys)
        assert "--reward-scale" in err
    err = _exit2(["train", "--out", str(tmp_path / "bad"), "--chattering-weight", "-1", *TINY], capsys)
    assert "--chattering-weight" in err
    err = _exit2(["train", "--out", str(tmp_path / "bad"), "--chattering-weight", "0", "--reward", "env", *TINY], capsys)
    assert "--chattering-weight weighs a term of the cost-shaped reward" in err
    err = _exit2(["train", "--out", str(tmp_path / "bad"), "--env", "hmas", "--body-frame", *TINY], capsys)
    assert "--body-frame applies to --env wmr" in err
    assert not (tmp_path / "bad").exists()
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--no-progress", "--pure-rl", "--body-frame", "--reward-scale", "0.01",
                 "--chattering-weight", "0", *TINY]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["reward_scale"] == 0.01 and cfg["body_frame"] is True and cfg["mode"] == "pure"
    assert cfg["chattering_weight"] == 0.0
    assert json.loads((out / "last" / "ftform_agent.json").read_text())["body_frame"] is True
