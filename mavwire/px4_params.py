"""PX4's parameter encoding on the wire: integer values travel byte-wise in the float field.

PX4 (and so MAVSDK and QGroundControl) puts an INT32 parameter's four bytes, unchanged,
into the REAL32 `param_value` field of PARAM_VALUE / PARAM_SET
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE). Reading that float as a number is wrong:
its bits are the int's.
"""

from __future__ import annotations

import struct

# MAV_PARAM_TYPE values that PX4 sends byte-wise (everything but REAL32 / REAL64)
INT8, UINT8, INT16, UINT16, UINT32, INT32 = 2, 1, 4, 3, 5, 6
INTEGER_TYPES = frozenset((INT8, UINT8, INT16, UINT16, UINT32, INT32))


def int_to_wire(value: int) -> float:
    """The float whose four bytes are the int32 `value` (what PX4 sends)."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def wire_to_int(wire: float) -> int:
    """The int32 whose four bytes the float `wire` carries."""
    return struct.unpack("<i", struct.pack("<f", wire))[0]


def decode(wire: float, ptype: int) -> float:
    """The value of a PARAM_VALUE field of MAV_PARAM_TYPE `ptype` (integers byte-wise)."""
    if ptype in INTEGER_TYPES:
        return float(wire_to_int(wire))
    return float(wire)
