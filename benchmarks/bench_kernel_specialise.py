"""What it would cost to specialise one generic compiled step on a robot model's
functions, through the two ways public numba offers, against the per-model kernels.

* **Closure.** A factory returns ``njit(cache=True)`` of an inner step that calls the
  model's functions from its closure.  numba keys the on-disk cache of a closure on its
  pickled cell contents, which differ from process to process, so every process
  compiles the step afresh.  Measured: whether a second process finds a closure's
  cache entry (a small closure and a module-level function, each run in two fresh
  processes on one cache directory), and what compiling the step costs a process: a
  fresh process building a ``wmr_formation_v0`` env and stepping it once, with the
  kernel cache warm and with an empty cache directory (the compile a closure pays in
  every process).
* **Dispatcher arguments.** A module-level ``njit(cache=True)`` step taking the model's
  functions as arguments (specialised by numba on their types) is cached, but the
  dispatcher types each function argument on every call: an empty kernel with the
  step's grouped arguments, with and without four function arguments, against a whole
  PettingZoo step (N = 3).

    python benchmarks/bench_kernel_specialise.py [--repeats 3] [--calls 20000] [--json OUT]
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import textwrap

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, run, single_thread, positive_int  # noqa: E402
from bench_kernel_dispatch import _arrays as dispatch_arrays, _timer  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_HOOKS = '''
from numba import njit

@njit(cache=True)
def square(x):
    return x * x
'''
_FACTORY = '''
from numba import njit
import hooks

def make(f):
    @njit(cache=True)
    def run(a):
        s = 0.0
        for i in range(a.size):
            s += f(a[i])
        return s
    return run

closure = make(hooks.square)

@njit(cache=True)
def module_level(a):
    s = 0.0
    for i in range(a.size):
        s += hooks.square(a[i])
    return s
'''
_PROBE = '''
import numpy as np
import factory
a = np.arange(4.0)
factory.closure(a)
factory.module_level(a)
print(sum(factory.closure.stats.cache_hits.values()), sum(factory.module_level.stats.cache_hits.values()))
'''
_FIRST_STEP = '''
import time
t0 = time.perf_counter()
import numpy as np
from ftform_env import kernels, wmr_formation_v0
assert kernels.available()
env = wmr_formation_v0.parallel_env()
env.reset(seed=0)
env.step({a: np.zeros(2, np.float32) for a in env.agents})
print(time.perf_counter() - t0)
'''


def _python(code: str, cwd: str, cache_dir: str) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=os.pathsep.join([ROOT, cwd]))
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, check=True)
    return done.stdout.strip().splitlines()[-1]


def closure_cache_hits() -> dict:
    """Cache hits in a second fresh process: closure vs module-level function."""
    with tempfile.TemporaryDirectory() as d:
        for name, text in (("hooks.py", _HOOKS), ("factory.py", _FACTORY)):
            with open(os.path.join(d, name), "w") as f:
                f.write(textwrap.dedent(text))
        cache = os.path.join(d, "cache")
        _python(_PROBE, d, cache)
        closure, module = (int(v) for v in _python(_PROBE, d, cache).split())
    return {"closure": closure, "module_level": module}


def first_step(warm: bool):
    """Seconds from a fresh interpreter's start of import to its first env step."""
    def setup():
        cache = tempfile.mkdtemp(prefix="ftform-nbcache-")
        if warm:
            _python(_FIRST_STEP, ROOT, cache)

        def measure():
            d = cache if warm else tempfile.mkdtemp(prefix="ftform-nbcache-")
            return float(_python(_FIRST_STEP, ROOT, d))
        return measure
    return setup


def _kernels():
    from numba import njit

    @njit(cache=True)
    def hook(x):
        return x

    @njit(nogil=True)
    def plain(a, state, team, params, work, out):
        return 0

    @njit(nogil=True)
    def with_functions(f1, f2, f3, f4, a, state, team, params, work, out):
        return 0

    return hook, plain, with_functions


def _arguments():
    """The step kernels' grouped arguments (a, state, team, params, work, out): the arrays
    of ``bench_kernel_dispatch`` with the work vector out of the parameters."""
    a, state, team, params, out = dispatch_arrays()
    return a, state, team, params[:-1], params[-1], out


def main(argv=None):
    p = base_parser(__doc__, repeats=3)
    p.add_argument("--calls", type=positive_int, default=20000, help="calls per measured run")
    args = p.parse_args(argv)
    calls = 200 if args.smoke else args.calls
    repeats = 1 if args.smoke else args.repeats
    grouped = _arguments()

    def empty(functions: bool):
        def setup():
            hook, plain, with_functions = _kernels()
            if functions:
                fargs = (hook, hook, hook, hook) + grouped
                with_functions(*fargs)
                return _timer(lambda: with_functions(*fargs), calls)
            plain(*grouped)
            return _timer(lambda: plain(*grouped), calls)
        return setup

    def env_step():
        from ftform_env import wmr_formation_v0

        env = wmr_formation_v0.parallel_env(max_cycles=10**7)
        env.reset(seed=0)
        acts = {ag: np.zeros(2, np.float32) for ag in env.agents}
        env.step(acts)

        def step():
            if not env.agents:
                env.reset()
            env.step(acts)
        return _timer(step, max(1, calls // 10))

    cases = [Case("empty kernel, grouped arguments", empty(False), "µs/call", higher_is_better=False),
             Case("empty kernel, grouped arguments + 4 functions", empty(True), "µs/call", higher_is_better=False),
             Case("env.step (N = 3)", env_step, "µs/call", higher_is_better=False)]
    if not args.smoke:
        cases += [Case("fresh process to first step, kernel cache warm", first_step(True), "s", higher_is_better=False),
                  Case("fresh process to first step, kernels compiled", first_step(False), "s", higher_is_better=False)]
    ratios = [Ratio("4 function arguments / grouped arguments", cases[1].name, cases[0].name)]
    if not args.smoke:
        ratios.append(Ratio("first step: compiled / cache warm", cases[4].name, cases[3].name))
    res = run(cases, repeats, title="Specialising a generic step on a model's functions", ratios=ratios)
    res.extra["cache hits in a second process"] = closure_cache_hits()
    extra = res.median(cases[1].name) - res.median(cases[0].name)
    res.extra["function arguments: added µs per step / env.step"] = round(extra / res.median(cases[2].name), 4)
    return res.report(args.json)


if __name__ == "__main__":
    main()
