"""ftform-bench: the suite as frozen data, the score formula, the baseline registry."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from ftform_env.benchmarks import (Anchors, NotApplicable, Suite, Task, UnknownSuiteError, UnknownTaskError,
                                   normalized_score, suite)


def test_v0_tasks_cover_the_paper_realistic_large_switching_and_hmas():
    from agents.common import DEFAULT_ENV, EVAL_SEED_BASE, HELDOUT_SEED_BASE

    s = suite("v0")
    assert s.version == "v0" and len(s.tasks) == 5
    paper, qbot, big, sw, hm = s.tasks
    assert paper.env_options() == dict(DEFAULT_ENV, max_cycles=paper.horizon)
    assert qbot.env_options() == dict(DEFAULT_ENV, scenario="qbot_realistic", max_cycles=qbot.horizon)
    kb = big.env_options()
    assert 8 <= kb["n_followers"] <= 16 and kb["topology"] == "random"
    assert kb["links"]["delay"] >= 1 and kb["links"]["loss"] > 0
    from ftform_env.config import HMASConfig, WMRConfig

    cfg = WMRConfig.from_options(**kb)
    assert cfg.topology.A_sparse.nnz <= 3 * cfg.topology.n  # sparse: mean in-degree <= 3
    assert WMRConfig.from_options(**sw.env_options()).schedule.switching
    hcfg = HMASConfig.from_options(**hm.env_options())
    assert hm.family == "hmas" and hcfg.order == 3 and hm.env_id == "ftform/HMASFormation-v0"
    for t in s.tasks:
        assert t.horizon == t.env_kwargs["max_cycles"] and len(t.seeds) == 50
        # the evaluation seeds are none of the project's training, evaluation or held-out seeds
        assert min(t.seeds) > HELDOUT_SEED_BASE + 10_000 and min(t.seeds) > EVAL_SEED_BASE + 10_000
        assert t.zero_policy == "zero" and t.reference_note


def test_reference_policies_are_registered_and_build_on_their_tasks():
    from agents.common import core_env, make_core
    from baselines.registry import BASELINES

    for t in suite("v0").tasks:
        assert t.reference_policy in BASELINES
        env = core_env(make_core(t.env_options(), 1, t.family))
        BASELINES[t.reference_policy](env)  # no NotApplicable
        if t.reference_policy != "fixed_time:tuned":
            assert "no " in t.reference_note and "preset" in t.reference_note  # why not the tuned preset


def test_the_smoke_suite_is_v0_with_fewer_seeds_and_steps():
    v0, sm = suite("v0"), suite("v0-smoke")
    assert v0.ids == sm.ids
    for a, b in zip(v0.tasks, sm.tasks):
        assert set(b.seeds) < set(a.seeds) and b.horizon < a.horizon
        ka, kb = a.env_options(), b.env_options()
        ka.pop("max_cycles"), kb.pop("max_cycles")
        assert ka == kb and a.reference_policy == b.reference_policy


def test_tasks_and_suites_are_frozen():
    t = suite("v0").tasks[2]
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.horizon = 5
    with pytest.raises(TypeError):
        t.env_kwargs["n_followers"] = 3
    with pytest.raises(TypeError):
        t.env_kwargs["links"]["loss"] = 0.0
    opts = t.env_options()
    opts["links"]["loss"] = 0.5
    assert t.env_kwargs["links"]["loss"] == 0.05 and t.env_options()["links"]["loss"] == 0.05
    with pytest.raises(dataclasses.FrozenInstanceError):
        suite("v0").tasks = ()
    assert suite("v0") == suite("v0")
    json.dumps(t.describe(), allow_nan=False)


def test_unknown_versions_and_tasks_are_named_errors():
    with pytest.raises(UnknownSuiteError, match="'v9'.*known: v0"):
        suite("v9")
    assert issubclass(UnknownSuiteError, LookupError)
    with pytest.raises(UnknownTaskError, match="no task 'nope'.*wmr3-paper-ideal"):
        suite("v0").task("nope")
    assert [t.id for t in suite("v0").select(["hmas5-ring-m3", "wmr3-paper-ideal"])] == ["wmr3-paper-ideal",
                                                                                        "hmas5-ring-m3"]


def _task(**over):
    kw = dict(id="t", family="wmr", env_id="ftform/WMRFormation-v0", env_kwargs={"max_cycles": 10}, seeds=(1, 2),
              horizon=10, zero_policy="zero", reference_policy="fixed_time", reference_note="n",
              anchors=Anchors(2.0, 1.0))
    kw.update(over)
    return Task(**kw)


@pytest.mark.parametrize("over, match", [
    (dict(horizon=11), "max_cycles"),
    (dict(env_kwargs={"max_cycles": 10, "max_cycle": 3}), "refused by WMRConfig.*max_cycle"),
    (dict(env_id="ftform/HMASFormation-v0"), "env_id"),
    (dict(seeds=(1, 1)), "distinct"),
    (dict(seeds=()), "non-empty"),
    (dict(id="Bad id"), "Task.id"),
    (dict(reference_policy=""), "reference_policy"),
])
def test_task_validates_at_construction(over, match):
    _task()  # the base is valid
    with pytest.raises(ValueError, match=match):
        _task(**over)


def test_suite_refuses_duplicate_ids():
    with pytest.raises(ValueError, match="unique"):
        Suite("vx", (_task(), _task()))


def test_score_anchors_and_formula():
    rng = np.random.default_rng(0)
    z, r = 7.5, 1.25
    assert normalized_score(z, z, r) == 0.0 and normalized_score(r, z, r) == 100.0
    assert normalized_score((z + r) / 2, z, r) == pytest.approx(50.0)
    assert normalized_score(r / 2, z, r) > 100.0 and normalized_score(2 * z, z, r) < 0.0
    c = rng.uniform(0, 10, 50)
    np.testing.assert_allclose(normalized_score(c, z, r), [100 * (z - x) / (z - r) for x in c], rtol=1e-14)
    a = Anchors(z, r)
    assert a.score(r) == 100.0 and _task(anchors=a).score(z) == 0.0
    for bad in ((1.0, 1.0), (1.0, 2.0), (float("nan"), 1.0)):
        with pytest.raises(ValueError):
            Anchors(*bad)
        with pytest.raises(ValueError):
            normalized_score(1.0, *bad)
    with pytest.raises(ValueError, match="finite"):
        normalized_score([1.0, float("inf")], z, r)


def test_suite_module_imports_nothing_above_the_env_layer():
    code = ("import sys, ftform_env.benchmarks as b; b.suite('v0'); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'matplotlib', 'stable_baselines3', "
            "'baselines', 'agents'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_registry_names_errors_and_not_applicable():
    from agents.common import core_env, make_core
    from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy, LinearConsensusWMRPolicy
    from baselines.registry import BASELINES, UnknownBaselineError, ZeroPolicy, get_baseline, make_baseline

    big, hm = suite("v0-smoke").task("wmr12-random-lossy"), suite("v0-smoke").task("hmas5-ring-m3")
    wenv = core_env(make_core(big.env_options(), 2, "wmr"))
    henv = core_env(make_core(hm.env_options(), 2, "hmas"))
    assert {"zero", "fixed_time", "fixed_time:tuned", "linear", "linear:tuned"} <= set(BASELINES)
    with pytest.raises(UnknownBaselineError, match="fixed_time:tuned"):
        get_baseline("fixed_time:tunde")
    assert isinstance(make_baseline("fixed_time", henv), FixedTimeHMASPolicy)
    assert isinstance(make_baseline("linear:tuned", wenv), LinearConsensusWMRPolicy)
    p = make_baseline("fixed_time:tuned", wenv)
    # on a team the presets were not tuned for, "tuned" is the preset of the env's scenario
    assert isinstance(p, FixedTimeWMRPolicy) and get_baseline("fixed_time:tuned").preset(wenv) == ("ideal", "fixed-time")
    assert p.params == FixedTimeWMRPolicy(wenv, params="tuned:ideal").params
    for name in ("fixed_time:tuned", "linear:tuned", "fixed_time:alternate"):
        with pytest.raises(NotApplicable, match="WMR env only"):
            make_baseline(name, henv)
    z = make_baseline("zero", henv)
    assert isinstance(z, ZeroPolicy)
    obs = np.ones((2, henv.core.n, henv.core.obs_dim))
    assert z.act(obs).shape == (2, henv.core.n, henv.core.action_dim) and not z.act(obs).any()


def test_v1_suite_module_imports_nothing_above_the_env_layer():
    code = ("import sys, ftform_env.benchmarks as b; b.suite('v1'); b.suite('v1-smoke'); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'matplotlib', 'stable_baselines3', "
            "'baselines', 'agents'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_v1_fields_validate_at_construction():
    from ftform_env.benchmarks import Ceiling, relaxed_options, score_with

    lt = _task(score_scale="log-ratio")
    assert lt.score(2.0) == 0.0 and lt.score(1.0) == 100.0 and lt.score(0.5) == 200.0  # ln 2 / ln 2
    with pytest.raises(ValueError, match="score_scale"):
        _task(score_scale="log")
    with pytest.raises(ValueError, match="disjoint"):
        _task(selection_seeds=(2, 3))
    with pytest.raises(TypeError, match="ceiling"):
        _task(ceiling=(1.0, "x", "y"))
    for bad in (dict(cost=0.0), dict(cost=float("nan")), dict(policy=""), dict(assumes="")):
        with pytest.raises(ValueError, match="Ceiling"):
            Ceiling(**{**dict(cost=0.5, policy="p", assumes="a"), **bad})
    with pytest.raises(ValueError, match="same score scale"):
        Suite("vx", (_task(), _task(id="u", score_scale="log-ratio")))
    with pytest.raises(ValueError, match="aggregate"):
        Suite("vx", (_task(),), aggregate="median")
    with pytest.raises(ValueError, match="score scale"):
        score_with("cubic", 1.0, 2.0, 1.0)
    t = suite("v1").task("wmr12-pinned-lossy")
    relaxed = relaxed_options(t.id, t.env_kwargs)
    assert relaxed["leader_access"] == "broadcast" and t.env_kwargs["leader_access"] == "pinned"
    assert "leader_link" not in relaxed_options("wmr3-leader-delay", suite("v1").task("wmr3-leader-delay").env_kwargs)
    assert relaxed_options("wmr3-paper-qbot", {}) is None  # the paper task has nothing to relax
    assert relaxed_options("wmr3-saturated", {"actuators": {"saturation": [1.0, 0.5]}}) == {}
    moved = t.with_seeds((1, 2), Anchors(3.0, 1.0))
    assert moved.seeds == (1, 2) and moved.ceiling is None and moved.env_kwargs == t.env_kwargs
