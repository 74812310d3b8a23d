"""Bad env inputs get an error naming the parameter; documented limits hold."""
from __future__ import annotations

import re
import tracemalloc

import gymnasium
import numpy as np
import pytest
import scipy.sparse as sp

import ftform_env  # noqa: F401  (registers the ids)
from ftform_env import hmas_formation_v0, wmr_formation_v0
from ftform_env.channels import GraphSchedule
from ftform_env.config import LIMITS, HMASConfig, WMRConfig
from ftform_env.topology import MAX_WEIGHT, Topology

MODULES = [wmr_formation_v0, hmas_formation_v0]
IDS = ["wmr", "hmas"]


def _zeros(env):
    return {a: np.zeros(env.action_space(a).shape) for a in env.agents}


# ------------------------------------------------------------------ topology=
@pytest.mark.parametrize("spec", [Topology.paper().A, np.asarray(Topology.paper().A).tolist(), (Topology.paper().A, [1, 0, 0])])
def test_raw_array_topology_names_the_option_and_the_fix(spec):
    with pytest.raises(TypeError, match=r"topology must be .* or a Topology, got \w+ \(build one with Topology\(A, b\)"):
        wmr_formation_v0.parallel_env(topology=spec)


def test_topology_built_from_the_array_works():
    A = np.array(Topology.paper().A)
    env = wmr_formation_v0.parallel_env(topology=Topology(A, [1, 0, 0]))
    assert env.core.topology == Topology.paper()


def test_unknown_topology_name_and_n_followers_type():
    with pytest.raises(ValueError, match="topology must be 'paper'"):
        wmr_formation_v0.parallel_env(topology="grid")
    with pytest.raises(TypeError, match="n_followers must be an integer"):
        wmr_formation_v0.parallel_env(topology="chain", n_followers="4")
    with pytest.raises(TypeError, match="n_followers must be an integer"):
        wmr_formation_v0.parallel_env(topology=Topology.chain(4), n_followers=4.0)


# ------------------------------------------------------------------ seeds
@pytest.mark.parametrize("mod", MODULES, ids=IDS)
@pytest.mark.parametrize("seed, exc, pattern", [
    (-1, ValueError, r"seed must be an integer >= 0, got -1"),
    ("abc", TypeError, r"seed must be None or an integer >= 0, got 'abc'"),
    (1.5, TypeError, r"seed must be None or an integer >= 0, got 1.5"),
    (True, TypeError, r"seed must be None or an integer >= 0, got True"),
    ([1, 2], TypeError, r"seed must be None or an integer >= 0"),
])
def test_bad_reset_seed_names_seed(mod, seed, exc, pattern):
    env = mod.parallel_env()
    with pytest.raises(exc, match=pattern):
        env.reset(seed=seed)
    joint = gymnasium.make(f"ftform/{'WMR' if mod is wmr_formation_v0 else 'HMAS'}Formation-v0").unwrapped
    with pytest.raises(exc, match=pattern):
        joint.reset(seed=seed)


def test_numpy_integer_seeds_equal_python_ints():
    env = wmr_formation_v0.parallel_env()
    a, _ = env.reset(seed=np.int64(7))
    b, _ = env.reset(seed=7)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_vector_env_seeds_are_checked_per_entry():
    venv = wmr_formation_v0.vector_env(2)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        venv.reset(seed=-3)
    with pytest.raises(TypeError, match=r"seed\[0\] must be None or an integer"):
        venv.reset(seed=["a", 1])


@pytest.mark.parametrize("value, exc, pattern", [
    ("x", TypeError, "graph_seed must be an integer >= 0, got 'x'"),
    (-1, ValueError, "graph_seed must be an integer >= 0, got -1"),
    (2.0, TypeError, "graph_seed must be an integer"),
    (None, TypeError, "graph_seed must be an integer"),
])
def test_bad_graph_seed_names_graph_seed(value, exc, pattern):
    with pytest.raises(exc, match=pattern):
        wmr_formation_v0.parallel_env(topology="random", n_followers=5, graph_seed=value)
    with pytest.raises(exc, match=pattern):  # checked whatever the topology
        wmr_formation_v0.parallel_env(graph_seed=value)


