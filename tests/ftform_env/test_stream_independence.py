"""Stream independence: a team's randomness comes from three streams of its seed —
initial state, disturbance, conditions (link delays/losses, sensor noise and bias, gain
errors, switching times).  Turning on, off or changing any option that draws randomness
must leave the realisations of everything else for the same seed unchanged, so that two
set-ups compared on a seed face the same initial state, d(t), delays, losses and noise.
"""
import numpy as np
import pytest

from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.hmas import HMASBatch
from ftform_env.simulation import spawn_streams
from ftform_env.topology import Topology
from ftform_env.wmr import WMRBatch

SEEDS = (3, 17)
STEPS = 40
SWITCH = dict(topologies=("paper", Topology.from_edges(3, [(0, 1), (1, 2), (0, 2), (2, 0)], pinned=[0])), dwell_range=(0.05, 0.2))


def _realisations(cls, **opts):
    cfg = (WMRConfig if cls is WMRBatch else HMASConfig).from_options(max_cycles=200, message_dim=1, **opts)
    core = cls(cfg, batch=len(SEEDS))
    core.reset(None, [spawn_streams(s) for s in SEEDS])
    out = {"init": (core.x if cls is WMRBatch else core.q).copy(),
           "dist": {k: v.copy() for k, v in core._dist.items()},
           "keys": {k: v.copy() for k, v in core._keys.items()}}
    if core.gains is not None:
        out["gains"] = core.gains.copy()
    if core.bias is not None:
        out["bias"] = core.bias.copy()
    if core.schedule.switching:
        out["switching"] = (core._switch_at.copy(), core._switch_seq.copy())
    ages, leader_ages, noise, graphs = [], [], [], []
    zero = np.zeros((len(SEEDS), core.n, core.action_dim))
    for _ in range(STEPS):
        core.step(zero)
        ages.append(core.links.age.copy())
        leader_ages.append(core.leader_channel.age.copy())
        graphs.append(core.graph_index.copy())
        if core._noisy:  # the measurement minus the truth (and minus the bias)
            truth = core.x if cls is WMRBatch else core.q.reshape(len(SEEDS), core.n, -1)
            m = core.measure(truth) - truth
            noise.append(m - (core.bias if core.bias is not None else 0.0))
    if not core.links.ideal:
        out["link_ages"] = np.asarray(ages)
    if not core.leader_channel.ideal:
        out["leader_ages"] = np.asarray(leader_ages)
    if noise:
        out["noise"] = np.asarray(noise) / core._noise_std  # the standard normals, whatever the level
    if core.schedule.switching:
        out["graphs"] = np.asarray(graphs)
    return out


def _same(a, b, what):
    if isinstance(a, dict):
        assert list(a) == list(b), what
        for k in a:
            _same(a[k], b[k], f"{what}.{k}")
    elif isinstance(a, tuple):
        for k, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{what}[{k}]")
    elif what.endswith("noise"):  # (truth + noise) − truth: rounding depends on the trajectory
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=what)
    else:
        np.testing.assert_array_equal(a, b, err_msg=what)


LINKS = dict(delay=1, max_delay=3, loss=0.2, burst_enter=0.05, burst_exit=0.3)
WMR_OPTIONS = {
    "links": dict(links=LINKS),
    "leader_link": dict(leader_link=dict(loss=0.3)),
    "noise": dict(sensing=dict(noise_std=1e-2)),
    "bias": dict(sensing=dict(bias_std=1e-2)),
    "gains": dict(mismatch=dict(gain_error=0.2)),
    "scale": dict(mismatch=dict(disturbance_scale=1.7)),
    "switching": dict(switching=SWITCH),
    "init": dict(init_position_spread=0.1, init_heading_spread=0.2),
    "disturbance": dict(disturbance="smooth_random"),
    "actuators": dict(actuators=dict(lag=0.05, saturation=3.0)),
}
#: which realisation each option may change (everything else must stay the same)
OWNS = {"init": {"init"}, "disturbance": {"dist"}}


@pytest.mark.parametrize("option", list(WMR_OPTIONS))
def test_wmr_option_changes_only_its_own_stream(option):
    opts = WMR_OPTIONS[option]
    base = _realisations(WMRBatch)
    other = _realisations(WMRBatch, **opts)
    owns = OWNS.get(option, set())
    for k in ("init", "dist", "keys"):
        if k not in owns:
            _same(base[k], other[k], f"{option}: {k}")


def _merge(*options):
    out = {}
    for o in options:
        for k, v in o.items():
            out[k] = dict(out[k], **v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


@pytest.mark.parametrize("a,b", [("links", "noise"), ("links", "gains"), ("gains", "bias"), ("noise", "switching"),
                                 ("bias", "links"), ("switching", "gains"), ("leader_link", "links"), ("noise", "bias")])
def test_each_condition_realisation_is_the_same_with_other_conditions_on(a, b):
    """The realisation of condition a (loss pattern, noise, gains, …) with b also on is
    the one with a alone; and with the initial state and disturbance options changed."""
    alone = _realisations(WMRBatch, **WMR_OPTIONS[a])
    both_opts = _merge(WMR_OPTIONS[a], WMR_OPTIONS[b])
    both = _realisations(WMRBatch, **both_opts)
    moved = _realisations(WMRBatch, init_position_spread=0.05, disturbance="constant", **WMR_OPTIONS[a])
    produced = set(alone) - {"init", "dist", "keys"}
    assert produced, a
    for k in produced:
        _same(alone[k], both[k], f"{a} with {b}: {k}")
        _same(alone[k], moved[k], f"{a} with other init/disturbance: {k}")


@pytest.mark.parametrize("option", ["links", "noise", "gains", "init", "disturbance"])
def test_hmas_option_changes_only_its_own_stream(option):
    opts = {"links": dict(links=LINKS), "noise": dict(sensing=dict(noise_std=1e-2)), "gains": dict(mismatch=dict(gain_error=0.2)),
            "init": dict(init_spread=0.3), "disturbance": dict(disturbance="smooth_random")}[option]
    base = _realisations(HMASBatch)
    other = _realisations(HMASBatch, **opts)
    if option != "init":
        _same(base["init"], other["init"], f"{option}: init")
    if option != "disturbance":
        _same(base["dist"], other["dist"], f"{option}: dist")
    _same(base["keys"], other["keys"], f"{option}: keys")


def test_the_streams_really_differ_between_seeds_and_options():
    """The comparisons above are not vacuous: the realisations depend on the seed, and
    each option does change what it owns."""
    base = _realisations(WMRBatch, **WMR_OPTIONS["links"])
    assert not np.array_equal(base["init"][0], base["init"][1])
    assert not np.array_equal(base["link_ages"][:, 0], base["link_ages"][:, 1])
    assert base["link_ages"].max() > 1
    assert not np.array_equal(base["init"], _realisations(WMRBatch, **WMR_OPTIONS["init"])["init"])
    d = _realisations(WMRBatch, **WMR_OPTIONS["disturbance"])["dist"]
    assert set(d) != set(base["dist"]) or any(not np.array_equal(d[k], base["dist"][k]) for k in d)
