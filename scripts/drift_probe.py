#!/usr/bin/env python3
"""Where the committed residual PPO agents drift: their ``best`` against their ``last``
checkpoint, on the evaluation seeds their training used.

For each committed residual run (``docs/results/agents/ppo_residual_*``) and each of the
two checkpoints, this reads the policy's exploration ``log_std`` from the weights and
runs the agent on the run's evaluation seeds, recording the network's residual output
a_res (the action is a_base + α·a_res, clipped).  It reports J, the residual position
error and the settling time (:mod:`agents.metrics`), and the mean |a_res| over the
transient (the first ``--transient`` seconds) and over the steady state (the last
``--steady`` seconds).  A residual that is small in the transient and grows in the steady
state is a policy that learned to perturb a converged team, where the reward barely
tells a good input from a bad one.

Usage::

    python scripts/drift_probe.py --out docs/results/drift

Writes ``drift.json`` and ``drift.md`` into ``--out`` (refused if present, unless
``--overwrite``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RUNS = ROOT / "docs" / "results" / "agents"


def probe(run: Path, which: str, transient_s: float, steady_s: float, seeds: Optional[int] = None,
          steps: Optional[int] = None, seed_list: Optional[Sequence[int]] = None) -> Dict[str, Any]:
    """The row of one checkpoint (``which`` = ``"best"`` or ``"last"``) of ``run``, on the
    first ``seeds`` of the run's evaluation seeds, or on ``seed_list`` when given."""
    from safetensors.numpy import load_file

    from agents.loading import load_agent, read_metadata
    from agents.metrics import episode_metrics, rollout, summarize

    cfg = json.loads((run / "config.json").read_text())
    meta = read_metadata(run / which)
    eval_seeds = list(cfg["eval_seeds"] if seed_list is None else seed_list)[: seeds or None]
    record: List[np.ndarray] = []

    def factory(env):
        agent = load_agent(run / which, env=env)
        inner = agent.residual_fn

        def recorded(r):
            a = np.asarray(inner(r), dtype=np.float64)
            record.append(np.abs(a))
            return a

        agent.residual_fn = recorded
        return agent

    r = rollout(factory, meta["env_kwargs"], eval_seeds, env=meta.get("env", "wmr"), steps=steps, trajectory_team=None)
    s = summarize(episode_metrics(r))
    a = np.stack(record)  # (T, B·N, A)
    dt = float(r["dt"])
    n_tr, n_st = max(1, int(round(transient_s / dt))), max(1, int(round(steady_s / dt)))
    log_std = load_file(str(run / which / "policy.safetensors"))["log_std"]
    return {"timesteps": int(meta["timesteps"]), "J": s["cost"]["mean"], "residual_error_m": s["residual_error_m"]["mean"],
            "settling_time_s": s["settling_time_s"]["mean"], "log_std": [float(x) for x in log_std],
            "mean_abs_residual_transient": float(a[:n_tr].mean()), "mean_abs_residual_steady": float(a[-n_st:].mean()),
            "alpha": [float(x) for x in np.atleast_1d(meta["alpha"])]}


def study(runs: Sequence[Path], transient_s: float = 5.0, steady_s: float = 10.0, seeds: Optional[int] = None,
          steps: Optional[int] = None, progress: bool = True) -> Dict[str, Any]:
    rows: Dict[str, Any] = {}
    for i, run in enumerate(runs):
        if progress:
            print(f"[{i + 1}/{len(runs)}] {run.name}", file=sys.stderr, flush=True)
        rows[run.name] = {w: probe(run, w, transient_s, steady_s, seeds, steps) for w in ("best", "last")}
    return {"transient_s": transient_s, "steady_s": steady_s, "seeds": seeds, "steps": steps, "runs": rows}


def markdown(doc: Dict[str, Any]) -> str:
    lines = [f"Committed residual PPO runs, `best` → `last` on their evaluation seeds; |a_res| over the first "
             f"{doc['transient_s']:g} s (transient) and the last {doc['steady_s']:g} s (steady state) "
             "(`python scripts/drift_probe.py`):", "",
             "| run | timesteps | J | residual [m] | settling [s] | log σ | mean \\|a_res\\| transient | mean \\|a_res\\| steady |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in doc["runs"].items():
        b, l = r["best"], r["last"]

        def pair(k, f):
            return f"{f.format(b[k])} → {f.format(l[k])}"

        lines.append(f"| {name} | {b['timesteps']} → {l['timesteps']} | {pair('J', '{:.4f}')} | "
                     f"{pair('residual_error_m', '{:.2e}')} | {pair('settling_time_s', '{:.2f}')} | "
                     f"{np.mean(b['log_std']):.2f} → {np.mean(l['log_std']):.2f} | "
                     f"{pair('mean_abs_residual_transient', '{:.3f}')} | {pair('mean_abs_residual_steady', '{:.3f}')} |")
    return "\n".join(lines) + "\n"


def main(argv: Optional[Sequence[str]] = None) -> int:
    from baselines.cliargs import HelpFormatter, out_dir, positive_float, positive_int

    p = argparse.ArgumentParser(prog="drift_probe.py", formatter_class=HelpFormatter, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=out_dir, default=ROOT / "docs" / "results" / "drift", metavar="DIR", help="output directory")
    p.add_argument("--transient", type=positive_float, default=5.0, metavar="SECONDS", help="transient window [s]")
    p.add_argument("--steady", type=positive_float, default=10.0, metavar="SECONDS", help="steady-state window [s]")
    p.add_argument("--seeds", type=positive_int, default=None, help="first K evaluation seeds of each run (default: all)")
    p.add_argument("--steps", type=positive_int, default=None, help="episode steps (default: the run's max_cycles)")
    p.add_argument("--runs", nargs="+", default=None, metavar="RUN", help="run directories (default: every committed residual run)")
    p.add_argument("--overwrite", action="store_true", help="replace drift.json and drift.md in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(argv)
    runs = [Path(r) for r in args.runs] if args.runs else sorted(q.parent for q in RUNS.glob("ppo_residual_*/config.json"))
    for r in runs:
        if not (r / "best").is_dir() or not (r / "last").is_dir():
            p.error(f"--runs: {r} holds no best/ and last/ checkpoints")
    out = Path(args.out)
    if not args.overwrite and any((out / f).exists() for f in ("drift.json", "drift.md")):
        p.error(f"--out {out} already holds drift.json or drift.md; pass --overwrite to replace them")
    doc = study(runs, args.transient, args.steady, args.seeds, args.steps, progress=not args.no_progress)
    out.mkdir(parents=True, exist_ok=True)
    (out / "drift.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    (out / "drift.md").write_text(markdown(doc))
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
