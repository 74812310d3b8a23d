"""Communication of a team: the (possibly switching) graph and its delayed, lossy links.

``GraphSchedule`` stacks every graph of a schedule on the union of their edges, so a
team's current graph is one index and the neighbour slots of all agents are one gather.
``LinkChannel`` carries a payload over every edge with the delay/loss model of a
:class:`~ftform_env.conditions.LinkConfig`; per-step randomness comes from
:mod:`ftform_env.counter_rng`, so a batch needs no loop over teams.
"""
from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import numpy as np

from . import counter_rng
from .topology import Topology, unreachable_followers

__all__ = ["GraphSchedule", "LinkChannel"]


class GraphSchedule:
    """T graphs over N followers on the union of their edges.

    Attributes: ``src``/``dst`` (E,) union edges j → i ordered by receiver then sender;
    ``slot_edge`` (T, N, K) edge index of agent i's k-th in-neighbour in graph t (−1
    padded, ascending j, as ``Topology.neighbor_table``); ``slot_weight`` (T, N, K) a_ij;
    ``b`` (T, N) pinning weights; ``K`` the largest in-degree of any graph (≥ 1).
    """

    def __init__(self, graphs: Sequence[Tuple[np.ndarray, np.ndarray]], dwell_steps: Optional[int] = None,
                 dwell_range_steps: Optional[Tuple[int, int]] = None):
        import scipy.sparse as sp

        # CSR per graph, O(N + E) memory: no dense N×N array for large teams
        mats = []
        for A, _ in graphs:
            M = sp.csr_matrix(A, dtype=np.float64, copy=True)
            M.data[M.data <= 0] = 0.0  # only positive weights are edges
            M.eliminate_zeros()
            M.sort_indices()
            mats.append(M)
        self.graphs = [(M, np.asarray(b, dtype=np.float64)) for M, (_, b) in zip(mats, graphs)]
        self.T = len(self.graphs)
        self.n = n = mats[0].shape[0]
        self.dwell_steps = dwell_steps
        self.dwell_range_steps = dwell_range_steps
        keys = [np.repeat(np.arange(n, dtype=np.int64), np.diff(M.indptr)) * n + M.indices for M in mats]
        union = np.unique(np.concatenate(keys))  # row-major: ordered by receiver, then sender
        self.dst, self.src = (union // n).astype(np.int64), (union % n).astype(np.int64)
        self.K = max(1, max(int(np.diff(M.indptr).max(initial=0)) for M in mats))
        self.slot_edge = -np.ones((self.T, n, self.K), dtype=np.int64)
        self.slot_weight = np.zeros((self.T, n, self.K))
        self.b = np.stack([b for _, b in self.graphs])
        for t, (M, key) in enumerate(zip(mats, keys)):  # T graphs (a few), vectorised over edges
            rows = key // n
            slot = np.arange(key.size) - M.indptr[rows]
            self.slot_edge[t, rows, slot] = np.searchsorted(union, key)
            self.slot_weight[t, rows, slot] = M.data
        self.slot_mask = self.slot_edge >= 0
        self.slot_edge_safe = np.where(self.slot_mask, self.slot_edge, 0)

    @property
    def switching(self) -> bool:
        return self.T > 1

    @classmethod
    def single(cls, topology: Topology) -> "GraphSchedule":
        """The schedule of one fixed graph, built from its CSR form (O(N·K) memory, no
        dense N×N array; the same arrays as ``cls([(topology.A, topology.b)])``)."""
        self = cls.__new__(cls)
        indptr, indices, weights = topology.csr
        n = topology.n
        self.graphs = None  # only the multi-graph constructor keeps them
        self.T, self.n = 1, n
        self.dwell_steps = self.dwell_range_steps = None
        self.dst = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        self.src = np.array(indices, dtype=np.int64)
        self.K = max(1, topology.max_in_degree)
        slot = np.arange(self.src.size) - indptr[self.dst]
        self.slot_edge = -np.ones((1, n, self.K), dtype=np.int64)
        self.slot_edge[0, self.dst, slot] = np.arange(self.src.size)
        self.slot_weight = np.zeros((1, n, self.K))
        self.slot_weight[0, self.dst, slot] = weights
        self.b = np.array(topology.b)[None]
        self.slot_mask = self.slot_edge >= 0
        self.slot_edge_safe = np.where(self.slot_mask, self.slot_edge, 0)
        return self

    @classmethod
    def from_config(cls, switching, n: int, resolve, dt: float) -> "GraphSchedule":
        """Build from a ``SwitchingConfig``; ``resolve(spec)`` turns a preset name or a
        ``Topology`` into a validated ``Topology``."""
        import scipy.sparse as sp

        graphs: List[Tuple[object, np.ndarray]] = []
        for k, spec in enumerate(switching.topologies):
            where = f"switching.topologies[{k}]"
            if isinstance(spec, (tuple, list)) and len(spec) == 2 and not isinstance(spec, str):
                A, b = (np.asarray(v, dtype=np.float64) for v in spec)
                if switching.connectivity == "each":
                    try:
                        Topology(A, b)
                    except ValueError as exc:
                        raise ValueError(f"{where} is not a valid graph: {exc}") from None
                if A.ndim != 2 or A.shape != (n, n) or b.shape != (n,):
                    raise ValueError(f"{where} has {A.shape[0] if A.ndim else 0} followers, the env has {n}")
                A = sp.csr_matrix(A)
            else:
                try:
                    topo = resolve(spec)
                except (ValueError, TypeError) as exc:
                    raise ValueError(f"{where} is not a valid graph: {exc}") from None
                A, b = topo.A_sparse, np.asarray(topo.b, dtype=np.float64)
            if A.shape != (n, n) or b.shape != (n,):
                raise ValueError(f"{where} has {A.shape[0]} followers, the env has {n}")
            if not (np.all(np.isfinite(A.data)) and np.all(A.data >= 0) and np.all(np.isfinite(b)) and np.all(b >= 0)) \
                    or np.any(A.diagonal()):
                raise ValueError(f"{where} must have finite non-negative weights and no self-loops")
            graphs.append((A, b))
        if switching.connectivity == "joint":
            A_u = graphs[0][0]
            for A, _ in graphs[1:]:
                A_u = A_u.maximum(A)
            b_u = np.maximum.reduce([b for _, b in graphs])
            lost = unreachable_followers(A_u, b_u)
            if lost:
                raise ValueError(
                    "switching schedule is not jointly connected: in the union of its graphs the leader cannot reach "
                    + ", ".join(f"follower_{i}" for i in lost)
                )
        if switching.dwell is not None:
            return cls(graphs, dwell_steps=max(1, int(round(switching.dwell / dt))))
        lo, hi = switching.dwell_range
        return cls(graphs, dwell_range_steps=(max(1, int(round(lo / dt))), max(1, int(round(hi / dt)))))

    # ------------------------------------------------------------------ schedule
    def draw(self, rng: np.random.Generator, max_cycles: int) -> Tuple[np.ndarray, np.ndarray]:
        """One team's schedule: switch steps (S,) and graph sequence (S + 1,)."""
        if self.T == 1:
            return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64)
        if self.dwell_steps is not None:
            at = np.arange(self.dwell_steps, max_cycles + 1, self.dwell_steps, dtype=np.int64)
            return at, np.arange(at.size + 1, dtype=np.int64) % self.T
        lo, hi = self.dwell_range_steps
        s = self.max_switches(max_cycles)
        at = np.cumsum(rng.integers(lo, hi + 1, size=s))
        seq = np.zeros(s + 1, dtype=np.int64)
        jumps = rng.integers(1, self.T, size=s)  # next graph uniform among the others
        seq[1:] = np.cumsum(jumps) % self.T
        return at.astype(np.int64), seq

    def max_switches(self, max_cycles: int) -> int:
        if self.T == 1:
            return 0
        lo = self.dwell_steps if self.dwell_steps is not None else self.dwell_range_steps[0]
        return max_cycles // lo + 1


