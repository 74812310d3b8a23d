"""Counter-based random numbers: value = hash(key, step, lane).

Per-step randomness (link delays and losses, sensor noise) must be reproducible per
team seed *and* drawn for a whole batch without a Python loop over teams.  A stateful
``Generator`` per team would need that loop; hashing (team key, step, lane) with
SplitMix64 gives independent uniforms for all teams in one vectorised call, and the
same numbers for a team whatever batch it runs in.
"""
from __future__ import annotations

import numpy as np

__all__ = ["uniform", "normal"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(k) for k in (30, 27, 31, 11))


def _mix(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def _bits(key: np.ndarray, step: np.ndarray, lanes: int) -> np.ndarray:
    """(B,) keys, (B,) steps → (B, lanes) uint64."""
    with np.errstate(over="ignore"):
        base = _mix(key.astype(np.uint64) ^ (step.astype(np.uint64) * _GOLDEN))
        lane = np.arange(1, lanes + 1, dtype=np.uint64) * _GOLDEN
        return _mix(base[:, None] + lane[None, :])


def uniform(key: np.ndarray, step: np.ndarray, lanes: int) -> np.ndarray:
    """Uniforms in [0, 1), shape (B, lanes), 53-bit resolution."""
    return (_bits(key, step, lanes) >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def normal(key: np.ndarray, step: np.ndarray, lanes: int) -> np.ndarray:
    """Standard normals (Box–Muller), shape (B, lanes)."""
    u = uniform(key, step, 2 * lanes)
    u1, u2 = 1.0 - u[:, :lanes], u[:, lanes:]
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
