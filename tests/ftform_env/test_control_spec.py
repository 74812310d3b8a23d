"""The controller's view of the plant, ``env.control_spec()``, and policies built from it alone."""
import numpy as np
import pytest

from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy
from ftform_env import hmas_formation_v0, wmr_formation_v0
from ftform_env.control_spec import ControlSpec, control_spec_of, same_plant


def test_the_spec_states_the_design_information():
    env = wmr_formation_v0.parallel_env(message_dim=2, scenario="qbot_realistic")
    s = env.control_spec()
    core = env.core
    assert isinstance(s, ControlSpec) and s.family == "wmr" and s.n == 3 and s.input_dim == 2
    assert s.action_dim == 2 + s.message_dim == 4 and s.obs_dim == core.obs_dim and s.neighbor_slots == core.K
    assert s.dt == core.config.dt and s.scenario == "qbot_realistic" and s.switching == core.schedule.switching
    np.testing.assert_array_equal(s.input_scale, core.input_scale()[:2])
    np.testing.assert_array_equal(s.disturbance_bound, core.config.disturbance.bound(2))
    np.testing.assert_array_equal(s.H, core.topology.H)
    assert s.omega0_min == core.config.reference.omega0_min > 0 and s.order is None
    with pytest.raises(ValueError):  # read-only
        s.input_scale[0] = 0.0
    h = hmas_formation_v0.vector_env(2, order=3, message_dim=9).control_spec()
    assert h.family == "hmas" and (h.order, h.dim) == (3, 2) and h.omega0_min is None
    # every view gives the same spec
    g = __import__("gymnasium").make("ftform/WMRFormation-v0", message_dim=2, scenario="qbot_realistic")
    assert same_plant(control_spec_of(g), s) and same_plant(core.control_spec(), s)
    assert not same_plant(wmr_formation_v0.parallel_env(message_dim=4).control_spec(), s)
    with pytest.raises(TypeError, match="control_spec"):
        control_spec_of(object())


class _SpecOnly:
    """An 'env' that offers the control spec and nothing else."""

    def __init__(self, spec):
        self._spec = spec

    def control_spec(self):
        return self._spec


@pytest.mark.parametrize("cls,mod,kw", [(FixedTimeWMRPolicy, wmr_formation_v0, dict(message_dim=2, reference="varying")),
                                        (FixedTimeHMASPolicy, hmas_formation_v0, dict(order=3, message_dim=9))],
                         ids=["wmr", "hmas"])
def test_a_policy_needs_only_the_spec(cls, mod, kw):
    env = mod.parallel_env(**kw)
    obs, _ = env.reset(seed=4)
    blind = cls(_SpecOnly(env.control_spec()))
    full = cls(env)
    assert not hasattr(blind, "core") and not hasattr(full, "core")
    for _ in range(30):
        a, b = blind(obs), full(obs)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
        obs = env.step(a)[0]
    with pytest.raises(TypeError, match="drives the"):
        (FixedTimeHMASPolicy if cls is FixedTimeWMRPolicy else FixedTimeWMRPolicy)(env)


def test_the_spec_and_a_distributed_policy_stay_sparse_on_a_large_team():
    """The dense H of N = 2000 would take 32 MB; building the spec and a distributed
    policy allocates far less (measured 0.3 MiB at N = 3000)."""
    import tracemalloc

    env = wmr_formation_v0.parallel_env(n_followers=2000, topology="random", formation="polygon", message_dim=2)
    tracemalloc.start()
    try:
        FixedTimeWMRPolicy(env)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 * 2**20
    assert env.control_spec().H.shape == (2000, 2000)  # on request only
