"""Golden rollouts: a few fixed-seed episodes of the public envs under the scripted
fixed-time baseline, recorded once, so a refactor of the core, the kernels or the
policies that changes any number is caught.

    python -m tests.golden_rollouts            # rewrite tests/data/golden_rollouts.json

Rewrite the file only for an intended change of behaviour, and say so in the commit.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict

import numpy as np

PATH = Path(__file__).resolve().parent / "data" / "golden_rollouts.json"
STEPS = 150
RECORD_AT = (0, 1, 10, 75, 149)

#: name -> (family, env options, seed).  One per model and condition set.
CASES: Dict[str, Any] = {
    "wmr_ideal": ("wmr", dict(topology="paper", formation="triangle", reference="varying", disturbance="multisine",
                              message_dim=2), 11),
    "wmr_realistic": ("wmr", dict(topology="paper", formation="triangle", reference="circle", disturbance="multisine",
                                  message_dim=2, scenario="qbot_realistic"), 12),
    "wmr_sparse_delayed": ("wmr", dict(n_followers=6, topology="random", graph_seed=3, formation="line", reference="circle",
                                       message_dim=2, links={"delay": 1, "max_delay": 3, "loss": 0.2}), 13),
    "hmas_order3": ("hmas", dict(order=3, message_dim=9), 14),
}


def record(name: str) -> Dict[str, Any]:
    """Observations of every agent at RECORD_AT, every reward, and the final state."""
    from baselines.policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy
    from ftform_env import hmas_formation_v0, wmr_formation_v0

    fam, kw, seed = CASES[name]
    mod, cls = (wmr_formation_v0, FixedTimeWMRPolicy) if fam == "wmr" else (hmas_formation_v0, FixedTimeHMASPolicy)
    env = mod.parallel_env(**kw)
    obs, _ = env.reset(seed=seed)
    policy = cls(env)
    policy.reset()
    out: Dict[str, Any] = {"obs": {}, "rewards": []}
    for t in range(STEPS):
        if t in RECORD_AT:
            out["obs"][str(t)] = {a: np.asarray(o, dtype=np.float64).tolist() for a, o in obs.items()}
        obs, rew, term, trunc, _ = env.step(policy(obs))
        out["rewards"].append([float(rew[a]) for a in sorted(rew)])
        if any(term.values()) or any(trunc.values()):
            break
    out["state"] = np.asarray(env.core.state(), dtype=np.float64).tolist() if hasattr(env.core, "state") else None
    env.close()
    return out


def main() -> None:
    PATH.parent.mkdir(parents=True, exist_ok=True)
    PATH.write_text(json.dumps({name: record(name) for name in CASES}, indent=None, sort_keys=True) + "\n")
    print(f"wrote {PATH}")


if __name__ == "__main__":
    main()
