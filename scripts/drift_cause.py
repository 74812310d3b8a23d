#!/usr/bin/env python3
"""What drives the drift of residual PPO on a tuned baseline: one factor at a time.

Each variant is one ``ftform train`` run (:func:`agents.train.train`) of residual PPO on
the ideal paper task (``--scenario``) over the tuned fixed-time baseline
(``baseline_params="tuned"``, ``divergence_penalty="hold"``, training seed ``--seed``: the
setting of the committed probes of ``scripts/residual_probes.sh``), at PPO's defaults of
:data:`agents.train.DEFAULT_HYPERPARAMS` with :data:`agents.train.PPO_V0_HYPERPARAMS` (GAE λ 0.95,
n_steps 256, clip 0.2: the defaults before the recipe this study found) except for ONE factor (the names of the few
combinations say so).  A probe callback records, per PPO rollout,

* the critic: SB3's ``train/explained_variance`` (of the rollout's values against its
  λ-returns, before the update) and ``train/value_loss``;
* the update: ``train/approx_kl``, ``train/clip_fraction``, ``train/std``;
* the advantages as GAE computed them (before any normalisation): mean and standard
  deviation;
* the gradient's signal-to-noise ratio: g0 and g1 are the policy gradients (the
  surrogate's gradient at ratio 1 over the actor's weights, advantages normalised) of
  teams 0 … K/2−1 and of teams K/2 … K−1 on the same rollout.  The halves are independent,
  so g0·g1 estimates |E g|² without bias and |g0 − g1|²/2 the noise tr Σ/n of one half's
  estimate; their ratio (summed over a window of rollouts) is the gradient SNR, about 0
  when the update is noise (the cosine of g0 and g1 is not used: the per-sample
  gradients share a few directions, so it is near ±1 even for noise); the same for the
  rollout's advantages recomputed with λ = 1 on the same data, and in raw advantage units
  the cross term (g0·h1 + h0·g1)/2, an unbiased estimate of E g · E h: two unbiased
  estimators of one gradient have E g = E h;
* the residual the policy applies on the rollout's observations: the mean |clip(μ)|;
* the episode step at which the rollout starts (the teams reset together, so every
  rollout of ``n_steps`` covers one window of the 2000-step episode).

Factors (``VARIANTS``, each with its description): ``default``; ``shuffled_adv`` (a control: the advantages permuted
across the rollout, so they say nothing about the actions: what such an update does is
noise alone); ``no_adv_norm`` (``normalize_advantage=False``: steps in the units of the
reward); ``fixed_adv_scale`` (no per-batch normalisation, the advantages multiplied by
one constant, 1 / their standard deviation on the first rollout); ``lr_3e-5``;
``lr_linear`` (3e-4 decaying linearly to 0); ``gamma_0.999``, ``gamma_0.9999``;
``n_steps_2048`` (one rollout spans a whole episode); ``teams_128`` (rollouts as large, each
from one episode window); ``lambda_1``; ``mc_episode`` (λ = 1 over whole-episode rollouts);
``critic_pretrain`` (the actor frozen for the first quarter of the run); ``head_decay`` (an
anchor of the residual towards 0: the residual head's weights shrunk by 10 % before each
update).  ``frozen_actor`` and ``frozen_actor_n2048`` are measurements: the actor is never
updated, so every rollout's gradient is taken at the baseline itself (:func:`baseline_gradient`).
Recipe candidates, each ``mc_episode`` plus one factor: ``mc_lr_1e-4``, ``mc_lr_3e-5``,
``mc_target_kl_0.001``, ``mc_epochs_1``, ``mc_clip_0.05`` (the recipe, now ``ftform
train``'s PPO default in residual mode), ``mc_clip_0.02``, ``mc_batch_8192``; and
validation-based early stopping (``train(patience=K)``, ``last`` = the stopped policy):
``mc_episode_patience_K``, ``mc_target_kl_0.001_patience_K``, ``mc_lr_3e-5_patience_K``,
``mc_clip_0.05_patience_K`` for K = 1, 2.

Each run's ``best`` and ``last`` checkpoints are then run on ``--heldout`` seeds
(``agents.common.HELDOUT_SEED_BASE`` + i, never used in training or checkpoint selection)
with :func:`drift_probe.probe`: J, the residual position error, and the mean |a_res| over
the transient and the steady state; :func:`objective_checks` adds the training reward's
undiscounted cost and the stochastic policy's J, and :func:`coupling_check` how much one
follower's residual changes the others' cost.

Usage::

    python scripts/drift_cause.py --out docs/results/drift_cause     # ≈ 2–3 min per variant

The runs go to ``--work`` (default ``out/drift_cause``; a variant whose run is complete there
is not retrained).  ``--out`` receives ``drift_cause.json``, ``drift_cause.md`` and
``drift_cause.png`` (refused if present, unless ``--overwrite``).  ``--collect DIR`` trains
nothing and writes ``DIR/recipe.md``, the table over ``DIR/<task>_seed<k>/drift_cause.json``
(:func:`collect`).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

#: The setting every variant shares (the committed probes' setting).
BASE = dict(algo="ppo", scenario="ideal", baseline_params="tuned", divergence_penalty="hold")

#: name -> (factor, hyperparameter overrides, probe options, what it tests)
VARIANTS: Dict[str, Dict[str, Any]] = {
    "default": dict(hp={}, probe={}, what="PPO defaults (lr 3e-4, log σ −2, γ 0.995, λ 0.95, n_steps 256, "
                                          "advantages normalised per minibatch)"),
    "shuffled_adv": dict(hp={}, probe={"advantages": "shuffle"},
                         what="control: the advantages permuted across the rollout (an update of noise alone)"),
    "no_adv_norm": dict(hp={"normalize_advantage": False}, probe={},
                        what="advantages not normalised (steps in reward units)"),
    "fixed_adv_scale": dict(hp={"normalize_advantage": False}, probe={"advantages": "fixed_scale"},
                            what="advantages × one constant (1 / their std on the first rollout), no per-batch normalisation"),
    "lr_3e-5": dict(hp={"learning_rate": 3e-5}, probe={}, what="learning rate 3e-5"),
    "lr_linear": dict(hp={}, probe={"lr": "linear"}, what="learning rate 3e-4 decaying linearly to 0"),
    "gamma_0.999": dict(hp={"gamma": 0.999}, probe={}, what="γ = 0.999 (horizon 1000 steps = 10 s)"),
    "gamma_0.9999": dict(hp={"gamma": 0.9999}, probe={}, what="γ = 0.9999 (horizon 10 000 steps = 100 s, 5 episodes)"),
    "n_steps_2048": dict(hp={"n_steps": 2048}, probe={}, what="n_steps 2048: one rollout spans a whole 2000-step episode"),
    "teams_128": dict(hp={}, probe={}, teams=128,
                      what="128 teams (n_steps 256): rollouts as large as n_steps_2048's, each from one 2.56 s window of "
                           "the episode"),
    "lambda_1": dict(hp={"gae_lambda": 1.0}, probe={},
                     what="λ = 1: Monte-Carlo returns inside the 256-step rollout, the critic bootstraps only at its end"),
    "mc_episode": dict(hp={"gae_lambda": 1.0, "n_steps": 2048}, probe={},
                       what="λ = 1 and n_steps 2048 (two factors): Monte-Carlo returns over whole episodes, no bootstrap "
                            "but at the episode's truncation"),
    "mc_episode_gamma_0.999": dict(hp={"gae_lambda": 1.0, "n_steps": 2048, "gamma": 0.999}, probe={},
                                   what="λ = 1, n_steps 2048 and γ = 0.999 (three factors)"),
    # towards a recipe: whole-episode Monte-Carlo advantages and a smaller or bounded step
    **{f"mc_{tag}": dict(hp={"gae_lambda": 1.0, "n_steps": 2048, **extra}, probe={},
                         what=f"mc_episode with {what}")
       for tag, extra, what in (
           ("lr_1e-4", {"learning_rate": 1e-4}, "learning rate 1e-4"),
           ("lr_3e-5", {"learning_rate": 3e-5}, "learning rate 3e-5"),
           ("target_kl_0.001", {"target_kl": 0.001}, "target_kl 0.001 (SB3 stops an update's epochs once a minibatch's "
                                                     "approx. KL exceeds 0.0015)"),
           ("epochs_1", {"n_epochs": 1}, "one epoch per rollout"),
           ("clip_0.05", {"clip_range": 0.05}, "clip_range 0.05"),
           ("clip_0.02", {"clip_range": 0.02}, "clip_range 0.02"),
           ("batch_8192", {"batch_size": 8192}, "minibatches of 8192"))},
    # validation-based early stopping (ftform train --patience): stop once K evaluations on the
    # eval seeds (500 000 …, disjoint from the held-out test seeds) have not improved on best;
    # `last` is then the stopped policy
    **{f"{base}_patience_{k}": dict(hp=dict(hp), probe={}, patience=k,
                                    what=f"{base} stopped once {k} evaluations in a row have not improved on best "
                                         f"(eval seeds); last = the stopped policy")
       for base, hp in (("mc_episode", {"gae_lambda": 1.0, "n_steps": 2048}),
                        ("mc_target_kl_0.001", {"gae_lambda": 1.0, "n_steps": 2048, "target_kl": 0.001}),
                        ("mc_lr_3e-5", {"gae_lambda": 1.0, "n_steps": 2048, "learning_rate": 3e-5}),
                        ("mc_clip_0.05", {"gae_lambda": 1.0, "n_steps": 2048, "clip_range": 0.05}))
       for k in (1, 2)},
    "critic_pretrain": dict(hp={}, probe={"freeze_actor": 0.25}, what="the actor frozen for the first quarter (critic pre-training)"),
    "frozen_actor": dict(hp={}, probe={"freeze_actor": 1.0},
                         what="a measurement, not a recipe: the actor never updated, so every rollout's gradient is "
                              "taken at the baseline itself (J stays the baseline's)"),
    "frozen_actor_n2048": dict(hp={"n_steps": 2048}, probe={"freeze_actor": 1.0},
                               what="frozen_actor with n_steps 2048: the λ = 1 advantages bootstrap only at the "
                                    "episode's truncation"),
    "head_decay": dict(hp={}, probe={"head_decay": 0.1}, what="anchor to a_res = 0: the residual head shrunk by 10 % before each update"),
}


def make_probe(options: Dict[str, Any], total: int, rows: int, n_agents: int, max_cycles: int, log: List[Dict[str, Any]],
               seed: int = 0):
    """The SB3 callback that records the training (see the module doc) and applies the
    variant's ``options``: ``advantages`` ("shuffle" | "fixed_scale"), ``lr`` ("linear"),
    ``freeze_actor`` (a fraction of the run), ``head_decay`` (a shrink factor per update)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    rng = np.random.default_rng(seed)
    unknown = set(options) - {"advantages", "lr", "freeze_actor", "head_decay"}
    if unknown:
        raise ValueError(f"unknown probe options {sorted(unknown)}")

    class Probe(BaseCallback):
        def __init__(self):
            super().__init__()
            self.scale: Optional[float] = None
            self.frozen = False
            self.pending: Optional[Dict[str, Any]] = None

        def actor_params(self):
            pol = self.model.policy
            return [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters(), pol.log_std]

        def _on_training_start(self):
            if options.get("lr") == "linear":
                base = float(self.model.learning_rate)
                self.model.lr_schedule = lambda progress_remaining: base * progress_remaining
            if options.get("freeze_actor"):
                for p in self.actor_params():
                    p.requires_grad_(False)
                self.frozen = True

        def flush(self):
            """Attach what the last update logged to the record of its rollout."""
            if self.pending is None:
                return
            vals = self.model.logger.name_to_value
            for k in ("explained_variance", "value_loss", "approx_kl", "clip_fraction", "std", "policy_gradient_loss",
                      "learning_rate"):
                if f"train/{k}" in vals:
                    self.pending[k] = float(vals[f"train/{k}"])
            log.append(self.pending)
            self.pending = None

        def _on_rollout_start(self):
            self.flush()
            if self.frozen and self.num_timesteps >= options["freeze_actor"] * total:
                for p in self.actor_params():
                    p.requires_grad_(True)
                self.frozen = False

        def _on_step(self):
            return True

        def gradient_halves(self, buf, advantages: np.ndarray):
            """The policy gradients of the two team halves (the surrogate's gradient at ratio 1
            over the actor's weights, advantages centred per half): ``(raw, scaled)``, each a
            pair (g0, g1); raw in the advantages' units, scaled with them divided by their std
            (as PPO's normalisation does)."""
            pol = self.model.policy
            obs = torch.as_tensor(buf.observations)
            act = torch.as_tensor(buf.actions)
            adv = torch.as_tensor(advantages)
            half = (rows // n_agents) // 2 * n_agents  # split between teams: independent halves
            raw, scaled = [], []
            params = [p for p in self.actor_params() if p is not pol.log_std]
            flags = [p.requires_grad for p in params]
            for p in params:  # measured while the critic pre-training freezes the actor too
                p.requires_grad_(True)
            for sl in (slice(0, half), slice(half, rows)):
                o = obs[:, sl].reshape(-1, obs.shape[-1])
                a = act[:, sl].reshape(-1, act.shape[-1])
                A = adv[:, sl].reshape(-1)
                with torch.enable_grad():
                    logp = pol.get_distribution(o).log_prob(a)
                    g = torch.autograd.grad(-((A - A.mean()) * logp).mean(), params, allow_unused=True)
                v = torch.cat([(x if x is not None else torch.zeros_like(p)).reshape(-1) for x, p in zip(g, params)]).double()
                raw.append(v)
                scaled.append(v / (float(A.std()) + 1e-8))
            for p, f in zip(params, flags):
                p.requires_grad_(f)
            return raw, scaled

        def gradient_records(self, buf) -> Dict[str, float]:
            """g0·g1 (``grad_dot``: an unbiased estimate of |E g|², the halves being
            independent) and |g0 − g1|²/2 (``grad_noise``: the noise tr Σ/n of one half), of
            the scaled gradients of GAE's advantages and (``_lambda1``) of the same data's
            λ = 1 advantages; in raw units (``raw_``) the same and ``raw_cross`` =
            (g0·h1 + h0·g1)/2, an unbiased estimate of E g · E h (g: GAE's, h: λ = 1)."""
            adv1 = self.advantages_lambda_1(buf)
            (g0, g1), (s0, s1) = self.gradient_halves(buf, buf.advantages)
            (h0, h1), (t0, t1) = self.gradient_halves(buf, adv1)
            out = {"adv_std_lambda1": float(adv1.std())}
            for key, (x0, x1) in (("grad_{}", (s0, s1)), ("grad_{}_lambda1", (t0, t1)), ("raw_{}", (g0, g1)),
                                  ("raw_{}_lambda1", (h0, h1))):
                out[key.format("dot")] = float(x0 @ x1)
                out[key.format("noise")] = float(((x0 - x1) ** 2).sum() / 2)
            out["raw_cross"] = float((g0 @ h1 + h0 @ g1) / 2)
            return out

        def advantages_lambda_1(self, buf) -> np.ndarray:
            """The rollout's advantages recomputed with λ = 1 (SB3's GAE recursion on the same
            rewards and values: Monte-Carlo returns to the rollout's end, bootstrapped there)."""
            last = self.locals["values"].detach().cpu().numpy().reshape(-1)
            dones = np.asarray(self.locals["dones"], dtype=np.float32)
            adv = np.zeros_like(buf.advantages)
            acc = 0.0
            for t in reversed(range(buf.buffer_size)):
                nonterminal = 1.0 - (dones if t == buf.buffer_size - 1 else buf.episode_starts[t + 1])
                nxt = last if t == buf.buffer_size - 1 else buf.values[t + 1]
                delta = buf.rewards[t] + buf.gamma * nxt * nonterminal - buf.values[t]
                acc = delta + buf.gamma * nonterminal * acc
                adv[t] = acc
            return adv

        def _on_rollout_end(self):
            buf = self.model.rollout_buffer
            adv = buf.advantages
            n_steps = adv.shape[0]
            rec = {"timesteps": int(self.num_timesteps), "episode_step": int(((self.num_timesteps // rows) - n_steps) % max_cycles),
                   "adv_mean": float(adv.mean()), "adv_std": float(adv.std()),
                   "reward_mean": float(buf.rewards.mean()), "reward_std": float(buf.rewards.std()),
                   "return_std": float(buf.returns.std())}
            with torch.no_grad():
                mu = self.model.policy.get_distribution(torch.as_tensor(buf.observations.reshape(-1, buf.observations.shape[-1])))
                rec["mean_abs_mu"] = float(mu.distribution.mean.clamp(-1, 1).abs().mean())
            rec.update(self.gradient_records(buf))
            mode = options.get("advantages")
            if mode == "shuffle":
                flat = adv.reshape(-1)
                buf.advantages = flat[rng.permutation(flat.size)].reshape(adv.shape)
            elif mode == "fixed_scale":
                if self.scale is None:
                    self.scale = 1.0 / max(float(adv.std()), 1e-12)
                buf.advantages = adv * self.scale
                rec["adv_scale"] = self.scale
            if options.get("head_decay"):
                with torch.no_grad():
                    for p in self.model.policy.action_net.parameters():
                        p.mul_(1.0 - float(options["head_decay"]))
            rec["actor_frozen"] = self.frozen
            self.pending = rec

        def _on_training_end(self):
            self.flush()

    return Probe()


def objective_checks(run: Path, seeds: Sequence[int], steps: Optional[int] = None) -> Dict[str, Any]:
    """Whether ``run``'s ``last`` policy is worse on the objective PPO optimises, not only
    on J: ``reward_cost`` = −dt·Σ_t mean_i r_i of the training reward
    (:class:`agents.metrics.CostReward`, undiscounted, ≈ J up to its linearised
    chattering term) of the deterministic policy; ``J_stochastic`` = J with the actions
    sampled as in training, clip(μ + σ·ε, −1, 1) at the checkpoint's σ (fixed noise seed);
    the same two for the baseline (μ = 0, the same σ)."""
    from safetensors.numpy import load_file

    from agents.loading import load_agent, read_metadata
    from agents.common import make_core
    from agents.metrics import CostReward, episode_metrics, rollout, summarize

    meta = read_metadata(run / "last")
    kw, env = meta["env_kwargs"], meta.get("env", "wmr")
    sigma = np.exp(load_file(str(run / "last" / "policy.safetensors"))["log_std"]).astype(np.float64)
    out: Dict[str, Any] = {"sigma": [float(x) for x in sigma]}
    for who in ("last", "baseline"):
        for noisy in (False, True):
            rng = np.random.default_rng(12345)

            def factory(e, noisy=noisy, who=who, rng=rng):
                agent = load_agent(run / "last", env=e)
                inner = agent.residual_fn

                def fn(r):
                    mu = np.asarray(inner(r), dtype=np.float64)
                    if who == "baseline":
                        mu = np.zeros_like(mu)
                    return np.clip(mu + sigma * rng.standard_normal(mu.shape), -1.0, 1.0) if noisy else mu

                agent.residual_fn = fn
                return agent

            r = rollout(factory, kw, seeds, env=env, steps=steps, trajectory_team=None)
            if noisy:
                out[f"J_stochastic_{who}"] = summarize(episode_metrics(r))["cost"]["mean"]
            else:
                u, pos = r["u"], r["pos_err"]
                core = make_core(kw, 1, env)
                c = CostReward(u.shape[0], u.shape[2], u.shape[3], float(r["dt"]), core.horizon)
                rew = np.stack([c(pos[:, t + 1], u[:, t]) for t in range(u.shape[1])], axis=1)  # (B, T, N)
                out[f"reward_cost_{who}"] = float(-(rew.mean(axis=2).sum(axis=1) * float(r["dt"])).mean())
                out[f"J_{who}"] = summarize(episode_metrics(r))["cost"]["mean"]
    return out


def coupling_check(seeds: Sequence[int], amplitude: float = 0.05, steps: Optional[int] = None,
                   scenario: str = BASE["scenario"]) -> Dict[str, Any]:
    """How much a residual on one follower changes the others' cost (each agent's reward
    is its own cost density): a constant residual ±``amplitude`` on one input of
    follower 0 of the tuned baseline, the change of each follower's IAE + λ·E."""
    from agents.common import make_core, make_env_kwargs
    from agents.metrics import LAMBDA_ENERGY, rollout
    from agents.residual import DEFAULT_ALPHA, ResidualAgent

    kw = make_env_kwargs(scenario, "wmr", None)
    n = make_core(kw, 1, "wmr").n

    def per_agent(comp: int, amp: float) -> np.ndarray:
        def fn(r):
            a = np.zeros((r.shape[0], 2))
            a[0::n, comp] = amp
            return a

        res = rollout(lambda e: ResidualAgent(e, residual_fn=fn, mode="residual", alpha=DEFAULT_ALPHA,
                                              baseline_params=BASE["baseline_params"]), kw, seeds, steps=steps,
                      trajectory_team=None)
        dt = float(res["dt"])
        return (res["pos_err"][:, 1:].sum(axis=1) * dt + LAMBDA_ENERGY * (res["u"] ** 2).sum(axis=-1).sum(axis=1) * dt).mean(axis=0)

    base = per_agent(0, 0.0)
    rows = {f"input{c}_{amp:+g}": [float(x) for x in per_agent(c, amp) - base] for c in (0, 1) for amp in (amplitude, -amplitude)}
    return {"amplitude": amplitude, "follower_cost_baseline": [float(x) for x in base], "change_per_follower": rows}


def run_variant(name: str, work: Path, timesteps: int, eval_every: int, seed: int, teams: Optional[int],
                max_cycles: Optional[int], heldout: int, progress: bool, scenario: str = BASE["scenario"]) -> Dict[str, Any]:
    """Train variant ``name`` into ``work/name`` (unless complete there) and probe it."""
    from agents.common import HELDOUT_SEED_BASE, make_core, make_env_kwargs
    from agents.train import DEFAULT_TEAMS, PPO_V0_HYPERPARAMS, hyperparameters, run_status, train
    from drift_probe import probe

    v = VARIANTS[name]
    run = work / name
    diag_path = run / "diagnostics.json"
    env_over = {} if max_cycles is None else {"max_cycles": int(max_cycles)}
    if run_status(run) != "complete" or not diag_path.is_file():
        kw = make_env_kwargs(scenario, "wmr", env_over)
        core = make_core(kw, 1, "wmr")
        n_agents = core.n
        k = int(v.get("teams") or teams or DEFAULT_TEAMS["ppo"])
        over = {**PPO_V0_HYPERPARAMS, **v["hp"]}  # the study's defaults: PPO's of before the recipe
        hp = hyperparameters("ppo", "residual", over)
        log: List[Dict[str, Any]] = []
        cb = make_probe(v["probe"], int(timesteps), k * n_agents, n_agents, int(core.config.max_cycles), log, seed)
        t0 = time.perf_counter()
        train(**dict(BASE, scenario=scenario), timesteps=int(timesteps), seed=int(seed), out=run, teams=k, env_overrides=env_over or None,
              hyperparams=over, eval_every=int(eval_every), progress=progress, tensorboard=False, overwrite=True,
              patience=v.get("patience"), callbacks=[cb], command=["scripts/drift_cause.py", name])
        diag = {"variant": name, "hyperparameters": hp, "probe": v["probe"], "rollouts": log,
                "study_wall_s": time.perf_counter() - t0}
        diag_path.write_text(json.dumps(diag, indent=1) + "\n")
    cfg = json.loads((run / "config.json").read_text())
    diag = json.loads(diag_path.read_text())
    history = json.loads((run / "eval.json").read_text())
    seeds = [HELDOUT_SEED_BASE + i for i in range(int(heldout))]
    held = {w: probe(run, w, 5.0, 10.0, seed_list=seeds, steps=max_cycles) for w in ("best", "last")}
    held["objective"] = objective_checks(run, seeds, steps=max_cycles)
    return {"what": v["what"], "hyperparameters": diag["hyperparameters"], "probe": diag["probe"],
            "timesteps": cfg["trained_timesteps"], "teams": cfg["teams"], "patience": cfg.get("patience"),
            "stopped_early_at": cfg.get("stopped_early_at"), "wall_time_s": cfg["wall_time_s"],
            "baseline_eval_cost": cfg.get("baseline_eval_cost"),
            "eval": [{"timesteps": h["timesteps"], "J": h["cost"], "iae": h["metrics"]["iae"],
                      "chattering": h["metrics"]["chattering"]} for h in history],
            "rollouts": diag["rollouts"], "heldout_seeds": [seeds[0], seeds[-1]] if seeds else [], "heldout": held}


def summary_row(r: Dict[str, Any]) -> Dict[str, Any]:
    """The table numbers of one variant: held-out J and |a_res| of best and last, and the
    training means of the critic and update diagnostics over the first and last 20 % of
    the rollouts."""
    ro = r["rollouts"]
    m = max(1, len(ro) // 5)

    def snr(part, key=""):
        if not all(f"grad_noise{key}" in x for x in part):
            return float("nan")  # a run recorded before the λ = 1 gradient was
        noise = sum(x[f"grad_noise{key}"] for x in part)
        return sum(x[f"grad_dot{key}"] for x in part) / noise if noise > 0 else float("nan")

    def avg(key, part):
        xs = [x[key] for x in part if key in x and np.isfinite(x[key])]
        return float(np.mean(xs)) if xs else float("nan")

    b, l = r["heldout"]["best"], r["heldout"]["last"]
    ev = r["eval"]
    return {"J_eval_0": ev[0]["J"], "J_eval_best": min(e["J"] for e in ev), "J_eval_last": ev[-1]["J"],
            "best_timesteps": b["timesteps"], "J_best": b["J"], "J_last": l["J"], "drift": l["J"] / b["J"] - 1.0,
            "abs_res_best": b["mean_abs_residual_steady"], "abs_res_last": l["mean_abs_residual_steady"],
            "abs_res_transient_last": l["mean_abs_residual_transient"],
            "ev_first": avg("explained_variance", ro[:m]), "ev_last": avg("explained_variance", ro[-m:]),
            "vloss_first": avg("value_loss", ro[:m]), "vloss_last": avg("value_loss", ro[-m:]),
            "snr_first": snr(ro[:m]), "snr_last": snr(ro[-m:]),
            "snr_lambda1_first": snr(ro[:m], "_lambda1"), "snr_lambda1_last": snr(ro[-m:], "_lambda1"),
            "adv_std_first": avg("adv_std", ro[:m]), "adv_std_last": avg("adv_std", ro[-m:]),
            "kl_mean": avg("approx_kl", ro),
            **{k: r["heldout"]["objective"][k] for k in ("reward_cost_last", "reward_cost_baseline", "J_stochastic_last",
                                                         "J_stochastic_baseline")}}


def baseline_gradient(rollouts: Sequence[Dict[str, Any]]) -> Optional[Dict[str, Any]]:
    """The expected policy gradient at the baseline, from the rollouts of a frozen actor:
    |E g|² of GAE's advantages and |E h|² of the same data's λ = 1 advantages (raw units),
    E g · E h, each the mean over rollouts of the two-halves estimates with its standard
    error, and what they imply: the ratio |E g| / |E h| and the cosine of E g and E h."""
    ro = [x for x in rollouts if x.get("actor_frozen") and "raw_cross" in x]
    if len(ro) < 2:
        return None
    out: Dict[str, Any] = {"rollouts": len(ro)}
    for k in ("raw_dot", "raw_dot_lambda1", "raw_cross", "raw_noise", "raw_noise_lambda1"):
        xs = np.array([x[k] for x in ro])
        out[k] = {"mean": float(xs.mean()), "se": float(xs.std(ddof=1) / np.sqrt(len(xs)))}
    g2, h2, gh = out["raw_dot"]["mean"], out["raw_dot_lambda1"]["mean"], out["raw_cross"]["mean"]
    out["norm_ratio"] = float(np.sqrt(g2 / h2)) if g2 > 0 and h2 > 0 else float("nan")
    out["cosine"] = float(gh / np.sqrt(g2 * h2)) if g2 > 0 and h2 > 0 else float("nan")
    return out


def markdown(doc: Dict[str, Any]) -> str:
    lines = [f"Residual PPO on the {doc['setting']['scenario']} paper task over the tuned fixed-time baseline, one factor "
             f"changed per row, "
             f"{doc['timesteps']} timesteps, training seed {doc['seed']}; J of `best` and `last` on held-out seeds "
             f"{doc['heldout_seeds'][0]} … {doc['heldout_seeds'][1]}, mean |a_res| over the last 10 s; the critic's "
             f"explained variance, the policy gradient's signal-to-noise ratio (two team halves) and the advantages' std "
             f"averaged over the first → last 20 % of the rollouts (`{doc['command']}`):", "",
             "| variant | J best (at) | J last | last / best − 1 | \\|a_res\\| best → last | explained var. | value loss | "
             "gradient SNR | same data, λ = 1 | adv. std | mean approx. KL |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in doc["variants"].items():
        s = r["summary"]
        lines.append(f"| {name} | {s['J_best']:.4f} ({s['best_timesteps'] / 1e6:.2f} M) | {s['J_last']:.4f} | "
                     f"{100 * s['drift']:+.1f} % | {s['abs_res_best']:.3f} → {s['abs_res_last']:.3f} | "
                     f"{s['ev_first']:.2f} → {s['ev_last']:.2f} | {s['vloss_first']:.2e} → {s['vloss_last']:.2e} | "
                     f"{s['snr_first']:.3f} → {s['snr_last']:.3f} | {s['snr_lambda1_first']:.3f} → {s['snr_lambda1_last']:.3f} | "
                     f"{s['adv_std_first']:.2e} → {s['adv_std_last']:.2e} | "
                     f"{s['kl_mean']:.4f} |")
    lines += ["", "The objective PPO optimises, on the same held-out seeds: the training reward's undiscounted cost "
              "−dt·Σ r (≈ J) of the deterministic policy, and J of the stochastic policy (actions sampled at the `last` "
              "checkpoint's σ as in training), `last` against the baseline (μ = 0, the same σ):", "",
              "| variant | reward cost baseline → last | stochastic J baseline → last |", "|---|---|---|"]
    for name, r in doc["variants"].items():
        s = r["summary"]
        lines.append(f"| {name} | {s['reward_cost_baseline']:.4f} → {s['reward_cost_last']:.4f} | "
                     f"{s['J_stochastic_baseline']:.4f} → {s['J_stochastic_last']:.4f} |")
    for name, r in doc["variants"].items():
        bg = baseline_gradient(r["rollouts"])
        if bg is None:
            continue

        def pm(k):
            return f"{bg[k]['mean']:.3e} ± {bg[k]['se']:.1e}"

        lines += ["", f"The policy gradient at the baseline ({name}: {bg['rollouts']} rollouts with the actor frozen), "
                  "raw advantage units, mean ± standard error over rollouts of the two-halves estimates:", "",
                  "| quantity | GAE (λ = 0.95) | same data, λ = 1 |", "|---|---|---|",
                  f"| \|E g\|² (g0·g1) | {pm('raw_dot')} | {pm('raw_dot_lambda1')} |",
                  f"| noise of one half (\|g0 − g1\|²/2) | {pm('raw_noise')} | {pm('raw_noise_lambda1')} |", "",
                  f"E g_GAE · E g_λ=1 = {pm('raw_cross')}; \|E g_GAE\| / \|E g_λ=1\| = {bg['norm_ratio']:.2f}, "
                  f"cosine {bg['cosine']:.2f} (1 for two unbiased estimators of the same gradient)."]
    c = doc["coupling"]
    lines += ["", f"Coupling: a constant residual ±{c['amplitude']:g} on one input of follower 0 changes the followers' "
              f"IAE + λ·E by (follower 0, 1, 2; baseline {', '.join(f'{x:.4f}' for x in c['follower_cost_baseline'])}):", ""]
    lines += [f"- {k}: {', '.join(f'{x:+.2e}' for x in v)}" for k, v in c["change_per_follower"].items()]
    lines += ["", "| variant | what changes |", "|---|---|"]
    lines += [f"| {name} | {r['what']} |" for name, r in doc["variants"].items()]
    return "\n".join(lines) + "\n"


def figure(doc: Dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    colors = plt.get_cmap("tab20").colors
    for i, (name, r) in enumerate(doc["variants"].items()):
        t = [e["timesteps"] / 1e6 for e in r["eval"]]
        (line,) = axes[0, 0].plot(t, [e["J"] for e in r["eval"]], marker=".", label=name, color=colors[i % 20],
                                  ls=("-", "--", ":")[(i // 20) % 3])
        ro = r["rollouts"]
        tr = [x["timesteps"] / 1e6 for x in ro]
        kw = dict(color=line.get_color(), lw=0.8)
        axes[0, 1].plot(tr, [x["mean_abs_mu"] for x in ro], **kw)
        axes[1, 0].plot(tr, [x.get("explained_variance", np.nan) for x in ro], **kw)
        w = max(1, min(10, len(ro)))  # rollouts per point of the SNR
        dot = np.convolve([x["grad_dot"] for x in ro], np.ones(w), "valid")
        noise = np.convolve([x["grad_noise"] for x in ro], np.ones(w), "valid")
        axes[1, 1].plot(tr[w - 1:], np.arcsinh(dot / noise), **kw)
    base = next(iter(doc["variants"].values()))["eval"][0]["J"]
    axes[0, 0].axhline(base, color="k", ls="--", lw=0.8, label="baseline (timestep 0)")
    axes[0, 0].set(ylabel="evaluation J (8 evaluation seeds)", title="J against timesteps")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].set(ylabel="mean |clip(μ)| on the rollout", title="residual applied during training")
    axes[1, 0].set(ylabel="explained variance", xlabel="timesteps [M]", title="critic: explained variance of the λ-returns")
    axes[1, 0].set_ylim(-1, 1)
    axes[1, 1].set(ylabel="asinh(g0·g1 / (|g0 − g1|² / 2)), 10 rollouts", xlabel="timesteps [M]",
                   title="policy-gradient signal-to-noise ratio (two team halves)")
    axes[1, 1].axhline(0, color="k", lw=0.5)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def study(variants: Sequence[str], work: Path, timesteps: int, eval_every: int, seed: int = 0, teams: Optional[int] = None,
          max_cycles: Optional[int] = None, heldout: int = 20, progress: bool = True, command: str = "",
          scenario: str = BASE["scenario"]) -> Dict[str, Any]:
    from agents.common import HELDOUT_SEED_BASE

    seeds = [HELDOUT_SEED_BASE + i for i in range(int(heldout))]
    coupling = coupling_check(seeds[:8], steps=max_cycles, scenario=scenario)
    out: Dict[str, Any] = {}
    for i, name in enumerate(variants):
        print(f"[{i + 1}/{len(variants)}] {name} ({time.strftime('%H:%M:%S')})", file=sys.stderr, flush=True)
        r = run_variant(name, work, timesteps, eval_every, seed, teams, max_cycles, heldout, progress, scenario)
        r["summary"] = summary_row(r)
        s = r["summary"]
        print(f"    J best {s['J_best']:.4f} last {s['J_last']:.4f} ({100 * s['drift']:+.1f} %), |a_res| "
              f"{s['abs_res_best']:.3f} -> {s['abs_res_last']:.3f}, EV {s['ev_first']:.2f} -> {s['ev_last']:.2f}, "
              f"SNR {s['snr_first']:.3f} -> {s['snr_last']:.3f}, {r['wall_time_s']:.0f} s", file=sys.stderr, flush=True)
        out[name] = r
    return {"setting": dict(BASE, scenario=scenario), "timesteps": int(timesteps), "eval_every": int(eval_every), "seed": int(seed),
            "teams": teams, "max_cycles": max_cycles, "heldout_seeds": [HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + heldout - 1],
            "command": command, "coupling": coupling, "variants": out}


def rounded(x: Any, digits: int = 6) -> Any:
    """``x`` with every float rounded to ``digits`` significant digits (the JSON record)."""
    if isinstance(x, float):
        return float(f"{x:.{digits}g}") if np.isfinite(x) else x
    if isinstance(x, dict):
        return {k: rounded(v, digits) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [rounded(v, digits) for v in x]
    return x


def collect(root: Path) -> str:
    """The recipe table over every study under ``root`` (``<task>_seed<k>/drift_cause.json``):
    per variant, task and training seed the held-out J of ``best`` and ``last`` and
    last / best − 1, then each variant's worst drift over the runs it has."""
    docs = []
    for f in sorted(Path(root).glob("*/drift_cause.json")):
        d = json.loads(f.read_text())
        docs.append((d["setting"]["scenario"], int(d["seed"]), f.parent.name, d))
    if not docs:
        raise FileNotFoundError(f"no <task>_seed<k>/drift_cause.json under {root}")
    names: List[str] = []
    for *_, d in docs:
        names += [n for n in d["variants"] if n not in names]
    lines = ["| variant | task | seed | J best (at) | J last | last / best − 1 | stopped at |", "|---|---|---|---|---|---|---|"]
    worst: Dict[str, List[float]] = {}
    for name in names:
        for scen, seed, _, d in sorted(docs, key=lambda x: (x[0], x[1])):
            r = d["variants"].get(name)
            if r is None:
                continue
            s = r["summary"]
            worst.setdefault(name, []).append(s["drift"])
            stop = r.get("stopped_early_at")
            lines.append(f"| {name} | {scen} | {seed} | {s['J_best']:.4f} ({s['best_timesteps'] / 1e6:.2f} M) | "
                         f"{s['J_last']:.4f} | {100 * s['drift']:+.2f} % | "
                         f"{'—' if stop is None else f'{stop / 1e6:.2f} M'} |")
    lines += ["", "| variant | runs | worst last / best − 1 | runs within 1 % |", "|---|---|---|---|"]
    for name, ds in worst.items():
        lines.append(f"| {name} | {len(ds)} | {100 * max(ds):+.2f} % | {sum(x <= 0.01 for x in ds)} / {len(ds)} |")
    return "\n".join(lines) + "\n"


def main(argv: Optional[Sequence[str]] = None) -> int:
    from baselines.cliargs import HelpFormatter, out_dir, positive_int, seed_int

    def variant_list(text: str) -> List[str]:
        names = [x for x in text.split(",") if x]
        bad = [x for x in names if x not in VARIANTS]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"unknown variant(s) {bad or text!r}; known: {', '.join(VARIANTS)}")
        return names

    p = argparse.ArgumentParser(prog="drift_cause.py", formatter_class=HelpFormatter, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=out_dir, default=ROOT / "docs" / "results" / "drift_cause", metavar="DIR",
                   help="where drift_cause.json, .md and .png go")
    p.add_argument("--work", type=out_dir, default=ROOT / "out" / "drift_cause", metavar="DIR",
                   help="training runs (a variant complete there is not retrained)")
    p.add_argument("--variants", type=variant_list, default=list(VARIANTS), metavar="A,B,…",
                   help=f"comma-separated variants, of: {', '.join(VARIANTS)}")
    p.add_argument("--timesteps", type=positive_int, default=1_228_800, help="timesteps per run (integer >= 1)")
    p.add_argument("--eval-every", type=positive_int, default=122_880, metavar="N",
                   help="evaluation period in timesteps (integer >= 1)")
    p.add_argument("--seed", type=seed_int, default=0, help="training seed (integer >= 0)")
    p.add_argument("--scenario", choices=["ideal", "qbot_realistic"], default=BASE["scenario"],
                   help="the paper task's conditions (the tuned baseline of that scenario)")
    p.add_argument("--teams", type=positive_int, default=None, help="teams per rollout (default: ftform train's)")
    p.add_argument("--max-cycles", type=positive_int, default=None, metavar="STEPS",
                   help="episode length in steps (default: the task's, 2000)")
    p.add_argument("--heldout", type=positive_int, default=20, metavar="N", help="held-out seeds per checkpoint (integer >= 1)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--collect", type=out_dir, default=None, metavar="DIR",
                   help="train nothing: write DIR/recipe.md, the table of every DIR/<task>_seed<k>/drift_cause.json")
    args = p.parse_args(argv)
    if args.collect is not None:
        try:
            table = collect(Path(args.collect))
        except FileNotFoundError as e:
            p.error(f"--collect: {e}")
        (Path(args.collect) / "recipe.md").write_text(table)
        print(table)
        return 0
    out = Path(args.out)
    names = ("drift_cause.json", "drift_cause.md", "drift_cause.png")
    if not args.overwrite and any((out / f).exists() for f in names):
        p.error(f"--out {out} already holds the study's results; pass --overwrite to replace them")
    cmd = "python scripts/drift_cause.py " + " ".join(argv if argv is not None else sys.argv[1:])
    doc = study(args.variants, Path(args.work), args.timesteps, args.eval_every, args.seed, args.teams, args.max_cycles,
                args.heldout, progress=not args.no_progress, command=cmd.strip(), scenario=args.scenario)
    out.mkdir(parents=True, exist_ok=True)
    (out / "drift_cause.json").write_text(json.dumps(rounded(doc), sort_keys=True) + "\n")
    (out / "drift_cause.md").write_text(markdown(doc))
    figure(doc, out / "drift_cause.png")
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
