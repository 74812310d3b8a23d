"""``ftform train --engine rllib``: residual PPO on RLlib's new API stack.

The task is :class:`agents.wrappers.ResidualParallelEnv` (the residual on top of the
env family's fixed-time baseline, the same residual observation and action as the SB3
adapter), behind RLlib's ``ParallelPettingZooEnv``, with the rewards replaced by the
comparison cost's density (:class:`agents.metrics.CostReward`, as ``ftform train
--reward cost``) and the same divergence penalty (minus the per-step cost bound times
the steps left when a team diverges or its baseline refuses a protocol message).  All
followers map to ONE shared RLModule (parameter sharing, as the SB3 adapter's rows).

The module is RLlib's default PPO module with the SB3 agent's architecture: separate
actor and critic MLPs (``fcnet_hiddens`` = ``net_arch``, tanh), linear heads and a
state-independent log-std (``free_log_std``).  Its tensors map one to one onto SB3's
``ActorCriticPolicy`` (:data:`RLLIB_TO_SB3`), so a trained module is written as an
ordinary checkpoint directory (JSON manifest + safetensors, ``algo: "ppo"``,
``training.engine: "rllib"``) that ``ftform compare`` and :func:`agents.loading.load_agent`
load like any other agent, without unpickling.  As in ``ftform train``, the action
head starts at zero and the log-std at ``log_std_init``, so the initial policy is the
baseline, and ``best`` is the evaluation with the lowest mean comparison cost.

Ray is local by default (``num_cpus`` = env runners + 1); ``address`` joins a cluster
(the package must be installed on every node).

Output directory (default ``out/train/rllib_ppo_residual_<scenario>_seed<seed>``)::

    DIR/config.json   engine, RLlib/Ray versions, hyperparameters, env options, α, seeds,
                      iterations, timesteps, wall time, best and last evaluation
    DIR/eval.json     the evaluation history (timesteps, mean cost and metrics)
    DIR/best/, last/  checkpoint directories (agents.loading)
"""
from __future__ import annotations

import copy
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

from baselines.io import RunDir, UsageError, claim_out_dir, write_json

from .common import DEFAULT_MODEL, EVAL_SEED_BASE, make_env_kwargs, versions
from .residual import DEFAULT_ALPHA, alpha_vector, initial_log_std

__all__ = ["RLLIB_DEFAULTS", "RLLIB_TO_SB3", "ENV_NAME", "MODULE_ID", "CostShapedResidualEnv", "make_rllib_env",
           "ppo_config", "sb3_state_dict", "export_checkpoint", "train_rllib", "rllib_hyperparameters", "default_out"]

#: Name of the env in RLlib's registry and of the one shared module.
ENV_NAME = "ftform_residual"
MODULE_ID = "shared_follower"

#: PPO settings, chosen to match SB3 PPO under ``agents.train.PPO_V0_HYPERPARAMS`` (the settings of
#: the committed RLlib-vs-SB3 comparison; ``ftform train``'s default residual recipe differs):
#: 4096 team steps per iteration (SB3: n_steps 256 × 16 teams), minibatches of 2048 agent
#: transitions, 5 epochs, clip 0.2, GAE 0.95, γ 0.995, no entropy bonus, no KL penalty and
#: no value clipping (SB3 has neither; its target_kl early stop has no RLlib counterpart).
RLLIB_DEFAULTS: Dict[str, Any] = dict(lr=3e-4, gamma=0.995, lambda_=0.95, clip_param=0.2, entropy_coeff=0.0,
                                      vf_loss_coeff=0.5, grad_clip=0.5, num_epochs=5, minibatch_size=2048,
                                      train_batch_size=4096, rollout_fragment_length="auto", net_arch=[64, 64])

_INT_HP = {"num_epochs": 1, "minibatch_size": 1, "train_batch_size": 1}
_FLOAT_HP = {"lr": (0.0, None), "gamma": (0.0, 1.0), "lambda_": (0.0, 1.0), "clip_param": (0.0, None),
             "entropy_coeff": (None, None), "vf_loss_coeff": (None, None), "grad_clip": (0.0, None)}


def default_out(scenario: str, seed: int) -> Path:
    """The default output directory of an RLlib run."""
    return Path("out") / "train" / f"rllib_ppo_residual_{scenario}_seed{int(seed)}"


