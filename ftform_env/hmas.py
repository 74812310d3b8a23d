"""Batch-first simulation of the high-order multi-agent system (§2.3, eq 1–2).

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
from .simulation import TeamBatch

__all__ = ["HMASBatch", "hmas_observation_layout"]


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


class HMASBatch(TeamBatch):
    def __init__(self, config: HMASConfig, batch: int = 1):
        self.input_dim = config.dim
        super().__init__(config, batch)
        self.m, self.dim = config.order, config.dim
        self.reference = config.reference
        self.disturbance = config.disturbance
        self.shift = np.zeros((self.n, self.m, self.dim))
        self.shift[:, 0, :] = config.offsets
        self.layout = hmas_observation_layout(self.m, self.dim, self.K, self.message_dim)
        self.obs_dim = self.layout["size"]
        self.q = np.zeros((self.batch, self.n, self.m, self.dim))
        self._dist = None
        self.packet_dim = self.m * self.dim + self.message_dim
        self.leader_packet_dim = self.m * self.dim + self.dim
        self.measured_components = self.m * self.dim
        self._own_dim = self.m * self.dim
        self._dist_channels = self.dim
        self._setup_conditions()

    def _sensing_vectors(self):
        noise, bias = self.config.sensing.vectors(self.m)  # per derivative order
        return np.repeat(noise, self.dim), np.repeat(bias, self.dim)

    def input_scale(self):
        return np.full(self.dim, self.config.max_input)

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """q_i,1 = q0,1(0) + δ_i + U(±init_spread) per axis; higher derivatives at rest."""
        q0, _ = self.reference.evaluate(np.zeros(1), self.m, self.dim)
        q = np.zeros((self.n, self.m, self.dim))
        q[:, 0, :] = q0[0, 0] + self.shift[:, 0, :] + rng.uniform(-1, 1, size=(self.n, self.dim)) * self.config.init_spread
        return q

    def _reset_model(self, ids, streams, initial_states):
        for j, (b, st) in enumerate(zip(ids, streams)):
            s = self.initial_state(st.init) if initial_states is None or initial_states[j] is None else initial_states[j]
            self.q[b] = np.asarray(s, dtype=np.float64).reshape(self.n, self.m, self.dim)
            self._draw_disturbance(b, st.disturbance, self.dim)

    def leader_state(self, t=None):
        return self.reference.evaluate(self.t if t is None else t, self.m, self.dim)

    def _rhs(self, t, y):
        return (hmas_rhs(y[0], self._u, self.disturbance_at(t)),)

    def _integrate(self, u):
        self._u = u
        h = self.config.dt / self.config.substeps
        (q,) = rk4(self._rhs, self.t, (self.q,), h, self.config.substeps)
        q0, _ = self.leader_state(self.t + self.config.dt)
        err = (q - self.shift)[:, :, 0, :] - q0[:, None, 0, :]
        bad = ~np.isfinite(q).all(axis=(1, 2, 3))
        bad |= (np.einsum("bna,bna->bn", err, err) > self.config.divergence_radius**2).any(axis=1)
        keep = ~bad
        self.q[keep] = q[keep]
        return bad

    def formation_error(self) -> np.ndarray:
        """q̃_i − q0, (B, N, m, dim)."""
        q0, _ = self.leader_state()
        return self.q - self.shift - q0[:, None]

    def _cost(self, u_norm):
        c = self.config
        e = self.formation_error()
        pos = np.linalg.norm(e[:, :, 0, :], axis=-1)
        der = np.linalg.norm(e[:, :, 1:, :].reshape(self.batch, self.n, -1), axis=-1)
        return c.w_position * pos + c.w_derivatives * der + c.w_effort * np.einsum("bnk,bnk->bn", u_norm, u_norm)

    def leader_packet(self) -> np.ndarray:
        """The leader's broadcast [q0 (m·dim), u0 (dim)], (B, 1, ·)."""
        q0, u0 = self.leader_state()
        return np.concatenate([q0.reshape(self.batch, -1), u0], axis=-1)[:, None, :]

    def own_block(self, leader_received):
        """Measured q̃_i = q_i − [δ_i, 0, …], flattened (B, N, m·dim)."""
        b, n = self.batch, self.n
        return self.measure((self.q - self.shift).reshape(b, n, -1))

    def _observe(self):
        b, n = self.batch, self.n
        _, _, _, pin = self.current_graph()
        lead = self.leader_received * pin[..., None]  # only pinned followers hear the leader
        age = self.leader_channel.age * (pin > 0)
        nb = self.neighbor_slots().reshape(b, n, -1)
        return np.concatenate([self._own, lead, pin[..., None], age[..., None], nb], axis=-1)

    def infos(self, diverged, rewards):
        b = self.batch
        e = self.formation_error()
        return {
            "tracking_error": e[:, :, 0, :].copy(),
            "formation_error": e.reshape(b, self.n, -1),
            "disturbance": self.disturbance_at(self.t),
            "commanded_input": self.commanded.copy(),
            "applied_input": self.applied.copy(),
            "diverged": np.broadcast_to(diverged[:, None], (b, self.n)).astype(np.float64),
            "team_reward": np.broadcast_to(rewards.mean(axis=1, keepdims=True), (b, self.n)).copy(),
        }

    # ------------------------------------------------------------------ compiled path
    _kernel_names = ("hmas_step", "hmas_observe")

    _kernel_state_names = ("q",)

    def _info_widths(self):
        return (self.dim, self.m * self.dim, self.dim, self.dim, self.dim, 0, 0)

    def _generic_reference_width(self):
        return (self.m + 1) * self.dim

    def _kernel_model_params(self, fp, ip):
        from .references import SinusoidReference, StaticReference

        K, c = _kernels, self.config
        m, dim = self.m, self.dim
        fp[K.FP_W0], fp[K.FP_W1], fp[K.FP_W2] = c.w_position, c.w_derivatives, c.w_effort
        ip[K.IP_ORDER], ip[K.IP_DIM] = m, dim
        ip[K.IP_OFF_OFFS] = len(fp)
        fp += self.shift.reshape(-1).tolist()
        ip[K.IP_OFF_REF] = len(fp)
        ref, kind = self.reference, type(self.reference)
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

    def _fill_generic_reference(self, times, t_new):
        q0, u0 = self.reference.evaluate(t_new, self.m, self.dim)
        md = self.m * self.dim
        self._krpar[:, :md] = q0.reshape(self.batch, md)
        self._krpar[:, md:] = u0

    def state(self):
        q0, u0 = self.leader_state()
        b = self.batch
        return np.concatenate([self.q.reshape(b, -1), q0.reshape(b, -1), u0, self.t[:, None]], axis=1)
