"""The sweep task layer (baselines.tasks) and the --ray flags, without Ray: serial order,
failures named by task, user errors as themselves, and --ray refused cleanly where Ray
is not installed.  The Ray runs themselves are in test_ray.py (the ray extra)."""
import json
import subprocess
import sys

import pytest

from agents.cli import main
from baselines.io import UsageError
from baselines.tasks import TaskError, map_tasks, ray_installed


def _div(a, b):
    return a / b


def _usage(x):
    raise UsageError(f"bad value {x}")


def test_serial_map_keeps_the_order():
    assert map_tasks(_div, [(1, 2), (3, 4), (5, 8)], progress=False) == [0.5, 0.75, 0.625]


def test_a_failing_task_is_named():
    with pytest.raises(TaskError) as ei:
        map_tasks(_div, [(1, 1), (1, 0), (2, 1)], ["cell a (seed 0)", "cell b (seed 1)", "cell c (seed 2)"], progress=False)
    e = ei.value
    assert [f[0] for f in e.failures] == ["cell b (seed 1)"]
    assert "ZeroDivisionError" in str(e) and "cell b (seed 1)" in str(e)
    assert "Traceback" in e.details()


def test_a_usage_error_in_a_task_stays_one():
    with pytest.raises(UsageError, match="bad value 3"):
        map_tasks(_usage, [(3,)], progress=False)


def test_labels_must_match_the_tasks():
    with pytest.raises(ValueError, match="2 labels for 1 tasks"):
        map_tasks(_div, [(1, 2)], ["a", "b"], progress=False)


def test_address_without_ray_is_refused():
    with pytest.raises(UsageError, match="need --ray"):
        map_tasks(_div, [(1, 2)], address="auto", progress=False)


def test_cpus_per_task_is_checked():
    with pytest.raises(ValueError, match="cpus_per_task must be an integer >= 1"):
        map_tasks(_div, [(1, 2)], use_ray=True, cpus_per_task=0, progress=False)


def _run(argv, capsys):
    with pytest.raises(SystemExit) as ei:
        main(argv)
    return ei.value.code, capsys.readouterr().err


def test_ray_flag_without_ray_exits_2_without_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    assert not ray_installed()
    for cmd in (["robustness", "--seeds", "1", "--duration", "1"], ["compare", "--seeds", "1", "--no-plots"],
                ["benchmark", "fixed_time", "--suite", "v0-smoke", "--no-plots"]):
        code, err = _run([*cmd, "--out", str(tmp_path / cmd[0]), "--ray"], capsys)
        assert code == 2
        assert "--ray needs Ray" in err and "ftform[ray]" in err and "Traceback" not in err
        assert not (tmp_path / cmd[0]).exists()  # refused before any work


@pytest.mark.parametrize("argv, match", [
    (["--address", "auto"], "--address needs --ray"),
    (["--ray-cpus", "2"], "--ray-cpus needs --ray"),
    (["--ray", "--address", "not an address"], "expected auto, HOST:PORT or ray://HOST:PORT"),
    (["--ray", "--ray-cpus", "0"], "must be an integer >= 1"),
])
def test_ray_flag_values(tmp_path, capsys, argv, match):
    code, err = _run(["robustness", "--out", str(tmp_path / "r"), *argv], capsys)
    assert code == 2 and match in err and "Traceback" not in err


def test_ray_cpus_with_address_is_refused(tmp_path, capsys):
    if not ray_installed():
        pytest.skip("the check comes after the Ray import check")
    code, err = _run(["robustness", "--out", str(tmp_path / "r"), "--ray", "--address", "auto", "--ray-cpus", "2"], capsys)
    assert code == 2 and "a cluster (--address) has its own" in err


