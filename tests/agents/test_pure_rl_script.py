"""scripts/pure_rl.sh, scaled down: it trains with the flags it names, compares against the
zero input (the pure agents' initial policy), aggregates and draws the curves."""
import json
import os
import shutil
import subprocess

import pytest

from .script_env import ROOT, script_env

SCRIPT = ROOT / "scripts" / "pure_rl.sh"


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_pure_rl_script_smoke(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("matplotlib")
    env = script_env(tmp_path, SEEDS="0", SCENARIOS="ideal", EVAL_SEEDS="1", COMPARE_SEEDS="2")
    out = tmp_path / "pure"
    r = subprocess.run(["bash", str(SCRIPT), str(out), "0.000001"], env=env, cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    cfg = json.loads((out / "ppo_pure_body_ideal_seed0" / "config.json").read_text())
    assert cfg["mode"] == "pure" and cfg["body_frame"] is True and cfg["reward_scale"] == 0.01
    assert cfg["alpha"] == [0.1, 0.1] and cfg["divergence_penalty"] == "hold"
    doc = json.loads((out / "compare_ideal" / "compare.json").read_text())
    (label,) = [k for k, p in doc["policies"].items() if p.get("checkpoint")]
    assert doc["policies"][label]["paired"]["vs_zero_input"]["n"] == 2
    for f in ("aggregate_ideal/aggregate.json", "curves_ideal/curves.png", "compare_ideal_last/compare.json"):
        assert (out / f).exists(), f


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_a_failed_training_stops_the_script(tmp_path):
    ftform = tmp_path / "ftform"
    ftform.write_text(f"#!/bin/sh\necho \"$@\" >> {tmp_path / 'calls'}\nexit 3\n")
    ftform.chmod(0o755)
    env = dict(os.environ, FTFORM=str(ftform), SEEDS="0 1", SCENARIOS="ideal", JOBS="3")
    r = subprocess.run(["bash", str(SCRIPT), str(tmp_path / "pure"), "0.000001"], env=env, cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode != 0
    calls = (tmp_path / "calls").read_text().splitlines()
    assert len(calls) == 2 and all(c.startswith("train ") for c in calls)  # no compare after the failures
