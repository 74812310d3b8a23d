"""``ftform train``, ``compare`` and ``convert-checkpoint``: the agent layer's commands.

torch and SB3 are imported only inside the commands that run them.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from baselines.cli import MAX_STEPS, add_out_flags, add_ray_flags, check_environment, ray_address, ray_options
from baselines.cliargs import HelpFormatter, bounded_int, existing_path, nonnegative_float, nonnegative_int, positive_float, out_dir, positive_int, seed_int
from baselines.io import UsageError, require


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
    if not k:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with a non-empty KEY, got {text!r}")
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


def _env_kwargs(scenario, env, overrides, flags="--env-kwargs"):
    """Env options of a command, validated by the env's config (UsageError naming ``flags``)."""
    from .common import family, make_env_kwargs

    try:
        kw = make_env_kwargs(scenario, env, overrides)
        family(env).config_cls.from_options(**kw)
    except (TypeError, ValueError, KeyError) as e:
        raise UsageError(f"{flags}: {e}") from None
    return kw


def _check_alpha(args) -> None:
    """``--alpha`` against the env's inputs (one number or one per input, each in [0, MAX_ALPHA])."""
    if not args.alpha:
        return
    from .common import make_core, make_env_kwargs
    from .residual import alpha_vector

    try:
        alpha_vector(args.alpha, make_core(make_env_kwargs(args.scenario, args.env, args.env_kwargs), 1, args.env).input_dim)
    except ValueError as e:
        raise UsageError(f"--alpha: {e}") from None


def _cmd_train_rllib(args) -> int:
    """``ftform train --engine rllib``: residual PPO on RLlib (agents.rllib)."""
    for bad, flag in ((args.algo != "ppo", f"--algo {args.algo}"), (args.pure_rl, "--pure-rl"), (args.teams is not None, "--teams"),
                      (args.reward != "cost", "--reward env"),
                      (args.divergence_penalty != "bound", f"--divergence-penalty {args.divergence_penalty}"),
                      (getattr(args, "baseline_params", None) is not None, "--baseline-params"),
                      (getattr(args, "no_prev_input", False), "--no-prev-input"),
                      (getattr(args, "body_frame", False), "--body-frame"),
                      (getattr(args, "reward_scale", 1.0) != 1.0, "--reward-scale"),
                      (getattr(args, "chattering_weight", 1.0) != 1.0, "--chattering-weight"),
                      (getattr(args, "patience", None) is not None, "--patience")):
        if bad:
            raise UsageError(f"{flag} is not available with --engine rllib (residual PPO on the default fixed-time "
                             f"baseline, the cost reward and the bound penalty, one team per env runner episode)")
    from baselines.tasks import require_ray

    require_ray()
    from .rllib import default_out, rllib_hyperparameters, train_rllib

    _env_kwargs(args.scenario, args.env, args.env_kwargs, "--env-kwargs/--scenario")
    _check_alpha(args)
    hp = dict(args.hp or [])
    try:
        rllib_hyperparameters(hp)
    except ValueError as e:
        raise UsageError(f"--hp: {e}") from None
    alpha = args.alpha[0] if args.alpha and len(args.alpha) == 1 else (args.alpha or 0.3)
    out = args.out if args.out is not None else default_out(args.scenario, args.seed)
    try:
        cfg = train_rllib(scenario=args.scenario, timesteps=args.timesteps, seed=args.seed, out=out,
                          num_env_runners=args.num_env_runners, address=args.address, alpha=alpha, env=args.env,
                          env_overrides=args.env_kwargs, hyperparams=hp, eval_seeds=args.eval_seeds,
                          eval_every=args.eval_every, tracking_weight=args.tracking_weight, progress=not args.no_progress,
                          command=["ftform", *getattr(args, "argv", [])], overwrite=args.overwrite)
    except UsageError:
        raise
    except ValueError as e:
        if str(e).startswith("hyperparameters refused"):
            raise UsageError(f"--hp: {e}") from None
        if str(e).startswith("alpha"):
            raise UsageError(f"--alpha: {e}") from None
        raise
    best = cfg["best_eval"]
    print(f"trained {cfg['trained_timesteps']} timesteps in {cfg['wall_time_s']:.1f} s ({cfg['steps_per_s']:.0f} steps/s) "
          f"on RLlib with {cfg['num_env_runners']} env runner(s); best eval cost {best['cost']:.4g} at {best['timesteps']} "
          f"steps (fixed-time baseline {cfg['baseline_eval_cost']:.4g})")
    print(f"wrote {Path(out) / 'best'}, {Path(out) / 'last'}, {Path(out) / 'config.json'}")
    return 0


