"""ftform tune --task: a scripted law tuned on a task of ftform-bench v1, and the summary
of the per-task studies (scripts/tune_v1_summary.py)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from agents.cli import main  # noqa: E402
from agents.tune import study_name, task_env_kwargs, tune_tasks  # noqa: E402
from ftform_env.benchmarks import draft_tasks  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_the_tasks_are_the_wmr_tasks_of_v1():
    v1 = {rec[0]: rec[1] for rec in draft_tasks("v1")}
    assert set(tune_tasks()) == {t for t, fam in v1.items() if fam == "wmr"}
    assert task_env_kwargs("wmr3-obstacles")["obstacles"]["count"] == 2


def test_tune_on_a_task_runs_its_env_writes_its_preset_and_starts_from_the_scenario_presets(tmp_path):
    out, pdir = tmp_path / "wmr3-saturated_tracking", tmp_path / "presets"
    assert main(["tune", "--task", "wmr3-saturated", "--law", "tracking", "--trials", "4", "--seeds", "1",
                 "--eval-seeds", "0", "--steps", "60", "--no-limits", "--out", str(out), "--preset-dir", str(pdir),
                 "--no-progress"]) == 0
    doc = json.loads((out / "tune.json").read_text())
    assert doc["scenario"] == "wmr3-saturated" and doc["env_kwargs"]["actuators"]["saturation"] == [1.0, 0.5]
    assert doc["env_kwargs"]["max_cycles"] == 60
    assert "tracking" in json.loads((pdir / "wmr3-saturated.json").read_text())["laws"]
    study = optuna.load_study(study_name=study_name("tracking", "wmr3-saturated"),
                              storage="sqlite:///" + str(out / "study.db"))
    starts = [t.user_attrs.get("warm_start") for t in study.get_trials()]
    assert starts == ["default", "smoothed default", "preset ideal", "preset qbot_realistic"]
    # the summary of the studies
    r = subprocess.run([sys.executable, "scripts/tune_v1_summary.py", str(tmp_path)], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "`wmr3-saturated` | tracking | 4 (" in (tmp_path / "summary.md").read_text()
    again = subprocess.run([sys.executable, "scripts/tune_v1_summary.py", str(tmp_path)], capture_output=True,
                           text=True, cwd=ROOT)
    assert again.returncode == 2 and "--overwrite" in again.stderr and "Traceback" not in again.stderr


def test_steps_the_task_refuses_exit_2(tmp_path, capsys):
    # the obstacles of wmr3-obstacles are drawn 6-10 s along: a 0.6 s episode cannot hold them
    with pytest.raises(SystemExit) as e:
        main(["tune", "--task", "wmr3-obstacles", "--trials", "1", "--steps", "60", "--out", str(tmp_path / "o"),
              "--no-progress"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--steps" in err and "obstacles.along" in err and "Traceback" not in err


def test_an_unknown_task_exits_2_naming_the_flag(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["tune", "--task", "hmas5-ring-m3-pinned", "--out", str(tmp_path / "o"), "--no-progress"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--task" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
