"""Bounded external disturbances d_i (Assumptions 2 and 4).

Each model declares its bound k̄ per channel (``bound``), draws its realisation from a
dedicated RNG stream at reset (``sample``), and is evaluated at arbitrary times inside
the integrator (``evaluate``), so RK4 stages see the true continuous-time signal and two
policies run on the same seed see the identical disturbance.

Shapes: a realisation covers ``(B, N, c)`` with ``c`` channels (2 for the WMR: angular
d_i1 in rad/s², linear d_i2 in m/s²; ``dim`` for the HMAS); ``evaluate(params, t)``
takes ``t`` of shape ``(B,)`` and returns ``(B, N, c)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Sequence, Tuple, Union

import numpy as np

from ._validation import positive

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "ConstantDisturbance",
    "MultiSineDisturbance",
    "SmoothRandomDisturbance",
    "make_disturbance",
]

Amplitude = Union[float, Sequence[float]]


def _amp(name: str, value: Amplitude, channels: int) -> np.ndarray:
    a = np.broadcast_to(np.asarray(value, dtype=np.float64), (channels,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and >= 0 per channel, got {value!r}")
    return a


@dataclass(frozen=True)
class Disturbance:
    """Base class.  ``amplitude`` is a float or one value per channel."""

    amplitude: Amplitude = 0.0

    def bound(self, channels: int) -> np.ndarray:
        """k̄ per channel: sup_t |d_i,c(t)| for every realisation."""
        return _amp(f"{type(self).__name__}.amplitude", self.amplitude, channels)

    def sample(self, rng: np.random.Generator, batch: int, n: int, channels: int, horizon: float) -> Dict[str, np.ndarray]:
        raise NotImplementedError

    def evaluate(self, params: Dict[str, np.ndarray], t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def rate_bound(self, channels: int) -> np.ndarray:
        """sup_t |ḋ| per channel (Theorem 1's small d̃ needs ḋ bounded)."""
        raise NotImplementedError


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    def sample(self, rng, batch, n, channels, horizon):
        return {"zero": np.zeros((batch, n, channels))}

    def evaluate(self, params, t):
        return params["zero"].copy()

    def bound(self, channels):
        return np.zeros(channels)

    def rate_bound(self, channels):
        return np.zeros(channels)


@dataclass(frozen=True)
class ConstantDisturbance(Disturbance):
    """d_i,c uniform in [−amplitude_c, amplitude_c], constant over the episode."""

    amplitude: Amplitude = (0.3, 0.15)

    def sample(self, rng, batch, n, channels, horizon):
        a = self.bound(channels)
        return {"value": rng.uniform(-1.0, 1.0, size=(batch, n, channels)) * a}

    def evaluate(self, params, t):
        return params["value"].copy()

    def rate_bound(self, channels):
        return np.zeros(channels)


@dataclass(frozen=True)
class MultiSineDisturbance(Disturbance):
    """d_i,c(t) = Σ_k w_k·amplitude_c·sin(ω_k t + φ_k), the default.

    ``n_terms`` sines per (agent, channel) with random angular frequencies uniform in
    ``freq_range`` (rad/s), random phases, and random positive weights w_k summing to 1,
    so |d| ≤ amplitude_c: slowly varying, as the experiment's floor/wind disturbances.
    The WMR default is 0.3 rad/s² (angular) and 0.15 m/s² (linear).
    """

    amplitude: Amplitude = (0.3, 0.15)
    n_terms: int = 3
    freq_range: Tuple[float, float] = (0.2, 1.2)

    def __post_init__(self):
        lo, hi = self.freq_range
        if not (0 <= lo <= hi) or not np.isfinite(hi):
            raise ValueError(f"MultiSineDisturbance.freq_range must satisfy 0 <= lo <= hi, got {self.freq_range}")
        if int(self.n_terms) < 1:
            raise ValueError("MultiSineDisturbance.n_terms must be >= 1")

    def sample(self, rng, batch, n, channels, horizon):
        a = self.bound(channels)
        shape = (batch, n, channels, int(self.n_terms))
        w = rng.uniform(0.2, 1.0, size=shape)
        w /= w.sum(axis=-1, keepdims=True)
        return {
            "amp": w * a[None, None, :, None],
            "freq": rng.uniform(*self.freq_range, size=shape),
            "phase": rng.uniform(0.0, 2 * np.pi, size=shape),
        }

    def evaluate(self, params, t):
        arg = params["freq"] * t[:, None, None, None] + params["phase"]
        return np.einsum("bnck,bnck->bnc", params["amp"], np.sin(arg))

    def rate_bound(self, channels):
        return self.bound(channels) * self.freq_range[1]


@dataclass(frozen=True)
class SmoothRandomDisturbance(Disturbance):
    """Random knots uniform in [−amplitude, amplitude] every ``knot_interval`` seconds,
    joined by smoothstep (3s² − 2s³) blends: C¹, and never beyond the knots' bound since
    each value is a convex combination of two knots.  Past the sampled horizon the
    realisation repeats."""

    amplitude: Amplitude = (0.3, 0.15)
    knot_interval: float = 1.0

    def __post_init__(self):
        positive("SmoothRandomDisturbance.knot_interval", self.knot_interval)

    def sample(self, rng, batch, n, channels, horizon):
        a = self.bound(channels)
        k = int(np.ceil(max(horizon, self.knot_interval) / self.knot_interval)) + 2
        return {"knots": rng.uniform(-1.0, 1.0, size=(batch, n, channels, k)) * a[None, None, :, None]}

    def evaluate(self, params, t):
        knots = params["knots"]
        k = knots.shape[-1]
        x = t / self.knot_interval
        i0 = np.floor(x).astype(np.int64)
        s = x - i0
        i0 %= k - 1
        w = s * s * (3.0 - 2.0 * s)
        b = np.arange(knots.shape[0])
        lo = knots[b, :, :, i0]  # (B, N, c)
        hi = knots[b, :, :, i0 + 1]
        return lo + w[:, None, None] * (hi - lo)

    def rate_bound(self, channels):
        # |d/dt smoothstep| ≤ 1.5 / interval times the knot jump (≤ 2·amplitude).
        return self.bound(channels) * 3.0 / self.knot_interval


_MODELS = {
    "none": NoDisturbance,
    "constant": ConstantDisturbance,
    "multisine": MultiSineDisturbance,
    "smooth_random": SmoothRandomDisturbance,
}


def make_disturbance(spec, default_amplitude=None) -> Disturbance:
    """A model from a name (``none``, ``constant``, ``multisine``, ``smooth_random``) or
    an instance; ``default_amplitude`` replaces the WMR default for named models."""
    if isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str) and spec in _MODELS:
        cls = _MODELS[spec]
        if default_amplitude is not None and cls is not NoDisturbance:
            return cls(amplitude=default_amplitude)
        return cls()
    raise ValueError(f"disturbance must be one of {sorted(_MODELS)} or a Disturbance, got {spec!r}")
