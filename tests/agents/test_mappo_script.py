"""scripts/mappo_residual.sh, scaled down: it trains MAPPO with the settings it names,
compares the checkpoints with the tuned baselines (and the SB3 agents it finds), aggregates
and draws the curves.  Needs the marl and tune extras (.ci/run's marl venv has both)."""
import json
import shutil
import subprocess
import sys

import pytest

from .script_env import ROOT, script_env

SCRIPT = ROOT / "scripts" / "mappo_residual.sh"


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_mappo_script_smoke(tmp_path):
    pytest.importorskip("benchmarl", exc_type=ImportError)
    pytest.importorskip("rliable", exc_type=ImportError)
    pytest.importorskip("matplotlib")
    env = script_env(tmp_path, PY=sys.executable, SEEDS="0", SCENARIOS="ideal", COMPARE_SEEDS="2",
                     SB3=str(tmp_path / "no_sb3_runs"),
                     MAPPO_ARGS="--teams 2 --frames-per-batch 200 --epochs 1 --minibatch 100 --eval-seeds 1")
    out = tmp_path / "mappo"
    r = subprocess.run(["bash", str(SCRIPT), str(out), "0.0004"], env=env, cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    cfg = json.loads((out / "mappo_residual_tuned_ideal_seed0" / "config.json").read_text())
    assert cfg["engine"] == "benchmarl" and cfg["trained_frames"] == 400 and cfg["eval_every_frames"] == 40
    assert cfg["baseline"]["params_name"] == "tuned" and cfg["divergence_penalty"] == "hold"
    doc = json.loads((out / "compare_ideal" / "compare.json").read_text())
    labels = [k for k, p in doc["policies"].items() if p.get("checkpoint")]
    assert labels == ["mappo residual (benchmarl)"] and len(doc["seeds"]) == 2
    for f in ("aggregate_ideal/aggregate.json", "curves_ideal/curves.png", "compare_ideal_last/compare.json"):
        assert (out / f).exists(), f
