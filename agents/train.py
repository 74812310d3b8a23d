"""``ftform train``: PPO, recurrent PPO or SAC residual (or pure-RL) agents on the shared-parameter
batch adapter, with a progress bar, TensorBoard logs, periodic deterministic
evaluation on fixed seeds (the comparison cost), the ``best`` / ``last`` checkpoints
and the exact ``config.json`` beside them.

Output directory (default ``out/train/<algo>_<mode>_<scenario>_seed<seed>``, one per
configuration; one that already holds a run is refused unless ``overwrite=True``, which
first removes every entry below)::

    DIR/config.json   algorithm + hyperparameters, env options, α, mode, seeds, versions,
                      the requested and the trained timesteps, and at the end the wall
                      time, steps/s and the best evaluation
    DIR/eval.json     the evaluation history (timesteps, mean cost and metrics)
    DIR/best/         the checkpoint with the lowest mean evaluation cost (the initial
                      policy included: in residual mode that is the baseline itself)
    DIR/last/         the final checkpoint
    DIR/tb/           TensorBoard logs (when tensorboard is installed)

Checkpoints are directories of a JSON manifest and safetensors weights
(:mod:`agents.loading`).  ``algo="recurrent_ppo"`` is sb3-contrib's ``RecurrentPPO`` with an
LSTM between the residual observation and the actor (and the critic) MLPs: the residual
then has a memory of its own observations, so it can filter the measurement noise and
keep track of the inputs still inside the actuator lag, which a function of one
observation cannot (needs the ``recurrent`` extra, ``pip install sb3-contrib``).

Timesteps count transitions (rows × steps); SB3 collects whole rollouts, so the run
trains :func:`effective_timesteps` of them (the request rounded up to a whole number of
PPO rollouts of ``n_steps`` × rows, or of SAC collection steps of ``train_freq`` × rows),
says so, and its progress bar counts to that number.  A rounding that more than doubles
the request is refused, unless what it trains is no more than one collection block of the
default settings (:func:`check_rounding`).

``config.json`` records the run's ``status``: ``"running"`` from the first write,
``"complete"`` once ``last/`` and the final record are written, ``"interrupted"`` after a
``KeyboardInterrupt`` (Ctrl-C) and ``"failed"`` after an error (with ``error``).  A run
killed without Python's handlers stays ``"running"``.  :func:`run_status` reads it; a run
written before the field is complete only if it holds ``last/``.  ``ftform curves`` and
``ftform compare`` refuse runs (and their checkpoints) that are not complete unless
``--allow-incomplete``.
"""
from __future__ import annotations

import copy
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

from baselines.io import RunDir, claim_out_dir, write_json

from .common import DEFAULT_MODEL, EVAL_SEED_BASE, make_env_kwargs, versions
from .residual import DEFAULT_ALPHA, PURE_ALPHA, initial_log_std

__all__ = ["DEFAULT_HYPERPARAMS", "PPO_V0_HYPERPARAMS", "DEFAULT_TEAMS", "ON_POLICY", "RECURRENT_POLICY_KEYS", "TRAIN_RESULTS", "train",
           "hyperparameters", "agent_metadata", "default_out", "effective_timesteps", "require_sb3_contrib",
           "MAX_ROUNDING", "check_rounding", "TrainInputError", "RUN_STATUSES", "run_status", "checkpoint_run_status"]

#: Entries of a training directory (the legacy zip names included): their presence marks
#: a directory as holding a run.
TRAIN_RESULTS = ("config.json", "eval.json", "best", "last", "tb", "best.zip", "last.zip")