def _cmd_train(args) -> int:
    from .train import TrainInputError, default_out, hyperparameters, train

    check_environment()
    if args.engine == "rllib":
        return _cmd_train_rllib(args)
    for flag, v in (("--num-env-runners", args.num_env_runners != 1), ("--address", args.address is not None)):
        if v:
            raise UsageError(f"{flag} needs --engine rllib")
    mode = "pure" if args.pure_rl else "residual"
    kw = _env_kwargs(args.scenario, args.env, args.env_kwargs, "--env-kwargs/--scenario")
    from .common import family, models_with

    caps = family(args.env).capabilities
    if args.body_frame and not caps.body_frame:
        raise UsageError(f"--body-frame applies to --env {' / '.join(models_with('body_frame'))} (a heading to rotate "
                         f"by), got --env {args.env}")
    if not args.pure_rl and not caps.residual:
        raise UsageError(f"--env {args.env}: the residual corrects a fixed-time law, and the {args.env} model declares "
                         f"none (its scripted laws: {', '.join(caps.laws) or 'none'}); train it with --pure-rl")
    alpha = args.alpha[0] if args.alpha and len(args.alpha) == 1 else (args.alpha or None)
    _check_alpha(args)
    if args.algo == "recurrent_ppo":
        require("sb3_contrib", "recurrent", "ftform train --algo recurrent_ppo")
    hp = dict(args.hp or [])
    try:
        hyperparameters(args.algo, mode, hp)
    except ValueError as e:
        raise UsageError(f"--hp: {e}") from None
    out = args.out if args.out is not None else default_out(args.algo, mode, args.scenario, args.seed)
    if args.chattering_weight != 1.0 and args.reward != "cost":
        raise UsageError("--chattering-weight weighs a term of the cost-shaped reward: it needs --reward cost")
    if args.divergence_penalty == "hold" and args.reward != "cost":
        raise UsageError("--divergence-penalty hold holds the comparison cost's error term: it needs --reward cost")
    if args.divergence_penalty == "bound" and args.reward == "env":
        model = family(args.env).model
        config = model.config_cls.from_options(**kw)
        if model.reward_bound(config, model.input_dim(config)) is None:
            raise UsageError(f"--divergence-penalty bound: the {args.env} env reward has no per-step cost bound "
                             "(RobotModel.reward_bound); use --reward cost or --divergence-penalty none")
    if args.baseline_params is not None:
        from baselines.presets import UnknownPresetError

        from .common import make_core, make_env_kwargs
        from .residual import baseline_spec

        if args.pure_rl:
            raise UsageError("--baseline-params: pure RL (--pure-rl) has no baseline")
        try:
            baseline_spec(make_core(make_env_kwargs(args.scenario, args.env, args.env_kwargs), 1, args.env),
                          args.baseline_params, args.env)
        except (UnknownPresetError, ValueError) as e:
            raise UsageError(f"--baseline-params: {e}") from None
    try:
        cfg = train(algo=args.algo, scenario=args.scenario, timesteps=args.timesteps, seed=args.seed, out=out,
                    pure_rl=args.pure_rl, teams=args.teams, alpha=alpha, env=args.env, env_overrides=args.env_kwargs,
                    hyperparams=hp, eval_seeds=args.eval_seeds, eval_every=args.eval_every,
                    reward=args.reward, reward_scale=args.reward_scale, tracking_weight=args.tracking_weight,
                    chattering_weight=args.chattering_weight,
                    progress=not args.no_progress,
                    command=["ftform", *getattr(args, "argv", [])], overwrite=args.overwrite,
                    divergence_penalty=args.divergence_penalty, baseline_params=args.baseline_params,
                    prev_input=not args.no_prev_input, body_frame=args.body_frame, patience=args.patience)
    except UsageError:
        raise
    except TrainInputError as e:  # refused before anything was written
        raise UsageError(f"{e.flags}: {e}") from None
    except ValueError as e:
        if str(e).startswith("hyperparameters refused"):
            raise UsageError(f"--hp: {e}") from None
        raise
    best = cfg.get("best_eval") or {}
    cost = best.get("cost")
    print(f"trained {cfg['trained_timesteps']} timesteps in {cfg['wall_time_s']:.1f} s ({cfg['steps_per_s']:.0f} steps/s); "
          f"best eval cost {'n/a' if cost is None else f'{cost:.4g}'} at {best.get('timesteps')} steps"
          + (f" (fixed-time baseline {cfg['baseline_eval_cost']:.4g})" if "baseline_eval_cost" in cfg else ""))
    print(f"wrote {Path(out) / 'best'}, {Path(out) / 'last'}, {Path(out) / 'config.json'}")
    return 0


