"""SB3 adapter: a team whose baseline refuses a protocol message ends alone."""
import numpy as np

from agents.common import DEFAULT_ENV
from agents.vec_adapter import FormationVecEnv

ENV = dict(DEFAULT_ENV, max_cycles=50, divergence_radius=1e6)  # no env divergence: only the protocol refuses


def _venv():
    # the jacobi closure shares u_j + d̂_j, which a far-off team pushes past message_bound
    # (the default distributed WMR law sends no message and cannot overflow)
    from agents.common import core_env
    from baselines.params import WMRParams
    from baselines.policies import FixedTimeWMRPolicy

    v = FormationVecEnv(ENV, teams=3)
    v.controller.baseline = FixedTimeWMRPolicy(core_env(v.core), mode="jacobi", params=WMRParams.aggressive())
    v.seed(0)
    return v, v.reset()


def test_one_team_overflow_ends_only_that_team():
    ref, _ = _venv()
    v, _ = _venv()
    v.core.x[1, :, :2] += 60.0  # team 1 far from its slots: its messages u + d̂ exceed message_bound
    a = np.zeros((v.num_envs, 2), np.float32)
    obs, rew, done, infos = v.step(a)
    N = v.n_agents
    assert done.tolist() == [False] * N + [True] * N + [False] * N
    assert v.protocol_overflows == 1
    for k in range(3):
        for i in range(N):
            inf = infos[k * N + i]
            assert inf.get("protocol_overflow", False) is (k == 1)
            if k == 1:  # a true terminal (not a time limit), with a finite terminal observation
                assert inf["TimeLimit.truncated"] is False and inf["diverged"] is True
                assert np.all(np.isfinite(inf["terminal_observation"]))
    assert v.core.steps.tolist() == [1, 0, 1]  # team 1 restarted, the others went on
    # the other teams are exactly where they would be without team 1's trouble
    r_obs, _, r_done, _ = ref.step(a)
    rows = np.r_[0:N, 2 * N:3 * N]
    np.testing.assert_array_equal(obs[rows], r_obs[rows])
    for _ in range(5):
        obs, _, done, _ = v.step(a)
        r_obs, *_ = ref.step(a)
        assert not done.any()
        np.testing.assert_array_equal(obs[rows], r_obs[rows])
    assert np.all(np.isfinite(obs))
