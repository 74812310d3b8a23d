"""ftform_env: multi-agent formation-tracking environments from "Distributed Fixed-Time
Formation Tracking Control for the Multi-Agent System and an Application in Wheeled
Mobile Robots".

Importing this package registers ``ftform/WMRFormation-v0`` and
``ftform/HMASFormation-v0`` with Gymnasium (joint single-agent view) and with
PettingZoo's parallel registry.  It imports no torch, SB3 or matplotlib.
"""
from . import hmas_formation_v0, wmr_formation_v0
from .config import HMASConfig, WMRConfig
from .registration import ENV_IDS, register_all
from .topology import Topology

__version__ = "0.1.0"
__all__ = ["wmr_formation_v0", "hmas_formation_v0", "Topology", "WMRConfig", "HMASConfig", "ENV_IDS", "__version__"]

register_all()
