"""The ``ftform`` command line.  Each subcommand imports what it needs lazily."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_envs(args) -> int:
    import ftform_env

    for env_id, (_, _, summary) in ftform_env.ENV_IDS.items():
        print(f"{env_id:28s} {summary}")
    return 0


def _cmd_demo(args) -> int:
    """A short rollout with zero input (no controller): prints the per-step formation
    errors and saves the last rendered frame."""
    import numpy as np

    from ftform_env import wmr_formation_v0
    from ftform_env.render import save_png

    env = wmr_formation_v0.parallel_env(render_mode="rgb_array", max_cycles=args.steps)
    env.reset(seed=args.seed)
    print("step  t[s]   " + "  ".join(f"|P_{i}|[m]" for i in range(len(env.possible_agents))))
    while env.agents:
        obs, rew, term, trunc, info = env.step({a: np.zeros(2) for a in env.agents})
        k = int(env.core.steps[0])
        if k % args.every == 0 or not env.agents:
            errs = [np.linalg.norm(info[a]["formation_error"][:2]) for a in env.possible_agents]
            print(f"{k:4d} {k * env.config.dt:6.2f}   " + "  ".join(f"{e:9.4f}" for e in errs))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_png(out / "frame.png", env.render())
    print(f"saved {out / 'frame.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ftform", description="Fixed-time formation tracking envs, baselines and agents.")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("envs", help="list the registered env ids")
    s.set_defaults(func=_cmd_envs)
    s = sub.add_parser("demo", help="short uncontrolled rollout: per-step errors and a rendered frame")
    s.add_argument("--out", default="out/demo")
    s.add_argument("--steps", type=int, default=200)
    s.add_argument("--every", type=int, default=20)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=_cmd_demo)
    _add_study_commands(sub)
    return p


def _add_study_commands(sub) -> None:
    try:
        from baselines.cli import add_commands
    except ImportError:  # baselines not installed alongside
        return
    add_commands(sub)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
