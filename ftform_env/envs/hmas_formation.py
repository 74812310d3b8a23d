"""The high-order integrator multi-agent system (§2.3, eq 1–2) as a PettingZoo env."""
from __future__ import annotations

import numpy as np

from ..config import HMASConfig
from ..hmas import HMASBatch
from .parallel import FormationParallelEnv

__all__ = ["HMASFormationEnv"]


class HMASFormationEnv(FormationParallelEnv):
    r"""
    ## Description

    N followers, each an m-th order integrator chain per axis (eq 1), track a leader
    chain (eq 2) in formation over a directed graph.  Only pinned followers (b_i = 1)
    observe the leader's state q0 and input u0 (Assumption 3 calls u0 unknown, yet the
    protocol (9) uses b_i·u0: pinned followers must know it).  Bounded disturbances d_i
    (Assumption 2) act on the last derivative.

    ## Action space

    ``Box(-1, 1, (dim + message_dim,), float32)``: u_i per axis scaled by ``max_input``
    (50), then a message to out-neighbours (see the WMR env).

    ## Observation space

    ``Box(-inf, inf, (2·m·dim + dim + 2 + K·(m·dim + message_dim + 2),), float32)``.

    | Slice        | Component                                              |
    |--------------|--------------------------------------------------------|
    | own          | measured q̃_i = q_i − [δ_i, 0, …]: m derivatives × dim axes (row-major (m, dim)) |
    | leader       | q0 (m × dim) as last received, times b_i (zero for unpinned followers) |
    | leader_input | u0 (dim), times b_i                                    |
    | pinned       | b_i of the current graph                               |
    | leader_age   | age of the held leader message in steps (0 if unpinned) |
    | neighbor k   | in-neighbour j's q̃_j (m·dim), its last message, a_ij, age (steps) |

    Non-ideal conditions (``scenario``, ``links``, ``leader_link``, ``switching``,
    ``actuators``, ``sensing``, ``mismatch``) work as in the WMR env (no wheel limit;
    ``sensing`` gives one σ per derivative order); ``scenario="qbot_realistic"`` is
    also the id ``ftform/HMASFormationRealistic-v0``.  See ``docs/conditions.md``.

    ## Rewards

    r_i = −(w_position·‖q̃_i,1 − q0,1‖ + w_derivatives·‖q̃_i,2..m − q0,2..m‖ + w_effort·‖a_i‖²).

    ## Starting state

    q_i,1 = q0,1(0) + δ_i + U(±init_spread) per axis, higher derivatives zero;
    ``reset(options={"initial_state": (N, m, dim)})`` sets it explicitly.

    ## Episode end

    Truncation after ``max_cycles``; termination (``diverged``) if the state is
    non-finite or a position error exceeds ``divergence_radius`` (1e9).

    ## Arguments

    ``order`` m (3), ``dim`` (2), ``reference`` ("sinusoid" | "static" | HMASReference),
    ``disturbance`` (as the WMR env, amplitude ``disturbance_amplitude`` 0.5),
    ``max_input`` (50), ``init_spread`` (1), weights ``w_position``, ``w_derivatives``,
    ``w_effort``, and the common ``topology``, ``n_followers``, ``graph_seed``,
    ``formation``, ``formation_scale``, ``dt``, ``substeps``, ``max_cycles``,
    ``message_dim``, ``message_bound``, ``team_reward``, ``divergence_radius``,
    ``render_mode``, ``num_threads`` and the condition options above.  Unknown arguments
    raise ``TypeError``; numeric arguments are bounded as in the WMR env
    (``ftform_env.config.LIMITS``).

    ## Threads

    ``num_threads`` (None | integer 1 … 256, default None): threads of the compiled
    step, as in the WMR env (None: ``FTFORM_NUM_THREADS``, else ``auto`` = every CPU
    from 2048 agents B·N on, serial below; results bit-identical for every count).

    ## Reset and step

    As the WMR env: ``reset(seed=None | int >= 0, options=None | dict)`` warns once about
    an unknown reset option and ignores it; ``reset(options={"initial_state": (N, m,
    dim)})`` and ``{"disturbance_seed": s}`` are checked; actions must be real numbers.

    ## Rendering

    As the WMR env, in the plane of the first two position axes (a one-dimensional team
    is drawn on the x axis) and with the leader as a disk.
    """

    metadata = {"name": "hmas_formation_v0", "render_modes": ["human", "rgb_array"], "render_fps": 30, "is_parallelizable": True}
    config_cls = HMASConfig
    batch_cls = HMASBatch

    def _plane(self, a):
        out = np.zeros(a.shape[:-1] + (2,))
        k = min(2, a.shape[-1])
        out[..., :k] = a[..., :k]
        return out

    def _render_points(self):
        c = self.core
        q0, _ = c.leader_state()
        return np.concatenate([self._plane(c.q[0, :, 0, :]), self._plane(q0[0, None, 0, :])], axis=0)

    def _frame(self):
        from ..render import render_formation

        c = self.core
        pts = self._render_points()
        trail = np.asarray(self._trail)
        return render_formation(
            positions=pts[:-1], headings=None, leader=pts[-1], leader_heading=None,
            slots=pts[-1][None] + self._plane(c.shift[:, 0, :]), edges=c.topology.edges, pinned=c.topology.pinned,
            trails=trail[:, :-1] if len(trail) > 1 else None, leader_trail=trail[:, -1] if len(trail) > 1 else None,
        )
