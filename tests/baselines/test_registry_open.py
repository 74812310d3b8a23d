"""The open controller registry: a controller in one file plus one register line is a row
of ``ftform compare`` and a POLICY of ``ftform benchmark``; names, errors and supports."""
import json

import numpy as np
import pytest

import baselines
from baselines import registry
from ftform_env import hmas_formation_v0, wmr_formation_v0
from ftform_env.benchmarks import NotApplicable
from tests.example_controller import ProportionalPolicy


@pytest.fixture
def restore_registry():
    """Leaves the registry as it was (the controllers a test adds are its own)."""
    before = dict(registry._REGISTRY)
    yield
    registry._REGISTRY.clear()
    registry._REGISTRY.update(before)


@pytest.fixture
def proportional(restore_registry):
    return baselines.register("proportional", ProportionalPolicy, supports=("wmr",))  # the one line


def test_a_registered_controller_is_a_compare_row(proportional, tmp_path):
    from agents.cli import main
    from agents.compare import FT, LIN, TRK

    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out), "--seeds", "2", "--no-plots", "--no-progress", "--no-tuned",
                 "--env-kwargs", '{"max_cycles": 30}']) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert list(doc["policies"]) == [FT, LIN, TRK, "proportional"]
    row = doc["policies"]["proportional"]
    costs = [e["cost"] for e in row["episodes"]]
    assert len(costs) == 2 and all(np.isfinite(costs))
    assert costs != [e["cost"] for e in doc["policies"][FT]["episodes"]]  # its own law ran
    assert "| proportional |" in (out / "compare.md").read_text()


def test_a_registered_controller_is_a_benchmark_policy(proportional, tmp_path, capsys):
    from agents.cli import main

    out = tmp_path / "bench"
    assert main(["benchmark", "proportional", "--suite", "v0-smoke", "--tasks", "wmr3-paper-ideal", "hmas5-ring-m3",
                 "--out", str(out), "--no-plots", "--no-progress", "--reps", "50"]) == 0
    doc = json.loads((out / "benchmark.json").read_text())
    assert doc["policy"]["kind"] == "baseline" and doc["policy"]["description"].startswith("u = K")
    wmr, hmas = doc["tasks"]["wmr3-paper-ideal"], doc["tasks"]["hmas5-ring-m3"]
    assert wmr["status"] == "scored" and np.isfinite(wmr["score"]) and len(wmr["episodes"]) == 2
    assert hmas["status"] == "not_applicable" and "'proportional'" in hmas["reason"] and "wmr" in hmas["reason"]
    assert "proportional" in capsys.readouterr().out


class _Minimal:
    """Only the convention's two methods: no __call__, no attributes."""

    def __init__(self, env):
        self.p = ProportionalPolicy(env)

    def reset(self, seed=None, ids=None):
        pass

    def act(self, obs):
        return self.p.act(obs)


def test_a_bare_factory_pushed_into_the_table_runs_in_benchmark(restore_registry, tmp_path):
    from agents.benchmark import benchmark

    registry.BASELINES["bare"] = lambda env: _Minimal(env)  # no record, no description: registered as is
    assert registry.get("bare").supports is None and "bare" in baselines.names()
    d = benchmark("bare", tmp_path / "b", suite_version="v0-smoke", tasks=["wmr3-paper-ideal"], progress=False,
                  plots=False, reps=50)
    assert d["policy"] == {"spec": "bare", "kind": "baseline", "description": "bare"}
    r = d["tasks"]["wmr3-paper-ideal"]
    assert r["status"] == "scored" and np.isfinite(r["score"])


def test_duplicate_registration_is_an_error_unless_overwrite(proportional):
    with pytest.raises(ValueError, match="'proportional' is registered already.*overwrite=True"):
        baselines.register("proportional", ProportionalPolicy)
    with pytest.raises(ValueError, match="'fixed_time' is registered already"):
        baselines.register("fixed_time", ProportionalPolicy)
    again = baselines.register("proportional", ProportionalPolicy, supports=None, overwrite=True)
    assert registry.get("proportional") is again and again.supports is None
    with pytest.raises(ValueError, match="compare row 'fixed-time' is 'fixed_time'"):
        baselines.register("mine", ProportionalPolicy, compare="fixed-time")
    for bad, err in (("", ValueError), ("two words", ValueError), ("reference", ValueError)):
        with pytest.raises(err):
            baselines.register(bad, ProportionalPolicy)
    with pytest.raises(TypeError, match="factory must be a callable"):
        baselines.register("nope", 3)
    with pytest.raises(TypeError, match="supports must be"):
        baselines.register("nope", ProportionalPolicy, supports=3)


def test_unknown_name_lists_the_known_ones(proportional):
    env = wmr_formation_v0.parallel_env()
    with pytest.raises(registry.UnknownBaselineError, match="'proportionl'.*fixed_time.*proportional"):
        baselines.make("proportionl", env)
    from agents.benchmark_policy import PolicyLoadError, resolve_policy

    with pytest.raises(PolicyLoadError, match="proportional"):
        resolve_policy("proportionl")


