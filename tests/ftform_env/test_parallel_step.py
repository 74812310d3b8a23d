"""The compiled step on several threads (``num_threads``, ``FTFORM_NUM_THREADS``).

Threads take groups of whole chunks of teams; each team's arithmetic is that of the
serial step, so every output must be bit-identical to one thread — on both envs, both
scenarios, with partial resets and divergences, and with chunks small enough for many
groups (also below the size where the kernels switch to their per-lane scalar form).
No timing here: speed is measured in benchmarks/.
"""
import pickle
import threading

import numpy as np
import pytest

from ftform_env import hmas_formation_v0, threads, wmr_formation_v0
from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.hmas import HMASBatch
from ftform_env.simulation import TeamBatch, spawn_streams
from ftform_env.wmr import WMRBatch

pytest.importorskip("numba")

ENVS = {"wmr": (WMRBatch, WMRConfig, dict(message_dim=2)), "hmas": (HMASBatch, HMASConfig, dict(message_dim=2))}


def _core(env, B, num_threads, chunk_lanes=None, **options):
    cls, cfg, base = ENVS[env]
    core = cls(cfg.from_options(**dict(base, num_threads=num_threads, **options)), batch=B)
    if chunk_lanes is not None:
        core._chunk_lanes = chunk_lanes
        core._prepare_backend()
    core.reset(None, [spawn_streams(s) for s in range(B)])
    return core


