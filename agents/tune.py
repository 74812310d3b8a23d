"""``ftform tune``: Optuna search over the public parameters of a scripted WMR baseline.

One study per (law, scenario).  A trial samples the search space of :func:`search_space`
(fixed-time and linear laws: observer ε and l-gains and exponents, surface bandwidths and
homogeneity degrees, reaching gains, exponents and sign gains ρ; the tracking law of
:mod:`baselines.tracking`: its kinematic and rate gains, feed-forward weight and speed
limit; every law: the optional first-order input filter ``input_filter_tau``), builds the
set with the params classes (which validate it) and runs the policy on ONE batch of the
selection seeds (:func:`agents.metrics.rollout`, the same call as ``ftform compare``); the
objective is the mean of the project's comparison cost
:func:`agents.metrics.comparison_cost` over those seeds.

* A sample the params classes (or the policy's observer-bound / rate checks) refuse is
  *infeasible*: the trial is pruned with ``user_attrs["pruned"] = "infeasible"`` and the
  reason, and counted.  A sample whose rollout raises (a non-finite state the policy
  refuses) is pruned as ``"failed"``.
* **The robot's limits are constraints** (:func:`limits_violation`).  A sample is also
  infeasible, and pruned before its objective counts, if (a) from any of the 512 corners
  of the ±0.5 m, ±1 rad box of initial errors on the paper's team
  (:func:`baselines.studies.wmr_limits_study`, as long as the episodes) its command
  leaves the QBot 2e limits (|u1| ≤ 4 rad/s², |u2| ≤ 2 m/s², |v| ≤ 0.7 m/s,
  ``baselines.experiments.QBOT_LIMITS``) or is clipped by the env, or (b) on the
  selection seeds its command is at or beyond a QBot acceleration limit on more than
  :data:`LIMIT_SHARE_MAX` (2 %) of the control steps, mean over the episodes
  (:func:`limit_share`: a step counts when any agent's |u_k| ≥ 0.999·limit_k).
  ``limits=False`` (``ftform tune --no-limits``) drops both constraints: how the committed
  fixed-time and linear presets were tuned (``scripts/tune_baselines.sh``), which
  ftform-bench v0's anchors are.
* Selection seeds (default ``EVAL_SEED_BASE + i``, those the agents' training evaluates
  on) are disjoint from the evaluation seeds (default ``HELDOUT_SEED_BASE + i``, those
  of ``ftform compare``); an overlap is refused.  The best trial and the default set are
  re-evaluated on the evaluation seeds after the search.
* Storage is an Optuna RDB: ``sqlite:///<out>/study.db`` by default, or any SQLAlchemy
  URL given as ``storage`` (e.g. ``postgresql://…``), so that workers on several machines
  share one study (``load_if_exists``; each worker passes its own ``sampler_seed``).
  Trial 0 of a new study is the default set; trial 1 a smoothed variant of it (ε = 1,
  ρ = 0, τ = 0.04 s) — both documented warm starts, counted in the trials.
* Results in ``out``: ``tune.json`` (strict JSON: space, counts, best, evaluation) and
  ``tune.md``; with ``preset_dir`` the entry is merged into
  ``<preset_dir>/<scenario>.json`` (loadable as ``params="tuned"``).
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from baselines.io import RunDir, UsageError, dumps_strict, write_json, write_text
from baselines.registry import tuned_laws

from .common import DEFAULT_MODEL, EVAL_SEED_BASE, HELDOUT_SEED_BASE, make_env_kwargs, versions
from .metrics import SAT_LEVEL, episode_metrics, rollout, summarize

__all__ = ["LAWS", "TUNE_RESULTS", "LIMIT_SHARE_MAX", "search_space", "params_from_sample", "default_sample",
           "default_params", "evaluate", "tune", "storage_url", "study_name", "suggest_sample", "limit_share",
           "limits_violation", "params_to_dict"]

#: the laws with a search space: those of the registered controllers that load a tuned
#: preset (:func:`baselines.registry.tuned_laws`: fixed-time, linear, tracking)
LAWS = tuned_laws()
TUNE_RESULTS = ("tune.json", "tune.md")
#: the largest share of control steps (mean over the selection episodes) at which a feasible
#: sample's command may sit at or beyond a QBot acceleration limit
LIMIT_SHARE_MAX = 0.02


# --------------------------------------------------------------------------- search space
def search_space(law: str) -> Dict[str, Dict[str, Any]]:
    """{name: {"type": "float"|"categorical", "low", "high", "log" | "choices"}}.

    Both observers share the exponent triple (γ1, γ2, γ3) and both reaching laws the
    exponent triple (b1, b2, b3).  The linear law uses neither the surface exponents
    nor the reaching exponents or ρ (its surface is Σ 2k_j e_j and its reaching term
    (a1 + a2 + a3)·s), so its space omits them."""
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    f = lambda lo, hi, log=False: {"type": "float", "low": lo, "high": hi, "log": log}  # noqa: E731
    if law == "tracking":  # baselines.tracking.TrackingParams (the acceleration limits stay the robot's)
        return {
            "k_x": f(0.2, 5.0, True), "k_y": f(2.0, 200.0, True), "k_theta": f(1.0, 40.0, True),
            "k_omega": f(1.0, 30.0, True), "k_v": f(1.0, 30.0, True),
            "ki_omega": f(0.0, 40.0), "ki_v": f(0.0, 40.0), "feedforward": f(0.0, 1.0),
            "speed_limit": f(0.3, 0.7), "integral_bound": f(0.3, 3.0, True),
            "use_input_filter": {"type": "categorical", "choices": [False, True]},
            "input_filter_tau": f(0.005, 0.2, True),
        }
    sp: Dict[str, Dict[str, Any]] = {
        # observers (20)/(21), per channel: ε and l1 (> k̄ is checked), l2, l3
        "eps_angular": f(0.01, 20.0, True), "eps_linear": f(0.01, 20.0, True),
        "l1_angular": f(0.1, 3.0, True), "l2_angular": f(0.05, 3.0, True), "l3_angular": f(0.05, 3.0, True),
        "l1_linear": f(0.1, 3.0, True), "l2_linear": f(0.05, 3.0, True), "l3_linear": f(0.05, 3.0, True),
        "obs_gamma1": f(0.8, 1.5), "obs_gamma2": f(0.01, 0.6), "obs_gamma3": f(1.01, 2.0),
        # surfaces: linearised poles all at −bandwidth
        "bandwidth_attitude": f(0.3, 4.0, True), "bandwidth_position": f(0.2, 2.5, True),
        # reaching (23) m1..m3 and (26) m4..m6 (the WMR names)
        "m1": f(0.02, 5.0, True), "m2": f(0.02, 5.0, True), "m3": f(0.02, 5.0, True),
        "m4": f(0.01, 3.0, True), "m5": f(0.01, 3.0, True), "m6": f(0.01, 3.0, True),
        # first-order low-pass on the command (τ = 0: none)
        "use_input_filter": {"type": "categorical", "choices": [False, True]},
        "input_filter_tau": f(0.005, 0.2, True),
    }
    if law == "fixed-time":
        sp.update({
            "kappa_p": f(-0.3, -0.01), "kappa_q": f(0.01, 0.5),
            "reach_b1": f(0.8, 1.5), "reach_b2": f(0.01, 0.6), "reach_b3": f(1.01, 2.0),
            "rho1": f(0.0, 0.1), "rho2": f(0.0, 0.05),
        })
    return sp


def default_sample(law: str) -> Dict[str, Any]:
    """The sample that rebuilds the law's default set (``WMRParams.default()``,
    ``TrackingParams.default()``; no filter)."""
    if law == "tracking":
        from baselines.tracking import TrackingParams

        d = TrackingParams.default().to_dict()
        s = {k: d[k] for k in search_space(law) if k in d}
        s.update({"use_input_filter": False, "input_filter_tau": 0.04})
        return s
    s: Dict[str, Any] = {"eps_angular": 0.05, "eps_linear": 0.05, "l1_angular": 1.5 * 0.5, "l2_angular": 0.5,
                         "l3_angular": 0.5, "l1_linear": 1.5 * 0.3, "l2_linear": 0.3, "l3_linear": 0.3,
                         "obs_gamma1": 1.0, "obs_gamma2": 0.2, "obs_gamma3": 1.2, "bandwidth_attitude": 1.4,
                         "bandwidth_position": 0.76, "m1": 0.5, "m2": 1.0, "m3": 0.5, "m4": 0.25, "m5": 0.5,
                         "m6": 0.25, "use_input_filter": False, "input_filter_tau": 0.04}
    if law == "fixed-time":
        s.update({"kappa_p": -0.1, "kappa_q": 0.1, "reach_b1": 1.0, "reach_b2": 0.2, "reach_b3": 1.2,
                  "rho1": 0.015, "rho2": 0.005})
    return s


def _smooth_sample(law: str) -> Dict[str, Any]:
    s = default_sample(law)
    s.update({"use_input_filter": True, "input_filter_tau": 0.04})
    if law != "tracking":
        s.update({"eps_angular": 1.0, "eps_linear": 1.0})
    if law == "fixed-time":
        s.update({"rho1": 0.0, "rho2": 0.0})
    return s


def params_from_sample(sample: Mapping[str, Any], law: str = "fixed-time"):
    """``(params, input_filter_tau)`` of a sample (``WMRParams``; the tracking law:
    ``TrackingParams``, which holds τ itself); the params classes validate it
    (``ValueError`` naming the violated constraint)."""
    from baselines.params import ObserverParams, ReachingParams, SurfaceParams, WMRParams

    if law == "tracking":
        from baselines.tracking import TrackingParams

        kw = {k: v for k, v in sample.items() if k not in ("use_input_filter", "input_filter_tau")}
        tau = float(sample.get("input_filter_tau", 0.0)) if sample.get("use_input_filter", False) else 0.0
        return TrackingParams(**kw, input_filter_tau=tau), tau
    s = dict(default_sample("fixed-time"))  # the linear law ignores the exponents and ρ: they stay at the defaults
    s.update(sample)
    g = (s["obs_gamma1"], s["obs_gamma2"], s["obs_gamma3"])
    b = (s["reach_b1"], s["reach_b2"], s["reach_b3"])
    params = WMRParams(
        ObserverParams(s["l1_angular"], s["l2_angular"], s["l3_angular"], s["eps_angular"], *g),
        ObserverParams(s["l1_linear"], s["l2_linear"], s["l3_linear"], s["eps_linear"], *g),
        SurfaceParams.homogeneous(2, bandwidth=s["bandwidth_attitude"], kappa_p=s["kappa_p"], kappa_q=s["kappa_q"]),
        SurfaceParams.homogeneous(3, bandwidth=s["bandwidth_position"], kappa_p=s["kappa_p"], kappa_q=s["kappa_q"]),
        ReachingParams.from_wmr_attitude(s["m1"], s["m2"], s["m3"], *b, s["rho1"]),
        ReachingParams.from_wmr_position(s["m4"], s["m5"], s["m6"], *b, s["rho2"]),
    )
    tau = float(s["input_filter_tau"]) if s["use_input_filter"] else 0.0
    return params, tau


def default_params(law: str):
    """The law's default set (``WMRParams.default()``, ``TrackingParams.default()``)."""
    if law == "tracking":
        from baselines.tracking import TrackingParams

        return TrackingParams.default()
    from baselines.params import WMRParams

    return WMRParams.default()