#: Proposed hyperparameters for a ≤ 30 min run on 2 CPU cores (see docs/agents.md).  PPO's
#: are the recipe that does not drift from a tuned baseline (docs/drift.md): Monte-Carlo
#: advantages over whole-episode rollouts (λ = 1, n_steps 2048 > the 2000-step episode) and
#: a narrow clip range 0.05 (residual mode; pure RL keeps PPO_V0_HYPERPARAMS).
DEFAULT_HYPERPARAMS: Dict[str, Dict[str, Any]] = {
    "ppo": dict(learning_rate=3e-4, n_steps=2048, batch_size=2048, n_epochs=5, gamma=0.995, gae_lambda=1.0,
                clip_range=0.05, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5, target_kl=0.03,
                net_arch=[64, 64], activation="tanh"),
    # PPO's settings, and one LSTM of 32 units per actor and critic before their MLPs
    "recurrent_ppo": dict(learning_rate=3e-4, n_steps=256, batch_size=2048, n_epochs=5, gamma=0.995, gae_lambda=0.95,
                          clip_range=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5, target_kl=0.03,
                          net_arch=[64, 64], activation="tanh", lstm_hidden_size=32, n_lstm_layers=1,
                          shared_lstm=False, enable_critic_lstm=True),
    "sac": dict(learning_rate=3e-4, buffer_size=300_000, batch_size=256, tau=0.005, gamma=0.99, train_freq=1,
                gradient_steps=2, ent_coef="auto", net_arch=[64, 64], activation="relu"),
}
#: PPO's earlier defaults, which drift away from a tuned baseline (docs/drift.md): GAE
#: λ = 0.95 over 256-step rollouts and clip 0.2.  ``ftform train --hp n_steps=256 --hp
#: gae_lambda=0.95 --hp clip_range=0.2`` trains with them; the runs committed before the
#: change record them in their config.json.
PPO_V0_HYPERPARAMS: Dict[str, Any] = dict(n_steps=256, gae_lambda=0.95, clip_range=0.2)
#: Teams per adapter (rows = teams × N): many for the on-policy PPO, few for SAC whose
#: cost is the gradient steps, not the env.
DEFAULT_TEAMS = {"ppo": 16, "recurrent_ppo": 16, "sac": 8}
#: Hyperparameters of recurrent_ppo that are options of its policy (the LSTM), not of the algorithm.
RECURRENT_POLICY_KEYS = ("lstm_hidden_size", "n_lstm_layers", "shared_lstm", "enable_critic_lstm")
#: The on-policy algorithms (whole rollouts of n_steps × rows).
ON_POLICY = ("ppo", "recurrent_ppo")
#: learning_starts of SAC: none in residual mode (SB3 would act uniformly at random
#: before, i.e. a full ±α residual), 10 000 transitions for pure RL.
SAC_LEARNING_STARTS = {"residual": 0, "pure": 10_000}


def require_sb3_contrib() -> None:
    """Raise ``ImportError`` with the install line when sb3-contrib (``RecurrentPPO``) is missing."""
    import importlib.util

    if importlib.util.find_spec("sb3_contrib") is None:
        raise ImportError("algo 'recurrent_ppo' needs sb3-contrib: pip install 'ftform[recurrent]' "
                          "(or pip install sb3-contrib matching the installed stable-baselines3)")


def default_out(algo: str, mode: str, scenario: str, seed: int) -> Path:
    """The default output directory of a run: one per configuration."""
    return Path("out") / "train" / f"{algo}_{mode}_{scenario}_seed{int(seed)}"


def _block(algo: str, rows: int, hp: Mapping[str, Any]) -> int:
    """Transitions of one SB3 collection block: a PPO rollout or a SAC collection step."""
    if algo in ON_POLICY:
        return int(hp["n_steps"]) * int(rows)
    tf = hp.get("train_freq", 1)
    return (int(tf) if isinstance(tf, int) else 1) * int(rows)


def effective_timesteps(algo: str, timesteps: int, rows: int, hp: Mapping[str, Any]) -> int:
    """Transitions SB3 trains for a request of ``timesteps``: rounded up to whole PPO
    rollouts (``n_steps`` × rows) or SAC collection steps (``train_freq`` × rows)."""
    unit = _block(algo, rows, hp)
    return int(math.ceil(int(timesteps) / unit) * unit)


#: How much the rounding of ``timesteps`` may grow a request (beyond one default block).
MAX_ROUNDING = 2.0


class TrainInputError(ValueError):
    """A value :func:`train` refuses before it writes anything; ``flags`` names the
    command-line flags that set it."""

    def __init__(self, message: str, flags: str):
        super().__init__(message)
        self.flags = flags


