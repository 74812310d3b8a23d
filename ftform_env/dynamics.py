"""Right-hand sides of the models and the fixed-step RK4 integrator, batch-first.

* WMR follower, eq (14): state ``(B, N, 5)`` = [x, y, θ, ω, v],
  ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω, ω̇ = u1 + d1, v̇ = u2 + d2.
* Virtual leader, eq (15): pose ``(B, 3)`` = [x0, y0, θ0] driven by ω0(t), v0(t).
* HMAS follower, eq (1): state ``(B, N, m, dim)``, q̇_k = q_{k+1}, q̇_m = u + d.

The input is held constant over a control period (zero-order hold); the disturbance
and the leader's rates are evaluated at every RK4 stage time.
"""
from __future__ import annotations

from typing import Callable, Tuple

import numpy as np

__all__ = ["wmr_rhs", "leader_rhs", "hmas_rhs", "rk4"]


def wmr_rhs(x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Eq (14) for ``x`` of shape (..., 5), ``u`` and ``d`` of shape (..., 2)."""
    th, w, v = x[..., 2], x[..., 3], x[..., 4]
    return np.stack(
        [v * np.cos(th), v * np.sin(th), w, u[..., 0] + d[..., 0], u[..., 1] + d[..., 1]], axis=-1
    )


def leader_rhs(pose: np.ndarray, omega0: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """Eq (15) restricted to the pose; ω0 and v0 are given functions of time."""
    th = pose[..., 2]
    return np.stack([v0 * np.cos(th), v0 * np.sin(th), omega0], axis=-1)


def hmas_rhs(q: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Eq (1) for ``q`` of shape (..., m, dim), ``u`` and ``d`` of shape (..., dim)."""
    dq = np.empty_like(q)
    dq[..., :-1, :] = q[..., 1:, :]
    dq[..., -1, :] = u + d
    return dq


def rk4(f: Callable, t: np.ndarray, y: Tuple[np.ndarray, ...], h: float, substeps: int):
    """Integrate ``ẏ = f(t, y)`` over ``substeps`` classical RK4 steps of size ``h``.

    ``y`` is a tuple of arrays (e.g. followers and leader) so that coupled parts share
    the same stage times; ``t`` has shape (B,).
    """
    for _ in range(substeps):
        k1 = f(t, y)
        k2 = f(t + 0.5 * h, tuple(a + 0.5 * h * k for a, k in zip(y, k1)))
        k3 = f(t + 0.5 * h, tuple(a + 0.5 * h * k for a, k in zip(y, k2)))
        k4 = f(t + h, tuple(a + h * k for a, k in zip(y, k3)))
        y = tuple(a + (h / 6.0) * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(y, k1, k2, k3, k4))
        t = t + h
    return y
