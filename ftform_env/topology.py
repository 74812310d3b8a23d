"""Directed communication graphs among the followers and the virtual leader (paper §2.1).

Followers are indexed ``0..N-1`` here (agent ``follower_k``); the paper numbers them
``1..N`` and calls the leader node 0.  The leader is not a row of ``A``: it enters only
through the pinning weights ``b``.

* ``A[i, j] = a_ij > 0`` when follower ``i`` receives from follower ``j`` (row = receiver).
* ``b[i] = b_i > 0`` when follower ``i`` receives from the leader.
* ``L = diag(Σ_j a_ij) − A``, ``B = diag(b)``, ``H = L + B = D − A`` with
  ``D = diag(Σ_j a_ij + b_i)`` (Lemma 1, ERRATA notation).

A :class:`Topology` is validated once, at construction: Assumption 1 (a directed
spanning tree rooted at the leader) and Lemma 1 (``H`` positive stable).  Everything the
simulation uses per step (``D``, ``H``, neighbour tables, CSR arrays) is cached as a
read-only array, so no per-step work or Python loops remain.
"""
from __future__ import annotations

import math
import operator
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Iterable, List, Optional, Sequence, Tuple

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

# scipy.sparse is imported where it is used (the Lemma 1 certificate, the sparse
# matrices): it costs ~0.2 s of ``import ftform_env`` otherwise.

__all__ = ["Topology", "unreachable_followers", "LEMMA1_TOL"]

#: Lemma 1 is accepted when every eigenvalue of H has real part above this.
LEMMA1_TOL = 1e-12


def _name(i: int) -> str:
    return f"follower_{int(i)}"


def _names(idx: Iterable[int]) -> str:
    return ", ".join(_name(i) for i in idx)


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