def params_to_dict(law: str, params) -> Dict[str, Any]:
    """The JSON form of a set as the preset files store it."""
    if law == "tracking":
        return params.to_dict()
    from baselines.presets import wmr_params_to_dict

    return wmr_params_to_dict(params)


def _policy_factory(law: str, params, tau: float):
    from .common import family

    cls = family(MODEL).law_class(law)  # baselines.registry.law_class: the model's policy class of the law
    if law == "tracking":  # no input filter: its rate PI is its own smoothing
        return lambda e: cls(e, params=params)
    return lambda e: cls(e, params=params, input_filter_tau=tau)


def limit_share(u: np.ndarray) -> np.ndarray:
    """Per episode, the share of control steps at which any agent's commanded input is at
    or beyond a QBot 2e acceleration limit (|u_k| ≥ 0.999·limit_k); ``u`` (B, T, N, 2) the
    commanded physical input of :func:`agents.metrics.rollout`."""
    from baselines.experiments import QBOT_LIMITS

    lim = np.array([QBOT_LIMITS["angular_accel"], QBOT_LIMITS["linear_accel"]])
    return (np.abs(u) >= SAT_LEVEL * lim).any(axis=(2, 3)).mean(axis=1)


def limits_violation(law: str, params, tau: float, duration: float = 20.0) -> Optional[str]:
    """Why the set leaves the QBot 2e limits from the corners of the ±0.5 m, ±1 rad box
    (:func:`baselines.studies.wmr_limits_study` over ``duration`` s), or None inside them."""
    from baselines.experiments import QBOT_LIMITS
    from baselines.studies import wmr_limits_study

    m = wmr_limits_study(duration=duration, policy_factory=_policy_factory(law, params, tau))
    if m["within_qbot_limits"]:
        return None
    pre = "peak_applied_" if "peak_applied_linear_accel_m_s2" in m else "peak_"
    q = QBOT_LIMITS
    why = [f"{what} {m[key]:.3g} > {q[lim]:g} {unit}" for what, key, lim, unit in (
        ("|u1|", pre + "angular_accel_rad_s2", "angular_accel", "rad/s²"),
        ("|u2|", pre + "linear_accel_m_s2", "linear_accel", "m/s²"),
        ("|v|", "peak_speed_m_s", "speed", "m/s")) if m[key] > q[lim]]
    if m["clipped_teams"]:
        why.append(f"command clipped in {m['clipped_teams']} of {m['teams']} teams")
    return "QBot limits from the box corners: " + ", ".join(why)


