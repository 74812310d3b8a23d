"""Backend switch of the batch step: compiled numba kernels or the NumPy reference.

The NumPy code in :mod:`ftform_env.simulation`, :mod:`ftform_env.wmr` and
:mod:`ftform_env.hmas` is the reference path; :mod:`ftform_env.kernels_numba` holds the
compiled kernels (``numba.njit(cache=True, nogil=True)``) that compute the same step in one
call per step for a whole batch, and gives the same rollouts to ~1e-15
(``tests/test_kernels.py`` checks 1e-12).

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

__all__ = ["BACKENDS", "get_backend", "set_backend", "use", "resolve", "load", "available"]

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


# ---------------------------------------------------------------- packed layouts
# Integer parameters (one int64 vector per core).
IP_N, IP_K, IP_M, IP_E, IP_S, IP_I, IP_DIST, IP_REF, IP_LAG, IP_GAIN, IP_SAT, IP_WHEEL, IP_TEAM, IP_MAXC, \
    IP_SW, IP_OBS, IP_C, IP_DK, IP_O, IP_ORDER, IP_DIM, IP_DSCALE, IP_T, IP_OFF_SCALE, IP_OFF_SAT, IP_OFF_OFFS, \
    IP_OFF_REF, IP_OFF_SRC, IP_OFF_PIN, IP_PACKET, IP_LP, IP_OWN, IP_CHUNK = range(33)
IP_SIZE = 33

#: agents (lanes) per chunk of whole teams in the compiled step (``IP_CHUNK``)
CHUNK_LANES = 256

# Float parameters (one float64 vector per core); variable-size parts follow at offsets in ip.
FP_DT, FP_H, FP_HH, FP_H6, FP_R2, FP_W0, FP_W1, FP_W2, FP_MB, FP_BETA, FP_VMAX, FP_HALF, FP_TWOHALF, \
    FP_DSCALE, FP_KNOT = range(15)
FP_FIXED = 15

# Disturbance models evaluated inside the kernels; GENERIC: values precomputed per step.
DIST_NONE, DIST_CONST, DIST_MULTISINE, DIST_SMOOTH, DIST_GENERIC = range(5)
# References: WMR circle/straight (constant rates), varying; HMAS sinusoid, static.
REF_CONST, REF_VARYING, REF_SINUSOID, REF_STATIC, REF_GENERIC = range(5)
# Fields per multi-sine term in the packed disturbance row.
MS_AMP, MS_FREQ, MS_PHASE, MS_RC, MS_RS, MS_S, MS_C = range(7)
MS_FIELDS = 7
