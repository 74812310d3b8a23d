"""The graph schedule and the link channel of ``ftform_env.channels``, driven directly.

The link channel is checked against a reference written here from its documented model,
one team and one edge at a time: each step every edge delivers the payload its sender
produced ``d`` steps earlier (``d`` = ``delay``, or ``delay + ⌊u·(span + 1)⌋`` clipped to
the span for a random delay), unless the message is lost (probability ``loss``, or
``burst_loss`` in the bad state of the Gilbert–Elliott chain: good → bad with
probability ``burst_enter``, bad → good with ``burst_exit``); the receiver keeps the
freshest payload it ever got, and ``age`` is the steps since that payload was produced.
The uniforms are the counter-based stream of the team's key and the step: lanes
[0, E) the delays, [E, 2E) the burst transitions, [2E, 3E) the losses.  Hand-worked
cases without randomness (certain loss, deterministic alternation of the burst chain,
constant delays) pin the model independently of the stream layout.
"""
import math

import numpy as np
import pytest

from ftform_env import counter_rng
from ftform_env.channels import GraphSchedule, LinkChannel
from ftform_env.conditions import LinkConfig, SwitchingConfig
from ftform_env.topology import Topology

SRC = np.array([0, 2, 1, 1])  # edge e carries sender SRC[e]'s payload (follower 1 sends twice)
N_SRC, P = 3, 2
KEYS = np.array([1, 2**60 + 3, 12345], dtype=np.uint64)


def _payload(step, B=3):
    """Payload of every sender at ``step``: the value encodes (team, step, sender, component)."""
    b = np.arange(B)[:, None, None]
    j = np.arange(N_SRC)[None, :, None]
    p = np.arange(P)[None, None, :]
    return 1000.0 * b + 10.0 * step + j + 0.1 * p


def _reference(cfg, key, steps, payloads, initial):
    """One team's link channel, scalar per edge, from the documented model.

    Returns the held payloads (S, E, P), their ages (S, E) and the burst states (S, E)
    after each transmission ``steps[s]`` of ``payloads[s]`` (n_src, P); ``initial``
    (n_src, P) is the payload at the reset.
    """
    E = SRC.size
    produced = {}
    held = [initial[SRC[e]].copy() for e in range(E)]
    held_gen = [0] * E
    bad = [False] * E
    out_held, out_age, out_bad = [], [], []
    for st, pay in zip(steps, payloads):
        produced[st] = pay
        u = counter_rng.uniform(np.array([key], dtype=np.uint64), np.array([st]), 3 * E)[0]
        for e in range(E):
            if cfg.max_delay is None:
                d = cfg.delay
            else:
                span = cfg.max_delay - cfg.delay
                d = cfg.delay + min(int(math.floor(u[e] * (span + 1))), span)
            if cfg.burst_enter > 0:
                bad[e] = (u[E + e] >= cfg.burst_exit) if bad[e] else (u[E + e] < cfg.burst_enter)
                p_loss = cfg.burst_loss if bad[e] else cfg.loss
            else:
                p_loss = cfg.loss
            gen = max(st - d, 0)  # before t = 0 the senders sent their initial payload
            if u[2 * E + e] >= p_loss and gen >= held_gen[e]:
                held[e] = produced[gen][SRC[e]].copy()
                held_gen[e] = gen
        out_held.append(np.array(held))
        out_age.append([st - g for g in held_gen])
        out_bad.append(list(bad))
    return np.array(out_held), np.array(out_age, dtype=float), np.array(out_bad)


def _run(cfg, steps=40, B=3):
    ch = LinkChannel(cfg, B, SRC, P)
    ch.reset(np.arange(B), KEYS[:B], _payload(-1, B))  # the reset payload differs from every step's
    held, age, bad = [], [], []
    for s in range(steps):
        got = ch.transmit(np.full(B, s), _payload(s, B))
        held.append(got.copy())
        age.append(ch.age.copy())
        bad.append(ch.bad.copy())
    return ch, np.array(held), np.array(age), np.array(bad)