def _count(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {value!r}") from None
    if v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {v}")
    return v


def unreachable_followers(A, b) -> List[int]:
    """Followers the leader cannot reach, i.e. the witnesses against Assumption 1.

    Breadth-first search from the leader over the receive graph: leader -> i when
    ``b_i > 0`` and j -> i when ``a_ij > 0``.  The graph has a directed spanning tree
    rooted at the leader (Assumption 1) exactly when the returned list is empty.
    """
    A = np.asarray(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n = b.shape[0]
    if A.shape != (n, n) or b.ndim != 1:
        raise ValueError(f"A must have shape (N, N) and b shape (N,); got {A.shape} and {b.shape}")
    receivers, senders = np.nonzero(A > 0)
    # Out-lists grouped by sender, so one search step reads one contiguous slice.
    order = np.argsort(senders, kind="stable")
    out = receivers[order]
    start = np.searchsorted(senders[order], np.arange(n + 1))
    reached = b > 0
    queue = deque(np.flatnonzero(reached).tolist())
    while queue:
        j = queue.popleft()
        for i in out[start[j]:start[j + 1]].tolist():
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return np.flatnonzero(~reached).tolist()


def _m_matrix_bound(H: "sp.csr_matrix", A: "sp.csr_matrix", D: np.ndarray) -> float:
    """Cheap lower bound on min Re eig(H), or -inf when the certificate is inconclusive.

    H = D − A is a Z-matrix, H = sI − P with P ≥ 0.  For any x > 0 with
    c = min_i (Hx)_i / x_i we have Px ≤ (s − c)x, hence ρ(P) ≤ s − c (Collatz–Wielandt)
    and Re λ ≥ s − ρ(P) ≥ c for every eigenvalue λ of H.  With x = H⁻¹1 this is the
    usual certificate that H is a nonsingular M-matrix; a sparse LU costs far less than
    a dense eigendecomposition once N is in the thousands.
    """
    import scipy.sparse.linalg as spla

    try:
        x = spla.splu(H.tocsc()).solve(np.ones(H.shape[0]))
    except RuntimeError:  # exactly singular factor
        return -math.inf
    if not np.all(np.isfinite(x)) or not np.all(x > 0):
        return -math.inf
    r = H @ x
    # Rounding in the product H @ x must not fake a positive residual.
    terms = np.diff(A.indptr) + 2
    err = terms * np.finfo(np.float64).eps * (D * x + A @ x)
    return float(np.min((r - err) / x))


@dataclass(frozen=True, eq=False, repr=False)
class Topology:
    """Weighted digraph of N followers plus the virtual leader (paper §2.1).

    Parameters
    ----------
    A:
        ``(N, N)`` adjacency; ``A[i, j] = a_ij > 0`` when follower ``i`` receives from
        follower ``j``.  Zero diagonal.
    b:
        ``(N,)`` pinning weights; ``b[i] > 0`` when follower ``i`` receives from the
        leader (the diagonal of the paper's ``B``).

    Raises ``ValueError`` unless the graph satisfies Assumption 1 (directed spanning
    tree rooted at the leader) and Lemma 1 (every eigenvalue of ``H = L + B`` has real
    part > ``LEMMA1_TOL``).  Both arrays are stored as read-only float64 copies.
    """

    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        A = self._as_float("A", self.A)
        b = self._as_float("b", self.b)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be a square (N, N) array, got shape {A.shape}")
        n = A.shape[0]
        if n < 1:
            raise ValueError("A must describe at least one follower (N >= 1), got shape (0, 0)")
        if b.shape != (n,):
            hint = " (pass the diagonal of B, not B itself)" if b.ndim == 2 else ""
            raise ValueError(f"b must have shape (N,) = ({n},), got {b.shape}{hint}")
        for field, arr in (("A", A), ("b", b)):
            for ok, rule in ((np.isfinite(arr), "finite"), (arr >= 0, "non-negative")):
                if not ok.all():
                    at = tuple(int(k) for k in np.argwhere(~ok)[0])
                    raise ValueError(f"{field} must be {rule}; {field}{list(at)} = {arr[at]}")
        loops = np.flatnonzero(np.diag(A))
        if loops.size:
            raise ValueError(f"A must have a zero diagonal; self-loop on {_names(loops)}")
        object.__setattr__(self, "A", _frozen(A))
        object.__setattr__(self, "b", _frozen(b))

        lost = unreachable_followers(A, b)
        if lost:
            raise ValueError(
                "graph has no directed spanning tree rooted at the leader (Assumption 1): "
                f"the leader cannot reach {_names(lost)}"
            )
        self._check_lemma1()

    @staticmethod
    def _as_float(field: str, value) -> np.ndarray:
        try:
            # "+ 0.0" both copies and turns -0.0 into 0.0, so equal graphs hash equally.
            return np.asarray(value, dtype=np.float64) + 0.0
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{field} must be a numeric array: {exc}") from None

    def _check_lemma1(self) -> None:
        if _m_matrix_bound(self._H_sparse, self._A_sparse, self.D) > LEMMA1_TOL:
            return
        # Certificate inconclusive (e.g. tiny weights): decide with the actual spectrum.
        worst = float(self.eigvals_H.real.min())
        if not worst > LEMMA1_TOL:
            raise ValueError(
                "H = L + B is not positive stable (Lemma 1): "
                f"min Re eig(H) = {worst:.3g} <= {LEMMA1_TOL:g}"
            )

    # ------------------------------------------------------------------ matrices
    @property
    def n(self) -> int:
        """Number of followers N."""
        return int(self.b.shape[0])

    @cached_property
    def D(self) -> np.ndarray:
        """``(N,)`` in-degrees including the leader, Σ_j a_ij + b_i (the 1/D_i of (10), (23))."""
        return _frozen(self.A.sum(axis=1) + self.b)

    @cached_property
    def L(self) -> np.ndarray:
        """Graph Laplacian ``diag(Σ_j a_ij) − A`` of the follower graph."""
        return _frozen(np.diag(self.A.sum(axis=1)) - self.A)

    @cached_property
    def B(self) -> np.ndarray:
        """Leader adjacency ``B = diag(b)``."""
        return _frozen(np.diag(self.b))

    @cached_property
    def H(self) -> np.ndarray:
        """``H = L + B`` (Lemma 1), equal to ``diag(D) − A``."""
        return _frozen(self.L + self.B)

    @cached_property
    def eigvals_H(self) -> np.ndarray:
        """Eigenvalues of ``H`` sorted by real part (dense, O(N³); Lemma 1: all Re > 0)."""
        lam = np.linalg.eigvals(self.H)
        return _frozen(lam[np.argsort(lam.real, kind="stable")])

    @cached_property
    def _A_sparse(self) -> "sp.csr_matrix":
        import scipy.sparse as sp

        indptr, indices, weights = self.csr
        return sp.csr_matrix((weights, indices, indptr), shape=(self.n, self.n))

    @cached_property
    def _H_sparse(self) -> "sp.csr_matrix":
        import scipy.sparse as sp

        return (sp.diags(self.D) - self._A_sparse).tocsr()

    # --------------------------------------------------------------- neighbours
    @cached_property
    def csr(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(indptr, indices, weights)``: row i of A is ``indices[indptr[i]:indptr[i+1]]``."""
        rows, cols = np.nonzero(self.A)
        indptr = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=self.n), out=indptr[1:])
        return (
            _frozen(indptr),
            _frozen(cols.astype(np.int64)),
            _frozen(self.A[rows, cols]),
        )

    def in_neighbors(self, i: int) -> np.ndarray:
        """Sorted followers j with a_ij > 0 (those follower ``i`` receives from)."""
        k = operator.index(i)
        if not 0 <= k < self.n:
            raise IndexError(f"{_name(k)} does not exist (N = {self.n})")
        indptr, indices, _ = self.csr
        return indices[indptr[k]:indptr[k + 1]]

    @cached_property
    def max_in_degree(self) -> int:
        """Largest number of follower in-neighbours (the leader not counted; may be 0)."""
        return int(np.diff(self.csr[0]).max())

    @cached_property
    def _table_slots(self) -> Tuple[np.ndarray, np.ndarray]:
        indptr, _, _ = self.csr
        rows = np.repeat(np.arange(self.n), np.diff(indptr))
        return rows, np.arange(rows.size) - indptr[rows]

    @cached_property
    def neighbor_table(self) -> np.ndarray:
        """``(N, K)`` int64 in-neighbours per row, padded with -1; K = max(max_in_degree, 1).

        Padding lets a step gather ``x[table]`` for all followers at once; pair it with
        :attr:`neighbor_weights` (zero on padding) so the padded slots contribute nothing.
        """
        table = np.full((self.n, max(self.max_in_degree, 1)), -1, dtype=np.int64)
        rows, slots = self._table_slots
        table[rows, slots] = self.csr[1]
        return _frozen(table)

    @cached_property
    def neighbor_weights(self) -> np.ndarray:
        """``(N, K)`` float64 a_ij matching :attr:`neighbor_table`, padded with 0."""
        weights = np.zeros((self.n, max(self.max_in_degree, 1)))
        rows, slots = self._table_slots
        weights[rows, slots] = self.csr[2]
        return _frozen(weights)

    @property
    def edges(self) -> List[Tuple[int, int]]:
        """Follower edges ``(j, i)`` meaning j -> i (i receives from j), ordered by receiver."""
        indptr, indices, _ = self.csr
        receivers = np.repeat(np.arange(self.n), np.diff(indptr))
        return list(zip(indices.tolist(), receivers.tolist()))

    @cached_property
    def pinned(self) -> Tuple[int, ...]:
        """Followers that receive from the leader (b_i > 0)."""
        return tuple(np.flatnonzero(self.b > 0).tolist())

    @cached_property
    def is_pinned(self) -> np.ndarray:
        """``(N,)`` bool mask of :attr:`pinned`."""
        return _frozen(self.b > 0)

    # -------------------------------------------------------- value semantics
    def __eq__(self, other) -> bool:
        if not isinstance(other, Topology):
            return NotImplemented
        return np.array_equal(self.A, other.A) and np.array_equal(self.b, other.b)

    def __hash__(self) -> int:
        return self._hash

    @cached_property
    def _hash(self) -> int:
        indptr, indices, weights = self.csr
        return hash((self.n, indptr.tobytes(), indices.tobytes(), weights.tobytes(), self.b.tobytes()))

    def __reduce__(self):
        # Ship the sparse form (a dense 10⁴×10⁴ A is 800 MB) and re-validate on load,
        # which also restores the read-only flags that pickle drops.
        indptr, indices, weights = self.csr
        return (_rebuild, (type(self), self.n, indptr, indices, weights, self.b))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, edges={self.csr[1].size}, pinned={self.pinned})"

    def describe(self) -> str:
        """One-line summary: N, number of follower edges, pinned followers."""
        pinned = _names(self.pinned) if len(self.pinned) <= 8 else f"{len(self.pinned)} followers"
        m = self.csr[1].size
        return (
            f"{self.n} followers, {m} edges (mean in-degree {m / self.n:.2f}, "
            f"max {self.max_in_degree}), leader -> {pinned}"
        )

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_adjacency(cls, A, b) -> "Topology":
        """Build from the adjacency ``A`` (row = receiver) and pinning weights ``b``."""
        return cls(A, b)

    @classmethod
    def from_edges(
        cls,
        n: int,
        edges: Iterable[Tuple[int, int]],
        pinned: Iterable[int],
        weights: Optional[Sequence[float]] = None,
    ) -> "Topology":
        """Build from follower edges ``(j, i)`` meaning j -> i (i receives from j).

        ``pinned`` lists the followers that hear the leader (b_i = 1); ``weights`` gives
        a_ij per edge (default 1).  Out-of-range indices, self-loops, duplicate edges and
        non-positive weights raise ``ValueError`` naming the offending edge.
        """
        n = _count("n", n)
        edges = [tuple(e) for e in edges]
        weights = [1.0] * len(edges) if weights is None else [float(w) for w in weights]
        if len(weights) != len(edges):
            raise ValueError(f"weights has {len(weights)} entries for {len(edges)} edges")
        A = np.zeros((n, n))
        for e, w in zip(edges, weights):
            if len(e) != 2:
                raise ValueError(f"edge {e} must be a (j, i) pair")
            j, i = (operator.index(k) for k in e)
            for k in (j, i):
                if not 0 <= k < n:
                    raise ValueError(f"edge ({j}, {i}) refers to {_name(k)}, but followers are 0..{n - 1}")
            if j == i:
                raise ValueError(f"edge ({j}, {i}) is a self-loop on {_name(i)}")
            if A[i, j]:
                raise ValueError(f"duplicate edge ({j}, {i})")
            if not (math.isfinite(w) and w > 0):
                raise ValueError(f"edge ({j}, {i}) needs a finite weight > 0, got {w}")
            A[i, j] = w
        b = np.zeros(n)
        for p in pinned:
            k = operator.index(p)
            if not 0 <= k < n:
                raise ValueError(f"pinned {_name(k)} is out of range 0..{n - 1}")
            if b[k]:
                raise ValueError(f"{_name(k)} is pinned twice")
            b[k] = 1.0
        return cls(A, b)

    @classmethod
    def from_networkx(cls, G) -> "Topology":
        """Build from a ``networkx.DiGraph`` in the paper's numbering.

        Node 0 is the leader and nodes 1..N the followers; an edge u -> v means v receives
        from u, weighted by its ``"weight"`` attribute (default 1).
        """
        if not G.is_directed() or G.is_multigraph():
            raise ValueError("G must be a networkx.DiGraph (directed, no parallel edges)")
        labels = list(G.nodes)
        odd = [v for v in labels if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0]
        if odd:
            raise ValueError(f"node labels must be 0 (leader) and 1..N (followers); got {odd[0]!r}")
        n = int(max(labels, default=0))
        missing = sorted(set(range(n + 1)) - set(int(v) for v in labels))
        if missing or n < 1:
            raise ValueError(
                "G must have nodes 0 (leader) and 1..N (followers); "
                f"missing node label(s): {', '.join(map(str, missing)) or '1'}"
            )
        A = np.zeros((n, n))
        b = np.zeros(n)
        for u, v, w in G.edges(data="weight", default=1.0):
            if v == 0:
                raise ValueError(f"edge {u} -> 0 points into the leader (node 0), which receives from nobody")
            if u == 0:
                b[v - 1] = w
            else:
                A[v - 1, u - 1] = w
        return cls(A, b)

    def to_networkx(self):
        """``networkx.DiGraph`` in the paper's numbering (leader 0, follower k as node k+1)."""
        import networkx as nx

        G = nx.DiGraph()
        G.add_nodes_from(range(self.n + 1))
        G.add_weighted_edges_from((0, i + 1, float(self.b[i])) for i in self.pinned)
        indptr, indices, weights = self.csr
        receivers = np.repeat(np.arange(self.n), np.diff(indptr))
        G.add_weighted_edges_from(zip((indices + 1).tolist(), (receivers + 1).tolist(), weights.tolist()))
        return G

    # ----------------------------------------------------------------- presets
    @classmethod
    def paper(cls) -> "Topology":
        """The 3-follower graph of the experiment (paper §5, Fig. 3).

        Fig. 3 itself is not legible in the OCR; the text only says the leader is node 0
        and that only part of the followers hear it.  This preset is a choice consistent
        with that: leader -> follower_0 only (b = [1, 0, 0]) and the directed ring
        follower_0 -> follower_1 -> follower_2 -> follower_0, i.e. ``ring(3)``.  D = [2, 1, 1].
        """
        return cls.from_edges(3, [(0, 1), (1, 2), (2, 0)], pinned=[0])

    @classmethod
    def chain(cls, n: int) -> "Topology":
        """Leader -> follower_0 -> follower_1 -> ... -> follower_{n-1}."""
        n = _count("n", n)
        return cls.from_edges(n, [(k, k + 1) for k in range(n - 1)], pinned=[0])

    @classmethod
    def ring(cls, n: int) -> "Topology":
        """Directed ring 0 -> 1 -> ... -> n-1 -> 0, only follower_0 hears the leader."""
        n = _count("n", n)
        edges = [(k, (k + 1) % n) for k in range(n)] if n > 1 else []
        return cls.from_edges(n, edges, pinned=[0])

    @classmethod
    def random(cls, n: int, seed, mean_in_degree: float = 2.0, n_pinned: int = 1) -> "Topology":
        """Seeded random digraph that always satisfies Assumption 1.

        A random spanning tree comes first: followers are taken in a random order, the
        first ``n_pinned`` hear the leader and every later one hears a uniformly chosen
        earlier one.  Uniform random extra edges j -> i (no self-loops or duplicates) are
        then added until the follower edges number ``round(mean_in_degree * n)`` — i.e.
        the mean count of follower in-neighbours — bounded below by the tree's
        ``n - n_pinned`` edges and above by ``n(n-1)``.  All weights are 1.
        """
        n = _count("n", n)
        n_pinned = _count("n_pinned", n_pinned)
        if n_pinned > n:
            raise ValueError(f"n_pinned must be <= n = {n}, got {n_pinned}")
        mean_in_degree = float(mean_in_degree)
        if not (math.isfinite(mean_in_degree) and mean_in_degree >= 0):
            raise ValueError(f"mean_in_degree must be finite and >= 0, got {mean_in_degree}")
        rng = np.random.default_rng(seed)

        order = rng.permutation(n)
        A = np.zeros((n, n))
        parent = rng.integers(0, np.arange(n_pinned, n)) if n > n_pinned else np.zeros(0, np.int64)
        A[order[n_pinned:], order[parent]] = 1.0
        b = np.zeros(n)
        b[order[:n_pinned]] = 1.0

        tree = n - n_pinned
        extra = min(round(mean_in_degree * n), n * (n - 1)) - tree
        free = n * (n - 1) - tree
        flat = A.reshape(-1)
        if extra > 0 and 2 * extra >= free:
            # Dense request: choosing among the free slots directly beats rejection.
            slots = np.flatnonzero(flat == 0)
            slots = slots[slots // n != slots % n]
            flat[rng.choice(slots, size=extra, replace=False)] = 1.0
            extra = 0
        while extra > 0:
            # At least half the slots are free, so each batch fills most of what is left.
            m = 2 * extra + 16
            i = rng.integers(0, n, m)
            j = (i + rng.integers(1, n, m)) % n  # never i: no self-loops
            lin = i * n + j
            lin = lin[flat[lin] == 0]
            _, first = np.unique(lin, return_index=True)
            lin = lin[np.sort(first)][:extra]  # keep draw order, so the result is uniform
            flat[lin] = 1.0
            extra -= lin.size
        return cls(A, b)


def _rebuild(cls, n, indptr, indices, weights, b) -> Topology:
    A = np.zeros((n, n))
    rows = np.repeat(np.arange(n), np.diff(indptr))
    A[rows, indices] = weights
    return cls(A, b)