def _equal(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, what
    np.testing.assert_array_equal(a, b, err_msg=what)


def _compare(cores, steps, seed=0, resets=()):
    """Step every core with the same actions; all outputs equal to cores[0]'s bit for bit."""
    ref = cores[0]
    rng = np.random.default_rng(seed)
    ended = 0
    for k in range(steps):
        if k in resets:
            ids = resets[k]
            for c in cores:
                c.reset(ids, [spawn_streams(1000 + 10 * k + j) for j in range(len(ids))])
        a = rng.uniform(-1.3, 1.3, (ref.batch, ref.n, ref.action_dim))
        outs = [c.step(a) for c in cores]
        o0, r0, t0, u0, i0 = outs[0]
        ended += int(t0.sum())
        for c, (o, r, t, u, i) in zip(cores[1:], outs[1:]):
            what = f"{c.num_threads} threads, step {k}"
            _equal(o, o0, "obs, " + what)
            _equal(r, r0, "rewards, " + what)
            _equal(t, t0, "terminated, " + what)
            _equal(u, u0, "truncated, " + what)
            assert list(i) == list(i0)
            for key in i0:
                _equal(i[key], i0[key], f"info {key}, {what}")
            _equal(c.state(), ref.state(), "state, " + what)
            _equal(c.t, ref.t, "time, " + what)
    return ended


@pytest.mark.parametrize("env", ["wmr", "hmas"])
@pytest.mark.parametrize("scenario", ["ideal", "qbot_realistic"])
def test_threads_give_the_serial_step_bit_for_bit(env, scenario):
    """Default chunks (256 lanes → 85 teams of 3): B = 300 is four chunks, the last one
    short; two and three threads against one."""
    B = 300
    cores = [_core(env, B, k, scenario=scenario) for k in (1, 2, 3)]
    assert [c.num_threads for c in cores] == [1, 2, 3]
    _compare(cores, 40, resets={15: [0, 84, 85, 299]})


@pytest.mark.parametrize("env", ["wmr", "hmas"])
@pytest.mark.parametrize("scenario", ["ideal", "qbot_realistic"])
@pytest.mark.parametrize("chunk_lanes", [24, 12])
def test_many_small_chunks_and_divergences(env, scenario, chunk_lanes):
    """8 and 4 teams per chunk (the 12-lane chunks and the last 15-lane chunk of 24 take
    the per-lane scalar kernels), 37 teams, a small divergence radius so that teams
    terminate; compared with the default chunking on one thread too."""
    B = 37
    opts = dict(scenario=scenario, divergence_radius=0.3)
    cores = [_core(env, B, 1, **opts), _core(env, B, 1, chunk_lanes, **opts), _core(env, B, 2, chunk_lanes, **opts),
             _core(env, B, 4, chunk_lanes, **opts)]
    assert cores[3].num_threads == 4 and len(cores[3]._kbounds) > 5
    ended = _compare(cores, 60, seed=1, resets={20: [3, 4, 36], 41: list(range(0, 37, 2))})
    assert ended > 0  # the divergence path was exercised


def test_vector_and_pettingzoo_envs_take_the_option():
    envs = [wmr_formation_v0.vector_env(200, num_threads=k, message_dim=2) for k in (1, 2)]
    assert [e.core.num_threads for e in envs] == [1, 2]
    for e in envs:
        e.reset(seed=5)
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = rng.uniform(-1, 1, envs[0].action_space.shape).astype(np.float32)
        (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) = (e.step(a) for e in envs)
        _equal(o2, o1, "vector obs")
        _equal(r2, r1, "vector rewards")
    pz = hmas_formation_v0.parallel_env(num_threads=3)
    assert pz.config.num_threads == 3 and pz.core.num_threads == 1  # B = 1: one chunk, one thread


def test_every_team_is_stepped_once_on_the_groups():
    """The team ranges handed to the kernel cover the batch exactly once, start on chunk
    boundaries, and two threads really run at the same time (each waits in its first
    group until the other has started one)."""
    core = _core("wmr", 300, 2, chunk_lanes=24)  # 8 teams per chunk
    seen, idents = [], set()
    lock = threading.Lock()
    barrier = threading.Barrier(2, timeout=30)
    inner = core._kstep_teams

    def spy(lo, hi, *args):
        with lock:
            seen.append((lo, hi))
            first = threading.get_ident() not in idents
            idents.add(threading.get_ident())
        if first:
            barrier.wait()
        return inner(lo, hi, *args)

    core._kstep_teams = spy
    core.step(np.zeros((300, 3, 4)))
    assert len(idents) == 2
    seen.sort()
    assert seen[0][0] == 0 and seen[-1][1] == 300
    assert all(a[1] == b[0] for a, b in zip(seen, seen[1:]))
    assert all(lo % 8 == 0 for lo, _ in seen)


def test_an_error_in_a_worker_is_raised_after_all_threads_stopped():
    core = _core("wmr", 300, 2, chunk_lanes=24)
    inner = core._kstep_teams
    main = threading.get_ident()
    started = threading.Event()

    def failing(lo, hi, *args):
        if threading.get_ident() != main:
            started.set()
            raise RuntimeError("boom in a worker")
        assert started.wait(30)  # the worker takes a group before the caller finishes
        return inner(lo, hi, *args)

    core._kstep_teams = failing
    with pytest.raises(RuntimeError, match="boom in a worker"):
        core.step(np.zeros((300, 3, 4)))


def test_non_finite_action_changes_nothing_on_threads():
    core = _core("wmr", 300, 2)
    x, t = core.x.copy(), core.t.copy()
    a = np.zeros((300, 3, 4))
    a[299, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"follower_1 \(team 299, component 0\)"):
        core.step(a)
    _equal(core.x, x, "state")
    _equal(core.t, t, "time")


def test_live_thread_count_and_pickling():
    a, b = _core("wmr", 300, 1), _core("wmr", 300, 1)
    rng = np.random.default_rng(4)
    for k in range(30):
        if k == 10:
            b.num_threads = 2
            assert b.num_threads == 2
        if k == 20:
            b = pickle.loads(pickle.dumps(b))
            assert b.num_threads == 2
        act = rng.uniform(-1, 1, (300, 3, 4))
        o1, r1, *_ = a.step(act)
        o2, r2, *_ = b.step(act)
        _equal(o2, o1, f"obs {k}")
        _equal(r2, r1, f"rewards {k}")


def test_thread_count_resolution(monkeypatch):
    monkeypatch.delenv(threads.ENV_VAR, raising=False)
    big = dict(batch=4096, n=3, chunk_teams=85)
    assert threads.effective(None, **big) == min(threads.available_cpus(), 49)
    assert threads.effective(None, batch=16, n=3, chunk_teams=16) == 1  # small B·N: serial by default
    assert threads.effective(8, batch=200, n=3, chunk_teams=85) == 3  # at most one thread per chunk
    assert threads.effective(2, batch=1, n=3, chunk_teams=1) == 1
    monkeypatch.setenv(threads.ENV_VAR, "3")
    assert threads.requested(None) == 3
    assert threads.requested(2) == 2  # the option wins
    assert _core("wmr", 300, None).num_threads == 3
    monkeypatch.setenv(threads.ENV_VAR, "auto")
    assert threads.requested(None) is None
    monkeypatch.setenv(threads.ENV_VAR, "1")
    assert _core("wmr", 4096, None).num_threads == 1
    for bad in ("two", "0", "1.5", "-1", str(threads.MAX_THREADS + 1)):
        monkeypatch.setenv(threads.ENV_VAR, bad)
        with pytest.raises(ValueError, match=threads.ENV_VAR):
            WMRBatch(WMRConfig.from_options(), batch=2)
    monkeypatch.delenv(threads.ENV_VAR)
    assert _core("wmr", 2, None).num_threads == 1


@pytest.mark.parametrize("bad,err", [(0, ValueError), (-2, ValueError), (threads.MAX_THREADS + 1, ValueError),
                                     (True, TypeError), (2.0, TypeError), ("2", TypeError)])
def test_bad_num_threads_is_rejected(bad, err):
    with pytest.raises(err, match="num_threads"):
        wmr_formation_v0.parallel_env(num_threads=bad)
    with pytest.raises(err, match="num_threads"):
        hmas_formation_v0.vector_env(4, num_threads=bad)
    core = _core("wmr", 8, 1)
    with pytest.raises(err, match="num_threads"):
        core.num_threads = bad


def test_numpy_backend_is_serial():
    from ftform_env import kernels

    with kernels.use("numpy"):
        core = WMRBatch(WMRConfig.from_options(num_threads=2), batch=300)
    assert core.num_threads == 1
    live = _core("wmr", 300, 2)
    live.backend = "numpy"
    assert live.num_threads == 1
    live.backend = "numba"
    assert live.num_threads == 2


def test_groups_are_whole_chunks():
    for B, nbc, k in ((4096, 85, 2), (300, 85, 3), (37, 4, 4), (5, 85, 2), (1, 1, 2)):
        g = threads.team_groups(B, nbc, k)
        assert g[0] == 0 and g[-1] == B and np.all(np.diff(g) > 0)
        assert np.all(g[:-1] % nbc == 0)
    assert TeamBatch._chunk_lanes == 256  # the default chunking the equality tests start from


def test_thread_count_is_policy_neutral_for_checkpoints():
    from agents.common import config_differences

    assert config_differences(WMRConfig.from_options(num_threads=2), WMRConfig.from_options()) == []
    assert config_differences(WMRConfig.from_options(num_threads=2, dt=0.02), WMRConfig.from_options()) == ["dt"]


def _step_in_child(core, out):
    o, r, *_ = core.step(np.full((core.batch, core.n, core.action_dim), 0.3))
    out.put(r.tobytes())


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs fork")
def test_threads_work_in_a_forked_child():
    """A forked child has none of the parent's worker threads: its first threaded step
    starts its own (instead of waiting forever for the parent's)."""
    import multiprocessing as mp

    core, ref = _core("wmr", 300, 2), _core("wmr", 300, 1)
    core.step(np.zeros((300, 3, 4)))  # the parent's workers exist now
    ref.step(np.zeros((300, 3, 4)))
    ctx = mp.get_context("fork")
    out = ctx.Queue()
    p = ctx.Process(target=_step_in_child, args=(core, out))
    p.start()
    p.join(120)
    if p.is_alive():
        p.kill()
        pytest.fail("the threaded step hung in a forked child")
    assert p.exitcode == 0
    _, r, *_ = ref.step(np.full((300, 3, 4), 0.3))
    assert out.get(timeout=10) == r.tobytes()
