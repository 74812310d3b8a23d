"""The table of registered robot models, by name.

:mod:`ftform_env.model_registry` fills it (``register_model``) and builds the env classes
and ids; the configuration reads it (``TeamConfig`` looks up its model) from here, a
module that imports no other part of ``ftform_env``, so ``config`` does not import the
registry that imports the envs that import ``config``.
"""
from __future__ import annotations

from typing import Dict, Tuple

__all__ = ["get_model", "model_names"]

#: name -> the registered :class:`~ftform_env.robot_model.RobotModel`
MODELS: Dict[str, object] = {}


def get_model(name: str):
    """The registered model called ``name`` (``KeyError`` naming the registered ones)."""
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise KeyError(f"no robot model {name!r} is registered; registered: {sorted(MODELS)}") from None


def model_names() -> Tuple[str, ...]:
    """Names of the registered models, in registration order."""
    return tuple(MODELS)
