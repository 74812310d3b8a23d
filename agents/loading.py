"""Save and load learned agents without running code from the checkpoint.

A checkpoint is a directory of two files::

    DIR/ftform_agent.json   the manifest: format, algorithm, mode, α, env family and exact
                            env options, sizes, the policy's architecture, the weights'
                            file name and SHA-256, versions and the training record
    DIR/policy.safetensors  the SB3 policy's tensors (safetensors: data only)

``load_agent(path, env)`` validates every manifest field (named errors) with the rules of
the constructors that use it (α by :func:`agents.residual.alpha_vector`, the baseline
record by :func:`agents.residual.baseline_spec` and one control step of the controller
in the saved env), checks the manifest's ``behaviour_sha256`` (a SHA-256 over the
canonical JSON of every field that changes what the agent does, :data:`BEHAVIOUR_FIELDS`,
the weights' SHA-256 included), rebuilds the SB3 policy from the manifest, loads the
tensors (strict names and shapes) and returns a :class:`ResidualAgent` with the
baselines' interface::

    env = wmr_formation_v0.parallel_env(**agent_env_kwargs)
    agent = load_agent("out/train/ppo_residual_ideal_seed0/best", env)
    obs, _ = env.reset(seed=0); agent.reset(seed=0)
    while env.agents:
        obs, *_ = env.step(agent(obs))

Nothing in the checkpoint is unpickled: JSON and safetensors carry data only.  An SB3
zip (the format before this one, ``model.save``) stores pickled Python objects, and
loading one can run arbitrary code; it is refused unless ``trust=True``
(``--trust-checkpoint`` on the command line), and :func:`convert_checkpoint` turns a
trusted zip into a checkpoint directory once.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import re
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any, Dict, Mapping, Optional

import numpy as np

from baselines.io import UsageError, default_mode, dumps_strict

from .common import POLICY_NEUTRAL_OPTIONS, config_differences, core_env, core_of, family, make_core

__all__ = ["CheckpointError", "CheckpointNotFoundError", "UntrustedCheckpointError", "MANIFEST", "WEIGHTS", "FORMAT", "save_agent", "ExportedPolicy", "ppo_policy_from_state",
           "read_metadata", "validate_manifest", "load_agent", "load_policy", "build_policy", "load_model", "convert_checkpoint",
           "is_checkpoint", "predictor", "RecurrentPredictor", "is_recurrent", "PREVIOUS_FORMAT", "BEHAVIOUR_FIELDS",
           "behaviour_digest", "stamp_manifest", "check_agent_setup"]

MANIFEST = "ftform_agent.json"
WEIGHTS = "policy.safetensors"
FORMAT = "ftform-agent/3"
#: The directory format before ``behaviour_sha256``: still read, its manifest checked field by field only.
PREVIOUS_FORMAT = "ftform-agent/2"
#: The manifest member of an SB3 zip checkpoint of the earlier format.
LEGACY_FORMAT = "ftform-agent/1"
ALGOS = ("ppo", "recurrent_ppo", "sac")
MODES = ("residual", "pure")
#: SB3 policy class of each algorithm.
POLICY_CLASS = {"ppo": "ActorCriticPolicy", "recurrent_ppo": "RecurrentActorCriticPolicy", "sac": "SACPolicy"}
ACTIVATIONS = ("tanh", "relu")
#: Policy options a manifest may hold beyond net_arch / activation, with their types.
POLICY_OPTIONS = {"log_std_init": float, "use_sde": bool, "ortho_init": bool, "squash_output": bool, "full_std": bool,
                  "use_expln": bool, "clip_mean": float, "n_critics": int, "share_features_extractor": bool,
                  "lstm_hidden_size": int, "n_lstm_layers": int, "shared_lstm": bool, "enable_critic_lstm": bool}
#: Policy options of the recurrent policy only (sb3-contrib's LSTM); lstm_hidden_size is required there.
RECURRENT_OPTIONS = ("lstm_hidden_size", "n_lstm_layers", "shared_lstm", "enable_critic_lstm")
SIZES = ("n_agents", "obs_dim", "residual_obs_dim", "input_dim", "action_dim")
#: The manifest fields that change what a loaded agent does; ``behaviour_sha256`` covers
#: them (not the versions, the training record, timesteps or eval_cost).
BEHAVIOUR_FIELDS = ("format", "algo", "mode", "alpha", "env", "env_kwargs", *SIZES, "observer_sees_residual", "baseline",
                    "pure_action_scale", "prev_input", "body_frame", "policy", "weights")

TRUST_HELP = ("an SB3 zip checkpoint stores pickled Python objects, and loading one can run arbitrary code: load it only "
              "if you trust where it came from, with trust=True (--trust-checkpoint), or convert it once with "
              "`ftform convert-checkpoint --trust-checkpoint SRC.zip DEST`")


class CheckpointError(UsageError):
    """A checkpoint that cannot be used (missing, corrupt, not an ftform agent, invalid
    manifest, or made for another env)."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """No file or directory at the checkpoint path."""


class UntrustedCheckpointError(CheckpointError):
    """A checkpoint whose loading would unpickle (an SB3 zip) without ``trust=True``."""


# --------------------------------------------------------------------------- manifest checks
def _fail(where, field: str, msg: str):
    raise CheckpointError(f"{where}: {MANIFEST} field {field!r} {msg}")


def _int_field(where, meta, key, lo=1) -> int:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        _fail(where, key, f"must be an integer >= {lo}, got {v!r}")
    return v


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _net_arch_ok(v, algo) -> bool:
    def layers(x):
        return isinstance(x, list) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in x)

    if layers(v):
        return True
    keys = {"ppo": {"pi", "vf"}, "recurrent_ppo": {"pi", "vf"}, "sac": {"pi", "qf"}}[algo]
    return isinstance(v, dict) and set(v) == keys and all(layers(x) for x in v.values())


def validate_manifest(meta: Any, where="checkpoint") -> Dict[str, Any]:
    """Check every field ``load_agent`` uses; a :class:`CheckpointError` naming the field.

    Returns ``meta`` (unchanged) when it is valid."""
    if not isinstance(meta, dict):
        raise CheckpointError(f"{where}: {MANIFEST} must hold a JSON object, got {type(meta).__name__}")
    fmt = meta.get("format")
    if fmt not in (FORMAT, PREVIOUS_FORMAT):
        _fail(where, "format", f"must be {FORMAT!r} (or the previous {PREVIOUS_FORMAT!r}), got {fmt!r}")
    required = ("algo", "mode", "alpha", "env", "env_kwargs", *SIZES, "observer_sees_residual", "policy", "weights")
    for k in required:
        if k not in meta:
            raise CheckpointError(f"{where}: {MANIFEST} lacks the field {k!r}")
    algo = meta["algo"]
    if algo not in ALGOS:
        _fail(where, "algo", f"must be one of {ALGOS}, got {algo!r}")
    if meta["mode"] not in MODES:
        _fail(where, "mode", f"must be one of {MODES}, got {meta['mode']!r}")
    from .common import env_names

    if meta["env"] not in env_names():
        _fail(where, "env", f"must be one of the registered robot models {env_names()}, got {meta['env']!r}")
    sizes = {k: _int_field(where, meta, k) for k in SIZES}
    I = sizes["input_dim"]
    prev = meta.get("prev_input", True)
    if not isinstance(prev, bool):
        _fail(where, "prev_input", f"must be true or false, got {prev!r}")
    from .residual import residual_obs_size

    body = meta.get("body_frame", False)
    if not isinstance(body, bool):
        _fail(where, "body_frame", f"must be true or false, got {body!r}")
    if body and not family(meta["env"]).capabilities.body_frame:
        from .common import models_with

        _fail(where, "body_frame", f"applies to the {' / '.join(models_with('body_frame'))} env only, got env "
                                   f"{meta['env']!r}")
    want_r = residual_obs_size(sizes["obs_dim"], I, meta["mode"], prev, body)
    if sizes["residual_obs_dim"] != want_r:
        _fail(where, "residual_obs_dim", f"must be obs_dim {sizes['obs_dim']} + {want_r - sizes['obs_dim']} = {want_r} "
                                         f"(input_dim {I}) in {meta['mode']} mode"
                                         f"{'' if prev else ' without the previous input'}"
                                         f"{' with the body-frame features' if body else ''}, got {sizes['residual_obs_dim']}")
    if sizes["action_dim"] < I:
        _fail(where, "action_dim", f"must be >= input_dim = {I}, got {sizes['action_dim']}")
    alpha = meta["alpha"]
    if not isinstance(alpha, list) or len(alpha) != I or not all(_finite(a) for a in alpha):
        _fail(where, "alpha", f"must be a list of {I} finite numbers (one per input component), got {alpha!r}")
    from .residual import alpha_vector

    try:
        alpha_vector(alpha, I)
    except ValueError as e:
        _fail(where, "alpha", f"is refused: {e}")
    if not isinstance(meta["observer_sees_residual"], bool):
        _fail(where, "observer_sees_residual", f"must be true or false, got {meta['observer_sees_residual']!r}")
    base = meta.get("baseline")
    if base is not None and (not isinstance(base, dict) or meta["mode"] != "residual"):
        _fail(where, "baseline", f"must be null or, in residual mode, a JSON object (agents.residual.baseline_spec), "
                                 f"got {base!r}")
    kw = meta["env_kwargs"]
    if not isinstance(kw, dict):
        _fail(where, "env_kwargs", f"must be a JSON object of env options, got {type(kw).__name__}")
    try:
        family(meta["env"]).config_cls.from_options(**kw)
    except (TypeError, ValueError, KeyError) as e:
        _fail(where, "env_kwargs", f"is not accepted by this ftform_env: {e}")
    pol = meta["policy"]
    if not isinstance(pol, dict):
        _fail(where, "policy", f"must be a JSON object, got {type(pol).__name__}")
    if pol.get("class") != POLICY_CLASS[algo]:
        _fail(where, "policy.class", f"must be {POLICY_CLASS[algo]!r} for {algo}, got {pol.get('class')!r}")
    if not _net_arch_ok(pol.get("net_arch"), algo):
        _fail(where, "policy.net_arch", f"must be a list of layer widths (integers >= 1) or a dict of them, "
                                        f"got {pol.get('net_arch')!r}")
    if pol.get("activation") not in ACTIVATIONS:
        _fail(where, "policy.activation", f"must be one of {ACTIVATIONS}, got {pol.get('activation')!r}")
    for k, v in pol.items():
        if k in ("class", "net_arch", "activation"):
            continue
        typ = POLICY_OPTIONS.get(k)
        if typ is None:
            _fail(where, f"policy.{k}", f"is not a known policy option (known: {sorted(POLICY_OPTIONS)})")
        ok = isinstance(v, bool) if typ is bool else (
            isinstance(v, int) and not isinstance(v, bool) and v >= 1 if typ is int else _finite(v))
        if not ok:
            _fail(where, f"policy.{k}", f"must be {'true or false' if typ is bool else 'a finite number'}, got {v!r}")
        if k in RECURRENT_OPTIONS and algo != "recurrent_ppo":
            _fail(where, f"policy.{k}", f"is an option of the recurrent policy only (algo 'recurrent_ppo'), not of {algo!r}")
    if algo == "recurrent_ppo":
        if "lstm_hidden_size" not in pol:
            _fail(where, "policy.lstm_hidden_size", "is required for algo 'recurrent_ppo' (the LSTM's width)")
        if pol.get("shared_lstm", False) and pol.get("enable_critic_lstm", True):
            _fail(where, "policy.shared_lstm", "and policy.enable_critic_lstm cannot both be true")
    w = meta["weights"]
    if not isinstance(w, dict) or w.get("file") != WEIGHTS:
        _fail(where, "weights.file", f"must be {WEIGHTS!r}, got {w.get('file') if isinstance(w, dict) else w!r}")
    if not isinstance(w.get("sha256"), str) or not re.fullmatch(r"[0-9a-f]{64}", w["sha256"]):
        _fail(where, "weights.sha256", f"must be 64 lowercase hex digits, got {w.get('sha256')!r}")
    for k in ("timesteps",):
        if meta.get(k) is not None:
            _int_field(where, meta, k, lo=0)
    if meta.get("eval_cost") is not None and not _finite(meta["eval_cost"]):
        _fail(where, "eval_cost", f"must be a finite number or null, got {meta['eval_cost']!r}")
    _check_constructors(meta, where)
    if fmt == FORMAT:
        got = meta.get("behaviour_sha256")
        if not isinstance(got, str) or not re.fullmatch(r"[0-9a-f]{64}", got):
            _fail(where, "behaviour_sha256", f"must be 64 lowercase hex digits (format {FORMAT!r}), got {got!r}")
        want = behaviour_digest(meta)
        if got != want:
            raise CheckpointError(f"{where}: {MANIFEST} does not match its behaviour_sha256 ({want[:12]}… instead of "
                                  f"{got[:12]}…): one of the fields {', '.join(BEHAVIOUR_FIELDS)} was edited or corrupted")
    elif "behaviour_sha256" in meta:
        _fail(where, "behaviour_sha256", f"belongs to format {FORMAT!r}, not {fmt!r}")
    return meta


def behaviour_digest(meta: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces, ASCII) of the manifest's
    :data:`BEHAVIOUR_FIELDS` that it holds."""
    fields = {k: meta[k] for k in BEHAVIOUR_FIELDS if k in meta}
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def stamp_manifest(meta: Mapping[str, Any]) -> Dict[str, Any]:
    """``meta`` in the current format with its ``behaviour_sha256`` (re)computed."""
    out = dict(meta, format=FORMAT)
    out["behaviour_sha256"] = behaviour_digest(out)
    return out


