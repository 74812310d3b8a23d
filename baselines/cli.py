"""``ftform paper``, ``ftform fixed-time`` and ``ftform control-rate``: the baseline
studies, each writing JSON, a markdown table and PNG figures into ``--out``."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path


def _progress(it, desc=""):
    try:
        from tqdm import tqdm
    except ImportError:  # progress bars are a nicety, not a dependency of the core
        return it
    return tqdm(it, desc=desc)


def _dump(path: Path, obj) -> None:
    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, float) and not math.isfinite(o):
            return None if math.isnan(o) else ("inf" if o > 0 else "-inf")
        if hasattr(o, "item"):
            return clean(o.item())
        return o

    path.write_text(json.dumps(clean(obj), indent=2) + "\n")


def _gain_set(name: str):
    from .params import WMRParams

    return {"default": WMRParams.default, "alternate": WMRParams.alternate, "aggressive": WMRParams.aggressive}[name]()


def _cmd_paper(args) -> int:
    import functools

    import numpy as np

    from .experiments import rho_condition, run_wmr, wmr_metrics
    from .figures import plot_all, save_gif
    from .policies import FixedTimeWMRPolicy
    from .studies import wmr_limits_study

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    params = _gain_set(args.gain_set)
    print(f"paper experiment: 3 followers, paper graph, triangle, 0.4 m circle, {args.duration:g} s at {1 / args.dt:g} Hz, "
          f"mode={args.mode}, gains={args.gain_set}")
    runs = {}
    for mode in dict.fromkeys((args.mode, "centralized")):
        fac = functools.partial(FixedTimeWMRPolicy, mode=mode, params=params)
        runs[mode] = run_wmr(fac, seed=args.seed, duration=args.duration, dt=args.dt,
                             frames_every=0 if (args.no_gif or mode != args.mode) else 10)
    r = runs[args.mode]
    m = wmr_metrics(r)
    m.update(seed=args.seed, dt=args.dt, duration_s=args.duration, mode=args.mode, gain_set=args.gain_set)
    h_norm = 1.0 if args.mode == "distributed" else float(np.linalg.norm(_paper_H(), 2))
    rp = (params.reaching_attitude.rho, params.reaching_position.rho)
    m["rho_condition"] = rho_condition(r, rp, h_norm, after=min(8.0, args.duration / 2))
    exact = wmr_metrics(runs["centralized"])
    late = r["t"][:-1] >= r["t"][-1] - 10.0
    du = r["u"][late] - runs["centralized"]["u"][late]
    m["centralized_closure"] = exact
    m["input_difference_to_centralized_rms"] = [float(v) for v in np.sqrt(np.mean(du**2, axis=(0, 1)))]
    print("  QBot 2e limits from the corners of the ±0.5 m, ±1 rad box (512 teams) …")
    m["box_corners"] = wmr_limits_study(params, mode=args.mode, duration=min(20.0, args.duration))
    m["wall_time_s"] = time.perf_counter() - t0
    _dump(out / "metrics.json", m)
    paths = plot_all(r, out)
    if not args.no_gif:
        save_gif(r["frames"], out / "formation.gif", fps=10)
        paths.append(out / "formation.gif")
    for k in ("settling_time_s", "residual_position_error_max_m", "observer_rms_error_ratio_angular",
              "observer_rms_error_ratio_linear", "peak_angular_accel_rad_s2", "peak_linear_accel_m_s2", "peak_speed_m_s",
              "chattering_angular_rad_s2", "chattering_linear_m_s2", "period3_amplitude_angular_rad_s2",
              "period3_amplitude_linear_m_s2"):
        print(f"  {k:36s} {m[k]:.4g}   (centralized {exact[k]:.4g})")
    print(f"  box corners within QBot limits: {m['box_corners']['within_qbot_limits']}")
    print(f"wrote {out / 'metrics.json'} and {len(paths)} figures to {out}")
    return 0 if not m["diverged"] else 1


def _paper_H():
    from ftform_env import Topology

    return Topology.paper().H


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


def _cmd_fixed_time(args) -> int:
    from .figures import plot_lines
    from .studies import fixed_time_study

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scales = [10.0**k for k in range(args.min_decade, args.max_decade + 1)]
    res = fixed_time_study(orders=args.orders, scales=scales, duration=args.duration, mode=args.mode,
                           gain_set=args.gain_set, relaxation=args.relaxation, progress=_progress)
    _dump(out / "fixed_time.json", res)
    lines = _fixed_time_lines(res)
    series = {}
    for m in args.orders:
        rows = {(r["policy"], r["scale"]): r for r in res["rows"] if r["order"] == m}
        for name in ("fixed_time", "linear"):
            series[f"{name}, m={m}"] = [rows[(name, s)]["settling_time_s"] for s in scales]
    (out / "fixed_time.md").write_text("\n".join(lines) + "\n")
    plot_lines(scales, series, out / "fixed_time_settling.png", xlabel="initial error scale", ylabel="settling time of ||e|| < 0.01 [s]",
               title=f"Fixed-time vs linear ({res['n_followers']}-ring, 1 pinned, {args.mode}, {args.gain_set} gains)", logx=True)
    print("\n".join(lines))
    return 0


def _cmd_control_rate(args) -> int:
    import numpy as np

    from .figures import plot_lines
    from .studies import control_rate_study

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = control_rate_study(rates_hz=args.rates, seeds=range(args.seeds), duration=args.duration, progress=_progress)
    _dump(out / "control_rate.json", res)
    keys = ("settling_time_s", "residual_position_error_rms_m", "chattering_angular_rad_s2", "chattering_linear_m_s2", "observer_rms_error_ratio_linear")
    lines = ["| rate [Hz] | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    summary = {}
    for hz in args.rates:
        rows = [r for r in res["rows"] if r["rate_hz"] == hz]
        vals = {k: np.array([r[k] for r in rows], dtype=float) for k in keys}
        summary[hz] = {k: float(np.mean(v)) for k, v in vals.items()}
        lines.append(f"| {hz:g} | " + " | ".join(f"{v.mean():.4g} ± {v.std():.2g}" for v in vals.values()) + " |")
    (out / "control_rate.md").write_text("\n".join(lines) + "\n")
    plot_lines(list(args.rates), {k: [summary[hz][k] for hz in args.rates] for k in keys[2:4]}, out / "control_rate_chattering.png",
               xlabel="control rate [Hz]", ylabel="chattering index", title="Chattering vs control rate (fixed-time WMR)", logx=True)
    print("\n".join(lines))
    return 0


def _fmt(cell) -> str:
    m, sd = cell["mean"], cell["std"]
    return "∞" if not math.isfinite(m) else f"{m:.3g} ± {sd:.2g}"


def _cmd_robustness(args) -> int:
    from .figures import plot_robustness
    from .robustness import robustness_study

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = robustness_study(seeds=range(args.seeds), duration=args.duration, progress=_progress)
    res["wall_time_s"] = time.perf_counter() - t0
    _dump(out / "robustness.json", res)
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
    (out / "robustness.md").write_text("\n".join(lines) + "\n")
    rows = res["rows"]
    plot_robustness(rows, out / "robustness_residual.png", "residual_error_m", "residual error [m]", logy=True)
    plot_robustness(rows, out / "robustness_chattering.png", "chattering", "chattering index", logy=True)
    plot_robustness(rows, out / "robustness_iae.png", "iae_m_s", "IAE [m·s]", logy=True)
    print("\n".join(lines))
    print(f"wall time {res['wall_time_s']:.0f} s")
    return 0


def add_commands(sub) -> None:
    s = sub.add_parser("paper", help="the paper's WMR experiment (§5): figures 4-9 as PNG, GIF, metrics.json")
    s.add_argument("--out", default="out/paper")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--duration", type=float, default=30.0)
    s.add_argument("--dt", type=float, default=0.01)
    s.add_argument("--no-gif", action="store_true")
    s.add_argument("--mode", choices=["distributed", "jacobi", "centralized"], default="distributed",
                   help="closure of the protocol's loop (the centralized closure is always run beside it)")
    s.add_argument("--gain-set", choices=["default", "alternate", "aggressive"], default="default",
                   help="WMRParams.default(), .alternate() or .aggressive()")
    s.set_defaults(func=_cmd_paper)
    s = sub.add_parser("fixed-time", help="HMAS settling time vs initial-error scale, fixed-time vs linear")
    s.add_argument("--out", default="out/fixed_time")
    s.add_argument("--orders", type=int, nargs="+", default=[2, 3])
    s.add_argument("--min-decade", type=int, default=0, help="smallest initial-error scale, 10^k")
    s.add_argument("--max-decade", type=int, default=6, help="largest initial-error scale, 10^k")
    s.add_argument("--duration", type=float, default=60.0)
    s.add_argument("--mode", choices=["distributed", "jacobi", "centralized"], default="distributed",
                   help="closure of the protocol's loop; one message exchange per control step")
    s.add_argument("--gain-set", choices=["default", "alternate"], default="default",
                   help="surface poles at -1.5 (default) or -1.0 (alternate)")
    s.add_argument("--relaxation", type=float, default=1.0, help="relaxation of the jacobi closure, in (0, 1]")
    s.set_defaults(func=_cmd_fixed_time)
    s = sub.add_parser("control-rate", help="the WMR experiment at several control rates")
    s.add_argument("--out", default="out/control_rate")
    s.add_argument("--rates", type=float, nargs="+", default=[1000, 200, 100, 50])
    s.add_argument("--seeds", type=int, default=3)
    s.add_argument("--duration", type=float, default=30.0)
    s.set_defaults(func=_cmd_control_rate)
    s = sub.add_parser("robustness", help="fixed-time vs linear baseline under delay, loss, noise, saturation and the realistic preset")
    s.add_argument("--out", default="out/robustness")
    s.add_argument("--seeds", type=int, default=10)
    s.add_argument("--duration", type=float, default=20.0)
    s.set_defaults(func=_cmd_robustness)
