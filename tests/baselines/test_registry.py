"""baselines.registry entries build the policies they name, and the studies use them."""
import numpy as np

from baselines import robustness
from baselines.params import WMRParams
from baselines.policies import FixedTimeWMRPolicy, LinearConsensusWMRPolicy
from baselines.registry import BASELINES, get_baseline
from ftform_env import wmr_formation_v0


def _actions(policy, env, steps=30):
    obs, _ = env.reset(seed=4)
    policy.reset()
    out = []
    for _ in range(steps):
        act = policy(obs)
        out.append(np.stack([act[a] for a in env.possible_agents]))
        obs, *_ = env.step(act)
    return np.array(out)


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