def check_rounding(algo: str, timesteps: int, teams: int, n_agents: int, hp: Mapping[str, Any]) -> int:
    """The trained timesteps of a request (:func:`effective_timesteps`), or
    :class:`TrainInputError` when the rounding trains more than ``MAX_ROUNDING`` × the
    request and more than one collection block of the default teams and hyperparameters
    (so a tiny request on the default settings still runs one rollout, while
    ``--teams 100000 --timesteps 10``, one rollout of 76.8 M transitions, is refused)."""
    rows = int(teams) * int(n_agents)
    trained = effective_timesteps(algo, timesteps, rows, hp)
    default = _block(algo, DEFAULT_TEAMS[algo] * int(n_agents), DEFAULT_HYPERPARAMS[algo])
    if trained > max(MAX_ROUNDING * int(timesteps), default):
        unit = "n_steps" if algo in ON_POLICY else "train_freq"
        block = _block(algo, rows, hp)
        raise TrainInputError(
            f"{int(timesteps)} timesteps requested, but {algo.upper()} collects whole blocks of {unit} = "
            f"{hp.get(unit, 1)} steps × {rows} rows ({teams} teams × {n_agents} agents) = {block} transitions, so it "
            f"would train {trained}: more than {MAX_ROUNDING:g}× the request and more than one block of the default "
            f"settings ({default}); ask for at least {math.ceil(trained / MAX_ROUNDING)} timesteps, or fewer teams or a "
            f"smaller {unit}", flags=f"--timesteps/--teams/--hp {unit}")
    return trained


#: Values of ``config.json``'s ``status`` (see the module doc).
RUN_STATUSES = ("running", "complete", "interrupted", "failed")


def run_status(run) -> Optional[str]:
    """The status of the training run in directory ``run``: ``config.json``'s ``status``;
    for a run written before that field, ``"complete"`` if it holds ``last/`` (or
    ``last.zip``), else ``"incomplete"``.  None when ``run`` holds no readable
    ``config.json`` object (not a training run)."""
    run = Path(run)
    try:
        cfg = json.loads((run / "config.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(cfg, dict):
        return None
    status = cfg.get("status")
    if status is None:
        return "complete" if (run / "last").is_dir() or (run / "last.zip").is_file() else "incomplete"
    return str(status)


def checkpoint_run_status(checkpoint) -> Optional[Tuple[Path, str]]:
    """``(run directory, status)`` of the training run a checkpoint (``RUN/best``,
    ``RUN/last``, their zips or manifests) belongs to; None for a checkpoint outside a
    training run."""
    p = Path(checkpoint)
    if p.name == "ftform_agent.json":
        p = p.parent
    status = run_status(p.parent)
    return None if status is None else (p.parent, status)


#: Ranges of the hyperparameters checked before SB3 sees them: (kind, low, high).
_HP_RANGES = {
    "n_steps": ("int", 1, None), "batch_size": ("int", 1, None), "n_epochs": ("int", 1, None),
    "buffer_size": ("int", 1, None), "gradient_steps": ("int", 1, None), "train_freq": ("int", 1, None),
    "learning_starts": ("int", 0, None), "learning_rate": ("float", 0.0, None), "gamma": ("float", 0.0, 1.0),
    "gae_lambda": ("float", 0.0, 1.0), "tau": ("float", 0.0, 1.0), "clip_range": ("float", 0.0, None),
    "max_grad_norm": ("float", 0.0, None), "vf_coef": ("float", 0.0, None), "log_std_init": ("float", None, None),
    "lstm_hidden_size": ("int", 1, 4096), "n_lstm_layers": ("int", 1, 8),
    "shared_lstm": ("bool", None, None), "enable_critic_lstm": ("bool", None, None),
    "normalize_advantage": ("bool", None, None),
}


def _check_hp(k: str, v: Any) -> None:
    if k == "net_arch":
        if not (isinstance(v, list) and v and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in v)):
            raise ValueError(f"hyperparameter net_arch must be a list of layer widths (integers >= 1), got {v!r}")
        return
    if k == "activation":
        if v not in ("tanh", "relu"):
            raise ValueError(f"hyperparameter activation must be 'tanh' or 'relu', got {v!r}")
        return
    rng = _HP_RANGES.get(k)
    if rng is None:
        return
    kind, lo, hi = rng
    if kind == "bool":
        ok = isinstance(v, bool)
        what = "true or false"
    elif kind == "int":
        ok = isinstance(v, int) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)
        what = f"an integer >= {lo}" + ("" if hi is None else f" and <= {hi}")
    else:
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
              and (lo is None or v > lo) and (hi is None or v <= hi))
        what = "a finite number" + (f" in ({lo:g}, {hi:g}]" if hi is not None else f" > {lo:g}" if lo is not None else "")
    if not ok:
        raise ValueError(f"hyperparameter {k} must be {what}, got {v!r}")


