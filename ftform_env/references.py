"""Virtual-leader trajectories (eq 2 and eq 15) and formation shapes.

WMR references give the leader's angular rate ω0(t) and speed v0(t) with the analytic
derivatives the controllers of §4 need (ω̇0, ω̈0, v̇0); the leader pose (x0, y0, θ0) is
integrated with the followers by the same RK4 (eq 15).  HMAS references give the whole
chain q0(t) = [q0,1 … q0,m] and u0(t) = q0,1^{(m)} in closed form (eq 2).

All ``evaluate`` methods take ``t`` of shape ``(B,)`` and return arrays with a leading
``B`` axis, so batched envs whose episodes started at different times share one call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Tuple

import numpy as np

from ._validation import positive, real_array

__all__ = [
    "WMRReference",
    "CircleReference",
    "VaryingReference",
    "StraightReference",
    "HMASReference",
    "SinusoidReference",
    "make_wmr_reference",
    "make_hmas_reference",
    "formation_offsets",
]


# --------------------------------------------------------------------------- WMR leader
@dataclass(frozen=True)
class WMRReference:
    """Base class: ω0(t), v0(t) and derivatives; the leader starts at ``start_pose``."""

    start_pose: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rates(self, t: np.ndarray) -> Dict[str, np.ndarray]:
        """Return ``omega0, domega0, ddomega0, v0, dv0`` each of shape ``t.shape``."""
        raise NotImplementedError

    @property
    def omega0_min(self) -> float:
        """Lower bound of |ω0(t)| over all t (0 for a straight line)."""
        raise NotImplementedError

    @property
    def speed_max(self) -> float:
        raise NotImplementedError


@dataclass(frozen=True)
class CircleReference(WMRReference):
    """The experiment's circle (§5): radius 0.4 m, constant speed.

    The speed 0.15 m/s is a realistic QBot 2e cruising speed (its top speed is about
    0.7 m/s), giving ω0 = v0 / r = 0.375 rad/s and one lap in 16.8 s.  The leader starts
    at (r, 0) heading +y, so the circle is centred on the origin (counter-clockwise;
    ``clockwise=True`` flips the sign of ω0).
    """

    radius: float = 0.4
    speed: float = 0.15
    clockwise: bool = False
    start_pose: Tuple[float, float, float] = field(default=None)  # type: ignore[assignment]

    def __post_init__(self):
        positive("CircleReference.radius", self.radius)
        positive("CircleReference.speed", self.speed)
        if self.start_pose is None:
            heading = -math.pi / 2 if self.clockwise else math.pi / 2
            object.__setattr__(self, "start_pose", (float(self.radius), 0.0, heading))

    @property
    def omega(self) -> float:
        return (-1.0 if self.clockwise else 1.0) * self.speed / self.radius

    def rates(self, t):
        t = np.asarray(t, dtype=np.float64)
        z = np.zeros_like(t)
        return {
            "omega0": z + self.omega,
            "domega0": z,
            "ddomega0": z,
            "v0": z + self.speed,
            "dv0": z,
        }

    @property
    def omega0_min(self) -> float:
        return abs(self.omega)

    @property
    def speed_max(self) -> float:
        return self.speed


@dataclass(frozen=True)
class VaryingReference(WMRReference):
    """A leader whose turn rate and speed both vary in time (needed to test (19)).

    ω0(t) = omega_mean + omega_amp·sin(omega_freq·t),
    v0(t) = speed_mean + speed_amp·sin(speed_freq·t + π/3).
    |ω0| stays ≥ omega_mean − omega_amp > 0, as §4's laws (which divide by ω0) require.
    """

    omega_mean: float = 0.4
    omega_amp: float = 0.15
    omega_freq: float = 0.3
    speed_mean: float = 0.15
    speed_amp: float = 0.05
    speed_freq: float = 0.2
    start_pose: Tuple[float, float, float] = (0.4, 0.0, math.pi / 2)

    def __post_init__(self):
        for f in ("omega_amp", "omega_freq", "speed_amp", "speed_freq"):
            positive(f"VaryingReference.{f}", getattr(self, f), allow_zero=True)
        positive("VaryingReference.speed_mean", self.speed_mean)
        if self.speed_amp >= self.speed_mean:
            raise ValueError("VaryingReference.speed_amp must be < speed_mean (the leader keeps moving)")

    def rates(self, t):
        t = np.asarray(t, dtype=np.float64)
        wa, wf = self.omega_amp, self.omega_freq
        va, vf = self.speed_amp, self.speed_freq
        ph = math.pi / 3
        return {
            "omega0": self.omega_mean + wa * np.sin(wf * t),
            "domega0": wa * wf * np.cos(wf * t),
            "ddomega0": -wa * wf * wf * np.sin(wf * t),
            "v0": self.speed_mean + va * np.sin(vf * t + ph),
            "dv0": va * vf * np.cos(vf * t + ph),
        }

    @property
    def omega0_min(self) -> float:
        return max(abs(self.omega_mean) - self.omega_amp, 0.0)

    @property
    def speed_max(self) -> float:
        return self.speed_mean + self.speed_amp


@dataclass(frozen=True)
class StraightReference(WMRReference):
    """Straight line at constant speed (ω0 = 0).  Allowed in the env; §4's controller
    cannot track it (every law divides by ω0) and refuses it."""

    speed: float = 0.15
    heading: float = 0.0

    def __post_init__(self):
        positive("StraightReference.speed", self.speed)
        object.__setattr__(self, "start_pose", (0.0, 0.0, float(self.heading)))

    def rates(self, t):
        t = np.asarray(t, dtype=np.float64)
        z = np.zeros_like(t)
        return {"omega0": z, "domega0": z, "ddomega0": z, "v0": z + self.speed, "dv0": z}

    @property
    def omega0_min(self) -> float:
        return 0.0

    @property
    def speed_max(self) -> float:
        return self.speed


_WMR_REFERENCES = {"circle": CircleReference, "varying": VaryingReference, "straight": StraightReference}


def make_wmr_reference(spec) -> WMRReference:
    if isinstance(spec, WMRReference):
        return spec
    if isinstance(spec, str) and spec in _WMR_REFERENCES:
        return _WMR_REFERENCES[spec]()
    raise ValueError(f"reference must be one of {sorted(_WMR_REFERENCES)} or a WMRReference, got {spec!r}")


# --------------------------------------------------------------------------- HMAS leader
@dataclass(frozen=True)
class HMASReference:
    """Base class: the leader chain q0(t) of eq (2) in closed form."""

    def evaluate(self, t: np.ndarray, order: int, dim: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return ``q0`` of shape ``(B, order, dim)`` and ``u0`` of shape ``(B, dim)``."""
        raise NotImplementedError

    def u0_bound(self, order: int) -> float:
        raise NotImplementedError


