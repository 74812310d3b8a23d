"""The step kernels' sin/cos: the hand-written branch-free fdlibm polynomials
(``ftform_env.kernels_numba._sincos_reduced``) against the library's ``math.sin`` /
``math.cos``, which numba vectorises with Intel's SVML when the ``intel-cmplr-lib-rt``
package is installed (``numba.config.USING_SVML``) and calls from libm otherwise.

The library variant is the same kernel module with only ``_sincos_reduced`` replaced,
generated into a temporary directory and attached to a WMR model variant through
``CompiledStep.module``.  ``WMRBatch.step`` (N = 3, default config, zero actions) in
agent-steps/s, interleaved.

    python benchmarks/bench_sincos.py [--repeats 7] [--sizes 1 1024 4096] [--steps 40] [--json OUT]

Run it once in an environment without and once with ``intel-cmplr-lib-rt``.
"""
from __future__ import annotations

import os
import re
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, core_step_rate, run, single_thread, positive_int  # noqa: E402

single_thread()


VARIANT = "ftform_kernels_library_sincos"
LIBRARY = '''def _sincos_reduced(x):
    """sin and cos from the library (SVML when numba uses it, else libm)."""
    return math.sin(x), math.cos(x)

'''


def _library_module() -> str:
    """Write the library-sin/cos variant of the kernel module; return its module name."""
    import ftform_env.kernels_numba as k

    src = open(k.__file__, encoding="utf-8").read()
    start = src.index("def _sincos_reduced(x):")
    end = src.index("@njit", start)
    src = src[:start] + LIBRARY + src[end:]
    src = re.sub(r"from \.(\w+) import", r"from ftform_env.\1 import", src)
    d = os.path.join(tempfile.gettempdir(), "ftform-sincos-variant")  # fixed, so numba's cache is reused
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, VARIANT + ".py"), "w", encoding="utf-8") as f:
        f.write(src)
    sys.path.insert(0, d)
    return VARIANT


def case(kind, B, steps, module):
    def setup():
        from ftform_env.config import WMRConfig
        from ftform_env.kernels import CompiledStep
        from ftform_env.simulation import TeamBatch
        from ftform_env.wmr import WMR, WMRModel

        if kind == "library":
            class LibraryWMR(WMRModel):
                compiled = CompiledStep("wmr_step", "wmr_observe", ("x", "leader"), module=module)

            model = LibraryWMR()
        else:
            model = WMR
        return core_step_rate(TeamBatch(model, WMRConfig.from_options(), batch=B), steps)

    return Case(f"WMRBatch.step B={B}, {kind} sin/cos", setup, "agent-steps/s")


def main(argv=None):
    import numba

    p = base_parser(__doc__, repeats=7)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[1, 1024, 4096])
    p.add_argument("--steps", type=positive_int, default=40, help="steps per measured run")
    args = p.parse_args(argv)
    sizes = [4] if args.smoke else args.sizes
    steps = 3 if args.smoke else args.steps
    repeats = 2 if args.smoke else args.repeats
    module = _library_module()
    cases, ratios = [], []
    for B in sizes:
        c = {k: case(k, B, steps, module) for k in ("hand-written", "library")}
        cases += list(c.values())
        ratios.append(Ratio(f"library / hand-written, B={B}", c["library"].name, c["hand-written"].name))
    svml = bool(getattr(numba.config, "USING_SVML", False))
    res = run(cases, repeats, title=f"sin/cos in the WMR step kernel (numba {numba.__version__}, SVML {'on' if svml else 'off'}), "
                                    f"{steps} steps per run, {repeats} interleaved runs", ratios=ratios)
    res.extra["numba.config.USING_SVML"] = svml
    return res.report(args.json)


if __name__ == "__main__":
    main()
