"""The compiled (numba) step against the NumPy reference, side by side.

Each case builds the same core twice — ``backend="numba"`` and ``backend="numpy"`` —
resets both from the same seeds and drives both with the same random actions for 200+
steps; states, observations, rewards, terminations and every info must agree to 1e-12.
Further checks: batch-size independence to the bit (the compiled kernels switch between
a per-lane scalar and a structure-of-arrays form with the batch size), the fallback for
disturbance models / references the kernels do not know, the lazily built
communication products, the PettingZoo fast path, pickling and the backend switch.
"""
import os
import pickle
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from ftform_env import hmas_formation_v0, kernels, wmr_formation_v0
from ftform_env.config import HMASConfig, WMRConfig
from ftform_env.disturbances import MultiSineDisturbance
from ftform_env.hmas import HMASBatch
from ftform_env.references import SinusoidReference, VaryingReference
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch

pytest.importorskip("numba")

TOL = 1e-12
STEPS = 200


def _cores(cls, options, B, seeds=None):
    cfg_cls = WMRConfig if cls is WMRBatch else HMASConfig
    out = []
    for backend in ("numba", "numpy"):
        with kernels.use(backend):
            core = cls(cfg_cls.from_options(**options), batch=B)
        assert core.backend == backend
        core.reset(None, [spawn_streams(s) for s in (seeds if seeds is not None else range(B))])
        out.append(core)
    return out


def _close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (what, a.shape, b.shape, a.dtype, b.dtype)
    if a.dtype == bool:
        np.testing.assert_array_equal(a, b, err_msg=what)
    else:
        np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL, err_msg=what)


def _rollout_compare(cls, options, B, steps=STEPS, seed=0):
    fast, ref = _cores(cls, options, B)
    rng = np.random.default_rng(seed)
    _close(fast.observe(), ref.observe(), "reset obs")
    for k in range(steps):
        a = rng.uniform(-1.2, 1.2, (B, fast.n, fast.action_dim))
        o1, r1, t1, u1, i1 = fast.step(a)
        o2, r2, t2, u2, i2 = ref.step(a)
        where = f"step {k}"
        _close(o1, o2, f"obs, {where}")
        _close(r1, r2, f"rewards, {where}")
        _close(t1, t2, f"terminated, {where}")
        _close(u1, u2, f"truncated, {where}")
        assert list(i1) == list(i2)
        for key in i1:
            _close(i1[key], i2[key], f"info {key}, {where}")
        _close(fast.state(), ref.state(), f"state, {where}")
        _close(fast.t, ref.t, f"t, {where}")
        np.testing.assert_array_equal(fast.steps, ref.steps)
        np.testing.assert_array_equal(fast.graph_index, ref.graph_index)
        _close(fast.messages, ref.messages, f"messages, {where}")
        if k % 50 == 0:  # the stored products equal what the reference's communicate() built
            _close(fast.observe(), o1, f"observe() again, {where}")
            _close(fast.leader_received, ref.leader_received, f"leader_received, {where}")
            _close(fast.link_received, ref.link_received, f"link_received, {where}")
            _close(fast._own, ref._own, f"own block, {where}")
    return fast, ref


WMR_CASES = [
    dict(disturbance=d, reference=r, substeps=s, message_dim=2)
    for d in ("none", "constant", "multisine", "smooth_random")
    for r in ("circle", "varying")
    for s in (1, 4)
]


@pytest.mark.parametrize("B", [1, 5])
@pytest.mark.parametrize("options", WMR_CASES, ids=lambda o: f"{o['disturbance']}-{o['reference']}-sub{o['substeps']}")
def test_wmr_compiled_equals_reference(options, B):
    _rollout_compare(WMRBatch, options, B)


