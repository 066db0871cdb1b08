"""Whether the used fields of a MAVLink telemetry message can be true.

A message whose position or velocity is NaN/inf or beyond any flight (`POS_MAX_M`,
`VEL_MAX_MPS`) is not used by a reader: it is dropped and counted, and the telemetry goes
stale, which the reader's safety layer treats as a lost link.
"""

from __future__ import annotations

import math
from typing import Any

POS_MAX_M = 1.0e6
VEL_MAX_MPS = 300.0


def implausible(msg: Any) -> str | None:
    """Why the used fields of a telemetry message cannot be true (None when plausible)."""
    mtype = msg.get_type()
    if mtype == "LOCAL_POSITION_NED":
        pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(v) for v in (*pos, *vel)):
            return "non-finite"
        if max(map(abs, pos)) > POS_MAX_M or max(map(abs, vel)) > VEL_MAX_MPS:
            return "out of range"
    elif mtype == "GPS_RAW_INT" and msg.fix_type >= 3:
        if not (abs(msg.lat) <= 900_000_000 and abs(msg.lon) <= 1_800_000_000):
            return "position out of range"
    elif mtype == "HOME_POSITION":
        xyz = (msg.x, msg.y, msg.z)
        if not all(math.isfinite(v) and abs(v) <= POS_MAX_M for v in xyz):
            return "non-finite or out of range"
    elif mtype == "NAMED_VALUE_FLOAT" and not (math.isfinite(msg.value) and abs(msg.value) <= 1e6):
        return "non-finite or out of range"
    return None
