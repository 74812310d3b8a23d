"""``ftform benchmark POLICY --out DIR``: score a policy on a task suite of
:mod:`ftform_env.benchmarks`.

Per task, every evaluation seed runs as one batch core (compiled kernels where numba is
installed) through :func:`agents.metrics.rollout`, the rollout of ``ftform compare``, and
:func:`agents.metrics.episode_metrics` gives the per-episode metrics and the comparison
cost J.  The normalised score of an episode is ``100 · (J_zero − J) / (J_zero − J_ref)``
with the task's anchors; the task score is the mean over its episodes.

The aggregate over tasks follows rliable (its definitions on NumPy and SciPy, so the base
install runs it): the per-episode scores form a (episodes × tasks) matrix, the IQM (the
25 % trimmed mean) and the mean of all its entries are reported with a percentile CI
from the stratified bootstrap (episodes resampled within each task),
:func:`agents.aggregate.stratified_bootstrap_ci` and :func:`agents.aggregate.iqm`.  A
task the policy does not apply to (``NotApplicable``) is recorded with its reason and left
out; the aggregate then says over which tasks it runs and is marked partial.

Output in ``--out``: ``benchmark.json`` (strict JSON: the suite, every task's options,
anchors, per-episode metrics and scores, the aggregate, versions, wall times),
``benchmark.md`` (the table) and ``scores.png`` (scores with their CIs).  An ``--out``
that holds them is refused unless ``--overwrite``.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from baselines.io import RunDir, UsageError, require, write_json, write_text
from ftform_env.benchmarks import ANCHOR_RTOL, NotApplicable, Suite, Task, suite as get_suite

from .benchmark_policy import CheckedPolicy, PolicySpec, resolve_policy
from .common import versions
from .metrics import LAMBDA_ENERGY, MU_CHATTER, episode_metrics, rollout, summarize

__all__ = ["BENCHMARK_RESULTS", "evaluate_task", "measure_anchors", "check_anchors", "aggregate_scores", "benchmark",
           "markdown", "reference_tables", "add_commands"]

BENCHMARK_RESULTS = ("benchmark.json", "benchmark.md", "scores.png")
SCORE_DEFINITION = "score = 100 * (J_zero - J) / (J_zero - J_reference), per episode; task score = mean over episodes"
SCORE_DEFINITIONS = {
    "linear": SCORE_DEFINITION,
    "log-ratio": "score = 100 * ln(J_zero / J) / ln(J_zero / J_reference); task score = the score of the task's mean J; "
                 "aggregate = mean over tasks of the task scores",
}


def _log(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)


def evaluate_task(spec: PolicySpec, task: Task) -> Dict[str, Any]:
    """Run ``spec`` on ``task``: ``{"status": "scored", "episodes": [...], "summary": …,
    "score": …}`` or ``{"status": "not_applicable", "reason": …}``."""
    t0 = time.perf_counter()

    def factory(env):
        return CheckedPolicy(spec.build(task, env), task.id, env.core, task.seeds)

    try:
        r = rollout(factory, task.env_options(), task.seeds, env=task.family, steps=task.horizon, trajectory_team=None)
    except NotApplicable as e:
        return {"status": "not_applicable", "reason": str(e)}
    rows = episode_metrics(r)
    return {"status": "scored", **_scored(rows, task), "summary": summarize(rows, keys=None),
            "wall_s": time.perf_counter() - t0}


def _scored(rows: List[Dict[str, Any]], task: Task) -> Dict[str, Any]:
    """``{"episodes": rows with their "score", "score": the score of the mean J}`` on ``task``'s anchors."""
    scores = np.atleast_1d(task.score([row["cost"] for row in rows]))
    for row, s in zip(rows, scores):
        row["score"] = float(s)
    return {"episodes": rows, "score": float(task.score(float(np.mean([row["cost"] for row in rows]))))}


def measure_anchors(suite_version: str = "v0", tasks: Optional[Sequence[str]] = None,
                    progress: bool = False) -> Dict[str, Dict[str, float]]:
    """Run each task's zero and reference policies and return ``{task: {"cost_zero": …,
    "cost_reference": …}}``, the mean J over its seeds (what the suite's anchors must equal)."""
    out: Dict[str, Dict[str, float]] = {}
    for task in get_suite(suite_version).select(tasks):
        out[task.id] = {k: c for k, (c, _) in _anchor_runs(task).items()}
        _log(progress, f"{task.id}: {out[task.id]}")
    return out


def _anchor_runs(task: Task) -> Dict[str, Any]:
    """``{"cost_zero": (mean J, result), "cost_reference": (mean J, result)}`` of the task's
    two anchor policies on its seeds."""
    out = {}
    for key, name in (("cost_zero", task.zero_policy), ("cost_reference", task.reference_policy)):
        res = evaluate_task(resolve_policy(name), task)
        if res["status"] != "scored":
            raise RuntimeError(f"task {task.id}: its anchor policy {name!r} does not apply: {res['reason']}")
        out[key] = (float(np.mean([e["cost"] for e in res["episodes"]])), res)
    return out


def reseed(task: Task, seed_base: int, n_seeds: Optional[int] = None):
    """``(task on seeds seed_base … seed_base + n − 1 with its anchors measured there,
    {"cost_zero": result, "cost_reference": result})``; ``n`` defaults to the task's own
    number of seeds.  The anchors are the zero and reference policies' mean J on the new
    seeds, so the anchor policies score exactly 0 and 100 there too."""
    from ftform_env.benchmarks import Anchors

    n = len(task.seeds) if n_seeds is None else int(n_seeds)
    seeds = tuple(range(int(seed_base), int(seed_base) + n))
    probe = task.with_seeds(seeds, task.anchors)
    runs = _anchor_runs(probe)
    try:
        anchors = Anchors(runs["cost_zero"][0], runs["cost_reference"][0])
    except ValueError as e:
        raise UsageError(f"task {task.id} on seeds {seeds[0]} … {seeds[-1]}: {e}") from None
    new = task.with_seeds(seeds, anchors)
    return new, {k: {**r, **_scored(r["episodes"], new)} for k, (_, r) in runs.items()}