def _cmd_compare(args) -> int:
    from .compare import compare

    check_environment()
    if not args.no_plots:
        require("matplotlib", "plots", "ftform compare (its figures; --no-plots skips them)")
    ray_kw = ray_options(args)
    doc = compare(args.checkpoints, out=args.out, scenario=args.scenario, seeds=args.seeds, env_overrides=args.env_kwargs,
                  cross_env=args.cross_env, plots=not args.no_plots, progress=not args.no_progress,
                  trust=args.trust_checkpoint, overwrite=args.overwrite, seed_base=args.seed_base,
                  tuned=not args.no_tuned, allow_incomplete=args.allow_incomplete, env=args.env, **ray_kw)
    print((Path(args.out) / "compare.md").read_text())
    print(f"wrote {Path(args.out) / 'compare.json'}, compare.md" + ("" if args.no_plots else " and the figures")
          + f" to {args.out} ({doc['wall_time_s']:.1f} s)")
    return 0


def _cmd_tune(args) -> int:
    from .tune import tune

    check_environment()
    from .common import family, models_with
    from .tune import MODEL

    if not family(args.env).capabilities.tuned_presets:
        raise UsageError(f"--env {args.env}: ftform tune searches the parameter sets of a model's scripted laws "
                         f"(baselines/presets), and the {args.env} model declares none; models with them: "
                         f"{', '.join(models_with('tuned_presets'))}")
    if args.env != MODEL:
        raise UsageError(f"--env {args.env}: ftform tune searches the {MODEL} laws' parameter sets (their search "
                         f"spaces and the QBot 2e limit checks are the {MODEL}'s); it does not run on the {args.env} model")
    require("optuna", "tune", "ftform tune")
    laws = ["fixed-time", "linear"] if args.law == "both" else [args.law]
    for law in laws:
        out = args.out if len(laws) == 1 else args.out / law
        doc = tune(law=law, scenario=args.scenario, trials=args.trials, seeds=args.seeds, seed_base=args.seed_base,
                   eval_seeds=args.eval_seeds, eval_seed_base=args.eval_seed_base, out=out, storage=args.storage,
                   sampler_seed=args.sampler_seed, preset_dir=args.preset_dir, overwrite=args.overwrite,
                   progress=not args.no_progress, steps=args.steps, limits=not args.no_limits, task=args.task)
        from .tune import markdown

        print(markdown(doc))
        print(f"wrote {Path(out) / 'tune.json'}" + (f" and {doc['preset_file']}" if "preset_file" in doc else ""))
    return 0


