"""MAPPO (or IPPO) on the WMR residual task with BenchMARL, as a run ``ftform compare``
evaluates (needs the ``marl`` extra).

The learner is BenchMARL's MAPPO (a centralised critic on the env's global state, one
actor shared by the followers), or IPPO (the same with a critic per agent, on its own
observation), on the batched residual task
(:class:`agents.torchrl_batched.FormationBatchedEnv`) with the settings of the SB3
residual it is compared with (``scripts/train_and_compare.sh``'s
``ppo_residual_tuned_*``): the residual on the tuned fixed-time baseline, the
comparison cost's density as the reward with the hold penalty, the env of ``ftform
train``, the policy starting at the baseline with log-std −3, GAE λ = 1, learning rate
1e-4, and actor and critic MLPs of 64 × 64 (tanh).  The actor's action distribution is a
Gaussian clipped by the env (BenchMARL's ``use_tanh_normal=False``), as SB3's, so its
deterministic action is the location output and the actor is exactly an SB3
``ActorCriticPolicy`` actor: :func:`export_actor` writes it as an ordinary checkpoint
directory (JSON manifest + safetensors; the critic is not exported, its value head is
zero), which ``ftform compare`` and :func:`agents.loading.load_agent` load like any
agent.

Every ``eval_every`` frames (and at the start and the end) the actor is evaluated on the
evaluation seeds (``EVAL_SEED_BASE + i``, those of ``ftform train``): deterministic
episodes, the comparison cost J; ``best`` is the lowest.  Output directory::

    DIR/config.json     settings, versions, frames, wall time, best and last evaluation
    DIR/eval.json       the evaluation history (timesteps = agent transitions, cost, metrics)
    DIR/best/, last/    checkpoint directories (agents.loading)
    DIR/benchmarl/      BenchMARL's own csv logs

``python -m agents.benchmarl_train --help`` for the command line.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

import numpy as np

try:
    import torch
    from benchmarl.experiment.callback import Callback
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("agents.benchmarl_train needs BenchMARL: "
                      "pip install torch==2.13.0 && pip install -e \".[marl]\"") from exc

from baselines.cliargs import bounded_int, positive_float, seed_int
from baselines.io import OutputExistsError, UsageError, claim_out_dir, write_json

from .benchmarl_task import BaselineStart, FormationTask, run_experiment
from .common import EVAL_SEED_BASE

__all__ = ["DEFAULTS", "ALGORITHMS", "TRAIN_RESULTS", "train_benchmarl", "export_actor", "actor_state", "main"]

#: The algorithms a run may use.
ALGORITHMS = ("mappo", "ippo")
#: The settings (the SB3 residual's where they have a counterpart), for both algorithms.
DEFAULTS: Dict[str, Any] = dict(lr=1e-4, gamma=0.99, lmbda=1.0, clip_epsilon=0.2, entropy_coef=0.0,
                                      n_minibatch_iters=10, minibatch_size=2000, frames_per_batch=20_000, teams=20,
                                      net_arch=[64, 64], log_std_init=-3.0)
#: What a run writes into its directory (``--overwrite`` replaces exactly these).
TRAIN_RESULTS = ("config.json", "eval.json", "best", "last", "benchmarl")
_SCENARIOS = {"ideal": "WMR_IDEAL_RESIDUAL", "qbot_realistic": "WMR_REALISTIC_RESIDUAL"}


def actor_state(policy) -> List[np.ndarray]:
    """The weights and biases of the experiment's one shared actor MLP, in layer order."""
    from torchrl.modules import ProbabilisticActor

    actors = [m for m in policy.modules() if isinstance(m, ProbabilisticActor)]
    if len(actors) != 1:
        raise ValueError(f"expected one shared actor, found {len(actors)} (share_policy_params must be true)")
    params = [p.detach().cpu().numpy().astype(np.float32) for p in actors[0].parameters()]
    if any(p.ndim not in (1, 2) for p in params):
        raise ValueError("the actor's parameters are not one MLP's (shared parameters expected)")
    return params


