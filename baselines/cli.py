"""``ftform paper``, ``ftform fixed-time``, ``ftform control-rate`` and ``ftform robustness``:
the baseline studies, each writing strict JSON, a markdown table and PNG figures into
``--out``.

Every flag is typed with its range (:mod:`baselines.cliargs`); ``--out`` follows the
policy of :class:`baselines.io.RunDir`: a directory that already holds the command's
results is refused unless ``--overwrite``, and the results of a run appear only when it
succeeds."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from ftform_env.config import LIMITS

from .cliargs import HelpFormatter, bounded_int, out_dir, positive_float, positive_int, seed_int
from .io import RunDir, UsageError, require, write_json, write_text

#: File names each command writes into --out (its results; optional ones included).
PAPER_RESULTS = ("metrics.json", "fig4_trajectories.png", "fig5_Xe.png", "fig6_Ye.png", "fig7_Thetae.png",
                 "fig8_inputs.png", "fig9_disturbance_estimates.png", "formation.gif")
FIXED_TIME_RESULTS = ("fixed_time.json", "fixed_time.md", "fixed_time_settling.png")
CONTROL_RATE_RESULTS = ("control_rate.json", "control_rate.md", "control_rate_chattering.png")
ROBUSTNESS_RESULTS = ("robustness.json", "robustness.md", "robustness_residual.png", "robustness_chattering.png",
                      "robustness_iae.png")
#: Largest --max-decade of ``ftform fixed-time``: the study env's divergence radius is 1e15.
MAX_DECADE = 15
#: Largest --orders of ``ftform fixed-time``: the study surface (baselines.studies.study_params)
#: has κ_p = −0.1, and homogeneous exponents 0 < p_j < 1 need −1/m < κ_p, so m < 10.
MAX_ORDER = 9
#: Most control steps of one run: an env's ``max_cycles`` limit (ftform_env.config.LIMITS).
MAX_STEPS = LIMITS["max_cycles"]


def _progress(it, desc=""):
    try:
        from tqdm import tqdm
    except ImportError:  # progress bars are a nicety, not a dependency of the core
        return it
    return tqdm(it, desc=desc, file=sys.stderr)


#: Window of the chattering index [s] (baselines.experiments.chattering_index): a WMR run
#: must be at least this long.
CHATTER_WINDOW_S = 0.2


def _steps(duration: float, dt: float, flags: str, min_duration: float = 0.0, extra: int = 0) -> int:
    """Control steps of a run; a UsageError naming ``flags`` when there are none, fewer
    than ``min_duration`` needs, or more than an env runs (``extra``: the cycles the run's
    env has beyond the control steps, so steps + extra <= MAX_STEPS)."""
    n = duration / dt
    if math.isfinite(n) and round(n) + extra > MAX_STEPS:
        raise UsageError(f"{flags}: a duration of {duration:g} s at a step of {dt:g} s gives {n:.4g} control steps; "
                         f"a run has at most {MAX_STEPS - extra:,} ({(MAX_STEPS - extra) * dt:g} s at this step)")
    if not math.isfinite(n) or round(n) < 1:
        raise UsageError(f"{flags}: a duration of {duration:g} s at a step of {dt:g} s gives no control step")
    need = max(1, int(round(min_duration / dt)))
    if round(n) < need:
        raise UsageError(f"{flags}: a duration of {duration:g} s is shorter than the {min_duration:g} s window of the "
                         f"chattering index (at least {need} steps of {dt:g} s)")
    return int(round(n))


def _check_wmr_setup(dt: float, flags: str, env_options=None) -> None:
    """Build the WMR env and the fixed-time policy of a run once, so that a step the
    policy or env refuses (e.g. an unstable discrete-time observer) is a UsageError
    naming ``flags`` before any work."""
    from ftform_env import wmr_formation_v0

    from .experiments import PAPER_SETUP
    from .policies import FixedTimeWMRPolicy

    try:
        env = wmr_formation_v0.parallel_env(**dict(PAPER_SETUP, dt=dt, max_cycles=1, **(env_options or {})))
        policy = FixedTimeWMRPolicy(env)
        obs, _ = env.reset(seed=0)
        policy.reset(seed=0)
        policy(obs)
    except (TypeError, ValueError) as e:
        raise UsageError(f"{flags} = {dt:g} s: {e}") from None


def check_environment() -> None:
    """A UsageError naming ``FTFORM_NUM_THREADS`` when that environment variable is set
    to something other than an integer in [1, MAX_THREADS] or ``auto``; called by every
    command that builds an env, before any work."""
    from ftform_env import threads

    try:
        threads.check_environment()
    except (TypeError, ValueError) as e:
        raise UsageError(f"environment variable {e}") from None


class _StepProgress:
    """Progress of one rollout: a line before the first step (which loads or compiles
    the numba kernels), the time it took, then a bar over the steps (tqdm if installed)."""

    def __init__(self, total: int, desc: str, enabled: bool = True):
        self.total, self.desc, self.enabled = total, desc, enabled
        self.bar = None
        self.t0 = time.perf_counter()
        from ftform_env import kernels

        self.compiled = kernels.resolve() == "numba"
        if enabled and self.compiled:
            print(f"{desc}: first step loads the compiled kernels (numba compiles them on the first run after "
                  f"install, up to a minute; cached afterwards) …", file=sys.stderr, flush=True)

    def __call__(self, k: int, total: int) -> None:
        if not self.enabled:
            return
        if k == 1:
            dt = time.perf_counter() - self.t0
            what = ("compiled the kernels" if dt > 2.0 else "kernels ready") if self.compiled else "NumPy backend"
            print(f"{self.desc}: {what}, first step in {dt:.1f} s; {total} steps", file=sys.stderr, flush=True)
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=1, unit="step", desc=self.desc, file=sys.stderr)
            except ImportError:
                self.bar = None
        elif self.bar is not None:
            self.bar.update(1)
        if k == total and self.bar is not None:
            self.bar.close()
            self.bar = None


#: ``--gain-set`` of ``ftform paper``: the named sets of baselines.presets (the paper's setup
#: is the ideal scenario, so ``tuned`` is the ideal preset).
PAPER_GAIN_SETS = ("default", "alternate", "aggressive", "tuned", "tuned:qbot_realistic")


def _gain_set(name: str):
    """``(WMRParams, input_filter_tau)`` of a named set (baselines.presets)."""
    from .presets import resolve_wmr

    return resolve_wmr(name, scenario="ideal", law="fixed-time")


def _paper_H():
    from ftform_env import Topology

    return Topology.paper().H


def _cmd_paper(args) -> int:
    require("matplotlib", "plots", "ftform paper (its figures)")
    import functools

    import numpy as np

    from .experiments import rho_condition, run_wmr, wmr_metrics

    check_environment()
    steps = _steps(args.duration, args.dt, "--duration/--dt", CHATTER_WINDOW_S)
    _check_wmr_setup(args.dt, "--dt")
    from .figures import plot_all, save_gif
    from .policies import FixedTimeWMRPolicy
    from .studies import wmr_limits_study

    params, tau = _gain_set(args.gain_set)
    if args.gain_set == "default":  # the mode's defaults: WMRParams.coupled() for jacobi / centralized
        from .params import WMRParams

        params = WMRParams.for_mode(args.mode)
    with RunDir(args.out, PAPER_RESULTS, "paper", overwrite=args.overwrite) as stage:
        t0 = time.perf_counter()
        print(f"paper experiment: 3 followers, paper graph, triangle, 0.4 m circle, {args.duration:g} s at "
              f"{1 / args.dt:g} Hz ({steps} steps), mode={args.mode}, gains={args.gain_set}")
        runs = {}
        for mode in dict.fromkeys((args.mode, "centralized")):  # the exact closure beside the chosen one
            fac = functools.partial(FixedTimeWMRPolicy, mode=mode, params=params, input_filter_tau=tau)
            progress = _StepProgress(steps, f"paper ({mode})", enabled=not args.no_progress)
            need = FixedTimeWMRPolicy.message_dim_for(mode)
            relay = {"message_dim": need} if mode in ("distributed", "observer") else None
            runs[mode] = run_wmr(fac, seed=args.seed, duration=args.duration, dt=args.dt, env_options=relay,
                                 frames_every=0 if (args.no_gif or mode != args.mode) else 10, on_step=progress)
        r = runs[args.mode]
        m = wmr_metrics(r)
        m.update(seed=args.seed, dt=args.dt, duration_s=args.duration, mode=args.mode, gain_set=args.gain_set,
                 input_filter_tau_s=tau)
        h_norm = 1.0 if args.mode in ("broadcast", "distributed", "observer") else float(np.linalg.norm(_paper_H(), 2))
        rp = (params.reaching_attitude.rho, params.reaching_position.rho)
        m["rho_condition"] = rho_condition(r, rp, h_norm, after=min(8.0, args.duration / 2))
        exact = wmr_metrics(runs["centralized"])
        late = r["t"][:-1] >= r["t"][-1] - 10.0
        du = r["u"][late] - runs["centralized"]["u"][late]
        m["centralized_closure"] = exact
        m["input_difference_to_centralized_rms"] = [float(v) for v in np.sqrt(np.mean(du**2, axis=(0, 1)))]
        if not args.no_progress:
            print("paper: QBot 2e limits from the corners of the ±0.5 m, ±1 rad box (512 teams, one batch) …",
                  file=sys.stderr, flush=True)
        m["box_corners"] = wmr_limits_study(params, mode=args.mode, duration=min(20.0, args.duration), input_filter_tau=tau)
        m["wall_time_s"] = time.perf_counter() - t0
        write_json(stage / "metrics.json", m)
        paths = plot_all(r, stage)
        if not args.no_gif:
            save_gif(r["frames"], stage / "formation.gif", fps=10)
            paths.append(stage / "formation.gif")
    for k in ("settling_time_s", "residual_position_error_max_m", "observer_rms_error_ratio_angular",
              "observer_rms_error_ratio_linear", "peak_angular_accel_rad_s2", "peak_linear_accel_m_s2", "peak_speed_m_s",
              "chattering_angular_rad_s2", "chattering_linear_m_s2", "period3_amplitude_angular_rad_s2",
              "period3_amplitude_linear_m_s2"):
        print(f"  {k:36s} {m[k]:.4g}   (centralized {exact[k]:.4g})")
    print(f"  box corners within QBot limits: {m['box_corners']['within_qbot_limits']}")
    print(f"wrote {Path(args.out) / 'metrics.json'} and {len(paths)} figures to {args.out}")
    return 0 if not m["diverged"] else 1


def _cmd_fixed_time(args) -> int:
    require("matplotlib", "plots", "ftform fixed-time (its figures)")
    from .figures import plot_lines
    from .studies import fixed_time_study

    check_environment()
    _steps(args.duration, 0.01, "--duration")  # the study runs at a 0.01 s step (baselines.studies.hmas_scale_run)
    with RunDir(args.out, FIXED_TIME_RESULTS, "fixed-time", overwrite=args.overwrite) as stage:
        _fixed_time_body(args, stage, plot_lines, fixed_time_study)
    return 0


def _fixed_time_lines(res) -> list:
    """The markdown table and the per-order summary of a fixed-time study result."""
    orders = sorted({r["order"] for r in res["rows"]})
    scales = sorted({r["scale"] for r in res["rows"]})
    lines = ["| m | scale | fixed-time settling [s] | linear settling [s] | fixed-time reaching of s [s] | Theorem 2 bound [s] |",
             "|---|---|---|---|---|---|"]
    for m in orders:
        rows = {(r["policy"], r["scale"]): r for r in res["rows"] if r["order"] == m}
        for s in scales:
            ft, li = rows[("fixed_time", s)], rows[("linear", s)]
            lines.append(f"| {m} | {s:.0e} | {ft['settling_time_s']:.2f} | {li['settling_time_s']:.2f} | {ft['reaching_time_s']:.2f} | {ft['theorem2_bound_s']:.1f} |")
    lines.append("")
    for m, sm in res["summary"].items():
        mm, sl = sm["fixed_time_max_over_min"], sm["linear_seconds_per_decade"]
        lines.append(f"m = {m}: fixed-time max/min settling {'∞' if mm is None else f'{mm:.2f}'}, "
                     f"linear {'–' if sl is None else f'{sl:+.2f}'} s per decade")
    return lines


def _fixed_time_body(args, stage, plot_lines, fixed_time_study) -> None:
    if args.min_decade > args.max_decade:
        raise UsageError(f"--min-decade {args.min_decade} exceeds --max-decade {args.max_decade}")
    if args.relaxation > 1.0:
        raise UsageError(f"--relaxation: must be in (0, 1], got {args.relaxation:g}")
    if args.relaxation != 1.0 and args.mode != "jacobi":
        raise UsageError(f"--relaxation {args.relaxation:g} applies to --mode jacobi only (got --mode {args.mode})")
    scales = [10.0**k for k in range(args.min_decade, args.max_decade + 1)]
    res = fixed_time_study(orders=args.orders, scales=scales, duration=args.duration, mode=args.mode,
                           gain_set=args.gain_set, relaxation=args.relaxation, progress=_progress,
                           leader_access=args.leader_access)
    lines = _fixed_time_lines(res)
    series = {}
    for m in args.orders:
        rows = {(r["policy"], r["scale"]): r for r in res["rows"] if r["order"] == m}
        for name in ("fixed_time", "linear"):
            series[f"{name}, m={m}"] = [rows[(name, s)]["settling_time_s"] for s in scales]
    write_json(stage / "fixed_time.json", res)
    write_text(stage / "fixed_time.md", "\n".join(lines) + "\n")
    plot_lines(scales, series, stage / "fixed_time_settling.png", xlabel="initial error scale",
               ylabel="settling time of ||e|| < 0.01 [s]",
               title=f"Fixed-time vs linear ({res['n_followers']}-ring, 1 pinned, {args.mode}, {args.gain_set} gains)",
               logx=True)
    print("\n".join(lines))


def _cmd_control_rate(args) -> int:
    require("matplotlib", "plots", "ftform control-rate (its figures)")
    import numpy as np

    from .figures import plot_lines
    from .studies import control_rate_study

    check_environment()
    for hz in args.rates:
        dt = 1.0 / hz
        _steps(args.duration, dt, f"--rates {hz:g}/--duration", CHATTER_WINDOW_S)
        _check_wmr_setup(dt, f"--rates {hz:g}: control step", {"substeps": max(1, int(round(dt / 0.005)))})
    with RunDir(args.out, CONTROL_RATE_RESULTS, "control-rate", overwrite=args.overwrite) as stage:
        _control_rate_body(args, stage, np, plot_lines, control_rate_study)
    return 0


def _control_rate_body(args, stage, np, plot_lines, control_rate_study) -> None:
    res = control_rate_study(rates_hz=args.rates, seeds=range(args.seeds), duration=args.duration, progress=_progress)
    keys = ("settling_time_s", "residual_position_error_rms_m", "chattering_angular_rad_s2", "chattering_linear_m_s2", "observer_rms_error_ratio_linear")
    lines = ["| rate [Hz] | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    summary = {}
    for hz in args.rates:
        rows = [r for r in res["rows"] if r["rate_hz"] == hz]
        vals = {k: np.array([r[k] for r in rows], dtype=float) for k in keys}
        summary[hz] = {k: float(np.mean(v)) for k, v in vals.items()}
        lines.append(f"| {hz:g} | " + " | ".join(f"{v.mean():.4g} ± {v.std():.2g}" for v in vals.values()) + " |")
    write_json(stage / "control_rate.json", res)
    write_text(stage / "control_rate.md", "\n".join(lines) + "\n")
    plot_lines(list(args.rates), {k: [summary[hz][k] for hz in args.rates] for k in keys[2:4]},
               stage / "control_rate_chattering.png", xlabel="control rate [Hz]", ylabel="chattering index",
               title="Chattering vs control rate (fixed-time WMR)", logx=True)
    print("\n".join(lines))


def _fmt(cell) -> str:
    m, sd = cell["mean"], cell["std"]
    return "∞" if not math.isfinite(m) else f"{m:.3g} ± {sd:.2g}"


def _cmd_robustness(args) -> int:
    require("matplotlib", "plots", "ftform robustness (its figures)")
    from .figures import plot_robustness
    from .robustness import robustness_study

    check_environment()
    _steps(args.duration, 0.01, "--duration", CHATTER_WINDOW_S, extra=1)  # the study's env runs steps + 1 cycles
    ray_options(args)
    with RunDir(args.out, ROBUSTNESS_RESULTS, "robustness", overwrite=args.overwrite) as stage:
        _robustness_body(args, stage, plot_robustness, robustness_study)
    return 0


def _robustness_body(args, stage, plot_robustness, robustness_study) -> None:
    t0 = time.perf_counter()
    res = robustness_study(seeds=range(args.seeds), duration=args.duration, progress=True, **ray_options(args))
    res["wall_time_s"] = time.perf_counter() - t0
    res["engine"] = "ray" if args.ray else "serial"
    head = ("| factor | level | policy | settled (1 cm) | settling time [s] (median) | residual error [m] | chattering [rad/s², m/s²] "
            "| IAE [m·s] | energy | divergence |")
    lines = [head, "|---" * 10 + "|"]
    for r in res["rows"]:
        n = r["seeds"]
        settled = n - r["settling_time_s"]["n_inf"]
        med = r["settling_time_s"]["median"]
        lines.append(
            f"| {r['factor']} | {'none' if r['level'] is None else r['level']} | {r['policy']} | {settled}/{n} | "
            f"{'∞' if not math.isfinite(med) else f'{med:.2f}'} | {_fmt(r['residual_error_m'])} | {_fmt(r['chattering'])} | "
            f"{_fmt(r['iae_m_s'])} | {_fmt(r['energy'])} | {r['divergence_rate']:.2f} |"
        )
    rows = res["rows"]
    write_json(stage / "robustness.json", res)
    write_text(stage / "robustness.md", "\n".join(lines) + "\n")
    plot_robustness(rows, stage / "robustness_residual.png", "residual_error_m", "residual error [m]", logy=True)
    plot_robustness(rows, stage / "robustness_chattering.png", "chattering", "chattering index", logy=True)
    plot_robustness(rows, stage / "robustness_iae.png", "iae_m_s", "IAE [m·s]", logy=True)
    print("\n".join(lines))
    print(f"wall time {res['wall_time_s']:.0f} s")


def add_out_flags(s, default: str, what: str = "results") -> None:
    """``--out`` (an existing or creatable directory) and ``--overwrite`` of a command."""
    s.add_argument("--out", type=out_dir, default=default, metavar="DIR",
                   help=f"directory for the {what} (created if needed); refused if it already holds this command's "
                        f"results, unless --overwrite")
    s.add_argument("--overwrite", action="store_true",
                   help="replace this command's previous results in --out (and remove those of them this run does not "
                        "write again); other files in --out are kept")


def add_ray_flags(s, what: str = "tasks") -> None:
    """``--ray``, ``--address`` and ``--ray-cpus`` of a sweep command (:func:`ray_options`)."""
    s.add_argument("--ray", action="store_true",
                   help=f"run the {what} as Ray tasks (needs the ray extra); the results are the serial run's, bit for bit")
    s.add_argument("--address", type=ray_address, default=None, metavar="ADDR",
                   help="with --ray: join the Ray cluster at ADDR (auto, HOST:PORT or ray://HOST:PORT; the package must be "
                        "installed on every node); default %(default)s: a local Ray instance")
    s.add_argument("--ray-cpus", type=positive_int, default=None, metavar="K",
                   help="with --ray and no --address: CPUs of the local Ray instance, integer >= 1; default %(default)s: "
                        "all of this machine's")


def ray_address(text: str) -> str:
    """A Ray cluster address: ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``."""
    import argparse
    import re

    t = text.strip()
    if t == "auto" or re.fullmatch(r"(ray://)?[A-Za-z0-9_.\-\[\]:]+:[0-9]{1,5}", t):
        return t
    raise argparse.ArgumentTypeError(f"expected auto, HOST:PORT or ray://HOST:PORT, got {text!r}")


def ray_options(args) -> dict:
    """``use_ray`` / ``address`` / ``num_cpus`` of the parsed ``--ray`` flags; a
    UsageError for ``--address`` or ``--ray-cpus`` without ``--ray``, or ``--ray``
    without Ray installed (checked before any work)."""
    if not args.ray:
        for flag, v in (("--address", args.address), ("--ray-cpus", args.ray_cpus)):
            if v is not None:
                raise UsageError(f"{flag} needs --ray")
        return {}
    if args.address is not None and args.ray_cpus is not None:
        raise UsageError("--ray-cpus sets the CPUs of a local Ray instance; a cluster (--address) has its own")
    from .tasks import require_ray

    require_ray()
    return {"use_ray": True, "address": args.address, "num_cpus": args.ray_cpus}


def add_commands(sub) -> None:
    from .policies import HMAS_MODES, WMR_MODES

    s = sub.add_parser("paper", help="the paper's WMR experiment (§5): figures 4-9 as PNG, GIF, metrics.json",
                       formatter_class=HelpFormatter)
    add_out_flags(s, "out/paper")
    s.add_argument("--seed", type=seed_int, default=0, help="seed of the disturbances and initial state (integer >= 0)")
    s.add_argument("--duration", type=positive_float, default=30.0, metavar="SECONDS",
                   help=f"simulated time [s], finite > 0; at most {MAX_STEPS:,} steps of --dt")
    s.add_argument("--dt", type=positive_float, default=0.01, metavar="SECONDS",
                   help="control step [s], finite > 0 and at most --duration")
    s.add_argument("--no-gif", action="store_true", help="skip the animation formation.gif")
    s.add_argument("--no-progress", action="store_true", help="no progress lines or bar on stderr")
    s.add_argument("--mode", choices=list(WMR_MODES), default="broadcast",
                   help="closure of the protocol's loop (the centralized closure is always run beside it): the law on "
                        "the leader broadcast (broadcast), on a leader estimate relayed over the graph (distributed), "
                        "one sweep on previous-step messages (jacobi) or exact (centralized)")
    s.add_argument("--gain-set", choices=list(PAPER_GAIN_SETS), default="default",
                   help="the mode's defaults (WMRParams.default(), or .coupled() with --mode jacobi or centralized), "
                        ".alternate(), .aggressive(), or a tuned preset with its input filter "
                        "(tuned: the ideal scenario's; tuned:qbot_realistic)")
    s.set_defaults(func=_cmd_paper)
    s = sub.add_parser("fixed-time", help="HMAS settling time vs initial-error scale, fixed-time vs linear",
                       formatter_class=HelpFormatter)
    add_out_flags(s, "out/fixed_time")
    s.add_argument("--orders", type=bounded_int(1, MAX_ORDER), nargs="+", default=[2, 3], metavar="M",
                   help=f"orders m of the agents' integrator chains (integers 1 … {MAX_ORDER}: the study surface's "
                        f"homogeneity degree -0.1 needs m < 10)")
    s.add_argument("--min-decade", type=bounded_int(0, MAX_DECADE), default=0, metavar="K",
                   help=f"smallest initial-error scale 1e{{K}} (integer 0 … {MAX_DECADE}, at most --max-decade)")
    s.add_argument("--max-decade", type=bounded_int(0, MAX_DECADE), default=6, metavar="K",
                   help=f"initial-error scales 1e0 … 1e{{K}} (integer 0 … {MAX_DECADE}: the study env's divergence "
                        f"radius is 1e15)")
    s.add_argument("--duration", type=positive_float, default=60.0, metavar="SECONDS",
                   help=f"simulated time per run [s] at a 0.01 s step, finite > 0 and at most {MAX_STEPS // 100:,} s "
                        f"({MAX_STEPS:,} steps)")
    s.add_argument("--mode", choices=list(HMAS_MODES), default="relay",
                   help="closure of the protocol's loop, one message exchange per control step: min-hop "
                        "leader-estimate relay (relay), one sweep on previous-step messages (jacobi) or exact "
                        "(centralized)")
    s.add_argument("--gain-set", choices=["default", "alternate"], default="default",
                   help="surface poles at -1.5 (default) or -1.0 (alternate)")
    s.add_argument("--relaxation", type=positive_float, default=1.0, metavar="LAMBDA",
                   help="relaxation of the jacobi closure, in (0, 1]")
    s.add_argument("--leader-access", choices=["broadcast", "pinned"], default="broadcast",
                   help="the env's leader_access: every follower holds the leader packet (broadcast) or only the "
                        "pinned ones (pinned)")
    s.set_defaults(func=_cmd_fixed_time)
    s = sub.add_parser("control-rate", help="the WMR experiment at several control rates",
                       formatter_class=HelpFormatter)
    add_out_flags(s, "out/control_rate")
    s.add_argument("--rates", type=positive_float, nargs="+", default=[1000, 200, 100, 50], metavar="HZ",
                   help=f"control rates [Hz], finite > 0; --duration at most {MAX_STEPS:,} steps at each rate")
    s.add_argument("--seeds", type=positive_int, default=3, help="seeds per rate (seeds 0 … N-1, integer >= 1)")
    s.add_argument("--duration", type=positive_float, default=30.0, metavar="SECONDS",
                   help="simulated time per run [s], finite > 0")
    s.set_defaults(func=_cmd_control_rate)
    s = sub.add_parser("robustness", help="fixed-time vs linear baseline under delay, loss, noise, saturation and the realistic preset",
                       formatter_class=HelpFormatter)
    add_out_flags(s, "out/robustness")
    s.add_argument("--seeds", type=positive_int, default=10, help="seeds per cell (seeds 0 … N-1, integer >= 1)")
    s.add_argument("--duration", type=positive_float, default=20.0, metavar="SECONDS",
                   help=f"simulated time per run [s] at a 0.01 s step, finite > 0 and below {MAX_STEPS // 100:,} s "
                        f"({MAX_STEPS - 1:,} steps)")
    add_ray_flags(s, "cells (one task per cell and policy, all seeds in one batch)")
    s.set_defaults(func=_cmd_robustness)