def evaluate(law: str, params, tau: float, env_kwargs: Mapping[str, Any], seeds: Sequence[int]) -> Dict[str, Any]:
    """Mean comparison cost (and the other metrics) of one parameter set on one batch of
    seeds, and the per-episode :func:`limit_share` (``limit_share``)."""
    r = rollout(_policy_factory(law, params, tau), env_kwargs, list(seeds), trajectory_team=None)
    rows = episode_metrics(r)
    return {"summary": summarize(rows), "costs": [float(x["cost"]) for x in rows],
            "limit_share": [float(x) for x in limit_share(r["u"])]}


# --------------------------------------------------------------------------- storage
def study_name(law: str, scenario: str) -> str:
    return f"wmr-{law}-{scenario}"


def storage_url(storage: Optional[str], out: Path) -> str:
    """``storage`` or the default ``sqlite:///<out>/study.db``."""
    if storage:
        return str(storage)
    return "sqlite:///" + os.fspath(Path(out).absolute() / "study.db")


def _storage(url: str, attempts: int = 6):
    """The RDB storage; workers starting together on a new database race to create its
    schema (the loser sees an integrity error), so opening is retried with a back-off."""
    import optuna

    kw: Dict[str, Any] = {}
    if url.startswith("sqlite"):
        kw["engine_kwargs"] = {"connect_args": {"timeout": 60}}  # several workers on one file
    for k in range(attempts):
        try:
            return optuna.storages.RDBStorage(url, **kw)
        except Exception as e:  # sqlalchemy's IntegrityError / OperationalError of the schema race
            if k == attempts - 1 or type(e).__name__ not in ("IntegrityError", "OperationalError"):
                raise
            time.sleep(0.2 * (k + 1) + 0.1 * np.random.default_rng().random())


