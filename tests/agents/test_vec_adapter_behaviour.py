"""The SB3 adapter's episode endings, penalties and state copies (agents/vec_adapter.py),
against the rules of its module doc.

* The default divergence penalty is ``"bound"`` wherever the reward has a per-step bound
  (the cost reward; the WMR env reward: c̄ = w_position·R + w_heading·π + w_effort·I) and
  ``"none"`` for the HMAS env reward, which has no bound.
* A team that ends early (divergence or a refused protocol message) gets
  −reward_scale·c̄·(max_cycles − steps done) on its terminal step, on each of its rows;
  a team that diverges on its last step has nothing left to pay.
* A refused message ends the teams that send it (a terminal, not a time limit); when no
  single team causes the refusal, every team still running ends; a baseline that
  declares it sends no messages must not refuse one.
* ``_snapshot`` copies arrays, containers and the project's own mutable objects, keeps
  the aliasing between them, and shares the core, frozen parameters and foreign objects.
"""
import types

import numpy as np
import pytest

from agents.common import DEFAULT_ENV, core_env
from agents.metrics import LAMBDA_ENERGY, CostReward
from agents.vec_adapter import FormationVecEnv, _snapshot
from baselines.params import WMRParams
from baselines.policies import FixedTimeWMRPolicy

HMAS = dict(order=2, dim=2, message_dim=7, max_cycles=20)
FAR = dict(DEFAULT_ENV, max_cycles=50, divergence_radius=1e6)  # no env divergence: only a protocol refusal ends a team


def zeros(v):
    return np.zeros((v.num_envs, 2), np.float32)


# ---------------------------------------------------------------- the penalty and its bound
def test_default_penalty_follows_the_reward_and_the_wmr_env_bound_by_hand():
    w = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=30), teams=1)
    c = w.core.config
    assert w.divergence_penalty == "bound"
    # c̄ = w_position·R + w_heading·π + w_effort·I (|θ̃| ≤ π, normalised input in [−1, 1]^2)
    want = c.w_position * c.divergence_radius + c.w_heading * np.pi + c.w_effort * 2
    assert w.step_cost_bound() == pytest.approx(want, rel=1e-12)
    w2 = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=30, divergence_radius=3.0, w_heading=0.5, w_effort=0.25), teams=1)
    assert w2.step_cost_bound() == pytest.approx(1.0 * 3.0 + 0.5 * np.pi + 0.25 * 2, rel=1e-12)
    assert FormationVecEnv(dict(DEFAULT_ENV, max_cycles=30), teams=1, divergence_penalty="none").divergence_penalty == "none"
    assert FormationVecEnv(dict(DEFAULT_ENV, max_cycles=30), teams=1, reward="cost").divergence_penalty == "bound"
    assert FormationVecEnv(HMAS, teams=1, env="hmas").divergence_penalty == "none"
    h = FormationVecEnv(HMAS, teams=1, env="hmas", reward="cost", tracking_weight=2.5)
    assert h.divergence_penalty == "bound" and h.tracking_weight == 2.5
    s = np.asarray(h.controller.input_scale, dtype=float)[:2]
    kappa = CostReward(1, 3, 2, h.core.config.dt, h.core.horizon).kappa
    R = h.core.config.divergence_radius
    assert h.step_cost_bound() == pytest.approx(2.5 * R + LAMBDA_ENERGY * np.sum(s**2) + kappa * np.mean((2 * s) ** 2), rel=1e-12)
    with pytest.raises(ValueError, match=r"^no per-step cost bound of the hmas env reward; use reward='cost' or "
                                         r"divergence_penalty='none'$"):
        FormationVecEnv(HMAS, teams=1, env="hmas", divergence_penalty="bound")
    with pytest.raises(ValueError, match=r"^divergence_penalty must be one of \('bound', 'hold', 'none'\) or None, got 'x'$"):
        FormationVecEnv(HMAS, teams=1, env="hmas", divergence_penalty="x")


def _diverging_pair(max_cycles, penalty):
    """Two teams in pure mode; team 0 at full linear acceleration leaves a 0.3 m radius."""
    v = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=max_cycles, divergence_radius=0.3), teams=2, mode="pure",
                        reward_scale=0.5, divergence_penalty=penalty)
    v.seed(3)
    v.reset()
    act = zeros(v)
    act[:3, 1] = 1.0
    return v, act


