#!/usr/bin/env python3
"""What each realistic effect of ``qbot_realistic`` costs the tuned scripted baselines.

The tuned fixed-time and tuned linear laws (their ``qbot_realistic`` presets, registry
names ``fixed_time:tuned:qbot_realistic`` and ``linear:tuned:qbot_realistic``) run on
the held-out seeds of ``ftform compare`` in the realistic scenario with one effect
removed at a time (sensing noise, sensing bias, link delay, link loss, graph switching,
actuator lag, acceleration saturation, wheel-speed limit, gain error, the excess
disturbance), with groups of effects removed (perfect information, perfect actuation,
everything but the disturbance, everything) and in the ideal scenario.  Effects are
removed through the env's public condition options (``links``, ``switching``,
``actuators``, ``sensing``, ``mismatch``; :mod:`ftform_env.conditions`), every other
option and every seed unchanged, so the per-seed differences against the realistic
row are paired.

Every row is one ``agents.compare.policy_row`` call (the rollout, per-episode metrics
and comparison cost J of ``ftform compare``, :mod:`agents.metrics`).

``--retune-trials K`` (K > 0) also re-tunes both laws on the variants of
``--retune-variants`` with K Optuna TPE trials each (in memory), on the selection seeds
of ``ftform tune``, with the search space and parameter classes of :mod:`agents.tune`;
the realistic and ideal presets are the first two trials (warm starts), so the re-tuned
set is never worse than them on the selection seeds.  The best set is then evaluated on
the held-out seeds.

Usage::

    python scripts/realistic_headroom.py --out docs/results/headroom --retune-trials 40

Writes ``headroom.json`` (every number, per-seed costs), ``headroom.md`` (the tables)
and, with matplotlib, ``headroom.png`` into ``--out``; an ``--out`` that holds these is
refused without ``--overwrite``.  A wrong flag value exits with status 2 and a message.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(ROOT))

from agents.common import EVAL_SEED_BASE, HELDOUT_SEED_BASE, make_env_kwargs, versions  # noqa: E402
from agents.metrics import LAMBDA_ENERGY, MU_CHATTER, t_interval  # noqa: E402
from baselines.cliargs import HelpFormatter, bounded_int, out_dir, seed_int  # noqa: E402
from baselines.io import RunDir, UsageError, require, write_json, write_text  # noqa: E402

__all__ = ["SCENARIO", "LAWS", "VARIANTS", "RETUNABLE", "RESULTS", "TARGET", "variant_kwargs", "evaluate_row",
           "DEFAULT_RETUNE", "retune", "headroom", "markdown", "main"]

SCENARIO = "qbot_realistic"
#: (label, registry name of the tuned realistic preset, law name of agents.tune)
LAWS = (("fixed-time (tuned)", "fixed_time:tuned:qbot_realistic", "fixed-time"),
        ("linear (tuned)", "linear:tuned:qbot_realistic", "linear"))
#: The relative J change of the learned-agent target (agents.compare.TARGETS["qbot_realistic"]).
TARGET = -0.20
RESULTS = ("headroom.json", "headroom.md", "headroom.png")

# Overrides that switch one effect off (merged field by field into the scenario's conditions).
_NO_NOISE = {"sensing": {"noise_std": 0.0}}
_NO_BIAS = {"sensing": {"bias_std": 0.0}}
_NO_DELAY = {"links": {"delay": 0, "max_delay": None}}
_NO_LOSS = {"links": {"loss": 0.0, "burst_enter": 0.0}}
_NO_SWITCHING = {"switching": {"topologies": ["paper"], "dwell": 1e9, "dwell_range": None}}
_NO_LAG = {"actuators": {"lag": 0.0}}
_NO_SATURATION = {"actuators": {"saturation": None}}
_NO_WHEEL_LIMIT = {"actuators": {"max_wheel_speed": None}}
_NO_GAIN_ERROR = {"mismatch": {"gain_error": 0.0}}
_NOMINAL_DISTURBANCE = {"mismatch": {"disturbance_scale": 1.0}}


def _merge(*parts: Mapping[str, Mapping[str, Any]]) -> Dict[str, Dict[str, Any]]:
    out: Dict[str, Dict[str, Any]] = {}
    for p in parts:
        for k, v in p.items():
            out.setdefault(k, {}).update(v)
    return out


_INFO = (_NO_NOISE, _NO_BIAS, _NO_DELAY, _NO_LOSS)
_ACTUATION = (_NO_LAG, _NO_SATURATION, _NO_WHEEL_LIMIT, _NO_GAIN_ERROR)

#: name -> (what is removed, group, env overrides); ``None`` overrides: the ideal scenario itself.
VARIANTS: Dict[str, tuple] = {
    "realistic": ("nothing (qbot_realistic as it is)", "reference", {}),
    "no_noise": ("sensing noise", "single", _NO_NOISE),
    "no_bias": ("sensing bias", "single", _NO_BIAS),
    "no_delay": ("link delay (1–3 steps)", "single", _NO_DELAY),
    "no_loss": ("link loss (2 % and bursts)", "single", _NO_LOSS),
    "no_switching": ("graph switching", "single", _NO_SWITCHING),
    "no_lag": ("actuator lag (50 ms)", "single", _NO_LAG),
    "no_saturation": ("acceleration saturation (4 rad/s², 2 m/s²)", "single", _NO_SATURATION),
    "no_wheel_limit": ("wheel-speed limit (0.7 m/s)", "single", _NO_WHEEL_LIMIT),
    "no_gain_error": ("actuator gain error (±10 %)", "single", _NO_GAIN_ERROR),
    "nominal_disturbance": ("excess disturbance (1.5× → 1×)", "single", _NOMINAL_DISTURBANCE),
    "perfect_information": ("noise, bias, delay, loss", "group", _merge(*_INFO)),
    "perfect_sensing": ("noise, bias", "group", _merge(_NO_NOISE, _NO_BIAS)),
    "perfect_links": ("delay, loss", "group", _merge(_NO_DELAY, _NO_LOSS)),
    "perfect_actuation": ("lag, saturation, wheel limit, gain error", "group", _merge(*_ACTUATION)),
    "disturbance_only": ("everything but the 1.5× disturbance", "group",
                         _merge(*_INFO, _NO_SWITCHING, *_ACTUATION)),
    "all_removed": ("everything (through the options)", "group",
                    _merge(*_INFO, _NO_SWITCHING, *_ACTUATION, _NOMINAL_DISTURBANCE)),
    "ideal": ("the ideal scenario", "ideal", None),
}
#: The variants re-tuned by default: the realistic scenario itself (the same search budget as on the
#: others, so a variant's gain is not a gain of more tuning), the information side, the
#: actuation side, and both.
DEFAULT_RETUNE = ("realistic", "perfect_information", "perfect_actuation", "disturbance_only")
#: Variants ``--retune-variants`` accepts (the realistic one: the committed presets' own scenario).
RETUNABLE = tuple(k for k in VARIANTS if k != "ideal")


def variant_kwargs(name: str, steps: Optional[int] = None) -> Dict[str, Any]:
    """The env options of a variant.

    Parameters
    ----------
    name : str
        A key of :data:`VARIANTS`.
    steps : int, optional
        Episode length in control steps (``max_cycles``); None keeps the env's.

    Returns
    -------
    dict
        ``make_env_kwargs`` of ``qbot_realistic`` with the variant's overrides (of the
        ideal scenario for ``"ideal"``).
    """
    what, group, over = VARIANTS[name]
    kw = make_env_kwargs("ideal") if over is None else make_env_kwargs(SCENARIO, overrides=over)
    if steps is not None:
        kw["max_cycles"] = int(steps)
    return kw


def _brief(summary: Mapping[str, Mapping[str, float]]) -> Dict[str, Dict[str, float]]:
    keys = ("cost", "iae", "energy", "chattering", "residual_error_m", "diverged", "cost_applied")
    return {k: {"mean": summary[k]["mean"], "ci95": summary[k]["ci95"]} for k in keys if k in summary}


def _terms(summary: Mapping[str, Mapping[str, float]]) -> Dict[str, float]:
    """J's three terms (IAE, λ·E, μ·C) of a row's means."""
    return {"iae": summary["iae"]["mean"], "energy_term": LAMBDA_ENERGY * summary["energy"]["mean"],
            "chattering_term": MU_CHATTER * summary["chattering"]["mean"]}


def evaluate_row(kind: str, env_kwargs: Mapping[str, Any], seeds: Sequence[int]) -> Dict[str, Any]:
    """One scripted row, through ``agents.compare.policy_row`` (the path of ``ftform compare``).

    Parameters
    ----------
    kind : str
        A name of :data:`baselines.registry.BASELINES`.
    env_kwargs : mapping
        The env options (:func:`variant_kwargs`).
    seeds : sequence of int
        The evaluation seeds (one episode each, one batch).

    Returns
    -------
    dict
        ``summary`` (mean ± 95 % t-half-width of J and its terms), ``terms`` (IAE, λ·E,
        μ·C of the means), the per-seed ``costs`` and ``iaes``, and ``wall_s``.
    """
    from agents.compare import policy_row

    o = policy_row(kind, "wmr", None, True, False, dict(env_kwargs), list(seeds))
    return {"summary": _brief(o["summary"]), "terms": _terms(o["summary"]),
            "costs": [float(e["cost"]) for e in o["episodes"]], "iaes": [float(e["iae"]) for e in o["episodes"]],
            "wall_s": o["wall_s"]}


def _paired(a: Sequence[float], b: Sequence[float]) -> Dict[str, float]:
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    mean, hw = t_interval(d)
    ref = float(np.mean(b))
    return {"mean": mean, "ci95": hw, "relative": mean / ref if ref else float("nan")}


# --------------------------------------------------------------------------- re-tuning
def _preset_sample(scenario: str, law: str) -> Dict[str, Any]:
    from baselines.presets import load_preset

    return dict(load_preset(scenario, law)["best"]["sample"])


def retune(law: str, env_kwargs: Mapping[str, Any], selection: Sequence[int], trials: int, sampler_seed: int = 0,
           log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Re-tune one law on a variant with an in-memory Optuna TPE study.

    The objective is the mean J over the ``selection`` seeds (:func:`agents.tune.evaluate`)
    in the search space :func:`agents.tune.search_space`; trials 0 and 1 are the realistic
    and the ideal preset.  A sample the parameter classes or the policy refuse is pruned
    as infeasible, one whose rollout is refused (the observer's rate check) as failed.

    Parameters
    ----------
    law : {"fixed-time", "linear"}
        The scripted law.
    env_kwargs : mapping
        The env options of the variant.
    selection : sequence of int
        The selection seeds (disjoint from the evaluation seeds).
    trials : int
        Number of trials, the two warm starts included.
    sampler_seed : int
        Seed of the TPE sampler.
    log : callable, optional
        Receives a progress line every 10 trials.

    Returns
    -------
    dict
        ``sample`` (the best), ``params`` / ``input_filter_tau`` (its set), ``value`` (its
        selection J), ``warm_start_values`` (the two presets' selection J), the trial
        counts and ``wall_s``.
    """
    import optuna

    from agents.common import core_env, make_core
    from agents.tune import evaluate, params_from_sample, search_space, suggest_sample
    from baselines.policies import FixedTimeWMRPolicy, LinearConsensusWMRPolicy

    cls = FixedTimeWMRPolicy if law == "fixed-time" else LinearConsensusWMRPolicy
    space = search_space(law)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=int(sampler_seed)))
    warm = [("realistic preset", _preset_sample(SCENARIO, law)), ("ideal preset", _preset_sample("ideal", law))]
    for tag, s in warm[:trials]:
        study.enqueue_trial({k: v for k, v in s.items() if k in space}, user_attrs={"warm_start": tag})
    pruned = {"infeasible": 0, "failed": 0}
    t0 = time.perf_counter()

    def objective(trial):
        sample = suggest_sample(trial, space)
        try:
            params, tau = params_from_sample(sample, law)
            cls(core_env(make_core(env_kwargs, 1)), params=params, input_filter_tau=tau)  # constructor checks
        except (ValueError, TypeError) as e:
            pruned["infeasible"] += 1
            raise optuna.TrialPruned(str(e)) from None
        try:  # the observer's rate check runs at the first step (as ftform tune, a refused rollout is pruned)
            J = evaluate(law, params, tau, env_kwargs, selection)["summary"]["cost"]["mean"]
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as e:
            pruned["failed"] += 1
            raise optuna.TrialPruned(str(e)) from None
        if not math.isfinite(J):
            pruned["failed"] += 1
            raise optuna.TrialPruned("non-finite cost")
        return J

    def report(study, trial):
        if log is not None and (trial.number + 1) % 10 == 0:
            log(f"    trial {trial.number + 1}/{trials}, best selection J {study.best_value:.4f} "
                f"({time.perf_counter() - t0:.0f} s)")

    study.optimize(objective, n_trials=int(trials), callbacks=[report], catch=())
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        raise RuntimeError(f"no re-tuning trial of the {law} law completed")
    best = study.best_trial
    sample = dict(best.params)
    params, tau = params_from_sample(sample, law)
    from baselines.presets import wmr_params_to_dict

    return {"trials": int(trials), "complete": len(done), "pruned_infeasible": pruned["infeasible"],
            "pruned_failed": pruned["failed"],
            "best_trial": best.number, "value": float(best.value), "sample": sample,
            "warm_start_values": {t.user_attrs["warm_start"]: float(t.value) for t in done
                                  if "warm_start" in t.user_attrs},
            "params": wmr_params_to_dict(params), "input_filter_tau": tau, "wall_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------- the study
def headroom(seeds: int = 20, seed_base: int = HELDOUT_SEED_BASE, steps: Optional[int] = None,
             variants: Optional[Sequence[str]] = None, retune_trials: int = 0,
             retune_variants: Sequence[str] = DEFAULT_RETUNE,
             selection_seeds: int = 8, selection_seed_base: int = EVAL_SEED_BASE, sampler_seed: int = 0,
             log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Evaluate both tuned laws on the variants, and re-tune on ``retune_variants``.

    Parameters
    ----------
    seeds, seed_base : int
        The evaluation seeds ``seed_base + i`` (default: ``ftform compare``'s held-out seeds).
    steps : int, optional
        Episode length (shorter for smoke tests); None: the env's 2000 steps.
    variants : sequence of str, optional
        Keys of :data:`VARIANTS` (default all; ``"realistic"`` is always added).
    retune_trials : int
        Trials per law and re-tuned variant; 0: no re-tuning.
    retune_variants : sequence of str
        The variants to re-tune on (keys of :data:`RETUNABLE`).
    selection_seeds, selection_seed_base : int
        The re-tuning's selection seeds; an overlap with the evaluation seeds is refused.
    sampler_seed : int
        Seed of the TPE sampler.
    log : callable, optional
        Receives the progress lines.

    Returns
    -------
    dict
        The document of ``headroom.json``.

    Raises
    ------
    UsageError
        Selection seeds that overlap the evaluation seeds.
    """
    say = log or (lambda s: None)
    t_start = time.perf_counter()
    names = list(VARIANTS) if variants is None else list(variants)
    if "realistic" not in names:
        names.insert(0, "realistic")
    ev = [int(seed_base) + i for i in range(int(seeds))]
    sel = [int(selection_seed_base) + i for i in range(int(selection_seeds))]
    if retune_trials and set(ev) & set(sel):
        raise UsageError("--selection-seed-base/--selection-seeds overlap the evaluation seeds "
                         "(--seed-base/--seeds): re-tuning must select on other seeds than it is evaluated on")
    rows: Dict[str, Dict[str, Any]] = {}
    jobs = [(v, lab, kind) for v in names for lab, kind, _ in LAWS]
    if "ideal" in names:
        jobs += [("ideal", f"{lab.split(' (')[0]} (tuned for ideal)", kind.replace(SCENARIO, "ideal"))
                 for lab, kind, _ in LAWS]
    for k, (v, lab, kind) in enumerate(jobs):
        r = evaluate_row(kind, variant_kwargs(v, steps), ev)
        rows.setdefault(v, {})[lab] = r
        say(f"[{k + 1}/{len(jobs)}] {v:<20} {lab:<28} J {r['summary']['cost']['mean']:.4f} ({r['wall_s']:.1f} s)")
    real = rows["realistic"]
    for v, by_law in rows.items():
        for lab, r in by_law.items():
            ref_lab = lab if lab in real else next(lb for lb, _, _ in LAWS if lb.split(" (")[0] == lab.split(" (")[0])
            r["vs_realistic"] = _paired(r["costs"], real[ref_lab]["costs"])
            r["iae_vs_realistic"] = _paired(r["iaes"], real[ref_lab]["iaes"])
    ft = LAWS[0][0]
    ref_J = real[ft]["summary"]["cost"]["mean"]
    doc: Dict[str, Any] = {
        "scenario": SCENARIO,
        "seeds": ev,
        "steps": steps,
        "cost": {"definition": "J = IAE + lambda*energy + mu*chattering (agents.metrics.comparison_cost)",
                 "lambda": LAMBDA_ENERGY, "mu": MU_CHATTER},
        "laws": {lab: kind for lab, kind, _ in LAWS},
        "variants": {v: {"removed": VARIANTS[v][0], "group": VARIANTS[v][1], "overrides": VARIANTS[v][2],
                         "env_kwargs": variant_kwargs(v, steps)} for v in names},
        "rows": rows,
        "target": {"relative": TARGET, "reference": ft, "reference_J": ref_J, "J_max": (1 + TARGET) * ref_J},
    }
    if "all_removed" in rows and "ideal" in rows:
        doc["all_removed_equals_ideal"] = all(rows["all_removed"][lab]["costs"] == rows["ideal"][lab]["costs"]
                                              for lab, _, _ in LAWS)
    if retune_trials:
        doc["retune"] = {"trials": int(retune_trials), "selection_seeds": [sel[0], sel[-1]],
                         "n_selection_seeds": len(sel), "sampler_seed": int(sampler_seed), "variants": {}}
        from agents.tune import evaluate

        for v in retune_variants:
            kw = variant_kwargs(v, steps)
            for lab, kind, law in LAWS:
                say(f"re-tune {law} on {v}: {retune_trials} trials on {len(sel)} selection seeds")
                res = retune(law, kw, sel, retune_trials, sampler_seed, log=say)
                from baselines.presets import wmr_params_from_dict

                e = evaluate(law, wmr_params_from_dict(res["params"]), res["input_filter_tau"], kw, ev)
                res["heldout"] = {"summary": _brief(e["summary"]), "terms": _terms(e["summary"]), "costs": e["costs"],
                                  "vs_realistic": _paired(e["costs"], real[lab]["costs"])}
                if v in rows:
                    res["heldout"]["vs_preset_here"] = _paired(e["costs"], rows[v][lab]["costs"])
                doc["retune"]["variants"].setdefault(v, {})[lab] = res
                say(f"  → held-out J {e['summary']['cost']['mean']:.4f} (preset "
                    f"{rows[v][lab]['summary']['cost']['mean'] if v in rows else float('nan'):.4f})")
        rtv = doc["retune"]["variants"]
        if "realistic" in rtv:  # the same search budget on the realistic scenario itself: the fair reference
            for v, by_law in rtv.items():
                for lab, res in by_law.items():
                    res["heldout"]["vs_realistic_retuned"] = _paired(res["heldout"]["costs"],
                                                                     rtv["realistic"][lab]["heldout"]["costs"])
    doc["versions"] = versions()
    doc["wall_time_s"] = time.perf_counter() - t_start
    return doc


# --------------------------------------------------------------------------- output
def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %"


def markdown(doc: Mapping[str, Any]) -> str:
    """The tables of ``headroom.md`` from the document :func:`headroom` returns."""
    rows, var = doc["rows"], doc["variants"]
    labs = list(doc["laws"])
    s0, s1 = doc["seeds"][0], doc["seeds"][-1]
    tgt = doc["target"]
    span = "" if doc["steps"] is None else f", episodes of {doc['steps']} steps"
    out = [f"Scenario `{doc['scenario']}` with realistic effects removed; {len(doc['seeds'])} held-out seeds "
           f"({s0} … {s1}){span}; "
           f"J = IAE + {doc['cost']['lambda']:g}·energy + {doc['cost']['mu']:g}·chattering (commanded input); "
           "mean ± 95 % t-interval over the seeds; ΔJ: paired per-seed difference to the realistic row of the same "
           "preset (mean ± 95 % t-interval, relative to the realistic mean).", "",
           f"Target of the learned agents: J ≤ {tgt['J_max']:.4g} ({_pct(tgt['relative'])} of '{tgt['reference']}' "
           f"{tgt['reference_J']:.4g}).", ""]
    head = "| removed | " + " | ".join(f"{lab} J | ΔJ" for lab in labs) + f" | {labs[0]}: IAE, λ·E, μ·C |"
    out += [head, "|---" * (2 * len(labs) + 2) + "|"]
    for v, by_law in rows.items():
        cells = []
        for lab in labs:
            r = by_law.get(lab)
            if r is None:
                cells += ["–", "–"]
                continue
            c, d = r["summary"]["cost"], r["vs_realistic"]
            cells += [f"{c['mean']:.4f} ± {c['ci95']:.3f}",
                      "0" if v == "realistic" else f"{d['mean']:+.4f} ± {d['ci95']:.3f} ({_pct(d['relative'])})"]
        tm = by_law[labs[0]]["terms"]
        name = f"**{var[v]['removed']}**" if var[v]["group"] != "single" else var[v]["removed"]
        out.append(f"| {name} (`{v}`) | " + " | ".join(cells)
                   + f" | {tm['iae']:.3f}, {tm['energy_term']:.3f}, {tm['chattering_term']:.3f} |")
    extra = [lab for lab in rows.get("ideal", {}) if lab not in labs]
    if extra:
        out += ["", "The ideal scenario with the presets tuned for it:", "", "| preset | J | IAE |", "|---|---|---|"]
        for lab in extra:
            s = rows["ideal"][lab]["summary"]
            out.append(f"| {lab} | {s['cost']['mean']:.4f} ± {s['cost']['ci95']:.3f} | {s['iae']['mean']:.4f} |")
    if "all_removed_equals_ideal" in doc:
        out += ["", f"Every effect removed through the options gives the ideal scenario's per-seed J exactly: "
                    f"**{'yes' if doc['all_removed_equals_ideal'] else 'NO'}**."]
    rt = doc.get("retune")
    if rt:
        out += ["", f"Re-tuned on the variant ({rt['trials']} Optuna TPE trials per law and variant, selection seeds "
                    f"{rt['selection_seeds'][0]} … {rt['selection_seeds'][1]}, the realistic and ideal presets as "
                    "the "
                    "first two trials); J on the held-out seeds:", "",
                "| variant | law | selection J: realistic preset / ideal preset / best | held-out J (re-tuned) | "
                "ΔJ vs the preset on the variant | ΔJ vs the realistic row | ΔJ vs realistic re-tuned | "
                "IAE | λ·E | μ·C |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for v, by_law in rt["variants"].items():
            for lab, res in by_law.items():
                ws, h = res["warm_start_values"], res["heldout"]
                here = h.get("vs_preset_here")
                d, rr = h["vs_realistic"], h.get("vs_realistic_retuned")
                c = h["summary"]["cost"]
                out.append(
                    f"| `{v}` | {lab.split(' (')[0]} | {ws.get('realistic preset', float('nan')):.4f} / "
                    f"{ws.get('ideal preset', float('nan')):.4f} / {res['value']:.4f} (trial {res['best_trial']}) | "
                    f"{c['mean']:.4f} ± {c['ci95']:.3f} | "
                    + ("–" if here is None
                       else f"{here['mean']:+.4f} ± {here['ci95']:.3f} ({_pct(here['relative'])})")
                    + f" | {d['mean']:+.4f} ± {d['ci95']:.3f} ({_pct(d['relative'])}) | "
                    + ("–" if rr is None else f"{rr['mean']:+.4f} ± {rr['ci95']:.3f} ({_pct(rr['relative'])})")
                    + f" | {h['terms']['iae']:.3f} | "
                    f"{h['terms']['energy_term']:.3f} | {h['terms']['chattering_term']:.3f} |")
    out += ["", f"Wall time {doc['wall_time_s']:.0f} s."]
    return "\n".join(out)


def figure(doc: Mapping[str, Any], path: Path) -> Optional[Path]:
    """Bars of every variant's relative ΔJ per preset, the re-tuned values as stars.

    Returns
    -------
    Path or None
        ``path``, or None when matplotlib is not installed (no figure).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    rows = doc["rows"]
    labs = list(doc["laws"])
    names = [v for v in rows if v != "realistic"]
    y = np.arange(len(names))
    h = 0.8 / len(labs)
    fig, ax = plt.subplots(figsize=(7.5, 0.38 * len(names) + 2.2))
    for k, lab in enumerate(labs):
        vals = [100 * rows[v][lab]["vs_realistic"]["relative"] for v in names]
        errs = [100 * rows[v][lab]["vs_realistic"]["ci95"] / doc["rows"]["realistic"][lab]["summary"]["cost"]["mean"]
                for v in names]
        ax.barh(y + (k - (len(labs) - 1) / 2) * h, vals, h, xerr=errs, label=lab, color=f"C{k}", capsize=2)
    rtv = (doc.get("retune") or {}).get("variants", {})
    labelled = False
    for rt_v, by_law in rtv.items():
        if rt_v not in names:
            continue
        for k, lab in enumerate(labs):
            if lab in by_law:
                ax.plot(100 * by_law[lab]["heldout"]["vs_realistic"]["relative"],
                        names.index(rt_v) + (k - (len(labs) - 1) / 2) * h, "k*", ms=7,
                        label=None if labelled else "re-tuned on the variant")
                labelled = True
    if "realistic" in rtv and labs[0] in rtv["realistic"]:
        ax.axvline(100 * rtv["realistic"][labs[0]]["heldout"]["vs_realistic"]["relative"], color="k", ls=":", lw=1,
                   label=f"{labs[0].split(' (')[0]} re-tuned on qbot_realistic")
    ax.axvline(100 * doc["target"]["relative"], color="C3", ls="--", lw=1, label="learned-agent target (−20 %)")
    ax.axvline(0, color="k", lw=0.6)
    ax.set_yticks(y)
    ax.set_yticklabels([f"{doc['variants'][v]['removed']}" for v in names], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("ΔJ vs qbot_realistic, same preset [%] (paired, 95 % CI)")
    ax.set_title("qbot_realistic: J saved by removing each effect (tuned presets)", fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.09), ncol=2, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- command line
def _names(allowed: Sequence[str]):
    def conv(text: str) -> List[str]:
        names = [t.strip() for t in text.split(",") if t.strip()]
        bad = [n for n in names if n not in allowed]
        if not names or bad:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(allowed)}; got {text!r}")
        return list(dict.fromkeys(names))

    return conv


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="realistic_headroom.py", formatter_class=HelpFormatter,
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=out_dir, default=Path("docs/results/headroom"), help="output directory")
    p.add_argument("--seeds", type=bounded_int(1, 1000), default=20, help="number of held-out evaluation seeds")
    p.add_argument("--seed-base", type=seed_int, default=HELDOUT_SEED_BASE, help="first evaluation seed")
    p.add_argument("--steps", type=bounded_int(50, 2000), default=None,
                   help="control steps per episode, 50 … 2000 (default: the env's 2000, 20 s; the chattering "
                        "index needs more than its 0.2 s window); shorter runs are smoke tests")
    p.add_argument("--retune-trials", type=bounded_int(0, 2000), default=0,
                   help="Optuna trials per law and re-tuned variant (0: no re-tuning)")
    p.add_argument("--variants", type=_names(tuple(VARIANTS)), default=None,
                   help="comma-separated variants to evaluate (the realistic one is always added); all when omitted")
    p.add_argument("--retune-variants", type=_names(RETUNABLE), default=",".join(DEFAULT_RETUNE),
                   help="comma-separated variants to re-tune on")
    p.add_argument("--selection-seeds", type=bounded_int(1, 1000), default=8, help="selection seeds of the re-tuning")
    p.add_argument("--selection-seed-base", type=seed_int, default=EVAL_SEED_BASE, help="first selection seed")
    p.add_argument("--sampler-seed", type=seed_int, default=0, help="seed of the TPE sampler")
    p.add_argument("--overwrite", action="store_true", help="replace the results in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.add_argument("--no-plots", action="store_true", help="no figure")
    p.add_argument("--render-only", action="store_true",
                   help="evaluate nothing: rewrite headroom.md and headroom.png from the headroom.json in --out "
                        "(needs --overwrite)")
    return p


def _read_doc(path: Path) -> Dict[str, Any]:
    import json

    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"--render-only: {path} does not exist (run the study first)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise UsageError(f"--render-only: {path} cannot be read ({e})") from None
    if not isinstance(doc, dict) or not {"rows", "variants", "laws", "target", "seeds"} <= set(doc):
        raise UsageError(f"--render-only: {path} is not a headroom.json of this script")
    return doc


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parser().parse_args(argv)
    log = None if args.no_progress else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        run = RunDir(args.out, RESULTS, "realistic_headroom.py", overwrite=args.overwrite)
        run.check()  # before any work
        if args.retune_trials and not args.render_only:
            require("optuna", "tune", "--retune-trials")
        if args.render_only:
            doc = _read_doc(Path(args.out) / "headroom.json")
            with run as stage:
                write_json(stage / "headroom.json", doc)
                write_text(stage / "headroom.md", markdown(doc) + "\n")
                if not args.no_plots:
                    figure(doc, stage / "headroom.png")
            print(markdown(doc))
            return 0
        doc = headroom(seeds=args.seeds, seed_base=args.seed_base, steps=args.steps, variants=args.variants,
                       retune_trials=args.retune_trials, retune_variants=args.retune_variants,
                       selection_seeds=args.selection_seeds, selection_seed_base=args.selection_seed_base,
                       sampler_seed=args.sampler_seed, log=log)
        doc["command"] = "python scripts/realistic_headroom.py " + " ".join(sys.argv[1:] if argv is None else argv)
        with run as stage:
            write_json(stage / "headroom.json", doc)
            write_text(stage / "headroom.md", markdown(doc) + "\n")
            if not args.no_plots and figure(doc, stage / "headroom.png") is None and log is not None:
                log("matplotlib is not installed (pip install 'ftform[plots]'): no headroom.png")
    except UsageError as e:
        print(f"realistic_headroom.py: error: {e}", file=sys.stderr)
        return 2
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
