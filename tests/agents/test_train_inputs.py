"""The last bad inputs of ``ftform train`` and of checkpoints: each is a user error (exit 2,
a message naming the flag or the manifest field, no traceback) that leaves nothing behind;
an interrupted run is marked, and ``ftform curves`` / ``ftform compare`` refuse it unless
``--allow-incomplete``; a manifest's behaviour-changing fields are covered by its
``behaviour_sha256``."""
from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

from agents.cli import main  # noqa: E402
from agents.loading import (BEHAVIOUR_FIELDS, FORMAT, LEGACY_FORMAT, MANIFEST, PREVIOUS_FORMAT, CheckpointError,  # noqa: E402
                            behaviour_digest, load_agent, read_metadata, stamp_manifest)
from agents.train import (DEFAULT_HYPERPARAMS, TrainInputError, check_rounding, checkpoint_run_status,  # noqa: E402
                          run_status, train)
from tests.cli_exit import exit2  # noqa: E402

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[2]
TINY = ["--timesteps", "300", "--teams", "2", "--env-kwargs", '{"max_cycles": 40}', "--eval-seeds", "1",
        "--eval-every", "96", "--hp", "net_arch=[8]", "--hp", "n_steps=16", "--hp", "batch_size=96", "--hp", "n_epochs=1",
        "--no-progress"]
COMPARE = ["--seeds", "1", "--no-plots", "--no-progress", "--no-tuned", "--env-kwargs", '{"max_cycles": 20}']


def _clean(err: str) -> str:
    assert "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A complete tiny training run."""
    out = tmp_path_factory.mktemp("complete") / "ppo_residual_ideal_seed0"
    assert main(["train", "--out", str(out), *TINY]) == 0
    return out


# --------------------------------------------------------------------------- train's values
def test_unstable_observer_at_the_env_dt_is_refused_before_any_file(tmp_path, capsys):
    out = tmp_path / "run"
    err = _clean(exit2(["train", "--env-kwargs", '{"dt": 5}', "--timesteps", "10", "--out", str(out), "--no-progress"],
                       capsys))
    assert "ftform train: error: --env-kwargs" in err and "dt = 5 s" in err and "observer unstable" in err
    assert not out.exists()
    with pytest.raises(TrainInputError, match="cannot run in this env"):  # the library refuses it the same way
        train(timesteps=10, out=out, env_overrides={"dt": 5}, progress=False, tensorboard=False)
    assert not out.exists()


def test_a_rounding_that_grows_the_request_past_twice_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    err = _clean(exit2(["train", "--teams", "100000", "--timesteps", "10", "--out", str(out), "--no-progress"], capsys))
    assert "--timesteps/--teams" in err and "614400000" in err and "at least 307200000 timesteps" in err
    assert not out.exists()
    ppo = DEFAULT_HYPERPARAMS["ppo"]
    # one rollout of the default settings (16 teams × 3 agents × 2048 steps) always runs …
    assert ppo["n_steps"] == 2048
    assert check_rounding("ppo", 10, 16, 3, ppo) == 98304
    # … a larger block only when it at most doubles the request
    with pytest.raises(TrainInputError, match="more than 2×"):
        check_rounding("ppo", 10, 17, 3, ppo)
    assert check_rounding("ppo", 52224, 17, 3, ppo) == 104448
    with pytest.raises(TrainInputError):
        check_rounding("ppo", 52223, 17, 3, ppo)
    assert check_rounding("sac", 10, 8, 3, DEFAULT_HYPERPARAMS["sac"]) == 24


def test_alpha_beyond_the_bound_is_a_named_error(tmp_path, capsys):
    err = _clean(exit2(["train", "--alpha", "1e30", "--out", str(tmp_path / "r"), *TINY], capsys))
    assert "--alpha" in err and "<= 2" in err
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- interrupted runs
def test_a_complete_run_records_it(run):
    assert json.loads((run / "config.json").read_text())["status"] == "complete"
    assert run_status(run) == "complete" and checkpoint_run_status(run / "best") == (run, "complete")