def test_a_divergence_on_the_last_step_is_a_termination_with_nothing_left_to_pay():
    probe, act = _diverging_pair(200, "none")
    for k in range(200):
        _, _, done, _ = probe.step(act)
        if done[0]:
            break
    last = k + 1  # team 0 diverges on step `last` (measured: 20 with seed 3)
    assert 1 < last < 100
    pen, act = _diverging_pair(last, "bound")
    free, _ = _diverging_pair(last, "none")
    for _ in range(last):
        _, rp, dp, ip = pen.step(act)
        _, rf, _, _ = free.step(act)
    assert dp.all()  # both teams end: team 0 diverged, team 1 ran out of time
    for i in range(3):
        assert ip[i]["diverged"] is True and ip[i]["TimeLimit.truncated"] is False and ip[i]["protocol_overflow"] is False
        assert ip[3 + i]["diverged"] is False and ip[3 + i]["TimeLimit.truncated"] is True and ip[3 + i]["protocol_overflow"] is False
    np.testing.assert_array_equal(rp, rf)  # max_cycles − steps done = 0: no penalty
    # one step earlier there is one step left to pay for
    pen, act = _diverging_pair(last + 1, "bound")
    free, _ = _diverging_pair(last + 1, "none")
    for _ in range(last):
        _, rp, dp, ip = pen.step(act)
        _, rf, _, _ = free.step(act)
    assert dp[:3].all() and not dp[3:].any()
    np.testing.assert_allclose(rp[:3] - rf[:3], -0.5 * pen.step_cost_bound(), rtol=1e-6)
    np.testing.assert_array_equal(rp[3:], rf[3:])


# ---------------------------------------------------------------- protocol refusals
def _jacobi(penalty=None, scale=1.0):
    v = FormationVecEnv(FAR, teams=3, reward_scale=scale, divergence_penalty=penalty)
    v.controller.baseline = FixedTimeWMRPolicy(core_env(v.core), mode="jacobi", params=WMRParams.aggressive())
    v.seed(0)
    return v, v.reset()


def test_a_refused_message_pays_the_penalty_keeps_the_last_observation_and_counts():
    pen, r0 = _jacobi("bound", scale=0.5)
    free, _ = _jacobi("none", scale=0.5)
    for v in (pen, free):
        v.core.x[1, :, :2] += 60.0  # team 1 far from its slots: its messages u + d̂ exceed message_bound
    _, rp, dp, ip = pen.step(zeros(pen))
    _, rf, df, _ = free.step(zeros(free))
    N = 3
    assert dp.tolist() == df.tolist() == [False] * N + [True] * N + [False] * N
    # 49 steps left after step 1: −0.5·c̄·49 on team 1's rows only
    np.testing.assert_allclose(rp[N:2 * N] - rf[N:2 * N], -0.5 * pen.step_cost_bound() * 49, rtol=1e-6)
    np.testing.assert_array_equal(rp[:N], rf[:N])
    np.testing.assert_array_equal(rp[2 * N:], rf[2 * N:])
    # the final state's observation is refused: the terminal observation is the last one returned
    for i in range(N):
        np.testing.assert_array_equal(ip[N + i]["terminal_observation"], r0[N + i])
        assert ip[N + i]["protocol_overflow"] is True and ip[N + i]["diverged"] is True
    assert pen.protocol_overflows == 1
    # a second refusal adds to the count
    pen.core.x[1, :, :2] += 60.0
    _, _, done, infos = pen.step(zeros(pen))
    assert pen.protocol_overflows == 2 and done[N:2 * N].all() and not done[:N].any()
    assert infos[N]["protocol_overflow"] is True


class _JointRefusal(FixedTimeWMRPolicy):
    """The distributed baseline that refuses its messages when at least two teams are far
    off (some observation above 30): a refusal no single team causes.  It counts as one
    of the project's objects (``_snapshot`` copies it like the real baselines)."""

    __module__ = "baselines.policies"
    far = 30.0
    needs = 2
    declares_messages = True

    @property
    def sends_messages(self):
        return self.declares_messages

    def act(self, obs):
        out = super().act(obs)
        if (np.abs(obs).max(axis=(1, 2)) > self.far).sum() >= self.needs:
            raise ValueError("protocol message |u + d̂| = 9 exceeds the env's message_bound = 1")
        return out


def _joint(declares=True, needs=2, env=FAR, teams=3):
    v = FormationVecEnv(env, teams=teams)
    v.controller.baseline = _JointRefusal(core_env(v.core))
    v.controller.baseline.declares_messages = declares
    v.controller.baseline.needs = needs
    v.seed(0)
    return v, v.reset()