def suggest_sample(trial, space: Mapping[str, Mapping[str, Any]]) -> Dict[str, Any]:
    """One sample of ``space`` from an Optuna trial (``input_filter_tau`` only with the filter on)."""
    out = {}
    for name, d in space.items():
        if name == "input_filter_tau" and not out.get("use_input_filter", True):
            continue  # conditional: only sampled with the filter on
        if d["type"] == "categorical":
            out[name] = trial.suggest_categorical(name, list(d["choices"]))
        else:
            out[name] = trial.suggest_float(name, float(d["low"]), float(d["high"]), log=bool(d.get("log", False)))
    return out


# --------------------------------------------------------------------------- the command
def tune(law: str = "fixed-time", scenario: str = "ideal", trials: int = 60, seeds: int = 8,
         seed_base: int = EVAL_SEED_BASE, eval_seeds: int = 20, eval_seed_base: int = HELDOUT_SEED_BASE,
         out="out/tune", storage: Optional[str] = None, sampler_seed: int = 0, preset_dir=None,
         overwrite: bool = False, progress: bool = True, steps: Optional[int] = None,
         warm_start: bool = True, limits: bool = True, task: Optional[str] = None) -> Dict[str, Any]:
    """Run ``trials`` trials of this worker on the study of (law, scenario); returns the
    document written to ``out/tune.json`` (over ALL trials of the study, every worker's).

    ``task`` (``--task``): tune on a WMR task of ftform-bench v1 instead of a scenario, with
    the task's env options and horizon (its obstacles, links, leader access, actuators);
    the preset is then named after the task (``<preset_dir>/<task>.json``, loadable as
    ``params="tuned:<task>"``), and ``scenario`` is ignored.

    ``steps`` shortens the episodes (tests); ``eval_seeds = 0`` skips the evaluation;
    ``limits=False`` (``--no-limits``) tunes without the QBot-limit constraints, as the
    committed fixed-time and linear presets were tuned (``scripts/tune_baselines.sh``)."""
    import optuna

    if law not in LAWS:
        raise UsageError(f"--law must be one of {LAWS}, got {law!r}")
    sel = [int(seed_base) + i for i in range(int(seeds))]
    ev = [int(eval_seed_base) + i for i in range(int(eval_seeds))]
    overlap = sorted(set(sel) & set(ev))
    if overlap:
        raise UsageError(f"--seed-base/--seeds and --eval-seed-base/--eval-seeds overlap ({len(overlap)} seeds, "
                         f"first {overlap[0]}): the selection seeds must be disjoint from the evaluation seeds")
    out = Path(out)
    run = RunDir(out, TUNE_RESULTS, "tune", overwrite=overwrite)
    run.check()
    pdir = Path(preset_dir) if preset_dir is not None else None
    if task is not None:
        scenario = task
    if pdir is not None:
        _check_preset_slot(pdir, scenario, law, overwrite)
    env_kwargs = task_env_kwargs(task) if task is not None else make_env_kwargs(scenario, MODEL)
    if steps is not None:
        env_kwargs["max_cycles"] = int(steps)
    space = search_space(law)
    from .common import make_core

    try:
        cfg = make_core(env_kwargs, 1).config
    except ValueError as e:  # e.g. --steps shorter than a task's obstacle window
        raise UsageError(f"--task/--scenario/--steps: the env refuses these options: {e}") from None
    corner_s = cfg.max_cycles * cfg.dt  # the box-corner check runs as long as the episodes
    if not storage:
        out.mkdir(parents=True, exist_ok=True)  # the default SQLite file lives there
    url = storage_url(storage, out)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=int(sampler_seed), constant_liar=True)
    try:
        rdb = _storage(url)
    except Exception as e:  # an unusable URL, a missing database driver, an unreachable server
        raise UsageError(f"--storage {url}: cannot open the Optuna storage ({type(e).__name__}: {e})") from None
    if overwrite and not storage:  # the default local study is replaced with the results; a shared one never
        try:
            optuna.delete_study(study_name=study_name(law, scenario), storage=rdb)
        except KeyError:
            pass
    try:  # the worker that creates the study enqueues the warm start, exactly once
        study = optuna.create_study(study_name=study_name(law, scenario), storage=rdb, direction="minimize",
                                    sampler=sampler)
        created = True
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=study_name(law, scenario), storage=rdb, sampler=sampler)
        created = False
        for key, mine in (("search_space", space), ("selection_seeds", sel), ("qbot_limits", bool(limits))):
            theirs = study.user_attrs.get(key)  # None while the creator has not written it yet
            if theirs is not None and json.loads(json.dumps(theirs)) != json.loads(json.dumps(mine)):
                raise UsageError(f"--storage: study {study.study_name} exists with another {key.replace('_', ' ')}; "
                                 "every worker of a shared study must use the same options")
    if created:
        study.set_user_attr("search_space", space)
        study.set_user_attr("selection_seeds", sel)
        study.set_user_attr("qbot_limits", bool(limits))
        study.set_user_attr("env_kwargs", env_kwargs)
        if warm_start:
            study.enqueue_trial(default_sample(law), user_attrs={"warm_start": "default"})
            study.enqueue_trial(_smooth_sample(law), user_attrs={"warm_start": "smoothed default"})
            if task is not None:  # a task starts from the law's scenario presets too
                for scen, sample in scenario_preset_samples(law, space):
                    study.enqueue_trial(sample, user_attrs={"warm_start": f"preset {scen}"})

    def objective(trial):
        sample = suggest_sample(trial, space)
        try:
            params, tau = params_from_sample(sample, law)
            factory = _policy_factory(law, params, tau)
            from agents.common import core_env, make_core

            factory(core_env(make_core(env_kwargs, 1)))  # constructor checks: observer bound, turning rate
        except (ValueError, TypeError) as e:
            trial.set_user_attr("pruned", "infeasible")
            trial.set_user_attr("reason", str(e)[:300])
            raise optuna.TrialPruned(str(e)) from None
        try:
            why = limits_violation(law, params, tau, duration=corner_s) if limits else None
            res = None if why else evaluate(law, params, tau, env_kwargs, sel)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as e:
            trial.set_user_attr("pruned", "failed")
            trial.set_user_attr("reason", str(e)[:300])
            raise optuna.TrialPruned(str(e)) from None
        if res is not None:
            share = float(np.mean(res["limit_share"]))
            trial.set_user_attr("limit_share", share)
            if limits and share > LIMIT_SHARE_MAX:
                why = (f"at a QBot acceleration limit on {100 * share:.2g} % of the steps (more than "
                       f"{100 * LIMIT_SHARE_MAX:g} %)")
        if why:
            trial.set_user_attr("pruned", "infeasible")
            trial.set_user_attr("reason", why[:300])
            raise optuna.TrialPruned(why)
        s = res["summary"]
        for k in ("iae", "energy", "chattering", "residual_error_m", "diverged", "cost_applied"):
            if k in s:
                trial.set_user_attr(k, s[k]["mean"])
        J = s["cost"]["mean"]
        if not math.isfinite(J):
            trial.set_user_attr("pruned", "failed")
            trial.set_user_attr("reason", "non-finite cost")
            raise optuna.TrialPruned("non-finite cost")
        return J

    t0 = time.perf_counter()
    study.optimize(objective, n_trials=int(trials), show_progress_bar=bool(progress), gc_after_trial=False,
                   catch=())
    wall = time.perf_counter() - t0
    doc = _summarise(study, law, scenario, space, sel, env_kwargs, url, wall, limits)
    if doc["best"] is None:
        raise RuntimeError(f"no trial of study {study.study_name} completed ({doc['trials']})")
    best_params, best_tau = params_from_sample(doc["best"]["sample"], law)
    if ev:
        ev_kwargs = task_env_kwargs(task) if task is not None else make_env_kwargs(scenario, MODEL)
        if steps is not None:
            ev_kwargs["max_cycles"] = int(steps)
        d = evaluate(law, default_params(law), 0.0, ev_kwargs, ev)
        b = evaluate(law, best_params, best_tau, ev_kwargs, ev)
        diff = np.asarray(b["costs"]) - np.asarray(d["costs"])
        from .metrics import t_interval

        mean, hw = t_interval(diff)
        doc["evaluation"] = {"seeds": [ev[0], ev[-1]], "n": len(ev), "default": _brief(d["summary"]),
                             "tuned": _brief(b["summary"]), "paired_delta_cost": {"mean": mean, "ci95": hw}}
    doc["preset"] = {"params": params_to_dict(law, best_params), "input_filter_tau": best_tau}
    with run as stage:
        write_json(stage / "tune.json", doc)
        write_text(stage / "tune.md", markdown(doc) + "\n")
    if pdir is not None:
        doc["preset_file"] = os.fspath(write_preset(pdir, doc, overwrite=overwrite))
    return doc