@pytest.mark.parametrize("B", [1, 5])
@pytest.mark.parametrize("options", [
    dict(),  # the default config
    dict(scenario="qbot_realistic", message_dim=2),
    dict(scenario="qbot_realistic", substeps=4, disturbance="smooth_random", reference="varying"),
    dict(team_reward=True, topology="random", n_followers=12, graph_seed=3, message_dim=1),
    dict(reference="straight", actuators={"max_wheel_speed": 0.3}),
    dict(actuators={"lag": 0.05, "saturation": (2.0, 1.0)}, mismatch={"gain_error": 0.2, "disturbance_scale": 1.5}),
], ids=["default", "qbot", "qbot-sub4-smooth-varying", "random12-team", "straight-wheel", "lag-sat-gain-scale"])
def test_wmr_conditions_compiled_equals_reference(options, B):
    _rollout_compare(WMRBatch, options, B)


@pytest.mark.parametrize("B", [1, 5])
@pytest.mark.parametrize("options", [
    dict(disturbance=d, substeps=s, message_dim=2)
    for d in ("none", "constant", "multisine", "smooth_random")
    for s in (1, 4)
] + [
    dict(),
    dict(reference="static", order=2, dim=3),
    dict(scenario="qbot_realistic", message_dim=2),
    dict(order=1, dim=1, topology="chain", n_followers=4, team_reward=True),
], ids=lambda o: "-".join(f"{k}={v}" for k, v in o.items()) or "default")
def test_hmas_compiled_equals_reference(options, B):
    _rollout_compare(HMASBatch, options, B)


@pytest.mark.parametrize("options", [
    dict(reference="varying", disturbance="multisine", substeps=2, message_dim=2),
    dict(reference="varying", disturbance="smooth_random", substeps=3, message_dim=1),
    dict(reference="circle", disturbance="constant", message_dim=2),
    dict(reference="varying", scenario="qbot_realistic", message_dim=2),
], ids=["varying-multisine", "varying-smooth-sub3", "circle-constant", "varying-qbot"])
def test_wmr_lane_path_compiled_equals_reference(options):
    """B = 16 teams × 3 followers = 48 lanes ≥ SMALL_LANES: the structure-of-arrays kernels
    (B = 1 and 5 above take the per-lane scalar forms)."""
    from ftform_env.kernels_numba import SMALL_LANES

    assert 16 * 3 >= SMALL_LANES > 5 * 3
    _rollout_compare(WMRBatch, options, 16, steps=120)


@pytest.mark.parametrize("options", [dict(message_dim=2), dict(order=2, dim=3, disturbance="smooth_random", message_dim=1)])
def test_hmas_lane_path_compiled_equals_reference(options):
    _rollout_compare(HMASBatch, options, 16, steps=120)


def test_divergence_and_truncation_agree():
    # a tight divergence radius and a short episode exercise terminated/truncated
    opts = dict(divergence_radius=0.3, max_cycles=120, message_dim=2)
    fast, ref = _rollout_compare(WMRBatch, opts, 5, steps=120, seed=3)
    assert fast.steps.max() == 120


# ---------------------------------------------------------------- batch independence
@dataclass(frozen=True)
class _ShiftedSine(MultiSineDisturbance):
    """A user model the kernels do not know: evaluated in NumPy per stage time."""

    def evaluate(self, params, t):
        return super().evaluate(params, t) + 0.01


@dataclass(frozen=True)
class _SlowVarying(VaryingReference):
    def rates(self, t):
        r = super().rates(t)
        r["v0"] = r["v0"] * 0.9
        return r


@dataclass(frozen=True)
class _Sinusoid2(SinusoidReference):
    def evaluate(self, t, order, dim):
        q0, u0 = super().evaluate(t, order, dim)
        return q0 * 0.5, u0 * 0.5