# ------------------------------------------------------------------ numeric options
FLOAT_OPTIONS = ["dt", "message_bound", "formation_scale", "max_angular_accel", "w_effort", "divergence_radius"]
INT_OPTIONS = ["max_cycles", "substeps", "message_dim"]


@pytest.mark.parametrize("name", FLOAT_OPTIONS + INT_OPTIONS)
@pytest.mark.parametrize("bad", ["0.01", "100", True, b"1", None, [1.0]])
def test_numeric_options_reject_strings_and_bools_alike(name, bad):
    with pytest.raises(TypeError, match=rf"^{name} must be an? (number|integer), got"):
        WMRConfig.from_options(**{name: bad})


@pytest.mark.parametrize("name", INT_OPTIONS)
def test_integer_options_reject_floats(name):
    with pytest.raises(TypeError, match=rf"{name} must be an integer, got 3.0"):
        WMRConfig.from_options(**{name: 3.0})


def test_numpy_numbers_are_accepted_like_python_numbers():
    a = WMRConfig.from_options(dt=np.float32(0.02), max_cycles=np.int64(50))
    b = WMRConfig.from_options(dt=float(np.float32(0.02)), max_cycles=50)
    assert a.dt == b.dt and type(a.dt) is float and a.max_cycles == 50 and type(a.max_cycles) is int


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_every_limit_is_enforced_and_named(name):
    cls = HMASConfig if name in ("order", "dim", "max_input", "disturbance_amplitude", "init_spread", "w_derivatives") else WMRConfig
    limit = LIMITS[name]
    over = limit + 1 if isinstance(limit, int) else limit * 2
    opts = {name: over}
    if name == "n_followers":
        opts["topology"] = "chain"
    shown = f"{limit:g}" if isinstance(limit, float) else str(limit)
    with pytest.raises(ValueError, match="^" + re.escape(f"{name} must be <= {shown}, got")):
        cls.from_options(**opts)


@pytest.mark.parametrize("mod", MODULES, ids=IDS)
def test_initial_state_magnitude_is_bounded(mod):
    from ftform_env.config import MAX_STATE

    env = mod.parallel_env()
    shape = env.core.initial_state(np.random.default_rng(0)).shape
    obs, _ = env.reset(seed=0, options={"initial_state": np.full(shape, MAX_STATE)})
    assert all(np.isfinite(o).all() for o in obs.values())
    with pytest.raises(ValueError, match=r"options\['initial_state'\] must be finite and at most 1e\+30"):
        env.reset(seed=0, options={"initial_state": np.full(shape, 1e300)})
    venv = mod.vector_env(2)
    with pytest.raises(ValueError, match=r"options\['initial_state'\] must be finite and at most 1e\+30"):
        venv.reset(seed=0, options={"initial_state": np.full((2,) + shape, -1e300)})


def test_team_reward_and_render_mode_types():
    with pytest.raises(TypeError, match="team_reward must be True or False"):
        WMRConfig.from_options(team_reward="yes")
    with pytest.raises(ValueError, match="render_mode must be None"):
        WMRConfig.from_options(render_mode=["rgb_array"])


# ------------------------------------------------------------------ graph weights
def test_huge_edge_weight_rejected_naming_the_edge():
    with pytest.raises(ValueError, match=r"edge \(0, 1\) needs a finite weight > 0 and <= 1e\+06 \(MAX_WEIGHT\), got 1e\+300"):
        Topology.from_edges(3, [(0, 1), (1, 2)], [0], weights=[1e300, 1.0])


@pytest.mark.parametrize("field", ["A", "b"])
def test_huge_matrix_weight_rejected_naming_the_field(field):
    A = np.array(Topology.paper().A)
    b = np.array([1.0, 0, 0])
    (A if field == "A" else b)[(1, 0) if field == "A" else 0] = 1e300
    with pytest.raises(ValueError, match=rf"^{field} must be <= 1e\+06 \(MAX_WEIGHT\); {field}\[") as info:
        Topology(A, b)
    assert "1e+300" in str(info.value)
    with pytest.raises(ValueError, match=rf"^{field} must be <= 1e\+06"):
        Topology(sp.csr_matrix(A), b)