def check_anchors(suite_version: str = "v0", tasks: Optional[Sequence[str]] = None, progress: bool = True,
                  rtol: float = ANCHOR_RTOL) -> None:
    """Raise ``AssertionError`` naming every task whose measured anchors differ from the
    suite's by more than ``rtol`` relative: the suite version's numbers have moved.  The
    default :data:`ftform_env.benchmarks.ANCHOR_RTOL` is the measured spread across CPU
    models with a wide margin; ``rtol=0`` checks bit for bit (meaningful on the machine
    that recorded the suite)."""
    suite = get_suite(suite_version)
    bad = []
    for tid, got in measure_anchors(suite_version, tasks, progress=progress).items():
        want = suite.task(tid).anchors
        if not all(g == w or math.isclose(g, w, rel_tol=rtol, abs_tol=0.0)
                   for g, w in ((got["cost_zero"], want.cost_zero), (got["cost_reference"], want.cost_reference))):
            bad.append(f"{tid}: measured ({got['cost_zero']!r}, {got['cost_reference']!r}), suite "
                       f"({want.cost_zero!r}, {want.cost_reference!r}), relative tolerance {rtol:g}")
    if bad:
        raise AssertionError(f"the anchors of suite {suite_version} moved; a change that moves them needs a new suite "
                             "version:\n  " + "\n  ".join(bad))


def aggregate_scores(per_task: Mapping[str, Sequence[float]], reps: int = 2000, seed: int = 0,
                     level: float = 0.95) -> Dict[str, Any]:
    """IQM and mean of the (episodes × tasks) score matrix with stratified-bootstrap CIs,
    and each task's mean score with its bootstrap CI.

    Parameters
    ----------
    per_task : mapping of str to sequence of float
        Per-episode scores of each task (the same number of episodes for every task).
    reps, seed, level
        Bootstrap resamples, seed and confidence level.

    Returns
    -------
    dict
        ``iqm``, ``mean`` and ``tasks[<id>]`` as ``{"point", "low", "high"}``, and the settings.
    """
    from .aggregate import iqm, stratified_bootstrap_ci

    if not per_task:
        raise ValueError("no scored task to aggregate")
    lengths = {len(v) for v in per_task.values()}
    if len(lengths) != 1:
        raise ValueError(f"every task needs the same number of episodes, got {sorted(lengths)}")
    M = np.column_stack([np.asarray(v, dtype=np.float64) for v in per_task.values()])

    def mean(m):
        return float(np.mean(m))

    def ci(func, m):
        p, lo, hi = stratified_bootstrap_ci(func, m, reps=reps, seed=seed, level=level)
        return {"point": p, "low": lo, "high": hi}

    return {"iqm": ci(iqm, M), "mean": ci(mean, M),
            "tasks": {k: ci(mean, M[:, j]) for j, k in enumerate(per_task)},
            "episodes_per_task": int(M.shape[0]), "reps": int(reps), "bootstrap_seed": int(seed), "level": level,
            "method": "rliable: IQM / mean over the (episodes x tasks) score matrix, stratified-bootstrap percentile CI "
                      "(episodes resampled within each task)"}


def aggregate_task_scores(selected: Sequence[Task], per_task: Mapping[str, Sequence[float]], reps: int = 2000,
                          seed: int = 0, level: float = 0.95) -> Dict[str, Any]:
    """The aggregate of a ``"tasks"`` suite (v1): the mean and the IQM over tasks of the
    task scores, each the score of the task's mean J, with percentile CIs of the
    stratified bootstrap (episodes resampled within each task, the task scores recomputed
    from the resampled mean J).

    The point values are exact at the anchors: a task whose mean J equals its anchor
    scores exactly 0 or 100 (:func:`ftform_env.benchmarks.log_ratio_score`), and the mean
    or IQM of equal values is that value.

    Parameters
    ----------
    selected : sequence of Task
        The scored tasks (their anchors and scale).
    per_task : mapping of str to sequence of float
        Per-episode J of each task (any number of episodes per task).
    """
    from .aggregate import iqm

    if not per_task:
        raise ValueError("no scored task to aggregate")
    tasks = {t.id: t for t in selected}
    ids = list(per_task)
    costs = {k: np.asarray(per_task[k], dtype=np.float64) for k in ids}
    point = {k: float(tasks[k].score(float(np.mean(costs[k])))) for k in ids}
    rng = np.random.default_rng(int(seed))
    boots = np.empty((int(reps), len(ids)))
    for j, k in enumerate(ids):
        c = costs[k]
        means = c[rng.integers(0, c.size, size=(int(reps), c.size))].mean(axis=1)
        boots[:, j] = tasks[k].score(means)
    q = [100 * (1 - level) / 2, 100 * (1 + level) / 2]

    def ci(p, samples):
        lo, hi = np.percentile(samples, q)
        return {"point": p, "low": float(lo), "high": float(hi)}

    vals = np.array([point[k] for k in ids])
    mean_point, iqm_point = float(np.mean(vals)), float(iqm(vals[None, :]))  # exact on equal values
    return {"mean": ci(mean_point, boots.mean(axis=1)),
            "iqm": ci(iqm_point, np.array([iqm(b[None, :]) for b in boots])),
            "tasks": {k: ci(point[k], boots[:, j]) for j, k in enumerate(ids)},
            "headline": "mean", "episodes_per_task": {k: int(costs[k].size) for k in ids}, "reps": int(reps),
            "bootstrap_seed": int(seed), "level": level,
            "method": "mean (headline) and IQM over tasks of the task scores (the score of each task's mean J); "
                      "stratified-bootstrap percentile CI (episodes resampled within each task)"}


