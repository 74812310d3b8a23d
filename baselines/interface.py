"""The calling convention every ftform policy shares (scripted or learned)."""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

__all__ = ["dispatch"]


def dispatch(act: Callable[[np.ndarray], np.ndarray], agents: Sequence[str], observations):
    """Call ``act`` ((B, N, O) → (B, N, A)) on a PettingZoo dict (→ dict of actions),
    an (N, O) array (→ (N, A)) or a (B, N, O) batch (→ (B, N, A))."""
    if isinstance(observations, dict):
        obs = np.stack([np.asarray(observations[a], dtype=np.float64) for a in agents])[None]
        out = act(obs)[0]
        return {a: out[i] for i, a in enumerate(agents)}
    obs = np.asarray(observations, dtype=np.float64)
    squeeze = obs.ndim == 2
    out = act(obs[None] if squeeze else obs)
    return out[0] if squeeze else out
