"""Small helpers shared by the typed configurations: reject unknown options, check numbers."""
from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, Mapping


def build_dataclass(cls, options: Mapping[str, Any], what: str):
    """Construct ``cls(**options)`` but reject unknown keys with a helpful message.

    A typo in an option name (``max_cycle=``) must not silently fall back to the default.
    """
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in options if k not in names]
    if unknown:
        hints = []
        for k in unknown:
            close = difflib.get_close_matches(k, sorted(names), n=1)
            hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise TypeError(
            f"unknown {what} option(s): {', '.join(hints)}; valid options: {', '.join(sorted(names))}"
        )
    return cls(**options)


def positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def positive_int(name: str, value: int, *, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int,)) and not (
        hasattr(value, "__index__")
    ):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return v
