"""agents: learned residual policies on top of the scripted baselines, and the ``ftform``
command line.  Importing this package does not import torch or SB3: the names below
are resolved lazily, on first use (see docs/agents.md).

* ``agents.residual``    the residual formulation, ``ResidualAgent`` (no torch at import)
* ``agents.vec_adapter`` ``FormationVecEnv`` (SB3 VecEnv over one batch core), the
  centralised ``CentralizedResidualEnv``
* ``agents.train``       ``ftform train``
* ``agents.compare``     ``ftform compare``
* ``agents.metrics``     rollouts on held-out seeds, metrics, ``comparison_cost``
* ``agents.loading``     ``load_agent`` / ``save_agent`` / ``convert_checkpoint`` (safetensors
  checkpoints; SB3 zips only with ``trust=True``)
"""

_LAZY = {
    "ResidualAgent": "agents.residual",
    "ResidualController": "agents.residual",
    "FormationVecEnv": "agents.vec_adapter",
    "CentralizedResidualEnv": "agents.vec_adapter",
    "comparison_cost": "agents.metrics",
    "load_agent": "agents.loading",
    "save_agent": "agents.loading",
    "CheckpointError": "agents.loading",
    "UntrustedCheckpointError": "agents.loading",
    "convert_checkpoint": "agents.loading",
    "scenario_kwargs": "agents.common",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")
