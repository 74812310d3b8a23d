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
simulation uses (``D``, neighbour tables, CSR arrays) is a cached read-only array, so
no per-step work or Python loops remain.  The graph is stored sparse (O(N + E)); the
dense ``A``, ``L``, ``B`` and ``H`` are built on access.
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

__all__ = ["Topology", "unreachable_followers", "LEMMA1_TOL", "MAX_WEIGHT"]

#: Lemma 1 is accepted when every eigenvalue of H has real part above this.
LEMMA1_TOL = 1e-12


def _name(i: int) -> str:
    return f"follower_{int(i)}"


def _names(idx: Iterable[int]) -> str:
    return ", ".join(_name(i) for i in idx)


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


#: Largest accepted edge or pinning weight: a_ij and b_i enter the observations (float32).
MAX_WEIGHT = 1e6


def _is_sparse(value) -> bool:
    """A scipy.sparse matrix or array, detected without importing scipy."""
    return type(value).__module__.startswith("scipy.sparse") and hasattr(value, "tocsr")


def _check_values(field: str, arr: np.ndarray, where) -> None:
    """Finite, non-negative and <= MAX_WEIGHT, else a ValueError naming the entry."""
    for ok, rule in (
        (np.isfinite(arr), "finite"),
        (arr >= 0, "non-negative"),
        (arr <= MAX_WEIGHT, f"<= {MAX_WEIGHT:g} (MAX_WEIGHT)"),
    ):
        if not ok.all():
            at = tuple(int(k) for k in np.argwhere(~ok)[0])
            raise ValueError(f"{field} must be {rule}; {field}{where(at)} = {arr[at]}")


def _weight(w) -> float:
    if isinstance(w, (bool, np.bool_)) or isinstance(w, (str, bytes)):
        raise ValueError(f"edge weights must be numbers, got {w!r}")
    try:
        return float(w)
    except (TypeError, ValueError):
        raise ValueError(f"edge weights must be numbers, got {w!r}") from None


def _dense_row_sums(n, indptr, indices, weights, rows) -> np.ndarray:
    """Σ_j a_ij per row, bit-identical to ``A.sum(axis=1)`` of the dense A.

    NumPy's pairwise summation groups a row's terms by column position, so where the
    order can matter (a row with three or more non-integer weights) the row is summed
    densely, a block of rows at a time (O(block·N) memory); elsewhere any order gives
    the same float.
    """
    out = np.bincount(rows, weights=weights, minlength=n).astype(np.float64)
    counts = np.diff(indptr)
    integral = np.all(weights == np.floor(weights)) and weights.sum() < 2.0**52
    if integral:
        return out
    redo = np.flatnonzero(counts >= 3)
    step = max(1, (1 << 22) // n)
    for start in range(0, redo.size, step):
        block = redo[start:start + step]
        dense = np.zeros((block.size, n))
        sel = np.concatenate([np.arange(indptr[r], indptr[r + 1]) for r in block])
        dense[np.repeat(np.arange(block.size), counts[block]), indices[sel]] = weights[sel]
        out[block] = dense.sum(axis=1)
    return out


def _unreachable_csr(n, indptr, indices, b) -> List[int]:
    """Followers the leader cannot reach over the CSR receive graph (row = receiver)."""
    receivers = np.repeat(np.arange(n), np.diff(indptr))
    senders = np.asarray(indices)
    # Out-lists grouped by sender, so one search step reads one contiguous slice.
    order = np.argsort(senders, kind="stable")
    out = receivers[order]
    start = np.searchsorted(senders[order], np.arange(n + 1))
    reached = np.asarray(b) > 0
    queue = deque(np.flatnonzero(reached).tolist())
    while queue:
        j = queue.popleft()
        for i in out[start[j]:start[j + 1]].tolist():
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return np.flatnonzero(~reached).tolist()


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
    b = np.asarray(b, dtype=np.float64)
    n = b.shape[0]
    if _is_sparse(A):
        M = A.tocsr()
        if M.shape != (n, n) or b.ndim != 1:
            raise ValueError(f"A must have shape (N, N) and b shape (N,); got {M.shape} and {b.shape}")
        M = M.copy()
        M.data = (M.data > 0).astype(np.float64)
        M.eliminate_zeros()
        M.sort_indices()
        return _unreachable_csr(n, M.indptr, M.indices, b)
    A = np.asarray(A, dtype=np.float64)
    if A.shape != (n, n) or b.ndim != 1:
        raise ValueError(f"A must have shape (N, N) and b shape (N,); got {A.shape} and {b.shape}")
    receivers, senders = np.nonzero(A > 0)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(receivers, minlength=n), out=indptr[1:])
    return _unreachable_csr(n, indptr, senders, b)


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


