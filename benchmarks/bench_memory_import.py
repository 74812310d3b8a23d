"""Speed targets 5 and 6, each in a fresh subprocess: resident memory (peak RSS,
``resource.getrusage(RUSAGE_SELF).ru_maxrss``) of a B = 65536, N = 3 ``WMRBatch`` after
reset + 10 steps (and of the ``VectorEnv`` of the same size); ``import ftform_env`` wall
time (with ``import gymnasium, pettingzoo``, its dependencies, as the in-run reference);
and the time of the first env build + reset + step of a new process.

    python benchmarks/bench_memory_import.py [--repeats 5] [--batch 65536] [--json OUT]

Targets: B = 65536 under 1 GiB resident; import under 0.5 s; first step under 1 s.
Runs are interleaved across the cases; each call is one new interpreter.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, run, single_thread, positive_int  # noqa: E402

single_thread()

import json  # noqa: E402
import subprocess  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

MEMORY_CORE = """
import json, resource, sys
import numpy as np
import ftform_env
from ftform_env.config import WMRConfig
from ftform_env.simulation import spawn_streams
from ftform_env.wmr import WMRBatch
B = {B}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
core = WMRBatch(WMRConfig.from_options(), batch=B)
core.reset(None, [spawn_streams(s) for s in range(B)])
a = np.zeros((B, core.n, core.action_dim))
for _ in range(10):
    core.step(a)
print(json.dumps(dict(after_import_kib=base, peak_kib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)))
"""

MEMORY_VECTOR = """
import json, resource
import numpy as np
from ftform_env import wmr_formation_v0
B = {B}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
env = wmr_formation_v0.vector_env(B)
env.reset(seed=0)
a = np.zeros(env.action_space.shape, np.float32)
for _ in range(10):
    env.step(a)
print(json.dumps(dict(after_import_kib=base, peak_kib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)))
"""

IMPORT = """
import json, sys, time
t0 = time.perf_counter()
import {module}
dt = time.perf_counter() - t0
heavy = sorted(m for m in ("torch", "stable_baselines3", "matplotlib") if m in sys.modules)
print(json.dumps(dict(seconds=dt, heavy=heavy)))
"""

FIRST_STEP = """
import json, time
t0 = time.perf_counter()
import numpy as np
from ftform_env import wmr_formation_v0
t1 = time.perf_counter()
env = wmr_formation_v0.parallel_env()
env.reset(seed=0)
env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.possible_agents})
t2 = time.perf_counter()
print(json.dumps(dict(import_s=t1 - t0, first_step_s=t2 - t1)))
"""


def _python(code: str) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        raise RuntimeError(f"subprocess failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def memory_case(B, vector=False):
    code = (MEMORY_VECTOR if vector else MEMORY_CORE).format(B=B)
    name = f"peak RSS, {'VectorEnv' if vector else 'WMRBatch'} B={B} N=3, reset + 10 steps"
    return Case(name, lambda: (lambda: _python(code)["peak_kib"] / 1024.0), "MiB", higher_is_better=False)


def import_case(module, heavy_seen):
    def setup():
        def measure():
            r = _python(IMPORT.format(module=module))
            heavy_seen[module] = r["heavy"]
            return r["seconds"]

        return measure

    return Case(f"import {module} (fresh process)", setup, "s", higher_is_better=False)


def first_step_case():
    return Case("first parallel_env() + reset + step in a fresh process (after import)",
                lambda: (lambda: _python(FIRST_STEP)["first_step_s"]), "s", higher_is_better=False)


def main(argv=None):
    p = base_parser(__doc__, repeats=5)
    p.add_argument("--batch", type=positive_int, default=65536)
    p.add_argument("--memory-repeats", type=positive_int, default=2)
    args = p.parse_args(argv)
    B = 256 if args.smoke else args.batch
    repeats = 1 if args.smoke else args.repeats
    heavy = {}
    imp, ref, first = import_case("ftform_env", heavy), import_case("gymnasium, pettingzoo", heavy), first_step_case()
    res = run([imp, ref, first], repeats, warmup=0 if args.smoke else 1, title=f"Import and first step, {repeats} interleaved fresh processes",
              ratios=[Ratio("import ftform_env, s (target 6: < 0.5)", imp.name, None, 0.5, "<="),
                      Ratio("first step of a new process, s (target 6: < 1)", first.name, None, 1.0, "<="),
                      Ratio("import ftform_env / import gymnasium, pettingzoo", imp.name, ref.name)])
    core_mem, vec_mem = memory_case(B), memory_case(B, vector=True)
    mres = run([core_mem, vec_mem], 1 if args.smoke else args.memory_repeats, warmup=0)
    res.cases += [core_mem, vec_mem]
    res.samples.update(mres.samples)
    res.ratios += [Ratio(f"WMRBatch B={B} peak RSS, MiB (target 5: < 1024)", core_mem.name, None, 1024.0, "<="),
                   Ratio(f"VectorEnv B={B} peak RSS, MiB", vec_mem.name, None, 1024.0, "<=")]
    res.extra["heavy modules imported by `import ftform_env`"] = heavy.get("ftform_env", []) or "none"
    return res.report(args.json)


if __name__ == "__main__":
    main()
