"""PettingZoo's own test suite, unmodified, on both envs and both scenarios.

``parallel_api_test`` probes ``reset(seed=0, options={"options": 1})``: reset options
are advisory, so the unknown name warns once and is ignored.  ``render_test`` renders
``render_mode="human"`` too: without a display that warns once and returns None.
"""
import functools
import types
import warnings

import pytest
from pettingzoo.test import max_cycles_test, parallel_api_test, parallel_seed_test, render_test

from ftform_env import hmas_formation_v0, wmr_formation_v0

MODULES = {"wmr": wmr_formation_v0, "hmas": hmas_formation_v0}
SCENARIOS = ["ideal", "qbot_realistic"]
CASES = [(m, s) for m in MODULES for s in SCENARIOS]


def _module(name, scenario):
    """The env module with ``scenario`` preset (the module itself for the default)."""
    mod = MODULES[name]
    if scenario == "ideal":
        return mod
    return types.SimpleNamespace(
        parallel_env=functools.partial(mod.parallel_env, scenario=scenario),
        env=functools.partial(mod.env, scenario=scenario),
    )


@pytest.mark.parametrize("name, scenario", CASES)
def test_parallel_api_test(name, scenario):
    mod = _module(name, scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the probe's unknown reset option
        parallel_api_test(mod.parallel_env(max_cycles=60), num_cycles=100)
        parallel_api_test(mod.parallel_env(max_cycles=60, message_dim=2, topology="random", n_followers=6), num_cycles=100)
        parallel_api_test(mod.parallel_env(max_cycles=150), num_cycles=100)  # ends by num_cycles, not truncation


@pytest.mark.parametrize("name, scenario", CASES)
def test_parallel_seed_test(name, scenario):
    mod = _module(name, scenario)
    parallel_seed_test(lambda: mod.parallel_env(max_cycles=80), num_cycles=100)


@pytest.mark.parametrize("name, scenario", CASES)
def test_max_cycles_test(name, scenario):
    max_cycles_test(_module(name, scenario))


@pytest.mark.parametrize("name, scenario", CASES)
def test_render_test(name, scenario, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)  # headless, as in CI
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    mod = _module(name, scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # 'human' without a display
        render_test(lambda render_mode=None: mod.env(render_mode=render_mode, max_cycles=30))


def test_the_api_probe_is_the_unknown_option_case():
    """Guards the premise above: the probe still passes an unknown reset option."""
    env = wmr_formation_v0.parallel_env(max_cycles=5)
    with pytest.warns(UserWarning, match="ignores unknown reset option"):
        parallel_api_test(env, num_cycles=10)
