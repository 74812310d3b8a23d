"""The native Gymnasium ``VectorEnv`` (``ftform_env/envs/vector.py``).

Every sub-env must be the joint Gymnasium view under the same seed and actions — also
across NEXT_STEP autoresets and partial resets — plus Gymnasium's API rules (spaces,
seeding, returned data not reused) and clear errors for bad input.
"""
from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import ftform_env  # noqa: F401  (registers the ids)
from ftform_env import hmas_formation_v0, wmr_formation_v0
from ftform_env.hmas_formation_v0 import HMASFormationVectorEnv
from ftform_env.wmr_formation_v0 import WMRFormationVectorEnv

WMR = "ftform/WMRFormation-v0"
HMAS = "ftform/HMASFormation-v0"


def joint(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gymnasium.make(env_id, **kw)


def assert_info_row(vec_infos, k, single_infos):
    assert set(vec_infos) == set(single_infos)
    for key, v in single_infos.items():
        np.testing.assert_allclose(vec_infos[key][k], v, rtol=0, atol=1e-12, err_msg=key)


# --------------------------------------------------------------------------- spaces, make_vec
@pytest.mark.parametrize("env_id, kw", [(WMR, {}), (WMR, dict(message_dim=2)), (HMAS, dict(order=2))])
def test_spaces_match_joint_env(env_id, kw):
    single = joint(env_id, **kw)
    vec = gymnasium.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(vec.unwrapped, VectorEnv)
    assert vec.num_envs == 4
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert vec.observation_space == gymnasium.vector.utils.batch_space(single.observation_space, 4)
    assert vec.action_space == gymnasium.vector.utils.batch_space(single.action_space, 4)
    assert vec.observation_space.shape == (4,) + single.observation_space.shape
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.spec.id == env_id
    obs, infos = vec.reset(seed=0)
    assert obs.dtype == np.float32 and obs in vec.observation_space
    vec.action_space.seed(0)
    obs, rew, term, trunc, infos = vec.step(vec.action_space.sample())
    assert obs in vec.observation_space
    assert rew.shape == term.shape == trunc.shape == (4,)
    assert rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
    assert all(v.shape[:2] == (4, single.unwrapped.n_agents) for v in infos.values())
    vec.close()


def test_make_vec_default_mode_is_the_vector_entry_point_and_passes_config():
    vec = gymnasium.make_vec(WMR, num_envs=1024, vectorization_mode="vector_entry_point")
    assert isinstance(vec, WMRFormationVectorEnv) and vec.core.batch == 1024
    vec = gymnasium.make_vec(WMR, num_envs=2, topology="random", n_followers=5, message_dim=1)
    assert isinstance(vec, WMRFormationVectorEnv)
    assert vec.core.n == 5 and vec.core.message_dim == 1
    assert isinstance(gymnasium.make_vec(HMAS, num_envs=2), HMASFormationVectorEnv)
    assert isinstance(wmr_formation_v0.vector_env(3), WMRFormationVectorEnv)
    assert isinstance(hmas_formation_v0.vector_env(num_envs=3, order=2), HMASFormationVectorEnv)


# --------------------------------------------------------------------------- equality with the joint env
def _rollout_compare(env_id, seeds, steps, kw, remask=None, rng_seed=0):
    """Drive the vector env and one joint env per sub-env with the same actions and
    compare everything.  ``remask = (step, k)`` resets sub-env k alone (seed 1000 + k)
    before that step, so its episode is out of phase with the others."""
    b = len(seeds)
    vec = WMRFormationVectorEnv(b, **kw) if env_id == WMR else HMASFormationVectorEnv(b, **kw)
    singles = [joint(env_id, **kw) for _ in range(b)]
    obs, infos = vec.reset(seed=list(seeds))
    pending = [False] * b  # joint env k ended last step: its next vector step is the autoreset
    for k, s in enumerate(seeds):
        o, i = singles[k].reset(seed=s)
        np.testing.assert_array_equal(obs[k], o)
        assert_info_row(infos, k, i)
    rng = np.random.default_rng(rng_seed)
    autoresets = 0
    for t in range(steps):
        if remask is not None and t == remask[0]:
            k = remask[1]
            mask = np.zeros(b, dtype=bool)
            mask[k] = True
            seed_list = [None] * b
            seed_list[k] = 1000 + k
            obs, infos = vec.reset(seed=seed_list, options={"reset_mask": mask})
            o, i = singles[k].reset(seed=1000 + k)
            pending[k] = False
            np.testing.assert_array_equal(obs[k], o)
            assert_info_row(infos, k, i)
        act = rng.uniform(-1.2, 1.2, size=vec.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, infos = vec.step(act)
        for k in range(b):
            if pending[k]:
                o, i = singles[k].reset()  # seed-less reset continues the streams
                r, te, tr = 0.0, False, False
                pending[k] = False
                autoresets += 1
            else:
                o, r, te, tr, i = singles[k].step(act[k])
                pending[k] = te or tr
            np.testing.assert_array_equal(obs[k], o, err_msg=f"obs of sub-env {k} at step {t}")
            assert abs(rew[k] - r) <= 1e-12, (k, t, rew[k], r)
            assert (bool(term[k]), bool(trunc[k])) == (te, tr), (k, t)
            assert_info_row(infos, k, i)
    return autoresets


def test_sub_envs_equal_joint_env_across_autoresets_and_partial_reset():
    # max_cycles=5: every sub-env truncates several times in 17 steps; sub-env 1 is reset
    # alone at step 3, so its autoresets fall on other steps than the others'.
    n = _rollout_compare(WMR, seeds=(3, 14, 15), steps=17, kw=dict(max_cycles=5, message_dim=1), remask=(3, 1))
    assert n >= 6


def test_hmas_sub_envs_equal_joint_env():
    n = _rollout_compare(HMAS, seeds=(0, 1), steps=9, kw=dict(order=2, max_cycles=4))
    assert n >= 2


def test_terminated_sub_env_autoresets_while_others_run():
    # A tiny divergence radius makes the big pushes of sub-env 0 terminate it early.
    kw = dict(max_cycles=50, divergence_radius=0.5)
    vec = WMRFormationVectorEnv(2, **kw)
    obs, _ = vec.reset(seed=[7, 8])
    single = joint(WMR, **kw)
    single.reset(seed=7)
    act = np.zeros(vec.action_space.shape, np.float32)
    act[0] = 1.0
    for t in range(50):
        obs, rew, term, trunc, infos = vec.step(act)
        o, r, te, tr, i = single.step(act[0])
        np.testing.assert_array_equal(obs[0], o)
        assert not term[1] and not trunc[1]
        if te:
            break
    assert term[0] and infos["diverged"][0].all()
    act[0] = np.nan  # ignored: this step is sub-env 0's autoreset
    obs, rew, term, trunc, infos = vec.step(act)
    o, i = single.reset()
    np.testing.assert_array_equal(obs[0], o)
    assert rew[0] == 0.0 and not term[0] and not trunc[0]
    assert not infos["diverged"][0].any()
    assert vec.core.steps[0] == 0 and vec.core.steps[1] == t + 2


# --------------------------------------------------------------------------- autoreset, seeding
def test_next_step_autoreset_semantics():
    vec = WMRFormationVectorEnv(3, max_cycles=5)
    first, _ = vec.reset(seed=0)
    act = np.full(vec.action_space.shape, 0.3, np.float32)
    for t in range(5):
        obs, rew, term, trunc, _ = vec.step(act)
    assert trunc.all() and not term.any() and (rew != 0).all()
    # The autoreset step: reset obs, reward 0, flags False, the action is ignored.
    obs, rew, term, trunc, infos = vec.step(np.full_like(act, -1.0))
    assert (rew == 0).all() and not term.any() and not trunc.any()
    assert (vec.core.steps == 0).all()
    assert not np.array_equal(obs, first)  # the streams continued: a new episode
    fresh = WMRFormationVectorEnv(3, max_cycles=5)
    fresh.reset(seed=0)
    for _ in range(6):
        o2, *_ = fresh.step(act)
    np.testing.assert_array_equal(o2, obs)  # whatever the ignored action was
    obs, rew, term, trunc, _ = vec.step(act)
    assert (vec.core.steps == 1).all() and (rew != 0).all()


def test_int_seed_means_seed_plus_index_and_lists_mix_none():
    a = WMRFormationVectorEnv(3)
    b = WMRFormationVectorEnv(3)
    oa, _ = a.reset(seed=10)
    ob, _ = b.reset(seed=[10, 11, 12])
    np.testing.assert_array_equal(oa, ob)
    o1, _ = joint(WMR).reset(seed=11)
    np.testing.assert_array_equal(oa[1], o1)
    # None entries continue the sub-env's streams, like the joint env's reset().
    oa2, _ = a.reset(seed=[None, 99, None])
    single = joint(WMR)
    single.reset(seed=10)
    np.testing.assert_array_equal(oa2[0], single.reset()[0])
    np.testing.assert_array_equal(oa2[1], joint(WMR).reset(seed=99)[0])
    # seed=None on the first reset: fresh entropy, different across sub-envs and envs.
    c, d = WMRFormationVectorEnv(2), WMRFormationVectorEnv(2)
    oc, od = c.reset()[0], d.reset()[0]
    assert not np.array_equal(oc[0], oc[1]) and not np.array_equal(oc, od)


def test_reset_is_deterministic_and_returned_data_not_reused():
    # gymnasium.utils.env_checker's checks, vector form.
    vec = WMRFormationVectorEnv(4, message_dim=2)
    o1, i1 = vec.reset(seed=123)
    o2, i2 = vec.reset(seed=123)
    np.testing.assert_array_equal(o1, o2)
    assert o1 is not o2
    for k in i1:
        np.testing.assert_array_equal(i1[k], i2[k])
    vec.action_space.seed(123)
    act = vec.action_space.sample()
    s1 = vec.step(act)
    vec.reset(seed=123)
    s2 = vec.step(act)
    for x, y in zip(s1[:4], s2[:4]):
        np.testing.assert_array_equal(x, y)
    s3 = vec.step(act)
    assert s3[0] is not s2[0] and not np.shares_memory(s3[0], s2[0])
    assert not np.array_equal(s3[0], s2[0])


def test_reset_options_initial_state_and_mask():
    vec = WMRFormationVectorEnv(2)
    vec.reset(seed=0)
    init = np.zeros((2, 3, 5))
    init[:, :, 0] = 0.4
    mask = np.array([False, True])
    obs, _ = vec.reset(seed=5, options={"initial_state": init, "reset_mask": mask})
    single = joint(WMR)
    o, _ = single.reset(seed=6, options={"initial_state": init[1]})
    np.testing.assert_array_equal(obs[1], o)
    assert vec.core.steps.tolist() == [0, 0]
    np.testing.assert_array_equal(vec.core.x[1], init[1])


# --------------------------------------------------------------------------- errors
def test_bad_inputs_raise_clear_errors():
    vec = WMRFormationVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 6)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 6\)"):
        vec.step(np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match=r"shape \(2, 6\)"):
        vec.step(np.zeros(6))
    bad = np.zeros((2, 6))
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite action for follower_1 \\(team 1"):
        vec.step(bad)
    with pytest.warns(UserWarning, match="ignores unknown reset option.*'disturbance_sed'"):
        vec.reset(options={"disturbance_sed": 1})  # reset options are advisory
    with pytest.raises(ValueError, match=r"seed\[1\] must be an integer >= 0"):
        vec.reset(seed=[1, -2])
    with pytest.raises(TypeError, match="actions must be real numbers"):
        vec.step(np.zeros((2, 6), dtype=complex))
    with pytest.raises(ValueError, match="num_envs = 2"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match=r"seed\[1\]"):
        vec.reset(seed=[1, 2.5])
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="selects no sub-env"):
        vec.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match="initial_state"):
        vec.reset(options={"initial_state": np.zeros((3, 5))})
    with pytest.raises(TypeError):
        WMRFormationVectorEnv(2, no_such_option=1)
    with pytest.raises(TypeError):
        gymnasium.make_vec(WMR, num_envs=2, no_such_option=1)
    with pytest.raises(ValueError, match="num_envs"):
        WMRFormationVectorEnv(0)
    with pytest.raises(ValueError, match="render"):
        WMRFormationVectorEnv(2, render_mode="rgb_array")
    with pytest.raises(NotImplementedError):
        vec.render()
