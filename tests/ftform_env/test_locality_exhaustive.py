"""Locality by exhaustive perturbation: on a graph with unequal in-degrees, change the
input and the message of every follower j in turn and compare with an unperturbed twin
driven by the same actions.  Follower i's observation may change only when i = j or
j is an in-neighbour of i, and then only in i's own block (i = j) or in the slot that
holds j; every other row, every other slot, and the unused (padding) slots — which must
stay zero — are bit-identical.  Both backends; B = 1 (per-lane scalar kernels) and
B = 16 (structure-of-arrays lanes); ideal links and the general delayed/lossy path.
"""
import numpy as np
import pytest

from ftform_env import kernels
from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.hmas import HMASBatch
from ftform_env.simulation import spawn_streams
from ftform_env.topology import Topology
from ftform_env.wmr import WMRBatch

BACKENDS = ["numpy"] + (["numba"] if kernels.available() else [])
N = 5
# j -> i; in-degrees 0, 1, 2, 3, 1 (follower_0 pinned, follower_4 hears only follower_3)
EDGES = [(0, 1), (0, 2), (1, 2), (0, 3), (1, 3), (2, 3), (3, 4)]
IN_NEIGHBOURS = {i: sorted(j for j, r in EDGES if r == i) for i in range(N)}
K = max(len(v) for v in IN_NEIGHBOURS.values())
STEPS = 6


def _cores(cls, backend, B, links):
    topo = Topology.from_edges(N, EDGES, pinned=[0])
    cfg_cls = WMRConfig if cls is WMRBatch else HMASConfig
    out = []
    for _ in range(2):
        cfg = cfg_cls.from_options(topology=topo, message_dim=2, links=links)
        with kernels.use(backend):
            core = cls(cfg, batch=B)
        assert core.backend == backend and core.K == K
        core.reset(None, [spawn_streams(s) for s in range(B)])
        out.append(core)
    return out


@pytest.mark.parametrize("links", [None, dict(delay=1, max_delay=2, loss=0.2)], ids=["ideal", "delay-loss"])
@pytest.mark.parametrize("B", [1, 16])
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cls", [WMRBatch, HMASBatch], ids=["wmr", "hmas"])
def test_only_out_neighbours_see_a_perturbed_follower(cls, backend, B, links):
    lay = None
    for j in range(N):
        ref, pert = _cores(cls, backend, B, links)
        lay = ref.layout
        per = lay["neighbor_size"]
        nb = lay["neighbors"]
        own = lay["own"]
        team = B - 1  # the perturbed team (the others must not move at all)
        rng = np.random.default_rng(j)
        changed_slot = False
        for k in range(STEPS):
            a = rng.uniform(-0.5, 0.5, (B, N, ref.action_dim))
            b = a.copy()
            b[team, j] += rng.uniform(0.2, 0.4, ref.action_dim)  # input and message of j
            o_ref = ref.step(a)[0]
            o_pert = pert.step(b)[0]
            for t in range(B):
                for i in range(N):
                    x, y = o_ref[t, i], o_pert[t, i]
                    slots_x, slots_y = x[nb].reshape(K, per), y[nb].reshape(K, per)
                    deg = len(IN_NEIGHBOURS[i])
                    # padding slots are zero in both
                    assert np.all(slots_x[deg:] == 0) and np.all(slots_y[deg:] == 0), (j, k, t, i)
                    if t != team or (i != j and j not in IN_NEIGHBOURS[i]):
                        np.testing.assert_array_equal(x, y, err_msg=f"perturbed {j}: row {i} of team {t}, step {k}")
                        continue
                    # everything outside the own block and j's slot is unchanged
                    keep = np.ones(x.size, dtype=bool)
                    if i == j:
                        keep[own] = False
                    else:
                        s = IN_NEIGHBOURS[i].index(j)
                        start = nb.start + s * per
                        keep[start:start + per] = False
                        changed_slot |= not np.array_equal(x[start:start + per], y[start:start + per])
                    np.testing.assert_array_equal(x[keep], y[keep], err_msg=f"perturbed {j}: row {i}, step {k}")
            # the perturbation is real: j's own block moved
            assert not np.array_equal(o_ref[team, j, own], o_pert[team, j, own]) or k == 0
        if any(j in v for v in IN_NEIGHBOURS.values()):
            assert changed_slot, f"no out-neighbour of follower_{j} saw it"