def test_failed_cell_exits_1_naming_cell_and_seeds(tmp_path, monkeypatch, capsys):
    import baselines.robustness as rob

    real = rob.cell_row

    def flaky(factor, level, name, cls, seeds, duration):
        if factor == "loss_rate" and name == "linear":
            raise FloatingPointError("boom")
        return real(factor, level, name, cls, seeds, duration)

    monkeypatch.setattr(rob, "cell_row", flaky)
    monkeypatch.setattr(rob, "GRID", {"delay_steps": [0], "loss_rate": [0.1]})
    monkeypatch.setattr(rob, "POLICIES", {k: rob.POLICIES[k] for k in ("fixed-time", "linear")})
    out = tmp_path / "r"
    assert main(["robustness", "--out", str(out), "--seeds", "2", "--duration", "0.5"]) == 1
    err = capsys.readouterr().err
    assert "task loss_rate=0.1 / linear (seeds 0…1)" in err and "FloatingPointError: boom" in err
    assert not (out / "robustness.json").exists()  # a failed run leaves no results


def test_import_ftform_env_and_the_sweep_layer_load_no_ray():
    code = ("import sys, ftform_env, baselines.tasks, baselines.robustness, agents.compare\n"
            "print(json.dumps(sorted(m for m in ('ray', 'torch') if m in sys.modules)))")
    r = subprocess.run([sys.executable, "-c", "import json\n" + code], capture_output=True, text=True, check=True)
    assert json.loads(r.stdout) == []


@pytest.mark.parametrize("argv, match", [
    (["--num-env-runners", "2"], "--num-env-runners needs --engine rllib"),
    (["--address", "auto"], "--address needs --engine rllib"),
    (["--engine", "rllib", "--algo", "sac"], "--algo sac is not available with --engine rllib"),
    (["--engine", "rllib", "--pure-rl"], "--pure-rl is not available with --engine rllib"),
    (["--engine", "rllib", "--teams", "4"], "--teams is not available with --engine rllib"),
    (["--engine", "rllib", "--divergence-penalty", "hold"], "--divergence-penalty hold is not available"),
    (["--engine", "rllib", "--baseline-params", "tuned"], "--baseline-params is not available"),
    (["--engine", "rllib", "--no-prev-input"], "--no-prev-input is not available"),
    (["--engine", "rllib", "--body-frame"], "--body-frame is not available"),
    (["--engine", "rllib", "--reward-scale", "0.1"], "--reward-scale is not available"),
    (["--engine", "rllib", "--chattering-weight", "0"], "--chattering-weight is not available"),
    (["--engine", "rllib", "--num-env-runners", "-1"], "must be an integer >= 0"),
    (["--engine", "rllib", "--address", "nowhere"], "expected auto, HOST:PORT or ray://HOST:PORT"),
    (["--engine", "rllib", "--tracking-weight", "0"], "--tracking-weight: must be > 0"),
])
def test_train_engine_flags(tmp_path, capsys, argv, match):
    code, err = _run(["train", "--out", str(tmp_path / "t"), "--timesteps", "10", *argv], capsys)
    assert code == 2 and match in err and "Traceback" not in err
    assert not (tmp_path / "t").exists()


def test_train_rllib_without_ray_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    code, err = _run(["train", "--engine", "rllib", "--out", str(tmp_path / "t"), "--timesteps", "10"], capsys)
    assert code == 2 and "needs Ray" in err and "Traceback" not in err
    assert not (tmp_path / "t").exists()


@pytest.mark.parametrize("bad", ["localhost", "host:", ":6379", "host:port", "host:0", "host:70000", "ray://host"])
def test_a_malformed_cluster_address_is_a_usage_error_naming_it(bad):
    from baselines.tasks import check_address

    with pytest.raises(UsageError, match="expected auto, HOST:PORT") as e:
        check_address(bad)
    assert repr(bad) in str(e.value)


def test_an_address_where_nothing_listens_is_refused_before_ray_is_asked():
    import socket

    from baselines.tasks import check_address

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connections are refused
        for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
            with pytest.raises(UsageError, match="cannot join the Ray cluster") as e:
                check_address(address, timeout=2.0)
            assert address in str(e.value)


def test_a_listening_address_and_auto_pass():
    import socket

    from baselines.tasks import check_address

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert check_address(f"127.0.0.1:{port}") is None
        assert check_address(f"ray://127.0.0.1:{port}") is None
    assert check_address("auto") is None