def test_names_filter_by_supports(proportional, restore_registry):
    wenv, henv = wmr_formation_v0.parallel_env(), hmas_formation_v0.parallel_env()
    assert "proportional" in baselines.names() and "proportional" in baselines.names(wenv)
    assert "proportional" not in baselines.names(henv)
    assert isinstance(baselines.make("proportional", wenv), ProportionalPolicy)
    with pytest.raises(NotApplicable, match="'proportional' supports the wmr robot model, not 'hmas'"):
        baselines.make("proportional", henv)
    # the shipped laws: the tuned and tracking entries are the WMR's
    assert {"zero", "fixed_time", "linear"} <= set(baselines.names(henv))
    assert not any(n.startswith("tracking") or ":" in n for n in baselines.names(henv))
    assert set(baselines.names(wenv)) == set(registry.SHIPPED) | {"proportional"}

    # a callable: on the ControlSpec, False or NotApplicable with its own reason
    def big_teams(spec):
        if spec.family != "wmr":
            raise NotApplicable("big-team law: the WMR only")
        return spec.n >= 6

    baselines.register("big", ProportionalPolicy, supports=big_teams)
    assert "big" not in baselines.names(wenv) and "big" in baselines.names(wmr_formation_v0.parallel_env(topology="ring", n_followers=6))
    with pytest.raises(NotApplicable, match="'big' does not support this env"):
        baselines.make("big", wenv)
    with pytest.raises(NotApplicable, match="big-team law: the WMR only"):
        baselines.make("big", henv)


def test_the_lists_above_come_from_the_registry():
    from agents import compare, tune
    from agents.benchmark import CEILING_LAWS
    from ftform_env.benchmarks import V1_REFERENCE_CANDIDATES

    assert tune.LAWS == registry.tuned_laws() == ("fixed-time", "linear", "tracking")
    assert compare.FT_TUNED == registry.get("fixed_time:tuned").compare == "fixed-time (tuned)"
    assert registry.LAWS == registry.laws() == ("zero", "fixed-time", "linear", "tracking")
    # the fixed selections of ftform-bench v1 name shipped controllers only
    assert set(CEILING_LAWS) <= set(registry.SHIPPED) and set(V1_REFERENCE_CANDIDATES) <= set(registry.SHIPPED)


@pytest.mark.filterwarnings("ignore:the .point. robot model has no compiled kernels")
def test_register_law_opens_the_law_table(restore_registry):
    from tests.ftform_env.point_model import point_formation_v0

    env = point_formation_v0.parallel_env()
    assert "fixed_time" not in baselines.names(env)
    saved = dict(registry._LAW_TABLE)
    try:
        baselines.register_law("point", "fixed-time", lambda env, **kw: ProportionalPolicy(env))
        with pytest.raises(ValueError, match="registered already"):
            baselines.register_law("point", "fixed-time", ProportionalPolicy)
        assert "fixed_time" in baselines.names(env) and "fixed_time:tuned" not in baselines.names(env)
    finally:
        registry._LAW_TABLE.clear()
        registry._LAW_TABLE.update(saved)



def test_a_shell_command_finds_the_controllers_named_in_the_environment(tmp_path, monkeypatch, capsys,
                                                                        restore_registry):
    """FTFORM_CONTROLLERS names the file with the registration line: ``ftform benchmark`` in
    another process scores it; a file that does not import is exit 2 naming it."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    plugin = tmp_path / "my_controllers.py"
    plugin.write_text("import baselines\nfrom tests.example_controller import ProportionalPolicy\n\n"
                      "baselines.register('proportional', ProportionalPolicy, supports=('wmr',))\n")
    env = dict(os.environ, FTFORM_CONTROLLERS=str(plugin), PYTHONPATH=str(root))
    r = subprocess.run([sys.executable, "-m", "agents.cli", "benchmark", "proportional", "--suite", "v0-smoke",
                        "--tasks", "wmr3-paper-ideal", "--out", str(tmp_path / "b"), "--no-plots", "--no-progress",
                        "--reps", "20"], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "b" / "benchmark.json").read_text())
    assert doc["tasks"]["wmr3-paper-ideal"]["status"] == "scored"

    from agents.cli import main

    monkeypatch.setenv("FTFORM_CONTROLLERS", str(tmp_path / "missing.py"))
    monkeypatch.setattr(registry, "_plugins_loaded", False)
    with pytest.raises(SystemExit) as e:
        main(["benchmark", "proportional", "--suite", "v0-smoke", "--out", str(tmp_path / "c"), "--no-plots"])
    assert e.value.code == 2 and "FTFORM_CONTROLLERS: no file" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_the_law_table_matches_what_each_model_declares():
    """``Capabilities.laws`` and ``tuned_presets`` of every built-in model name the laws of
    the law table and the models of the named parameter sets."""
    from ftform_env.model_registry import get_model

    for fam in ("wmr", "hmas"):
        caps = get_model(fam).capabilities
        assert set(caps.laws) == {law for f, law in registry._LAW_TABLE if f == fam}
        assert caps.tuned_presets == (fam in registry.named_params_families())
