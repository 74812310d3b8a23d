"""Leader access and leader-age compensation of the WMR fixed-time law, measured.

    python scripts/leader_access_study.py [--out docs/results/leader_access] [--seeds 10] [--overwrite]
    python scripts/leader_access_study.py --sections limits --overwrite   # one section, merged into the JSON

Writes ``leader_access.json`` (every number) and ``leader_access.md`` (the tables of
docs/results.md) to ``--out``.  Sections:

1. ``delay``: the broadcast law (default gains, paper set-up, ideal otherwise) with a
   fixed leader-link delay of 0, 1, 3, 10 steps, without and with ``leader_prediction``:
   settling (1 cm), the position residual and the heading residual max |θ_i − θ0| over
   the last 5 s of 30 s.
2. ``delay_cost``: J (agents.metrics) of the tuned law under qbot_realistic on held-out
   seeds with the leader link ideal, as qbot_realistic has it (1–3 steps, loss) and with
   a fixed 300 ms (30 steps), without and with ``leader_prediction``.
3. ``topologies``: the broadcast law under broadcast access vs the distributed law under
   ``leader_access="pinned"`` on the paper graph, a ring of 6, a chain of 6 and a random
   digraph of 12 (mean in-degree 2), ideal and qbot_realistic.
4. ``depth``: J under pinned access on 6 followers with graph depth 2 (star), 3 (tree),
   6 (chain) and the ring of 6 (circle reference, ideal and qbot_realistic; the varying
   reference, ideal, where the leader model's prediction is not exact).
5. ``links``: the 12-robot random digraph under pinned access with 1–3-step delays and
   5 % loss on every link (the leader link included).
6. ``scales``: settling time vs initial position-error scale 1 … 1e6 under pinned access
   (WMR, paper graph; HMAS m = 2, 3 as ``ftform fixed-time``).
7. ``limits``: the 512-corner QBot 2e limit check (``baselines.studies.wmr_limits_study``,
   30 s) in every WMR mode with its default gains (``WMRParams.coupled()`` in jacobi and
   centralized), the coupled closures with ``WMRParams.default()`` beside them, and the
   linear law.
8. ``observer``: the WMR ``mode="observer"`` (fixed-time distributed leader observer)
   under pinned access: against the broadcast law on the teams of 3., on the graphs of
   4., on the lossy 12-robot team of 5., over the scales of 6. and from the 512 corners
   of 7. (pinned and broadcast access); and on the graphs of 4. from a common wrong prior
   (``initial_estimate="zero"``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from agents.common import HELDOUT_SEED_BASE
from agents.metrics import episode_metrics, rollout, summarize
from baselines.experiments import PAPER_SETUP
from baselines.leader_observer import LeaderObserverParams
from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy
from ftform_env.topology import Topology

RELAY = FixedTimeWMRPolicy.RELAY_MESSAGE_DIM
DT = 0.01


def _summary(factory, env_kwargs, seeds, steps=None):
    rows = episode_metrics(rollout(factory, env_kwargs, seeds, steps=steps, trajectory_team=None))
    s = summarize(rows)
    keep = ("cost", "iae", "settling_time_s", "settled", "residual_error_m", "diverged")
    out = {k: s[k]["mean"] for k in keep}
    out["cost_ci95"] = s["cost"]["ci95"]
    out["settling_time_max_s"] = max(r["settling_time_s"] for r in rows)
    out["residual_max_m"] = max(r["residual_error_m"] for r in rows)
    out["cost_per_seed"] = [r["cost"] for r in rows]
    return out


def _law(mode=None, params=None, leader_prediction=None, observer_params=None):
    def make(env):
        return FixedTimeWMRPolicy(env, mode=mode, params=params, leader_prediction=leader_prediction,
                                  observer_params=observer_params)
    return make


# --------------------------------------------------------------------------- 1. delay
def _heading_run(env_kwargs, factory, seeds, duration=30.0, window=5.0):
    """Max position and heading error over the last ``window`` s, and the settling time
    (last time any |P_i| > 1 cm or |θ_i − θ0| > 0.01 rad), per seed."""
    from agents.common import core_env, make_core
    from ftform_env.simulation import spawn_streams

    T = int(round(duration / DT))
    core = make_core(dict(env_kwargs, max_cycles=T), len(seeds))
    core.reset(None, [spawn_streams(s) for s in seeds])
    policy = factory(core_env(core))
    policy.reset()
    obs = core.observe()
    pos = np.zeros((T + 1, len(seeds)))
    head = np.zeros((T + 1, len(seeds)))

    def rec(k):
        fe = core.formation_error()
        pos[k] = np.linalg.norm(fe[..., :2], axis=-1).max(axis=1)
        head[k] = np.abs(fe[..., 2]).max(axis=1)

    rec(0)
    for k in range(T):
        obs, _, term, _, _ = core.step(policy.act(obs.astype(np.float64)))
        rec(k + 1)
        if term.any():
            raise RuntimeError("a team diverged")
    late = slice(T + 1 - int(round(window / DT)), None)
    bad = (pos > 0.01) | (head > 0.01)
    settle = [float((np.flatnonzero(bad[:, b])[-1] + 1) * DT) if bad[:, b].any() else 0.0 for b in range(len(seeds))]
    return {"position_residual_m": float(pos[late].max()), "heading_residual_rad": float(head[late].max()),
            "settled": bool(not bad[late].any()), "settling_time_max_s": float(max(settle))}


def delay_study(seeds):
    out = []
    for d in (0, 1, 3, 10):
        kw = dict(PAPER_SETUP, leader_link=dict(delay=d, max_delay=d))
        for lp in (False, True):
            r = _heading_run(kw, _law("broadcast", None, lp), seeds)
            out.append(dict(delay_steps=d, leader_prediction=lp, **r))
            print(f"  delay {d:2d} prediction {lp!s:5}: {r}", flush=True)
    return out


def delay_cost_study(seeds):
    out = []
    cases = (("ideal leader link", dict(leader_link=dict())), ("qbot_realistic leader link (1-3 steps, loss)", {}),
             ("300 ms (30 steps)", dict(leader_link=dict(delay=30, max_delay=30))))
    for name, extra in cases:
        kw = dict(PAPER_SETUP, scenario="qbot_realistic", max_cycles=2000, **extra)
        for lp in (False, True):
            s = _summary(_law("broadcast", "tuned", lp), kw, seeds)
            out.append(dict(leader_link=name, leader_prediction=lp, **s))
            print(f"  {name:45s} prediction {lp!s:5}: J {s['cost']:.4f}", flush=True)
    return out


# --------------------------------------------------------------------------- 3./4. graphs
TEAMS = {
    "paper graph (3)": dict(topology="paper", formation="triangle"),
    "ring of 6": dict(topology="ring", n_followers=6, formation="polygon"),
    "chain of 6": dict(topology="chain", n_followers=6, formation="polygon"),
    "random digraph of 12": dict(topology="random", n_followers=12, graph_seed=3, formation="polygon",
                                 formation_scale=0.6),
}


def _pinned(kw):
    return dict(kw, leader_access="pinned", message_dim=RELAY)


def topology_study(seeds):
    out = []
    for scen in ("ideal", "qbot_realistic"):
        for name, team in TEAMS.items():
            base = dict(PAPER_SETUP, scenario=scen, max_cycles=2000, **team)
            b = _summary(_law("broadcast"), dict(base, message_dim=0), seeds)
            d = _summary(_law("distributed"), _pinned(base), seeds)
            row = dict(scenario=scen, team=name, broadcast=b, distributed=d,
                       settling_ratio=d["settling_time_s"] / b["settling_time_s"],
                       residual_ratio=d["residual_error_m"] / b["residual_error_m"])
            out.append(row)
            print(f"  {scen:14s} {name:22s} settle {b['settling_time_s']:.2f}/{d['settling_time_s']:.2f} s "
                  f"residual {b['residual_error_m']:.2e}/{d['residual_error_m']:.2e} J {b['cost']:.4f}/{d['cost']:.4f}",
                  flush=True)
    return out


def _depth_teams():
    n = 6
    return {
        "star (depth 2)": (Topology.from_edges(n, [(0, k) for k in range(1, n)], pinned=[0]), 2),
        "tree (depth 3)": (Topology.from_edges(n, [(0, 1), (0, 2), (1, 3), (1, 4), (2, 5)], pinned=[0]), 3),
        "chain (depth 6)": (Topology.chain(n), 6),
        "ring (depth 6)": (Topology.ring(n), 6),
    }


def depth_study(seeds):
    out = []
    for scen, ref in (("ideal", "circle"), ("qbot_realistic", "circle"), ("ideal", "varying")):
        for name, (topo, depth) in _depth_teams().items():
            kw = _pinned(dict(PAPER_SETUP, scenario=scen, max_cycles=2000, topology=topo, formation="polygon",
                              reference=ref))
            s = _summary(_law("distributed"), kw, seeds)
            out.append(dict(scenario=scen, reference=ref, graph=name, depth=depth, **s))
            print(f"  {scen:14s} {ref:8s} {name:16s} J {s['cost']:.4f} settle {s['settling_time_s']:.2f}", flush=True)
    return out


def links_study(seeds):
    kw = _pinned(dict(PAPER_SETUP, max_cycles=2000, **TEAMS["random digraph of 12"],
                      links=dict(delay=1, max_delay=3, loss=0.05)))
    s = _summary(_law("distributed"), kw, seeds)
    print(f"  12 robots, 1-3 steps, 5 % loss, pinned: settled {s['settled']:.2f}, settle max {s['settling_time_max_s']:.2f}",
          flush=True)
    return s


# --------------------------------------------------------------------------- 6. scales
def _wmr_scale_run(scale, seed=0, duration=40.0, pinned=True, mode=None):
    """Paper team (under pinned access: the distributed law; else the broadcast law),
    every follower's position error of size ``scale`` (random directions), heading error
    ±0.5 rad, at rest; the settling time (1 cm)."""
    from agents.common import core_env, make_core
    from ftform_env.simulation import spawn_streams

    T = int(round(duration / DT))
    kw = dict(PAPER_SETUP, max_cycles=T, max_angular_accel=1e12, max_linear_accel=1e12,
              divergence_radius=1e15, message_bound=1e15)
    kw = _pinned(kw) if pinned else kw
    core = make_core(kw, 1)
    rng = np.random.default_rng(seed)
    x0, y0, th0 = core.reference.start_pose
    n = core.n
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.zeros((n, 5))
    s[:, 0] = x0 + core.offsets[:, 0] + scale * np.cos(phi)
    s[:, 1] = y0 + core.offsets[:, 1] + scale * np.sin(phi)
    s[:, 2] = th0 + rng.uniform(-0.5, 0.5, n)
    core.reset(None, [spawn_streams(seed)], [s])
    if mode is None:
        mode = "distributed" if pinned else "broadcast"
    policy = FixedTimeWMRPolicy(core_env(core), mode=mode)
    policy.reset()
    obs = core.observe()
    err = np.zeros(T + 1)
    err[0] = np.linalg.norm(core.formation_error()[0, :, :2], axis=-1).max()
    for k in range(T):
        obs, _, term, _, _ = core.step(policy.act(obs.astype(np.float64)))
        err[k + 1] = np.linalg.norm(core.formation_error()[0, :, :2], axis=-1).max()
        if term.any():
            return float("inf")
    above = np.flatnonzero(err > 0.01)
    if above.size and above[-1] == T:
        return float("inf")
    return float((above[-1] + 1) * DT) if above.size else 0.0


def scale_study():
    scales = [10.0 ** k for k in range(7)]
    out = {}
    for key, pinned in (("wmr", True), ("wmr_broadcast", False)):
        wmr = []
        for sc in scales:
            ts = _wmr_scale_run(sc, pinned=pinned)
            wmr.append(dict(scale=sc, settling_time_s=ts))
            print(f"  WMR {key} scale {sc:.0e}: {ts:.2f} s", flush=True)
        fin = [r["settling_time_s"] for r in wmr if math.isfinite(r["settling_time_s"])]
        out[key] = {"rows": wmr, "all_settle": len(fin) == len(wmr),
                    "max_over_min": (max(fin) / min(fin)) if fin and min(fin) > 0 else float("inf")}
    # HMAS: the study of ``ftform fixed-time --leader-access pinned``
    from baselines.studies import hmas_scale_run

    for m in (2, 3):
        rows = []
        for sc in scales:
            r = hmas_scale_run(FixedTimeHMASPolicy, m, sc, duration=40.0, leader_access="pinned")
            rows.append(dict(scale=sc, settling_time_s=float(r["settling_time_s"])))
            print(f"  HMAS m={m} pinned relay scale {sc:.0e}: {r['settling_time_s']:.2f} s", flush=True)
        fin = [r["settling_time_s"] for r in rows if math.isfinite(r["settling_time_s"])]
        out[f"hmas_m{m}"] = {"rows": rows, "all_settle": len(fin) == len(rows),
                             "max_over_min": (max(fin) / min(fin)) if fin and min(fin) > 0 else float("inf")}
    return out


# --------------------------------------------------------------------------- 7. limits
#: the limits study's horizon [s]: the coupled closures' defaults settle from every corner
#: by 22.1 s (the laws on H = I by 16.3 s; the peaks come in the first 3 s)
LIMITS_DURATION = 30.0


def limits_study():
    from baselines.params import WMRParams
    from baselines.policies import LinearConsensusWMRPolicy
    from baselines.studies import wmr_limits_study

    keys = ("peak_angular_accel_rad_s2", "peak_linear_accel_m_s2", "peak_speed_m_s", "within_qbot_limits",
            "settled_teams", "settling_time_max_s")
    rows = [("broadcast", "broadcast", None, "fixed-time", None), ("distributed, pinned access", "distributed",
                                                                   dict(leader_access="pinned"), "fixed-time", None),
            ("distributed, broadcast access", "distributed", None, "fixed-time", None),
            ("jacobi", "jacobi", None, "fixed-time", None), ("centralized", "centralized", None, "fixed-time", None),
            ("jacobi", "jacobi", None, "fixed-time", "default"),
            ("centralized", "centralized", None, "fixed-time", "default"),
            ("jacobi, linear law", "jacobi", None, "linear", None),
            ("centralized, linear law", "centralized", None, "linear", None),
            ("jacobi, linear law", "jacobi", None, "linear", "default")]
    out = []
    for label, mode, extra, law, gains in rows:
        # gains None: the mode's defaults (WMRParams.for_mode); "default": WMRParams.default()
        params = WMRParams.default() if gains == "default" else None
        cls = LinearConsensusWMRPolicy if law == "linear" else FixedTimeWMRPolicy
        r = wmr_limits_study(mode=mode, env_options=extra, duration=LIMITS_DURATION,
                             policy_factory=lambda e, cls=cls, mode=mode, params=params: cls(e, params=params, mode=mode))
        name = ("WMRParams.default()" if gains == "default"
                else f"WMRParams.{'coupled' if WMRParams.for_mode(mode) == WMRParams.coupled() else 'default'}() (mode default)")
        row = dict(mode=label, gains=name, duration_s=LIMITS_DURATION, **{k: r[k] for k in keys})
        out.append(row)
        print(f"  limits {label:30s}: {row}", flush=True)
    return out


# --------------------------------------------------------------------------- 8. observer
def observer_study(seeds):
    """Sections 3.-7. for ``mode="observer"`` (the same teams, seeds and checks)."""
    from baselines.studies import wmr_limits_study

    out = {"topologies": [], "depth": []}
    for scen in ("ideal", "qbot_realistic"):
        for name, team in TEAMS.items():
            base = dict(PAPER_SETUP, scenario=scen, max_cycles=2000, **team)
            b = _summary(_law("broadcast"), dict(base, message_dim=0), seeds)
            o = _summary(_law("observer"), _pinned(base), seeds)
            out["topologies"].append(dict(scenario=scen, team=name, broadcast=b, observer=o,
                                          settling_ratio=o["settling_time_s"] / b["settling_time_s"],
                                          residual_ratio=o["residual_error_m"] / b["residual_error_m"]))
            print(f"  observer {scen:14s} {name:22s} settle {b['settling_time_s']:.2f}/{o['settling_time_s']:.2f} s "
                  f"residual {b['residual_error_m']:.2e}/{o['residual_error_m']:.2e} J {b['cost']:.4f}/{o['cost']:.4f}",
                  flush=True)
    for scen, ref in (("ideal", "circle"), ("qbot_realistic", "circle"), ("ideal", "varying")):
        for name, (topo, depth) in _depth_teams().items():
            kw = _pinned(dict(PAPER_SETUP, scenario=scen, max_cycles=2000, topology=topo, formation="polygon",
                              reference=ref))
            s = _summary(_law("observer"), kw, seeds)
            out["depth"].append(dict(scenario=scen, reference=ref, graph=name, depth=depth, **s))
            print(f"  observer {scen:14s} {ref:8s} {name:16s} J {s['cost']:.4f} settle {s['settling_time_s']:.2f}",
                  flush=True)
    kw = _pinned(dict(PAPER_SETUP, max_cycles=2000, **TEAMS["random digraph of 12"],
                      links=dict(delay=1, max_delay=3, loss=0.05)))
    out["links"] = _summary(_law("observer"), kw, seeds)
    print(f"  observer links: settled {out['links']['settled']:.2f}, settle max {out['links']['settling_time_max_s']:.2f}",
          flush=True)
    rows = []
    for sc in [10.0 ** k for k in range(7)]:
        ts = _wmr_scale_run(sc, mode="observer")
        rows.append(dict(scale=sc, settling_time_s=ts))
        print(f"  observer scale {sc:.0e}: {ts:.2f} s", flush=True)
    fin = [r["settling_time_s"] for r in rows if math.isfinite(r["settling_time_s"])]
    out["scales"] = {"rows": rows, "all_settle": len(fin) == len(rows),
                     "max_over_min": (max(fin) / min(fin)) if fin and min(fin) > 0 else float("inf")}
    # the same observer from a common wrong prior: every follower without the packet starts
    # at the world origin (initial_estimate="zero")
    zero = LeaderObserverParams(initial_estimate="zero")
    out["zero_init"] = []
    for name, (topo, depth) in _depth_teams().items():
        base = dict(PAPER_SETUP, max_cycles=2000, topology=topo, formation="polygon")
        b = _summary(_law("broadcast"), dict(base, message_dim=0), seeds)
        o = _summary(_law("observer", observer_params=zero), _pinned(base), seeds)
        out["zero_init"].append(dict(graph=name, depth=depth, broadcast=b, observer=o,
                                     settling_ratio=o["settling_time_s"] / b["settling_time_s"],
                                     residual_ratio=o["residual_error_m"] / b["residual_error_m"]))
        print(f"  observer zero init {name:16s} J {o['cost']:.4f} settle {o['settling_time_s']:.2f}", flush=True)
    keys = ("peak_angular_accel_rad_s2", "peak_linear_accel_m_s2", "peak_speed_m_s", "within_qbot_limits",
            "settled_teams", "settling_time_max_s")
    out["limits"] = []
    for label, extra, op in (("observer, pinned access", dict(leader_access="pinned"), None),
                             ("observer, broadcast access", dict(message_dim=RELAY), None),
                             ("observer, pinned access, initial_estimate='zero'", dict(leader_access="pinned"), zero)):
        if op is None:
            r = wmr_limits_study(mode="observer", env_options=extra)
        else:
            r = wmr_limits_study(policy_factory=_law("observer", observer_params=op), env_options=extra)
        out["limits"].append(dict(mode=label, **{k: r[k] for k in keys}))
        print(f"  limits {label:30s}: {out['limits'][-1]}", flush=True)
    return out


def _topology_md(title, rows, law) -> list:
    """The table of a law under pinned access against the broadcast law on the same teams."""
    L = ["", f"## Pinned access: {title}", "",
         f"| scenario | team | settling broadcast / {law} [s] | ratio | residual broadcast / {law} [m] | ratio "
         f"| J broadcast / {law} | settled ({law}) |",
         "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b, d = r["broadcast"], r[law]
        L.append(f"| {r['scenario']} | {r['team']} | {b['settling_time_s']:.2f} / {d['settling_time_s']:.2f} | "
                 f"{r['settling_ratio']:.3f} | {b['residual_error_m']:.2e} / {d['residual_error_m']:.2e} | "
                 f"{r['residual_ratio']:.3f} | {b['cost']:.4f} / {d['cost']:.4f} | {d['settled']:.2f} |")
    return L


def _depth_md(law, rows) -> list:
    """The table of J against the graph's depth under pinned access."""
    L = ["", f"## Graph depth under pinned access (6 followers, {law})", "",
         "| scenario | reference | graph | depth | J (95 % CI) | settling [s] |", "|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['scenario']} | {r.get('reference', 'circle')} | {r['graph']} | {r['depth']} | "
                 f"{r['cost']:.4f} ± {r['cost_ci95']:.4f} | {r['settling_time_s']:.2f} |")
    return L


