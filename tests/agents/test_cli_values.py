"""Every ``ftform`` flag refuses bad values: exit status 2, the flag named on stderr, no
traceback, nothing written; every flag has help with its default."""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]

# (argv, the text that must name what was wrong)
BAD_VALUES = [
    (["paper", "--dt", "0"], "--dt"),
    (["paper", "--dt", "-0.01"], "--dt"),
    (["paper", "--duration", "nan"], "--duration"),
    (["paper", "--duration", "inf"], "--duration"),
    (["paper", "--duration", "-5"], "--duration"),
    (["paper", "--duration", "abc"], "--duration"),
    (["paper", "--seed", "-1"], "--seed"),
    (["paper", "--seed", "1.5"], "--seed"),
    (["demo", "--every", "0"], "--every"),
    (["demo", "--steps", "0"], "--steps"),
    (["control-rate", "--rates", "0"], "--rates"),
    (["control-rate", "--rates", "100", "-50"], "--rates"),
    (["control-rate", "--seeds", "0"], "--seeds"),
    (["control-rate", "--duration", "0"], "--duration"),
    (["fixed-time", "--orders", "0"], "--orders"),
    (["fixed-time", "--max-decade", "400"], "--max-decade"),
    (["fixed-time", "--max-decade", "-1"], "--max-decade"),
    (["fixed-time", "--duration", "inf"], "--duration"),
    (["robustness", "--seeds", "0"], "--seeds"),
    (["robustness", "--duration", "nan"], "--duration"),
    (["train", "--timesteps", "0"], "--timesteps"),
    (["train", "--timesteps", "-5"], "--timesteps"),
    (["train", "--timesteps", "1e5"], "--timesteps"),
    (["train", "--teams", "0"], "--teams"),
    (["train", "--alpha", "nan"], "--alpha"),
    (["train", "--alpha", "-0.1"], "--alpha"),
    (["train", "--tracking-weight", "-1"], "--tracking-weight"),
    (["train", "--tracking-weight", "0"], "--tracking-weight"),
    (["train", "--eval-seeds", "0"], "--eval-seeds"),
    (["train", "--eval-every", "0"], "--eval-every"),
    (["train", "--env-kwargs", "[1]"], "--env-kwargs"),
    (["train", "--env-kwargs", "{oops"], "--env-kwargs"),
    (["train", "--hp", "no_equals_sign"], "--hp"),
    (["compare", "--seeds", "0"], "--seeds"),
    (["compare", "does/not/exist"], "CHECKPOINT"),
    (["convert-checkpoint", "does/not/exist.zip"], "SRC"),
]


def _fails(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("argv,flag", BAD_VALUES, ids=[" ".join(a) for a, _ in BAD_VALUES])
def test_bad_value_names_the_flag(argv, flag, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default --out directories would land here
    err = _fails(argv, capsys)
    assert f"argument {flag}" in err and "error:" in err
    assert list(tmp_path.iterdir()) == []  # nothing created


# checks made after parsing (combinations, env options, SB3 hyperparameters), before any work
LATE_ERRORS = [
    (["paper", "--duration", "0.001", "--dt", "0.01"], "--duration/--dt"),
    (["control-rate", "--rates", "10", "--duration", "0.01"], "--rates 10/--duration"),
    (["robustness", "--duration", "0.001"], "--duration"),
    (["paper", "--duration", "0.1"], "0.2 s window of the chattering index"),
    (["robustness", "--duration", "0.19"], "0.2 s window of the chattering index"),
    (["paper", "--dt", "0.5"], "--dt = 0.5 s: FixedTimeObserver"),
    (["control-rate", "--rates", "9", "--duration", "1"], "--rates 9: control step"),
    (["train", "--env-kwargs", '{"bogus_option": 1}'], "--env-kwargs"),
    (["train", "--env-kwargs", '{"dt": -1}'], "--env-kwargs"),
    (["train", "--hp", "bogus=1"], "--hp"),
    (["train", "--hp", "n_steps=0"], "--hp: hyperparameter n_steps must be an integer >= 1"),
    (["train", "--hp", "gamma=1.5"], "--hp: hyperparameter gamma"),
    (["train", "--hp", "net_arch=5"], "--hp: hyperparameter net_arch"),
    (["train", "--hp", "activation=gelu"], "--hp: hyperparameter activation"),
    (["train", "--alpha", "0.1", "0.2", "0.3"], "--alpha"),
    (["compare", "--env-kwargs", '{"bogus_option": 1}', "--seeds", "1", "--no-plots"], "--env-kwargs"),
]


@pytest.mark.parametrize("argv,flag", LATE_ERRORS, ids=[" ".join(a) for a, _ in LATE_ERRORS])
def test_late_errors_name_the_flag_and_leave_nothing(argv, flag, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "deep" / "out"
    err = _fails([*argv, "--out", str(out)], capsys)
    assert flag in err
    assert not (tmp_path / "deep").exists()  # no empty output directory left behind


def test_unusable_out_directories(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    err = _fails(["paper", "--out", str(f)], capsys)
    assert "argument --out" in err and "not a directory" in err
    err = _fails(["paper", "--out", str(f / "sub")], capsys)
    assert "argument --out" in err
    err = _fails(["demo", "--steps", "2", "--out", "/proc/x"], capsys)
    assert "--out /proc/x" in err


@pytest.mark.parametrize("argv,says", [(["paper", "--duration", "-5"], "argument --duration"),
                                       (["paper", "--dt", "0", "--out", "/proc/x"], "argument --dt"),
                                       (["paper", "--duration", "0.2", "--no-gif", "--no-progress", "--out", "/proc/x"],
                                        "--out /proc/x: cannot create"),
                                       (["train", "--timesteps", "0"], "argument --timesteps")])
def test_no_traceback_from_the_entry_point(argv, says, tmp_path):
    r = subprocess.run([sys.executable, "-m", "agents.cli", *argv], capture_output=True, text=True, cwd=tmp_path,
                       timeout=300, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and says in r.stderr
    assert list(tmp_path.iterdir()) == []


def _subparsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _help_of(sp, action) -> str:
    """The help text argparse prints for ``action`` (defaults expanded)."""
    f = sp._get_formatter()
    return f._expand_help(action) if action.help else ""


def test_every_flag_has_help_with_its_default():
    for name, sp in _subparsers().items():
        for action in sp._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            text = _help_of(sp, action)
            assert text and action.help is not argparse.SUPPRESS, (name, action.dest)
            if action.option_strings:  # ArgumentDefaultsHelpFormatter: "(default: …)" unless said in the help
                assert "default" in text, (name, action.option_strings, text)


def test_train_teams_help_gives_the_real_defaults():
    from agents.train import DEFAULT_TEAMS

    text = _subparsers()["train"].format_help().replace("\n", " ")
    text = " ".join(text.split())
    assert f"{DEFAULT_TEAMS['ppo']} for PPO, {DEFAULT_TEAMS['sac']} for SAC" in text


def test_units_are_stated():
    subs = _subparsers()
    for cmd, flag, unit in [("paper", "--duration", "[s]"), ("paper", "--dt", "[s]"), ("control-rate", "--rates", "[Hz]"),
                            ("robustness", "--duration", "[s]"), ("demo", "--steps", "0.01 s")]:
        action = next(a for a in subs[cmd]._actions if flag in a.option_strings)
        assert unit in action.help, (cmd, flag)