def scenario_preset_samples(law: str, space: Mapping[str, Any]):
    """``[(scenario, sample)]`` of the committed scenario presets of ``law`` whose study
    recorded its best sample in this search space (the warm starts of a task's study)."""
    from baselines.presets import PRESET_DIR, load_preset

    out = []
    for scen in ("ideal", "qbot_realistic"):
        try:
            entry = load_preset(scen, law, PRESET_DIR)
        except Exception:  # noqa: BLE001 - no such preset: nothing to start from
            continue
        sample = (entry.get("best") or {}).get("sample")
        if isinstance(sample, dict) and set(sample) == set(space):
            out.append((scen, dict(sample)))
    return out


#: The robot model the search runs on: its laws' parameter sets (``WMRParams``, the tracking
#: gains) and its QBot 2e limit checks are what ``ftform tune`` searches and applies; a model
#: is refused unless it is this one (``Capabilities.tuned_presets`` says which have presets).
MODEL = DEFAULT_MODEL


def tune_tasks() -> Tuple[str, ...]:
    """The ids ``--task`` accepts: the tasks of ftform-bench v1 on :data:`MODEL`."""
    from ftform_env.benchmarks import draft_tasks

    return tuple(rec[0] for rec in draft_tasks("v1") if rec[1] == MODEL)