def _cmd_aggregate(args) -> int:
    from .aggregate import aggregate_compare, markdown

    doc = aggregate_compare(args.compare_json, out=args.out, reps=args.reps, seed=args.seed, overwrite=args.overwrite)
    print(markdown(doc))
    print(f"wrote {Path(args.out) / 'aggregate.json'}")
    return 0


def _cmd_curves(args) -> int:
    from .curves import learning_curves, markdown

    require("matplotlib", "plots", "ftform curves (curves.png)")
    doc = learning_curves(args.runs, out=args.out, overwrite=args.overwrite, allow_incomplete=args.allow_incomplete)
    print(markdown(doc))
    print(f"wrote {Path(args.out) / 'curves.json'}, curves.md, curves.png")
    return 0


def _cmd_convert(args) -> int:
    from .loading import convert_checkpoint, is_checkpoint

    if args.src.is_dir():
        what = ("already a checkpoint directory: there is nothing to convert, use it as it is" if is_checkpoint(args.src)
                else "a directory, not an SB3 zip checkpoint")
        raise UsageError(f"SRC {args.src} is {what}")
    dest = args.dest if args.dest is not None else args.src.with_suffix("")
    if dest.exists() and not args.overwrite:
        what = "a checkpoint" if is_checkpoint(dest) else "something else"
        raise UsageError(f"DEST {dest} already exists ({what}); pass --overwrite to replace a checkpoint there")
    if dest.exists() and not is_checkpoint(dest):
        raise UsageError(f"DEST {dest} exists and is not a checkpoint: not replacing it")
    path = convert_checkpoint(args.src, dest, trust=args.trust_checkpoint)
    print(f"wrote {path} (same actions as {args.src})")
    return 0


TRUST_HELP = ("load SB3 zip checkpoints of the earlier format: loading one unpickles Python objects from the file, which "
              "can run arbitrary code, so pass this only for files you trust")