def test_ctrl_c_marks_the_run_and_curves_and_compare_refuse_it(tmp_path, capsys, monkeypatch):
    import agents.train as train_mod

    real, calls = train_mod._evaluate, []

    def evaluate_then_interrupt(*a, **k):  # Ctrl-C at the second evaluation, after best/ was written
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(train_mod, "_evaluate", evaluate_then_interrupt)
    out = tmp_path / "ppo_residual_ideal_seed0"
    assert main(["train", "--out", str(out), *TINY]) == 130
    assert "status\": \"interrupted\"" in capsys.readouterr().err
    monkeypatch.undo()
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "interrupted" and cfg["stopped_at_timesteps"] > 0
    assert (out / "best").is_dir() and not (out / "last").exists()
    assert run_status(out) == "interrupted"
    # curves: refused by name, accepted and labelled with --allow-incomplete
    err = _clean(exit2(["curves", str(out), "--out", str(tmp_path / "c")], capsys))
    assert "did not complete" in err and '"status": "interrupted"' in err and "--allow-incomplete" in err
    assert not (tmp_path / "c").exists()
    pytest.importorskip("matplotlib")
    assert main(["curves", str(out), "--out", str(tmp_path / "c"), "--allow-incomplete"]) == 0
    assert "(not complete: seed 0 interrupted)" in (tmp_path / "c" / "curves.md").read_text()
    runs = json.loads((tmp_path / "c" / "curves.json").read_text())["configs"]["ppo_residual_ideal"]["runs"]
    assert runs[0]["status"] == "interrupted"
    # compare: the run's checkpoint refused, or compared with a labelled row
    err = _clean(exit2(["compare", str(out / "best"), "--out", str(tmp_path / "cmp"), *COMPARE], capsys))
    assert "CHECKPOINT" in err and "did not complete" in err and "--allow-incomplete" in err
    assert not (tmp_path / "cmp").exists()
    assert main(["compare", str(out / "best"), "--out", str(tmp_path / "cmp"), "--allow-incomplete", *COMPARE]) == 0
    doc = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    (label,) = [k for k, r in doc["policies"].items() if r.get("checkpoint")]
    assert label == "ppo residual [interrupted run]" and doc["policies"][label]["training_status"] == "interrupted"


def test_an_error_during_training_marks_the_run_failed(tmp_path, monkeypatch):
    import agents.train as train_mod

    def broken(*a, **k):
        raise RuntimeError("evaluation broke")

    monkeypatch.setattr(train_mod, "_evaluate", broken)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="evaluation broke"):
        main(["train", "--out", str(out), *TINY])
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["status"] == "failed" and cfg["error"] == "RuntimeError: evaluation broke"
    assert run_status(out) == "failed"


def test_runs_without_a_status_are_complete_only_with_last(tmp_path, run):
    old = tmp_path / "old_seed0"
    shutil.copytree(run, old)
    cfg = json.loads((old / "config.json").read_text())
    del cfg["status"]
    (old / "config.json").write_text(json.dumps(cfg))
    assert run_status(old) == "complete"
    shutil.rmtree(old / "last")
    assert run_status(old) == "incomplete" and checkpoint_run_status(old / "best") == (old, "incomplete")
    assert checkpoint_run_status(tmp_path / "nowhere" / "best") is None  # outside a training run


# --------------------------------------------------------------------------- manifests
def _edited(run: Path, tmp_path: Path, fn, stamp: bool = False) -> Path:
    d = tmp_path / "agent"
    shutil.copytree(run / "best", d)
    meta = json.loads((d / MANIFEST).read_text())
    fn(meta)
    (d / MANIFEST).write_text(json.dumps(stamp_manifest(meta) if stamp else meta))
    return d


def _gain(section, key, value):
    def fn(meta):
        meta["baseline"]["params"][section][key] = value

    return fn


@pytest.mark.parametrize("name,edit,match", [
    ("alpha", lambda m: m.update(alpha=[1e30, 0.3]), r"field 'alpha' is refused: alpha must be finite, >= 0 and <= 2"),
    ("reaching-gain", _gain("reaching_attitude", "a1", 1e12), r"field 'baseline' is refused .*reaching_attitude\.a1"),
    ("unstable-observer", _gain("observer_angular", "l1", 1e3), r"field 'baseline' does not run .*dt = 0\.01 s"),
    ("surface", _gain("surface_position", "k", [1.0, -1.0, 1.0]), r"field 'baseline' is refused"),
])
def test_manifest_fields_follow_the_constructors_rules(run, tmp_path, capsys, name, edit, match):
    d = _edited(run, tmp_path, edit, stamp=True)  # a consistent digest: the field rules alone refuse it
    for call in (lambda: read_metadata(d), lambda: load_agent(d)):
        with pytest.raises(CheckpointError, match=match):
            call()
    err = _clean(exit2(["compare", str(d), "--out", str(tmp_path / "cmp"), *COMPARE], capsys))
    assert MANIFEST in err and not (tmp_path / "cmp").exists()