def task_env_kwargs(task: str) -> Dict[str, Any]:
    """The env options (with ``max_cycles``) of the v1 task ``task`` on :data:`MODEL`."""
    from ftform_env.benchmarks import draft_tasks

    for tid, fam, _desc, kw, _seeds, _sel in draft_tasks("v1"):
        if tid == task and fam == MODEL:
            return dict(kw)
    raise UsageError(f"--task must be one of {', '.join(tune_tasks())} (the WMR tasks of ftform-bench v1), got {task!r}")


def _brief(s: Mapping[str, Mapping[str, float]]) -> Dict[str, Dict[str, float]]:
    keys = ("cost", "iae", "energy", "chattering", "residual_error_m", "diverged", "cost_applied")
    return {k: {"mean": s[k]["mean"], "ci95": s[k]["ci95"]} for k in keys if k in s}


def _summarise(study, law, scenario, space, sel, env_kwargs, url, wall, limits: bool = True) -> Dict[str, Any]:
    import optuna

    TS = optuna.trial.TrialState
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TS.COMPLETE]
    pruned = [t for t in trials if t.state == TS.PRUNED]
    counts = {"total": len(trials), "complete": len(complete),
              "pruned_infeasible": sum(t.user_attrs.get("pruned") == "infeasible" for t in pruned),
              "pruned_failed": sum(t.user_attrs.get("pruned") == "failed" for t in pruned),
              "fail": sum(t.state == TS.FAIL for t in trials), "running": sum(t.state == TS.RUNNING for t in trials)}
    reasons: Dict[str, int] = {}
    for t in pruned:
        r = str(t.user_attrs.get("reason", "")).split(";")[0].split(" (")[0][:120]
        reasons[r] = reasons.get(r, 0) + 1
    durations = [t.duration.total_seconds() for t in trials if t.duration is not None]
    best = None
    if complete:
        bt = min(complete, key=lambda t: t.value)
        default_t = next((t for t in complete if t.user_attrs.get("warm_start") == "default"), None)
        best = {"number": bt.number, "value": bt.value, "sample": dict(bt.params),
                "metrics": {k: v for k, v in bt.user_attrs.items() if k not in ("warm_start",)},
                "default_value": default_t.value if default_t is not None else None}
    return {
        "law": law, "scenario": scenario, "study_name": study.study_name,
        "storage": url if url.startswith("sqlite") else url.split("@")[-1],  # no credentials in results
        "objective": "mean comparison cost J (agents.metrics.comparison_cost) over the selection seeds, one batch",
        "constraints": ({"box_corners": "inside the QBot 2e limits (baselines.experiments.QBOT_LIMITS) from the 512 "
                                        "corners of the ±0.5 m, ±1 rad box (baselines.studies.wmr_limits_study)",
                         "limit_share_max": LIMIT_SHARE_MAX} if limits else
                        {"qbot_limits": "none (--no-limits): infeasible only what the params classes refuse"}),
        "search_space": space, "selection_seeds": [sel[0], sel[-1]], "n_selection_seeds": len(sel),
        "env_kwargs": env_kwargs, "trials": counts, "pruned_reasons": reasons,
        "wall_time_s_this_worker": wall, "trial_time_s_sum": float(sum(durations)),
        "best": best, "versions": versions(),
    }