@pytest.mark.parametrize("mod", MODULES, ids=IDS)
def test_largest_weight_gives_finite_observations(mod):
    topo = Topology.from_edges(3, [(0, 1), (1, 2), (2, 0)], [0], weights=[MAX_WEIGHT, MAX_WEIGHT, 1.0])
    env = mod.parallel_env(topology=topo, max_cycles=20, message_dim=1)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        assert all(np.isfinite(o).all() for o in obs.values())
        obs, rew, *_ = env.step({a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents})
        assert all(np.isfinite(r) for r in rew.values())


# ------------------------------------------------------------------ actions
BAD_ACTIONS = [
    (lambda shape: np.zeros(shape, dtype=complex), "complex128"),
    (lambda shape: np.zeros(shape, dtype=bool), "bool"),
    (lambda shape: ["0.1"] * shape[0], "<U3"),
    (lambda shape: np.array([None] * shape[0]), "object"),
]


@pytest.mark.parametrize("mod", MODULES, ids=IDS)
@pytest.mark.parametrize("make, dtype", BAD_ACTIONS, ids=["complex", "bool", "strings", "object"])
def test_non_real_actions_rejected_naming_the_agent(mod, make, dtype):
    env = mod.parallel_env(max_cycles=10)
    env.reset(seed=0)
    shape = env.action_space("follower_0").shape
    acts = _zeros(env)
    acts["follower_1"] = make(shape)
    with pytest.raises(TypeError, match=rf"action for follower_1 must be real numbers \(float or int\), got dtype {dtype}"):
        env.step(acts)
    assert env.core.steps[0] == 0  # nothing advanced
    with pytest.raises(TypeError, match=rf"actions must be real numbers.*{dtype}"):
        env.step_arrays(np.stack([make(shape)] * env.core.n))


@pytest.mark.parametrize("make, dtype", BAD_ACTIONS, ids=["complex", "bool", "strings", "object"])
def test_non_real_actions_rejected_by_joint_vector_and_core(make, dtype):
    joint = gymnasium.make("ftform/WMRFormation-v0").unwrapped
    joint.reset(seed=0)
    with pytest.raises(TypeError, match=rf"action must be real numbers.*{dtype}"):
        joint.step(make((6,)))
    venv = wmr_formation_v0.vector_env(2)
    venv.reset(seed=0)
    with pytest.raises(TypeError, match=rf"actions must be real numbers.*{dtype}"):
        venv.step(np.stack([make((6,))] * 2))
    with pytest.raises(TypeError, match=rf"actions must be real numbers.*{dtype}"):
        venv.core.step(np.stack([np.stack([make((2,))] * 3)] * 2))


def test_integer_actions_still_accepted():
    env = wmr_formation_v0.parallel_env(max_cycles=3)
    env.reset(seed=0)
    a = env.step({k: np.zeros(2, dtype=np.int64) for k in env.agents})[0]
    env.reset(seed=0)
    b = env.step({k: np.zeros(2) for k in env.agents})[0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_ragged_actions_name_the_problem():
    env = wmr_formation_v0.parallel_env(max_cycles=3)
    env.reset(seed=0)
    acts = _zeros(env)
    acts["follower_2"] = [[0.0], [0.0, 1.0]]
    with pytest.raises(ValueError, match="action for follower_2"):
        env.step(acts)


# ------------------------------------------------------------------ step before reset
@pytest.mark.parametrize("mod", MODULES, ids=IDS)
def test_step_before_first_reset_says_so(mod):
    env = mod.parallel_env(max_cycles=2)
    acts = {a: np.zeros(env.action_space(a).shape) for a in env.possible_agents}
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step(acts)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step({})
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        env.step_arrays(np.zeros((env.core.n, env.core.action_dim)))
    joint = mod.gym_env()
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        joint.step(np.zeros(joint.action_space.shape))
    env.reset(seed=0)
    env.step(acts)
    env.step(acts)
    with pytest.raises(RuntimeError, match="finished episode"):
        env.step(acts)


# ------------------------------------------------------------------ sparse topology
def test_large_team_holds_no_dense_matrix():
    n = 10_000
    tracemalloc.start()
    try:
        topo = Topology.chain(n)
        sched = GraphSchedule.single(topo)
        cfg = WMRConfig.from_options(topology=topo, max_cycles=5)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # One dense N×N float64 array alone would be 800 MB.
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.1f} MiB"
    assert sched.src.size == n - 1 and cfg.schedule.K == 1
    indptr, indices, weights = topo.csr
    assert indptr.nbytes + indices.nbytes + weights.nbytes < 1 * 2**20


