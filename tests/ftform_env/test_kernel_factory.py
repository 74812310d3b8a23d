"""The integrator generated from a model's per-agent right-hand side
(ftform_env.kernel_factory): equal to the NumPy RK4, on both backends, for the point
robots and for the HMAS chain against its hand-written kernel."""
import warnings

import numpy as np
import pytest

from ftform_env import kernels, simulation
from ftform_env.config import HMASConfig
from ftform_env.hmas import HMAS, GeneratedHMASModel
from ftform_env.kernel_factory import compiled_rk4
from ftform_env.model_registry import get_model
from ftform_env.simulation import TeamBatch, spawn_streams
from tests.ftform_env.point_model import FastPointConfig, PointConfig, point_rhs

P0 = np.zeros(0)  # no model parameters

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba is not installed")


def _rollout(model, config, backend, B=4, steps=60, seed=3):
    with kernels.use(backend):
        core = TeamBatch(model, config, batch=B)
    core.reset(None, [spawn_streams(seed + b) for b in range(B)])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        a = rng.uniform(-1, 1, size=(B, core.n, core.action_dim))
        obs, rew, term, trunc, info = core.step(a)
        out.append(np.concatenate([obs.reshape(B, -1).astype(np.float64), rew, info["applied_input"].reshape(B, -1)], axis=1))
    return core, np.array(out)


@pytest.mark.parametrize("scenario", ["ideal", "qbot_realistic"])
def test_point_integrator_matches_numpy_on_both_backends(scenario, monkeypatch):
    monkeypatch.setattr(simulation, "_noticed", set())
    kw = dict(scenario=scenario, n_followers=4, topology="ring", max_cycles=100)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fast, compiled = _rollout(get_model("fast_point"), FastPointConfig(**kw), "numba")
    assert fast.backend == "numba" and not [w for w in caught if "no compiled kernels" in str(w.message)]
    _, numpy_same_fn = _rollout(get_model("fast_point"), FastPointConfig(**kw), "numpy")
    _, reference = _rollout(get_model("point"), PointConfig(**kw), "numpy")
    np.testing.assert_allclose(compiled, reference, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(numpy_same_fn, reference, rtol=1e-12, atol=1e-12)
    assert np.abs(np.diff(reference, axis=0)).max() > 1e-3  # the rollout moves


@pytest.mark.parametrize("order, scenario", [(2, "ideal"), (3, "qbot_realistic")])
def test_hmas_generated_integrator_matches_the_hand_written_kernel(order, scenario):
    cfg = HMASConfig.from_options(order=order, scenario=scenario, max_cycles=100)
    _, generated = _rollout(GeneratedHMASModel(), cfg, "numba")
    _, hand = _rollout(HMAS, cfg, "numba")
    _, reference = _rollout(HMAS, cfg, "numpy")
    np.testing.assert_allclose(generated, reference, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hand, reference, rtol=1e-12, atol=1e-12)


def test_one_kernel_per_function_and_substeps_honoured():
    assert compiled_rk4(point_rhs) is compiled_rk4(point_rhs)
    x = np.zeros((2, 3, 2))
    u = np.ones((2, 3, 2))
    for substeps in (1, 3):
        dst = np.zeros((2 * substeps + 1, 2, 3, 2))
        out = np.empty_like(x)
        compiled_rk4(point_rhs)(x, u, dst, P0, 0.1, substeps, out)
        np.testing.assert_allclose(out, 0.1 * substeps, rtol=1e-14)
    # a time-varying disturbance enters at the stage times: d(t) = t, t in [0, 0.2]
    h, substeps = 0.1, 2
    times = np.array([0.0, 0.05, 0.1, 0.15, 0.2])
    dst = np.broadcast_to(times[:, None, None, None], (5, 2, 3, 2)).copy()
    out = np.empty_like(x)
    compiled_rk4(point_rhs)(x, np.zeros_like(u), dst, P0, h, substeps, out)
    np.testing.assert_allclose(out, 0.5 * 0.2**2, rtol=1e-12)  # ∫ t dt, exact for RK4


_LOAD = """
import json, sys, time
import numpy as np
t0 = time.perf_counter()
from ftform_env.kernel_factory import compiled_rk4
from tests.ftform_env.bicycle_model import bicycle_rhs
k = compiled_rk4(bicycle_rhs)
x = np.ones((2, 3, 4)); out = np.empty_like(x)
k(x, np.ones((2, 3, 2)), np.zeros((3, 2, 3, 2)), np.array([0.3]), 0.1, 1, out)
print(json.dumps(dict(seconds=time.perf_counter() - t0, hits=sum(k.stats.cache_hits.values()),
                      misses=sum(k.stats.cache_misses.values()), out=out.tolist())))
"""


def test_a_second_process_loads_the_generated_integrator_from_disk(tmp_path):
    import json
    import os
    import pathlib
    import subprocess
    import sys

    env = dict(os.environ, FTFORM_KERNEL_CACHE=str(tmp_path), PYTHONPATH=str(pathlib.Path(__file__).parents[2]))
    runs = [json.loads(subprocess.run([sys.executable, "-c", _LOAD], env=env, capture_output=True, text=True,
                                      check=True).stdout.splitlines()[-1]) for _ in range(2)]
    first, second = runs
    assert (first["misses"], first["hits"]) == (1, 0)  # compiled, then written to the cache
    assert (second["misses"], second["hits"]) == (1 - 1, 1)  # loaded, not compiled
    assert first["out"] == second["out"] and list(tmp_path.glob("ftform_rk4_*.py"))
    print(f"generated integrator: first process {first['seconds']:.2f} s, second {second['seconds']:.2f} s")


def test_a_closure_is_compiled_in_memory(tmp_path, monkeypatch):
    from ftform_env import kernel_factory

    monkeypatch.setenv("FTFORM_KERNEL_CACHE", str(tmp_path))
    gain = np.float64(2.0)  # not a module or a Python number: no module of its own

    def rhs(x, u, d, out):
        out[0] = gain * u[0]

    assert kernel_factory._module_source(rhs) is None
    out = np.empty((1, 1, 1))
    compiled_rk4(rhs)(np.zeros((1, 1, 1)), np.ones((1, 1, 1)), np.zeros((3, 1, 1, 1)), P0, 0.5, 1, out)
    np.testing.assert_allclose(out, 1.0, rtol=1e-14)
    assert not list(tmp_path.glob("*.py"))


def test_the_disk_cache_turns_off(monkeypatch):
    from ftform_env import kernel_factory

    monkeypatch.setenv("FTFORM_KERNEL_CACHE", "off")
    assert kernel_factory.cache_dir() is None and kernel_factory._cached_module(point_rhs) is None
    monkeypatch.setenv("FTFORM_KERNEL_CACHE", "/some/dir")
    assert kernel_factory.cache_dir() == "/some/dir"
