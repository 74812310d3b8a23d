"""The SB3 adapter's terminal penalty: ending an episode early never pays."""
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.common import DEFAULT_ENV  # noqa: E402
from agents.metrics import LAMBDA_ENERGY, CostReward  # noqa: E402
from agents.vec_adapter import FormationVecEnv  # noqa: E402


def _pair(reward, **kw):
    env_kwargs = dict(DEFAULT_ENV, max_cycles=60, divergence_radius=0.3, **kw)
    return [FormationVecEnv(env_kwargs, teams=2, mode="pure", reward=reward, reward_scale=0.5, divergence_penalty=p)
            for p in ("bound", "none")]


@pytest.mark.parametrize("reward", ["cost", "env"])
def test_penalty_sign_and_size(reward):
    pen, free = _pair(reward)
    for v in (pen, free):
        v.seed(3)
        v.reset()
    c = pen.step_cost_bound()
    N = pen.n_agents
    # team 0 pushes at full input and diverges; team 1 does nothing
    act = np.zeros((pen.num_envs, 2), np.float32)
    act[:N] = 1.0
    worst = 0.0
    for k in range(60):
        _, rp, dp, ip = pen.step(act)
        _, rf, df, _ = free.step(act)
        np.testing.assert_array_equal(dp, df)
        worst = max(worst, float(-rf.min()) / 0.5)
        if dp[0]:
            break
    assert dp[0] and ip[0]["diverged"] and not ip[0]["TimeLimit.truncated"]
    steps_left = 60 - (k + 1)
    assert steps_left > 0
    # the penalty: negative, exactly reward_scale · c̄ · steps left, on the terminal rows only
    np.testing.assert_allclose(rp[:N] - rf[:N], -0.5 * c * steps_left, rtol=1e-6)
    if not dp[N]:
        np.testing.assert_array_equal(rp[N:], rf[N:])
    else:
        np.testing.assert_allclose(rp[N:] - rf[N:], -0.5 * c * steps_left, rtol=1e-6)
    # c̄ bounds every per-step cost seen before the divergence (so the penalty is at least
    # the cost of any continuation over the steps left)
    assert worst <= c


def test_bound_formula_cost_reward():
    v = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=40), teams=1, mode="pure", reward="cost", tracking_weight=2.0)
    s = np.asarray(v.controller.input_scale)[:2]
    kappa = CostReward(1, 3, 2, v.core.config.dt, v.core.horizon).kappa
    R = v.core.config.divergence_radius
    assert v.step_cost_bound() == pytest.approx(2.0 * R + LAMBDA_ENERGY * np.sum(s**2) + kappa * np.mean((2 * s) ** 2))
    with pytest.raises(ValueError, match="divergence_penalty"):
        FormationVecEnv(dict(DEFAULT_ENV, max_cycles=40), teams=1, divergence_penalty="maybe")


def test_truncation_gets_no_penalty():
    pen, free = _pair("cost", )
    for v in (pen, free):
        v.seed(0)
        v.reset()
    act = np.zeros((pen.num_envs, 2), np.float32)
    for _ in range(60):
        _, rp, dp, ip = pen.step(act)
        _, rf, _, _ = free.step(act)
        if dp.any():
            break
    assert ip[0]["TimeLimit.truncated"] or not ip[0].get("diverged", False)
    np.testing.assert_array_equal(rp, rf)


def test_hold_penalty_is_the_last_error_held_for_the_steps_left():
    from agents.metrics import position_error

    env_kwargs = dict(DEFAULT_ENV, max_cycles=60, divergence_radius=0.3)
    hold, free = [FormationVecEnv(env_kwargs, teams=2, mode="pure", reward="cost", reward_scale=0.5,
                                  tracking_weight=2.0, divergence_penalty=p) for p in ("hold", "none")]
    seen = []
    step = hold.core.step

    def recording_step(act):  # the slot errors the step ends in, before the adapter resets the team
        out = step(act)
        seen.append(np.array(out[4]["formation_error"]))
        return out

    hold.core.step = recording_step
    for v in (hold, free):
        v.seed(3)
        v.reset()
    N = hold.n_agents
    act = np.zeros((hold.num_envs, 2), np.float32)
    act[:N] = 1.0
    for k in range(60):
        _, rh, dh, ih = hold.step(act)
        _, rf, _, _ = free.step(act)
        if dh[0]:
            break
    assert dh[0] and ih[0]["diverged"] and not dh[N]
    steps_left = 60 - (k + 1)
    assert steps_left > 0
    last_err = position_error(seen[-1])[0]  # (N,) ‖P_i‖ of team 0 at its terminal step
    assert last_err.max() > 0.1
    np.testing.assert_allclose(rh[:N] - rf[:N], -0.5 * 2.0 * last_err * steps_left, rtol=1e-5)
    np.testing.assert_array_equal(rh[N:], rf[N:])  # the team still running is untouched
    with pytest.raises(ValueError, match=r"^divergence_penalty='hold' holds the comparison cost's error term: it needs reward='cost'$"):
        FormationVecEnv(env_kwargs, teams=1, mode="pure", reward="env", divergence_penalty="hold")
