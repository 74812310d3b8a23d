"""The tracking law's ``distributed`` mode: the leader relay over the graph, then the law
on each follower's estimate (baselines.tracking, baselines.leader_relay)."""
import numpy as np
import pytest

from agents.metrics import episode_metrics, rollout
from baselines.experiments import PAPER_SETUP
from baselines.leader_relay import RELAY_MESSAGE_DIM
from baselines.tracking import TrackingWMRPolicy
from ftform_env import wmr_formation_v0
from tests.baselines.relay_locality import assert_reads_only_in_neighbour_messages


def _env(**kw):
    return wmr_formation_v0.parallel_env(**dict(PAPER_SETUP, **kw))


def test_default_mode_follows_leader_access():
    assert TrackingWMRPolicy(_env(max_cycles=5)).mode == "broadcast"
    p = TrackingWMRPolicy(_env(max_cycles=5, leader_access="pinned", message_dim=RELAY_MESSAGE_DIM))
    assert p.mode == "distributed"


def test_bad_modes_name_what_is_wrong():
    with pytest.raises(ValueError, match="leader_access='pinned'"):
        TrackingWMRPolicy(_env(max_cycles=5, leader_access="pinned", message_dim=RELAY_MESSAGE_DIM), mode="broadcast")
    with pytest.raises(ValueError, match="message_dim >= 9"):
        TrackingWMRPolicy(_env(max_cycles=5, leader_access="pinned", message_dim=2))
    with pytest.raises(ValueError, match="mode must be one of"):
        TrackingWMRPolicy(_env(max_cycles=5), mode="jacobi")


def test_reads_only_its_in_neighbours_message_slots():
    """Exhaustive under pinned access (tests/baselines/relay_locality.py): an unpinned
    follower's action depends on the leader only through its in-neighbours' messages."""
    assert_reads_only_in_neighbour_messages(_env, TrackingWMRPolicy, RELAY_MESSAGE_DIM)


@pytest.mark.parametrize("topology", ["paper", "ring"])
def test_settles_under_pinned_access_like_the_broadcast_law(topology):
    n = 3 if topology == "paper" else 6
    kw = dict(PAPER_SETUP, topology=topology, n_followers=n, formation="polygon", max_cycles=1500)
    seeds = [1_000_000, 1_000_001]
    b = episode_metrics(rollout(TrackingWMRPolicy, dict(kw, message_dim=0), seeds, trajectory_team=None))
    d = episode_metrics(rollout(TrackingWMRPolicy, dict(kw, leader_access="pinned", message_dim=RELAY_MESSAGE_DIM),
                                seeds, trajectory_team=None))
    for bb, dd in zip(b, d):
        assert bb["settled"] == dd["settled"] == 1.0
        assert dd["settling_time_s"] <= 1.5 * bb["settling_time_s"]
        assert dd["residual_error_m"] <= 2 * bb["residual_error_m"] + 1e-4
        assert dd["cost"] <= 1.25 * bb["cost"]


def test_no_estimate_no_input_and_messages_carry_the_hops():
    env = _env(max_cycles=50, leader_access="pinned", message_dim=RELAY_MESSAGE_DIM)
    policy = TrackingWMRPolicy(env)
    obs, _ = env.reset(seed=0)
    first = policy(obs)
    pinned = env.core.layout["pinned"].start
    held = [obs[a][pinned] > 0 for a in env.possible_agents]
    for a, h in zip(env.possible_agents, held):
        if not h:  # nobody has relayed anything yet
            np.testing.assert_array_equal(first[a], 0.0)
    for _ in range(10):
        obs, *_ = env.step(policy(obs))
    np.testing.assert_array_equal(policy.last["hop"][0], [1.0, 2.0, 3.0])  # the paper ring 0 -> 1 -> 2
    act = policy(obs)
    for i, a in enumerate(env.possible_agents):
        assert act[a][2 + RELAY_MESSAGE_DIM - 1] == policy.last["hop"][0, i]