@pytest.mark.parametrize("cls,options", [
    (WMRBatch, dict()),
    (WMRBatch, dict(reference="varying", substeps=3, message_dim=2)),
    (WMRBatch, dict(topology="random", n_followers=12)),
    (WMRBatch, dict(scenario="qbot_realistic")),
    (HMASBatch, dict()),
    (HMASBatch, dict(disturbance="smooth_random", message_dim=2)),
])
def test_team_results_do_not_depend_on_the_batch_size(cls, options):
    """Team k alone (B = 1, the per-lane scalar kernels) and inside B = 64 (the
    structure-of-arrays kernels) must agree to the last bit."""
    cfg_cls = WMRConfig if cls is WMRBatch else HMASConfig
    big = cls(cfg_cls.from_options(**options), batch=64)
    big.reset(None, [spawn_streams(s) for s in range(64)])
    singles = {k: cls(cfg_cls.from_options(**options), batch=1) for k in (0, 37)}
    for k, core in singles.items():
        core.reset(None, [spawn_streams(k)])
    rng = np.random.default_rng(1)
    for _ in range(120):
        a = rng.uniform(-1.2, 1.2, (64, big.n, big.action_dim))
        ob, rb, tb, ub, ib = big.step(a)
        for k, core in singles.items():
            o, r, t, u, i = core.step(a[k:k + 1])
            np.testing.assert_array_equal(o[0], ob[k])
            np.testing.assert_array_equal(r[0], rb[k])
            for key in i:
                np.testing.assert_array_equal(i[key][0], ib[key][k])
            np.testing.assert_array_equal(core.state()[0], big.state()[k])


@pytest.mark.parametrize("cls,options", [
    (WMRBatch, dict(disturbance=_ShiftedSine(), reference=_SlowVarying(), substeps=3)),
    (WMRBatch, dict(disturbance=_ShiftedSine(), scenario="qbot_realistic")),
    (HMASBatch, dict(disturbance=_ShiftedSine(amplitude=0.5), reference=_Sinusoid2(), message_dim=2)),
])
def test_unknown_models_fall_back_to_numpy_stage_inputs(cls, options):
    fast, _ = _rollout_compare(cls, options, 3, steps=120)
    from ftform_env import kernels as K

    assert fast._kgeneric
    assert fast._kip[K.IP_DIST] == K.DIST_GENERIC


# ---------------------------------------------------------------- PettingZoo layer
def _slow_step(env, actions):
    """The validated dict path (what step() does for anything unusual)."""
    env._step_fast = lambda actions: None
    try:
        return type(env).step(env, actions)
    finally:
        del env._step_fast


@pytest.mark.parametrize("mod", [wmr_formation_v0, hmas_formation_v0])
def test_pettingzoo_fast_path_returns_what_the_validated_path_returns(mod):
    a, b = mod.parallel_env(message_dim=2, max_cycles=60), mod.parallel_env(message_dim=2, max_cycles=60)
    a.reset(seed=4)
    b.reset(seed=4)
    rng = np.random.default_rng(0)
    while a.agents:
        acts = {ag: rng.uniform(-1, 1, a.action_space(ag).shape).astype(np.float32) for ag in a.agents}
        fa = a.step(acts)
        fb = _slow_step(b, acts)
        for da, db in zip(fa, fb):
            assert list(da) == list(db)
            for ag in da:
                va, vb = da[ag], db[ag]
                if isinstance(va, dict):
                    assert list(va) == list(vb)
                    for k in va:
                        assert type(va[k]) is type(vb[k])
                        np.testing.assert_array_equal(va[k], vb[k])
                else:
                    assert type(va) is type(vb)
                    np.testing.assert_array_equal(va, vb)
        assert a.agents == b.agents
    # returned arrays are not touched by later steps
    a.reset(seed=1)
    obs, _, _, _, info = a.step({ag: np.zeros(a.action_space(ag).shape) for ag in a.agents})
    keep = {ag: (obs[ag].copy(), {k: np.copy(v) for k, v in info[ag].items()}) for ag in obs}
    obs["follower_0"][:] = 99.0
    for _ in range(3):
        a.step({ag: np.ones(a.action_space(ag).shape) * 0.3 for ag in a.agents})
    for ag in obs:
        if ag != "follower_0":
            np.testing.assert_array_equal(obs[ag], keep[ag][0])
        for k, v in info[ag].items():
            np.testing.assert_array_equal(v, keep[ag][1][k])


