"""Registration of the env ids with Gymnasium and PettingZoo (done on import)."""
from __future__ import annotations

import gymnasium
import pettingzoo

#: id → (joint Gymnasium entry point, PettingZoo parallel entry point, one-line summary)
ENV_IDS = {
    "ftform/WMRFormation-v0": (
        "ftform_env.wmr_formation_v0:gym_env",
        "ftform_env.wmr_formation_v0:parallel_env",
        "disturbed unicycle team (eq 14-15) tracking a virtual leader in formation over a directed graph",
    ),
    "ftform/HMASFormation-v0": (
        "ftform_env.hmas_formation_v0:gym_env",
        "ftform_env.hmas_formation_v0:parallel_env",
        "high-order integrator chains (eq 1-2) tracking a leader in formation over a directed graph",
    ),
    "ftform/WMRFormationRealistic-v0": (
        "ftform_env.wmr_formation_v0:gym_env",
        "ftform_env.wmr_formation_v0:parallel_env",
        "the WMR team with scenario='qbot_realistic': delayed lossy links, switching graph, QBot 2e limits, noise, mismatch",
    ),
    "ftform/HMASFormationRealistic-v0": (
        "ftform_env.hmas_formation_v0:gym_env",
        "ftform_env.hmas_formation_v0:parallel_env",
        "the HMAS team with scenario='qbot_realistic': delayed lossy links, switching graph, lag, saturation, noise, mismatch",
    ),
}

#: default options of an id (user kwargs override them)
ID_KWARGS = {
    "ftform/WMRFormationRealistic-v0": {"scenario": "qbot_realistic"},
    "ftform/HMASFormationRealistic-v0": {"scenario": "qbot_realistic"},
}


#: id → native ``VectorEnv`` factory, called by ``gymnasium.make_vec(id, num_envs=B,
#: vectorization_mode="vector_entry_point", **config)`` as ``factory(num_envs=B, **config)``.
VECTOR_ENTRY_POINTS = {
    "ftform/WMRFormation-v0": "ftform_env.wmr_formation_v0:vector_env",
    "ftform/HMASFormation-v0": "ftform_env.hmas_formation_v0:vector_env",
    "ftform/WMRFormationRealistic-v0": "ftform_env.wmr_formation_v0:vector_env",
    "ftform/HMASFormationRealistic-v0": "ftform_env.hmas_formation_v0:vector_env",
}


def register_all() -> None:
    for env_id, (gym_entry, pz_entry, _) in ENV_IDS.items():
        kwargs = dict(ID_KWARGS.get(env_id, {}))
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=gym_entry, vector_entry_point=VECTOR_ENTRY_POINTS[env_id], kwargs=kwargs)
        # pettingzoo < 1.28 has no registry; the module entry points still work there.
        if hasattr(pettingzoo, "register") and env_id not in getattr(pettingzoo, "parallel_registry", {}):
            pettingzoo.register("parallel", env_id, entry_point=pz_entry, kwargs=kwargs)