def check_agent_setup(core, mode: str, alpha, baseline, prev_input: bool = True, body_frame: bool = False,
                      observer_sees_residual: bool = True) -> None:
    """Build the residual controller of these settings on a one-team ``core`` and run
    it one control step from a reset, so that what its constructors refuse, and what the
    baseline refuses only when it first acts (a fixed-time observer that is unstable at
    the env's dt), raises here (``ValueError`` / ``TypeError`` / ``KeyError``) before
    any work."""
    from ftform_env.simulation import spawn_streams

    from .residual import ResidualController

    core.reset(None, [spawn_streams(0)])
    c = ResidualController(core_env(core), mode=mode, alpha=alpha, observer_sees_residual=observer_sees_residual,
                           baseline_params=baseline if mode == "residual" else None, prev_input=prev_input,
                           body_frame=body_frame)
    c.observe(core.observe())
    c.combine(np.zeros((1, c.n, c.input_dim)))


def _check_constructors(meta: Mapping[str, Any], where) -> None:
    """The fields as the constructors of a loaded agent take them (``_fail`` naming one)."""
    from .residual import baseline_spec

    mode, base = meta["mode"], meta.get("baseline")
    core = make_core(meta["env_kwargs"], 1, meta["env"])
    if base is not None:
        try:
            baseline_spec(core, base, meta["env"])
        except (KeyError, TypeError, ValueError) as e:
            _fail(where, "baseline", f"is refused ({type(e).__name__}: {e})")
    alpha = meta["alpha"]
    if mode == "pure" and not meta.get("pure_action_scale", False):
        alpha = 1.0  # as load_agent reads a manifest without the flag
    try:
        check_agent_setup(core, mode, alpha, base, prev_input=meta.get("prev_input", True),
                          body_frame=meta.get("body_frame", False),
                          observer_sees_residual=meta["observer_sees_residual"])
    except (KeyError, TypeError, ValueError) as e:
        field = "baseline" if mode == "residual" else "env_kwargs"
        _fail(where, field, f"does not run in the saved env (dt = {core.config.dt:g} s): {e}")