def test_pettingzoo_fast_path_keeps_the_validation_messages():
    env = wmr_formation_v0.parallel_env()
    env.reset(seed=0)
    good = {ag: np.zeros(2) for ag in env.agents}
    with pytest.raises(ValueError, match="non-finite action for follower_1"):
        env.step(dict(good, follower_1=np.array([np.nan, 0.0])))
    with pytest.raises(ValueError, match="must have shape"):
        env.step(dict(good, follower_2=np.zeros(3)))
    with pytest.raises(KeyError, match="missing action"):
        env.step({"follower_0": np.zeros(2)})
    with pytest.raises(KeyError, match="unknown agent"):
        env.step(dict(good, follower_9=np.zeros(2)))
    env.step(good)  # nothing above changed the state
    assert env.core.steps[0] == 1


def test_core_rejects_non_finite_actions_without_changing_state():
    core = WMRBatch(WMRConfig.from_options(), batch=2)
    core.reset(None, [spawn_streams(s) for s in (0, 1)])
    x, t = core.x.copy(), core.t.copy()
    a = np.zeros((2, 3, 2))
    a[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match=r"follower_2 \(team 1, component 0\)"):
        core.step(a)
    np.testing.assert_array_equal(core.x, x)
    np.testing.assert_array_equal(core.t, t)
    with pytest.raises(ValueError, match="actions must have shape"):
        core.step(np.zeros((2, 3, 3)))


