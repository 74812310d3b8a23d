"""The fixed-time distributed leader observer and the WMR ``mode="observer"``
(docs/derivation.md, section D.4)."""
import numpy as np
import pytest

from agents.metrics import episode_metrics, rollout
from baselines.experiments import PAPER_SETUP
from baselines.leader_observer import OBSERVER_MESSAGE_DIM, LeaderObserverParams, observer_step
from baselines.policies import FixedTimeWMRPolicy
from ftform_env import wmr_formation_v0
from ftform_env.topology import Topology
from tests.baselines.relay_locality import assert_reads_only_in_neighbour_messages


def _env(**kw):
    return wmr_formation_v0.parallel_env(**dict(PAPER_SETUP, **kw))


def _observer(env, **params):
    return FixedTimeWMRPolicy(env, mode="observer", observer_params=LeaderObserverParams(**params) if params else None)


# --------------------------------------------------------------------------- the observer step
@pytest.mark.parametrize("bad, match", [(dict(k1=0.0), "k1 > 0"), (dict(alpha=1.0), "0 < alpha < 1 < beta"),
                                        (dict(beta=0.9), "0 < alpha < 1 < beta"), (dict(k2_rates=-1.0), "k2_rates"),
                                        (dict(initial_estimate="mean"), "initial_estimate")])
def test_bad_gains_are_refused_by_name(bad, match):
    with pytest.raises(ValueError, match=match):
        LeaderObserverParams(**bad)
    with pytest.raises(TypeError, match="k1"):
        LeaderObserverParams(k1="2")


def test_step_is_the_consensus_error_and_stops_at_the_local_mean():
    """e_i = Σ a_ij (x̂_i − x̂_j) + b_i (x̂_i − x0), headings wrapped; a large correction
    stops at the a/b-weighted mean of the targets, a small one is dt·(k1⌈e⌋^α + k2⌈e⌋^β)."""
    prior = np.zeros((1, 1, 8))
    prior[..., 2] = 3.0
    nb = np.zeros((1, 1, 2, 8))
    nb[0, 0, 0, 2], nb[0, 0, 1, 2] = -3.0, 2.0  # 3 − (−3) wraps to 6 − 2π
    nb[0, 0, 0, 0], nb[0, 0, 1, 0] = 1.0, 4.0
    lead = np.zeros((1, 1, 8))
    lead[..., 0] = 10.0
    w, b = np.array([[[1.0, 2.0]]]), np.array([[0.5]])
    big = LeaderObserverParams(k1=1e6, k2=1e6, k1_rates=1e6, k2_rates=1e6)
    x, e = observer_step(prior, nb, w, lead, b, big, 0.01)
    assert e[0, 0, 0] == pytest.approx(1 * (0 - 1) + 2 * (0 - 4) + 0.5 * (0 - 10))
    assert e[0, 0, 2] == pytest.approx((6.0 - 2 * np.pi) + 2 * 1.0 + 0.5 * 3.0)
    assert x[0, 0, 0] == pytest.approx((1 * 1 + 2 * 4 + 0.5 * 10) / 3.5)  # the weighted mean, not beyond
    small = LeaderObserverParams()
    x, e = observer_step(prior, nb * 1e-3, w, lead * 1e-3, b, small, 0.01)
    k = -e[0, 0, 0]
    assert x[0, 0, 0] == pytest.approx(0.01 * (small.k1 * k ** small.alpha + small.k2 * k ** small.beta))
    # no information (D_i = 0): no correction
    x, _ = observer_step(prior, nb, np.zeros((1, 1, 2)), lead, np.zeros((1, 1)), small, 0.01)
    np.testing.assert_array_equal(x, prior)


def test_chain_converges_exactly_in_fixed_time_from_every_scale():
    """Pure consensus (constant leader, no feed-forward) on a chain of 6: the same gains
    reach the leader to 1e-12 within one bound of steps (measured: 217 to 440 steps) from initial
    errors 1 … 1e9."""
    n, p = 6, LeaderObserverParams()
    steps = []
    for scale in (1.0, 1e3, 1e6, 1e9):
        x = np.full((1, n, 8), scale)
        lead = np.zeros((1, n, 8))
        b = np.zeros((1, n))
        b[0, 0] = 1.0
        w = np.zeros((1, n, 1))
        w[0, 1:, 0] = 1.0
        for k in range(2000):
            nb = np.zeros((1, n, 1, 8))
            nb[0, 1:, 0] = x[0, :-1]
            x, _ = observer_step(x, nb, w, lead, b, p, 0.01)
            if np.abs(x).max() < 1e-12:
                break
        steps.append(k + 1)
    assert max(steps) <= 500, steps