def _observer_md(o) -> list:
    L = _topology_md("the fixed-time distributed leader observer (`mode=\"observer\"`) vs the broadcast law",
                     o["topologies"], "observer")
    L += _depth_md("observer", o["depth"])
    if "zero_init" in o:
        L += ["", "## Observer from a common wrong prior (`initial_estimate=\"zero\"`), 6 followers, ideal, circle", "",
              "| graph | depth | settling broadcast / observer [s] | ratio | residual ratio | J broadcast / observer |",
              "|---|---|---|---|---|---|"]
        for r in o["zero_init"]:
            b, d = r["broadcast"], r["observer"]
            L.append(f"| {r['graph']} | {r['depth']} | {b['settling_time_s']:.2f} / {d['settling_time_s']:.2f} | "
                     f"{r['settling_ratio']:.3f} | {r['residual_ratio']:.3f} | {b['cost']:.4f} / {d['cost']:.4f} |")
    s = o["links"]
    L += ["", "## Observer, links: 12 robots, pinned access, 1–3-step delays and 5 % loss on every link", "",
          f"settled {s['settled']:.2f} of the seeds, settling mean {s['settling_time_s']:.2f} s, max "
          f"{s['settling_time_max_s']:.2f} s, residual max {s['residual_max_m']:.2e} m, J {s['cost']:.4f}.", "",
          "## Observer, fixed-time: settling [s] vs initial position-error scale (paper graph, pinned access)", "",
          "| law | " + " | ".join(f"1e{k}" for k in range(7)) + " | max/min |", "|---|" + "---|" * 8,
          "| WMR observer, pinned access | " + " | ".join(f"{r['settling_time_s']:.2f}" for r in o["scales"]["rows"])
          + f" | {o['scales']['max_over_min']:.2f} |", "",
          "## Observer, QBot 2e limits from the 512 corners (default gains)", "",
          "| mode | peak u1 [rad/s²] | peak u2 [m/s²] | peak speed [m/s] | within limits | settled teams |",
          "|---|---|---|---|---|---|"]
    for r in o["limits"]:
        L.append(f"| {r['mode']} | {r['peak_angular_accel_rad_s2']:.2f} | {r['peak_linear_accel_m_s2']:.2f} | "
                 f"{r['peak_speed_m_s']:.3f} | {'yes' if r['within_qbot_limits'] else 'no'} | {r['settled_teams']} |")
    return L