def test_dense_views_agree_with_sparse_storage():
    t = Topology.random(40, seed=2, mean_in_degree=3.0, n_pinned=2)
    A = t.A
    assert A.shape == (40, 40) and not A.flags.writeable
    np.testing.assert_array_equal(t.A_sparse.toarray(), A)
    np.testing.assert_array_equal(t.H, np.diag(A.sum(axis=1) + t.b) - A)
    assert Topology(sp.csr_matrix(A), t.b) == t == Topology(A, t.b)
    assert Topology(sp.coo_matrix(A), t.b) == t
    with pytest.raises(AttributeError, match="immutable"):
        t.foo = 1


def test_topology_still_walks_as_the_dataclass_a_b():
    # Tools that walk dataclasses (config fingerprints of saved agents) see (A, b), as
    # before the storage became sparse, and never the cached helpers.
    import dataclasses

    t = Topology.paper()
    t.D, t.neighbor_table  # populate caches
    assert dataclasses.is_dataclass(t)
    assert [(f.name, getattr(t, f.name).tolist()) for f in dataclasses.fields(t)] == [
        ("A", np.array(Topology.paper().A).tolist()), ("b", [1.0, 0.0, 0.0])]


def test_sparse_input_validated_like_dense():
    A = sp.csr_matrix(np.array(Topology.paper().A))
    bad = A.copy()
    bad[1, 1] = 1.0
    with pytest.raises(ValueError, match="self-loop on follower_1"):
        Topology(bad, [1, 0, 0])
    neg = A.copy()
    neg[1, 0] = -1.0
    with pytest.raises(ValueError, match=r"A must be non-negative; A\[1, 0\] = -1.0"):
        Topology(neg, [1, 0, 0])
    with pytest.raises(ValueError, match="square"):
        Topology(sp.csr_matrix(np.zeros((2, 3))), [1, 0])


def test_large_realistic_team_holds_no_dense_matrix():
    # qbot_realistic switches between the graph and its symmetric closure: both schedules sparse
    n = 10_000
    tracemalloc.start()
    try:
        cfg = WMRConfig.from_options(topology=Topology.chain(n), scenario="qbot_realistic", max_cycles=5)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.1f} MiB"
    sched = cfg.schedule
    assert sched.switching and sched.T == 2 and sched.src.size == 2 * (n - 1) and sched.K == 2


def test_switching_schedule_matches_the_dense_construction():
    # the CSR schedule gives the arrays the dense per-row construction gives
    rng = np.random.default_rng(0)
    graphs = []
    for _ in range(3):
        A = (rng.uniform(size=(7, 7)) < 0.35) * rng.uniform(0.5, 2.0, size=(7, 7))
        np.fill_diagonal(A, 0.0)
        graphs.append((A, (rng.uniform(size=7) < 0.5).astype(float)))
    s = GraphSchedule(graphs, dwell_steps=3)
    union = sum(A > 0 for A, _ in graphs)
    dst, src = np.nonzero(union)
    np.testing.assert_array_equal(s.dst, dst)
    np.testing.assert_array_equal(s.src, src)
    edge = {(i, j): e for e, (i, j) in enumerate(zip(dst, src))}
    for t, (A, b) in enumerate(graphs):
        np.testing.assert_array_equal(s.b[t], b)
        for i in range(7):
            js = np.flatnonzero(A[i] > 0)
            np.testing.assert_array_equal(s.slot_edge[t, i, :js.size], [edge[(i, j)] for j in js])
            np.testing.assert_array_equal(s.slot_edge[t, i, js.size:], -1)
            np.testing.assert_array_equal(s.slot_weight[t, i, :js.size], A[i, js])
    assert s.K == max(int((A > 0).sum(axis=1).max()) for A, _ in graphs)
