"""``--address``: a sweep joins a running Ray cluster (a head started with ``ray start``
on this machine, 1 CPU) and gives the serial run's numbers; a bad address is a user
error.  Skipped where the ray extra is not installed."""
import json
import os
import pathlib
import socket
import subprocess
import sys
import time

import pytest

ray = pytest.importorskip("ray")

pytestmark = pytest.mark.ray

ROOT = pathlib.Path(__file__).resolve().parents[2]
STUDY = dict(seeds=[0, 1], duration=1.0, grid={"delay_steps": [0, 2]}, preset_cell=False, progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """A Ray head on 127.0.0.1 with 1 CPU, in its own temp dir; stopped afterwards."""
    ray_cli = pathlib.Path(sys.executable).with_name("ray")
    if not ray_cli.exists():
        pytest.skip("the ray command is not installed next to this Python")
    port = _free_port()
    tmp = tmp_path_factory.mktemp("ray-head")
    proc = subprocess.Popen([str(ray_cli), "start", "--head", "--block", f"--port={port}", "--node-ip-address=127.0.0.1",
                             "--num-cpus=1", "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={tmp}"],
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while True:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            pytest.fail("the Ray head did not start")
        time.sleep(0.5)
    yield f"127.0.0.1:{port}"
    proc.terminate()
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()


def _in_a_fresh_process(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=600)


def test_a_sweep_on_a_running_cluster_is_the_serial_run(head):
    from baselines.robustness import robustness_study

    code = ("import json; from baselines.robustness import robustness_study; "
            f"print(json.dumps(robustness_study(use_ray=True, address={head!r}, **{STUDY!r}), sort_keys=True))")
    done = _in_a_fresh_process(code)
    assert done.returncode == 0, done.stderr[-3000:]
    on_cluster = json.loads(done.stdout.strip().splitlines()[-1])
    serial = json.loads(json.dumps(robustness_study(**STUDY), sort_keys=True))
    assert len(serial["rows"]) == 6 and serial["rows"][0]["iae_m_s"] != serial["rows"][3]["iae_m_s"]
    assert json.dumps(on_cluster, sort_keys=True) == json.dumps(serial, sort_keys=True)


def test_an_unreachable_address_exits_2_naming_it(tmp_path):
    port = _free_port()  # nothing listens there
    done = subprocess.run([sys.executable, "-m", "agents.cli", "robustness", "--out", str(tmp_path / "r"), "--ray",
                           "--address", f"127.0.0.1:{port}", "--seeds", "1", "--duration", "0.5"],
                          env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 2, done.stderr[-3000:]
    assert f"127.0.0.1:{port}" in done.stderr and "Traceback" not in done.stderr
