"""Compiled RK4 integrators generated from a robot model's per-agent right-hand side.

A model that declares ``agent_rhs`` (a plain Python function, compiled here with
``numba.njit``) gets its follower state integrated by a generic compiled kernel instead
of the NumPy ``ftform_env.dynamics.rk4``: one loop over the B·N agents, each through the
``substeps`` classical RK4 steps of the control period with the input held (zero-order
hold).  The arithmetic is the NumPy integrator's, operation by operation, so the two agree
to rounding (``tests/ftform_env/test_kernel_factory.py`` checks 1e-12).

``agent_rhs(x, u, d, p, out)`` writes ẋ of one agent into ``out``; ``x`` (S,), ``u`` (I,),
``d`` (C,), ``p`` (the model's parameter vector, ``RobotModel.parameters(config)``) and
``out`` (S,) are float64 vectors.  A right-hand side without parameters may omit ``p``
(``agent_rhs(x, u, d, out)``).  The disturbance at the stage times of
the step comes from the core (``TeamBatch.disturbance_stages``), so any disturbance model
works.  Only public numba APIs are used (``numba.njit`` and a dispatcher argument).
"""
from __future__ import annotations

import inspect
from typing import Callable, Dict

__all__ = ["compiled_rk4", "takes_parameters"]

_KERNELS: Dict[Callable, Callable] = {}
_RK4 = None


def _generic_rk4():
    """The generic kernel, specialised by numba on the type of the ``rhs`` it is given."""
    global _RK4
    if _RK4 is None:
        import numpy as np
        from numba import njit

        @njit(nogil=True)
        def rk4(rhs, x, u, dst, p, h, substeps, out):
            B, N, S = x.shape
            y0 = np.empty(S)
            y = np.empty(S)
            k1 = np.empty(S)
            k2 = np.empty(S)
            k3 = np.empty(S)
            k4 = np.empty(S)
            hh = 0.5 * h
            h6 = h / 6.0
            for b in range(B):
                for i in range(N):
                    ub = u[b, i]
                    for c in range(S):
                        y0[c] = x[b, i, c]
                    for s in range(substeps):
                        j = 2 * s
                        rhs(y0, ub, dst[j, b, i], p, k1)
                        for c in range(S):
                            y[c] = y0[c] + hh * k1[c]
                        rhs(y, ub, dst[j + 1, b, i], p, k2)
                        for c in range(S):
                            y[c] = y0[c] + hh * k2[c]
                        rhs(y, ub, dst[j + 1, b, i], p, k3)
                        for c in range(S):
                            y[c] = y0[c] + h * k3[c]
                        rhs(y, ub, dst[j + 2, b, i], p, k4)
                        for c in range(S):
                            y0[c] = y0[c] + h6 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
                    for c in range(S):
                        out[b, i, c] = y0[c]

        _RK4 = rk4
    return _RK4


def takes_parameters(agent_rhs: Callable) -> bool:
    """Whether ``agent_rhs`` has the parameter slot (``(x, u, d, p, out)``, five arguments)."""
    n = len(inspect.signature(getattr(agent_rhs, "py_func", agent_rhs)).parameters)
    if n not in (4, 5):
        raise TypeError(f"agent_rhs must take (x, u, d, out) or (x, u, d, p, out), got {n} arguments: {agent_rhs!r}")
    return n == 5


def compiled_rk4(agent_rhs: Callable) -> Callable:
    """The compiled integrator of ``agent_rhs`` (compiled once per function).

    Parameters
    ----------
    agent_rhs : callable
        ``agent_rhs(x, u, d, p, out)`` (or ``(x, u, d, out)``) for one agent, in the
        subset of Python numba compiles.

    Returns
    -------
    callable
        ``integrate(x (B, N, S), u (B, N, I), dst (2·substeps + 1, B, N, C), p (P,), h,
        substeps, out (B, N, S))``: ``out`` receives the state after ``substeps`` RK4 steps of size
        ``h``; ``dst[k]`` is the disturbance at the k-th distinct stage time
        t, t + h/2, t + h, t + 3h/2, ….
    """
    agent_rhs = getattr(agent_rhs, "__func__", agent_rhs)  # a method's function, not a fresh bound method
    fn = _KERNELS.get(agent_rhs)
    if fn is None:
        from numba import njit

        if takes_parameters(agent_rhs):
            rhs = njit(inline="always")(agent_rhs)
        else:
            inner = njit(inline="always")(agent_rhs)

            @njit(inline="always")
            def rhs(x, u, d, p, out):
                inner(x, u, d, out)

        rk4 = _generic_rk4()

        def fn(x, u, dst, p, h, substeps, out):
            rk4(rhs, x, u, dst, p, h, substeps, out)

        _KERNELS[agent_rhs] = fn
    return fn
