"""baselines: the paper's distributed fixed-time observer + integral-sliding-mode protocol
as scripted policies for the ftform envs, a linear comparison, and the studies.

The controllers by name (:mod:`baselines.registry`): ``register(name, factory, supports=…)``,
``make(name, env)`` and ``names(env=None)``."""
from .params import HMASParams, ObserverParams, ReachingParams, SurfaceParams, WMRParams, paper_printed_wmr_params
from .policies import FixedTimeHMASPolicy, FixedTimeWMRPolicy, LinearConsensusPolicy, LinearConsensusWMRPolicy
from .registry import make, names, register, register_law

__all__ = [
    "FixedTimeHMASPolicy",
    "FixedTimeWMRPolicy",
    "LinearConsensusPolicy",
    "LinearConsensusWMRPolicy",
    "HMASParams",
    "WMRParams",
    "ObserverParams",
    "SurfaceParams",
    "ReachingParams",
    "paper_printed_wmr_params",
    "register",
    "make",
    "names",
    "register_law",
]