CONFIGS = {
    "constant-delay": LinkConfig(delay=2),
    "random-delay": LinkConfig(delay=1, max_delay=4),
    "loss": LinkConfig(loss=0.4),
    "bursts": LinkConfig(loss=0.1, burst_enter=0.25, burst_exit=0.3, burst_loss=0.9),
    "everything": LinkConfig(delay=1, max_delay=3, loss=0.2, burst_enter=0.2, burst_exit=0.5, burst_loss=0.8),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_link_channel_is_the_documented_model(name):
    cfg = CONFIGS[name]
    steps = 40
    ch, held, age, bad = _run(cfg, steps)
    for b in range(3):
        initial = _payload(-1)[b]
        want_held, want_age, want_bad = _reference(cfg, int(KEYS[b]), list(range(steps)),
                                                   [_payload(s)[b] for s in range(steps)], initial)
        np.testing.assert_array_equal(held[:, b], want_held, err_msg=f"{name} team {b}")
        np.testing.assert_array_equal(age[:, b], want_age, err_msg=f"{name} team {b}")
        np.testing.assert_array_equal(bad[:, b], want_bad, err_msg=f"{name} team {b}")
    assert age.dtype == np.float64 and ch.held_gen.dtype == np.int64
    # the freshest payload is kept: the held generation never goes back
    gens = np.arange(steps)[:, None, None] - age
    assert np.all(np.diff(gens, axis=0) >= 0)
    if name != "constant-delay":  # losses or random delays make some payloads older than the delay
        assert age.max() > cfg.delay


def test_constant_delay_by_hand():
    """Delay 2, nothing lost: at step t each edge holds its sender's payload of step
    max(t − 2, 0), so the age is min(t, 2)."""
    _, held, age, bad = _run(LinkConfig(delay=2), steps=8)
    for t in range(8):
        np.testing.assert_array_equal(held[t], _payload(max(t - 2, 0))[:, SRC])
        np.testing.assert_array_equal(age[t], np.full((3, 4), min(t, 2)))
    assert not bad.any()


def test_random_delays_cover_the_range_evenly():
    """Delay uniform on {1, 2, 3}, nothing lost: the held generation at step t is the
    newest produced so far, max(0, max_{s ≤ t} (s − d_s)), so the age is t minus that;
    each d is drawn about a third of the time (measured over these 4800 draws: at most
    0.0031 from 1/3; the test allows 0.015)."""
    cfg = LinkConfig(delay=1, max_delay=3)
    steps = 400
    _, held, age, _ = _run(cfg, steps=steps)
    # the delay drawn per message: d = 1 + min(⌊3u⌋, 2) on lanes [0, E)
    u = np.stack([counter_rng.uniform(KEYS, np.full(3, s), 12)[:, :4] for s in range(steps)])
    d = 1 + np.minimum(np.floor(3 * u), 2)
    np.testing.assert_allclose([(d == k).mean() for k in (1, 2, 3)], 1 / 3, atol=0.015)
    t = np.arange(steps)[:, None, None]
    newest = np.maximum(np.maximum.accumulate(t - d, axis=0), 0)
    np.testing.assert_array_equal(age, t - newest)
    assert age[3:].min() == 1 and age[3:].max() == 3
    for s in range(steps):
        np.testing.assert_array_equal(held[s], np.stack([_payload(g)[b, SRC[e]] for b in range(3) for e in range(4)
                                                        for g in [int(newest[s, b, e])]]).reshape(3, 4, P))


def test_certain_loss_keeps_the_reset_payload():
    """loss = 1: nothing ever arrives; each edge holds its sender's reset payload and the
    age is the time since the reset."""
    _, held, age, _ = _run(LinkConfig(loss=1.0), steps=6)
    for t in range(6):
        np.testing.assert_array_equal(held[t], _payload(-1)[:, SRC])
        np.testing.assert_array_equal(age[t], np.full((3, 4), float(t)))


def test_burst_chain_that_alternates_by_hand():
    """burst_enter = burst_exit = 1, burst_loss = 1, loss = 0: the chain flips every step
    (good → bad → good …), starting good after the reset, so the messages of steps 0, 2,
    4, … are lost and those of steps 1, 3, … arrive (no delay)."""
    cfg = LinkConfig(loss=0.0, burst_enter=1.0, burst_exit=1.0, burst_loss=1.0)
    _, held, age, bad = _run(cfg, steps=7)
    for t in range(7):
        assert bad[t].all() == (t % 2 == 0) and bad[t].any() == (t % 2 == 0)
        if t == 0:
            np.testing.assert_array_equal(held[t], _payload(-1)[:, SRC])  # step 0's message lost
        else:
            last = t if t % 2 else t - 1  # the last step whose message arrived
            np.testing.assert_array_equal(held[t], _payload(last)[:, SRC])
            np.testing.assert_array_equal(age[t], np.full((3, 4), float(t - last)))


def test_bad_state_loss_and_good_state_loss_are_separate():
    """Bursts that start at once and never end (burst_exit tiny): the bad state's
    loss applies from the first step (burst_loss = 0: nothing lost even with
    loss = 1 in the good state)."""
    cfg = LinkConfig(loss=1.0, burst_enter=1.0, burst_exit=1e-12, burst_loss=0.0)
    _, held, age, bad = _run(cfg, steps=5)
    assert bad.all()
    for t in range(5):
        np.testing.assert_array_equal(held[t], _payload(t)[:, SRC])
        np.testing.assert_array_equal(age[t], 0.0)


def test_transmit_rows_and_partial_reset_touch_only_those_teams():
    cfg = CONFIGS["everything"]
    ch, *_ = _run(cfg, steps=10)
    before = {k: getattr(ch, k).copy() for k in ("held", "held_gen", "bad", "age", "history", "key")}
    # a partial reset of team 1: its key, age, held payload (its senders' reset payload), generation, burst state
    new = _payload(-5)
    ch.reset(np.array([1]), np.array([99], dtype=np.uint64), new)
    assert ch.key.tolist() == [KEYS[0], 99, KEYS[2]]
    np.testing.assert_array_equal(ch.held[1], new[1][SRC])
    assert ch.held_gen[1].tolist() == [0] * 4 and not ch.bad[1].any() and np.all(ch.age[1] == 0)
    np.testing.assert_array_equal(ch.history[1], np.broadcast_to(new[1], ch.history[1].shape))
    for k, v in before.items():
        if k == "key":
            continue
        for b in (0, 2):
            np.testing.assert_array_equal(getattr(ch, k)[b], v[b], err_msg=k)
    # a transmission of team 1 only, at its step 0: the others keep everything
    mid = {k: getattr(ch, k).copy() for k in ("held", "held_gen", "bad", "age", "history")}
    steps = np.array([10, 0, 10])
    ch.transmit(steps, _payload(0), rows=np.array([1]))
    for k, v in mid.items():
        for b in (0, 2):
            np.testing.assert_array_equal(getattr(ch, k)[b], v[b], err_msg=k)
    # and team 1 is the reference of key 99 (its step 0)
    want_held, want_age, want_bad = _reference(cfg, 99, [0], [_payload(0)[1]], new[1])
    np.testing.assert_array_equal(ch.held[1], want_held[0])
    np.testing.assert_array_equal(ch.age[1], want_age[0])
    np.testing.assert_array_equal(ch.bad[1], want_bad[0])


def test_ideal_links_deliver_at_once_and_forced_general_ones_agree():
    ideal = LinkChannel(LinkConfig(), 3, SRC, P)
    forced = LinkChannel(LinkConfig(), 3, SRC, P, force_general=True)
    assert ideal.ideal and not forced.ideal and not hasattr(ideal, "held") and not hasattr(ideal, "history")
    for ch in (ideal, forced):
        ch.reset(np.arange(3), KEYS, _payload(-1))
        assert ch.key.tolist() == KEYS.tolist() and ch.key.dtype == np.uint64
    for s in range(5):
        a = ideal.transmit(np.full(3, s), _payload(s))
        f = forced.transmit(np.full(3, s), _payload(s))
        np.testing.assert_array_equal(a, _payload(s)[:, SRC])
        np.testing.assert_array_equal(f, _payload(s)[:, SRC])
        assert np.all(ideal.age == 0) and np.all(forced.age == 0)
    assert ideal.age.shape == (3, 4) and ideal.E == 4 and ideal.B == 3


def test_history_holds_the_longest_delay_only():
    assert LinkChannel(LinkConfig(delay=2), 1, SRC, P).H == 3
    assert LinkChannel(LinkConfig(delay=1, max_delay=5), 1, SRC, P).H == 6
    ch = LinkChannel(LinkConfig(delay=1, max_delay=5), 2, SRC, P)
    ch.reset(np.arange(2), KEYS[:2], _payload(-1, 2))
    assert ch.history.shape == (2, 6, N_SRC, P)
    assert ch.held.shape == (2, 4, P) and ch.held_gen.shape == (2, 4) and ch.bad.shape == (2, 4)


# ---------------------------------------------------------------- the graph schedule
def _two_graphs():
    """Graph 0: 0 → 1 (a = 2), 0 → 2 (0.5), 1 → 2 (3); graph 1: 2 → 0 (1.5), 0 → 1 (4), and
    a negative entry for 1 → 0 that is not an edge.  The union, by receiver then sender:
    2 → 0, 0 → 1, 0 → 2, 1 → 2 (edges 0 … 3)."""
    A0 = np.zeros((3, 3))
    A0[1, 0], A0[2, 0], A0[2, 1] = 2.0, 0.5, 3.0
    A1 = np.zeros((3, 3))
    A1[0, 2], A1[1, 0], A1[0, 1] = 1.5, 4.0, -1.0
    return [(A0, np.array([1.0, 0.0, 0.0])), (A1, np.array([0.0, 0.0, 2.0]))]


def test_schedule_of_two_graphs_on_the_union_of_their_edges():
    s = GraphSchedule(_two_graphs(), dwell_steps=4)
    assert s.T == 2 and s.n == 3 and s.switching and s.dwell_steps == 4 and s.dwell_range_steps is None
    assert s.dst.tolist() == [0, 1, 2, 2] and s.src.tolist() == [2, 0, 0, 1]
    assert s.dst.dtype == np.int64 and s.src.dtype == np.int64
    assert s.K == 2  # follower 2 has two in-neighbours in graph 0
    assert s.slot_edge.tolist() == [[[-1, -1], [1, -1], [2, 3]],
                                    [[0, -1], [1, -1], [-1, -1]]]
    np.testing.assert_array_equal(s.slot_weight, [[[0, 0], [2, 0], [0.5, 3]], [[1.5, 0], [4, 0], [0, 0]]])
    np.testing.assert_array_equal(s.slot_mask, s.slot_edge >= 0)
    np.testing.assert_array_equal(s.slot_edge_safe, np.where(s.slot_edge >= 0, s.slot_edge, 0))
    np.testing.assert_array_equal(s.b, [[1, 0, 0], [0, 0, 2]])
    assert s.b.dtype == np.float64 and s.slot_weight.dtype == np.float64
    # the graphs are kept (sparse, without the negative entry) with their pinning weights
    assert len(s.graphs) == 2
    np.testing.assert_array_equal(s.graphs[1][0].toarray(), np.maximum(_two_graphs()[1][0], 0))
    np.testing.assert_array_equal(s.graphs[1][1], [0, 0, 2])
    assert s.graphs[1][0].nnz == 2
    # the caller's arrays are not changed by dropping the negative entry
    A1 = _two_graphs()[1][0]
    GraphSchedule([(A1, np.ones(3))])
    assert A1[0, 1] == -1.0


def test_single_is_the_general_constructor_of_one_graph():
    topo = Topology.from_edges(4, [(0, 1), (0, 2), (1, 2), (2, 3), (3, 1)], pinned=[0], weights=[2.0, 0.5, 3.0, 1.5, 0.25])
    one = GraphSchedule.single(topo)
    gen = GraphSchedule([(topo.A, topo.b)])
    for k in ("dst", "src", "slot_edge", "slot_weight", "b", "slot_mask", "slot_edge_safe"):
        np.testing.assert_array_equal(getattr(one, k), getattr(gen, k), err_msg=k)
        assert getattr(one, k).dtype == getattr(gen, k).dtype, k
    assert (one.T, one.n, one.K) == (gen.T, gen.n, gen.K) == (1, 4, 2)
    assert one.dwell_steps is None and one.dwell_range_steps is None and not one.switching
    # by hand: in-neighbours of 1 are 0 (a = 2) and 3 (0.25); of 2: 0 (0.5), 1 (3); of 3: 2 (1.5)
    assert one.slot_edge[0].tolist() == [[-1, -1], [0, 1], [2, 3], [4, -1]]
    np.testing.assert_array_equal(one.slot_weight[0], [[0, 0], [2, 0.25], [0.5, 3], [1.5, 0]])


def test_schedule_from_config_of_pairs_and_presets():
    paper, ring = Topology.paper(), Topology.ring(3)

    def _resolve(spec):  # a preset name or a Topology, as the env config resolves them
        return {"paper": paper, "ring": ring}[spec] if isinstance(spec, str) else spec

    def build(**kw):
        return GraphSchedule.from_config(SwitchingConfig(**kw), 3, _resolve, 0.01)

    s = build(topologies=("paper", (ring.A, ring.b)), dwell=0.05)
    assert s.dwell_steps == 5 and s.T == 2
    np.testing.assert_array_equal(s.graphs[0][0].toarray(), paper.A)
    np.testing.assert_array_equal(s.graphs[1][0].toarray(), ring.A)
    np.testing.assert_array_equal(s.b, [paper.b, ring.b])
    assert build(topologies=(paper, ring), dwell_range=(0.026, 0.074)).dwell_range_steps == (3, 7)
    # lists are pairs too; an invalid pair under "each" names the graph and the reason
    assert build(topologies=([ring.A.tolist(), ring.b.tolist()], paper), dwell=0.1).T == 2
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] is not a valid graph: .*Assumption 1"):
        build(topologies=(paper, (np.zeros((3, 3)), np.array([1.0, 0.0, 0.0]))), dwell=0.1)
    for exc in (ValueError("unknown"), TypeError("unknown")):
        def refuse(spec, exc=exc):
            raise exc

        with pytest.raises(ValueError, match=r"^switching.topologies\[0\] is not a valid graph: unknown$"):
            GraphSchedule.from_config(SwitchingConfig(topologies=("x", "y"), dwell=0.1), 3, refuse, 0.01)
    # a preset of the wrong size; a non-square pair names its number of rows
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] has 4 followers, the env has 3$"):
        GraphSchedule.from_config(SwitchingConfig(topologies=("paper", "ring"), dwell=0.1), 3,
                                  lambda spec: paper if spec == "paper" else Topology.ring(4), 0.01)
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] has 2 followers, the env has 3$"):
        build(topologies=(paper, (np.zeros((2, 3)), np.ones(3))), dwell=0.1, connectivity="joint")
    with pytest.raises(ValueError, match=r"^switching.topologies\[1\] has 0 followers, the env has 3$"):
        build(topologies=(paper, (np.float64(1.0), np.ones(3))), dwell=0.1, connectivity="joint")
    # jointly connected: neither graph alone reaches every follower, their union does
    A_a, A_b = np.zeros((3, 3)), np.zeros((3, 3))
    A_a[1, 0] = 1.0
    A_b[2, 1] = 1.0
    b = np.array([1.0, 0.0, 0.0])
    j = build(topologies=((A_a, b), (A_b, b)), dwell=0.1, connectivity="joint")
    assert j.src.tolist() == [0, 1] and j.dst.tolist() == [1, 2]
    with pytest.raises(ValueError, match=r"leader cannot reach follower_2$"):
        build(topologies=((A_a, b), (A_a, b)), dwell=0.1, connectivity="joint")
    # the pinning weights count in the union too: only the second graph pins follower 0
    assert build(topologies=((A_b, np.zeros(3)), (A_a, b)), dwell=0.1, connectivity="joint").T == 2
    with pytest.raises(ValueError, match=r"leader cannot reach follower_0, follower_1, follower_2$"):
        build(topologies=((A_a, np.zeros(3)), (A_b, np.zeros(3))), dwell=0.1, connectivity="joint")