def test_a_refusal_that_needs_several_teams_ends_every_team_still_running():
    v, r0 = _joint()
    v.core.x[0, :, :2] += 60.0
    v.core.x[2, :, :2] += 60.0
    obs, rew, done, infos = v.step(zeros(v))
    assert done.all() and v.protocol_overflows == 3  # team 1 too: no team alone is refused
    for j, inf in enumerate(infos):
        assert inf["protocol_overflow"] is True and inf["diverged"] is True and inf["TimeLimit.truncated"] is False
        np.testing.assert_array_equal(inf["terminal_observation"], r0[j])
    assert v.core.steps.tolist() == [0, 0, 0] and np.all(np.isfinite(obs))
    # one far team alone is accepted: the next steps go on
    v.core.x[0, :, :2] += 60.0
    for _ in range(2):
        _, _, done, _ = v.step(zeros(v))
        assert not done.any()


def test_a_baseline_that_declares_no_messages_must_not_refuse_one():
    v, _ = _joint(declares=False)
    v.core.x[0, :, :2] += 60.0
    v.core.x[2, :, :2] += 60.0
    with pytest.raises(RuntimeError, match=r"^the baseline refused a protocol message but declares that it sends none$"):
        v.step(zeros(v))


def test_a_refusal_right_after_a_reset_is_an_error():
    v, _ = _joint()
    v.controller.baseline.far = -1.0  # everything is far: even the reset observation is refused
    with pytest.raises(RuntimeError, match=r"^the baseline refused the observation right after a reset$"):
        v.step(zeros(v))


# ---------------------------------------------------------------- the state snapshot
def test_snapshot_copies_the_state_and_shares_the_rest():
    v = FormationVecEnv(dict(DEFAULT_ENV, max_cycles=20), teams=2)
    v.seed(0)
    v.reset()
    v.step(zeros(v))
    c = v.controller
    shared = np.arange(3.0)
    foreign = types.SimpleNamespace(arr=np.ones(2))
    inner = {"a": shared}
    c.extra = {"d": inner, "again": inner, "l": [shared, (shared, 1.5, "x")], "t": (np.zeros(2), [shared]),
               "foreign": foreign, "cls": FixedTimeWMRPolicy}
    c.extra["self"] = c.extra  # a cycle
    lst = [shared]
    lst.append(lst)  # a list holding itself
    c.extra["l2"], c.extra["l3"] = lst, lst
    c.extra["base"] = c.baseline  # a project object reached twice
    snap = _snapshot(c)
    e = snap.extra
    assert snap is not c and snap.baseline is not c.baseline and type(snap.baseline) is type(c.baseline)
    assert snap.core is c.core  # the batch core is shared
    assert snap.baseline.params is c.baseline.params  # frozen parameters are shared
    assert e["foreign"] is foreign and e["cls"] is FixedTimeWMRPolicy  # foreign objects and classes too
    # containers and arrays are copies that keep their aliasing
    assert e is not c.extra and e["self"] is e
    assert e["d"] is e["again"] and e["d"] is not inner
    a = e["d"]["a"]
    assert a is not shared and e["l"][0] is a and e["l"][1][0] is a and e["t"][1][0] is a
    assert isinstance(e["l"], list) and isinstance(e["l"][1], tuple) and e["l"][1][1:] == (1.5, "x")
    assert isinstance(e["t"], tuple) and isinstance(e["t"][1], list)
    assert e["l2"] is e["l3"] and e["l2"] is not lst and e["l2"][1] is e["l2"] and e["l2"][0] is a
    assert e["base"] is snap.baseline
    # the copy observes like the original: the same residual observation from the same state
    o = v.core.observe()
    np.testing.assert_array_equal(_snapshot(c).observe(o), _snapshot(c).observe(o))
    np.testing.assert_array_equal(_snapshot(c).observe(o), c.observe(o))
    # what the original does next does not reach the copy
    before = {k: np.array(v_, copy=True) for k, v_ in vars(c.baseline).items() if isinstance(v_, np.ndarray)}
    assert before, "the baseline keeps array state"
    shared += 10.0
    for arr in vars(c.baseline).values():
        if isinstance(arr, np.ndarray):
            arr[...] = ~arr if arr.dtype == bool else arr + 1
    np.testing.assert_array_equal(a, np.arange(3.0))
    for k, b in before.items():
        np.testing.assert_array_equal(getattr(snap.baseline, k), b, err_msg=k)


