"""``ftform compare``: the fixed-time baseline, the linear baseline and every given
checkpoint on the same held-out seeds, with the metrics and the comparison cost of
:mod:`agents.metrics`.

All policies run on one batch core per policy with ``spawn_streams(seed)`` for the
seeds ``HELDOUT_SEED_BASE + i`` (identical initial states, disturbances, delays, losses
and noise).  Output in ``--out``: ``compare.md`` (table, mean ± 95 % t-interval, and
the verdict), ``compare.json`` (everything, per episode), ``error_curves.png`` (mean
formation error ± 95 % band), ``trajectories.png`` (paths of the first seed, every
policy overlaid) and ``cost.png`` (mean cost per policy), and with a learned agent
``formation_fixed_time_vs_best.gif``.  An ``--out`` that already holds a comparison is
refused unless ``overwrite=True`` (:class:`baselines.io.RunDir`); the JSON is strict
(a non-finite number is ``null`` with a ``<name>_reason`` beside it).

Checkpoints are directories (:mod:`agents.loading`); an SB3 zip of the earlier format
is refused unless ``trust=True`` (``--trust-checkpoint``), before any work starts.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

import numpy as np

from baselines.io import RunDir, UsageError, write_json, write_text

from .common import HELDOUT_SEED_BASE, config_differences, family, make_env_kwargs, versions
from .metrics import LAMBDA_ENERGY, MU_CHATTER, episode_metrics, rollout, summarize

__all__ = ["compare", "verdict", "TARGETS", "COMPARE_RESULTS"]

#: The files ``compare`` writes into ``out`` (the GIF only with a learned agent and plots).
COMPARE_RESULTS = ("compare.json", "compare.md", "error_curves.png", "trajectories.png", "cost.png",
                   "formation_fixed_time_vs_best.gif")

#: Targets of the issue: relative change of the best learned agent's mean cost vs the
#: fixed-time baseline (negative = better), and whether its divergence rate may exceed.
TARGETS = {"ideal": 0.05, "qbot_realistic": -0.25}

_COLUMNS = (("cost", "cost J", "{:.4g}"), ("iae", "IAE [m·s]", "{:.4g}"), ("energy", "energy", "{:.4g}"),
            ("chattering", "chattering", "{:.3g}"), ("settling_time_s", "settling [s]", "{:.3g}"),
            ("residual_error_m", "residual [m]", "{:.2e}"), ("total_variation", "TV(u) [/s]", "{:.3g}"),
            ("saturation_fraction", "saturated", "{:.3f}"), ("diverged", "diverged", "{:.2f}"))


def _scenario_of(env_kwargs: Mapping[str, Any]) -> str:
    return str(env_kwargs.get("scenario", "ideal"))


def _label(meta: Mapping[str, Any], path: str, taken: set) -> str:
    base = f"{meta['algo']} {'pure RL' if meta['mode'] == 'pure' else 'residual'}"
    label = base
    if label in taken:
        label = f"{base} ({Path(path).parent.name}/{Path(path).name})"
    k = 2
    while label in taken:
        label = f"{base} #{k}"
        k += 1
    taken.add(label)
    return label


def compare(checkpoints: Sequence[str] = (), out="out/compare", scenario: Optional[str] = None, seeds: int = 20,
            env_overrides: Optional[Mapping[str, Any]] = None, env: str = "wmr", cross_env: bool = False,
            plots: bool = True, progress: bool = True, trust: bool = False, overwrite: bool = False) -> Dict[str, Any]:
    """Run the comparison; returns the document written to ``out/compare.json``.

    ``trust`` allows SB3 zip checkpoints (their loading unpickles and can run code from
    the file); ``overwrite`` replaces an earlier comparison in ``out``."""
    from .loading import CheckpointError, load_agent, read_metadata

    t_start = time.perf_counter()
    out = Path(out)
    run = RunDir(out, COMPARE_RESULTS, "compare", overwrite=overwrite)
    run.check()  # before any work; the directory itself is prepared below
    with run as stage:
        checkpoints = [os.fspath(p) for p in checkpoints]
        metas = [read_metadata(p, trust=trust) for p in checkpoints]
        if metas:
            env = metas[0]["env"]
        if scenario is None:
            if metas:
                env_kwargs = dict(metas[0]["env_kwargs"])
                env_kwargs.update(dict(env_overrides or {}))
            else:
                env_kwargs = make_env_kwargs("ideal", env, env_overrides)
        else:
            env_kwargs = make_env_kwargs(scenario, env, env_overrides)
        fam = family(env)
        try:
            ref_cfg = fam.config_cls.from_options(**env_kwargs)
        except (TypeError, ValueError, KeyError) as e:
            raise UsageError(f"--env-kwargs/--scenario: the env options {json.dumps(env_kwargs)} are refused: {e}") from None
        for p, m in zip(checkpoints, metas):
            if m["env"] != env:
                raise CheckpointError(f"{p} is a {m['env']} agent; the comparison runs the {env} env")
            diff = config_differences(fam.config_cls.from_options(**m["env_kwargs"]), ref_cfg)
            if diff and not cross_env:
                raise CheckpointError(f"{p} was trained in another env ({', '.join(diff)} differ; its env_kwargs = "
                                      f"{json.dumps(m['env_kwargs'])}); pass --cross-env to evaluate it out of its training env")
        seed_list = [HELDOUT_SEED_BASE + i for i in range(int(seeds))]
        policies: List[tuple] = [("fixed-time", None, lambda e: fam.fixed_time_cls(e)), ("linear", None, lambda e: fam.linear_cls(e))]
        taken = {"fixed-time", "linear"}
        for p, m in zip(checkpoints, metas):
            label = _label(m, p, taken)
            policies.append((label, p, lambda e, p=p: load_agent(p, e, check_env=not cross_env, trust=trust)))
        results: Dict[str, Any] = {}
        curves: Dict[str, np.ndarray] = {}
        trajs: Dict[str, Any] = {}
        it = policies
        if progress:
            try:
                from tqdm import tqdm

                it = tqdm(policies, desc="compare", unit="policy")
            except ImportError:
                pass
        for label, path, factory in it:
            t0 = time.perf_counter()
            r = rollout(factory, env_kwargs, seed_list, env=env, trajectory_team=0)
            rows = episode_metrics(r)
            results[label] = {"checkpoint": path, "summary": summarize(rows), "episodes": rows,
                              "wall_s": time.perf_counter() - t0}
            if path is not None:
                m = metas[checkpoints.index(path)]
                results[label]["agent"] = {k: m.get(k) for k in ("algo", "mode", "alpha", "env_kwargs", "training")}
            curves[label] = r["pos_err"].mean(axis=2)  # (B, T+1)
            t_axis = r["t"]
            if "xy" in r:
                trajs[label] = (r["xy"], r["slots"])
        scen = scenario if scenario is not None else _scenario_of(env_kwargs)
        v = verdict(results, scen)
        doc = {
            "scenario": scen,
            "env": env,
            "env_kwargs": env_kwargs,
            "seeds": seed_list,
            "cost": {"definition": "J = IAE + lambda*energy + mu*chattering", "lambda": LAMBDA_ENERGY, "mu": MU_CHATTER},
            "policies": results,
            "verdict": v,
            "versions": versions(),
            "wall_time_s": time.perf_counter() - t_start,
        }
        write_json(stage / "compare.json", doc)
        write_text(stage / "compare.md", markdown(doc) + "\n")
        if plots:
            figs = _plots(stage, t_axis, curves, trajs, results, scen)
            learned = [(lab, f) for lab, path, f in policies if path is not None]
            if learned:
                best = min(learned, key=lambda lf: results[lf[0]]["summary"]["cost"]["mean"])
                figs.append(animate(env_kwargs, [("fixed-time", policies[0][2]), best], seed_list[0],
                                    stage / "formation_fixed_time_vs_best.gif", env=env))
            doc["figures"] = [os.fspath(out / Path(f).name) for f in figs]
    return doc


def animate(env_kwargs: Mapping[str, Any], policies: Sequence[tuple], seed: int, path, env: str = "wmr",
            every: int = 20, fps: float = 10) -> str:
    """Side-by-side GIF (left to right in the order of ``policies``, (label, factory)
    pairs) of one episode on ``seed`` in the PettingZoo env, a frame every ``every`` steps."""
    from baselines.figures import save_gif
    from ftform_env import hmas_formation_v0, wmr_formation_v0

    module = wmr_formation_v0 if env == "wmr" else hmas_formation_v0
    strips = []
    for _, factory in policies:
        penv = module.parallel_env(render_mode="rgb_array", **env_kwargs)
        policy = factory(penv)
        obs, _ = penv.reset(seed=seed)
        policy.reset(seed=seed)
        frames, k = [penv.render()], 0
        while penv.agents:
            obs, *_ = penv.step(policy(obs))
            k += 1
            if k % every == 0:
                frames.append(penv.render())
        strips.append(np.asarray(frames))
    n = min(len(f) for f in strips)
    return save_gif(np.concatenate([f[:n] for f in strips], axis=2), path, fps=fps)


def verdict(results: Mapping[str, Any], scenario: str) -> str:
    """One line: the best learned agent vs the fixed-time baseline, against the target."""
    ft = results["fixed-time"]["summary"]
    learned = [k for k, r in results.items() if r.get("checkpoint")]
    if not learned:
        lin = results["linear"]["summary"]["cost"]["mean"]
        return (f"{scenario}: no learned agent given; linear baseline cost {lin:.4g} vs fixed-time "
                f"{ft['cost']['mean']:.4g} ({_pct(lin, ft['cost']['mean'])}).")
    best = min(learned, key=lambda k: results[k]["summary"]["cost"]["mean"])
    b = results[best]["summary"]
    rel = b["cost"]["mean"] / ft["cost"]["mean"] - 1.0
    div_ok = b["diverged"]["mean"] <= ft["diverged"]["mean"]
    target = TARGETS.get(scenario)
    if target is None:
        tgt = "no target for this scenario"
    elif target >= 0:
        met = rel <= target and div_ok
        tgt = f"target: not worse than +{100 * target:.0f} % → {'met' if met else 'NOT met'}"
    else:
        met = rel <= target and div_ok
        tgt = f"target: ≤ {100 * target:.0f} % with no more divergence → {'met' if met else 'NOT met'}"
    return (f"{scenario}: best learned agent '{best}' cost {b['cost']['mean']:.4g} ± {b['cost']['ci95']:.2g} vs fixed-time "
            f"{ft['cost']['mean']:.4g} ± {ft['cost']['ci95']:.2g} ({100 * rel:+.1f} %), divergence "
            f"{b['diverged']['mean']:.2f} vs {ft['diverged']['mean']:.2f}; {tgt}.")


def _pct(a, b):
    return f"{100 * (a / b - 1):+.1f} %"


def markdown(doc: Mapping[str, Any]) -> str:
    res = doc["policies"]
    ft = res["fixed-time"]["summary"]["cost"]["mean"]
    head = "| policy | " + " | ".join(c[1] for c in _COLUMNS) + " | ΔJ vs fixed-time |"
    lines = [f"Scenario `{doc['scenario']}`, {len(doc['seeds'])} held-out seeds ({doc['seeds'][0]} …), "
             f"J = IAE + {LAMBDA_ENERGY:g}·energy + {MU_CHATTER:g}·chattering; mean ± 95 % t-interval.", "",
             head, "|---" * (len(_COLUMNS) + 2) + "|"]
    for label, r in res.items():
        s = r["summary"]
        cells = [f"{fmt.format(s[k]['mean'])} ± {fmt.format(s[k]['ci95'])}" for k, _, fmt in _COLUMNS]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {_pct(s['cost']['mean'], ft)} |")
    lines += ["", f"**Verdict.** {doc['verdict']}"]
    return "\n".join(lines)


_COLORS = ("C0", "C1", "C3", "C4", "C5", "C6", "C7", "C8", "C9")  # no green: the desired slots are green


def _col(k: int) -> str:
    return _COLORS[k % len(_COLORS)]


def _plots(out: Path, t, curves, trajs, results, scenario) -> List[str]:
    from baselines.figures import _figure, _save, plot_bars

    paths = []
    fig, axes = _figure(figsize=(7.0, 4.4))
    ax = axes[0, 0]
    for k, (label, c) in enumerate(curves.items()):
        mean = c.mean(axis=0)
        n = c.shape[0]
        if n > 1:
            from scipy.stats import t as student

            hw = student.ppf(0.975, n - 1) * c.std(axis=0, ddof=1) / math.sqrt(n)
        else:
            hw = np.zeros_like(mean)
        col = _col(k)
        ax.plot(t, mean, color=col, lw=1.4, label=label)
        ax.fill_between(t, np.maximum(mean - hw, 1e-9), mean + hw, color=col, alpha=0.2, lw=0)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("mean formation error ‖P_i‖ [m]")
    ax.set_title(f"Formation error, {scenario} (mean ± 95 % CI over seeds)")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)
    paths.append(_save(fig, out / "error_curves.png"))
    if trajs:
        fig, axes = _figure(figsize=(6.4, 6.0))
        ax = axes[0, 0]
        first = next(iter(trajs.values()))
        slots = first[1]
        for i in range(slots.shape[1]):
            ax.plot(slots[:, i, 0], slots[:, i, 1], color="green", lw=0.8, ls="--", alpha=0.7,
                    label="desired slots" if i == 0 else None)
        for k, (label, (xy, _)) in enumerate(trajs.items()):
            col = _col(k)
            for i in range(xy.shape[1]):
                ax.plot(xy[:, i, 0], xy[:, i, 1], color=col, lw=1.0, alpha=0.85, label=label if i == 0 else None)
                ax.plot(xy[-1, i, 0], xy[-1, i, 1], "o", color=col, ms=3)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title("Paths of the first held-out seed (dots: final positions)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        paths.append(_save(fig, out / "trajectories.png"))
    labels = list(results)
    paths += plot_bars(labels, [results[k]["summary"]["cost"]["mean"] for k in labels],
                       [results[k]["summary"]["cost"]["ci95"] for k in labels], path=out / "cost.png",
                       ylabel="comparison cost J", title=f"Comparison cost, {scenario}")
    return [os.fspath(p) for p in paths]