def test_random_dwell_schedule_statistics():
    """Dwell times uniform on {lo … hi} steps and the next graph uniform among the other
    T − 1 (measured over these 3400 switches: the dwell frequencies at most 0.017 from
    1/4, the jump frequencies at most 0.0069 from 1/3; the test allows 0.03 and 0.02)."""
    g = (Topology.paper().A, Topology.paper().b)
    s = GraphSchedule([g, g, g, g], dwell_range_steps=(3, 6))
    assert s.max_switches(100) == 100 // 3 + 1
    rng = np.random.default_rng(4)
    dwell, jumps = [], []
    for _ in range(100):
        at, seq = s.draw(rng, 100)
        assert at.dtype == np.int64 and seq.dtype == np.int64
        assert at.size == s.max_switches(100) and seq.size == at.size + 1 and seq[0] == 0
        assert at[-1] > 100  # the schedule covers the whole episode
        dwell.append(np.diff(np.r_[0, at]))
        jumps.append(np.diff(seq) % 4)
    dwell, jumps = np.concatenate(dwell), np.concatenate(jumps)
    assert dwell.min() == 3 and dwell.max() == 6
    np.testing.assert_allclose([(dwell == k).mean() for k in range(3, 7)], 0.25, atol=0.03)
    assert jumps.min() == 1  # never the same graph again
    np.testing.assert_allclose([(jumps == k).mean() for k in (1, 2, 3)], 1 / 3, atol=0.02)
    # the same generator state gives the same schedule
    a1, s1 = s.draw(np.random.default_rng(9), 50)
    a2, s2 = s.draw(np.random.default_rng(9), 50)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1, s2)


