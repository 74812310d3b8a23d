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


def _json_arg(text: str):
    import json

    try:
        v = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"not valid JSON: {e}") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError("must be a JSON object, e.g. '{\"max_cycles\": 1000}'")
    return v


def _hp_arg(text: str):
    import json

    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


def _cmd_train(args) -> int:
    from .train import train

    alpha = args.alpha[0] if args.alpha and len(args.alpha) == 1 else (args.alpha or 0.3)
    cfg = train(algo=args.algo, scenario=args.scenario, timesteps=args.timesteps, seed=args.seed, out=args.out,
                pure_rl=args.pure_rl, teams=args.teams, alpha=alpha, env=args.env, env_overrides=args.env_kwargs,
                hyperparams=dict(args.hp or []), eval_seeds=args.eval_seeds, eval_every=args.eval_every,
                reward=args.reward, tracking_weight=args.tracking_weight, progress=not args.no_progress, command=["ftform", *getattr(args, "argv", [])])
    best = cfg.get("best_eval") or {}
    print(f"trained {cfg['trained_timesteps']} timesteps in {cfg['wall_time_s']:.1f} s ({cfg['steps_per_s']:.0f} steps/s); "
          f"best eval cost {best.get('cost', float('nan')):.4g} at {best.get('timesteps')} steps"
          + (f" (fixed-time baseline {cfg['baseline_eval_cost']:.4g})" if "baseline_eval_cost" in cfg else ""))
    print(f"wrote {Path(args.out) / 'best.zip'}, {Path(args.out) / 'last.zip'}, {Path(args.out) / 'config.json'}")
    return 0


def _cmd_compare(args) -> int:
    from .compare import compare

    doc = compare(args.checkpoints, out=args.out, scenario=args.scenario, seeds=args.seeds, env_overrides=args.env_kwargs,
                  cross_env=args.cross_env, plots=not args.no_plots, progress=not args.no_progress)
    print((Path(args.out) / "compare.md").read_text())
    print(f"wrote {Path(args.out) / 'compare.json'} and the figures to {args.out} ({doc['wall_time_s']:.1f} s)")
    return 0


def _add_agent_commands(sub) -> None:
    s = sub.add_parser("train", help="train a residual (or pure-RL) PPO/SAC agent on the batch adapter")
    s.add_argument("--algo", choices=["ppo", "sac"], default="ppo")
    s.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default="ideal")
    s.add_argument("--timesteps", type=int, default=200_000, help="agent transitions (rows × steps)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="out/train")
    s.add_argument("--pure-rl", action="store_true", help="no baseline: the network outputs the whole input")
    s.add_argument("--teams", type=int, default=None, help="teams K in the adapter (rows = K·N); default 16 PPO, 4 SAC")
    s.add_argument("--alpha", type=float, nargs="+", default=None, help="residual gain, one or one per input (default 0.3)")
    s.add_argument("--reward", choices=["cost", "env"], default="cost", help="comparison-cost density or the env reward")
    s.add_argument("--tracking-weight", type=float, default=1.0,
                   help="weight w of the position error in the cost-shaped training reward (1: the density of J)")
    s.add_argument("--eval-seeds", type=int, default=8)
    s.add_argument("--eval-every", type=int, default=None, help="timesteps between evaluations (default timesteps/10)")
    s.add_argument("--env", choices=["wmr", "hmas"], default="wmr")
    s.add_argument("--env-kwargs", type=_json_arg, default=None, help="JSON object of env options over the defaults")
    s.add_argument("--hp", type=_hp_arg, action="append", help="hyperparameter override KEY=VALUE (JSON value), repeatable")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_train)
    s = sub.add_parser("compare", help="baselines vs checkpoints on held-out seeds: table, JSON, plots, verdict")
    s.add_argument("checkpoints", nargs="*", help="checkpoint zips (best.zip / last.zip of ftform train)")
    s.add_argument("--out", default="out/compare")
    s.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default=None,
                   help="default: the checkpoints' env (ideal without checkpoints)")
    s.add_argument("--seeds", type=int, default=20)
    s.add_argument("--env-kwargs", type=_json_arg, default=None, help="JSON object of env options over the scenario's")
    s.add_argument("--cross-env", action="store_true", help="allow checkpoints trained in another env (sizes must match)")
    s.add_argument("--no-plots", action="store_true")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_compare)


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
    _add_agent_commands(sub)
    return p


def _add_study_commands(sub) -> None:
    try:
        from baselines.cli import add_commands
    except ImportError:  # baselines not installed alongside
        return
    add_commands(sub)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
