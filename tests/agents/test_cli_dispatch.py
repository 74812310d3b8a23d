"""The ``ftform`` dispatcher: each command imports only its own layer."""
import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from agents import cli

ROOT = Path(__file__).resolve().parents[2]
BLOCK = "import sys\nfor m in ('torch', 'stable_baselines3', 'tensorboard', 'safetensors'): sys.modules[m] = None\n"


def _subcommands(parser):
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(sub.choices)


def _run(code, tmp_path):
    r = subprocess.run([sys.executable, "-c", BLOCK + code], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def test_the_table_names_every_command_of_each_layer_in_help_order():
    assert _subcommands(cli.build_parser()) == list(cli.COMMANDS)
    for command, module in cli.COMMANDS.items():
        assert _subcommands(cli.build_parser(command)) == [c for c, m in cli.COMMANDS.items() if m == module]
    assert _subcommands(cli.build_parser("no-such-command")) == list(cli.COMMANDS)  # argparse names the choices


def test_paper_runs_without_torch_or_the_agent_layer(tmp_path):
    out = _run("from agents.cli import main\n"
               "assert main(['paper', '--out', 'p', '--duration', '0.3', '--no-gif', '--no-progress']) == 0\n"
               "print(sorted(m for m in sys.modules if m.startswith('agents.')))\n", tmp_path)
    assert "agents.commands" not in out and "agents.train" not in out and "agents.env_commands" not in out
    assert (tmp_path / "p" / "metrics.json").is_file()


def test_demo_imports_neither_the_study_nor_the_agent_commands(tmp_path):
    out = _run("from agents.cli import main\n"
               "assert main(['demo', '--steps', '3', '--out', 'd']) == 0\n"
               "print(sorted(m for m in sys.modules if m.startswith(('agents.', 'baselines.'))))\n", tmp_path)
    for m in ("agents.commands", "agents.train", "baselines.experiments", "baselines.studies", "matplotlib"):
        assert f"'{m}'" not in out, out
    assert (tmp_path / "d" / "frame.png").is_file()


def test_a_layer_that_fails_to_import_is_an_error_not_a_missing_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "baselines.cli", None)
    with pytest.raises(ImportError):
        cli.build_parser("paper")
    with pytest.raises(ImportError):
        cli.build_parser()