# --------------------------------------------------------------------------- output
def _md(res) -> str:
    L = ["# Leader access and leader-age compensation (WMR fixed-time law)", "",
         "`python scripts/leader_access_study.py` (docs/results.md, section *Leader access*).", "",
         "## Leader-link delay, broadcast law (default gains, paper set-up, ideal otherwise, 30 s, "
         f"{res['seeds']['delay']} seeds)", "",
         "| delay [steps] | prediction | settled (last 5 s) | settling max [s] | position residual [m] | heading residual [mrad] |",
         "|---|---|---|---|---|---|"]
    for r in res["delay"]:
        L.append(f"| {r['delay_steps']} | {'on' if r['leader_prediction'] else 'off'} | {'yes' if r['settled'] else 'no'} | "
                 f"{r['settling_time_max_s']:.2f} | {r['position_residual_m']:.2e} | {1e3 * r['heading_residual_rad']:.2f} |")
    L += ["", f"## J of the tuned law under qbot_realistic ({res['seeds']['cost']} held-out seeds)", "",
          "| leader link | prediction | J (95 % CI) | settled |", "|---|---|---|---|"]
    for r in res["delay_cost"]:
        L.append(f"| {r['leader_link']} | {'on' if r['leader_prediction'] else 'off'} | {r['cost']:.4f} ± "
                 f"{r['cost_ci95']:.4f} | {r['settled']:.2f} |")
    L += _topology_md(f"distributed law vs broadcast law on the same team ({res['seeds']['graphs']} held-out seeds, "
                      "20 s, default gains)", res["topologies"], "distributed")
    L += _depth_md("distributed law", res["depth"])
    s = res["links"]
    L += ["", "## Links: 12 robots, pinned access, 1–3-step delays and 5 % loss on every link", "",
          f"settled {s['settled']:.2f} of the seeds, settling mean {s['settling_time_s']:.2f} s, max "
          f"{s['settling_time_max_s']:.2f} s, residual max {s['residual_max_m']:.2e} m, J {s['cost']:.4f}.", "",
          "## Fixed-time: settling [s] vs initial position-error scale under pinned access", "",
          "| law | " + " | ".join(f"1e{k}" for k in range(7)) + " | max/min |", "|---|" + "---|" * 8]
    for key, label in (("wmr", "WMR distributed, pinned access (paper graph)"),
                       ("wmr_broadcast", "WMR broadcast, broadcast access (the same team)"), ("hmas_m2", "HMAS m = 2 relay"),
                       ("hmas_m3", "HMAS m = 3 relay")):
        if key in res["scales"]:
            sc = res["scales"][key]
            L.append(f"| {label} | " + " | ".join(f"{r['settling_time_s']:.2f}" for r in sc["rows"])
                     + f" | {sc['max_over_min']:.2f} |")
    dur = res["limits"][0].get("duration_s", 20.0)
    L += ["", "## QBot 2e limits from the 512 corners of the ±0.5 m, ±1 rad box (default gains)", "",
          f"Limits 4 rad/s², 2 m/s², 0.7 m/s; {dur:g} s; settling at 1 cm / 0.01 rad.  The coupled closures' defaults "
          "are `WMRParams.coupled()` (docs/derivation.md D.2); the `WMRParams.default()` rows show why.", "",
          "| mode | gains | peak u1 [rad/s²] | peak u2 [m/s²] | peak speed [m/s] | within limits | settled teams "
          "| settling max [s] |",
          "|---|---|---|---|---|---|---|---|"]
    for r in res["limits"]:
        L.append(f"| {r['mode']} | {r.get('gains', 'WMRParams.default()')} | {r['peak_angular_accel_rad_s2']:.2f} | "
                 f"{r['peak_linear_accel_m_s2']:.2f} | {r['peak_speed_m_s']:.3f} | "
                 f"{'yes' if r['within_qbot_limits'] else 'no'} | {r['settled_teams']} | {r['settling_time_max_s']:.2f} |")
    if "observer" in res:
        L += _observer_md(res["observer"])
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("docs/results/leader_access"))
    p.add_argument("--seeds", type=int, default=10, help="held-out seeds per configuration (>= 2)")
    names = ["delay", "delay_cost", "topologies", "depth", "links", "scales", "limits", "observer"]
    p.add_argument("--sections", nargs="+", default=names, choices=names)
    p.add_argument("--overwrite", action="store_true")
    a = p.parse_args(argv)
    if a.seeds < 2:
        p.error("--seeds must be >= 2")
    target = a.out / "leader_access.json"
    if target.exists() and not a.overwrite:
        p.error(f"{target} exists; pass --overwrite")
    seeds = [HELDOUT_SEED_BASE + k for k in range(a.seeds)]
    res = json.loads(target.read_text()) if target.exists() else {}
    res["seeds"] = {"delay": 3, "cost": 2 * a.seeds, "graphs": a.seeds}
    t0 = time.perf_counter()
    funcs = {"delay": lambda: delay_study(seeds[:3]), "delay_cost": lambda: delay_cost_study(
        [HELDOUT_SEED_BASE + k for k in range(2 * a.seeds)]), "topologies": lambda: topology_study(seeds),
        "depth": lambda: depth_study(seeds), "links": lambda: links_study(seeds), "scales": scale_study,
        "limits": limits_study, "observer": lambda: observer_study(seeds)}
    if not isinstance(res.get("wall_s"), dict):
        res["wall_s"] = {}
    walls = res["wall_s"]  # per section [s]
    for name in a.sections:
        print(f"{name}:", flush=True)
        t1 = time.perf_counter()
        res[name] = funcs[name]()
        walls[name] = time.perf_counter() - t1
    a.out.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(res, indent=1, default=float) + "\n")
    if all(k in res for k in funcs):
        (a.out / "leader_access.md").write_text(_md(res))
    print(f"wrote {target} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