def add_commands(sub) -> None:
    """Add ``train``, ``compare``, ``tune``, ``aggregate``, ``curves`` and ``convert-checkpoint`` to the subparsers ``sub``."""
    from .common import DEFAULT_MODEL, env_names, models_with
    from .train import DEFAULT_TEAMS

    s = sub.add_parser("train", help="train a residual (or pure-RL) PPO/SAC agent on the batch adapter",
                       formatter_class=HelpFormatter)
    s.add_argument("--algo", choices=["ppo", "recurrent_ppo", "sac"], default="ppo",
                   help="SB3 algorithm; recurrent_ppo: sb3-contrib's RecurrentPPO (an LSTM before the MLPs, so the "
                        "residual has a memory; needs sb3-contrib)")
    s.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default="ideal", help="env conditions")
    s.add_argument("--timesteps", type=positive_int, default=200_000, metavar="N",
                   help="agent transitions (rows × steps), integer >= 1; rounded up to whole PPO rollouts "
                        "(n_steps × rows) or SAC collection steps, and the rounding is reported; a rounding that more than "
                        "doubles the request is refused unless it trains at most one rollout of the default settings")
    s.add_argument("--seed", type=seed_int, default=0, help="seed of the model and of the training teams (integer >= 0)")
    s.add_argument("--out", type=out_dir, default=None, metavar="DIR",
                   help="run directory; default %(default)s: out/train/<algo>_<mode>_<scenario>_seed<seed>; refused if it "
                        "already holds a run, unless --overwrite")
    s.add_argument("--overwrite", action="store_true",
                   help="replace the run in --out (its checkpoints, config, evaluations and TensorBoard logs are "
                        "removed first)")
    s.add_argument("--pure-rl", action="store_true", help="no baseline: the network outputs the whole input")
    s.add_argument("--teams", type=positive_int, default=None, metavar="K",
                   help=f"teams K in the adapter (rows = K·N), integer >= 1; default %(default)s: {DEFAULT_TEAMS['ppo']} for "
                        f"PPO, {DEFAULT_TEAMS['sac']} for SAC")
    s.add_argument("--alpha", type=nonnegative_float, nargs="+", default=None, metavar="A",
                   help="residual gain (fraction of the input range; with --pure-rl the scale of the network's "
                        "action), one number or one per input, each in 0 … 2 (beyond, the input only saturates); default "
                        "%(default)s: 0.3 (residual), "
                        "1 (pure RL: the whole range)")
    s.add_argument("--reward", choices=["cost", "env"], default="cost", help="comparison-cost density or the env reward")
    s.add_argument("--tracking-weight", type=positive_float, default=1.0, metavar="W",
                   help="weight w of the position error in the cost-shaped training reward (1: the density of J), "
                        "finite > 0")
    s.add_argument("--chattering-weight", type=nonnegative_float, default=1.0, metavar="C",
                   help="weight c of the chattering term in the cost-shaped training reward (1: the density of J; 0: "
                        "left out, an ablation), finite >= 0")
    s.add_argument("--reward-scale", type=positive_float, default=1.0, metavar="K",
                   help="factor on the training reward and its divergence penalty, finite > 0 (J is unchanged); "
                        "scripts/pure_rl.sh uses 0.01, which keeps pure RL's critic targets small")
    s.add_argument("--divergence-penalty", choices=["bound", "hold", "none"], default="bound",
                   help="reward on a team's early termination (divergence, refused message): bound = minus the per-step "
                        "cost bound times the steps left (ending early never pays); hold = J's own accounting, each "
                        "row's last error held for the steps left (the return is -J; --reward cost only); none = no "
                        "penalty")
    s.add_argument("--baseline-params", default=None, metavar="NAME",
                   help="parameter set of the fixed-time baseline under the residual (WMR): default, alternate, "
                        "aggressive, tuned (the preset of --scenario, with its input filter) or tuned:<scenario>; "
                        "the checkpoint records every resolved gain; default %(default)s: default")
    s.add_argument("--no-prev-input", action="store_true",
                   help="leave the agent's previous input out of the residual observation (an ablation)")
    s.add_argument("--body-frame", action="store_true",
                   help="add the slot error, heading error and leader velocity in the robot's own frame to the "
                        "network's observation (WMR only; agents.residual, feature 5)")
    s.add_argument("--eval-seeds", type=positive_int, default=8, metavar="N",
                   help="episodes per evaluation (integer >= 1)")
    s.add_argument("--eval-every", type=positive_int, default=None, metavar="N",
                   help="transitions between evaluations (integer >= 1); default %(default)s: timesteps/10")
    s.add_argument("--patience", type=positive_int, default=None, metavar="K",
                   help="stop training once K evaluations in a row (on the eval seeds) have not improved on best; "
                        "last is then the stopped policy (integer >= 1; default: train the whole budget)")
    s.add_argument("--env", choices=env_names(), default=DEFAULT_MODEL,
                   help="robot model: any registered one (ftform_env.model_registry)")
    s.add_argument("--env-kwargs", type=_json_arg, default=None, metavar="JSON",
                   help="JSON object of env options over the scenario's")
    s.add_argument("--hp", type=_hp_arg, action="append", metavar="KEY=VALUE",
                   help="hyperparameter override (JSON value), repeatable; default %(default)s: docs/agents.md (with "
                        "--engine rllib: the keys of agents.rllib.RLLIB_DEFAULTS)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    s.add_argument("--engine", choices=["sb3", "rllib"], default="sb3",
                   help="sb3: the batch adapter (PPO/SAC); rllib: residual PPO on RLlib's new API stack with one module "
                        "shared by the followers (needs the ray extra; default --out out/train/rllib_ppo_residual_"
                        "<scenario>_seed<seed>)")
    s.add_argument("--num-env-runners", type=bounded_int(0, 1024), default=1, metavar="K",
                   help="with --engine rllib: Ray env runners sampling in parallel (integer 0 … 1024; 0: sample in the "
                        "driver); a local Ray gets K+1 CPUs")
    s.add_argument("--address", type=ray_address, default=None, metavar="ADDR",
                   help="with --engine rllib: join the Ray cluster at ADDR (auto, HOST:PORT or ray://HOST:PORT); "
                        "default %(default)s: a local Ray instance")
    s.set_defaults(func=_cmd_train)
    s = sub.add_parser("compare", help="baselines vs checkpoints on held-out seeds: table, JSON, plots, verdict",
                       formatter_class=HelpFormatter)
    s.add_argument("checkpoints", nargs="*", type=existing_path, metavar="CHECKPOINT",
                   help="checkpoint directories (best / last of ftform train)")
    add_out_flags(s, "out/compare", "comparison")
    s.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default=None,
                   help="env conditions; default %(default)s: the checkpoints' env (ideal without checkpoints)")
    s.add_argument("--seeds", type=positive_int, default=20, metavar="N", help="held-out episodes per policy (integer >= 1)")
    s.add_argument("--seed-base", type=seed_int, default=1_000_000, metavar="S",
                   help="first evaluation seed (integer >= 0): the seeds are S … S+N-1; the default range is the "
                        "project's held-out seeds, any other range checks a result on seeds never used")
    s.add_argument("--no-tuned", action="store_true",
                   help="leave out the tuned scripted rows (baselines/presets); they are the default reference")
    s.add_argument("--env", choices=env_names(), default=None,
                   help="robot model: any registered one; default %(default)s: the checkpoints' (without "
                        f"checkpoints {DEFAULT_MODEL}); its declared scripted laws are the baseline rows (a model "
                        "without laws: the zero input)")
    s.add_argument("--env-kwargs", type=_json_arg, default=None, metavar="JSON",
                   help="JSON object of env options over the scenario's")
    s.add_argument("--cross-env", action="store_true", help="allow checkpoints trained in another env (sizes must match)")
    s.add_argument("--allow-incomplete", action="store_true",
                   help="accept checkpoints of training runs that did not complete (config.json status interrupted, "
                        "failed or running; a run without the field and without last/); their rows are labelled")
    s.add_argument("--trust-checkpoint", action="store_true", help=TRUST_HELP)
    s.add_argument("--no-plots", action="store_true", help="no figures or GIF")
    s.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_ray_flags(s, "rows (one task per policy, all seeds in one batch)")
    s.set_defaults(func=_cmd_compare)
    from .tune import LAWS as tune_laws

    s = sub.add_parser("tune", formatter_class=HelpFormatter,
                       help=f"tune a scripted WMR baseline ({', '.join(tune_laws)}) per scenario with Optuna, "
                            "inside the QBot 2e limits")
    s.add_argument("--law", choices=[*tune_laws, "both"], default="fixed-time",
                   help="which scripted law (both: fixed-time and linear, one study each, results in --out/<law>)")
    s.add_argument("--env", choices=env_names(), default=DEFAULT_MODEL,
                   help="robot model: a registered one whose laws have tuned parameter sets "
                        f"(Capabilities.tuned_presets: {', '.join(models_with('tuned_presets'))})")
    s.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default="ideal", help="env conditions")
    from .tune import tune_tasks

    s.add_argument("--task", choices=tune_tasks(), default=None, metavar="TASK",
                   help="tune on this WMR task of ftform-bench v1 (its env options and horizon) instead of "
                        "--scenario; the preset is named after the task (tuned:<TASK>); one of " + ", ".join(tune_tasks()))
    s.add_argument("--trials", type=positive_int, default=60, metavar="N",
                   help="trials this worker runs (integer >= 1); a shared study sums every worker's")
    s.add_argument("--seeds", type=positive_int, default=8, metavar="N",
                   help="selection seeds per trial, one batch (integer >= 1)")
    s.add_argument("--seed-base", type=seed_int, default=500_000, metavar="S",
                   help="first selection seed (integer >= 0); must not overlap the evaluation seeds")
    s.add_argument("--eval-seeds", type=nonnegative_int, default=20, metavar="N",
                   help="evaluation episodes of the best and the default set after the search (integer >= 0; 0: none)")
    s.add_argument("--eval-seed-base", type=seed_int, default=1_000_000, metavar="S",
                   help="first evaluation seed (integer >= 0; the held-out seeds of ftform compare)")
    add_out_flags(s, "out/tune", "tuning results (tune.json, tune.md; the default study.db)")
    s.add_argument("--storage", type=str, default=None, metavar="URL",
                   help="Optuna RDB URL shared by workers (sqlite:///path.db, postgresql://…); default %(default)s: "
                        "sqlite:///<out>/study.db, replaced on --overwrite (a --storage study is always continued)")
    s.add_argument("--sampler-seed", type=seed_int, default=0, metavar="S",
                   help="seed of the TPE sampler (integer >= 0); give each worker of a shared study its own")
    s.add_argument("--preset-dir", type=out_dir, default=None, metavar="DIR",
                   help="merge the best set into DIR/<scenario>.json (baselines/presets: params='tuned'); an existing "
                        "entry of the law is replaced only with --overwrite")
    s.add_argument("--steps", type=bounded_int(1, MAX_STEPS), default=None, metavar="N",
                   help=f"control steps per episode (integer 1 … {MAX_STEPS:,}); default %(default)s: the env's 20 s")
    s.add_argument("--no-limits", action="store_true",
                   help="no QBot 2e limit constraints (by default a sample that leaves the limits from the 512 corners "
                        "of the ±0.5 m, ±1 rad box, or sits at an acceleration limit on more than 2 %% of the steps, is "
                        "pruned); how the committed fixed-time and linear presets were tuned")
    s.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    s.set_defaults(func=_cmd_tune)
    s = sub.add_parser("aggregate", formatter_class=HelpFormatter,
                       help="statistics over training seeds (rliable IQM, stratified bootstrap, probability of "
                            "improvement) from compare.json files")
    s.add_argument("compare_json", nargs="+", type=existing_path, metavar="COMPARE_JSON",
                   help="compare.json files of ftform compare; checkpoints .../<config>_seed<k>/best are grouped by <config>")
    add_out_flags(s, "out/aggregate", "aggregate.json and aggregate.md")
    s.add_argument("--reps", type=positive_int, default=2000, metavar="N", help="bootstrap resamples (integer >= 1)")
    s.add_argument("--seed", type=seed_int, default=0, help="seed of the bootstrap (integer >= 0)")
    s.set_defaults(func=_cmd_aggregate)
    s = sub.add_parser("curves", formatter_class=HelpFormatter,
                       help="learning curves (evaluation J against timesteps) of training runs, grouped by configuration")
    s.add_argument("runs", nargs="+", type=existing_path, metavar="RUN",
                   help="run directories of ftform train (.../<config>_seed<k>, each with eval.json and config.json)")
    add_out_flags(s, "out/curves", "curves.json, curves.md and curves.png")
    s.add_argument("--allow-incomplete", action="store_true",
                   help="accept runs that did not complete (config.json status interrupted, failed or running; a run "
                        "without the field and without last/); they are labelled in curves.md and curves.json")
    s.set_defaults(func=_cmd_curves)
    s = sub.add_parser("convert-checkpoint", formatter_class=HelpFormatter,
                       help="convert a trusted SB3 zip checkpoint into a checkpoint directory (safetensors + JSON)")
    s.add_argument("src", type=existing_path, metavar="SRC", help="the SB3 zip checkpoint")
    s.add_argument("dest", type=out_dir, nargs="?", default=None, metavar="DEST",
                   help="the checkpoint directory to write; default %(default)s: SRC without .zip")
    s.add_argument("--trust-checkpoint", action="store_true", help="required: " + TRUST_HELP)
    s.add_argument("--overwrite", action="store_true", help="replace a checkpoint at DEST")
    s.set_defaults(func=_cmd_convert)