def rllib_hyperparameters(overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """:data:`RLLIB_DEFAULTS` with ``overrides``, each checked (``ValueError`` naming it)."""
    hp = copy.deepcopy(RLLIB_DEFAULTS)
    for k, v in dict(overrides or {}).items():
        if k not in hp:
            raise ValueError(f"unknown rllib hyperparameter {k!r}; known: {sorted(hp)}")
        if k in _INT_HP:
            if isinstance(v, bool) or not isinstance(v, int) or v < _INT_HP[k]:
                raise ValueError(f"hyperparameter {k} must be an integer >= {_INT_HP[k]}, got {v!r}")
        elif k in _FLOAT_HP:
            lo, hi = _FLOAT_HP[k]
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or (lo is not None and v <= lo) or (hi is not None and v > hi)):
                rng = f" in ({lo:g}, {hi:g}]" if hi is not None else (f" > {lo:g}" if lo is not None else "")
                raise ValueError(f"hyperparameter {k} must be a finite number{rng}, got {v!r}")
        elif k == "net_arch":
            if not (isinstance(v, list) and v and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in v)):
                raise ValueError(f"hyperparameter net_arch must be a list of layer widths (integers >= 1), got {v!r}")
        elif k == "rollout_fragment_length":
            if v != "auto" and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise ValueError(f"hyperparameter rollout_fragment_length must be 'auto' or an integer >= 1, got {v!r}")
        hp[k] = v
    return hp


# --------------------------------------------------------------------------- the env
class CostShapedResidualEnv:
    """A :class:`~agents.wrappers.ResidualParallelEnv` whose rewards are the comparison
    cost's density per agent (``CostReward``, tracking weight ``tracking_weight``), with
    the divergence penalty of the SB3 adapter: on a team's termination, or when the
    baseline refuses a protocol message (the episode then ends there, every agent
    terminated, with the last observations), each agent gets ``−c̄ · steps left``
    (c̄ = the per-step cost bound).  Everything else is the residual env's."""

    def __init__(self, env_kwargs: Mapping[str, Any], env: str = DEFAULT_MODEL, alpha=DEFAULT_ALPHA, tracking_weight: float = 1.0):
        from ftform_env.model_registry import v0_module

        from .metrics import CostReward
        from .wrappers import ResidualParallelEnv

        module = v0_module(env)
        base = module.parallel_env(**dict(env_kwargs))
        self.par = ResidualParallelEnv(base, None, alpha=alpha)
        core = base.core
        self.core = core
        self.possible_agents = list(self.par.possible_agents)
        self.observation_spaces = self.par.observation_spaces
        self.action_spaces = self.par.action_spaces
        self.metadata = self.par.metadata
        self.render_mode = None
        self._scale = np.asarray(self.par.controller.input_scale, dtype=np.float64).reshape(-1)[: core.input_dim]
        self._cost = CostReward(1, core.n, core.input_dim, core.config.dt, core.horizon, tracking_weight=tracking_weight)
        self.step_cost_bound = self._cost.step_bound(core.config.divergence_radius, self._scale)
        self.max_cycles = int(core.config.max_cycles)
        self._obs = None
        self._steps = 0
        self.protocol_overflows = 0

    @property
    def agents(self):
        return self.par.agents

    def observation_space(self, agent):
        return self.par.observation_space(agent)

    def action_space(self, agent):
        return self.par.action_space(agent)

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, infos = self.par.reset(seed=seed, options=options)
        self._cost.reset()
        self._obs = obs
        self._steps = 0
        return obs, infos

    def step(self, actions):
        from .metrics import position_error

        agents = list(self.par.agents)
        try:
            obs, _, term, trunc, infos = self.par.step(actions)
        except ValueError as e:
            if "message_bound" not in str(e):
                raise
            # the baseline refused a protocol message: a divergence of the team
            self.protocol_overflows += 1
            self._steps += 1
            pen = -self.step_cost_bound * max(self.max_cycles - self._steps, 1)
            return (dict(self._obs), {a: pen for a in agents}, {a: True for a in agents}, {a: False for a in agents},
                    {a: {"protocol_overflow": True} for a in agents})
        self._steps += 1
        I = self.core.input_dim
        act = self.par.controller.last["action"]
        u = np.clip(act[..., :I], -1.0, 1.0) * self._scale
        rew = self._cost(position_error(self.core.formation_error()), u)[0]
        out = {a: float(rew[i]) for i, a in enumerate(self.possible_agents) if a in obs}
        if any(term.values()):
            left = max(self.max_cycles - self._steps, 0)
            for a in out:
                out[a] -= self.step_cost_bound * left
        self._obs = obs
        return obs, out, term, trunc, infos

    def state(self):
        return self.par.state()

    def render(self, *args, **kwargs):
        return None

    def close(self):
        self.par.close()


