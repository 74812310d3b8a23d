"""Backend switch of the batch step: compiled numba kernels or the NumPy reference.

The NumPy code in :mod:`ftform_env.simulation`, :mod:`ftform_env.wmr` and
:mod:`ftform_env.hmas` is the reference path; :mod:`ftform_env.kernels_numba` holds the
compiled kernels (``numba.njit(cache=True, nogil=True)``) that compute the same step in one
call per step for a whole batch, and gives the same rollouts to ~1e-15
(``tests/ftform_env/test_kernels.py`` checks 1e-12).

Which path a core uses is decided when it is built (``core.backend``):

* ``FTFORM_BACKEND=numpy|numba`` in the environment sets the default at import;
* :func:`set_backend` changes it for cores built afterwards, :func:`use` does so inside a
  ``with`` block;
* ``"numba"`` (the default) falls back to ``"numpy"`` without an error when numba cannot
  be imported.

Nothing here imports numba: it is imported when the first core with the numba backend
is built (loading the cached machine code takes well under a second).
"""
from __future__ import annotations

import contextlib
import os

from typing import NamedTuple, Tuple

from .kernel_layout import *  # noqa: F401,F403  (the packed layouts, as ``kernels.IP_N`` …)

__all__ = ["BACKENDS", "CompiledStep", "get_backend", "set_backend", "use", "resolve", "load", "available"]

BACKENDS = ("numba", "numpy")

_requested = os.environ.get("FTFORM_BACKEND", "numba").strip().lower() or "numba"
if _requested not in BACKENDS:
    import warnings

    warnings.warn(f"FTFORM_BACKEND={_requested!r} is not one of {BACKENDS}; using 'numba'")
    _requested = "numba"

_module = None  # the loaded ftform_env.kernels_numba, once imported
_failed = False  # numba could not be imported


def get_backend() -> str:
    """The backend new cores are built with (as requested; see :func:`resolve`)."""
    return _requested


def set_backend(name: str) -> None:
    """Backend for cores built from now on: ``"numba"`` or ``"numpy"``."""
    global _requested
    name = str(name).strip().lower()
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    _requested = name


@contextlib.contextmanager
def use(name: str):
    """``with use("numpy"): ...`` builds the cores inside with that backend."""
    old = _requested
    set_backend(name)
    try:
        yield
    finally:
        set_backend(old)


def load():
    """The compiled-kernel module, or None when numba is not importable."""
    global _module, _failed
    if _module is None and not _failed:
        try:
            from . import kernels_numba
        except ImportError:
            _failed = True
        else:
            _module = kernels_numba
    return _module


def available() -> bool:
    """Whether the numba kernels can be used."""
    return load() is not None


def resolve(name=None) -> str:
    """The backend a core gets: ``name`` (default: the current setting), with
    ``"numba"`` falling back to ``"numpy"`` when numba is missing."""
    name = _requested if name is None else str(name).strip().lower()
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "numba" and load() is None:
        return "numpy"
    return name




class CompiledStep(NamedTuple):
    """A model's compiled step: kernel names in the kernel module and the model state
    arrays (core attributes) the step kernel takes first.

    Attributes
    ----------
    step : str
        ``<step>(lo, hi, check, a, state, team, params, work, out)`` advances the teams
        lo … hi−1 (whole chunks) with the GIL released; ``check``: refuse a batch with a
        non-finite action first (return 1, nothing changed).
    observe : str
        The observation kernel under ideal links and sensing.
    state : tuple of str
        Names of the core attributes holding the model state, in kernel order.
    module : str
        The module holding the kernels (imported when the first core is built).
    """

    step: str
    observe: str
    state: Tuple[str, ...]
    module: str = "ftform_env.kernels_numba"
