"""Typed command-line values of the ``ftform`` commands.

Each function is an ``argparse`` ``type=``: it converts the text or raises
``argparse.ArgumentTypeError``, which argparse reports as
``ftform CMD: error: argument --flag: <message>`` with exit status 2 and no traceback.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

__all__ = ["HelpFormatter", "positive_float", "nonnegative_float", "positive_int", "nonnegative_int", "seed_int",
           "bounded_int", "out_dir", "existing_path"]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help with the default of every flag (``(default: …)``)."""


def _float(text: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _int(text: str) -> int:
    try:
        return int(text, 10)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def bounded_int(lo: int, hi=None):
    """An integer type with ``lo <= value`` (and ``value <= hi`` when given)."""

    def conv(text: str) -> int:
        v = _int(text)
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"must be an integer <= {hi}, got {text!r}")
        return v

    conv.__name__ = f"int_{lo}_{hi}"
    return conv


positive_int = bounded_int(1)
positive_int.__name__ = "positive_int"
nonnegative_int = bounded_int(0)
nonnegative_int.__name__ = "nonnegative_int"
#: A random seed: an integer in [0, 2**63).
seed_int = bounded_int(0, 2**63 - 1)
seed_int.__name__ = "seed"


def out_dir(text: str) -> Path:
    """A directory that exists or can be created: not an existing file, and its nearest
    existing ancestor is a writable directory.  Nothing is created here."""
    if not text or not text.strip():
        raise argparse.ArgumentTypeError("must be a directory path, got an empty string")
    p = Path(text).expanduser()
    if p.exists():
        if not p.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"{text!r} is not writable")
        return p
    anc = p.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise argparse.ArgumentTypeError(f"cannot create {text!r}: {anc} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot create {text!r}: {anc} is not writable")
    return p


def existing_path(text: str) -> Path:
    """A file or directory that exists."""
    p = Path(text).expanduser()
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{text!r} does not exist")
    return p
