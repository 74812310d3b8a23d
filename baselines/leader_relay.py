"""The min-hop relay of the WMR leader state over the directed graph (docs/derivation.md
D.3), shared by every WMR law that runs on a leader estimate.

A follower holding the leader packet (b_i > 0 under ``leader_access="pinned"``, everybody
under ``"broadcast"``) uses it, advanced over its age along the leader model when
``predict``; the others take the a_ij-weighted mean of their in-neighbours' estimates
with the smallest hop count, each advanced over 1 + its link age (headings by their
circular mean).  A follower sends (estimate (8), hop count) on the message channel,
:data:`RELAY_MESSAGE_DIM` floats; hop 0 means "no estimate yet".

:class:`WMRLeaderRelay` reads only the follower's own block, the leader packet it holds
and its in-neighbour slots (message, a_ij, age): nothing of the leader reaches an
unpinned follower except through them.
"""
from __future__ import annotations

from typing import Tuple

import numpy as np

from .leader_prediction import predict_leader

__all__ = ["RELAY_MESSAGE_DIM", "WMRLeaderRelay", "min_hop", "relay_hops"]

#: floats of one relay message: the leader packet (8) and the hop count
RELAY_MESSAGE_DIM = 9


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def min_hop(a, hop):
    """The min-hop relay's choice of in-neighbours (HMAS relay and WMR relay).

    a (B, N, K) the slots' link weights a_ij, hop (B, N, K) the hop counts their messages
    carry (0: no estimate).  Returns (w, h_min, have): w (B, N, K) the a_ij-weights
    normalised over the slots with a_ij > 0, hop ≥ 1 and the smallest hop, h_min (B, N)
    that hop (inf where none) and have (B, N) whether any slot qualifies."""
    ok = (a > 0) & (hop >= 1.0)
    hop_ok = np.where(ok, hop, np.inf)
    hmin = hop_ok.min(axis=-1) if a.shape[-1] else np.full(a.shape[:-1], np.inf)
    wts = np.where(ok & (hop_ok == hmin[..., None]), a, 0.0)
    wsum = wts.sum(axis=-1)
    have = wsum > 0
    return wts / np.where(have, wsum, 1.0)[..., None], hmin, have


def relay_hops(direct, have, hmin):
    """Hop counts of the relay: 1 for a follower with the leader's own packet, 1 + the
    smallest in-neighbour hop otherwise, 0 without an estimate."""
    return np.where(direct, 1.0, np.where(have, hmin + 1.0, 0.0))


