"""Small helpers shared by the typed configurations: reject unknown options, check numbers."""
from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from typing import Any, Mapping, Optional

import numpy as np


def build_dataclass(cls, options: Mapping[str, Any], what: str):
    """Construct ``cls(**options)`` but reject unknown keys with a helpful message.

    A typo in an option name (``max_cycle=``) must not silently fall back to the default.
    """
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in options if k not in names]
    if unknown:
        hints = []
        for k in unknown:
            close = difflib.get_close_matches(str(k), sorted(names), n=1)
            hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise TypeError(
            f"unknown {what} option(s): {', '.join(hints)}; valid options: {', '.join(sorted(names))}"
        )
    return cls(**options)


def _is_real(value) -> bool:
    """A real number: int, float or a NumPy integer/floating scalar, never bool or str."""
    if isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, numbers.Real)


def positive(name: str, value: float, *, allow_zero: bool = False, maximum: Optional[float] = None) -> float:
    """``value`` as a float, finite and > 0 (>= 0 with ``allow_zero``), at most ``maximum``.

    Strings and booleans are rejected (``TypeError``), as for the integer options.
    """
    if not _is_real(value):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, got {value!r}")
    return v


def positive_int(name: str, value: int, *, minimum: int = 1, maximum: Optional[int] = None) -> int:
    """``value`` as an int in ``[minimum, maximum]``; floats, strings and booleans are
    rejected (``TypeError``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value!r}")
    return v


def check_seed(name: str, value, *, allow_none: bool = True):
    """A seed: None (when allowed) or an integer >= 0 (NumPy's ``SeedSequence`` rule).

    Raises ``TypeError`` for other types and ``ValueError`` for negative integers, both
    naming the parameter.
    """
    if value is None and allow_none:
        return None
    if isinstance(value, np.random.SeedSequence):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        want = "None or an integer >= 0" if allow_none else "an integer >= 0"
        raise TypeError(f"{name} must be {want}, got {value!r}")
    v = int(value)
    if v < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {v}")
    return v


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array; booleans, complex numbers, strings and objects raise
    ``TypeError`` naming ``name`` (``np.asarray(..., float)`` would accept them silently)."""
    try:
        a = value if isinstance(value, np.ndarray) else np.asarray(value)
    except ValueError as exc:  # ragged nested lists
        raise ValueError(f"{name} must be a rectangular array of numbers: {exc}") from None
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be real numbers (float or int), got dtype {a.dtype} ({_short(value)})")
    return a.astype(np.float64, copy=False)


def _short(value) -> str:
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."
