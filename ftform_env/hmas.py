"""The HMAS robot model: the high-order multi-agent system (§2.3, eq 1–2).

Each follower is an m-th order integrator chain per planar axis: ``q`` has shape
``(B, N, m, dim)`` with q[..., k, a] the k-th derivative (0-based) of axis a.  The
leader's chain q0(t), u0(t) is analytic.  A formation shifts follower i's first
component by δ_i: the tracking error is q̃_i − q0 with q̃_i = q_i − [δ_i, 0, …, 0].
"""
from __future__ import annotations

import math
from typing import Dict

import numpy as np

from . import kernels as _kernels
from .config import HMASConfig
from .dynamics import hmas_rhs, rk4
from .kernels import CompiledStep
from .robot_model import Capabilities, RobotModel
from .simulation import TeamBatch

__all__ = ["HMAS", "HMASModel", "HMASBatch", "GeneratedHMASModel", "hmas_agent_rhs", "hmas_observation_layout"]


#: the env class docstring (Gymnasium-style), given to the generated env class
ENV_DOC = r"""
## Description

N followers, each an m-th order integrator chain per axis (eq 1), track a leader
chain (eq 2) in formation over a directed graph.  Only pinned followers (b_i > 0)
observe the leader's state q0 and input u0 (Assumption 3 calls u0 unknown, yet the
protocol (9) uses b_i·u0: pinned followers must know it): the leader block is the
pinning term b_i·(q0, u0).  ``leader_access`` (``"broadcast"``, the default, or
``"pinned"``) says whether an unpinned follower holds the leader packet at all;
since its observation shows only b_i·(q0, u0) = 0 either way, the two values give the
same information and differ in ``leader_age`` only (0 or −1 for an unpinned
follower).  Bounded disturbances d_i (Assumption 2) act on the last derivative.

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
| leader_age   | age of the held leader message in steps; unpinned: 0 under broadcast access, −1 (none) under pinned access |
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
``render_mode``, ``leader_access`` ("broadcast" | "pinned"), ``num_threads`` and the
condition options above.  Unknown arguments raise ``TypeError``; numeric
arguments are bounded as in the WMR env (``ftform_env.config.LIMITS``).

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


def hmas_observation_layout(order: int, dim: int, max_in_degree: int, message_dim: int) -> Dict[str, slice]:
    """Named slices; a neighbour slot is [q̃_j (m·dim), message, a_ij, age]."""
    layout, pos = {}, 0
    for name, size in (("own", order * dim), ("leader", order * dim), ("leader_input", dim), ("pinned", 1), ("leader_age", 1)):
        layout[name] = slice(pos, pos + size)
        pos += size
    per = order * dim + message_dim + 2
    layout["neighbors"] = slice(pos, pos + max_in_degree * per)
    layout["neighbor_size"] = per  # type: ignore[assignment]
    layout["size"] = pos + max_in_degree * per  # type: ignore[assignment]
    return layout


class HMASModel(RobotModel):
    """The paper's high-order integrator MAS (eq 1) behind an analytic leader (eq 2).

    State on the core: ``q`` (B, N, m, dim); ``shift`` (N, m, dim) holds the slots δ_i in
    its first derivative.  The input u (dim,) drives the m-th derivative.
    """

    name = "hmas"
    title = "HMAS"
    config_cls = HMASConfig
    summary = "high-order integrator chains (eq 1-2) tracking a leader in formation over a directed graph"
    realistic_summary = ("the HMAS team with scenario='qbot_realistic': delayed lossy links, switching graph, "
                         "lag, saturation, noise, mismatch")
    core_methods = ("leader_state", "formation_error")
    env_doc = ENV_DOC
    compiled = CompiledStep("hmas_step", "hmas_observe", ("q",))
    # positions and derivatives are O(1) by construction (init_spread = 1): no observation scales
    capabilities = Capabilities(laws=("fixed-time", "linear"))

    def input_dim(self, config) -> int:
        return int(config.dim)

    def input_names(self, config):
        # HMAS units are abstract: u drives the order-th derivative of each axis
        return tuple(f"u{a}: derivative {int(config.order)} of axis {a}" for a in range(int(config.dim)))

    def default_options(self, options):
        """``message_dim`` of the relay of the leader estimate its fixed-time law sends
        (q̂0: order·dim, û0: dim, a hop count), unless ``options`` set it."""
        if "message_dim" in options:
            return {}
        order, dim = int(options.get("order", 3)), int(options.get("dim", 2))
        return {"message_dim": (order + 1) * dim + 1}

    def setup(self, core) -> None:
        c = core.config
        core.m, core.dim = c.order, c.dim
        core.reference = c.reference
        core.disturbance = c.disturbance
        core.shift = np.zeros((core.n, core.m, core.dim))
        core.shift[:, 0, :] = c.offsets
        core.layout = hmas_observation_layout(core.m, core.dim, core.K, core.message_dim)
        core.obs_dim = core.layout["size"]
        core.q = np.zeros((core.batch, core.n, core.m, core.dim))
        core.packet_dim = core.m * core.dim + core.message_dim
        core.leader_packet_dim = core.m * core.dim + core.dim
        core.measured_components = core.m * core.dim
        core.own_dim = core.m * core.dim
        core.dist_channels = core.dim

    def sensing_vectors(self, core):
        noise, bias = core.config.sensing.vectors(core.m)  # per derivative order
        return np.repeat(noise, core.dim), np.repeat(bias, core.dim)

    def input_scale(self, core):
        return np.full(core.dim, core.config.max_input)

    def realistic_plant(self, config, qbot):
        from .conditions import ActuatorConfig, SensingConfig

        # HMAS units are abstract: noise of 0.2 % of the sinusoid amplitude on q, ×5 per order.
        return dict(actuators=ActuatorConfig(lag=qbot["lag"], saturation=20.0),
                    sensing=SensingConfig(noise_std=tuple(2e-3 * 5.0**k for k in range(config.order)), bias_std=0.0))

    def initial_state(self, core, rng: np.random.Generator) -> np.ndarray:
        """q_i,1 = q0,1(0) + δ_i + U(±init_spread) per axis; higher derivatives at rest."""
        q0, _ = core.reference.evaluate(np.zeros(1), core.m, core.dim)
        q = np.zeros((core.n, core.m, core.dim))
        q[:, 0, :] = q0[0, 0] + core.shift[:, 0, :] + rng.uniform(-1, 1, size=(core.n, core.dim)) * core.config.init_spread
        return q

    def reset(self, core, ids, streams, initial_states):
        for j, (b, st) in enumerate(zip(ids, streams)):
            s = self.initial_state(core, st.init) if initial_states is None or initial_states[j] is None else initial_states[j]
            core.q[b] = np.asarray(s, dtype=np.float64).reshape(core.n, core.m, core.dim)
            core.draw_disturbance(b, st.disturbance, core.dim)

    def leader_state(self, core, t=None):
        """The leader's chain q0 (B, m, dim) and input u0 (B, dim) at ``t`` (default: now)."""
        return core.reference.evaluate(core.t if t is None else t, core.m, core.dim)

    def integrate(self, core, u):
        def rhs(t, y):
            return (hmas_rhs(y[0], u, core.disturbance_at(t)),)

        h = core.config.dt / core.config.substeps
        (q,) = rk4(rhs, core.t, (core.q,), h, core.config.substeps)
        return self._keep_finite(core, q)

    def _keep_finite(self, core, q):
        """Divergence check of the new state ``q``; a diverged team keeps its last state."""
        q0, _ = self.leader_state(core, core.t + core.config.dt)
        err = (q - core.shift)[:, :, 0, :] - q0[:, None, 0, :]
        bad = ~np.isfinite(q).all(axis=(1, 2, 3))
        bad |= (np.einsum("bna,bna->bn", err, err) > core.config.divergence_radius**2).any(axis=1)
        keep = ~bad
        core.q[keep] = q[keep]
        return bad

    def formation_error(self, core) -> np.ndarray:
        """q̃_i − q0, (B, N, m, dim)."""
        q0, _ = self.leader_state(core)
        return core.q - core.shift - q0[:, None]

    def cost(self, core, u_norm):
        c = core.config
        e = self.formation_error(core)
        pos = np.linalg.norm(e[:, :, 0, :], axis=-1)
        der = np.linalg.norm(e[:, :, 1:, :].reshape(core.batch, core.n, -1), axis=-1)
        return c.w_position * pos + c.w_derivatives * der + c.w_effort * np.einsum("bnk,bnk->bn", u_norm, u_norm)

    def leader_packet(self, core) -> np.ndarray:
        """The leader's broadcast [q0 (m·dim), u0 (dim)], (B, 1, ·)."""
        q0, u0 = self.leader_state(core)
        return np.concatenate([q0.reshape(core.batch, -1), u0], axis=-1)[:, None, :]

    def own_block(self, core, leader_received):
        """Measured q̃_i = q_i − [δ_i, 0, …], flattened (B, N, m·dim)."""
        b, n = core.batch, core.n
        return core.measure((core.q - core.shift).reshape(b, n, -1))

    def observe(self, core):
        b, n = core.batch, core.n
        _, _, _, pin = core.current_graph()
        lead = core.leader_received * pin[..., None]  # the pinning term b_i·(q0, u0): zero where unpinned
        age = core.leader_age if core.pinned_access else core.leader_channel.age * (pin > 0)
        nb = core.neighbor_slots().reshape(b, n, -1)
        return np.concatenate([core._own, lead, pin[..., None], age[..., None], nb], axis=-1)

    def infos(self, core, diverged, rewards):
        b = core.batch
        e = self.formation_error(core)
        return {
            "tracking_error": e[:, :, 0, :].copy(),
            "formation_error": e.reshape(b, core.n, -1),
            "disturbance": core.disturbance_at(core.t),
            "commanded_input": core.commanded.copy(),
            "applied_input": core.applied.copy(),
            "diverged": np.broadcast_to(diverged[:, None], (b, core.n)).astype(np.float64),
            "team_reward": np.broadcast_to(rewards.mean(axis=1, keepdims=True), (b, core.n)).copy(),
        }

    def state(self, core):
        q0, u0 = self.leader_state(core)
        b = core.batch
        return np.concatenate([core.q.reshape(b, -1), q0.reshape(b, -1), u0, core.t[:, None]], axis=1)

    def render_geometry(self, core, team=0):
        # the plane of the first two position axes (a one-dimensional team on the x axis)
        def plane(a):
            out = np.zeros(a.shape[:-1] + (2,))
            k = min(2, a.shape[-1])
            out[..., :k] = a[..., :k]
            return out

        q0, _ = self.leader_state(core)
        b = int(team)
        lead = plane(q0[b, 0, :])
        return dict(positions=plane(core.q[b, :, 0, :]), headings=None, leader=lead, leader_heading=None,
                    slots=lead[None] + plane(core.shift[:, 0, :]))

    def control_spec_fields(self, core):
        return dict(order=int(core.m), dim=int(core.dim))

    # ------------------------------------------------------------------ compiled path
    def info_widths(self, core):
        return (core.dim, core.m * core.dim, core.dim, core.dim, core.dim, 0, 0)

    def generic_reference_width(self, core):
        return (core.m + 1) * core.dim

    def kernel_params(self, core, fp, ip):
        from .references import SinusoidReference, StaticReference

        K, c = _kernels, core.config
        m, dim = core.m, core.dim
        fp[K.FP_W0], fp[K.FP_W1], fp[K.FP_W2] = c.w_position, c.w_derivatives, c.w_effort
        ip[K.IP_ORDER], ip[K.IP_DIM] = m, dim
        ip[K.IP_OFF_OFFS] = len(fp)
        fp += core.shift.reshape(-1).tolist()
        ip[K.IP_OFF_REF] = len(fp)
        ref, kind = core.reference, type(core.reference)
        if kind is SinusoidReference:
            # the factors of SinusoidReference.evaluate, formed as it forms them
            w = ref.frequency
            k = np.arange(m + 1)
            ip[K.IP_REF] = K.REF_SINUSOID
            fp += [w] + (ref.amplitude * (w ** k)).tolist() + (k * (math.pi / 2)).tolist()
            fp += ((np.arange(dim) % 2) * (math.pi / 2)).tolist()
        elif kind is StaticReference:
            ip[K.IP_REF] = K.REF_STATIC
        else:
            ip[K.IP_REF] = K.REF_GENERIC

    def fill_generic_reference(self, core, times, t_new):
        q0, u0 = core.reference.evaluate(t_new, core.m, core.dim)
        md = core.m * core.dim
        core._krpar[:, :md] = q0.reshape(core.batch, md)
        core._krpar[:, md:] = u0


