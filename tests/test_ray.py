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
    from baselines.robustness import cell_row, FixedTimeWMRPolicy
    from baselines.tasks import TaskError, map_tasks

    tasks = [("delay_steps", 0, "fixed-time", FixedTimeWMRPolicy, [0], 0.5),
             ("no_such_factor", 1, "fixed-time", FixedTimeWMRPolicy, [3], 0.5)]
    with pytest.raises(TaskError) as ei:
        map_tasks(cell_row, tasks, ["delay_steps=0 / fixed-time (seed 0)", "no_such_factor=1 / fixed-time (seed 3)"],
                  use_ray=True, progress=False)
    assert [f[0] for f in ei.value.failures] == ["no_such_factor=1 / fixed-time (seed 3)"]
    assert "unknown factor 'no_such_factor'" in str(ei.value)


def test_compare_cli_on_ray_is_the_serial_run(local_ray, tmp_path, capsys):
    from agents.cli import main

    docs = []
    for name, extra in (("serial", []), ("ray", ["--ray"])):
        out = tmp_path / name
        assert main(["compare", "--out", str(out), "--seeds", "2", "--no-plots", "--no-progress",
                     "--env-kwargs", '{"max_cycles": 150}', *extra]) == 0
        doc = json.loads((out / "compare.json").read_text())
        for k in ("wall_time_s", "versions"):
            doc.pop(k)
        for row in doc["policies"].values():
            row.pop("wall_s")
        docs.append(doc)
    assert len(docs[0]["policies"]) >= 2
    assert _same(docs[1], docs[0])
