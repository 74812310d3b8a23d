"""benchmarks/bench_step_kernels.py runs its cases and writes their timings."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("numba")
BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_step_kernels.py"


def _module():
    spec = importlib.util.spec_from_file_location("_bench_step_kernels", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_selected_cases_run_and_are_written(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert _module().main(["--repeats", "2", "--only", "core step B=1,", "--json", str(out)]) == 0
    times = json.loads(out.read_text())
    assert sorted(times) == ["hmas core step B=1, 1 thread", "wmr core step B=1, 1 thread"]
    assert all(len(v) == 2 and all(t > 0 for t in v) for v in times.values())
    assert "wmr core step B=1, 1 thread" in capsys.readouterr().out


def test_a_bad_repeat_count_exits_2():
    with pytest.raises(SystemExit) as e:
        _module().main(["--repeats", "0"])
    assert e.value.code == 2