def benchmark(policy: str, out, suite_version: str = "v0", tasks: Optional[Sequence[str]] = None,
              overwrite: bool = False, progress: bool = True, plots: bool = True, reps: int = 2000, seed: int = 0,
              trust: bool = False, command: Optional[List[str]] = None, use_ray: bool = False,
              address: Optional[str] = None, num_cpus: Optional[int] = None, seed_base: Optional[int] = None,
              n_seeds: Optional[int] = None) -> Dict[str, Any]:
    """Score ``policy`` on a suite and write ``benchmark.json``, ``benchmark.md`` and
    ``scores.png`` into ``out``.

    Parameters
    ----------
    policy : str
        A registered baseline, a checkpoint directory or ``module:factory``
        (:func:`agents.benchmark_policy.resolve_policy`).
    out : path
        The output directory (:class:`baselines.io.RunDir`).
    suite_version : str
        ``"v0"`` or ``"v0-smoke"``.
    tasks : sequence of str, optional
        Task ids to run (default: all, in suite order).
    overwrite : bool
        Replace earlier results in ``out`` instead of refusing.
    progress, plots : bool
        Progress lines on stderr; ``scores.png``.
    reps, seed : int
        Bootstrap resamples and seed.
    trust : bool
        Allow an SB3 zip checkpoint (its loading unpickles).
    command : list of str, optional
        The command line, recorded in the JSON.
    seed_base, n_seeds : int, optional
        Score on the seeds ``seed_base … seed_base + n_seeds − 1`` of every task instead of
        the suite's (``n_seeds`` defaults to the suite's number); the anchors are
        re-measured there (the zero and reference policies run too) and recorded, and the
        ceilings (measured on the suite's seeds) are left out.
    use_ray, address, num_cpus : optional
        Run each task as a Ray task (:func:`baselines.tasks.map_tasks`; local Ray with
        ``num_cpus`` CPUs, or the cluster at ``address``); every number is the serial
        run's, only the wall times differ.

    Returns
    -------
    dict
        The ``benchmark.json`` document.

    Raises
    ------
    baselines.io.UsageError
        An unknown suite or task, a used ``out`` without ``overwrite``, or a
        :class:`~agents.benchmark_policy.BenchmarkPolicyError` naming the task and agent.
    """
    from ftform_env import kernels

    t_start = time.perf_counter()
    try:
        suite: Suite = get_suite(suite_version)
        selected = suite.select(tasks)
    except LookupError as e:
        raise UsageError(str(e)) from None
    if n_seeds is not None and seed_base is None:
        raise UsageError("--seeds needs --seed-base (the suite's own seeds are fixed)")
    if seed_base is not None and use_ray:
        raise UsageError("--seed-base runs serially; leave out --ray")
    run = RunDir(Path(out), BENCHMARK_RESULTS, "benchmark", overwrite=overwrite)
    run.check()  # before any work
    spec = resolve_policy(policy, trust=trust)
    results: Dict[str, Any] = {}
    if seed_base is not None:
        moved = []
        for k, task in enumerate(selected, 1):
            _log(progress, f"[{k}/{len(selected)}] {task.id}: anchors on seeds {seed_base} … "
                           f"{seed_base + (n_seeds or len(task.seeds)) - 1} …")
            new, runs = reseed(task, seed_base, n_seeds)
            moved.append((new, runs))
        selected = tuple(t for t, _ in moved)
        anchor_runs = {t.id: r for t, r in moved}
    if use_ray:  # one Ray task per task of the suite, results in suite order
        from baselines.tasks import map_tasks

        outs = map_tasks(task_row, [(policy, trust, suite_version, t.id) for t in selected],
                         [f"{t.id} (seeds {t.seeds[0]}…{t.seeds[-1]})" for t in selected], use_ray=True,
                         address=address, num_cpus=num_cpus, desc="benchmark", progress=progress)
        done = dict(zip([t.id for t in selected], outs))
    for k, task in enumerate(selected, 1):
        if use_ray:
            res = done[task.id]
        elif seed_base is not None and _anchor_key(spec, task) is not None:  # the anchor run is this policy's run
            res = anchor_runs[task.id][_anchor_key(spec, task)]
        else:
            _log(progress, f"[{k}/{len(selected)}] {task.id}: {len(task.seeds)} episodes x {task.horizon} steps …")
            res = evaluate_task(spec, task)
        results[task.id] = {**task.describe(), **res}
        if seed_base is not None:  # the anchors' episodes on these seeds (seed_table compares them with the suite's)
            results[task.id]["anchor_costs"] = {key: [float(e["cost"]) for e in run["episodes"]]
                                                for key, run in anchor_runs[task.id].items()}
        if res["status"] == "scored":
            _log(progress, f"[{k}/{len(selected)}] {task.id}: J = {res['summary']['cost']['mean']:.4g}, "
                           f"score {res['score']:.2f} ({res['wall_s']:.1f} s)")
        else:
            _log(progress, f"[{k}/{len(selected)}] {task.id}: not applicable: {res['reason']}")
    scored = {tid: [e["score"] for e in r["episodes"]] for tid, r in results.items() if r["status"] == "scored"}
    if suite.aggregate == "tasks":
        costs = {tid: [e["cost"] for e in results[tid]["episodes"]] for tid in scored}
        agg = aggregate_task_scores(selected, costs, reps=reps, seed=seed) if scored else None
    else:
        agg = aggregate_scores(scored, reps=reps, seed=seed) if scored else None
    for tid, r in results.items():
        if agg is not None and tid in agg["tasks"]:
            r["score_ci"] = agg["tasks"][tid]
    doc = {
        "suite": suite.version,
        "suite_tasks": list(suite.ids),
        "tasks_selected": [t.id for t in selected],
        "tasks_scored": list(scored),
        "complete": len(scored) == len(suite.ids),
        "policy": {"spec": policy, "kind": spec.kind, **spec.info},
        "score_definition": SCORE_DEFINITIONS[suite.score_scale],
        "score_scale": suite.score_scale,
        "aggregate_over": suite.aggregate,
        "seeds": {"seed_base": seed_base, "seeds_per_task": (n_seeds or len(selected[0].seeds)),
                  "anchors": "re-measured on these seeds" if seed_base is not None else "the suite's",
                  "per_task": {t.id: [t.seeds[0], t.seeds[-1]] for t in selected}},
        "cost": {"definition": "J = IAE + lambda*energy + mu*chattering", "lambda": LAMBDA_ENERGY, "mu": MU_CHATTER},
        "tasks": results,
        "aggregate": agg,
        "backend": kernels.get_backend(),
        "versions": versions(),
        "command": list(command) if command is not None else None,
        "wall_time_s": None,
    }
    with run as stage:
        if plots and agg is not None:
            plot_scores(doc, stage / "scores.png")
        doc["wall_time_s"] = time.perf_counter() - t_start
        write_json(stage / "benchmark.json", doc)
        write_text(stage / "benchmark.md", markdown(doc) + "\n")
    _log(progress, f"benchmark {policy} on {suite.version}: {doc['wall_time_s']:.1f} s")
    return doc


