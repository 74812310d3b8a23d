"""Registration of the env ids with Gymnasium and PettingZoo.

The ids come from the registered robot models (:mod:`ftform_env.model_registry`):
``ftform/<Title>Formation-v0`` for every model and ``ftform/<Title>FormationRealistic-v0``
(``scenario="qbot_realistic"``) for a model with a realistic plant.
"""
from __future__ import annotations

import gymnasium
import pettingzoo

#: id → (joint Gymnasium entry point, PettingZoo parallel entry point, one-line summary)
ENV_IDS = {}

#: default options of an id (user kwargs override them)
ID_KWARGS = {}

#: id → native ``VectorEnv`` factory, called by ``gymnasium.make_vec(id, num_envs=B,
#: vectorization_mode="vector_entry_point", **config)`` as ``factory(num_envs=B, **config)``.
VECTOR_ENTRY_POINTS = {}


def register_ids(model, module: str) -> None:
    """Add and register the ids of ``model`` whose generated module is ``module``."""
    ids = {f"ftform/{model.title}Formation-v0": (model.summary, {})}
    if model.realistic_summary:
        ids[f"ftform/{model.title}FormationRealistic-v0"] = (model.realistic_summary, {"scenario": "qbot_realistic"})
    for env_id, (summary, kwargs) in ids.items():
        ENV_IDS[env_id] = (f"{module}:gym_env", f"{module}:parallel_env", summary)
        VECTOR_ENTRY_POINTS[env_id] = f"{module}:vector_env"
        if kwargs:
            ID_KWARGS[env_id] = kwargs
        _register(env_id)


def _register(env_id: str) -> None:
    gym_entry, pz_entry, _ = ENV_IDS[env_id]
    kwargs = dict(ID_KWARGS.get(env_id, {}))
    if env_id not in gymnasium.registry:
        gymnasium.register(id=env_id, entry_point=gym_entry, vector_entry_point=VECTOR_ENTRY_POINTS[env_id], kwargs=kwargs)
    # pettingzoo < 1.28 has no registry; the module entry points still work there.
    if hasattr(pettingzoo, "register") and env_id not in getattr(pettingzoo, "parallel_registry", {}):
        pettingzoo.register("parallel", env_id, entry_point=pz_entry, kwargs=kwargs)


def register_all() -> None:
    """(Re-)register every known id (e.g. after a Gymnasium registry was cleared)."""
    for env_id in ENV_IDS:
        _register(env_id)
