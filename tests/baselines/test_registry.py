"""baselines.registry entries build the policies they name, and the studies use them."""
import numpy as np

from baselines import robustness
from baselines.params import WMRParams
from baselines.policies import FixedTimeWMRPolicy, LinearConsensusWMRPolicy
from baselines.registry import BASELINES, get_baseline
from ftform_env import wmr_formation_v0
from tests.policy_rollout import policy_actions


def _actions(policy, env, steps=30):
    return policy_actions(env, policy, 4, steps)


def test_jacobi_aggressive_entry_is_that_policy():
    env = wmr_formation_v0.parallel_env(message_dim=2)
    got = _actions(get_baseline("fixed_time:jacobi:aggressive")(env), env)
    want = _actions(FixedTimeWMRPolicy(env, params=WMRParams.aggressive(), mode="jacobi"), env)
    default = _actions(FixedTimeWMRPolicy(env), env)
    np.testing.assert_array_equal(got, want)
    assert not np.allclose(got, default)  # the mode and gains are really applied
    assert get_baseline("fixed_time:jacobi:aggressive").mode == "jacobi"


def test_robustness_rows_are_registry_baselines():
    assert set(robustness.POLICIES.values()) <= set(BASELINES.values())
    env = wmr_formation_v0.parallel_env(message_dim=2)
    np.testing.assert_array_equal(_actions(robustness.POLICIES["linear"](env), env),
                                  _actions(LinearConsensusWMRPolicy(env), env))


def test_law_classes_per_model_and_a_model_without_laws():
    import pytest

    from baselines.policies import FixedTimeHMASPolicy, LinearConsensusPolicy
    from baselines.registry import law_class, make_baseline
    from ftform_env.benchmarks import NotApplicable
    from tests.ftform_env.point_model import point_formation_v0

    assert law_class("wmr", "fixed-time") is FixedTimeWMRPolicy and law_class("wmr", "linear") is LinearConsensusWMRPolicy
    assert law_class("hmas", "fixed-time") is FixedTimeHMASPolicy and law_class("hmas", "linear") is LinearConsensusPolicy
    env = point_formation_v0.parallel_env()
    for name in ("fixed_time", "linear"):
        with pytest.raises(NotApplicable, match="no scripted .* law for the 'point' robot model"):
            make_baseline(name, env)
    obs, _ = env.reset(seed=0)
    act = make_baseline("zero", env)(obs)
    assert set(act) == set(env.agents) and all(not a.any() for a in act.values())
