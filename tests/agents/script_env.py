"""What the smoke tests of the study scripts (scripts/*.sh) run them with."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def script_env(tmp_path: Path, **variables: str) -> dict:
    """The environment of a scaled-down script run: ``FTFORM`` is this interpreter's
    ``agents.cli`` (a shim in ``tmp_path``), the repository is on ``PYTHONPATH``, figures
    need no display; ``variables`` are the script's own settings."""
    ftform = tmp_path / "ftform"
    ftform.write_text(f"#!/bin/sh\nexec {sys.executable} -m agents.cli \"$@\"\n")
    ftform.chmod(0o755)
    return dict(os.environ, FTFORM=str(ftform), MPLBACKEND="Agg",
                PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])), **variables)