def test_schedule_keeps_fractional_weights_leaves_sparse_input_alone_and_sizes_slots():
    import scipy.sparse as sp

    # a sparse input with a negative entry: the schedule drops it, the caller's matrix keeps it
    A = sp.csr_matrix(np.array([[0.0, -1.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.25, 0.0]]))
    s = GraphSchedule([(A, np.array([1.0, 0.0, 0.0]))])
    assert A.data.tolist() == [-1.0, 0.5, 0.25] and A.nnz == 3
    assert s.src.tolist() == [0, 1] and s.dst.tolist() == [1, 2]
    # every in-degree at most 1 (in each graph): one slot per agent
    assert s.K == 1 and s.slot_edge.shape == (1, 3, 1)
    chain, ring = Topology.chain(3), Topology.ring(3)
    two = GraphSchedule([(chain.A, chain.b), (ring.A, ring.b)], dwell_steps=2)
    assert two.K == 1 and two.slot_edge.shape == (2, 3, 1)
    assert GraphSchedule.single(chain).graphs is None  # only the multi-graph constructor keeps them
    # weights below 1 are valid weights (from a pair under "joint" and under "each")
    A_half = np.zeros((3, 3))
    A_half[1, 0], A_half[2, 1] = 0.5, 0.25
    b = np.array([0.75, 0.0, 0.0])
    for conn in ("joint", "each"):
        sw = GraphSchedule.from_config(SwitchingConfig(topologies=((A_half, b), (A_half, b)), dwell=0.1, connectivity=conn),
                                       3, lambda spec: spec, 0.01)
        np.testing.assert_array_equal(sw.slot_weight[:, :, 0], [[0, 0.5, 0.25]] * 2)
        np.testing.assert_array_equal(sw.b, [b, b])