# --------------------------------------------------------------------------- reading
def is_checkpoint(path) -> bool:
    """Whether ``path`` is a checkpoint directory (it holds a manifest)."""
    return (Path(path) / MANIFEST).is_file()


def _is_zip(path: Path) -> bool:
    return path.suffix == ".zip" or zipfile.is_zipfile(path)


def _read_legacy_metadata(path: Path) -> Dict[str, Any]:
    """The manifest member of an SB3 zip checkpoint (only called with trust)."""
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path} is not a zip file: corrupt or truncated checkpoint (or not a checkpoint)")
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            if bad is not None:
                raise CheckpointError(f"{path}: corrupt zip (member {bad!r} fails its CRC check)")
            names = z.namelist()
            if "data" not in names:
                raise CheckpointError(f"{path}: corrupt or truncated checkpoint zip (no SB3 'data' member)")
            if MANIFEST not in names:
                raise CheckpointError(f"{path} has no {MANIFEST}: not an ftform agent checkpoint (a plain SB3 model?)")
            raw = z.read(MANIFEST)
    except CheckpointError:
        raise
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as e:
        raise CheckpointError(f"{path}: corrupt zip ({e})") from None
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: {MANIFEST} is not valid JSON ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != LEGACY_FORMAT:
        raise CheckpointError(f"{path}: unknown zip checkpoint format {meta.get('format') if isinstance(meta, dict) else None!r} "
                              f"(expected {LEGACY_FORMAT!r})")
    for k in ("algo", "mode", "alpha", "env", "env_kwargs", *SIZES):
        if k not in meta:
            raise CheckpointError(f"{path}: {MANIFEST} lacks {k!r}")
    return meta