def _check_preset_slot(pdir: Path, scenario: str, law: str, overwrite: bool) -> None:
    from baselines.presets import preset_path

    p = preset_path(scenario, pdir)
    if p.exists():
        try:
            doc = json.loads(p.read_text())
        except ValueError as e:
            raise UsageError(f"--preset-dir: {p} is not valid JSON ({e}); not replacing it") from None
        if law in doc.get("laws", {}) and not overwrite:
            raise UsageError(f"--preset-dir: {p} already holds a {law!r} preset; pass --overwrite to replace it")


def write_preset(pdir, doc: Mapping[str, Any], overwrite: bool = False) -> Path:
    """Merge the tuned entry of ``doc`` (a :func:`tune` document) into ``<pdir>/<scenario>.json``."""
    from baselines.presets import preset_path

    pdir = Path(pdir)
    pdir.mkdir(parents=True, exist_ok=True)
    _check_preset_slot(pdir, doc["scenario"], doc["law"], overwrite)
    p = preset_path(doc["scenario"], pdir)
    base = json.loads(p.read_text()) if p.exists() else {"scenario": doc["scenario"], "laws": {}}
    entry = {k: doc[k] for k in ("study_name", "objective", "search_space", "selection_seeds", "n_selection_seeds",
                                 "trials", "pruned_reasons", "wall_time_s_this_worker", "trial_time_s_sum", "env_kwargs")}
    entry.update(doc["preset"])
    entry["best"] = {k: doc["best"][k] for k in ("number", "value", "default_value", "sample")}
    if "evaluation" in doc:
        entry["evaluation"] = doc["evaluation"]
    entry["versions"] = doc["versions"]
    base["laws"][doc["law"]] = entry
    write_text(p, dumps_strict(base, indent=1) + "\n")
    return p


