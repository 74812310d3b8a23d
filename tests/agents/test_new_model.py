"""A robot model registered outside the package works through the agent commands.

The model is the test-only point model of docs/extending.md (one file,
``tests/ftform_env/point_model.py``, whose last lines register it).  It declares no
capabilities (``RobotModel.capabilities``: no scripted law, no presets), so
``ftform train --env point`` trains pure RL, ``ftform compare --env point`` compares
against the zero input, and ``ftform benchmark`` / ``ftform tune`` refuse it by name
(ftform-bench holds no task of it; it has no parameter sets to tune).  The built-in
models' declarations answer what the code used to branch on.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main
from agents.common import DEFAULT_ENV, env_names, family, make_env_kwargs, models_with
from ftform_env.robot_model import Capabilities
from tests.cli_exit import exit2
from tests.ftform_env.point_model import point_formation_v0  # noqa: F401  (registers "point")

TINY = ["--timesteps", "300", "--teams", "2", "--env-kwargs", '{"max_cycles": 40}', "--eval-seeds", "1",
        "--eval-every", "300", "--hp", "net_arch=[8]", "--hp", "n_steps=16", "--hp", "batch_size=96", "--hp", "n_epochs=1"]


def test_a_registered_model_trains_and_compares(tmp_path, capsys):
    assert "point" in env_names()
    run = tmp_path / "run"
    assert main(["train", "--env", "point", "--pure-rl", "--out", str(run), "--no-progress", *TINY]) == 0
    meta = json.loads((run / "best" / "ftform_agent.json").read_text())
    assert meta["env"] == "point" and meta["mode"] == "pure" and meta["env_kwargs"] == {"max_cycles": 40}
    out = tmp_path / "cmp"
    assert main(["compare", str(run / "best"), "--out", str(out), "--seeds", "2", "--no-plots", "--no-progress"]) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert doc["env"] == "point" and doc["seeds"] == [1_000_000, 1_000_001]
    assert set(doc["policies"]) == {"zero input", "ppo pure RL"}
    zero = doc["policies"]["zero input"]
    assert zero["summary"]["cost"]["mean"] > 0 and all(e["energy"] == 0 for e in zero["episodes"])
    assert doc["best_scripted"] == "zero input"
    assert doc["policies"]["ppo pure RL"]["paired"]["vs_reference"]["against"] == "zero input"
    # a checkpoint of the model is not run in another model's env
    err = exit2(["compare", str(run / "best"), "--env", "wmr", "--out", str(tmp_path / "c2"), "--no-plots"], capsys)
    assert "is a point agent; the comparison runs the wmr env" in err


def test_compare_without_checkpoints_runs_the_zero_input(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", "--env", "point", "--out", str(out), "--seeds", "1", "--no-plots", "--no-progress",
                 "--env-kwargs", '{"max_cycles": 30}']) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert list(doc["policies"]) == ["zero input"] and doc["best_scripted"] == "zero input"


def test_what_the_model_does_not_offer_is_refused_by_name(tmp_path, capsys):
    err = exit2(["train", "--env", "point", "--out", str(tmp_path / "r"), *TINY], capsys)
    assert "the point model declares none" in err and "--pure-rl" in err
    err = exit2(["train", "--env", "point", "--pure-rl", "--body-frame", "--out", str(tmp_path / "r"), *TINY], capsys)
    assert "--body-frame applies to --env wmr" in err
    err = exit2(["benchmark", "zero", "--env", "point", "--suite", "v0-smoke", "--out", str(tmp_path / "b")], capsys)
    assert "has no task of the point model" in err and "hmas, wmr" in err
    err = exit2(["tune", "--env", "point", "--out", str(tmp_path / "t")], capsys)
    assert "the point model declares none; models with them: wmr" in err
    for env in ("point", "hmas"):  # env rewards without a per-step bound: no bound penalty on them
        err = exit2(["train", "--env", env, "--pure-rl", "--reward", "env", "--out", str(tmp_path / "r"), *TINY], capsys)
        assert f"--divergence-penalty bound: the {env} env reward has no per-step cost bound" in err
    err = exit2(["tune", "--env", "hmas", "--out", str(tmp_path / "t")], capsys)
    assert "the hmas model declares none" in err
    err = exit2(["train", "--env", "nope", *TINY], capsys)
    assert "--env" in err and "point" in err  # the choices are the registered models
    assert not any((tmp_path / d).exists() for d in ("r", "b", "t"))


def test_benchmark_env_selects_the_models_tasks(tmp_path):
    from agents.benchmark import tasks_of_model

    assert tasks_of_model("v0-smoke", "hmas") == ["hmas5-ring-m3"]
    wmr = tasks_of_model("v0-smoke", "wmr")
    assert wmr and all(t.startswith("wmr") for t in wmr)


def test_builtin_declarations_answer_the_former_branches():
    from baselines.policies import FixedTimeHMASPolicy

    assert make_env_kwargs("ideal", "wmr") == DEFAULT_ENV
    for order, dim in ((3, 2), (2, 3), (1, 1)):
        kw = make_env_kwargs("ideal", "hmas", {"order": order, "dim": dim})
        assert kw["message_dim"] == FixedTimeHMASPolicy.message_dim_for(order, dim)
    assert make_env_kwargs("ideal", "hmas", {"message_dim": 0})["message_dim"] == 0
    assert make_env_kwargs("qbot_realistic", "point") == {"scenario": "qbot_realistic"}
    wmr, hmas, point = (family(n).capabilities for n in ("wmr", "hmas", "point"))
    assert wmr.tuned_presets and wmr.body_frame and wmr.qbot_limits and wmr.has_law("tracking")
    assert hmas.residual and not (hmas.tuned_presets or hmas.body_frame or hmas.qbot_limits or hmas.has_law("tracking"))
    assert not point.residual and point.laws == ()
    assert models_with("body_frame") == ("wmr",)
    cfg = family("wmr").config_cls()
    assert family("wmr").model.reward_bound(cfg, 2) == pytest.approx(
        cfg.w_position * cfg.divergence_radius + cfg.w_heading * np.pi + 2 * cfg.w_effort)
    assert family("hmas").model.reward_bound(family("hmas").config_cls(), 2) is None
    with pytest.raises(ValueError, match="registered robot model .*point"):
        family("car")


def test_capabilities_are_validated():
    with pytest.raises(TypeError, match="laws must be a tuple of law names"):
        Capabilities(laws="fixed-time")
    with pytest.raises(TypeError, match="body_frame must be True or False"):
        Capabilities(body_frame=1)
    with pytest.raises(ValueError, match=r"observation_scales\['own'\] must be finite positive"):
        Capabilities(observation_scales={"own": (1.0, 0.0)})
    c = Capabilities(laws=["linear"], observation_scales={"own": np.array([0.5, 2.0])})
    assert c.laws == ("linear",) and c.observation_scales == {"own": (0.5, 2.0)} and not c.residual
    from ftform_env.model_registry import model_names, register_model
    from tests.ftform_env.point_model import PointModel

    class Undeclared(PointModel):
        capabilities = {"laws": ("linear",)}

    with pytest.raises(TypeError, match="capabilities must be a ftform_env.robot_model.Capabilities, got dict"):
        register_model(Undeclared())
    assert model_names().count("point") == 1


def test_the_adapter_starts_from_the_models_own_options():
    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(None, teams=1, env="point", mode="pure")
    assert venv.env_kwargs == {} and venv.core.model.name == "point"
    assert venv.divergence_penalty == "none"  # the point env reward declares no per-step bound
    with pytest.raises(ValueError, match="the point model has none .*use the pure mode"):
        FormationVecEnv(None, teams=1, env="point")


def test_a_model_without_formation_error_is_refused_by_the_metrics():
    from dataclasses import dataclass

    from agents.metrics import rollout
    from baselines.registry import make
    from ftform_env.model_registry import register_model
    from tests.ftform_env.point_model import PointConfig, PointModel

    @dataclass
    class BareConfig(PointConfig):
        model_name = "bare_point"

    class BareModel(PointModel):
        name, title, config_cls, realistic_summary = "bare_point", "BarePoint", BareConfig, None
        core_methods = ("leader_position",)

    from ftform_env.model_registry import model_names

    if "bare_point" not in model_names():
        register_model(BareModel())
    with pytest.raises(TypeError, match="bare_point robot model gives no formation_error"):
        rollout(lambda e: make("zero", e), {"max_cycles": 5}, [0], env="bare_point")


def test_the_declared_laws_are_the_law_tables():
    # the models' Capabilities.laws and baselines.registry's law table say the same thing
    import importlib

    from baselines.registry import BUILTIN_LAWS, law_class
    from ftform_env.model_registry import BUILTIN_MODELS

    for entry in BUILTIN_MODELS:
        module, attr = entry.split(":")
        model = getattr(importlib.import_module(module), attr)
        name, declared = model.name, model.capabilities.laws
        assert set(declared) == {law for fam, law, _ in BUILTIN_LAWS if fam == name}, name
        assert all(law_class(name, law) is not None for law in declared)
