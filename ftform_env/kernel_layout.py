"""Packed parameter layouts shared by the Python side and the compiled kernels.

The compiled step reads a core's parameters from one int64 and one float64 vector.  Each
vector is declared once below, as ``(name, size, meaning)`` fields laid end to end;
:func:`slots` derives the offsets from the declaration, and they are published as the
module constants ``IP_<name>`` / ``FP_<name>`` (and ``IP_SIZE``, ``FP_FIXED``) that the
kernels compile in as literals and the cores index by.  Also the codes of the
disturbance models and references the kernels evaluate themselves.  This module imports
no other module of the project, so :mod:`ftform_env.kernels`, :mod:`ftform_env.kernels_numba` and the baselines'
kernels import it without a cycle.
"""
from typing import Dict, Sequence, Tuple

Field = Tuple[str, int, str]


def slots(prefix: str, fields: Sequence[Field]) -> Tuple[Dict[str, int], int]:
    """``({prefix + name: offset}, total size)`` of ``fields`` laid end to end in order.

    Raises ``ValueError`` on a repeated name or a size below 1.
    """
    offsets: Dict[str, int] = {}
    at = 0
    for name, size, _meaning in fields:
        if prefix + name in offsets:
            raise ValueError(f"field {name!r} is declared twice")
        if not (isinstance(size, int) and size >= 1):
            raise ValueError(f"field {name!r}: size must be an int >= 1, got {size!r}")
        offsets[prefix + name] = at
        at += size
    return offsets, at


#: the int64 vector of a core (``ip``)
INT_PARAMS: Tuple[Field, ...] = (
    ("N", 1, "followers per team"),
    ("K", 1, "neighbour slots per follower"),
    ("M", 1, "message_dim"),
    ("E", 1, "edges of the graph schedule"),
    ("S", 1, "RK4 substeps per control step"),
    ("I", 1, "input_dim"),
    ("DIST", 1, "disturbance model (DIST_*)"),
    ("REF", 1, "reference (REF_*)"),
    ("LAG", 1, "1: actuator lag"),
    ("GAIN", 1, "1: actuator gain errors"),
    ("SAT", 1, "1: input saturation"),
    ("WHEEL", 1, "1: wheel-speed limits (WMR)"),
    ("TEAM", 1, "1: every agent gets the team reward"),
    ("MAXC", 1, "max_cycles"),
    ("SW", 1, "1: switching graph schedule"),
    ("OBS", 1, "1: the step kernel writes the observation (ideal links and sensing)"),
    ("C", 1, "disturbance channels"),
    ("DK", 1, "multi-sine terms or smooth-random knots per channel"),
    ("O", 1, "obs_dim"),
    ("ORDER", 1, "HMAS order m (0: WMR)"),
    ("DIM", 1, "HMAS dimension"),
    ("DSCALE", 1, "1: scale the kernel-evaluated disturbance by disturbance_scale"),
    ("T", 1, "graph schedule period"),
    ("OFF_SCALE", 1, "offset in fp of the input scale (I values)"),
    ("OFF_SAT", 1, "offset in fp of the saturation limits (I values)"),
    ("OFF_OFFS", 1, "offset in fp of the formation offsets (the model's)"),
    ("OFF_REF", 1, "offset in fp of the reference parameters (the model's)"),
    ("OFF_SRC", 1, "offset in si of the edge sources"),
    ("OFF_PIN", 1, "offset in sf of the pinning weights"),
    ("PACKET", 1, "packet_dim"),
    ("LP", 1, "leader packet length"),
    ("OWN", 1, "own block length"),
    ("CHUNK", 1, "agents (lanes) per chunk of whole teams"),
    ("PINNED", 1, "1: pinned leader access"),
)

#: the fixed head of the float64 vector of a core (``fp``); the variable-size parts follow
#: at the ``IP_OFF_*`` offsets
FLOAT_PARAMS: Tuple[Field, ...] = (
    ("DT", 1, "control step dt"),
    ("H", 1, "RK4 step h = dt / substeps"),
    ("HH", 1, "h / 2"),
    ("H6", 1, "h / 6"),
    ("R2", 1, "divergence radius squared"),
    ("W0", 1, "reward weight of the position error"),
    ("W1", 1, "reward weight of the heading / derivative error"),
    ("W2", 1, "reward weight of the effort"),
    ("MB", 1, "message_bound"),
    ("BETA", 1, "actuator lag factor"),
    ("VMAX", 1, "wheel-speed limit (WMR)"),
    ("HALF", 1, "half the wheel base (WMR)"),
    ("TWOHALF", 1, "the wheel base (WMR)"),
    ("DSCALE", 1, "disturbance_scale"),
    ("KNOT", 1, "knot interval of the smooth-random disturbance"),
)

_IP, IP_SIZE = slots("IP_", INT_PARAMS)
_FP, FP_FIXED = slots("FP_", FLOAT_PARAMS)
# module constants IP_N … and FP_DT …: numba reads them as compile-time literals
globals().update(_IP)
globals().update(_FP)

#: agents (lanes) per chunk of whole teams in the compiled step (``IP_CHUNK``)
CHUNK_LANES = 256

# Disturbance models evaluated inside the kernels; GENERIC: values precomputed per step.
DIST_NONE, DIST_CONST, DIST_MULTISINE, DIST_SMOOTH, DIST_GENERIC = range(5)
# References: WMR circle/straight (constant rates), varying; HMAS sinusoid, static.
REF_CONST, REF_VARYING, REF_SINUSOID, REF_STATIC, REF_GENERIC = range(5)
# Fields per multi-sine term in the packed disturbance row.
MS_AMP, MS_FREQ, MS_PHASE, MS_RC, MS_RS, MS_S, MS_C = range(7)
MS_FIELDS = 7

__all__ = ["slots", "INT_PARAMS", "FLOAT_PARAMS", "IP_SIZE", "FP_FIXED", *_IP, *_FP, "CHUNK_LANES",
           "DIST_NONE", "DIST_CONST", "DIST_MULTISINE", "DIST_SMOOTH", "DIST_GENERIC",
           "REF_CONST", "REF_VARYING", "REF_SINUSOID", "REF_STATIC", "REF_GENERIC",
           "MS_AMP", "MS_FREQ", "MS_PHASE", "MS_RC", "MS_RS", "MS_S", "MS_C", "MS_FIELDS"]