def markdown(doc: Mapping[str, Any]) -> str:
    c = doc["trials"]
    b = doc["best"]
    lines = [f"Tuning of the {doc['law']} WMR baseline, scenario `{doc['scenario']}` (study `{doc['study_name']}`).", "",
             f"- trials: {c['total']} ({c['complete']} complete, {c['pruned_infeasible']} pruned infeasible, "
             f"{c['pruned_failed']} pruned failed); wall time of this worker {doc['wall_time_s_this_worker']:.0f} s",
             f"- selection seeds {doc['selection_seeds'][0]} … {doc['selection_seeds'][1]} "
             f"({doc['n_selection_seeds']}); objective: {doc['objective']}",
             f"- best trial #{b['number']}: J = {b['value']:.4g} on the selection seeds"
             + (f" (default set: {b['default_value']:.4g})" if b.get("default_value") is not None else ""),
             f"- input filter τ = {doc['preset']['input_filter_tau']:.4g} s"]
    if "evaluation" in doc:
        e = doc["evaluation"]
        d, t, dj = e["default"]["cost"], e["tuned"]["cost"], e["paired_delta_cost"]
        lines.append(f"- evaluation seeds {e['seeds'][0]} … {e['seeds'][1]} ({e['n']}): default J = {d['mean']:.4g} ± "
                     f"{d['ci95']:.2g}, tuned J = {t['mean']:.4g} ± {t['ci95']:.2g}, paired ΔJ = {dj['mean']:+.4g} ± "
                     f"{dj['ci95']:.2g} (95 % t-interval)")
    lines += ["", "Best sample: `" + json.dumps(b["sample"], sort_keys=True) + "`"]
    return "\n".join(lines)