def _checkpoint_dir(path) -> Path:
    p = Path(os.fspath(path))
    if not p.exists():
        raise CheckpointNotFoundError(f"checkpoint not found: {p}")
    if p.is_file() and p.name == MANIFEST:
        p = p.parent
    if p.is_dir():
        if not (p / MANIFEST).is_file():
            hint = [n for n in ("best", "last") if is_checkpoint(p / n)]
            extra = f" (a training run? pass e.g. {p / hint[0]})" if hint else ""
            raise CheckpointError(f"{p} is not an ftform checkpoint: no {MANIFEST} in it{extra}")
        return p
    if _is_zip(p):
        raise UntrustedCheckpointError(f"refusing to load {p}: {TRUST_HELP}")
    raise CheckpointError(f"{p} is not an ftform checkpoint (expected a directory with {MANIFEST} and {WEIGHTS})")


def read_metadata(path, trust: bool = False) -> Dict[str, Any]:
    """The validated manifest of a checkpoint.

    Parameters
    ----------
    path : path
        A checkpoint directory (or its ``ftform_agent.json``), or with ``trust`` an SB3
        zip checkpoint of the earlier format.
    trust : bool
        Accept an SB3 zip (whose loading would unpickle).  Reading a manifest never
        unpickles; the flag is asked here so that a command refuses such a file before
        it starts any work.

    Raises
    ------
    CheckpointError
        With what is wrong: missing, not a checkpoint, invalid JSON, a field by name.
    UntrustedCheckpointError
        An SB3 zip without ``trust``.
    """
    p = Path(os.fspath(path))
    if trust and p.is_file() and _is_zip(p):
        return _read_legacy_metadata(p)
    d = _checkpoint_dir(p)
    try:
        meta = json.loads((d / MANIFEST).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{d}: {MANIFEST} is not valid JSON ({e})") from None
    except OSError as e:
        raise CheckpointError(f"{d}: cannot read {MANIFEST} ({e})") from None
    return validate_manifest(meta, d)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _activation(name: str):
    import torch

    return {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[name]


def build_policy(meta: Mapping[str, Any]):
    """The untrained SB3 policy the manifest describes (spaces from the sizes)."""
    from gymnasium import spaces

    if meta["algo"] == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy as cls
    elif meta["algo"] == "recurrent_ppo":
        try:
            from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy as cls
        except ImportError:
            raise CheckpointError("a recurrent_ppo checkpoint needs sb3-contrib: pip install 'ftform[recurrent]'") from None
    else:
        from stable_baselines3.sac.policies import SACPolicy as cls
    pol = dict(meta["policy"])
    pol.pop("class")
    kwargs = dict(net_arch=pol.pop("net_arch"), activation_fn=_activation(pol.pop("activation")), **pol)
    obs_space = spaces.Box(-np.inf, np.inf, shape=(int(meta["residual_obs_dim"]),), dtype=np.float32)
    act_space = spaces.Box(-1.0, 1.0, shape=(int(meta["input_dim"]),), dtype=np.float32)
    return cls(obs_space, act_space, lambda _progress: 0.0, **kwargs)


def load_policy(path, meta: Optional[Mapping[str, Any]] = None, device: str = "cpu"):
    """The SB3 policy of a checkpoint directory, in evaluation mode (``.predict``).

    The weights file must match the manifest's SHA-256, hold exactly the tensors of the
    architecture the manifest describes (names and shapes), all finite."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    d = _checkpoint_dir(path)
    meta = read_metadata(d) if meta is None else meta
    wpath = d / WEIGHTS
    if not wpath.is_file():
        raise CheckpointError(f"{d}: the weights file {WEIGHTS} is missing")
    digest = _sha256(wpath)
    if digest != meta["weights"]["sha256"]:
        raise CheckpointError(f"{d}: {WEIGHTS} does not match the manifest (SHA-256 {digest[:12]}… instead of "
                              f"{meta['weights']['sha256'][:12]}…): corrupt, truncated or replaced")
    try:
        state = load_file(os.fspath(wpath), device=device)
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{d}: {WEIGHTS} cannot be read ({e})") from None
    policy = build_policy(meta)
    expected = policy.state_dict()
    missing = sorted(set(expected) - set(state))
    extra = sorted(set(state) - set(expected))
    if missing or extra:
        raise CheckpointError(f"{d}: {WEIGHTS} does not fit the manifest's policy: missing tensors {missing[:4]}, "
                              f"unexpected tensors {extra[:4]}")
    for k, t in state.items():
        if tuple(t.shape) != tuple(expected[k].shape):
            raise CheckpointError(f"{d}: tensor {k!r} has shape {tuple(t.shape)}, the manifest's policy needs "
                                  f"{tuple(expected[k].shape)}")
        if t.dtype != expected[k].dtype:
            raise CheckpointError(f"{d}: tensor {k!r} has dtype {t.dtype}, expected {expected[k].dtype}")
        if t.is_floating_point() and not bool(t.isfinite().all()):
            raise CheckpointError(f"{d}: tensor {k!r} holds NaN or inf")
    policy.load_state_dict(state, strict=True)
    policy.to(device)
    policy.set_training_mode(False)
    return policy


def load_model(path, meta: Optional[Mapping[str, Any]] = None, device: str = "cpu", trust: bool = False):
    """The full SB3 model of an SB3 zip checkpoint: unpickles, so only with ``trust=True``."""
    p = Path(os.fspath(path))
    if not trust:
        raise UntrustedCheckpointError(f"refusing to load {p}: {TRUST_HELP}")
    meta = _read_legacy_metadata(p) if meta is None else meta
    from stable_baselines3 import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}.get(meta["algo"])
    if cls is None:
        raise CheckpointError(f"{p}: unknown algorithm {meta['algo']!r}; known: {ALGOS}")
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Detected pickle protocol")  # torch, on a crafted member
            model = cls.load(os.fspath(p), device=device)
    except Exception as e:  # SB3 raises many kinds (KeyError, RuntimeError, pickle errors …)
        if isinstance(e, pickle.UnpicklingError):
            # torch's weights-only loader refused a member: its long message asks for a torch issue
            why = "a member is not a torch file of tensors (torch's weights-only loader refuses it)"
        else:
            why = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        raise CheckpointError(f"{p} is not a valid SB3 {meta['algo'].upper()} checkpoint: SB3 cannot load it "
                              f"({why})") from None
    shape = tuple(getattr(model.observation_space, "shape", ()) or ())
    if shape != (int(meta["residual_obs_dim"]),):
        raise CheckpointError(f"{p}: the network takes observations of shape {shape}, the metadata says "
                              f"({meta['residual_obs_dim']},)")
    return model


# --------------------------------------------------------------------------- writing
def _policy_spec(model, algo: str) -> Dict[str, Any]:
    """The JSON description of an SB3 model's policy (refuses what it cannot describe)."""
    import torch

    cls_name = POLICY_CLASS.get(algo)
    if cls_name is None or type(model.policy).__name__ != cls_name:
        raise CheckpointError(f"cannot save a {type(model.policy).__name__} for algo {algo!r} (expected {cls_name})")
    pk = dict(getattr(model, "policy_kwargs", {}) or {})
    spec: Dict[str, Any] = {"class": cls_name}
    act = pk.pop("activation_fn", torch.nn.Tanh if algo in ("ppo", "recurrent_ppo") else torch.nn.ReLU)  # SB3 defaults
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    if act not in names:
        raise CheckpointError(f"cannot save the activation {act!r} (known: {ACTIVATIONS})")
    spec["activation"] = names[act]
    net = pk.pop("net_arch", None)
    if net is None:
        raise CheckpointError("cannot save a policy without an explicit net_arch")
    spec["net_arch"] = json.loads(json.dumps(net))
    for k, v in pk.items():
        if k not in POLICY_OPTIONS:
            raise CheckpointError(f"cannot save the policy option {k!r} as data (known: {sorted(POLICY_OPTIONS)})")
        spec[k] = POLICY_OPTIONS[k](v)
    spec["use_sde"] = bool(getattr(model, "use_sde", False))
    return spec


def ppo_policy_from_state(state: Mapping[str, np.ndarray], obs_dim: int, input_dim: int, net_arch: Mapping[str, Any],
                          log_std_init: float):
    """An SB3 ``ActorCriticPolicy`` (tanh) holding ``state`` (SB3's tensor names), in
    evaluation mode, and its ``policy_kwargs``: how a policy trained by another library
    becomes a checkpoint (:class:`ExportedPolicy`).  A missing or extra tensor raises."""
    import torch

    net_arch = {"pi": list(net_arch["pi"]), "vf": list(net_arch["vf"])}
    spec = {"algo": "ppo", "residual_obs_dim": int(obs_dim), "input_dim": int(input_dim),
            "policy": {"class": "ActorCriticPolicy", "net_arch": net_arch, "activation": "tanh",
                       "log_std_init": float(log_std_init)}}
    policy = build_policy(spec)
    policy.load_state_dict({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in state.items()}, strict=True)
    policy.set_training_mode(False)
    return policy, {"net_arch": net_arch, "activation_fn": torch.nn.Tanh, "log_std_init": float(log_std_init)}


class ExportedPolicy:
    """An SB3 policy trained by another library, with the face :func:`save_agent` reads
    from an SB3 model: ``policy``, ``policy_kwargs``, ``use_sde``."""

    def __init__(self, policy, policy_kwargs):
        self.policy, self.policy_kwargs, self.use_sde = policy, policy_kwargs, False


def save_agent(model, path, metadata: Mapping[str, Any]) -> str:
    """Write ``model``'s policy as a checkpoint directory ``path`` (see the module doc).

    ``metadata`` holds the agent fields (:func:`agents.train.agent_metadata`); the
    format, policy architecture and weights record are added here, and the manifest is
    validated before anything is written.  The directory is written beside ``path`` and
    renamed into place, so ``path`` always holds a whole checkpoint; an existing ``path``
    that is not a checkpoint is refused.  Returns ``path``."""
    from safetensors.torch import save_file

    path = Path(os.fspath(path))
    if path.exists() and not is_checkpoint(path):
        raise CheckpointError(f"{path} exists and is not an ftform checkpoint: not replacing it")
    algo = metadata.get("algo")
    meta = {k: v for k, v in dict(metadata).items() if k not in ("format", "policy", "weights", "behaviour_sha256")}
    meta["format"] = FORMAT
    meta["policy"] = _policy_spec(model, algo)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
    try:
        state = {k: v.detach().to("cpu").clone().contiguous() for k, v in model.policy.state_dict().items()}
        save_file(state, os.fspath(tmp / WEIGHTS))
        meta["weights"] = {"file": WEIGHTS, "sha256": _sha256(tmp / WEIGHTS)}
        meta = stamp_manifest(json.loads(dumps_strict(meta)))  # the digest of exactly what is written
        validate_manifest(meta, path)
        (tmp / MANIFEST).write_text(dumps_strict(meta) + "\n", encoding="utf-8")
        os.chmod(tmp / WEIGHTS, default_mode())
        os.chmod(tmp / MANIFEST, default_mode())
        os.chmod(tmp, default_mode(directory=True))
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.old-"))
            os.rename(path, old / "ckpt")
        os.rename(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return os.fspath(path)


def convert_checkpoint(src, dest, trust: bool = False, device: str = "cpu") -> str:
    """Convert an SB3 zip checkpoint into a checkpoint directory ``dest``.

    Loading the zip unpickles, so ``trust=True`` is required.  The converted policy must
    give exactly the zip's deterministic actions on a batch of test observations, or
    nothing is written.  Returns ``dest``."""
    src = Path(os.fspath(src))
    if not trust:
        raise UntrustedCheckpointError(f"refusing to convert {src}: {TRUST_HELP}")
    if src.is_dir():
        what = ("already a checkpoint directory: there is nothing to convert, load it as it is" if is_checkpoint(src)
                else "a directory, not an SB3 zip checkpoint")
        raise CheckpointError(f"{src} is {what}")
    if not src.is_file():
        raise CheckpointNotFoundError(f"checkpoint not found: {src}")
    meta = _read_legacy_metadata(src)
    model = load_model(src, meta, device=device, trust=True)
    I = int(meta["input_dim"])
    if tuple(model.action_space.shape) != (I,) or not (np.all(model.action_space.low == -1) and np.all(model.action_space.high == 1)):
        raise CheckpointError(f"{src}: the network's action space {model.action_space} is not [-1, 1]^{I}")
    new = {k: v for k, v in meta.items() if k != "format"}
    new.setdefault("observer_sees_residual", True)
    new["converted_from"] = {"file": src.name, "format": LEGACY_FORMAT, "sha256": _sha256(src)}
    dest = Path(os.fspath(dest))
    if dest.exists() and not is_checkpoint(dest):
        raise CheckpointError(f"{dest} exists and is not an ftform checkpoint: not replacing it")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.convert-"))
    try:
        staged = tmp_parent / "ckpt"
        save_agent(model, staged, new)
        policy = load_policy(staged, device=device)
        rng = np.random.default_rng(0)
        obs = rng.normal(0.0, 2.0, size=(256, int(meta["residual_obs_dim"]))).astype(np.float32)
        a_old, _ = model.predict(obs, deterministic=True)
        a_new, _ = policy.predict(obs, deterministic=True)
        if not np.array_equal(a_old, a_new):
            raise CheckpointError(f"{src}: the converted policy's actions differ from the zip's "
                                  f"(max |Δ| = {np.abs(a_old - a_new).max():.3g}); nothing written")
        if dest.exists():
            shutil.rmtree(dest)
        os.rename(staged, dest)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    return os.fspath(dest)


# --------------------------------------------------------------------------- agents
def _check_env(path, meta, core) -> None:
    """Mismatches between a checkpoint and an env, each by name."""
    checks = (("n_agents", core.n, "number of followers N"), ("obs_dim", core.obs_dim, "observation size"),
              ("input_dim", core.input_dim, "physical input size"), ("action_dim", core.action_dim, "action size"))
    for key, have, what in checks:
        if int(meta[key]) != int(have):
            raise CheckpointError(f"{path}: {what} mismatch: the checkpoint was trained with {key} = {meta[key]}, "
                                  f"the env has {have}")
    fam = family(meta["env"])
    try:
        saved = fam.config_cls.from_options(**meta["env_kwargs"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: the checkpoint's env options are not accepted by this ftform_env ({e})") from None
    diff = config_differences(saved, core.config, ignore=POLICY_NEUTRAL_OPTIONS)
    if diff:
        raise CheckpointError(f"{path}: env options mismatch in {', '.join(diff)}: the env differs from the one the agent "
                              f"was trained on (checkpoint env_kwargs = {json.dumps(meta['env_kwargs'])})")


def load_agent(path, env=None, device: str = "cpu", check_env: bool = True, trust: bool = False):
    """Load a checkpoint as a policy with the baselines' interface.

    Parameters
    ----------
    path : path
        A checkpoint directory (``best`` / ``last`` of ``ftform train``), or with
        ``trust`` an SB3 zip of the earlier format.
    env : env, optional
        The PettingZoo env (or any object with ``.core``) the agent will drive; None
        builds a batch core from the saved env options (for array use).
    device : str
        Torch device of the network.
    check_env : bool
        Compare the env's options with the saved ones (the sizes are always checked).
    trust : bool
        Allow an SB3 zip, whose loading unpickles and can run code from the file.

    Returns
    -------
    ResidualAgent
        With ``reset``, ``__call__`` on dicts or arrays, and ``act``.
    """
    from .residual import ResidualAgent

    p = Path(os.fspath(path))
    legacy = trust and p.is_file() and _is_zip(p)
    meta = read_metadata(p, trust=trust)
    if env is None:
        try:
            env = core_env(make_core(meta["env_kwargs"], 1, meta["env"]))
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{path}: the checkpoint's env options are not accepted by this ftform_env ({e})") from None
    core = core_of(env)
    if check_env:
        _check_env(path, meta, core)
    else:
        for key, have in (("n_agents", core.n), ("obs_dim", core.obs_dim), ("input_dim", core.input_dim)):
            if int(meta[key]) != int(have):
                raise CheckpointError(f"{path}: {key} mismatch: checkpoint {meta[key]}, env {have}")
    net = load_model(p, meta, device=device, trust=True) if legacy else load_policy(p, meta, device=device)
    alpha = meta["alpha"]
    if meta["mode"] == "pure" and not meta.get("pure_action_scale", False):
        alpha = 1.0  # a manifest without the flag: its pure action is the whole input range
    try:
        return ResidualAgent(env, residual_fn=predictor(net), mode=meta["mode"], alpha=alpha, metadata=meta,
                             observer_sees_residual=bool(meta.get("observer_sees_residual", True)),
                             baseline_params=meta.get("baseline"), prev_input=meta.get("prev_input", True),
                             body_frame=meta.get("body_frame", False))
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: the checkpoint's baseline record is not accepted ({type(e).__name__}: {e})") from None


class RecurrentPredictor:
    """Deterministic action of a recurrent (LSTM) SB3 model or policy.

    Call it once per control step with the ``(M, R)`` residual observations; the LSTM
    state of every row is kept between calls.  ``reset(rows=None)`` starts the given rows
    (all by default) from a zero state at their next call, as at an episode start; a call
    with another number of rows than the previous one starts every row afresh.

    Parameters
    ----------
    model : RecurrentPPO or RecurrentActorCriticPolicy
        Anything with sb3-contrib's ``predict(obs, state, episode_start, deterministic)``.
    """

    def __init__(self, model):
        self.model = model
        self.state = None
        self.start: Optional[np.ndarray] = None

    def reset(self, rows=None) -> None:
        if rows is None or self.start is None:
            self.state, self.start = None, None
        else:
            self.start[np.asarray(rows, dtype=np.int64)] = True

    def __call__(self, r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=np.float32)
        M = r.shape[0]
        if self.start is None or self.start.shape[0] != M:
            self.state, self.start = None, np.ones(M, dtype=bool)
        a, self.state = self.model.predict(r, state=self.state, episode_start=self.start, deterministic=True)
        self.start = np.zeros(M, dtype=bool)
        return a


def is_recurrent(model) -> bool:
    """Whether an SB3 model or policy keeps an LSTM state (sb3-contrib's recurrent policies)."""
    pol = getattr(model, "policy", model)
    return hasattr(pol, "lstm_actor")


def predictor(model):
    """Deterministic action of an SB3 model or policy on ``(M, R)`` residual observations
    (a :class:`RecurrentPredictor`, with a ``reset``, for a recurrent one)."""
    if is_recurrent(model):
        return RecurrentPredictor(model)

    def fn(r: np.ndarray) -> np.ndarray:
        a, _ = model.predict(np.asarray(r, dtype=np.float32), deterministic=True)
        return a

    return fn
