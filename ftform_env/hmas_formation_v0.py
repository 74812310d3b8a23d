"""``hmas_formation_v0``: the high-order integrator formation team (see ``HMASFormationEnv``)."""
from .envs.joint import JointFormationEnv
from .envs.hmas_formation import HMASFormationEnv

__all__ = ["parallel_env", "env", "raw_env", "gym_env", "HMASFormationEnv"]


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
