"""The robot-model registry: every env id, ``<name>_formation_v0`` module, env class and
vector env is generated from a registered :class:`~ftform_env.robot_model.RobotModel`.

Registering a model (``register_model(MyModel())``) creates

* ``ftform_env.<name>_formation_v0``: ``parallel_env``, ``env`` / ``raw_env`` (AEC),
  ``gym_env`` (joint single-agent view), ``vector_env`` (native ``VectorEnv``), and the
  classes ``<Title>FormationEnv`` and ``<Title>FormationVectorEnv``;
* the ids ``ftform/<Title>Formation-v0`` and, when the model has a realistic plant
  (``realistic_summary``), ``ftform/<Title>FormationRealistic-v0``, with Gymnasium
  (entry point and ``vector_entry_point``) and PettingZoo's parallel registry.

The built-in models are listed in :data:`BUILTIN_MODELS` (one line each).
"""
from __future__ import annotations

import importlib
import re
import sys
import types
from typing import Dict

from .model_table import MODELS, get_model, model_names
from .robot_model import RobotModel

__all__ = ["BUILTIN_MODELS", "register_model", "get_model", "model_names", "v0_module"]

#: "module:attribute" of every built-in model, registered on ``import ftform_env``
BUILTIN_MODELS = (
    "ftform_env.wmr:WMR",
    "ftform_env.hmas:HMAS",
)

_MODELS: Dict[str, RobotModel] = MODELS  # the one table (``ftform_env.model_table``)
_MODULES: Dict[str, types.ModuleType] = {}


def v0_module(name: str) -> types.ModuleType:
    """The generated ``ftform_env.<name>_formation_v0`` module of a registered model."""
    get_model(name)
    return _MODULES[name]


def _check(model) -> None:
    from .config import TeamConfig

    if not isinstance(model, RobotModel):
        raise TypeError(f"register_model takes a RobotModel instance, got {type(model).__name__}")
    if not isinstance(model.name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", model.name):
        raise ValueError(f"a model name must be lower-case letters, digits and '_', got {model.name!r}")
    if not isinstance(model.title, str) or not re.fullmatch(r"[A-Z][A-Za-z0-9]*", model.title):
        raise ValueError(f"a model title must be CamelCase letters and digits, got {model.title!r}")
    cfg = model.config_cls
    if not (isinstance(cfg, type) and issubclass(cfg, TeamConfig)):
        raise TypeError(f"model {model.name!r}: config_cls must be a subclass of ftform_env.config.TeamConfig, got {cfg!r}")
    if cfg.model_name != model.name:
        raise ValueError(f"model {model.name!r}: {cfg.__name__}.model_name is {cfg.model_name!r}, it must be {model.name!r}")
    from .robot_model import Capabilities

    if not isinstance(model.capabilities, Capabilities):
        raise TypeError(f"model {model.name!r}: capabilities must be a ftform_env.robot_model.Capabilities, got "
                        f"{type(model.capabilities).__name__}")


def register_model(model: RobotModel) -> types.ModuleType:
    """Register a robot model: generate its module, env classes and ids.

    Parameters
    ----------
    model : RobotModel
        The model instance.  Registering the same instance again returns its module;
        another model under a registered name raises ``ValueError``.

    Returns
    -------
    module
        ``ftform_env.<name>_formation_v0``.
    """
    _check(model)
    old = _MODELS.get(model.name)
    if old is model:
        return _MODULES[model.name]
    if old is not None:
        raise ValueError(f"a robot model named {model.name!r} is already registered ({old!r})")
    _MODELS[model.name] = model
    module = _make_module(model)
    _MODULES[model.name] = module
    from .registration import register_ids

    register_ids(model, module.__name__)
    return module


def _make_module(model: RobotModel) -> types.ModuleType:
    from gymnasium.vector import AutoresetMode

    from .envs.joint import JointFormationEnv
    from .envs.parallel import FormationParallelEnv
    from .envs.vector import FormationVectorEnv

    short = f"{model.name}_formation_v0"
    modname = f"ftform_env.{short}"
    env_name, vec_name = f"{model.title}FormationEnv", f"{model.title}FormationVectorEnv"
    env_cls = type(env_name, (FormationParallelEnv,), {
        "__doc__": model.env_doc or f"The {model.title} formation team (``ftform/{model.title}Formation-v0``).",
        "__module__": modname, "model": model,
        "metadata": {"name": short, "render_modes": ["human", "rgb_array"], "render_fps": 30, "is_parallelizable": True},
    })
    vec_cls = type(vec_name, (FormationVectorEnv,), {
        "__doc__": f"``num_envs`` teams of ``ftform/{model.title}Formation-v0`` on one batch core; see ``{env_name}``.",
        "__module__": modname, "model": model,
        "metadata": {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": [], "name": short},
    })

    def parallel_env(**config):
        return env_cls(**config)

    def raw_env(**config):
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(env_cls(**config))

    def gym_env(**config):
        return JointFormationEnv(env_cls, **config)

    def vector_env(num_envs: int = 1, **config):
        return vec_cls(num_envs, **config)

    parallel_env.__doc__ = f"The PettingZoo parallel env; ``config`` as documented on ``{env_name}``."
    raw_env.__doc__ = "AEC version (PettingZoo convention) via ``parallel_to_aec``."
    gym_env.__doc__ = f"Joint single-agent Gymnasium view (registered as ``ftform/{model.title}Formation-v0``)."
    vector_env.__doc__ = ("Native Gymnasium ``VectorEnv`` of ``num_envs`` sub-envs, each the joint view of "
                          "``gym_env(**config)``, on one batch core (``vector_entry_point`` of the id).")
    module = types.ModuleType(modname, f"``{short}``: {model.summary} (see ``{env_name}``).")
    for fn in (parallel_env, raw_env, gym_env, vector_env):
        fn.__module__ = modname
        fn.__qualname__ = fn.__name__
        setattr(module, fn.__name__, fn)
    module.env = raw_env
    setattr(module, env_name, env_cls)
    setattr(module, vec_name, vec_cls)
    module.model = model
    module.__all__ = ["parallel_env", "env", "raw_env", "gym_env", "vector_env", env_name, vec_name]
    sys.modules[modname] = module
    setattr(importlib.import_module("ftform_env"), short, module)
    return module


def register_builtin_models() -> None:
    """Register every model of :data:`BUILTIN_MODELS` (idempotent)."""
    for entry in BUILTIN_MODELS:
        mod, attr = entry.split(":")
        register_model(getattr(importlib.import_module(mod), attr))