def sb3_policy_from_actor(params: Sequence[np.ndarray], obs_dim: int, input_dim: int, log_std_init: float):
    """An SB3 ``ActorCriticPolicy`` whose deterministic action is the MAPPO actor's location.

    The MLP's hidden layers become ``mlp_extractor.policy_net``, the location half of its
    last layer ``action_net``; the value head is zero (``net_arch["vf"] = []``; the
    centralised critic reads the state, which an agent does not have)."""
    from .loading import ppo_policy_from_state

    hidden = [int(w.shape[0]) for w in params[0:-2:2]]
    last_w, last_b = params[-2], params[-1]
    if last_w.shape[0] != 2 * input_dim or params[0].shape[1] != obs_dim:
        raise ValueError(f"the actor maps {params[0].shape[1]} inputs to {last_w.shape[0]} outputs; expected "
                         f"{obs_dim} -> 2 x {input_dim} (location and scale)")
    state = {}
    for j in range(len(hidden)):
        state[f"mlp_extractor.policy_net.{2 * j}.weight"] = params[2 * j]
        state[f"mlp_extractor.policy_net.{2 * j}.bias"] = params[2 * j + 1]
    state["action_net.weight"] = last_w[:input_dim]
    state["action_net.bias"] = last_b[:input_dim]
    state["value_net.weight"] = np.zeros((1, obs_dim), np.float32)
    state["value_net.bias"] = np.zeros((1,), np.float32)
    state["log_std"] = np.full((input_dim,), float(log_std_init), np.float32)
    return ppo_policy_from_state(state, obs_dim, input_dim, {"pi": hidden, "vf": []}, log_std_init)


def export_actor(params: Sequence[np.ndarray], path, meta: Mapping[str, Any], log_std_init: float) -> str:
    """Write the MAPPO actor as a checkpoint directory (agents.loading format)."""
    from .loading import ExportedPolicy, save_agent

    policy, kwargs = sb3_policy_from_actor(params, meta["residual_obs_dim"], meta["input_dim"], log_std_init)
    return save_agent(ExportedPolicy(policy, kwargs), path, meta)


class _EvalCheckpoint(Callback):
    """Every ``eval_every`` frames after an iteration's update: J on the evaluation seeds,
    ``best`` when it improves (the start is evaluated before any update)."""

    def __init__(self, run: "_Run"):
        super().__init__()
        self.run = run

    def on_setup(self):
        self.run.evaluate(0, self.experiment.policy)

    def on_train_end(self, training_td, group):
        frames = int(self.experiment.total_frames)
        if frames - self.run.last_eval >= self.run.eval_every or frames >= self.run.frames:
            self.run.evaluate(frames, self.experiment.policy)


class _Run:
    def __init__(self, out: Path, vec, meta: Dict[str, Any], seeds, eval_every: int, frames: int, log_std_init: float,
                 progress: bool):
        self.out, self.vec, self.meta, self.seeds = out, vec, meta, seeds
        self.eval_every, self.frames, self.log_std_init = eval_every, frames, log_std_init
        self.history: List[Dict[str, Any]] = []
        self.best = math.inf
        self.last_eval = -1
        self.progress = progress

    def evaluate(self, frames: int, policy) -> None:
        from .train import _evaluate

        t0 = time.perf_counter()
        params = actor_state(policy)
        sb3, _ = sb3_policy_from_actor(params, self.meta["residual_obs_dim"], self.meta["input_dim"], self.log_std_init)
        r = _evaluate(sb3, self.vec, self.seeds)
        steps = frames * int(self.meta["n_agents"])
        rec = {"timesteps": steps, "frames": frames, "cost": r["cost"], "eval_wall_s": time.perf_counter() - t0,
               "metrics": {k: v["mean"] for k, v in r["summary"].items()}}
        if r["cost"] < self.best:
            self.best = r["cost"]
            rec["best"] = True
            export_actor(params, self.out / "best", dict(self.meta, timesteps=steps, eval_cost=r["cost"]), self.log_std_init)
        self.history.append(rec)
        self.last_eval = frames
        write_json(self.out / "eval.json", self.history)
        if self.progress:
            print(f"frames {frames}: eval J {r['cost']:.4g} (best {self.best:.4g})", file=sys.stderr, flush=True)


