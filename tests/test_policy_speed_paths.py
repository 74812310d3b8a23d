"""The compiled act of the scripted baselines (``baselines/_kernels_numba.py``) against
the NumPy reference path of ``baselines/policies.py``: same closed-loop rollouts (actions,
messages and the ``policy.last`` entries other code reads) to 1e-12 over 200+ steps.

Each case drives two identical envs, one with a policy on ``backend="numba"`` and one on
``backend="numpy"`` (the backend follows ``ftform_env.kernels`` when the policy is built,
``FTFORM_BACKEND=numpy`` included).  Partial resets (``reset(ids=...)``) run in the loop.
"""
from __future__ import annotations

import numpy as np
import pytest

from baselines.policies import (
    FixedTimeHMASPolicy,
    FixedTimeWMRPolicy,
    LinearConsensusWMRPolicy,
)
from ftform_env import hmas_formation_v0, kernels, wmr_formation_v0

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba not importable")

STEPS = 200
WMR_KEYS = ("u", "u_applied", "d_hat", "message", "a", "s", "e_attitude", "e_position", "xs")
HMAS_KEYS = ("u", "u_applied", "d_hat", "message", "a", "e", "s")


def _pair(make_env, make_policy, B, steps, keys, reset_at=(60, 130)):
    runs = []
    for backend in ("numba", "numpy"):
        env = make_env(B)
        policy = make_policy(env)
        policy.backend = backend
        obs, _ = env.reset(seed=3)
        policy.reset(seed=0)
        shape = (B, env.core.n, env.core.obs_dim)
        obs = obs.reshape(shape)
        rec = []
        for t in range(steps):
            act = policy.act(obs.astype(np.float64))
            rec.append([act.copy()] + [np.array(policy.last[k], copy=True) for k in keys])
            o, _, term, trunc, _ = env.step(act.reshape(B, -1))
            done = np.flatnonzero(term | trunc)
            if t in reset_at and B > 1:
                done = np.union1d(done, [0, B - 1])
            if done.size:
                policy.reset(ids=done)
            obs = o.reshape(shape)
        runs.append(rec)
    worst = 0.0
    for t, (fast, ref) in enumerate(zip(*runs)):
        for name, x, y in zip(("action",) + keys, fast, ref):
            assert x.shape == y.shape, (t, name)
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f"step {t}, {name}")
            worst = max(worst, float(np.max(np.abs(x - y), initial=0.0)))
    return worst


WMR_CASES = [
    pytest.param(FixedTimeWMRPolicy, dict(), dict(message_dim=2), id="default-distributed"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="centralized"), dict(message_dim=2), id="default-centralized"),
    pytest.param(FixedTimeWMRPolicy, dict(observer=False), dict(message_dim=2), id="no-observer"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="centralized", observer=False), dict(message_dim=2), id="centralized-no-observer"),
    pytest.param(FixedTimeWMRPolicy, dict(), dict(topology="paper", formation="triangle", reference="circle", message_dim=2),
                 id="paper-distributed"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="centralized"),
                 dict(topology="paper", formation="triangle", reference="circle", message_dim=2), id="paper-centralized"),
    pytest.param(LinearConsensusWMRPolicy, dict(), dict(message_dim=2), id="linear"),
    pytest.param(LinearConsensusWMRPolicy, dict(observer=False, mode="centralized"), dict(message_dim=2), id="linear-centralized"),
    pytest.param(FixedTimeWMRPolicy, dict(), dict(scenario="qbot_realistic", message_dim=2), id="qbot-switching"),
    pytest.param(FixedTimeWMRPolicy, dict(), dict(message_dim=4), id="message_dim-4"),
    pytest.param(FixedTimeWMRPolicy, dict(), dict(message_dim=0), id="message_dim-0"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="jacobi"), dict(message_dim=2), id="default-jacobi"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="jacobi"),
                 dict(topology="paper", formation="triangle", reference="circle", message_dim=2), id="paper-jacobi"),
    pytest.param(FixedTimeWMRPolicy, dict(mode="jacobi"), dict(scenario="qbot_realistic", message_dim=2),
                 id="qbot-switching-jacobi"),
    pytest.param(LinearConsensusWMRPolicy, dict(mode="jacobi"), dict(message_dim=3), id="linear-jacobi-message_dim-3"),
]


@pytest.mark.parametrize("B", [1, 7])
@pytest.mark.parametrize("cls,pkw,ekw", WMR_CASES)
def test_wmr_fast_path_matches_reference(cls, pkw, ekw, B):
    worst = _pair(lambda b: wmr_formation_v0.vector_env(b, max_cycles=150, **ekw),
                  lambda env: cls(env, **pkw), B, STEPS, WMR_KEYS)
    assert worst < 1e-12


def test_qbot_schedule_switches():
    env = wmr_formation_v0.vector_env(2, scenario="qbot_realistic", message_dim=2)
    assert env.core.schedule.switching


@pytest.mark.parametrize("B", [1, 7])
@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("mode", ["distributed", "jacobi"])
def test_hmas_fast_path_matches_reference(m, B, mode):
    md = FixedTimeHMASPolicy.message_dim_for(m, 2, mode)
    _pair(lambda b: hmas_formation_v0.vector_env(b, order=m, dim=2, message_dim=md, max_cycles=150),
          lambda env: FixedTimeHMASPolicy(env, mode=mode), B, STEPS, HMAS_KEYS)


def test_backend_follows_ftform_kernels():
    env = wmr_formation_v0.vector_env(2, message_dim=2)
    with kernels.use("numpy"):
        assert FixedTimeWMRPolicy(env).backend == "numpy"
    with kernels.use("numba"):
        assert FixedTimeWMRPolicy(env).backend == "numba"


def test_fast_path_keeps_errors_and_state_on_errors():
    env = wmr_formation_v0.vector_env(2, message_dim=2)
    policy = FixedTimeWMRPolicy(env)
    policy.backend = "numba"
    obs, _ = env.reset(seed=0)
    obs = obs.reshape(2, env.core.n, env.core.obs_dim)
    with pytest.raises(ValueError, match="observations must have shape"):
        policy.act(obs[:, :1])
    bad = obs.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite observation"):
        policy.act(bad)
    a = policy.act(obs)
    assert a.shape == (2, env.core.n, 4)
    assert policy._observer.sigma.shape == (2, env.core.n, 2)


def test_paper_printed_params_match_reference():
    # exponents at the edge of validity (e.g. gamma3 = 1): pow's own values at 0 are kept
    import warnings

    from baselines.params import paper_printed_wmr_params

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = paper_printed_wmr_params(validate=False)
    _pair(lambda b: wmr_formation_v0.vector_env(b, message_dim=2, max_cycles=150),
          lambda env: FixedTimeWMRPolicy(env, params=params, mode="centralized"), 3, 30, WMR_KEYS, reset_at=(10,))
