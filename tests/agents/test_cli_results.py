"""Result files of the ``ftform`` commands: an ``--out`` holding results is refused
without ``--overwrite``, stale artefacts go on overwrite, a failed run leaves the
previous results as they were, JSON is strict, and progress is shown."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.cli import main
from baselines.io import OutputExistsError, RunDir, UsageError, dumps_strict, strict, write_json
from tests.cli_exit import exit2 as _exit2


def _strict_load(text: str):
    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)




PAPER = ["paper", "--duration", "0.3", "--no-progress"]


def test_paper_refuses_used_out_and_overwrite_clears_stale_files(tmp_path, capsys):
    out = tmp_path / "p"
    assert main([*PAPER, "--out", str(out)]) == 0
    assert (out / "formation.gif").exists()
    before = (out / "metrics.json").read_bytes()
    (out / "notes.txt").write_text("mine")
    err = _exit2([*PAPER, "--seed", "1", "--out", str(out)], capsys)
    assert "--out" in err and "already holds results of `ftform paper`" in err and "--overwrite" in err
    assert (out / "metrics.json").read_bytes() == before
    # overwrite without a GIF: the earlier run's GIF must not survive next to the new results
    assert main([*PAPER, "--seed", "1", "--no-gif", "--overwrite", "--out", str(out)]) == 0
    assert not (out / "formation.gif").exists()
    assert _strict_load((out / "metrics.json").read_text())["seed"] == 1
    assert (out / "notes.txt").read_text() == "mine"  # not a result of the command: kept
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging or temporary files


def test_a_users_own_file_of_the_same_name_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "p"
    out.mkdir()
    (out / "metrics.json").write_text('{"mine": true}')
    _exit2([*PAPER, "--out", str(out)], capsys)
    assert (out / "metrics.json").read_text() == '{"mine": true}'


def test_failed_run_keeps_the_previous_results(tmp_path, capsys, monkeypatch):
    out = tmp_path / "p"
    assert main([*PAPER, "--no-gif", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    import baselines.figures

    def boom(*a, **k):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(baselines.figures, "plot_all", boom)
    with pytest.raises(RuntimeError, match="figure failed"):
        main([*PAPER, "--no-gif", "--overwrite", "--seed", "2", "--out", str(out)])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    fresh = tmp_path / "new" / "dir"
    with pytest.raises(RuntimeError):
        main([*PAPER, "--no-gif", "--out", str(fresh)])
    assert not (tmp_path / "new").exists()


def test_paper_json_is_strict_with_reasons(tmp_path):
    out = tmp_path / "p"
    assert main([*PAPER, "--no-gif", "--out", str(out)]) == 0
    text = (out / "metrics.json").read_text()
    m = _strict_load(text)  # refuses bare NaN / Infinity
    assert not {v for v in m.values() if isinstance(v, str)} & {"inf", "-inf", "nan", "NaN", "Infinity"}
    # 0.3 s is too short to settle: null with the reason beside it
    assert m["settling_time_s"] is None and "did not stay below the tolerance" in m["settling_time_s_reason"]


def test_paper_shows_progress_and_the_kernel_line(tmp_path, capsys):
    assert main(["paper", "--duration", "0.2", "--no-gif", "--out", str(tmp_path / "p")]) == 0
    err = capsys.readouterr().err
    from ftform_env import kernels

    if kernels.resolve() == "numba":
        assert "compiles them on the first run" in err
        assert "kernels ready" in err or "compiled the kernels" in err
    else:
        assert "NumPy backend" in err
    assert "first step in" in err and "20 steps" in err and "20/20" in err


def test_study_commands_refuse_a_used_out(tmp_path, capsys):
    out = tmp_path / "cr"
    argv = ["control-rate", "--rates", "100", "--seeds", "1", "--duration", "0.2", "--out", str(out)]
    assert main(argv) == 0
    res = _strict_load((out / "control_rate.json").read_text())
    assert [r["rate_hz"] for r in res["rows"]] == [100]
    _exit2(argv, capsys)
    assert main([*argv, "--overwrite"]) == 0
    out = tmp_path / "demo"
    assert main(["demo", "--steps", "3", "--out", str(out)]) == 0
    _exit2(["demo", "--steps", "3", "--out", str(out)], capsys)


# --------------------------------------------------------------------------- the helpers
def test_strict_json_helper():
    doc = {"a": float("inf"), "b": [1.0, float("nan"), -float("inf")], "c": {"mean": float("inf"), "std": float("nan")},
           "d": np.float64(2.5), "e": np.array([1.0, np.inf]), "f": np.int64(3), "g": (1, 2)}
    s = strict(doc)
    assert s["a"] is None and s["a_reason"].startswith("+inf")
    assert s["b"] == [1.0, None, None] and "1" in s["b_reason"] and "2" in s["b_reason"]
    assert s["c"]["mean"] is None and "no finite sample" in s["c"]["mean_reason"]
    assert s["c"]["std"] is None and s["c"]["std_reason"].startswith("NaN")
    assert s["d"] == 2.5 and type(s["d"]) is float and s["e"] == [1.0, None] and s["f"] == 3 and s["g"] == [1, 2]
    _strict_load(dumps_strict(doc))
    with pytest.raises(ValueError):  # a float hidden from the converter is still refused
        json.dumps({"x": math.inf}, allow_nan=False)


def test_write_json_is_atomic_and_keeps_permissions(tmp_path):
    p = tmp_path / "r.json"
    write_json(p, {"x": 1})
    assert _strict_load(p.read_text()) == {"x": 1}
    assert (p.stat().st_mode & 0o777) != 0o600  # not the private mode of a temporary file
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.json"]


def test_rundir_policy(tmp_path):
    out = tmp_path / "o"
    with RunDir(out, ("r.json", "fig.png"), "x") as stage:
        (stage / "r.json").write_text("1")
        (stage / "fig.png").write_text("png")
    with pytest.raises(OutputExistsError, match="already holds results of `ftform x` \\(r.json, fig.png\\)"):
        RunDir(out, ("r.json", "fig.png"), "x").check()
    assert issubclass(OutputExistsError, UsageError)
    with RunDir(out, ("r.json", "fig.png"), "x", overwrite=True) as stage:
        (stage / "r.json").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["r.json"] and (out / "r.json").read_text() == "2"
