"""The HMAS distributed mode's leader-estimate relay (docs/derivation.md, section D)."""
import numpy as np
import pytest

import ftform_env
from baselines.policies import FixedTimeHMASPolicy, _predict_chain
from ftform_env import Topology


def _env(topology, m=2, dim=2, **kw):
    return ftform_env.hmas_formation_v0.parallel_env(
        topology=topology, order=m, dim=dim, message_dim=FixedTimeHMASPolicy.message_dim_for(m, dim), **kw)


def _hops(topology):
    """Graph distance from the leader (pinned: 1) by breadth-first search on A."""
    A, b = np.asarray(topology.A), np.asarray(topology.b)
    n = len(b)
    hop = np.where(b > 0, 1, 0)
    for _ in range(n):
        for i in range(n):
            if hop[i] == 0:
                nb = [hop[j] for j in range(n) if A[i, j] > 0 and hop[j] > 0]
                if nb:
                    hop[i] = min(nb) + 1
    return hop


def _estimates(env, policy, steps):
    """(q̂0, û0, hop) from the messages each follower sends, per step, and the true q0, u0."""
    m, c = env.core.m, env.core.dim
    obs, _ = env.reset(seed=0)
    policy.reset()
    out = []
    for _ in range(steps):
        act = policy(obs)
        a = np.stack([act[x] for x in env.possible_agents])[:, c:]
        q0, u0 = env.core.leader_state()
        out.append((a[:, : m * c].reshape(-1, m, c), a[:, m * c: m * c + c], a[:, m * c + c], q0[0], u0[0]))
        obs, *_ = env.step(act)
    return out


def test_predict_chain_is_exact_for_a_constant_input():
    # q''' = u constant: q(t+τ) is the cubic Taylor polynomial, exactly
    rng = np.random.default_rng(0)
    q, u, tau = rng.normal(size=(3, 2)), rng.normal(size=2), 0.07
    p = _predict_chain(q, u, 7, 0.01)
    np.testing.assert_allclose(p[0], q[0] + q[1] * tau + q[2] * tau**2 / 2 + u * tau**3 / 6, rtol=1e-13)
    np.testing.assert_allclose(p[1], q[1] + q[2] * tau + u * tau**2 / 2, rtol=1e-13)
    np.testing.assert_allclose(p[2], q[2] + u * tau, rtol=1e-13)
    np.testing.assert_array_equal(_predict_chain(q, u, 0, 0.01), q)


@pytest.mark.parametrize("topology", [Topology.ring(5), Topology.chain(4), Topology.random(7, seed=3)])
def test_hop_counts_are_graph_distances_and_estimates_exact_after_the_depth(topology):
    env = _env(topology, reference="static", max_cycles=20)
    depth = int(_hops(topology).max())
    est = _estimates(env, FixedTimeHMASPolicy(env), depth + 2)
    np.testing.assert_array_equal(est[-1][2], _hops(topology))
    # hop k holds an estimate from step k - 1 on; before that it sends hop 0 (none)
    for k, (_, _, hop, _, _) in enumerate(est):
        np.testing.assert_array_equal(hop, np.where(_hops(topology) <= k + 1, _hops(topology), 0))
    q_hat, u_hat, _, q0, u0 = est[-1]
    np.testing.assert_allclose(q_hat, np.broadcast_to(q0, q_hat.shape), atol=1e-12)
    np.testing.assert_allclose(u_hat, np.broadcast_to(u0, u_hat.shape), atol=1e-12)


def _max_estimate_error(links):
    env = _env(Topology.ring(5), links=links, max_cycles=300)
    est = _estimates(env, FixedTimeHMASPolicy(env), 300)
    return max(np.abs(q_hat - q0).max() for q_hat, _, _, q0, _ in est[50:])


@pytest.mark.parametrize("links, bound", [({}, 5e-4), ({"delay": 3}, 1e-2), ({"delay": 1, "max_delay": 4}, 1e-2)])
def test_moving_leader_estimate_error_stays_small_with_delays(links, bound):
    # sinusoidal leader: û0 is held over each hop, so the error grows like hop·age·dt·|u̇0|
    # (practical, not exact); measured max after the first 0.5 s: 1.0e-4 (ideal),
    # 2.2e-3 (3 steps), 2.7e-3 (1–4 steps), all in the 4-hop follower's velocity estimate
    err = _max_estimate_error(links)
    assert err < bound, err


def test_age_compensation_matters(monkeypatch):
    import baselines.policies as P

    compensated = _max_estimate_error({"delay": 3})
    exact = P._predict_chain
    monkeypatch.setattr(P, "_predict_chain", lambda q, u, steps, dt: exact(q, u, np.minimum(steps, 1.0), dt))
    uncompensated = _max_estimate_error({"delay": 3})
    # measured: 2.2e-3 with, 0.070 without (a 3-step-old estimate per hop, four hops)
    assert uncompensated > 10 * compensated, (uncompensated, compensated)


def test_follower_states_never_enter_the_messages():
    # a message carries a leader estimate, not inputs: perturbing a follower's state
    # changes nobody's message, at any step
    env_a, env_b = (_env(Topology.ring(5), max_cycles=30) for _ in range(2))
    pa, pb = FixedTimeHMASPolicy(env_a), FixedTimeHMASPolicy(env_b)
    oa, _ = env_a.reset(seed=1)
    ob, _ = env_b.reset(seed=1)
    pa.reset(), pb.reset()
    env_b.core.q[0, 2] += 0.3
    env_b.core.communicate()
    ob = {a: env_b.core.observe()[0, i] for i, a in enumerate(env_b.possible_agents)}
    c = env_a.core.dim
    for _ in range(25):
        aa, ab = pa(oa), pb(ob)
        for x in env_a.possible_agents:
            np.testing.assert_array_equal(aa[x][c:], ab[x][c:])
        oa, *_ = env_a.step(aa)
        ob, *_ = env_b.step(ab)