class WMRLeaderRelay:
    """The WMR leader relay of one env (module doc).

    Parameters
    ----------
    spec : ftform_env.control_spec.ControlSpec
        What the law knows about the plant (layout, team size, neighbour slots, dt,
        message bound).
    predict : bool
        Advance the held packet over its age and each relayed estimate over 1 + its link
        age along the leader model (:func:`baselines.leader_prediction.predict_leader`).
    """

    def __init__(self, spec, predict: bool):
        self.layout, self.n, self.K = spec.layout, spec.n, spec.neighbor_slots
        self.dt, self.message_bound = float(spec.dt), float(spec.message_bound)
        self.predict = bool(predict)
        lp = self.layout.get("leader_position")
        #: pinned access: the own blocks are in the world frame and the packet carries p0
        self.world_frame = lp is not None and lp.stop - lp.start == 2

    def held_leader(self, obs) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(packet (B,N,8) in the own blocks' frame, own block in that frame with the world
        heading θ_i, age (B,N), holds (B,N) bool) of each follower's observation."""
        L = self.layout
        ref = obs[..., L["reference"]]
        th0 = np.arctan2(ref[..., 1], ref[..., 0])
        age = obs[..., L["leader_age"]][..., 0]
        own = obs[..., L["own"]].copy()
        if self.world_frame:
            pos = obs[..., L["leader_position"]]
        else:  # broadcast access: own blocks relative to the held leader (p0 = 0, θ_i = (θ_i − θ0) + θ0)
            pos = np.zeros(obs.shape[:2] + (2,))
            own[..., 2] = _wrap(own[..., 2] + th0)
        packet = np.concatenate([pos, th0[..., None], ref[..., 2:7]], axis=-1)
        holds = (obs[..., L["pinned"]][..., 0] > 0) & (age >= 0)
        return packet, own, age, holds

    def estimate(self, obs):
        """The relay: (estimate (B,N,8), hop (B,N); 0: no estimate) and the own blocks in
        the estimate's frame (world heading)."""
        packet, own, age, holds = self.held_leader(obs)
        predict = self.predict
        lead = predict_leader(packet, age, self.dt) if predict else packet
        B, D = obs.shape[0], RELAY_MESSAGE_DIM
        if self.K:
            per = self.layout["neighbor_size"]
            nb = obs[..., self.layout["neighbors"]].reshape(B, self.n, self.K, per)
            msg = nb[..., 5:5 + D]
            a, lag = nb[..., per - 2], nb[..., per - 1]
            hop_j = msg[..., D - 1]
            wn, hmin, have = min_hop(a, hop_j)
            est_j = predict_leader(msg[..., :8], 1.0 + lag, self.dt) if predict else msg[..., :8]
            if not self.world_frame:
                # broadcast access: positions are relative to each follower's held leader, a
                # frame that moves with the leader, so a relayed position is not advanced
                est_j[..., :2] = msg[..., :2]
            avg = np.sum(wn[..., None] * est_j, axis=2)
            # headings: the circular mean (the messages carry θ̂0 wrapped)
            avg[..., 2] = np.arctan2(np.sum(wn * np.sin(est_j[..., 2]), axis=2), np.sum(wn * np.cos(est_j[..., 2]), axis=2))
        else:
            have, hmin, avg = np.zeros((B, self.n), dtype=bool), np.full((B, self.n), np.inf), np.zeros((B, self.n, 8))
        est = np.where(holds[..., None], lead, avg)
        return est, relay_hops(holds, have, hmin), own

    def message(self, est, hop) -> np.ndarray:
        """(B, N, 9) relay messages [estimate, hop], zero without an estimate; a message
        beyond the env's ``message_bound`` raises ValueError."""
        msg = np.concatenate([est[..., :2], _wrap(est[..., 2:3]), est[..., 3:8], hop[..., None]], axis=-1)
        msg = np.where((hop > 0)[..., None], msg, 0.0)
        if np.any(np.abs(msg) > self.message_bound):
            raise ValueError(f"protocol message |leader estimate| = {np.abs(msg).max():.3g} exceeds the env's "
                             f"message_bound = {self.message_bound:g}; build the env with a larger message_bound")
        return msg

    def law_observation(self, obs, est, valid, own, omega_fill: float) -> np.ndarray:
        """A broadcast-access observation built from each follower's estimate: the own
        block relative to ``est`` (frame of ``est``, world heading ``own[..., 2]``), the
        reference entries from ``est``, b_i = 1 and the leader age 0.  Rows not ``valid``
        get a neutral leader (turn rate ``omega_fill``) whose action the caller discards."""
        L = self.layout
        v1 = valid[..., None]
        syn = obs.copy()
        o, r = L["own"].start, L["reference"].start
        syn[..., o:o + 2] = np.where(v1, own[..., :2] - est[..., :2], 0.0)
        syn[..., o + 2] = np.where(valid, _wrap(own[..., 2] - est[..., 2]), 0.0)
        syn[..., r] = np.where(valid, np.cos(est[..., 2]), 1.0)
        syn[..., r + 1] = np.where(valid, np.sin(est[..., 2]), 0.0)
        fill = np.zeros(5)
        fill[0] = omega_fill
        syn[..., r + 2:r + 7] = np.where(v1, est[..., 3:8], fill)
        syn[..., L["pinned"]] = 1.0
        syn[..., L["leader_age"]] = 0.0
        return syn