def hmas_agent_rhs(x, u, d, out):
    """Eq (1) for one agent's flattened state x = q (m·dim,): q̇_k = q_{k+1}, q̇_m = u + d
    (or, component-major, for every agent at once)."""
    dim = u.shape[0]
    S = x.shape[0]
    for k in range(S - dim):
        out[k] = x[k + dim]
    for a in range(dim):
        out[S - dim + a] = u[a] + d[a]


class GeneratedHMASModel(HMASModel):
    """The HMAS with the integrator generated from :func:`hmas_agent_rhs`
    (:mod:`ftform_env.kernel_factory`) and the rest of the step in NumPy, instead of the
    hand-written step kernel: the measured comparison of the two
    (``benchmarks/bench_kernel_factory.py``).  Not registered; build cores with
    ``TeamBatch(GeneratedHMASModel(), HMASConfig(...), batch)``."""

    compiled = None
    agent_rhs = staticmethod(hmas_agent_rhs)

    def integrate(self, core, u):
        B, N = core.batch, core.n
        q = core.integrate_agents(core.q.reshape(B, N, -1), u, self.agent_rhs).reshape(core.q.shape)
        return self._keep_finite(core, q)


#: the registered HMAS model
HMAS = HMASModel()


def HMASBatch(config: HMASConfig, batch: int = 1) -> TeamBatch:
    """B teams of the HMAS model: ``TeamBatch(HMAS, config, batch)``."""
    return TeamBatch(HMAS, config, batch)
