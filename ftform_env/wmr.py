"""Batch-first simulation of a team of disturbed WMRs tracking a virtual leader (§4).

State per team: followers ``(N, 5)`` = [x, y, θ, ω, v] (eq 14), leader pose
``(3,)`` = [x0, y0, θ0] (eq 15) with ω0(t), v0(t) from the reference.  Follower i's
desired slot is the leader translated by δ_i (eq 16): p_i* = p0 + δ_i, heading θ0.
"""
from __future__ import annotations

import math
from typing import Dict

import numpy as np

from . import kernels as _kernels
from .config import WMRConfig
from .dynamics import leader_rhs, rk4, wmr_rhs
from .simulation import TeamBatch

__all__ = ["WMRBatch", "wrap", "wmr_observation_layout"]

STATE_DIM = 5
REF_KEYS = ("omega0", "domega0", "ddomega0", "v0", "dv0")


def wrap(a: np.ndarray) -> np.ndarray:
    """Angle to [−π, π)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def wmr_observation_layout(max_in_degree: int, message_dim: int) -> Dict[str, slice]:
    """Named slices of one agent's observation vector (see the env docstring).
    A neighbour slot is [block (5), message (message_dim), a_ij, age]."""
    layout, pos = {}, 0
    for name, size in (("own", 5), ("reference", 7), ("pinned", 1), ("leader_age", 1)):
        layout[name] = slice(pos, pos + size)
        pos += size
    per = 5 + message_dim + 2
    layout["neighbors"] = slice(pos, pos + max_in_degree * per)
    layout["neighbor_size"] = per  # type: ignore[assignment]
    layout["size"] = pos + max_in_degree * per  # type: ignore[assignment]
    return layout


class WMRBatch(TeamBatch):
    input_dim = 2

    def __init__(self, config: WMRConfig, batch: int = 1):
        super().__init__(config, batch)
        self.reference = config.reference
        self.disturbance = config.disturbance
        self.offsets = np.asarray(config.offsets, dtype=np.float64)  # (N, 2)
        self.layout = wmr_observation_layout(self.K, self.message_dim)
        self.obs_dim = self.layout["size"]
        self.x = np.zeros((self.batch, self.n, STATE_DIM))
        self.leader = np.tile(np.asarray(self.reference.start_pose, dtype=np.float64), (self.batch, 1))
        self._dist = None  # disturbance realisation, dict of (B, N, 2, ...) arrays
        self._scale = np.array([config.max_angular_accel, config.max_linear_accel])
        self.packet_dim = 5 + self.message_dim
        self.leader_packet_dim = 8
        self.measured_components = STATE_DIM
        act = config.actuators
        self._wheel = None if act.max_wheel_speed is None else (act.max_wheel_speed, act.wheel_base / 2)
        self._setup_conditions()

    def input_scale(self):
        return self._scale

    # ------------------------------------------------------------------ reset
    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """Followers near their slots at t = 0 (an irregular polygon): position offset
        uniform in a disk of radius ``init_position_spread``, heading θ0 + U(±spread),
        at rest (ω = v = 0)."""
        c = self.config
        x0, y0, th0 = self.reference.start_pose
        r = c.init_position_spread * np.sqrt(rng.uniform(size=self.n))
        phi = rng.uniform(0, 2 * np.pi, size=self.n)
        s = np.zeros((self.n, STATE_DIM))
        s[:, 0] = x0 + self.offsets[:, 0] + r * np.cos(phi)
        s[:, 1] = y0 + self.offsets[:, 1] + r * np.sin(phi)
        s[:, 2] = th0 + rng.uniform(-c.init_heading_spread, c.init_heading_spread, size=self.n)
        return s

    def _reset_model(self, ids, streams, initial_states):
        for j, (b, st) in enumerate(zip(ids, streams)):
            s = self.initial_state(st.init) if initial_states is None or initial_states[j] is None else initial_states[j]
            self.x[b] = s
            self._draw_disturbance(b, st.disturbance, 2)
        self.leader[ids] = np.asarray(self.reference.start_pose, dtype=np.float64)

    # ------------------------------------------------------------------ dynamics
    def reference_rates(self, t=None) -> Dict[str, np.ndarray]:
        return self.reference.rates(self.t if t is None else t)

    def _rhs(self, t, y):
        x, lead = y
        r = self.reference.rates(t)
        return wmr_rhs(x, self._u, self.disturbance_at(t)), leader_rhs(lead, r["omega0"], r["v0"])

    def _integrate(self, u):
        self._u = u
        h = self.config.dt / self.config.substeps
        x, lead = rk4(self._rhs, self.t, (self.x, self.leader), h, self.config.substeps)
        if self._wheel is not None:
            x = self._limit_wheel_speeds(x)
        p_err = x[..., :2] - lead[:, None, :2] - self.offsets
        bad = ~np.isfinite(x).all(axis=(1, 2)) | ~np.isfinite(lead).all(axis=1)
        bad |= (np.einsum("bnk,bnk->bn", p_err, p_err) > self.config.divergence_radius**2).any(axis=1)
        # A diverged team keeps its last finite state so no NaN/inf ever reaches a learner.
        keep = ~bad
        self.x[keep] = x[keep]
        self.leader[keep] = lead[keep]
        return bad

    def _limit_wheel_speeds(self, x):
        """Project (ω, v) so that both rim speeds v ± ω·L/2 stay within the limit."""
        vmax, half = self._wheel
        w, v = x[..., 3], x[..., 4]
        right = np.clip(v + w * half, -vmax, vmax)
        left = np.clip(v - w * half, -vmax, vmax)
        x = x.copy()
        x[..., 3] = (right - left) / (2 * half)
        x[..., 4] = (right + left) / 2
        return x

    def wheel_speeds(self) -> np.ndarray:
        """(B, N, 2) rim speeds [right, left] = v ± ω·L/2 with the configured wheel base."""
        half = self.config.actuators.wheel_base / 2
        return np.stack([self.x[..., 4] + self.x[..., 3] * half, self.x[..., 4] - self.x[..., 3] * half], axis=-1)

    # ------------------------------------------------------------------ errors
    def formation_error(self) -> np.ndarray:
        """World-frame slot error P_i = p_i − p0 − δ_i and heading error θ_i − θ0, (B,N,3)."""
        p = self.x[..., :2] - self.leader[:, None, :2] - self.offsets
        th = wrap(self.x[..., 2] - self.leader[:, None, 2])
        return np.concatenate([p, th[..., None]], axis=-1)

    def tracking_error(self) -> np.ndarray:
        """Kanayama errors [x_e, y_e, θ_e] = [R(θ_i)ᵀ(p0 + δ_i − p_i), θ0 − θ_i], (B,N,3)."""
        fe = self.formation_error()
        th = self.x[..., 2]
        c, s = np.cos(th), np.sin(th)
        xe = -(c * fe[..., 0] + s * fe[..., 1])
        ye = -(-s * fe[..., 0] + c * fe[..., 1])
        return np.stack([xe, ye, -fe[..., 2]], axis=-1)

    def _cost(self, u_norm):
        c = self.config
        fe = self.formation_error()
        pos = np.sqrt(np.einsum("bnk,bnk->bn", fe[..., :2], fe[..., :2]))
        return c.w_position * pos + c.w_heading * np.abs(fe[..., 2]) + c.w_effort * np.einsum("bnk,bnk->bn", u_norm, u_norm)

    # ------------------------------------------------------------------ observation
    def leader_packet(self) -> np.ndarray:
        """The host's broadcast [x0, y0, θ0, ω0, ω̇0, ω̈0, v0, v̇0], (B, 1, 8)."""
        r = self.reference_rates()
        return np.concatenate([self.leader, np.stack([r[k] for k in REF_KEYS], axis=-1)], axis=-1)[:, None, :]

    def own_block(self, leader_received: np.ndarray) -> np.ndarray:
        """[P_i, θ_i − θ0, ω_i, v_i] (B,N,5) from the measured pose and the leader
        data the agent holds (equal to the true errors under ideal conditions)."""
        x = self.measure(self.x)
        p = x[..., :2] - leader_received[..., :2] - self.offsets
        th = wrap(x[..., 2] - leader_received[..., 2])
        return np.concatenate([p, th[..., None], x[..., 3:5]], axis=-1)

    def _observe(self):
        L = self.leader_received  # (B, N, 8)
        ref = np.concatenate([np.cos(L[..., 2:3]), np.sin(L[..., 2:3]), L[..., 3:8]], axis=-1)
        _, _, _, b = self.current_graph()
        nb = self.neighbor_slots().reshape(self.batch, self.n, -1)
        return np.concatenate([self._own, ref, b[..., None], self.leader_channel.age[..., None], nb], axis=-1)

    def infos(self, diverged, rewards):
        b = self.batch
        return {
            "tracking_error": self.tracking_error(),
            "formation_error": self.formation_error(),
            "disturbance": self.disturbance_at(self.t),
            "commanded_input": self.commanded.copy(),
            "applied_input": self.applied.copy(),
            "diverged": np.broadcast_to(diverged[:, None], (b, self.n)).astype(np.float64),
            "team_reward": np.broadcast_to(rewards.mean(axis=1, keepdims=True), (b, self.n)).copy(),
        }

    # ------------------------------------------------------------------ compiled path
    _kernel_names = ("wmr_step", "wmr_observe")
    _own_dim = 5
    _dist_channels = 2

    _kernel_state_names = ("x", "leader")

    def _info_widths(self):
        return (3, 3, 2, self.input_dim, self.input_dim, 0, 0)

    def _generic_reference_width(self):
        return 5 * (2 * self.config.substeps + 2)

    def _kernel_model_params(self, fp, ip):
        from .references import CircleReference, StraightReference, VaryingReference

        K, c = _kernels, self.config
        fp[K.FP_W0], fp[K.FP_W1], fp[K.FP_W2] = c.w_position, c.w_heading, c.w_effort
        if self._wheel is not None:
            vmax, half = self._wheel
            ip[K.IP_WHEEL] = 1
            fp[K.FP_VMAX], fp[K.FP_HALF], fp[K.FP_TWOHALF] = vmax, half, 2 * half
        ip[K.IP_OFF_OFFS] = len(fp)
        fp += self.offsets.reshape(-1).tolist()
        ip[K.IP_OFF_REF] = len(fp)
        ref, kind = self.reference, type(self.reference)
        if kind is CircleReference:
            ip[K.IP_REF] = K.REF_CONST
            fp += [float(ref.omega), float(ref.speed)]
        elif kind is StraightReference:
            ip[K.IP_REF] = K.REF_CONST
            fp += [0.0, float(ref.speed)]
        elif kind is VaryingReference:
            ip[K.IP_REF] = K.REF_VARYING
            wa, wf, va, vf = ref.omega_amp, ref.omega_freq, ref.speed_amp, ref.speed_freq
            fp += [ref.omega_mean, wa, wf, ref.speed_mean, va, vf, math.pi / 3, wa * wf, -wa * wf * wf, va * vf]
        else:
            ip[K.IP_REF] = K.REF_GENERIC

    def _fill_generic_reference(self, times, t_new):
        for j, tj in enumerate(times + [t_new]):
            r = self.reference.rates(tj)
            for k, key in enumerate(REF_KEYS):
                self._krpar[:, 5 * j + k] = r[key]

    def state(self) -> np.ndarray:
        """Global state for centralised critics, (B, 5N + 6): followers' [x, y, θ, ω, v]
        (θ wrapped), leader [x0, y0, θ0 (wrapped)], ω0, v0 and t."""
        x = self.x.copy()
        x[..., 2] = wrap(x[..., 2])
        r = self.reference_rates()
        lead = self.leader.copy()
        lead[:, 2] = wrap(lead[:, 2])
        return np.concatenate([x.reshape(self.batch, -1), lead, r["omega0"][:, None], r["v0"][:, None], self.t[:, None]], axis=1)