# ---------------------------------------------------------------- switching, pickling
def test_backend_switch_on_a_live_core_and_pickling():
    ref = WMRBatch(WMRConfig.from_options(scenario="qbot_realistic", message_dim=2), batch=3)
    with kernels.use("numpy"):
        mixed = WMRBatch(WMRConfig.from_options(scenario="qbot_realistic", message_dim=2), batch=3)
    for core in (ref, mixed):
        core.reset(None, [spawn_streams(s) for s in range(3)])
    rng = np.random.default_rng(2)
    for k in range(90):
        if k == 30:
            mixed.backend = "numba"
        if k == 60:
            mixed = pickle.loads(pickle.dumps(mixed))
            mixed.backend = "numpy"
        a = rng.uniform(-1, 1, (3, 3, 4))
        o1, r1, *_ = ref.step(a)
        o2, r2, *_ = mixed.step(a)
        np.testing.assert_allclose(o1, o2, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(r1, r2, rtol=TOL, atol=TOL)
    assert mixed.backend == "numpy"


def test_pickled_env_continues_identically():
    env = wmr_formation_v0.parallel_env()
    env.reset(seed=3)
    acts = {ag: np.full(2, 0.2) for ag in env.agents}
    for _ in range(5):
        env.step(acts)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.core.backend == env.core.backend
    for _ in range(5):
        o1 = env.step(acts)[0]
        o2 = clone.step(acts)[0]
        for ag in o1:
            np.testing.assert_array_equal(o1[ag], o2[ag])


def test_backend_settings():
    assert kernels.get_backend() in kernels.BACKENDS
    with kernels.use("numpy"):
        assert WMRBatch(WMRConfig.from_options()).backend == "numpy"
        assert kernels.resolve() == "numpy"
    assert kernels.resolve("numba") == "numba"
    with pytest.raises(ValueError, match="backend must be one of"):
        kernels.set_backend("cuda")


def test_env_variable_and_lazy_numba_import():
    code = ("import sys, ftform_env; assert 'numba' not in sys.modules; "
            "from ftform_env import wmr_formation_v0; e = wmr_formation_v0.parallel_env(); "
            "print(e.core.backend, 'numba' in sys.modules)")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for value, want in (("numpy", "numpy False"), ("numba", "numba True")):
        env = dict(os.environ, FTFORM_BACKEND=value, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root, timeout=120)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split()[-2:] == want.split()


@pytest.mark.parametrize("cls,options", [(WMRBatch, dict(message_dim=2)), (WMRBatch, dict(scenario="qbot_realistic")),
                                         (HMASBatch, dict(message_dim=2))])
def test_partial_resets_agree(cls, options):
    fast, ref = _cores(cls, options, 3)
    rng = np.random.default_rng(7)
    for k in range(60):
        if k in (10, 35):
            ids = [1] if k == 10 else [0, 2]
            for core in (fast, ref):
                core.reset(ids, [spawn_streams(100 + k + j) for j in range(len(ids))])
            _close(fast.observe(), ref.observe(), f"observe after the reset at {k}")
        a = rng.uniform(-1, 1, (3, fast.n, fast.action_dim))
        o1, r1, *_ = fast.step(a)
        o2, r2, *_ = ref.step(a)
        _close(o1, o2, f"obs, step {k}")
        _close(r1, r2, f"rewards, step {k}")
        _close(fast.state(), ref.state(), f"state, step {k}")


def test_missing_numba_falls_back_to_numpy():
    code = ("import sys; sys.modules['numba'] = None\n"
            "import numpy as np\nfrom ftform_env import wmr_formation_v0, kernels\n"
            "e = wmr_formation_v0.parallel_env(); e.reset(seed=0)\n"
            "e.step({a: np.zeros(2) for a in e.agents})\n"
            "print(e.core.backend, kernels.available())")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("FTFORM_BACKEND", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["numpy", "False"]


KERNEL_FILES = ("ftform_env/kernels_numba.py", "ftform_env/kernel_factory.py", "baselines/_kernels_numba.py")
KERNEL_MODULES = ("ftform_env.kernels_numba", "baselines._kernels_numba")


def _wide_functions(source, limit=10):
    """``{name: parameter count}`` of the functions in ``source`` taking more than ``limit``."""
    import ast

    return {n.name: len(n.args.args) + len(n.args.kwonlyargs) + (n.args.vararg is not None)
            for n in ast.walk(ast.parse(source))
            if isinstance(n, ast.FunctionDef)
            and len(n.args.args) + len(n.args.kwonlyargs) + (n.args.vararg is not None) > limit}


def test_the_kernels_take_at_most_ten_parameters():
    """Every function of the kernel modules, in ftform_env and baselines alike, the
    compiled ones and the kernel factory's generated ones, takes at most ten parameters
    (grouped into tuples where more arrays travel together)."""
    import importlib
    import inspect
    import pathlib

    from numba.core.registry import CPUDispatcher

    root = pathlib.Path(__file__).resolve().parents[2]
    wide = {}
    for name in KERNEL_FILES:
        wide.update({f"{name}:{k}": v for k, v in _wide_functions((root / name).read_text()).items()})
    assert not wide, f"functions with more than ten parameters: {wide}"
    seen = {}
    for modname in KERNEL_MODULES:
        mod = importlib.import_module(modname)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == modname:
                seen[f"{modname}.{attr}"] = len(inspect.signature(obj.py_func).parameters)
    assert {"ftform_env.kernels_numba.wmr_step", "ftform_env.kernels_numba._chunk_actuate",
            "baselines._kernels_numba.wmr_geom", "baselines._kernels_numba.wmr_finish"} <= set(seen)
    assert max(seen.values()) <= 10, {k: v for k, v in seen.items() if v > 10}


def test_the_parameter_count_check_sees_a_wide_function():
    src = "def ok(a, b):\n    pass\n\ndef wide(a, b, c, d, e, f, g, h, i, j, k):\n    def inner(*a, x, y): pass\n"
    assert _wide_functions(src) == {"wide": 11}
    assert _wide_functions(src, limit=2) == {"wide": 11, "inner": 3}
