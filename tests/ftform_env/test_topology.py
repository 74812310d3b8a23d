"""Tests for ftform_env.topology: Assumption 1, Lemma 1 (H = L + B), constructors, presets."""
from __future__ import annotations

import copy
import pickle
import re
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import breadth_first_order

from ftform_env.topology import Topology, unreachable_followers

TOPOLOGY_FILE = Path(__file__).resolve().parents[2] / "ftform_env" / "topology.py"


def reachable_by_powers(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Independent Assumption-1 check: walks leader -> i in the augmented graph.

    Node 0 is the leader, node k+1 follower_k; M[r, s] = 1 when r receives from s, so
    ((I + M)^N)[r, 0] > 0 exactly when r can be reached from the leader.
    """
    n = len(b)
    M = np.zeros((n + 1, n + 1), dtype=np.int64)
    M[1:, 1:] = np.asarray(A) > 0
    M[1:, 0] = np.asarray(b) > 0
    walks = np.linalg.matrix_power(np.eye(n + 1, dtype=np.int64) + M, n)
    return walks[1:, 0] > 0


def names_in(message: str) -> set:
    return set(re.findall(r"follower_\d+", message))


# ------------------------------------------------------------------ H = L + B by hand
def test_paper_graph_matrices_by_hand():
    t = Topology.paper()
    # leader -> f0, ring f0 -> f1 -> f2 -> f0 (row = receiver)
    A = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)
    L = np.array([[1, 0, -1], [-1, 1, 0], [0, -1, 1]], dtype=float)
    B = np.diag([1.0, 0.0, 0.0])
    H = np.array([[2, 0, -1], [-1, 1, 0], [0, -1, 1]], dtype=float)
    np.testing.assert_array_equal(t.A, A)
    np.testing.assert_array_equal(t.b, [1, 0, 0])
    np.testing.assert_array_equal(t.L, L)
    np.testing.assert_array_equal(t.B, B)
    np.testing.assert_array_equal(t.H, H)
    np.testing.assert_array_equal(t.H, t.L + t.B)
    np.testing.assert_array_equal(t.D, [2, 1, 1])
    assert t.n == 3 and t.pinned == (0,)
    assert sorted(t.edges) == [(0, 1), (1, 2), (2, 0)]
    # det(H) = (2 - 0)(1)(1) - 1 = 1 and trace 4, by hand
    assert np.prod(t.eigvals_H).real == pytest.approx(1.0)
    assert np.sum(t.eigvals_H).real == pytest.approx(4.0)
    assert np.all(t.eigvals_H.real > 0)


def test_chain_preset_by_hand():
    t = Topology.chain(4)
    np.testing.assert_array_equal(t.D, np.ones(4))
    np.testing.assert_array_equal(t.H, np.eye(4) - np.eye(4, k=-1))
    np.testing.assert_allclose(t.eigvals_H, np.ones(4))
    assert t.pinned == (0,)
    assert t.edges == [(0, 1), (1, 2), (2, 3)]
    assert t.max_in_degree == 1


def test_ring_preset_by_hand():
    t = Topology.ring(4)
    np.testing.assert_array_equal(t.D, [2, 1, 1, 1])
    H = np.eye(4) - np.eye(4, k=-1)
    H[0, 0], H[0, 3] = 2.0, -1.0
    np.testing.assert_array_equal(t.H, H)
    assert sorted(t.edges) == [(0, 1), (1, 2), (2, 3), (3, 0)]
    one = Topology.ring(1)
    np.testing.assert_array_equal(one.H, [[1.0]])
    assert one.edges == [] and one.max_in_degree == 0


@pytest.mark.parametrize("bad", [0, -3])
def test_presets_reject_empty(bad):
    with pytest.raises(ValueError, match="n must be >= 1"):
        Topology.chain(bad)
    with pytest.raises(ValueError, match="n must be >= 1"):
        Topology.ring(bad)


# ------------------------------------------------------------------ Assumption 1
def test_unreachable_followers_are_named_exactly():
    # f0 pinned, f0 -> f3; f1 <-> f2 only hear each other.
    A = np.zeros((4, 4))
    A[3, 0] = A[1, 2] = A[2, 1] = 1.0
    b = np.array([1.0, 0, 0, 0])
    assert unreachable_followers(A, b) == [1, 2]
    with pytest.raises(ValueError, match=r"Assumption 1") as info:
        Topology(A, b)
    msg = str(info.value)
    assert msg.endswith("the leader cannot reach follower_1, follower_2")
    assert names_in(msg) == {"follower_1", "follower_2"}


def test_no_pinned_follower_is_rejected():
    with pytest.raises(ValueError, match="cannot reach follower_0, follower_1, follower_2"):
        Topology(Topology.ring(3).A, np.zeros(3))


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_accepted_iff_spanning_tree(data):
    n = data.draw(st.integers(1, 7), label="N")
    A = np.array(data.draw(st.lists(st.integers(0, 1), min_size=n * n, max_size=n * n)), float)
    A = A.reshape(n, n)
    np.fill_diagonal(A, 0.0)
    b = np.array(data.draw(st.lists(st.sampled_from([0.0, 0.5, 1.0, 3.0]), min_size=n, max_size=n)))
    reach = reachable_by_powers(A, b)
    assert unreachable_followers(A, b) == np.flatnonzero(~reach).tolist()
    try:
        t = Topology(A, b)
    except ValueError as exc:
        assert not reach.all()
        assert names_in(str(exc)) == {f"follower_{k}" for k in np.flatnonzero(~reach)}
    else:
        assert reach.all()
        assert np.all(np.linalg.eigvals(A.sum(1) * np.eye(n) - A + np.diag(b)).real > 0)
        np.testing.assert_array_equal(t.H, np.diag(A.sum(1) + b) - A)


# ------------------------------------------------------------------ Lemma 1
def test_lemma1_threshold_is_enforced():
    # Reachable (Assumption 1 holds) but H = [[1e-13]] is numerically singular.
    with pytest.raises(ValueError, match=r"Lemma 1"):
        Topology([[0.0]], [1e-13])
    assert Topology([[0.0]], [1e-9]).eigvals_H[0] == pytest.approx(1e-9)


def test_weakly_pinned_chain_passes_lemma1():
    # Tiny pinning weight makes the cheap certificate loose; the spectrum is still 1e-6.
    t = Topology(Topology.chain(5).A, [1e-6, 0, 0, 0, 0])
    assert t.eigvals_H.real.min() == pytest.approx(1e-6)


# ------------------------------------------------------------------ field validation
@pytest.mark.parametrize(
    "A, b, field, pattern",
    [
        ([[0, -1], [1, 0]], [1, 0], "A", "non-negative"),
        ([[0, 1], [1, 0]], [1, -0.5], "b", "non-negative"),
        ([[0, np.nan], [1, 0]], [1, 0], "A", "finite"),
        ([[0, 1], [1, 0]], [np.inf, 0], "b", "finite"),
        ([[0, 1, 0], [1, 0, 0]], [1, 0], "A", "square"),
        ([[0, 1], [1, 0]], [1, 0, 0], "b", "shape"),
        ([[0, 1], [1, 0]], np.eye(2), "b", "shape"),
        (np.zeros((0, 0)), [], "A", "N >= 1"),
        ([[0, "x"], [1, 0]], [1, 0], "A", "numeric"),
    ],
)
def test_bad_fields_rejected_naming_the_field(A, b, field, pattern):
    with pytest.raises(ValueError, match=pattern) as info:
        Topology(A, b)
    assert str(info.value).startswith(field + " ")


def test_self_loop_names_the_follower():
    A = Topology.ring(3).A.copy()
    A[2, 2] = 1.0
    with pytest.raises(ValueError, match=r"zero diagonal; self-loop on follower_2$"):
        Topology(A, [1, 0, 0])


def test_arrays_are_read_only_copies():
    A = np.array(Topology.paper().A)
    b = np.array([1.0, 0, 0])
    t = Topology(A, b)
    A[0, 1] = 5.0
    b[1] = 7.0
    assert t.A[0, 1] == 0.0 and t.b[1] == 0.0
    for arr in (t.A, t.b, t.D, t.H, t.L, t.B, t.neighbor_table, t.neighbor_weights, *t.csr, t.is_pinned):
        assert arr.dtype in (np.float64, np.int64, np.bool_)
        with pytest.raises(ValueError):
            arr.flat[0] = 1
    with pytest.raises(AttributeError):
        t.A = A  # immutable


# ------------------------------------------------------------------ constructors
def test_from_edges_matches_adjacency():
    t = Topology.from_edges(3, [(0, 1), (1, 2), (0, 2)], pinned=[0, 2], weights=[2.0, 0.5, 3.0])
    A = np.array([[0, 0, 0], [2.0, 0, 0], [3.0, 0.5, 0]])
    assert t == Topology.from_adjacency(A, [1, 0, 1])
    np.testing.assert_array_equal(t.is_pinned, [True, False, True])


@pytest.mark.parametrize(
    "edges, pinned, weights, pattern",
    [
        ([(0, 1), (1, 1)], [0], None, r"edge \(1, 1\) is a self-loop on follower_1"),
        ([(0, 1), (0, 5)], [0], None, r"edge \(0, 5\) refers to follower_5"),
        ([(-1, 1)], [0], None, r"edge \(-1, 1\) refers to follower_-1"),
        ([(0, 1), (1, 2), (0, 1)], [0], None, r"duplicate edge \(0, 1\)"),
        ([(0, 1), (1, 2)], [0], [1.0, -2.0], r"edge \(1, 2\) needs a finite weight > 0"),
        ([(0, 1), (1, 2)], [0], [1.0], r"weights has 1 entries for 2 edges"),
        ([(0, 1, 2)], [0], None, r"must be a \(j, i\) pair"),
        ([(0, 1), (1, 2)], [3], None, r"pinned follower_3 is out of range"),
        ([(0, 1), (1, 2)], [0, 0], None, r"follower_0 is pinned twice"),
    ],
)
def test_from_edges_errors(edges, pinned, weights, pattern):
    with pytest.raises(ValueError, match=pattern):
        Topology.from_edges(3, edges, pinned, weights)


@pytest.mark.parametrize(
    "t",
    [Topology.paper(), Topology.chain(5), Topology.random(20, seed=3, mean_in_degree=3.0, n_pinned=2)],
    ids=["paper", "chain", "random"],
)
def test_networkx_round_trip(t):
    G = t.to_networkx()
    assert isinstance(G, nx.DiGraph)
    assert sorted(G.nodes) == list(range(t.n + 1))
    assert {v for _, v in G.out_edges(0)} == {i + 1 for i in t.pinned}
    assert G.in_degree(0) == 0
    assert Topology.from_networkx(G) == t


def test_from_networkx_weights_and_numbering():
    G = nx.DiGraph()
    G.add_edge(0, 2, weight=2.5)  # leader -> follower_1
    G.add_edge(2, 1)  # follower_1 -> follower_0, default weight 1
    G.add_edge(1, 3, weight=0.5)  # follower_0 -> follower_2
    t = Topology.from_networkx(G)
    np.testing.assert_array_equal(t.b, [0, 2.5, 0])
    np.testing.assert_array_equal(t.A, [[0, 1, 0], [0, 0, 0], [0.5, 0, 0]])


def test_from_networkx_errors():
    into_leader = nx.DiGraph([(0, 1), (1, 0)])
    with pytest.raises(ValueError, match=r"1 -> 0 points into the leader"):
        Topology.from_networkx(into_leader)
    gap = nx.DiGraph([(0, 1), (1, 3)])
    with pytest.raises(ValueError, match=r"missing node label\(s\): 2$"):
        Topology.from_networkx(gap)
    no_leader = nx.DiGraph([(1, 2)])
    with pytest.raises(ValueError, match=r"missing node label\(s\): 0$"):
        Topology.from_networkx(no_leader)
    named = nx.DiGraph([(0, "a")])
    with pytest.raises(ValueError, match=r"node labels must be 0 \(leader\) and 1..N"):
        Topology.from_networkx(named)
    with pytest.raises(ValueError, match="DiGraph"):
        Topology.from_networkx(nx.Graph([(0, 1)]))
    unreachable = nx.DiGraph([(0, 1), (3, 2), (2, 3)])
    with pytest.raises(ValueError, match="cannot reach follower_1, follower_2$"):
        Topology.from_networkx(unreachable)


# ------------------------------------------------------------------ random preset
def test_random_large_has_spanning_tree_and_target_degree():
    t = Topology.random(1024, seed=0)
    # Independent reachability: scipy BFS from the leader (node 0) on the send graph.
    n = t.n
    send = sp.lil_matrix((n + 1, n + 1))
    send[1:, 1:] = t.A.T  # send[j, i] = a_ij: j -> i
    send[0, 1:] = t.b
    reached = breadth_first_order(send.tocsr(), 0, directed=True, return_predecessors=False)
    assert len(reached) == n + 1
    in_degree = (t.A > 0).sum(axis=1)
    assert abs(in_degree.mean() - 2.0) < 0.01
    assert t.pinned == tuple(np.flatnonzero(t.b).tolist()) and len(t.pinned) == 1
    assert np.all(np.diag(t.A) == 0) and set(np.unique(t.A)) <= {0.0, 1.0}


def test_random_is_deterministic_in_seed():
    a, b, c = Topology.random(1024, seed=0), Topology.random(1024, seed=0), Topology.random(1024, seed=1)
    assert a == b and hash(a) == hash(b)
    assert a != c


@pytest.mark.parametrize("n, mean, n_pinned, edges", [(6, 10.0, 1, 30), (6, 0.0, 2, 4), (1, 5.0, 1, 0), (40, 6.0, 3, 240)])
def test_random_edge_count_is_capped(n, mean, n_pinned, edges):
    t = Topology.random(n, seed=7, mean_in_degree=mean, n_pinned=n_pinned)
    assert len(t.edges) == edges
    assert len(t.pinned) == n_pinned


def test_random_argument_checks():
    with pytest.raises(ValueError, match="n_pinned must be <= n"):
        Topology.random(3, seed=0, n_pinned=4)
    with pytest.raises(ValueError, match="mean_in_degree"):
        Topology.random(3, seed=0, mean_in_degree=-1.0)


# ------------------------------------------------------------------ neighbour tables
@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 30), seed=st.integers(0, 2**32 - 1), mean=st.floats(0.0, 6.0))
def test_neighbor_views_consistent_with_A(n, seed, mean):
    rng = np.random.default_rng(seed)
    base = Topology.random(n, seed=seed, mean_in_degree=mean)
    # Non-unit weights so a swapped weight/index would show.
    t = Topology(base.A * rng.uniform(0.5, 2.0, size=base.A.shape), base.b)
    A = t.A
    K = max(t.max_in_degree, 1)
    assert t.max_in_degree == int((A > 0).sum(1).max())
    assert t.neighbor_table.shape == (n, K) and t.neighbor_weights.shape == (n, K)

    rebuilt = np.zeros_like(A)
    rows = np.repeat(np.arange(n), K).reshape(n, K)
    real = t.neighbor_table >= 0
    rebuilt[rows[real], t.neighbor_table[real]] = t.neighbor_weights[real]
    np.testing.assert_array_equal(rebuilt, A)
    assert np.all(t.neighbor_weights[~real] == 0)

    indptr, indices, weights = t.csr
    np.testing.assert_array_equal(sp.csr_matrix((weights, indices, indptr), shape=(n, n)).toarray(), A)
    for i in range(n):
        np.testing.assert_array_equal(t.in_neighbors(i), np.flatnonzero(A[i]))
    assert sorted(t.edges) == sorted(zip(*np.nonzero(A.T)))


def test_neighbor_table_with_no_follower_edges():
    t = Topology(np.zeros((3, 3)), [1.0, 2.0, 1.0])
    assert t.max_in_degree == 0
    np.testing.assert_array_equal(t.neighbor_table, -np.ones((3, 1)))
    np.testing.assert_array_equal(t.neighbor_weights, np.zeros((3, 1)))
    with pytest.raises(IndexError, match="follower_3"):
        t.in_neighbors(3)


# ------------------------------------------------------------------ value semantics
def test_pickle_and_copy_round_trip():
    t = Topology.random(64, seed=5, mean_in_degree=3.0, n_pinned=4)
    t.H  # populate caches; they must not leak into the pickle's identity
    for u in (pickle.loads(pickle.dumps(t)), copy.deepcopy(t)):
        assert u == t and hash(u) == hash(t) and u is not t
        assert not u.A.flags.writeable and not u.b.flags.writeable
        np.testing.assert_array_equal(u.H, t.H)


def test_equality_is_by_value():
    p = Topology.paper()
    assert p == Topology.from_adjacency(p.A.copy(), p.b.copy())
    assert p == Topology.ring(3)  # the paper preset is the 3-ring by construction
    assert len({p, Topology.paper(), Topology.chain(3)}) == 2
    assert p != Topology(p.A * 2, p.b)
    assert p != Topology.chain(3)
    assert p != "paper"


def test_describe_and_repr():
    text = Topology.paper().describe()
    assert "3 followers" in text and "3 edges" in text and "follower_0" in text
    assert "follower_1" not in text
    assert repr(Topology.chain(4)) == "Topology(n=4, edges=3, pinned=(0,))"


def test_module_import_does_not_import_networkx():
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('topology', {str(TOPOLOGY_FILE)!r})\n"
        "mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)\n"
        "assert mod.Topology.paper().n == 3\n"
        "assert 'networkx' not in sys.modules, 'networkx imported eagerly'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
