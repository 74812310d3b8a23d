"""The ``ftform`` command line: a dispatcher.  Each layer adds its own subcommands, and
only the layer of the command being run is imported (all of them for ``ftform --help``),
so ``ftform paper`` imports neither torch nor SB3 nor the agent layer.

Every flag has a type with its range (:mod:`baselines.cliargs`) and help with its
default and unit.  A bad value, an unusable or already used ``--out`` and an unusable
checkpoint are user errors: ``ftform CMD: error: …`` naming the flag on stderr, exit
status 2, no traceback.  A failed task of a sweep (``--ray``, or serially) is reported with
its cell and seeds and the task's traceback, exit status 1.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional

from baselines.cliargs import HelpFormatter
from baselines.io import UsageError
from baselines.tasks import TaskError

#: Subcommand -> the module whose ``add_commands(sub)`` defines it (in help order).
COMMANDS = {
    "envs": "agents.env_commands",
    "demo": "agents.env_commands",
    "paper": "baselines.cli",
    "fixed-time": "baselines.cli",
    "control-rate": "baselines.cli",
    "robustness": "baselines.cli",
    "train": "agents.commands",
    "compare": "agents.commands",
    "tune": "agents.commands",
    "aggregate": "agents.commands",
    "curves": "agents.commands",
    "convert-checkpoint": "agents.commands",
    "benchmark": "agents.benchmark",
}


def build_parser(command: Optional[str] = None) -> argparse.ArgumentParser:
    """The ``ftform`` parser: with ``command`` one of :data:`COMMANDS`, only its layer's
    subcommands (the others' modules are not imported); otherwise every subcommand."""
    p = argparse.ArgumentParser(prog="ftform", description="Fixed-time formation tracking envs, baselines and agents.",
                                formatter_class=HelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    modules = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for module in modules:
        importlib.import_module(module).add_commands(sub)
    for name, sp in sub.choices.items():
        sp.set_defaults(_parser=sp)
    return p


def main(argv=None) -> int:
    """Run ``ftform ARGV``; returns the exit status (argparse and user errors exit 2)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args) or 0)
    except UsageError as e:
        args._parser.error(str(e))  # prints usage and the message, exits 2
    except TaskError as e:  # a task of a sweep failed: each one named with its cell and seeds
        print(f"{e.details()}\n\nftform {args.command}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
