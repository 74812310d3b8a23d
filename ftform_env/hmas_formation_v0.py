"""``hmas_formation_v0``: the high-order integrator formation team (see ``HMASFormationEnv``)."""
from .envs.joint import JointFormationEnv
from .envs.hmas_formation import HMASFormationEnv

__all__ = ["parallel_env", "env", "raw_env", "gym_env", "vector_env", "HMASFormationEnv"]


def parallel_env(**config) -> HMASFormationEnv:
    """The PettingZoo parallel env; ``config`` as documented on ``HMASFormationEnv``."""
    return HMASFormationEnv(**config)


def raw_env(**config):
    """AEC version (PettingZoo convention) via ``parallel_to_aec``."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**config))


env = raw_env


def gym_env(**config) -> JointFormationEnv:
    """Joint single-agent Gymnasium view (registered as ``ftform/HMASFormation-v0``)."""
    return JointFormationEnv(HMASFormationEnv, **config)


def vector_env(num_envs: int = 1, **config):
    """Native Gymnasium ``VectorEnv`` of ``num_envs`` sub-envs, each the joint view of
    ``gym_env(**config)``, on one batch core (``vector_entry_point`` of the id)."""
    from .envs.vector import HMASFormationVectorEnv

    return HMASFormationVectorEnv(num_envs, **config)