class LinkChannel:
    """Delayed, lossy transport of a payload over E edges for a batch of teams.

    Each step every edge delivers the payload its sender produced ``d`` steps earlier
    (``d`` constant or uniform in [delay, max_delay]) unless the message is lost; the
    receiver keeps the freshest payload it ever got.  ``age`` is the number of steps
    since the held payload was produced.  Before t = 0 the senders are taken to have
    sent their initial payload, so age never exceeds the time since reset by much.
    """

    def __init__(self, config, batch: int, src: np.ndarray, payload_dim: int, force_general: bool = False):
        self.config = config
        self.src = np.asarray(src, dtype=np.int64)
        self.E = self.src.size
        self.B = batch
        self.P = payload_dim
        self.ideal = config.ideal and not force_general
        self.H = config.longest_delay + 1
        self.key = np.zeros(batch, dtype=np.uint64)
        self.age = np.zeros((batch, self.E))
        if not self.ideal:
            self.held = np.zeros((batch, self.E, payload_dim))
            self.held_gen = np.zeros((batch, self.E), dtype=np.int64)
            self.bad = np.zeros((batch, self.E), dtype=bool)
            self.history = None

    def reset(self, ids: np.ndarray, keys: np.ndarray, payload: np.ndarray) -> None:
        """``payload (B, n_src, P)`` at t = 0 for all teams (only rows ``ids`` are used)."""
        self.key[ids] = keys
        self.age[ids] = 0.0
        if self.ideal:
            return
        if self.history is None:
            self.history = np.zeros((self.B, self.H) + payload.shape[1:])
        self.history[ids] = payload[ids][:, None]
        self.held[ids] = payload[ids][:, self.src]
        self.held_gen[ids] = 0
        self.bad[ids] = False

    def transmit(self, steps: np.ndarray, payload: np.ndarray, rows: Optional[np.ndarray] = None) -> np.ndarray:
        """Send ``payload (B, n_src, P)`` produced at ``steps (B,)``; return what the
        receivers hold, (B, E, P), and update ``age`` (B, E).  Call once per step;
        ``rows`` restricts the exchange to those teams (a partial reset)."""
        if self.ideal:
            return payload[:, self.src]
        c, E = self.config, self.E
        r = np.arange(self.B) if rows is None else np.asarray(rows, dtype=np.int64)
        st = steps[r]
        self.history[r, st % self.H] = payload[r]
        u = counter_rng.uniform(self.key[r], st, 3 * E)
        if c.max_delay is None:
            d = np.full((r.size, E), c.delay, dtype=np.int64)
        else:
            span = c.max_delay - c.delay
            d = c.delay + np.minimum((u[:, :E] * (span + 1)).astype(np.int64), span)
        bad = self.bad[r]
        if c.burst_enter > 0:
            flip = u[:, E : 2 * E]
            bad = np.where(bad, flip >= c.burst_exit, flip < c.burst_enter)
            self.bad[r] = bad
            p_loss = np.where(bad, c.burst_loss, c.loss)
        else:
            p_loss = c.loss
        arrived = u[:, 2 * E :] >= p_loss
        gen = np.maximum(st[:, None] - d, 0)
        cand = self.history[r[:, None], gen % self.H, self.src[None, :]]
        take = arrived & (gen >= self.held_gen[r])
        self.held[r] = np.where(take[..., None], cand, self.held[r])
        self.held_gen[r] = np.where(take, gen, self.held_gen[r])
        self.age[r] = (st[:, None] - self.held_gen[r]).astype(np.float64)
        return self.held