def test_the_digest_covers_the_behaviour_fields(run, tmp_path):
    meta = read_metadata(run / "best")
    assert meta["format"] == FORMAT and meta["behaviour_sha256"] == behaviour_digest(meta)
    assert {"alpha", "baseline", "env_kwargs", "policy", "weights"} <= set(BEHAVIOUR_FIELDS)
    d = _edited(run, tmp_path, lambda m: m.update(alpha=[0.2, 0.2]))  # valid, but not what was saved
    with pytest.raises(CheckpointError, match="does not match its behaviour_sha256"):
        read_metadata(d)
    shutil.rmtree(d)
    d = _edited(run, tmp_path, lambda m: m.update(eval_cost=1.0))  # a record, not behaviour
    assert read_metadata(d)["eval_cost"] == 1.0
    shutil.rmtree(d)
    # the previous format (no digest) is still read, field by field
    d = _edited(run, tmp_path, lambda m: (m.update(format=PREVIOUS_FORMAT), m.pop("behaviour_sha256")))
    assert read_metadata(d)["format"] == PREVIOUS_FORMAT
    load_agent(d)
    shutil.rmtree(d)
    d = _edited(run, tmp_path, lambda m: m.update(format=PREVIOUS_FORMAT))
    with pytest.raises(CheckpointError, match="'behaviour_sha256' belongs to format"):
        read_metadata(d)


def test_committed_manifests_are_read_as_the_previous_format():
    mans = sorted((ROOT / "docs" / "results").rglob("best/" + MANIFEST))
    assert len(mans) >= 10
    for m in mans:
        assert read_metadata(m)["format"] in (PREVIOUS_FORMAT, FORMAT), m


# --------------------------------------------------------------------------- convert-checkpoint, crafted zips
def test_convert_given_a_directory_says_what_it_is(run, tmp_path, capsys):
    err = _clean(exit2(["convert-checkpoint", "--trust-checkpoint", str(run / "best"), str(tmp_path / "d")], capsys))
    assert "SRC" in err and "already a checkpoint directory" in err and "not found" not in err
    err = _clean(exit2(["convert-checkpoint", "--trust-checkpoint", str(run), str(tmp_path / "d")], capsys))
    assert "a directory, not an SB3 zip checkpoint" in err
    assert not (tmp_path / "d").exists()


class _Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('payload ran')",))


def test_a_crafted_zip_with_trust_is_not_a_valid_checkpoint(run, tmp_path, capsys):
    from stable_baselines3 import PPO

    from agents.common import make_env_kwargs
    from agents.train import agent_metadata
    from agents.vec_adapter import FormationVecEnv

    venv = FormationVecEnv(make_env_kwargs("ideal", "wmr", {"max_cycles": 40}), teams=1)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, policy_kwargs=dict(net_arch=[8]), device="cpu")
    good = tmp_path / "good.zip"
    model.save(good)
    marker = tmp_path / "PAYLOAD_RAN"
    bad = tmp_path / "crafted.zip"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.namelist():
            raw = src.read(item)
            if item == "data":  # the documented danger: this pickle runs with trust
                data = json.loads(raw)
                data["policy_class"][":serialized:"] = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
                raw = json.dumps(data).encode()
            elif item == "policy.pth":  # a pickle torch's weights-only loader refuses (opcode 149, FRAME)
                raw = pickle.dumps(_Payload(marker), protocol=4)
            dst.writestr(item, raw)
        dst.writestr(MANIFEST, json.dumps(dict(agent_metadata(venv, "ppo"), format=LEGACY_FORMAT)))
    for argv in (["compare", "--trust-checkpoint", str(bad), "--out", str(tmp_path / "cmp"), *COMPARE],
                 ["convert-checkpoint", "--trust-checkpoint", str(bad), str(tmp_path / "conv")]):
        err = _clean(exit2(argv, capsys))
        assert "is not a valid SB3 PPO checkpoint" in err and "Please file an issue" not in err, err
    assert marker.read_text() == "payload ran"  # as documented: trust runs the file's pickles
    assert not (tmp_path / "cmp").exists() and not (tmp_path / "conv").exists()