@dataclass(frozen=True)
class SinusoidReference(HMASReference):
    """q0,1 = amplitude·sin(frequency·t + phase_a) on axis a (phases 0, π/2, 0, π/2 …,
    so two axes trace a circle); its k-th derivative is amplitude·ωᵏ·sin(ωt + φ + kπ/2)."""

    amplitude: float = 1.0
    frequency: float = 0.5

    def __post_init__(self):
        positive("SinusoidReference.amplitude", self.amplitude, allow_zero=True)
        positive("SinusoidReference.frequency", self.frequency)

    def evaluate(self, t, order, dim):
        t = np.asarray(t, dtype=np.float64)
        w = self.frequency
        phase = (np.arange(dim) % 2) * (math.pi / 2)  # (dim,)
        k = np.arange(order + 1)  # derivative orders 0..m
        arg = w * t[:, None, None] + phase[None, None, :] + k[None, :, None] * (math.pi / 2)
        vals = self.amplitude * (w ** k)[None, :, None] * np.sin(arg)  # (B, m+1, dim)
        return vals[:, :order, :], vals[:, order, :]

    def u0_bound(self, order):
        return self.amplitude * self.frequency**order


@dataclass(frozen=True)
class StaticReference(HMASReference):
    """The leader rests at the origin (pure consensus / regulation)."""

    def evaluate(self, t, order, dim):
        t = np.asarray(t, dtype=np.float64)
        return np.zeros((t.shape[0], order, dim)), np.zeros((t.shape[0], dim))

    def u0_bound(self, order):
        return 0.0


_HMAS_REFERENCES = {"sinusoid": SinusoidReference, "static": StaticReference}


def make_hmas_reference(spec) -> HMASReference:
    if isinstance(spec, HMASReference):
        return spec
    if isinstance(spec, str) and spec in _HMAS_REFERENCES:
        return _HMAS_REFERENCES[spec]()
    raise ValueError(f"reference must be one of {sorted(_HMAS_REFERENCES)} or an HMASReference, got {spec!r}")


# --------------------------------------------------------------------------- formations
def formation_offsets(shape, n: int, scale: float = 0.35, dim: int = 2) -> np.ndarray:
    """Constant offsets δ_i (eq 16) of follower i's desired slot from the leader, (n, dim).

    ``shape``: ``"polygon"`` (regular n-gon of circumradius ``scale`` around the leader;
    for n = 3 this is the experiment's equilateral triangle), ``"triangle"`` (alias, n = 3),
    ``"line"`` (behind the leader along −x, spacing ``scale``), ``"wedge"`` (a V behind the
    leader, spacing ``scale``), ``"none"`` (all zero: consensus), or an array of shape
    (n, dim) (custom).  Offsets are world-frame constants, as in (16): the formation
    translates with the leader and every slot is itself a feasible unicycle path.
    Only the first two axes are used by the named shapes; higher axes are zero.
    """
    scale = positive("formation_scale", scale, allow_zero=True)
    if not isinstance(shape, str):
        arr = np.array(real_array("formation", shape))
        if arr.shape != (n, dim):
            raise ValueError(f"formation offsets must have shape ({n}, {dim}), got {arr.shape}")
        if not np.all(np.isfinite(arr)) or np.abs(arr).max(initial=0.0) > 1e20:
            raise ValueError("formation offsets must be finite and at most 1e20 in magnitude")
        return arr
    out = np.zeros((n, dim))
    idx = np.arange(n)
    if shape == "triangle" and n != 3:
        raise ValueError(f"formation 'triangle' needs 3 followers, got {n}; use 'polygon'")
    if shape in ("polygon", "triangle"):
        ang = math.pi / 2 + 2 * math.pi * idx / n
        xy = scale * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    elif shape == "line":
        xy = np.stack([-(idx + 1) * scale, np.zeros(n)], axis=1)
    elif shape == "wedge":
        rank = idx // 2 + 1
        side = np.where(idx % 2 == 0, 1.0, -1.0)
        xy = np.stack([-rank * scale, side * rank * scale * 0.75], axis=1)
    elif shape == "none":
        xy = np.zeros((n, 2))
    else:
        raise ValueError(f"unknown formation {shape!r}; use polygon, triangle, line, wedge, none or an array")
    if dim == 1:
        out[:, 0] = xy[:, 0]
    else:
        out[:, :2] = xy
    return out