def hyperparameters(algo: str, mode: str, overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The algorithm's JSON-able hyperparameters (defaults + overrides), each override
    checked against its range (``ValueError`` naming it); PPO in pure mode starts from
    :data:`PPO_V0_HYPERPARAMS`."""
    if algo not in DEFAULT_HYPERPARAMS:
        raise ValueError(f"algo must be one of {sorted(DEFAULT_HYPERPARAMS)}, got {algo!r}")
    if algo == "recurrent_ppo":
        require_sb3_contrib()
    hp = copy.deepcopy(DEFAULT_HYPERPARAMS[algo])
    if algo == "sac":
        hp["learning_starts"] = SAC_LEARNING_STARTS[mode]
    hp["log_std_init"] = initial_log_std(mode)
    if algo == "ppo" and mode == "pure":  # the recipe is for a residual on a baseline; pure RL was not measured with it
        hp.update(PPO_V0_HYPERPARAMS)
    for k, v in dict(overrides or {}).items():
        if k not in hp and k not in ("use_sde", "sde_sample_freq", "learning_starts", "target_entropy", "policy_delay",
                                     *(("normalize_advantage",) if algo in ON_POLICY else ())):
            raise ValueError(f"unknown {algo} hyperparameter {k!r}; known: {sorted(hp)}")
        _check_hp(k, v)
        hp[k] = v
    if hp.get("shared_lstm") and hp.get("enable_critic_lstm"):
        raise ValueError("hyperparameters shared_lstm and enable_critic_lstm are exclusive (a critic LSTM of its own, "
                         "or the actor's): set enable_critic_lstm=false with shared_lstm=true")
    return hp


def _build_model(algo: str, venv, hp: Mapping[str, Any], seed: int, tb: Optional[str]):
    import torch
    from stable_baselines3 import PPO, SAC

    hp = dict(hp)
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[hp.pop("activation")]
    net = list(hp.pop("net_arch"))
    log_std_init = float(hp.pop("log_std_init"))
    if algo == "ppo":
        pk = dict(net_arch=dict(pi=net, vf=net), activation_fn=act, log_std_init=log_std_init)
        model = PPO("MlpPolicy", venv, policy_kwargs=pk, seed=seed, tensorboard_log=tb, device="cpu", verbose=0, **hp)
    elif algo == "recurrent_ppo":
        from sb3_contrib import RecurrentPPO

        pk = dict(net_arch=dict(pi=net, vf=net), activation_fn=act, log_std_init=log_std_init,
                  **{k: hp.pop(k) for k in RECURRENT_POLICY_KEYS})
        model = RecurrentPPO("MlpLstmPolicy", venv, policy_kwargs=pk, seed=seed, tensorboard_log=tb, device="cpu",
                             verbose=0, **hp)
    else:
        pk = dict(net_arch=net, activation_fn=act)
        if hp.get("use_sde"):
            pk["log_std_init"] = log_std_init
        model = SAC("MlpPolicy", venv, policy_kwargs=pk, seed=seed, tensorboard_log=tb, device="cpu", verbose=0, **hp)
    from .residual import zero_init_residual_head

    zero_init_residual_head(model, log_std_init=log_std_init)
    return model


def agent_metadata(venv, algo: str, extra: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """What ``load_agent`` needs to rebuild and check the agent (see agents.loading)."""
    core = venv.core
    meta = {
        "algo": algo,
        "mode": venv.mode,
        "alpha": [float(a) for a in venv.alpha],
        "env": venv.env_family,
        "env_kwargs": dict(venv.env_kwargs),
        "n_agents": int(core.n),
        "obs_dim": int(core.obs_dim),
        "residual_obs_dim": int(venv.controller.obs_dim),
        "input_dim": int(core.input_dim),
        "action_dim": int(core.action_dim),
        "observer_sees_residual": bool(venv.controller.observer_sees_residual),
        "baseline": venv.controller.baseline_spec,
        "pure_action_scale": True,
        "prev_input": bool(venv.controller.prev_input),
        "body_frame": bool(venv.controller.body_frame),
        "versions": versions(),
    }
    meta.update(dict(extra or {}))
    return meta


def _evaluate(model, venv, seeds: Sequence[int]) -> Dict[str, Any]:
    """Deterministic episodes of ``model`` on the eval seeds (one batch core)."""
    from .loading import predictor
    from .metrics import episode_metrics, rollout, summarize
    from .residual import ResidualAgent

    fn = predictor(model)
    rows = episode_metrics(rollout(lambda e: ResidualAgent(e, residual_fn=fn, mode=venv.mode, alpha=venv.alpha,
                                                           observer_sees_residual=venv.controller.observer_sees_residual,
                                                           baseline_params=venv.controller.baseline_spec,
                                                           prev_input=venv.controller.prev_input,
                                                           body_frame=venv.controller.body_frame),
                                   venv.env_kwargs, seeds, env=venv.env_family, trajectory_team=None))
    s = summarize(rows)
    return {"cost": s["cost"]["mean"], "summary": s}


def _baseline_cost(venv, seeds) -> float:
    from .metrics import episode_metrics, rollout, summarize
    from .residual import build_baseline

    spec = venv.controller.baseline_spec
    rows = episode_metrics(rollout(lambda e: build_baseline(e, spec, venv.env_family), venv.env_kwargs, seeds,
                                   env=venv.env_family, trajectory_team=None))
    return summarize(rows)["cost"]["mean"]


def _callbacks(out: Path, venv, algo: str, eval_seeds, eval_every: int, total: int, progress: bool, meta_extra, history,
               patience: Optional[int] = None):
    from stable_baselines3.common.callbacks import BaseCallback

    from .loading import save_agent

    class EvalCheckpoint(BaseCallback):
        """Every ``eval_every`` timesteps (and at the start and the end): deterministic
        episodes on the fixed eval seeds; ``best`` when the mean cost improves.  With
        ``patience``, training stops once that many evaluations in a row have not improved
        on ``best`` (validation-based early stopping on the eval seeds, never on held-out
        ones); ``last`` is then the stopped policy."""

        def __init__(self):
            super().__init__()
            self.best = math.inf
            self.last_eval = -1
            self.since_best = 0
            self.stopped: Optional[int] = None

        def evaluate(self):
            t0 = time.perf_counter()
            r = _evaluate(self.model, venv, eval_seeds)
            cost = r["cost"]
            self.last_eval = self.num_timesteps
            rec = {"timesteps": int(self.num_timesteps), "cost": cost, "eval_wall_s": time.perf_counter() - t0,
                   "metrics": {k: v["mean"] for k, v in r["summary"].items()}}
            history.append(rec)
            self.logger.record("eval/cost", cost)
            for k in ("iae", "energy", "chattering", "diverged"):
                self.logger.record(f"eval/{k}", rec["metrics"][k])
            if cost < self.best:
                self.best = cost
                self.since_best = 0
                rec["best"] = True
                save_agent(self.model, out / "best", agent_metadata(venv, algo, dict(meta_extra, timesteps=int(self.num_timesteps),
                                                                                     eval_cost=cost)))
            else:
                self.since_best += 1
            self.logger.record("eval/best_cost", self.best)
            write_json(out / "eval.json", history)

        def _on_training_start(self):
            self.evaluate()

        def _on_rollout_start(self):
            # between a policy update and the next data collection (PPO: once per
            # rollout; SAC: every train_freq steps), so an evaluation sees an updated policy
            if self.num_timesteps - self.last_eval >= eval_every:
                self.evaluate()

        def _on_step(self):
            if patience is not None and self.since_best >= patience:
                if self.stopped is None:  # the policy is the one just evaluated: the first step of a rollout
                    self.stopped = self.last_eval
                return False
            return True

        def _on_training_end(self):
            if self.last_eval != self.num_timesteps and self.stopped is None:
                self.evaluate()

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None

        def _on_training_start(self):
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="step", desc=f"{algo} {venv.mode}", file=sys.stderr, dynamic_ncols=True)

        def _on_step(self):
            self.bar.update(max(0, min(self.training_env.num_envs, total - self.bar.n)))
            if history:
                self.bar.set_postfix(cost=f"{history[-1]['cost']:.4g}", refresh=False)
            return True

        def _on_training_end(self):
            self.bar.close()

    cbs = [EvalCheckpoint()]
    if progress:
        import importlib.util

        if importlib.util.find_spec("tqdm") is not None:
            cbs.append(Progress())
    return cbs


def train(algo: str = "ppo", scenario: str = "ideal", timesteps: int = 100_000, seed: int = 0, out=None,
          pure_rl: bool = False, teams: Optional[int] = None, alpha=None, env: str = DEFAULT_MODEL,
          env_overrides: Optional[Mapping[str, Any]] = None, hyperparams: Optional[Mapping[str, Any]] = None,
          eval_seeds: int = 8, eval_every: Optional[int] = None, reward: str = "cost", reward_scale: float = 1.0, tracking_weight: float = 1.0,
          chattering_weight: float = 1.0,
          progress: bool = True, tensorboard: bool = True, command: Optional[Sequence[str]] = None,
          overwrite: bool = False, divergence_penalty: str = "bound",
          baseline_params: Optional[str] = None, prev_input: bool = True, body_frame: bool = False,
          patience: Optional[int] = None, callbacks: Sequence[Any] = ()) -> Dict[str, Any]:
    """Train one agent; returns the final config dict (also in ``out/config.json``).

    ``out`` defaults to :func:`default_out`; a directory that already holds a run is
    refused (:class:`baselines.io.OutputExistsError`) unless ``overwrite``.  Bad values
    raise ``ValueError`` naming the parameter before anything is written.
    ``patience``: stop once that many evaluations in a row have not improved on the best
    eval-seed cost (None: train the whole budget); ``config.json`` records where it
    stopped (``stopped_early_at``) and ``last`` is the stopped policy.
    ``callbacks``: further SB3 callbacks, run after the evaluation's (a study's probes of
    the training; they are not recorded in ``config.json``)."""
    import torch

    from .loading import save_agent
    from .vec_adapter import FormationVecEnv

    mode = "pure" if pure_rl else "residual"
    if alpha is None:
        alpha = PURE_ALPHA if pure_rl else DEFAULT_ALPHA
    for name, v, lo in (("timesteps", timesteps, 1), ("eval_seeds", eval_seeds, 1), ("teams", teams, 1),
                        ("eval_every", eval_every, 1), ("seed", seed, 0), ("patience", patience, 1)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < lo):
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    for name, v, strict in (("tracking_weight", tracking_weight, True), ("reward_scale", reward_scale, True),
                            ("chattering_weight", chattering_weight, False)):
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (strict and v == 0):
            raise ValueError(f"{name} must be a finite number {'>' if strict else '>='} 0, got {v!r}")
    env_kwargs = make_env_kwargs(scenario, env, env_overrides)
    teams = int(teams if teams is not None else DEFAULT_TEAMS[algo])
    hp = hyperparameters(algo, mode, hyperparams)
    from .common import make_core

    probe = make_core(env_kwargs, 1, env)
    requested = int(timesteps)
    timesteps = check_rounding(algo, requested, teams, probe.n, hp)  # before the adapter allocates the teams
    venv = FormationVecEnv(env_kwargs, teams=teams, mode=mode, alpha=alpha, env=env, reward=reward, reward_scale=reward_scale,
                           tracking_weight=tracking_weight, chattering_weight=chattering_weight,
                           divergence_penalty=divergence_penalty,
                           baseline_params=baseline_params, prev_input=prev_input, body_frame=body_frame)
    out = Path(default_out(algo, mode, scenario, seed) if out is None else out)
    RunDir(out, TRAIN_RESULTS, "train", overwrite=overwrite).check()  # refuse a used --out before any work
    from .loading import check_agent_setup

    try:  # one control step: what the baseline refuses only when it first acts (an unstable observer at dt)
        check_agent_setup(probe, mode, venv.alpha, venv.controller.baseline_spec, prev_input=prev_input,
                          body_frame=body_frame, observer_sees_residual=venv.controller.observer_sees_residual)
    except (TypeError, ValueError, KeyError) as e:
        raise TrainInputError(f"the {'baseline' if mode == 'residual' else 'agent'} cannot run in this env "
                              f"(dt = {probe.config.dt:g} s): {e}",
                              flags="--env-kwargs/--scenario" + ("/--baseline-params" if mode == "residual" else "")) from None
    torch.set_num_threads(1)
    seeds = [EVAL_SEED_BASE + i for i in range(int(eval_seeds))]
    if timesteps != requested:
        unit = "n_steps" if algo in ON_POLICY else "train_freq"
        print(f"timesteps: {requested} requested, {timesteps} trained ({algo.upper()} collects whole blocks of "
              f"{unit} = {hp.get(unit, 1)} steps × {venv.num_envs} rows)", file=sys.stderr)
    if eval_every is None:
        eval_every = max(int(timesteps) // 10, venv.num_envs)
    tb = None
    if tensorboard:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is not None:
            tb = str(out / "tb")
        else:
            print("tensorboard is not installed (pip install tensorboard): no TensorBoard logs", file=sys.stderr)
    config = {
        "status": "running",
        "algo": algo,
        "mode": mode,
        "scenario": scenario,
        "env": env,
        "env_kwargs": env_kwargs,
        "alpha": [float(a) for a in venv.alpha],
        "teams": teams,
        "rows": venv.num_envs,
        "reward": reward,
        "reward_scale": reward_scale,
        "tracking_weight": tracking_weight,
        "chattering_weight": chattering_weight,
        "divergence_penalty": divergence_penalty,
        "divergence_penalty_per_step_left": venv._penalty_per_step,
        "prev_input": bool(prev_input),
        "body_frame": bool(body_frame),
        "baseline": venv.controller.baseline_spec,
        "seed": int(seed),
        "training_team_seeds": f"seed + k, k = 0 … {teams - 1} (auto-resets: SeedSequence([seed + k, episode]))",
        "timesteps_requested": requested,
        "timesteps": int(timesteps),
        "hyperparameters": hp,
        "eval_seeds": seeds,
        "eval_every": int(eval_every),
        "patience": None if patience is None else int(patience),
        "sizes": {"n_agents": venv.core.n, "obs_dim": venv.core.obs_dim, "residual_obs_dim": venv.controller.obs_dim,
                  "input_dim": venv.core.input_dim, "action_dim": venv.core.action_dim},
        "versions": versions(),
        "command": list(command) if command is not None else None,
        "torch_threads": torch.get_num_threads(),
    }
    from stable_baselines3.common.vec_env import VecMonitor

    try:
        model = _build_model(algo, VecMonitor(venv), hp, int(seed), tb)
    except (TypeError, ValueError, AssertionError, KeyError) as e:
        raise ValueError(f"hyperparameters refused by SB3 ({type(e).__name__}: {e}); hyperparameters = {hp}") from None
    # nothing is written before every value has been accepted
    claim_out_dir(out, TRAIN_RESULTS, "train", overwrite=overwrite)
    # every scalar setting SB3 resolved (its defaults included), for the exact record
    config["sb3_resolved"] = {k: v for k, v in sorted(vars(model).items())
                              if not k.startswith("_") and isinstance(v, (bool, int, float, str)) and k != "num_timesteps"}
    write_json(out / "config.json", config)
    history: list = []
    meta_extra = {"training": {k: config[k] for k in ("scenario", "seed", "reward", "teams", "hyperparameters")}}
    t0 = time.perf_counter()
    try:
        if mode == "residual":
            config["baseline_eval_cost"] = _baseline_cost(venv, seeds)
        cbs = _callbacks(out, venv, algo, seeds, int(eval_every), int(timesteps), progress, meta_extra, history,
                         patience) + list(callbacks)
        t0 = time.perf_counter()
        model.learn(total_timesteps=int(timesteps), callback=cbs, tb_log_name=algo, progress_bar=False)
        wall = time.perf_counter() - t0
        save_agent(model, out / "last", agent_metadata(venv, algo, dict(meta_extra, timesteps=int(model.num_timesteps),
                                                                           eval_cost=history[-1]["cost"] if history else None)))
    except BaseException as e:
        # the run stays in place (best/ is worth keeping) but says that it did not finish
        interrupted = isinstance(e, KeyboardInterrupt)
        config.update(status="interrupted" if interrupted else "failed", stopped_at_timesteps=int(model.num_timesteps),
                      wall_time_s=time.perf_counter() - t0, best_eval=min(history, key=lambda h: h["cost"]) if history else None,
                      out=str(out))
        if not interrupted:
            config["error"] = f"{type(e).__name__}: {e}"
        write_json(out / "config.json", config)
        if interrupted:
            print(f"training interrupted at {model.num_timesteps} timesteps: {out / 'config.json'} records "
                  f"\"status\": \"interrupted\" (ftform curves and compare refuse the run unless --allow-incomplete)",
                  file=sys.stderr)
        raise
    best = min(history, key=lambda h: h["cost"]) if history else None
    config.update(wall_time_s=wall, steps_per_s=model.num_timesteps / wall if wall > 0 else None,
                  trained_timesteps=int(model.num_timesteps), best_eval=best, last_eval=history[-1] if history else None,
                  protocol_overflows=venv.protocol_overflows, stopped_early_at=cbs[0].stopped)
    config["out"] = str(out)
    config["status"] = "complete"
    write_json(out / "config.json", config)
    return config