# ------------------------------------------------------------------ building a suite version
def reference_limits(names: Sequence[str], duration: float = 20.0, progress: bool = False) -> Dict[str, Any]:
    """Per registered WMR baseline: is it inside the QBot 2e limits from the 512 corners of
    the ±0.5 m, ±1 rad box on the paper's team (:func:`baselines.studies.wmr_limits_study`,
    the check ``ftform tune`` applies to every sample)?  ``{name: {"within_qbot_limits":
    bool, peaks …}}``, or ``{"status": "not_applicable", "reason": …}`` for a name without
    its preset."""
    from baselines.registry import get_baseline
    from baselines.studies import wmr_limits_study

    out: Dict[str, Any] = {}
    for name in names:
        try:
            m = wmr_limits_study(duration=duration, policy_factory=get_baseline(name))
        except NotApplicable as e:
            out[name] = {"status": "not_applicable", "reason": str(e)}
            continue
        out[name] = {"status": "measured", **m}
        _log(progress, f"limits {name}: within {m['within_qbot_limits']} (u1 {m['peak_angular_accel_rad_s2']:.3g}, "
                       f"u2 {m['peak_linear_accel_m_s2']:.3g}, v {m['peak_speed_m_s']:.3g})")
    return out


def _draft_task(record, seeds) -> Task:
    """A draft task of :func:`ftform_env.benchmarks.draft_tasks` as a Task on ``seeds``
    (placeholder anchors: only its runs are used, never its scores)."""
    from ftform_env.benchmarks import FAMILY_ENV_IDS, Anchors

    tid, fam, desc, kw, _, _ = record
    return Task(id=tid, family=fam, env_id=FAMILY_ENV_IDS[fam], env_kwargs=kw, seeds=tuple(seeds),
                horizon=kw["max_cycles"], zero_policy="zero", reference_policy="zero", reference_note="draft",
                anchors=Anchors(2.0, 1.0), description=desc)