# --------------------------------------------------------------------------- the mode
def test_mode_needs_its_message_slots_and_its_own_options():
    with pytest.raises(ValueError, match=r"mode='observer'.*message_dim >= 9"):
        FixedTimeWMRPolicy(_env(max_cycles=5), mode="observer")
    with pytest.raises(ValueError, match="observer_params apply to mode='observer' only"):
        FixedTimeWMRPolicy(_env(max_cycles=5), observer_params=LeaderObserverParams())
    with pytest.raises(TypeError, match="observer_params must be a LeaderObserverParams"):
        FixedTimeWMRPolicy(_env(max_cycles=5, message_dim=9), mode="observer", observer_params=dict(k1=1))
    p = FixedTimeWMRPolicy(_env(max_cycles=5, leader_access="pinned", message_dim=OBSERVER_MESSAGE_DIM), mode="observer")
    assert p.sends_messages and p.leader_prediction and p.closure == "local"




def test_observer_reads_only_its_in_neighbours_message_slots():
    """Exhaustive, as for the relay (tests/baselines/test_wmr_modes.py): every observation
    entry of every row, perturbed alone, under pinned access.  A row's action depends on
    nothing of the other rows; an unpinned row's on nothing of its (empty) leader fields,
    its neighbours' blocks or the padding slots; every unpinned row reads its in-neighbour
    messages."""
    assert_reads_only_in_neighbour_messages(_env, lambda env: FixedTimeWMRPolicy(env, mode="observer"), OBSERVER_MESSAGE_DIM)


def test_settles_under_pinned_access_like_the_broadcast_law():
    kw = dict(PAPER_SETUP, topology="ring", n_followers=6, formation="polygon", max_cycles=1500)
    seeds = [1_000_000]
    b = episode_metrics(rollout(FixedTimeWMRPolicy, dict(kw, message_dim=0), seeds, trajectory_team=None))[0]
    d = episode_metrics(rollout(lambda env: FixedTimeWMRPolicy(env, mode="observer"),
                                dict(kw, leader_access="pinned", message_dim=OBSERVER_MESSAGE_DIM), seeds,
                                trajectory_team=None))[0]
    assert b["settled"] == d["settled"] == 1.0
    assert d["settling_time_s"] <= 1.5 * b["settling_time_s"] and d["residual_error_m"] <= 2 * b["residual_error_m"]


def test_settles_under_broadcast_access_with_every_follower_pinned():
    env = _env(max_cycles=1201, message_dim=OBSERVER_MESSAGE_DIM)
    policy = FixedTimeWMRPolicy(env, mode="observer")
    obs, _ = env.reset(seed=0)
    policy.reset()
    for _ in range(1200):
        obs, *_ = env.step(policy(obs))
    assert np.abs(env.core.formation_error()[0]).max() < 0.01


def _cost(topology, steps):
    kw = dict(PAPER_SETUP, topology=topology, n_followers=6, formation="polygon", max_cycles=steps,
              leader_access="pinned", message_dim=OBSERVER_MESSAGE_DIM)
    rows = episode_metrics(rollout(lambda env: FixedTimeWMRPolicy(env, mode="observer"), kw, [1_000_000, 1_000_001],
                                   trajectory_team=None))
    return float(np.mean([r["cost"] for r in rows]))


def test_ring_and_chain_differ_by_more_than_one_percent():
    """The ring's closing edge couples the pinned follower's estimate to the last
    follower's: unlike the relay (equal J on ideal links), the observer's J differs."""
    ring, chain = _cost(Topology.ring(6), STEPS), _cost(Topology.chain(6), STEPS)
    assert abs(ring - chain) / chain > 0.01, (ring, chain)


STEPS = 800  # 8 s: measured +1.9 % (3 s: +0.6 %, 12 s: +2.6 %, 20 s over 10 seeds: +1.2 %)


def test_the_graph_changes_the_observer_laws_j_over_a_whole_episode():
    """Under pinned access the fixed-time leader observer reaches consensus on the leader
    over the graph: from a prior that knows nothing of the leader (initial_estimate="zero"),
    a deeper graph and the ring's closing edge cost more than 1 % of J over the 20 s
    episode (docs/results/leader_access: star 0.90, chain 1.06, ring 1.57 on 10 seeds)."""
    zero = LeaderObserverParams(initial_estimate="zero")

    def cost(topo):
        kw = dict(PAPER_SETUP, topology=topo, n_followers=6, formation="polygon", max_cycles=2000,
                  leader_access="pinned", message_dim=OBSERVER_MESSAGE_DIM)
        rows = episode_metrics(rollout(lambda e: FixedTimeWMRPolicy(e, mode="observer", observer_params=zero), kw,
                                       [1_000_000, 1_000_001], trajectory_team=None))
        return float(np.mean([r["cost"] for r in rows]))

    star = cost(Topology.from_edges(6, [(0, k) for k in range(1, 6)], pinned=[0]))
    chain, ring = cost(Topology.chain(6)), cost(Topology.ring(6))
    assert chain > 1.01 * star, (star, chain)     # depth 2 -> 6
    assert ring > 1.01 * chain, (chain, ring)     # the same depth, one closing edge