def make_rllib_env(config: Mapping[str, Any]):
    """RLlib's env creator: ``config`` holds ``env_kwargs``, ``env``, ``alpha`` and
    ``tracking_weight``; returns a ``ParallelPettingZooEnv`` of :class:`CostShapedResidualEnv`."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(CostShapedResidualEnv(config["env_kwargs"], config.get("env", DEFAULT_MODEL),
                                                       config.get("alpha", DEFAULT_ALPHA), config.get("tracking_weight", 1.0)))


# --------------------------------------------------------------------------- RLlib config
def _shared_module(*args, **kwargs) -> str:
    """The policy mapping: every follower → the one shared module."""
    return MODULE_ID


def ppo_config(env_config: Mapping[str, Any], hp: Mapping[str, Any], num_env_runners: int, seed: int):
    """The ``PPOConfig`` of a run (new API stack, one shared torch module, local learner)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    model = DefaultModelConfig(fcnet_hiddens=list(hp["net_arch"]), fcnet_activation="tanh", vf_share_layers=False,
                               free_log_std=True, head_fcnet_hiddens=[])
    return (PPOConfig()
            .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
            .environment(ENV_NAME, env_config=dict(env_config))
            .framework("torch")
            .env_runners(num_env_runners=int(num_env_runners), num_envs_per_env_runner=1,
                         rollout_fragment_length=hp["rollout_fragment_length"], num_cpus_per_env_runner=1)
            .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_shared_module)
            .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: RLModuleSpec(model_config=model)}))
            .training(lr=hp["lr"], gamma=hp["gamma"], lambda_=hp["lambda_"], clip_param=hp["clip_param"],
                      entropy_coeff=hp["entropy_coeff"], vf_loss_coeff=hp["vf_loss_coeff"], grad_clip=hp["grad_clip"],
                      grad_clip_by="global_norm", num_epochs=hp["num_epochs"], minibatch_size=hp["minibatch_size"],
                      train_batch_size_per_learner=hp["train_batch_size"], use_kl_loss=False, vf_clip_param=float("inf"))
            .learners(num_learners=0)
            .debugging(seed=int(seed), log_level="ERROR")
            .reporting(metrics_num_episodes_for_smoothing=1))


# --------------------------------------------------------------------------- weights
#: RLlib default PPO module tensor → SB3 ActorCriticPolicy tensor (``{k}`` = Linear index 0, 2, 4 …).
RLLIB_TO_SB3 = {
    "encoder.actor_encoder.net.mlp.{k}.weight": "mlp_extractor.policy_net.{k}.weight",
    "encoder.actor_encoder.net.mlp.{k}.bias": "mlp_extractor.policy_net.{k}.bias",
    "encoder.critic_encoder.net.mlp.{k}.weight": "mlp_extractor.value_net.{k}.weight",
    "encoder.critic_encoder.net.mlp.{k}.bias": "mlp_extractor.value_net.{k}.bias",
    "pi.net.mlp.0.weight": "action_net.weight",
    "pi.net.mlp.0.bias": "action_net.bias",
    "pi.log_std": "log_std",
    "vf.net.mlp.0.weight": "value_net.weight",
    "vf.net.mlp.0.bias": "value_net.bias",
}
#: RLlib bookkeeping tensors that carry no weights (clip constants).
_RLLIB_CONSTANTS = ("pi.log_std_clip_param_const", "vf.log_std_clip_param_const")


