"""``ftform compare``: the fixed-time baseline, the linear baseline and every given
checkpoint on the same held-out seeds, with the metrics and the comparison cost of
:mod:`agents.metrics`.

All policies run on one batch core per policy with ``spawn_streams(seed)`` for the
seeds ``seed_base + i`` (default ``HELDOUT_SEED_BASE``; identical initial states,
disturbances, delays, losses and noise).

Scripted rows: every registered controller with a compare label that supports the env
(:func:`scripted_rows`, :mod:`baselines.registry`), in registration order: the default
fixed-time and linear laws (``fixed-time``, ``linear``) and, where
``baselines/presets/<scenario>.json`` holds them, their tuned presets (``fixed-time
(tuned)``, ``linear (tuned)``, ``params="tuned"`` with the preset's input filter); the
tracking law of :mod:`baselines.tracking` (``tracking``, and ``tracking (tuned)`` where its
preset exists) on the WMR; then every controller added with ``baselines.register``.  The *best scripted* row is the one of lowest mean J.  For every checkpoint
the paired per-seed difference ΔJ_s = J_agent,s − J_ref,s is reported against the tuned
fixed-time row (the targets' reference; the default fixed-time row without a preset) and
against the best scripted row, as mean ± 95 % t-interval.  The verdict names the best
scripted baseline.  Output in ``--out``: ``compare.md`` (table, mean ± 95 % t-interval, and
the verdict), ``compare.json`` (everything, per episode), ``error_curves.png`` (mean
formation error ± 95 % band), ``trajectories.png`` (paths of the first seed, every
policy overlaid) and ``cost.png`` (mean cost per policy), and with a learned agent
``formation_fixed_time_vs_best.gif``.  An ``--out`` that already holds a comparison is
refused unless ``overwrite=True`` (:class:`baselines.io.RunDir`); the JSON is strict
(a non-finite number is ``null`` with a ``<name>_reason`` beside it; with one seed no
t-interval is defined: every ``ci95`` is ``null`` with its ``ci95_reason``, and the table
says ``n/a (1 seed)``).

Checkpoints are directories (:mod:`agents.loading`); an SB3 zip of the earlier format
is refused unless ``trust=True`` (``--trust-checkpoint``), before any work starts.  A
checkpoint of a training run that did not complete (:func:`agents.train.run_status`:
interrupted, failed, still running, or written before the status field and without
``last/``) is refused too, unless ``allow_incomplete=True`` (``--allow-incomplete``): its
row is then labelled ``[<status> run]`` and records ``training_status``.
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
from baselines.registry import BASELINES

from .common import DEFAULT_MODEL, HELDOUT_SEED_BASE, config_differences, family, make_env_kwargs, versions
from .metrics import LAMBDA_ENERGY, MU_CHATTER, episode_metrics, rollout, summarize

__all__ = ["compare", "verdict", "policy_factory", "policy_row", "scripted_rows", "TARGETS", "COMPARE_RESULTS"]

#: The files ``compare`` writes into ``out`` (the GIF only with a learned agent and plots).
COMPARE_RESULTS = ("compare.json", "compare.md", "error_curves.png", "trajectories.png", "cost.png",
                   "formation_fixed_time_vs_best.gif")

#: Targets: relative change of the best learned agent's mean cost vs the tuned fixed-time
#: baseline (negative = better).  qbot_realistic also needs IAE no worse than the
#: reference's and a paired ΔJ interval below 0; no row may diverge more often.
TARGETS = {"ideal": 0.05, "qbot_realistic": -0.20}

#: The rows of the shipped laws (their compare labels in :mod:`baselines.registry`).
FT, LIN, FT_TUNED, LIN_TUNED, TRK, TRK_TUNED = (BASELINES[n].compare for n in (
    "fixed_time", "linear", "fixed_time:tuned", "linear:tuned", "tracking", "tracking:tuned"))
#: The uncontrolled team, a row when a pure-RL checkpoint is compared: its initial policy
#: outputs exactly zero (a zero-initialised last layer), so this row is also its start.
ZERO = BASELINES["zero"].compare

_COLUMNS = (("cost", "cost J", "{:.4g}"), ("iae", "IAE [m·s]", "{:.4g}"), ("energy", "energy", "{:.4g}"),
            ("chattering", "chattering", "{:.3g}"), ("settling_time_s", "settling [s]", "{:.3g}"),
            ("residual_error_m", "residual [m]", "{:.2e}"), ("total_variation", "TV(u) [/s]", "{:.3g}"),
            ("saturation_fraction", "saturated", "{:.3f}"), ("diverged", "diverged", "{:.2f}"))
#: Columns shown when every row has them: J on the applied input, and the safety metrics of
#: teams with collision checking (env options robot_radius / obstacles; docs/conditions.md).
_OPTIONAL_COLUMNS = (("cost_applied", "J (applied u)", "{:.4g}"), ("safety_cost", "safety cost", "{:.3g}"),
                     ("collided", "collided", "{:.2f}"), ("collisions", "collisions", "{:.3g}"),
                     ("min_robot_clearance_m", "min robot clearance [m]", "{:.3g}"),
                     ("min_obstacle_clearance_m", "min obstacle clearance [m]", "{:.3g}"))


def _scenario_of(env_kwargs: Mapping[str, Any]) -> str:
    return str(env_kwargs.get("scenario", "ideal"))


def _label(meta: Mapping[str, Any], path: str, taken: set, qualify: bool = False) -> str:
    """``"<algo> residual|pure RL"`` (``(rllib)``, ``(benchmarl)`` and BenchMARL's algorithm
    for the other engines), with ``(<run>/<checkpoint>)`` when ``qualify`` (several
    checkpoints compared: every row names its run) or the plain label is taken."""
    training = meta.get("training") or {}
    algo = training.get("algorithm", meta["algo"]) if training.get("engine") == "benchmarl" else meta["algo"]
    base = f"{algo} {'pure RL' if meta['mode'] == 'pure' else 'residual'}"
    if training.get("engine") in ("rllib", "benchmarl"):
        base += f" ({training['engine']})"
    label = base
    if qualify or label in taken:
        label = f"{base} ({Path(path).parent.name}/{Path(path).name})"
    k = 2
    while label in taken:
        label = f"{base} #{k}"
        k += 1
    taken.add(label)
    return label


def compare(checkpoints: Sequence[str] = (), out="out/compare", scenario: Optional[str] = None, seeds: int = 20,
            env_overrides: Optional[Mapping[str, Any]] = None, env: Optional[str] = None, cross_env: bool = False,
            plots: bool = True, progress: bool = True, trust: bool = False, overwrite: bool = False,
            seed_base: int = HELDOUT_SEED_BASE, tuned: bool = True, use_ray: bool = False,
            address: Optional[str] = None, num_cpus: Optional[int] = None, allow_incomplete: bool = False) -> Dict[str, Any]:
    """Run the comparison; returns the document written to ``out/compare.json``.

    ``trust`` allows SB3 zip checkpoints (their loading unpickles and can run code from
    the file); ``allow_incomplete`` accepts checkpoints of training runs that did not
    complete (labelled); ``overwrite`` replaces an earlier comparison in ``out``; ``seed_base``
    is the first evaluation seed; ``tuned=False`` leaves the tuned scripted rows out.
    ``use_ray`` runs each row (policy) as a Ray task (:func:`baselines.tasks.map_tasks`;
    local Ray with ``num_cpus`` CPUs, or the cluster at ``address``), with the serial
    run's numbers bit for bit; only ``wall_s`` and ``wall_time_s`` differ.  ``env`` is a
    registered robot model (None: the checkpoints' env, else ``DEFAULT_MODEL``); the
    controllers that support it are the scripted rows (:func:`scripted_rows`), and a model
    none applies to is compared against the zero input."""
    from .loading import CheckpointError, read_metadata

    t_start = time.perf_counter()
    out = Path(out)
    run = RunDir(out, COMPARE_RESULTS, "compare", overwrite=overwrite)
    run.check()  # before any work; the directory itself is prepared below
    statuses = _training_statuses(checkpoints, allow_incomplete)
    with run as stage:
        checkpoints = [os.fspath(p) for p in checkpoints]
        metas = [read_metadata(p, trust=trust) for p in checkpoints]
        if env is None:
            env = metas[0]["env"] if metas else DEFAULT_MODEL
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
        seed_list = [int(seed_base) + i for i in range(int(seeds))]
        scen0 = scenario if scenario is not None else _scenario_of(env_kwargs)
        rows_spec, tuned_note = scripted_rows(env, env_kwargs, tuned, pure=any(m["mode"] == "pure" for m in metas))
        taken = {c.compare for c in BASELINES.values() if c.compare}
        for p, m, st in zip(checkpoints, metas, statuses):
            label = _label(m, p, taken, qualify=len(checkpoints) > 1)
            if st is not None:  # a run that did not complete, accepted with allow_incomplete
                taken.discard(label)
                label = f"{label} [{st} run]"
                taken.add(label)
            rows_spec.append((label, "checkpoint", p))
        policies: List[tuple] = [(label, path, policy_factory(kind, env, path, check_env=not cross_env, trust=trust))
                                 for label, kind, path in rows_spec]
        from baselines.tasks import map_tasks

        # absolute checkpoint paths: a Ray worker may run in another directory (on a cluster, the
        # checkpoints must be at the same path on every node, e.g. a shared file system)
        tasks = [(kind, env, None if path is None else os.path.abspath(path), not cross_env, trust, env_kwargs, seed_list)
                 for _, kind, path in rows_spec]
        span = f"seeds {seed_list[0]}…{seed_list[-1]}" if len(seed_list) > 1 else f"seed {seed_list[0]}"
        labels = [f"{label} ({span})" for label, _, _ in rows_spec]
        outs = map_tasks(policy_row, tasks, labels, use_ray=use_ray, address=address, num_cpus=num_cpus,
                         desc="compare", progress=progress)
        results: Dict[str, Any] = {}
        curves: Dict[str, np.ndarray] = {}
        trajs: Dict[str, Any] = {}
        for (label, _, path), o in zip(rows_spec, outs):
            results[label] = {"checkpoint": path, "summary": o["summary"], "episodes": o["episodes"], "wall_s": o["wall_s"]}
            if path is not None:
                m = metas[checkpoints.index(path)]
                results[label]["agent"] = {k: m.get(k) for k in ("algo", "mode", "alpha", "env_kwargs", "training")}
                st = statuses[checkpoints.index(path)]
                if st is not None:
                    results[label]["training_status"] = st
            curves[label] = o["curve"]
            t_axis = o["t"]
            if o["xy"] is not None:
                trajs[label] = (o["xy"], o["slots"])
        scen = scen0
        paired = paired_differences(results)
        for label, d in paired.items():
            results[label]["paired"] = d
        undefined_intervals(results)
        v = verdict(results, scen)
        doc = {
            "scenario": scen,
            "env": env,
            "env_kwargs": env_kwargs,
            "seeds": seed_list,
            "cost": {"definition": "J = IAE + lambda*energy + mu*chattering", "lambda": LAMBDA_ENERGY, "mu": MU_CHATTER},
            "policies": results,
            "verdict": v,
            "best_scripted": best_scripted(results),
            "tuned_rows": tuned_note or "from baselines/presets",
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
                ref = reference_row(results)
                ref_factory = next(f for lab, _, f in policies if lab == ref)
                figs.append(animate(env_kwargs, [(ref, ref_factory), best], seed_list[0],
                                    stage / "formation_fixed_time_vs_best.gif", env=env))
            doc["figures"] = [os.fspath(out / Path(f).name) for f in figs]
    return doc


def _training_statuses(checkpoints: Sequence[str], allow_incomplete: bool) -> List[Optional[str]]:
    """Per checkpoint: None when it is outside a training run or its run completed, else the
    run's status (:func:`agents.train.run_status`); a :class:`UsageError` for such a
    checkpoint unless ``allow_incomplete``."""
    from .train import checkpoint_run_status

    out: List[Optional[str]] = []
    for p in checkpoints:
        rs = checkpoint_run_status(p)
        if rs is None or rs[1] == "complete":
            out.append(None)
            continue
        run_dir, status = rs
        why = ("it has no status and no last/ checkpoint" if status == "incomplete"
               else f"its config.json records \"status\": \"{status}\"")
        if not allow_incomplete:
            raise UsageError(f"CHECKPOINT {p}: its training run {run_dir} did not complete ({why}); pass "
                             f"--allow-incomplete to compare it anyway (its row is labelled)")
        out.append(status)
    return out


def scripted_rows(env: str, env_kwargs: Mapping[str, Any], tuned: bool = True, pure: bool = False):
    """The scripted rows ``[(label, name, None)]`` of a comparison on the model ``env`` with
    ``env_kwargs``, and the note on the tuned rows (None: none was left out).

    Every registered controller with a compare label that supports the env
    (:meth:`baselines.registry.Controller.reason`), in registration order; ``tuned=False``
    leaves out those that load a tuned preset.  The zero input (the uncontrolled team) is a
    row with a pure-RL checkpoint (``pure``) or where no other controller applies."""
    from .common import core_env, make_core

    probe = core_env(make_core(env_kwargs, 1, env))  # what the controllers' supports read
    rows: List[tuple] = []
    left_out: List[str] = []
    for name, c in BASELINES.items():
        if c.compare is None or c.compare == ZERO or (c.tuned and not tuned):
            continue
        why = c.reason(probe)
        if why is None:
            rows.append((c.compare, name, None))
        elif c.tuned:
            left_out.append(why)
    if pure or not rows:
        rows.append((ZERO, "zero", None))
    note = None
    if left_out:
        some = any(BASELINES[name].tuned for _, name, _ in rows)
        note = ("some tuned rows left out: " if some else "no tuned rows: ") + left_out[0]
    return rows, note


def policy_factory(kind: str, env: str, path: Optional[str] = None, check_env: bool = True, trust: bool = False):
    """The factory ``f(env_like) -> policy`` of one row: ``kind`` a registered controller
    (:func:`baselines.registry.names`: ``"fixed_time"``, ``"linear"``,
    ``"fixed_time:tuned"``, …) or ``"checkpoint"`` (the agent at ``path``)."""
    if kind == "checkpoint":
        from .loading import load_agent

        return lambda e: load_agent(path, e, check_env=check_env, trust=trust)
    from baselines.registry import make_baseline

    return lambda e: make_baseline(kind, e)


def policy_row(kind: str, env: str, path: Optional[str], check_env: bool, trust: bool, env_kwargs: Mapping[str, Any],
               seeds: Sequence[int]) -> Dict[str, Any]:
    """One row of the comparison: the policy of :func:`policy_factory` on ``seeds`` (one
    batch core).  A pure function of its arguments (one Ray task).  Returns
    ``summary``, ``episodes``, ``wall_s``, ``curve`` (B, T+1) mean formation error, ``t``
    and the first team's ``xy`` / ``slots`` (None without them)."""
    t0 = time.perf_counter()
    r = rollout(policy_factory(kind, env, path, check_env, trust), env_kwargs, list(seeds), env=env, trajectory_team=0)
    rows = episode_metrics(r)
    return {"summary": summarize(rows), "episodes": rows, "wall_s": time.perf_counter() - t0,
            "curve": r["pos_err"].mean(axis=2), "t": r["t"], "xy": r.get("xy"), "slots": r.get("slots")}


def animate(env_kwargs: Mapping[str, Any], policies: Sequence[tuple], seed: int, path, env: str = DEFAULT_MODEL,
            every: int = 20, fps: float = 10) -> str:
    """Side-by-side GIF (left to right in the order of ``policies``, (label, factory)
    pairs) of one episode on ``seed`` in the PettingZoo env, a frame every ``every`` steps."""
    from baselines.figures import save_gif
    from ftform_env.model_registry import v0_module

    module = v0_module(env)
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


#: Why a ``ci95`` is ``null``: a t-interval needs the spread of at least two samples.
ONE_SEED_REASON = "one seed: a 95 % t-interval needs at least 2 seeds (--seeds >= 2)"


def undefined_intervals(obj: Any) -> None:
    """Set every ``ci95`` of a summary or paired difference over fewer than 2 samples
    (its ``n``) to None, with ``ci95_reason`` beside it, in place (``t_interval`` gives a
    half-width 0 for one sample, which would read as an exact value)."""
    if isinstance(obj, dict):
        if "ci95" in obj and isinstance(obj.get("n"), int) and obj["n"] < 2:
            obj["ci95"] = None
            obj["ci95_reason"] = ONE_SEED_REASON
        for v in obj.values():
            undefined_intervals(v)


def _ci(hw: Optional[float], fmt: str = "{:.2g}", na: str = "n/a (1 seed)") -> str:
    """A half-width as text; ``na`` where it is not defined (None)."""
    return na if hw is None else fmt.format(hw)


def best_scripted(results: Mapping[str, Any]) -> str:
    """Label of the scripted row of lowest mean J (the zero input is no controller; it is
    the row only for a model without scripted laws)."""
    rows = [k for k in results if not results[k].get("checkpoint") and k != ZERO] or [ZERO]
    return min(rows, key=lambda k: results[k]["summary"]["cost"]["mean"])


def reference_row(results: Mapping[str, Any]) -> str:
    """The targets' reference: the tuned fixed-time row, else the default one (for a
    model without a fixed-time law: the best scripted row)."""
    return FT_TUNED if FT_TUNED in results else FT if FT in results else best_scripted(results)


def _paired(a: Sequence[Mapping[str, float]], b: Sequence[Mapping[str, float]], key: str = "cost") -> Dict[str, float]:
    from .metrics import t_interval

    sa, sb = [int(x["seed"]) for x in a], [int(x["seed"]) for x in b]
    if sa != sb:
        raise ValueError("paired differences need the same seeds in the same order")
    d = np.asarray([float(x[key]) for x in a]) - np.asarray([float(x[key]) for x in b])
    mean, hw = t_interval(d)
    ref = float(np.mean([float(x[key]) for x in b]))
    return {"mean": mean, "ci95": hw, "n": int(d.size), "relative": mean / ref if ref else float("nan")}


def paired_differences(results: Mapping[str, Any]) -> Dict[str, Dict[str, Any]]:
    """{checkpoint label: {"vs_reference": …, "vs_best_scripted": …}}: per-seed ΔJ (and ΔIAE)
    of each checkpoint against the tuned fixed-time row and the best scripted row, and, for
    pure RL with the zero-input row present, ``"vs_zero_input"`` (its initial policy)."""
    ref, best = reference_row(results), best_scripted(results)
    out = {}
    for label, r in results.items():
        if not r.get("checkpoint"):
            continue
        out[label] = {}
        against = [("vs_reference", ref), ("vs_best_scripted", best)]
        if ZERO in results and (r.get("agent") or {}).get("mode") == "pure":
            against.append(("vs_zero_input", ZERO))
        for key, other in against:
            d = _paired(r["episodes"], results[other]["episodes"])
            d["against"] = other
            d["iae"] = _paired(r["episodes"], results[other]["episodes"], "iae")
            out[label][key] = d
    return out


def verdict(results: Mapping[str, Any], scenario: str) -> str:
    """One line: the best scripted baseline, and the best learned agent against the
    tuned fixed-time baseline (the target's reference) and the best scripted one."""
    best_s = best_scripted(results)
    bs = results[best_s]["summary"]
    ref = reference_row(results)
    rs = results[ref]["summary"]
    head = (f"{scenario}: best scripted baseline '{best_s}' J {bs['cost']['mean']:.4g} ± {_ci(bs['cost']['ci95'])}"
            + ("" if best_s == ref else f" ('{ref}' {rs['cost']['mean']:.4g} ± {_ci(rs['cost']['ci95'])})"))
    learned = [k for k, r in results.items() if r.get("checkpoint")]
    if not learned:
        return head + "; no learned agent given."
    best = min(learned, key=lambda k: results[k]["summary"]["cost"]["mean"])
    b = results[best]["summary"]
    pr = results[best].get("paired") or paired_differences(results)[best]
    dref, dbest = pr["vs_reference"], pr["vs_best_scripted"]
    rel = b["cost"]["mean"] / rs["cost"]["mean"] - 1.0
    div_ok = b["diverged"]["mean"] <= rs["diverged"]["mean"]
    target = TARGETS.get(scenario)
    if target is None:
        tgt = "no target for this scenario"
    elif target >= 0:
        met = rel <= target and div_ok
        tgt = f"target vs '{ref}': not worse than +{100 * target:.0f} % → {'met' if met else 'NOT met'}"
    else:
        iae_ok = b["iae"]["mean"] <= rs["iae"]["mean"]
        ci_ok = dref["ci95"] is not None and dref["mean"] + dref["ci95"] < 0  # no interval: not shown below 0
        met = rel <= target and div_ok and iae_ok and ci_ok
        tgt = (f"target vs '{ref}': ≤ {100 * target:.0f} % in J, IAE no worse, ΔJ interval below 0, no more divergence "
               f"→ {'met' if met else 'NOT met'} (one checkpoint; the target is stated over ≥ 3 training seeds)")
    vs_best = ("" if dbest["against"] == ref else
               f", vs '{dbest['against']}' {dbest['mean']:+.4g} ± {_ci(dbest['ci95'])}")
    return (head + f"; best learned agent '{best}' J {b['cost']['mean']:.4g} ± {_ci(b['cost']['ci95'])}, paired ΔJ vs "
            f"'{ref}' {dref['mean']:+.4g} ± {_ci(dref['ci95'])} ({100 * rel:+.1f} %){vs_best}; divergence "
            f"{b['diverged']['mean']:.2f} vs {rs['diverged']['mean']:.2f}; {tgt}.")


def _pct(a, b):
    return f"{100 * (a / b - 1):+.1f} %"


def markdown(doc: Mapping[str, Any]) -> str:
    res = doc["policies"]
    ref = reference_row(res)
    rj = res[ref]["summary"]["cost"]["mean"]
    cols = list(_COLUMNS) + [c for c in _OPTIONAL_COLUMNS if all(c[0] in r["summary"] for r in res.values())]
    head = "| policy | " + " | ".join(c[1] for c in cols) + f" | J vs {ref} |"
    lines = [f"Scenario `{doc['scenario']}`, {len(doc['seeds'])} seeds ({doc['seeds'][0]} … {doc['seeds'][-1]}), "
             f"J = IAE + {LAMBDA_ENERGY:g}·energy + {MU_CHATTER:g}·chattering on the commanded input; "
             "mean ± 95 % t-interval" + (" (± n/a: one seed gives no interval)." if len(doc["seeds"]) < 2 else "."),
             "", head, "|---" * (len(cols) + 2) + "|"]
    for label, r in res.items():
        s = r["summary"]
        cells = [f"{fmt.format(s[k]['mean'])} ± {_ci(s[k]['ci95'], fmt, 'n/a')}" for k, _, fmt in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {_pct(s['cost']['mean'], rj)} |")
    paired = [(k, r["paired"]) for k, r in res.items() if r.get("paired")]
    if paired:
        lines += ["", "Paired per-seed differences of each checkpoint (agent − scripted; mean ± 95 % t-interval):", "",
                  "| checkpoint | against | ΔJ | ΔJ relative | ΔIAE |", "|---|---|---|---|---|"]
        for k, p in paired:
            for key in ("vs_reference", "vs_best_scripted", "vs_zero_input"):
                if key not in p:
                    continue
                d = p[key]
                if key == "vs_best_scripted" and d["against"] == p["vs_reference"]["against"]:
                    continue  # the reference is the best scripted row
                lines.append(f"| {k} | {d['against']} | {d['mean']:+.4g} ± {_ci(d['ci95'])} | {100 * d['relative']:+.1f} % | "
                             f"{d['iae']['mean']:+.4g} ± {_ci(d['iae']['ci95'])} |")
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
    one = all(c.shape[0] < 2 for c in curves.values())
    ax.set_title(f"Formation error, {scenario} " + ("(one seed: no CI)" if one else "(mean ± 95 % CI over seeds)"))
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
    hws = [results[k]["summary"]["cost"]["ci95"] for k in labels]
    defined = all(h is not None for h in hws)
    paths += plot_bars(labels, [results[k]["summary"]["cost"]["mean"] for k in labels], hws if defined else None,
                       path=out / "cost.png", ylabel="comparison cost J",
                       title=f"Comparison cost, {scenario}" + ("" if defined else " (CI n/a: 1 seed)"))
    return [os.fspath(p) for p in paths]