def select_references(version: str = "v1", candidates: Optional[Sequence[str]] = None, progress: bool = False,
                      tasks: Optional[Sequence[str]] = None, limits: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Choose each task's 100-point reference: the lowest mean J on the selection seeds
    among ``candidates`` (default :data:`ftform_env.benchmarks.V1_REFERENCE_CANDIDATES`)
    that apply to the task and, on the WMR tasks, stay inside the QBot 2e limits from the
    box corners (:func:`reference_limits`).  Returns the selection document (every
    candidate's mean J, the limits, the choice)."""
    from ftform_env.benchmarks import V1_REFERENCE_CANDIDATES, draft_tasks

    names = list(candidates or V1_REFERENCE_CANDIDATES)
    # by default each task also has the presets tuned on it (ftform tune --task)
    own = {rec[0]: ([] if candidates else task_presets(rec[0])) for rec in draft_tasks(version)}
    every = names + [n for v in own.values() for n in v if n not in names]
    limits = dict(limits) if limits is not None else reference_limits(every, progress=progress)
    wanted, tasks = tasks, {}
    for rec in draft_tasks(version):
        if wanted is not None and rec[0] not in wanted:
            continue
        task = _draft_task(rec, rec[5])
        rows: Dict[str, Any] = {}
        for name in names + own[rec[0]]:
            res = evaluate_task(resolve_policy(name), task)
            if res["status"] != "scored":
                rows[name] = {"status": "not_applicable", "reason": res["reason"]}
                continue
            lim = limits.get(name, {})
            inside = bool(lim.get("within_qbot_limits", False)) if _qbot_limits(task.family) else True
            rows[name] = {"status": "scored", "cost_mean": float(np.mean([e["cost"] for e in res["episodes"]])),
                          "diverged": float(np.mean([e["diverged"] for e in res["episodes"]])),
                          "inside_qbot_limits": inside}
            _log(progress, f"select {task.id} {name}: J {rows[name]['cost_mean']:.4g} inside {inside}")
        ok = {n: r["cost_mean"] for n, r in rows.items() if r["status"] == "scored" and r["inside_qbot_limits"]}
        if not ok:
            raise RuntimeError(f"task {task.id}: no candidate applies inside the QBot limits")
        best = min(ok, key=ok.get)
        tasks[task.id] = {"reference": best, "cost_mean": ok[best], "family": task.family, "candidates": rows}
    return {"suite": version, "selection_seeds": list(draft_tasks(version)[0][5]), "candidates": names,
            "task_presets": {t: v for t, v in own.items() if v},
            "limits": limits, "tasks": tasks,
            "rule": "lowest mean J on the selection seeds among the candidates that apply and (WMR) stay inside the "
                    "QBot 2e limits from the 512 box corners on the paper team; the HMAS env has no QBot limits"}


def task_presets(task_id: str) -> List[str]:
    """The registered baselines that load a preset tuned on the task ``task_id``
    (``<law>:tuned:<task_id>``, from ``ftform tune --task``)."""
    from baselines.registry import names

    return [n for n in names() if n.endswith(f":tuned:{task_id}")]


def _qbot_limits(model: Optional[str]) -> bool:
    """Whether the QBot 2e limits bind the robot model ``model`` (its declared capability)."""
    from ftform_env.model_registry import get_model

    return get_model(model).capabilities.qbot_limits


def tasks_of_model(suite_version: str, model: str, tasks: Optional[Sequence[str]] = None) -> List[str]:
    """The ids of the tasks of suite ``suite_version`` (of ``tasks``, when given) on the robot
    model ``model``; :class:`NotApplicable` naming the suite's models when it has none."""
    from ftform_env.benchmarks import NotApplicable

    suite = get_suite(suite_version)
    mine = [t.id for t in suite.select(tasks) if t.family == model]
    if not mine:
        have = sorted({t.family for t in suite.select(tasks)})
        raise NotApplicable(f"ftform-bench {suite_version} has no task of the {model} model"
                            + (" among --tasks" if tasks else "")
                            + f" (its tasks are on {', '.join(have)}: a task needs its anchors measured on the model, "
                              "ftform_env.benchmarks)")
    return mine


def reference_note(row: Mapping[str, Any], selection_seeds: Sequence[int]) -> str:
    """The ``reference_note`` of a task from its :func:`select_references` row."""
    c = row["candidates"]
    inside = sorted((r["cost_mean"], n) for n, r in c.items() if r["status"] == "scored" and r["inside_qbot_limits"])
    outside = sorted((r["cost_mean"], n) for n, r in c.items() if r["status"] == "scored" and not r["inside_qbot_limits"])
    text = (f"the lowest mean J on the {len(selection_seeds)} selection seeds {selection_seeds[0]} … {selection_seeds[-1]}"
            + (" among the shipped scripted laws that apply (the HMAS env has no QBot limits): "
               if not _qbot_limits(row.get("family")) else
               " among the shipped scripted laws (default sets, scenario presets and the presets tuned on this task) "
               "that apply and stay inside the QBot 2e limits from the box corners: ")
            + ", ".join(f"{n} {j:.4g}" for j, n in inside))
    if outside:
        text += "; outside the limits (not eligible): " + ", ".join(f"{n} {j:.4g}" for j, n in outside)
    return text + " (docs/results/benchmark/v1/selection.json)"


def measure_draft_anchors(version: str, references: Mapping[str, str], progress: bool = False
                          ) -> Dict[str, Tuple[float, float]]:
    """``{task: (cost_zero, cost_reference)}``: the mean J of the zero policy and of
    ``references[task]`` on the scoring seeds of ``version``'s draft tasks."""
    from ftform_env.benchmarks import draft_tasks

    out = {}
    for rec in draft_tasks(version):
        task = dataclasses.replace(_draft_task(rec, rec[4]), reference_policy=references[rec[0]])
        runs = _anchor_runs(task)
        out[task.id] = (runs["cost_zero"][0], runs["cost_reference"][0])
        _log(progress, f"anchors {version} {task.id}: {out[task.id]}")
    return out


def suite_literals(selection: Optional[Mapping[str, Any]], anchors: Mapping[str, Mapping[str, Sequence[float]]],
                   ceilings: Optional[Mapping[str, Any]] = None) -> str:
    """The Python literals of ``_V1_REFERENCES``, ``_ANCHORS["v1"]``, ``_ANCHORS["v1-smoke"]``
    and ``_V1_CEILINGS`` in :mod:`ftform_env.benchmarks`, from :func:`select_references`,
    :func:`measure_draft_anchors` (per version) and :func:`measure_ceilings`."""
    lines = []
    if selection:
        sel = selection["selection_seeds"]
        lines.append("_V1_REFERENCES = {")
        for tid, row in selection["tasks"].items():
            lines.append(f"    {tid!r}: ({row['reference']!r},\n     {reference_note(row, sel)!r}),")
        lines.append("}")
    for v, a in anchors.items():
        lines.append(f"_ANCHORS[{v!r}] = {{")
        lines += [f"    {tid!r}: ({float(z)!r}, {float(r)!r})," for tid, (z, r) in a.items()]
        lines.append("}")
    if ceilings:
        lines.append("_V1_CEILINGS = {")
        lines += [f"    {tid!r}: ({c['cost']!r}, {c['policy']!r},\n     {c['assumes']!r})," for tid, c in ceilings.items()]
        lines.append("}")
    return "\n".join(lines)


#: Candidate score scales compared on v0 (:func:`scale_comparison`): each maps J_zero to 0
#: and J_reference to 100.
CANDIDATE_SCALES = {
    "linear": lambda c, z, r: 100 * (z - c) / (z - r),
    "log-ratio": lambda c, z, r: 100 * math.log(z / c) / math.log(z / r),
    "inverse": lambda c, z, r: 100 * (1 / c - 1 / z) / (1 / r - 1 / z),
}


def scale_comparison(docs: Sequence[Mapping[str, Any]]) -> str:
    """A markdown table: the task score of each policy of ``docs`` (``benchmark.json`` of
    one suite) on every candidate scale of :data:`CANDIDATE_SCALES`, from its mean J and
    the task's anchors."""
    ids = [t for t in docs[0]["suite_tasks"] if t in docs[0]["tasks"]]
    lines = ["| policy | scale | " + " | ".join(ids) + " |", "|---|---" + "|---" * len(ids) + "|"]
    for d in docs:
        for name, f in CANDIDATE_SCALES.items():
            cells = []
            for t in ids:
                r = d["tasks"][t]
                if r["status"] != "scored":
                    cells.append("n/a")
                    continue
                a = r["anchors"]
                cells.append(f"{f(float(np.mean([e['cost'] for e in r['episodes']])), a['cost_zero'], a['cost_reference']):.1f}")
            lines.append(f"| `{d['policy']['spec']}` | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def suite_table(version: str) -> str:
    """A markdown table of a suite's tasks: reference, anchors, ceiling (J, score, what it
    assumes)."""
    rows = ["| task | reference (100) | J zero | J reference | ceiling J | ceiling score | ceiling: reached by, assumes |",
            "|---|---|---|---|---|---|---|"]
    for t in get_suite(version).tasks:
        a, c = t.anchors, t.ceiling
        tail = "– | – | – |" if c is None else f"{c.cost:.4g} | {t.score(c.cost):.1f} | `{c.policy}`: {c.assumes} |"
        rows.append(f"| `{t.id}` | `{t.reference_policy}` | {a.cost_zero:.4g} | {a.cost_reference:.4g} | " + tail)
    return "\n".join(rows)


def seed_table(doc: Mapping[str, Any], other: Mapping[str, Any], zero: Mapping[str, Any],
               reference: Mapping[str, Any]) -> str:
    """A markdown table: per task, the anchors of ``other`` (a ``--seed-base`` run) against
    the suite's, each suite anchor with its 95 % t-interval over the suite's seeds (from the
    ``zero`` and ``reference`` runs), the relative difference of the two seed sets' means
    with its 95 % Welch interval (where ``other`` holds the anchors' episodes,
    ``anchor_costs``; "holds" when the interval contains 0), and the policy's score on both
    seed sets."""
    from .metrics import t_interval, welch_interval

    rows = ["| task | J zero: suite [95 % CI] | J zero: other seeds | difference [95 % CI] | "
            "J reference: suite [95 % CI] | J reference: other seeds | difference [95 % CI] | "
            "score on the suite's seeds | score on the other seeds |",
            "|---|---|---|---|---|---|---|---|---|"]
    for tid, r in other["tasks"].items():
        cells = []
        for run, key in ((zero, "cost_zero"), (reference, "cost_reference")):
            a = np.array([e["cost"] for e in run["tasks"][tid]["episodes"]])
            m, hw = t_interval(a)
            cells += [f"{m:.4g} [{m - hw:.4g}, {m + hw:.4g}]", f"{r['anchors'][key]:.4g}"]
            b = r.get("anchor_costs", {}).get(key)
            if b is None:
                cells.append("n/a")
            else:
                d, dhw = welch_interval(np.asarray(b, dtype=float), a)
                verdict = "holds" if abs(d) <= dhw else "differs"
                cells.append(f"{100 * d / m:+.1f} % [{100 * (d - dhw) / m:+.1f}, {100 * (d + dhw) / m:+.1f}] ({verdict})")
        s_suite = doc["tasks"][tid].get("score")
        cells += [f"{s_suite:.2f}" if s_suite is not None else "n/a",
                  f"{r['score']:.2f}" if r["status"] == "scored" else "n/a"]
        rows.append(f"| `{tid}` | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def limits_table(selection: Mapping[str, Any]) -> str:
    """A markdown table of the candidates' QBot-limit check in a :func:`select_references` document."""
    from baselines.experiments import QBOT_LIMITS as q

    rows = ["| candidate | peak angular accel [rad/s²] | peak linear accel [m/s²] | peak speed [m/s] | teams clipped | "
            "inside the QBot limits |", "|---|---|---|---|---|---|",
            f"| limit (QBot 2e) | {q['angular_accel']:g} | {q['linear_accel']:g} | {q['speed']:g} | 0 | – |"]
    for name, m in selection["limits"].items():
        if m.get("status") != "measured":
            rows.append(f"| `{name}` | – | – | – | – | n/a: {m.get('reason', '')} |")
            continue
        pre = "peak_applied_" if "peak_applied_linear_accel_m_s2" in m else "peak_"
        rows.append(f"| `{name}` | {m[pre + 'angular_accel_rad_s2']:.2f} | {m[pre + 'linear_accel_m_s2']:.2f} | "
                    f"{m['peak_speed_m_s']:.2f} | {m['clipped_teams']} / {m['teams']} | "
                    f"{'yes' if m['within_qbot_limits'] else 'no'} |")
    return "\n".join(rows)


def best_costs(docs: Sequence[Mapping[str, Any]]) -> Dict[str, Tuple[float, str]]:
    """``{task: (lowest mean J, policy)}`` over ``benchmark.json`` documents of one suite."""
    best: Dict[str, Tuple[float, str]] = {}
    for d in docs:
        for tid, r in d["tasks"].items():
            if r["status"] == "scored":
                c = float(np.mean([e["cost"] for e in r["episodes"]]))
                if tid not in best or c < best[tid][0]:
                    best[tid] = (c, d["policy"]["spec"])
    return best


#: The shipped laws a ceiling relaxation runs (the strongest of each family): a fixed part of
#: the v1 ceilings, not every registered controller (tests check they are registered).
CEILING_LAWS = ("fixed_time", "fixed_time:tuned:ideal", "fixed_time:tuned:qbot_realistic", "fixed_time:aggressive",
                "linear", "linear:tuned:ideal", "linear:tuned:qbot_realistic", "tracking", "tracking:tuned:ideal",
                "tracking:tuned:qbot_realistic")


def measure_ceilings(version: str, docs: Sequence[Mapping[str, Any]], names: Sequence[str] = CEILING_LAWS,
                     progress: bool = False) -> Dict[str, Any]:
    """Each task's ceiling: the lowest mean J on its scoring seeds of (a) every policy of
    ``docs`` (``benchmark.json`` documents of ``version``, on the task itself; the robot's
    limits ignored) and (b) the laws ``names`` on the task's relaxation
    (:data:`ftform_env.benchmarks.V1_RELAXATIONS`, same seeds).  Returns ``{task: {"cost",
    "policy", "assumes", "on_task": {policy: J}, "relaxed": {law: J}}}``."""
    from baselines.registry import SHIPPED
    from ftform_env.benchmarks import V1_RELAXATIONS, draft_tasks, relaxed_options

    out: Dict[str, Any] = {}
    for rec in draft_tasks(version):
        tid = rec[0]
        on_task = {}
        for d in docs:
            r = d["tasks"].get(tid)
            if r is not None and r["status"] == "scored" and d["policy"]["spec"] != "zero":
                name = r["reference_policy"] if d["policy"]["spec"] == "reference" else d["policy"]["spec"]
                on_task.setdefault(name, float(np.mean([e["cost"] for e in r["episodes"]])))
        best = min(on_task, key=on_task.get)
        shipped = best in SHIPPED
        row = {"cost": on_task[best], "policy": best,
               "assumes": "nothing beyond the task: the best shipped law found on it, the QBot limits ignored"
               if shipped else f"nothing beyond the task: the best policy found on it ({best}, not a shipped baseline)",
               "on_task": on_task, "relaxed": {}}
        opts = relaxed_options(tid, rec[3])
        if opts is not None:
            task = dataclasses.replace(_draft_task(rec, rec[4]), env_kwargs=opts)
            for name in list(names) + [n for n in task_presets(tid) if n not in names]:
                res = evaluate_task(resolve_policy(name), task)
                if res["status"] == "scored":
                    row["relaxed"][name] = float(np.mean([e["cost"] for e in res["episodes"]]))
                    _log(progress, f"ceiling {tid} relaxed {name}: J {row['relaxed'][name]:.4g}")
            if row["relaxed"]:
                rb = min(row["relaxed"], key=row["relaxed"].get)
                if row["relaxed"][rb] < row["cost"]:
                    row.update(cost=row["relaxed"][rb], policy=f"{rb} on the relaxed task",
                               assumes=V1_RELAXATIONS[tid][1] + "; the QBot limits ignored")
        out[tid] = row
    return out


def _anchor_key(spec: PolicySpec, task: Task) -> Optional[str]:
    """Which anchor run of ``task`` is ``spec``'s own run (same registered policy), if any."""
    if spec.kind == "reference" or (spec.kind == "baseline" and spec.text == task.reference_policy):
        return "cost_reference"
    if spec.kind == "baseline" and spec.text == task.zero_policy:
        return "cost_zero"
    return None


def _fmt_ci(d: Optional[Mapping[str, float]]) -> str:
    return "–" if not d else f"{d['point']:.2f} [{d['low']:.2f}, {d['high']:.2f}]"


def markdown(doc: Mapping[str, Any]) -> str:
    """The ``benchmark.md`` table of a ``benchmark.json`` document."""
    agg = doc.get("aggregate")
    pol = doc["policy"]
    by_task = doc.get("aggregate_over", "episodes") == "tasks"
    seeds = doc.get("seeds") or {}
    lines = [f"Policy `{pol['spec']}` ({pol['kind']}) on ftform-bench `{doc['suite']}`; "
             f"{doc['score_definition']}; J = IAE + {doc['cost']['lambda']}·energy + {doc['cost']['mu']}·chattering."]
    if seeds.get("seed_base") is not None:
        lines.append(f"Seeds {seeds['seed_base']} … {seeds['seed_base'] + seeds['seeds_per_task'] - 1} per task "
                     f"(--seed-base), anchors re-measured on them.")
    lines += ["", "| task | episodes × steps | reference (100) | J zero | J reference | J policy (mean ± 95 %) | diverged | "
              "score [95 % CI] |" + (" ceiling J (score) |" if by_task else ""),
              "|---|---|---|---|---|---|---|---|" + ("---|" if by_task else "")]
    for tid, r in doc["tasks"].items():
        a = r["anchors"]
        head = f"| {tid} | {len(r['seeds'])} × {r['horizon']} | `{r['reference_policy']}` | {a['cost_zero']:.4g} | " \
               f"{a['cost_reference']:.4g} | "
        c_ = r.get("ceiling")
        tail = (f" {c_['cost']:.4g} ({c_['score']:.1f}) |" if c_ else " – |") if by_task else ""
        if r["status"] != "scored":
            lines.append(head + f"not applicable: {r['reason']} | – | – |" + tail)
            continue
        c, d = r["summary"]["cost"], r["summary"]["diverged"]
        lines.append(head + f"{c['mean']:.4g} ± {c['ci95']:.2g} | {d['mean']:.2f} | {_fmt_ci(r.get('score_ci'))} |"
                     + tail)
    lines.append("")
    if agg is None:
        lines.append("No task scored: no aggregate.")
    else:
        n, total = len(doc["tasks_scored"]), len(doc["suite_tasks"])
        part = "" if doc["complete"] else (f" **Partial: over {n} of the suite's {total} tasks** "
                                           "(not comparable with a whole-suite aggregate).")
        if by_task:
            lines.append(f"**Score** (mean over {n} task(s) of the task scores) {_fmt_ci(agg['mean'])}; IQM over "
                         f"tasks {_fmt_ci(agg['iqm'])} (95 % stratified-bootstrap CIs, {agg['reps']} resamples).{part}")
        else:
            lines.append(f"**Aggregate** over {n} task(s) × {agg['episodes_per_task']} episodes: IQM score "
                         f"{_fmt_ci(agg['iqm'])}, mean score {_fmt_ci(agg['mean'])} (95 % stratified-bootstrap CIs, "
                         f"{agg['reps']} resamples).{part}")
    return "\n".join(lines)


def reference_tables(docs: Sequence[Mapping[str, Any]]) -> str:
    """The two tables of docs/benchmark.md from ``benchmark.json`` documents of one suite:
    score [95 % CI] per task with the IQM and mean, and mean J ± 95 % t-interval."""
    ids = [t for t in docs[0]["suite_tasks"] if t in docs[0]["tasks"]]  # those it ran (--tasks)
    by_task = docs[0].get("aggregate_over", "episodes") == "tasks"
    head = "| policy | " + " | ".join(ids) + " |"
    cols = "| score: mean over tasks [95 % CI] | IQM over tasks [95 % CI] |" if by_task else \
        "| IQM [95 % CI] | mean [95 % CI] |"
    lines = [head[:-1] + cols, "|---" * (len(ids) + 3) + "|"]
    for d in docs:
        cells = [_fmt_ci(d["tasks"][t].get("score_ci")) if d["tasks"][t]["status"] == "scored" else "n/a" for t in ids]
        a = d["aggregate"]
        part = "" if d["complete"] else f" (partial: {len(d['tasks_scored'])} of {len(ids)} tasks)"
        first, second = (a["mean"], a["iqm"]) if by_task else (a["iqm"], a["mean"])
        lines.append(f"| `{d['policy']['spec']}` | " + " | ".join(cells) + f" | {_fmt_ci(first)}{part} | "
                     f"{_fmt_ci(second)} |")
    lines += ["", head, "|---" * (len(ids) + 1) + "|"]
    for d in docs:
        cells = []
        for t in ids:
            r = d["tasks"][t]
            c = r["summary"]["cost"] if r["status"] == "scored" else None
            cells.append("n/a" if c is None else f"{c['mean']:.4g} ± {c['ci95']:.2g}")
        lines.append(f"| `{d['policy']['spec']}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_scores(doc: Mapping[str, Any], path) -> str:
    """Bar plot: each scored task's mean score and the IQM, with their bootstrap CIs.

    The y axis spans every interval (below 0 too, with a line at the zero input's 0) and
    the reference's 100; it leaves out 0 only when everything lies well above it, and then
    says so.  The legend sits outside the axes, so it covers no bar."""
    from baselines.figures import _figure, _save

    agg = doc["aggregate"]
    by_task = doc.get("aggregate_over", "episodes") == "tasks"
    labels = list(agg["tasks"]) + (["score (mean)"] if by_task else ["IQM"])
    pts = [agg["tasks"][k] for k in agg["tasks"]] + [agg["mean"] if by_task else agg["iqm"]]
    val = np.array([p["point"] for p in pts])
    err = np.array([[p["point"] - p["low"] for p in pts], [p["high"] - p["point"] for p in pts]])
    fig, axes = _figure(figsize=(max(7.6, 0.9 * len(labels) + 3.2), 4.6))
    ax = axes[0, 0]
    pos = np.arange(len(labels))
    ax.bar(pos, val, yerr=err, capsize=4, color=[f"C{k % 10}" for k in range(len(labels) - 1)] + ["0.3"],
           edgecolor="black", lw=0.6)
    ax.axhline(100.0, color="black", lw=0.8, ls="--", label="reference (100)")
    lo, hi = float(np.min(val - err[0])), float(np.max(val + err[1]))
    lo, hi = min(lo, 100.0), max(hi, 100.0)
    pad = max(0.1 * (hi - lo), 0.05)
    bottom = lo - pad
    if 0.0 < bottom < 0.5 * hi:  # 0 is close: keep the bars' true lengths
        bottom = 0.0
    if bottom < 0.0:
        ax.axhline(0.0, color="black", lw=0.8, label="zero input (0)")
    ax.set_ylim(bottom, hi + pad)
    ax.set_xticks(pos)
    ax.set_xticklabels(labels, rotation=25, ha="right")
    ax.set_ylabel("normalised score (0: zero input, 100: reference)"
                  + (f"\naxis from {bottom:.4g}, not 0" if bottom > 0 else ""))
    ax.set_title(f"ftform-bench {doc['suite']}: {doc['policy']['spec']} (95 % bootstrap CIs)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    return _save(fig, path)


def task_row(policy: str, trust: bool, suite_version: str, task_id: str) -> Dict[str, Any]:
    """:func:`evaluate_task` of one task, from plain arguments (one Ray task)."""
    task = get_suite(suite_version).select([task_id])[0]
    return evaluate_task(resolve_policy(policy, trust=trust), task)


def _cmd_benchmark(args) -> int:
    from baselines.cli import check_environment, ray_options

    check_environment()
    if args.seeds is not None and args.seed_base is None:
        raise UsageError("--seeds needs --seed-base (the suite's own seeds are fixed)")
    if args.seed_base is not None and args.ray:
        raise UsageError("--seed-base runs serially; leave out --ray")
    tasks = args.tasks
    if args.env is not None:
        from ftform_env.benchmarks import NotApplicable, UnknownTaskError

        try:
            tasks = tasks_of_model(args.suite, args.env, tasks)
        except (NotApplicable, UnknownTaskError) as e:
            raise UsageError(f"--env {args.env}: {e}") from None
    if not args.no_plots:
        require("matplotlib", "plots", "ftform benchmark (scores.png; --no-plots skips it)")
    doc = benchmark(args.policy, out=args.out, suite_version=args.suite, tasks=tasks, overwrite=args.overwrite,
                    progress=not args.no_progress, plots=not args.no_plots, reps=args.reps, seed=args.seed,
                    trust=args.trust_checkpoint, command=["ftform", *getattr(args, "argv", [])], seed_base=args.seed_base,
                    n_seeds=args.seeds, **ray_options(args))
    print(markdown(doc))
    print(f"wrote {Path(args.out) / 'benchmark.json'}, benchmark.md" + (", scores.png" if doc["aggregate"] and
                                                                       not args.no_plots else "")
          + f" ({doc['wall_time_s']:.1f} s)")
    return 0


def add_commands(sub) -> None:
    """Add ``benchmark`` to the subparsers ``sub``."""
    from baselines.cli import add_out_flags, add_ray_flags
    from baselines.cliargs import HelpFormatter, bounded_int, positive_int, seed_int
    from baselines.registry import SHIPPED
    from ftform_env.benchmarks import SUITE_VERSIONS

    from .common import env_names

    s = sub.add_parser("benchmark", formatter_class=HelpFormatter,
                       help="score a policy on the ftform-bench task suite: normalised scores, IQM with bootstrap CIs")
    s.add_argument("policy", metavar="POLICY",
                   help="a registered controller (shipped: " + ", ".join(SHIPPED) + "; baselines.register "
                        "and $FTFORM_CONTROLLERS add more), reference (each task's own "
                        "100-point reference policy), a checkpoint directory of "
                        "ftform train, or module:factory / file.py:factory (factory(env) -> policy with "
                        "reset() and act((B, N, O)) -> (B, N, A))")
    add_out_flags(s, "out/benchmark", "benchmark.json, benchmark.md and scores.png")
    s.add_argument("--suite", choices=list(SUITE_VERSIONS), default="v0",
                   help="suite version (v0, v1; v0-smoke, v1-smoke: 2 seeds, 3 s, for tests only)")
    s.add_argument("--seed-base", type=seed_int, default=None, metavar="S",
                   help="score on the seeds S … S+K-1 of every task instead of the suite's; the anchors are re-measured "
                        "there (the zero and reference policies run too) and the seeds are recorded (integer >= 0)")
    s.add_argument("--seeds", type=bounded_int(1, 1000), default=None, metavar="K",
                   help="with --seed-base: seeds per task, 1 … 1000 (None: as many as the suite has)")
    s.add_argument("--tasks", nargs="+", default=None, metavar="TASK",
                   help="task ids to run; default %(default)s: every task of the suite")
    s.add_argument("--env", choices=env_names(), default=None,
                   help="only the suite's tasks on this robot model (any registered one; a model without tasks in the "
                        "suite is refused, naming the suite's models); default %(default)s: every model's tasks")
    s.add_argument("--reps", type=positive_int, default=2000, metavar="N", help="bootstrap resamples (integer >= 1)")
    s.add_argument("--seed", type=seed_int, default=0, help="seed of the bootstrap (integer >= 0)")
    s.add_argument("--trust-checkpoint", action="store_true",
                   help="allow an SB3 zip checkpoint (loading one unpickles and can run code; only files you trust)")
    s.add_argument("--no-plots", action="store_true", help="no scores.png")
    s.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    add_ray_flags(s, "tasks of the suite")
    s.set_defaults(func=_cmd_benchmark)