@dataclass(eq=False, repr=False, init=False)
class Topology:
    """Weighted digraph of N followers plus the virtual leader (paper §2.1).

    Parameters
    ----------
    A:
        ``(N, N)`` adjacency, a dense array or a ``scipy.sparse`` matrix;
        ``A[i, j] = a_ij > 0`` when follower ``i`` receives from follower ``j``.  Zero
        diagonal.
    b:
        ``(N,)`` pinning weights; ``b[i] > 0`` when follower ``i`` receives from the
        leader (the diagonal of the paper's ``B``).

    Every weight must be finite, non-negative and at most :data:`MAX_WEIGHT` (a larger
    one overflows the float32 observations).  Raises ``ValueError`` naming the field
    otherwise, and unless the graph satisfies Assumption 1 (directed spanning tree
    rooted at the leader) and Lemma 1 (every eigenvalue of ``H = L + B`` has real part
    > ``LEMMA1_TOL``).

    The adjacency is stored sparse (:attr:`csr`, O(N + E) memory); the dense ``A``,
    ``L``, ``B`` and ``H`` are built on access (O(N²) memory each).  Instances are
    immutable and compare by value.
    """

    # Dataclass fields (read-only properties below), so generic tools that walk
    # dataclasses (fingerprints, ``dataclasses.fields``) see the graph as ``(A, b)``.
    A: np.ndarray
    b: np.ndarray

    __slots__ = ("_n", "_indptr", "_indices", "_weights", "_b", "__dict__")

    def __init__(self, A, b) -> None:
        b = self._as_float("b", b)
        if _is_sparse(A):
            n, indptr, indices, weights = self._sparse_parts(A)
        else:
            n, indptr, indices, weights = self._dense_parts(A)
        if b.shape != (n,):
            hint = " (pass the diagonal of B, not B itself)" if b.ndim == 2 else ""
            raise ValueError(f"b must have shape (N,) = ({n},), got {b.shape}{hint}")
        _check_values("b", b, lambda k: list(k))
        self._init_parts(n, indptr, indices, weights, b)

    def _init_parts(self, n, indptr, indices, weights, b) -> None:
        object.__setattr__(self, "_n", int(n))
        object.__setattr__(self, "_indptr", _frozen(np.asarray(indptr, dtype=np.int64)))
        object.__setattr__(self, "_indices", _frozen(np.asarray(indices, dtype=np.int64)))
        object.__setattr__(self, "_weights", _frozen(np.asarray(weights, dtype=np.float64)))
        object.__setattr__(self, "_b", _frozen(b))
        lost = _unreachable_csr(self._n, self._indptr, self._indices, b)
        if lost:
            raise ValueError(
                "graph has no directed spanning tree rooted at the leader (Assumption 1): "
                f"the leader cannot reach {_names(lost)}"
            )
        self._check_lemma1()

    @classmethod
    def _from_parts(cls, n, indptr, indices, weights, b) -> "Topology":
        """From validated CSR parts (rows sorted, no zeros, no self-loops)."""
        self = cls.__new__(cls)
        self._init_parts(n, indptr, indices, weights, np.asarray(b, dtype=np.float64) + 0.0)
        return self

    def __setattr__(self, name, value):
        raise AttributeError(f"Topology is immutable; cannot set {name!r}")

    def __delattr__(self, name):
        raise AttributeError(f"Topology is immutable; cannot delete {name!r}")

    @classmethod
    def _dense_parts(cls, value):
        A = cls._as_float("A", value)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be a square (N, N) array, got shape {A.shape}")
        n = A.shape[0]
        if n < 1:
            raise ValueError("A must describe at least one follower (N >= 1), got shape (0, 0)")
        _check_values("A", A, lambda k: list(k))
        loops = np.flatnonzero(np.diag(A))
        if loops.size:
            raise ValueError(f"A must have a zero diagonal; self-loop on {_names(loops)}")
        rows, cols = np.nonzero(A)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return n, indptr, cols.astype(np.int64), A[rows, cols]

    @staticmethod
    def _sparse_parts(value):
        M = value.tocsr(copy=True)
        if M.ndim != 2 or M.shape[0] != M.shape[1]:
            raise ValueError(f"A must be a square (N, N) array, got shape {M.shape}")
        n = M.shape[0]
        if n < 1:
            raise ValueError("A must describe at least one follower (N >= 1), got shape (0, 0)")
        try:
            M = M.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"A must be a numeric array: {exc}") from None
        M.sum_duplicates()
        M.sort_indices()
        rows = np.repeat(np.arange(n), np.diff(M.indptr))
        data = M.data + 0.0
        _check_values("A", data, lambda k: [int(rows[k[0]]), int(M.indices[k[0]])])
        keep = data != 0
        rows, cols, data = rows[keep], M.indices[keep].astype(np.int64), data[keep]
        loops = np.unique(rows[rows == cols])
        if loops.size:
            raise ValueError(f"A must have a zero diagonal; self-loop on {_names(loops)}")
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return n, indptr, cols, data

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
        return self._n

    @property
    def b(self) -> np.ndarray:
        """``(N,)`` read-only pinning weights b_i."""
        return self._b

    @property
    def A(self) -> np.ndarray:
        """Dense ``(N, N)`` read-only adjacency, built on each access (O(N²) memory;
        :attr:`csr` and :attr:`A_sparse` hold the same graph in O(N + E))."""
        A = np.zeros((self.n, self.n))
        A[self._rows, self._indices] = self._weights
        return _frozen(A)

    @cached_property
    def _rows(self) -> np.ndarray:
        return _frozen(np.repeat(np.arange(self.n), np.diff(self._indptr)))

    @cached_property
    def _row_sums(self) -> np.ndarray:
        """Σ_j a_ij per row, bit-identical to the dense ``A.sum(axis=1)``."""
        return _frozen(_dense_row_sums(self.n, self._indptr, self._indices, self._weights, self._rows))

    @cached_property
    def D(self) -> np.ndarray:
        """``(N,)`` in-degrees including the leader, Σ_j a_ij + b_i (the 1/D_i of (10), (23))."""
        return _frozen(self._row_sums + self.b)

    @property
    def L(self) -> np.ndarray:
        """Dense graph Laplacian ``diag(Σ_j a_ij) − A`` of the follower graph (built on access)."""
        return _frozen(np.diag(self._row_sums) - self.A)

    @property
    def B(self) -> np.ndarray:
        """Dense leader adjacency ``B = diag(b)`` (built on access)."""
        return _frozen(np.diag(self.b))

    @property
    def H(self) -> np.ndarray:
        """Dense ``H = L + B`` (Lemma 1), equal to ``diag(D) − A`` (built on access)."""
        return _frozen(self.L + self.B)

    @cached_property
    def eigvals_H(self) -> np.ndarray:
        """Eigenvalues of ``H`` sorted by real part (dense, O(N³); Lemma 1: all Re > 0)."""
        lam = np.linalg.eigvals(self.H)
        return _frozen(lam[np.argsort(lam.real, kind="stable")])

    @property
    def A_sparse(self) -> "sp.csr_matrix":
        """``A`` as a ``scipy.sparse.csr_matrix`` (a copy)."""
        return self._A_sparse.copy()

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
    @property
    def csr(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(indptr, indices, weights)``: row i of A is ``indices[indptr[i]:indptr[i+1]]``
        (columns ascending), read-only."""
        return self._indptr, self._indices, self._weights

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
        return (
            self.n == other.n
            and np.array_equal(self._indptr, other._indptr)
            and np.array_equal(self._indices, other._indices)
            and np.array_equal(self._weights, other._weights)
            and np.array_equal(self.b, other.b)
        )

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
        weights = [1.0] * len(edges) if weights is None else [_weight(w) for w in weights]
        if len(weights) != len(edges):
            raise ValueError(f"weights has {len(weights)} entries for {len(edges)} edges")
        seen = set()
        rows, cols = [], []
        for e, w in zip(edges, weights):
            if len(e) != 2:
                raise ValueError(f"edge {e} must be a (j, i) pair")
            j, i = (operator.index(k) for k in e)
            for k in (j, i):
                if not 0 <= k < n:
                    raise ValueError(f"edge ({j}, {i}) refers to {_name(k)}, but followers are 0..{n - 1}")
            if j == i:
                raise ValueError(f"edge ({j}, {i}) is a self-loop on {_name(i)}")
            if (i, j) in seen:
                raise ValueError(f"duplicate edge ({j}, {i})")
            if not (math.isfinite(w) and 0 < w <= MAX_WEIGHT):
                raise ValueError(f"edge ({j}, {i}) needs a finite weight > 0 and <= {MAX_WEIGHT:g} (MAX_WEIGHT), got {w}")
            seen.add((i, j))
            rows.append(i)
            cols.append(j)
        b = np.zeros(n)
        for p in pinned:
            k = operator.index(p)
            if not 0 <= k < n:
                raise ValueError(f"pinned {_name(k)} is out of range 0..{n - 1}")
            if b[k]:
                raise ValueError(f"{_name(k)} is pinned twice")
            b[k] = 1.0
        return cls._from_coo(n, np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64), np.asarray(weights, dtype=np.float64), b)

    @classmethod
    def _from_coo(cls, n, rows, cols, weights, b) -> "Topology":
        """From distinct, validated edges (receiver ``rows``, sender ``cols``)."""
        order = np.lexsort((cols, rows))
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return cls._from_parts(n, indptr, cols[order], weights[order], b)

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
        import scipy.sparse as sp

        rows, cols, data = [], [], []
        b = np.zeros(n)
        for u, v, w in G.edges(data="weight", default=1.0):
            if v == 0:
                raise ValueError(f"edge {u} -> 0 points into the leader (node 0), which receives from nobody")
            if u == 0:
                b[v - 1] = w
            else:
                rows.append(v - 1)
                cols.append(u - 1)
                data.append(w)
        try:
            data = np.asarray(data, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"A must be a numeric array (edge weights): {exc}") from None
        return cls(sp.coo_matrix((data, (rows, cols)), shape=(n, n)), b)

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
        parent = rng.integers(0, np.arange(n_pinned, n)) if n > n_pinned else np.zeros(0, np.int64)
        # Edges as sorted linear indices i·n + j of the (never allocated) dense A.
        taken = np.sort(order[n_pinned:].astype(np.int64) * n + order[parent])
        b = np.zeros(n)
        b[order[:n_pinned]] = 1.0

        tree = n - n_pinned
        extra = min(round(mean_in_degree * n), n * (n - 1)) - tree
        free = n * (n - 1) - tree
        if extra > 0 and 2 * extra >= free:
            # Dense request: choosing among the free slots directly beats rejection.
            occupied = np.zeros(n * n, dtype=bool)
            occupied[taken] = True
            slots = np.flatnonzero(~occupied)
            slots = slots[slots // n != slots % n]
            taken = np.sort(np.concatenate([taken, rng.choice(slots, size=extra, replace=False)]))
            extra = 0
        while extra > 0:
            # At least half the slots are free, so each batch fills most of what is left.
            m = 2 * extra + 16
            i = rng.integers(0, n, m)
            j = (i + rng.integers(1, n, m)) % n  # never i: no self-loops
            lin = i * n + j
            pos = np.minimum(np.searchsorted(taken, lin), max(taken.size - 1, 0))
            lin = lin[taken[pos] != lin] if taken.size else lin
            _, first = np.unique(lin, return_index=True)
            lin = lin[np.sort(first)][:extra]  # keep draw order, so the result is uniform
            taken = np.sort(np.concatenate([taken, lin]))
            extra -= lin.size
        rows, cols = taken // n, taken % n
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return cls._from_parts(n, indptr, cols, np.ones(taken.size), b)


def _rebuild(cls, n, indptr, indices, weights, b) -> Topology:
    import scipy.sparse as sp

    # Through the validating constructor: a pickle is data from outside.
    return cls(sp.csr_matrix((np.asarray(weights, dtype=np.float64), indices, indptr), shape=(n, n)), b)