def sb3_state_dict(rllib_state: Mapping[str, Any], n_layers: int) -> Dict[str, np.ndarray]:
    """The SB3 ``ActorCriticPolicy`` state of an RLlib default PPO module's state
    (``n_layers`` hidden layers); a ``ValueError`` naming any tensor left over or missing."""
    names = {}
    for src, dst in RLLIB_TO_SB3.items():
        if "{k}" in src:
            for j in range(n_layers):
                names[src.format(k=2 * j)] = dst.format(k=2 * j)
        else:
            names[src] = dst
    state = {k: np.asarray(v) for k, v in rllib_state.items() if k not in _RLLIB_CONSTANTS}
    missing, extra = sorted(set(names) - set(state)), sorted(set(state) - set(names))
    if missing or extra:
        raise ValueError(f"the RLlib module does not have the expected layout: missing {missing}, unexpected {extra}")
    return {names[k]: np.array(v, dtype=np.float32) for k, v in state.items()}


def _module_state(algo) -> Dict[str, np.ndarray]:
    """The learner's shared module tensors as numpy (the weights being trained)."""
    state = algo.learner_group.get_weights(module_ids=[MODULE_ID])[MODULE_ID]
    return {k: np.array(v.detach().cpu().numpy() if hasattr(v, "detach") else v) for k, v in state.items()}


def _init_residual_head(algo, log_std_init: float) -> None:
    """Zero action head and ``log_std_init`` on the learner, then synced to the env
    runners: the initial policy's mean is the baseline (as ``zero_init_residual_head``)."""
    state = _module_state(algo)
    for k in ("pi.net.mlp.0.weight", "pi.net.mlp.0.bias"):
        state[k] = np.zeros_like(state[k])
    state["pi.log_std"] = np.full_like(state["pi.log_std"], float(log_std_init))
    algo.learner_group.set_weights({MODULE_ID: state})
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)


def sb3_policy(state: Mapping[str, np.ndarray], obs_dim: int, input_dim: int, net_arch: Sequence[int], log_std_init: float):
    """An SB3 ``ActorCriticPolicy`` holding the RLlib module's weights, and its kwargs."""
    from .loading import ppo_policy_from_state

    return ppo_policy_from_state(sb3_state_dict(state, len(net_arch)), obs_dim, input_dim,
                                 {"pi": list(net_arch), "vf": list(net_arch)}, log_std_init)


def export_checkpoint(state: Mapping[str, np.ndarray], path, meta: Mapping[str, Any], net_arch: Sequence[int],
                      log_std_init: float) -> str:
    """Write an RLlib module's state as a checkpoint directory (agents.loading format)."""
    from .loading import ExportedPolicy, save_agent

    policy, kwargs = sb3_policy(state, meta["residual_obs_dim"], meta["input_dim"], net_arch, log_std_init)
    return save_agent(ExportedPolicy(policy, kwargs), path, meta)


# --------------------------------------------------------------------------- training
def _evaluate(policy, env_kwargs, env, alpha, seeds) -> Dict[str, Any]:
    from .loading import predictor
    from .metrics import episode_metrics, rollout, summarize
    from .residual import ResidualAgent

    fn = predictor(policy)
    rows = episode_metrics(rollout(lambda e: ResidualAgent(e, residual_fn=fn, mode="residual", alpha=alpha),
                                   env_kwargs, seeds, env=env, trajectory_team=None))
    s = summarize(rows)
    return {"cost": s["cost"]["mean"], "summary": s}