def train_benchmarl(scenario: str = "qbot_realistic", frames: int = 1_000_000, seed: int = 0, out=None,
                    hyperparams: Optional[Mapping[str, Any]] = None, eval_seeds: int = 8, eval_every: int = 100_000,
                    baseline_params: str = "tuned", progress: bool = True, overwrite: bool = False,
                    command: Optional[Sequence[str]] = None, algorithm: str = "mappo") -> Dict[str, Any]:
    """Train MAPPO or IPPO on the residual task; returns the final config (also ``out/config.json``).

    Parameters
    ----------
    scenario : {"ideal", "qbot_realistic"}
    frames : int
        Team steps to train (BenchMARL's frames; agent transitions = frames × N).
    seed : int
        The experiment's seed (BenchMARL seeds torch and the envs with it).
    out : path
        The run directory (refused if it holds a run, unless ``overwrite``).
    hyperparams : mapping, optional
        Overrides of :data:`DEFAULTS` (unknown keys raise ``ValueError``).
    eval_seeds, eval_every : int
        Evaluation episodes (seeds ``EVAL_SEED_BASE + i``) and their spacing in frames.
    baseline_params : str
        The fixed-time baseline's preset under the residual.
    algorithm : {"mappo", "ippo"}
    """
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.models.mlp import MlpConfig

    from .common import versions
    from .train import agent_metadata

    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if scenario not in _SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(_SCENARIOS)}, got {scenario!r}")
    hp = dict(DEFAULTS)
    unknown = sorted(set(hyperparams or {}) - set(hp))
    if unknown:
        raise ValueError(f"unknown {algorithm.upper()} hyperparameter(s) {unknown}; known: {sorted(hp)}")
    hp.update(hyperparams or {})
    for k in ("frames_per_batch", "teams", "n_minibatch_iters", "minibatch_size"):
        if isinstance(hp[k], bool) or not isinstance(hp[k], int) or hp[k] < 1:
            raise ValueError(f"{k} must be an integer >= 1, got {hp[k]!r}")
    if hp["frames_per_batch"] % hp["teams"]:
        raise ValueError(f"frames_per_batch ({hp['frames_per_batch']}) must be a multiple of teams ({hp['teams']})")
    for k, v in (("frames", frames), ("eval_seeds", eval_seeds), ("eval_every", eval_every)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    torch.set_num_threads(1)
    task = FormationTask[_SCENARIOS[scenario]].get_task({"baseline_params": baseline_params, "reward": "cost",
                                                         "divergence_penalty": "hold"})
    out = claim_out_dir(out, TRAIN_RESULTS, "agents.benchmarl_train", overwrite=overwrite)
    (out / "benchmarl").mkdir()
    env = task.get_env_fun(1, True, 0, "cpu")()
    vec = env.vec
    critic = "centralised on the state" if algorithm == "mappo" else "per agent on its observation"
    meta = agent_metadata(vec, "ppo", {"training": {"engine": "benchmarl", "algorithm": algorithm, "scenario": scenario,
                                                    "seed": int(seed), "reward": "cost", "divergence_penalty": "hold",
                                                    "critic": f"{critic}, not exported", "hyperparameters": hp}})
    seeds = [EVAL_SEED_BASE + i for i in range(int(eval_seeds))]
    run = _Run(out, vec, meta, seeds, int(eval_every), int(frames), float(hp["log_std_init"]), progress)
    algo = (MappoConfig if algorithm == "mappo" else IppoConfig).get_from_yaml()
    algo.use_tanh_normal = False
    algo.lmbda, algo.clip_epsilon, algo.entropy_coef = float(hp["lmbda"]), float(hp["clip_epsilon"]), float(hp["entropy_coef"])
    model = MlpConfig.get_from_yaml()
    model.num_cells = list(hp["net_arch"])
    model.activation_class = torch.nn.Tanh
    overrides = dict(max_n_frames=int(frames), on_policy_collected_frames_per_batch=int(hp["frames_per_batch"]),
                     on_policy_n_envs_per_worker=int(hp["teams"]), on_policy_n_minibatch_iters=int(hp["n_minibatch_iters"]),
                     on_policy_minibatch_size=int(hp["minibatch_size"]), lr=float(hp["lr"]), gamma=float(hp["gamma"]),
                     evaluation=False, loggers=["csv"], create_json=False, checkpoint_at_end=False, checkpoint_interval=0,
                     save_folder=str((out / "benchmarl").resolve()))
    config = {"engine": "benchmarl", "algo": algorithm, "mode": "residual", "scenario": scenario, "env": "wmr",
              "env_kwargs": dict(vec.env_kwargs), "alpha": [float(a) for a in vec.alpha], "baseline": vec.controller.baseline_spec,
              "reward": "cost", "divergence_penalty": "hold", "seed": int(seed), "frames_requested": int(frames),
              "hyperparameters": hp, "eval_seeds": seeds, "eval_every_frames": int(eval_every),
              "versions": versions(), "command": list(command) if command is not None else None}
    write_json(out / "config.json", config)
    experiment = run_experiment(task, algorithm, int(seed), overrides, run=False, baseline_start=False,
                                callbacks=[BaselineStart(math.exp(hp["log_std_init"])), _EvalCheckpoint(run)],
                                algorithm_config=algo, model_config=model)
    t0 = time.perf_counter()
    experiment.run()
    wall = time.perf_counter() - t0
    steps = int(experiment.total_frames) * int(meta["n_agents"])
    export_actor(actor_state(experiment.policy), out / "last",
                 dict(meta, timesteps=steps, eval_cost=run.history[-1]["cost"]), float(hp["log_std_init"]))
    best_rec = min(run.history, key=lambda h: h["cost"])
    config.update(wall_time_s=wall, trained_frames=int(experiment.total_frames), trained_timesteps=steps,
                  baseline_eval_cost=run.history[0]["cost"], best_eval=best_rec, last_eval=run.history[-1], out=str(out))
    write_json(out / "config.json", config)
    return config


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m agents.benchmarl_train``: one MAPPO or IPPO residual run (exit 2 on a usage error)."""
    p = argparse.ArgumentParser(prog="python -m agents.benchmarl_train",
                                description="MAPPO or IPPO (BenchMARL) on the WMR residual task over the tuned "
                                            "fixed-time baseline; writes checkpoints that ftform compare evaluates.")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="mappo",
                   help="mappo: a centralised critic on the state; ippo: a critic per agent (default mappo)")
    p.add_argument("--scenario", choices=sorted(_SCENARIOS), default="qbot_realistic")
    p.add_argument("--frames", type=bounded_int(1), default=1_000_000, help="team steps to train (default 1 000 000)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", required=True, help="the run directory")
    p.add_argument("--overwrite", action="store_true", help="replace the run in --out")
    p.add_argument("--eval-every", type=bounded_int(1), default=100_000, help="frames between evaluations (default 100 000)")
    p.add_argument("--eval-seeds", type=bounded_int(1), default=8)
    p.add_argument("--teams", type=bounded_int(1), default=DEFAULTS["teams"], help="teams in the batched env")
    p.add_argument("--frames-per-batch", type=bounded_int(1), default=DEFAULTS["frames_per_batch"])
    p.add_argument("--epochs", type=bounded_int(1), default=DEFAULTS["n_minibatch_iters"])
    p.add_argument("--minibatch", type=bounded_int(1), default=DEFAULTS["minibatch_size"])
    p.add_argument("--lr", type=positive_float, default=DEFAULTS["lr"])
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    hp = {"teams": args.teams, "frames_per_batch": args.frames_per_batch, "n_minibatch_iters": args.epochs,
          "minibatch_size": args.minibatch, "lr": args.lr}
    try:
        cfg = train_benchmarl(args.scenario, args.frames, args.seed, args.out, hp, args.eval_seeds, args.eval_every,
                              progress=not args.no_progress, overwrite=args.overwrite, algorithm=args.algorithm,
                              command=["python", "-m", "agents.benchmarl_train"] + list(sys.argv[1:] if argv is None else argv))
    except (OutputExistsError, UsageError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{args.algorithm} residual {args.scenario} seed {args.seed}: {cfg['trained_frames']} frames in {cfg['wall_time_s']:.0f} s; "
          f"eval J {cfg['baseline_eval_cost']:.4g} at the start, best {cfg['best_eval']['cost']:.4g}, "
          f"last {cfg['last_eval']['cost']:.4g}; {cfg['out']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