def test_centralized_reset_seeds_the_gymnasium_generator():
    """Gymnasium's contract: ``reset(seed=s)`` reseeds ``np_random``, so the same seed
    gives the same generator state (and the same first observation)."""
    from agents.vec_adapter import CentralizedResidualEnv

    env = CentralizedResidualEnv(env_kwargs=dict(DEFAULT_ENV, max_cycles=10))
    r1, _ = env.reset(seed=4)
    a = env.np_random.random()
    r2, _ = env.reset(seed=4)
    b = env.np_random.random()
    assert a == b
    np.testing.assert_array_equal(r1, r2)
    env.reset(seed=5)
    assert env.np_random.random() != a


def test_a_divergence_and_a_refusal_in_the_same_step():
    """Team 0 leaves a 5 m radius (a divergence: the baseline accepts its observation)
    while team 1, inside the radius at 40 m/s, is refused: both end as terminals with the
    penalty; team
    0's terminal observation is the one a run without team 1's trouble ends with, team
    1's the last one returned; team 2 goes on."""
    env = dict(FAR, divergence_radius=5.0)
    v, r0 = _joint(needs=1, env=env)
    ref, _ = _joint(needs=1, env=env)
    for w in (v, ref):
        w.core.x[0, :, :2] += 10.0
    v.core.x[1, :, 4] = 40.0  # linear speed: the observation shows it, the radius does not
    _, rew, done, infos = v.step(zeros(v))
    _, rew_ref, done_ref, infos_ref = ref.step(zeros(ref))
    assert done.tolist() == [True] * 6 + [False] * 3 and done_ref.tolist() == [True] * 3 + [False] * 6
    assert v.protocol_overflows == 1
    c = v.step_cost_bound()
    for i in range(3):
        d, o = infos[i], infos[3 + i]
        assert d["diverged"] is True and d["protocol_overflow"] is False and d["TimeLimit.truncated"] is False
        assert o["diverged"] is True and o["protocol_overflow"] is True and o["TimeLimit.truncated"] is False
        np.testing.assert_array_equal(d["terminal_observation"], infos_ref[i]["terminal_observation"])
        np.testing.assert_array_equal(o["terminal_observation"], r0[3 + i])
    np.testing.assert_allclose(rew[:3], rew_ref[:3], rtol=1e-6)  # both paid −c̄·49 for team 0
    assert np.all(rew[3:6] < -c * 49 * 0.999)
    np.testing.assert_array_equal(rew[6:], rew_ref[6:])
    assert v.core.steps.tolist() == [0, 0, 1]


def test_a_refusal_while_other_teams_run_out_of_time():
    """max_cycles = 5: team 0 is refused at step 1 and restarts; at the fifth step teams
    1 and 2 reach the time limit while team 0 (at its step 4) is refused again.  Teams 1
    and 2 end by the time limit, team 0 as a terminal."""
    v, _ = _joint(needs=1, env=dict(FAR, max_cycles=5))
    v.core.x[0, :, :2] += 60.0
    _, _, done, _ = v.step(zeros(v))
    assert done.tolist() == [True] * 3 + [False] * 6
    for _ in range(3):
        _, _, done, _ = v.step(zeros(v))
        assert not done.any()
    v.core.x[0, :, :2] += 60.0
    _, rew, done, infos = v.step(zeros(v))
    assert done.all() and v.protocol_overflows == 2
    for i in range(3):
        assert infos[i]["protocol_overflow"] is True and infos[i]["TimeLimit.truncated"] is False
        for k in (1, 2):
            inf = infos[3 * k + i]
            assert inf["TimeLimit.truncated"] is True and inf["diverged"] is False and inf["protocol_overflow"] is False
    # team 0 pays for its 5 − 4 = 1 step left, the truncated teams nothing
    assert np.all(rew[:3] < -v.step_cost_bound() * 0.999) and np.all(rew[3:] > -10.0)


def test_a_refusal_in_a_single_team_adapter():
    v, r0 = _joint(needs=1, teams=1)
    v.core.x[0, :, :2] += 60.0
    obs, _, done, infos = v.step(zeros(v))
    assert done.all() and v.protocol_overflows == 1 and v.core.steps.tolist() == [0]
    for i in range(3):
        assert infos[i]["protocol_overflow"] is True
        np.testing.assert_array_equal(infos[i]["terminal_observation"], r0[i])
    assert np.all(np.isfinite(obs))