def train_rllib(scenario: str = "ideal", timesteps: int = 200_000, seed: int = 0, out=None, num_env_runners: int = 1,
                address: Optional[str] = None, alpha=DEFAULT_ALPHA, env: str = DEFAULT_MODEL,
                env_overrides: Optional[Mapping[str, Any]] = None, hyperparams: Optional[Mapping[str, Any]] = None,
                eval_seeds: int = 8, eval_every: Optional[int] = None, tracking_weight: float = 1.0,
                progress: bool = True, command: Optional[Sequence[str]] = None, overwrite: bool = False) -> Dict[str, Any]:
    """Train one residual PPO agent with RLlib; returns the final config (``out/config.json``).

    Parameters
    ----------
    scenario, env, env_overrides : the env (as ``ftform train``).
    timesteps : int
        Agent transitions (team steps × followers), rounded up to whole iterations of
        ``train_batch_size`` team steps (the rounding is reported).
    seed : int
        RLlib's seed (env runners and module initialisation).
    num_env_runners : int
        Remote env runners (Ray actors of one CPU) sampling in parallel; 0 samples in
        the driver.
    address : str, optional
        Join the Ray cluster at this address; default a local Ray with
        ``num_env_runners + 1`` CPUs.  An already initialised Ray is used as it is.
    alpha, tracking_weight : the residual gain and the cost reward's tracking weight.
    hyperparams : overrides of :data:`RLLIB_DEFAULTS`.
    eval_seeds, eval_every : evaluation episodes (seeds ``EVAL_SEED_BASE + i``) and
        transitions between evaluations (default: a tenth of the run, at least one
        iteration).
    out, overwrite : the run directory, refused if it holds a run unless ``overwrite``.

    Raises
    ------
    ValueError
        A bad value, named, before anything is written.
    UsageError
        Ray or RLlib is not installed, or the cluster cannot be joined.
    """
    from baselines.tasks import init_ray, require_ray

    from .common import make_core
    from .train import TRAIN_RESULTS

    for name, v, lo in (("timesteps", timesteps, 1), ("eval_seeds", eval_seeds, 1), ("eval_every", eval_every, 1),
                        ("seed", seed, 0), ("num_env_runners", num_env_runners, 0)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < lo):
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    if not (isinstance(tracking_weight, (int, float)) and math.isfinite(tracking_weight) and tracking_weight > 0):
        raise ValueError(f"tracking_weight must be a finite number > 0, got {tracking_weight!r}")
    hp = rllib_hyperparameters(hyperparams)
    env_kwargs = make_env_kwargs(scenario, env, env_overrides)
    core = make_core(env_kwargs, 1, env)
    alpha_v = alpha_vector(alpha, core.input_dim)
    out = Path(default_out(scenario, seed) if out is None else out)
    RunDir(out, TRAIN_RESULTS, "train", overwrite=overwrite).check()
    ray = require_ray()
    try:
        import ray.rllib  # noqa: F401
        from ray.tune.registry import register_env
    except ImportError as e:
        raise UsageError(f"--engine rllib needs RLlib: pip install 'ftform[ray]' ({e})") from None
    import torch

    torch.set_num_threads(1)
    N = int(core.n)
    per_iter = int(hp["train_batch_size"]) * N
    iterations = max(1, math.ceil(int(timesteps) / per_iter))
    trained_target = iterations * per_iter
    if trained_target != timesteps:
        print(f"timesteps: {timesteps} requested, about {trained_target} trained (RLlib trains whole iterations of "
              f"train_batch_size = {hp['train_batch_size']} team steps × {N} followers)", file=sys.stderr)
    if eval_every is None:
        eval_every = max(trained_target // 10, per_iter)
    env_config = {"env_kwargs": env_kwargs, "env": env, "alpha": [float(a) for a in alpha_v],
                  "tracking_weight": float(tracking_weight)}
    probe = CostShapedResidualEnv(env_kwargs, env, alpha_v, tracking_weight)
    obs_dim = int(probe.par.controller.obs_dim)
    log_std_init = initial_log_std("residual")
    seeds = [EVAL_SEED_BASE + i for i in range(int(eval_seeds))]
    started = init_ray(address, None if address is not None else int(num_env_runners) + 1)
    try:
        register_env(ENV_NAME, make_rllib_env)
        cfg = ppo_config(env_config, hp, num_env_runners, seed)
        try:
            algo = cfg.build_algo()
        except (TypeError, ValueError, KeyError) as e:
            raise ValueError(f"hyperparameters refused by RLlib ({type(e).__name__}: {e}); hyperparameters = {hp}") from None
        claim_out_dir(out, TRAIN_RESULTS, "train", overwrite=overwrite)
        config = {
            "engine": "rllib", "algo": "ppo", "mode": "residual", "scenario": scenario, "env": env,
            "env_kwargs": env_kwargs, "alpha": env_config["alpha"], "reward": "cost", "tracking_weight": float(tracking_weight),
            "divergence_penalty": "bound", "divergence_penalty_per_step_left": probe.step_cost_bound,
            "seed": int(seed), "num_env_runners": int(num_env_runners), "ray_address": address,
            "timesteps_requested": int(timesteps), "iterations": iterations, "hyperparameters": hp,
            "log_std_init": log_std_init, "eval_seeds": seeds, "eval_every": int(eval_every),
            "sizes": {"n_agents": N, "obs_dim": int(core.obs_dim), "residual_obs_dim": obs_dim,
                      "input_dim": int(core.input_dim), "action_dim": int(core.action_dim)},
            "versions": dict(versions(), ray=ray.__version__),
            "command": list(command) if command is not None else None,
        }
        write_json(out / "config.json", config)
        meta = {"algo": "ppo", "mode": "residual", "alpha": env_config["alpha"], "env": env, "env_kwargs": env_kwargs,
                "n_agents": N, "obs_dim": int(core.obs_dim), "residual_obs_dim": obs_dim, "input_dim": int(core.input_dim),
                "action_dim": int(core.action_dim), "observer_sees_residual": True, "versions": config["versions"],
                "training": {"engine": "rllib", "scenario": scenario, "seed": int(seed), "reward": "cost",
                             "num_env_runners": int(num_env_runners), "hyperparameters": hp}}
        _init_residual_head(algo, log_std_init)
        history: list = []
        best = {"cost": math.inf}

        def evaluate(steps: int, it: int, state) -> None:
            t0 = time.perf_counter()
            policy, _ = sb3_policy(state, obs_dim, core.input_dim, hp["net_arch"], log_std_init)
            r = _evaluate(policy, env_kwargs, env, alpha_v, seeds)
            rec = {"timesteps": int(steps), "iteration": it, "cost": r["cost"], "eval_wall_s": time.perf_counter() - t0,
                   "metrics": {k: v["mean"] for k, v in r["summary"].items()}}
            if r["cost"] < best["cost"]:
                best["cost"] = r["cost"]
                rec["best"] = True
                export_checkpoint(state, out / "best", dict(meta, timesteps=int(steps), eval_cost=r["cost"]),
                                  hp["net_arch"], log_std_init)
            history.append(rec)
            write_json(out / "eval.json", history)

        evaluate(0, 0, _module_state(algo))
        bar = None
        if progress:
            try:
                from tqdm import tqdm

                bar = tqdm(total=iterations, unit="iter", desc="rllib ppo residual", file=sys.stderr, dynamic_ncols=True)
            except ImportError:
                bar = None
        steps, last_eval, returns = 0, 0, []
        t0 = time.perf_counter()
        for it in range(1, iterations + 1):
            res = algo.train()
            steps = int(_agent_steps(res, steps, per_iter))
            er = res.get("env_runners", {}) or {}
            returns.append({"iteration": it, "timesteps": steps, "episode_return_mean": _finite_or_none(er.get("episode_return_mean"))})
            if steps - last_eval >= eval_every or it == iterations:
                evaluate(steps, it, _module_state(algo))
                last_eval = steps
            if bar is not None:
                bar.update(1)
                bar.set_postfix(cost=f"{history[-1]['cost']:.4g}", refresh=False)
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        state = _module_state(algo)
        export_checkpoint(state, out / "last", dict(meta, timesteps=steps, eval_cost=history[-1]["cost"]),
                          hp["net_arch"], log_std_init)
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    baseline = history[0]["cost"]
    best_rec = min(history, key=lambda h: h["cost"])
    config.update(wall_time_s=wall, steps_per_s=steps / wall if wall > 0 else None, trained_timesteps=steps,
                  baseline_eval_cost=baseline, best_eval=best_rec, last_eval=history[-1], training_returns=returns,
                  out=str(out))
    write_json(out / "config.json", config)
    return config


def _finite_or_none(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _agent_steps(res: Mapping[str, Any], prev: int, per_iter: int) -> int:
    """Agent transitions trained so far, from RLlib's lifetime counters (fallback: + one iteration)."""
    er = res.get("env_runners", {}) or {}
    for key in ("num_agent_steps_sampled_lifetime",):
        v = er.get(key)
        if isinstance(v, Mapping):
            v = sum(float(x) for x in v.values())
        if v is not None:
            try:
                return int(float(v))
            except (TypeError, ValueError):
                pass
    return prev + per_iter
