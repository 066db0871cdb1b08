"""SET_POSITION_TARGET_LOCAL_NED as PX4's mavlink receiver and position controller read it.

`parse_setpoint` turns the message fields into a `Setpoint` (per axis: position,
velocity, acceleration or None) or a rejection reason. Accepted: frames LOCAL_NED (1)
and BODY_NED (8); in BODY_NED positions are dropped and velocity / acceleration are
rotated by the vehicle's yaw, each only when all three of its axes are given (PX4's
rule). Rejected: other frames; FORCE (bit 9) with acceleration; nothing given; an axis
with no setpoint at all or x/y given unpaired (PX4's PositionControl input check);
non-finite or absurd values in any field that is used. A rejected setpoint is dropped
whole: it is neither proof of life nor integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8

POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
FORCE_SET = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

# Beyond these a field is treated as corrupt, not as a command.
MAX_ABS_POS_M = 1.0e6
MAX_ABS_VEL_MPS = 1.0e3
MAX_ABS_ACC_MPS2 = 1.0e3
MAX_ABS_YAW_RATE = 100.0

Axis3 = tuple[float | None, float | None, float | None]


@dataclass(frozen=True)
class Setpoint:
    """One accepted trajectory setpoint in the vehicle's local NED frame."""

    pos: Axis3
    vel: Axis3
    acc: Axis3
    yaw: float | None
    yaw_rate: float | None
    type_mask: int
    frame: int
    stamp_ms: int

    @property
    def kind(self) -> str:
        """'position', 'velocity', 'acceleration' or a '+'-joined mix."""
        parts = [
            name
            for name, v in (
                ("position", self.pos),
                ("velocity", self.vel),
                ("acceleration", self.acc),
            )
            if any(x is not None for x in v)
        ]
        return "+".join(parts)


def _finite_within(x: float, bound: float) -> bool:
    return math.isfinite(x) and abs(x) <= bound


def parse_setpoint(
    *,
    time_boot_ms: int,
    frame: int,
    type_mask: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
    vehicle_yaw: float,
) -> Setpoint | str:
    """The setpoint PX4 would act on, or a short reason why it drops the message."""
    if frame == FRAME_LOCAL_NED:
        p: list[float | None] = [None if type_mask & (1 << i) else pos[i] for i in range(3)]
        v: list[float | None] = [None if type_mask & (1 << (3 + i)) else vel[i] for i in range(3)]
        a: list[float | None] = [None if type_mask & (1 << (6 + i)) else acc[i] for i in range(3)]
    elif frame == FRAME_BODY_NED:
        p = [None, None, None]
        c, s = math.cos(vehicle_yaw), math.sin(vehicle_yaw)
        if type_mask & VEL_IGNORE:
            v = [None, None, None]
        else:
            v = [c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2]]
        if type_mask & ACC_IGNORE:
            a = [None, None, None]
        else:
            a = [c * acc[0] - s * acc[1], s * acc[0] + c * acc[1], acc[2]]
    else:
        return f"frame {frame} unsupported"
    raw_used = [(pos[i], MAX_ABS_POS_M) for i in range(3) if not type_mask & (1 << i)] + [
        (vel[i], MAX_ABS_VEL_MPS) for i in range(3) if not type_mask & (1 << (3 + i))
    ]
    raw_used += [(acc[i], MAX_ABS_ACC_MPS2) for i in range(3) if not type_mask & (1 << (6 + i))]
    if frame == FRAME_BODY_NED:
        raw_used = [(x, b) for x, b in raw_used if b != MAX_ABS_POS_M]
    if not all(_finite_within(x, b) for x, b in raw_used):
        return "non-finite or absurd value"
    yaw_sp = None if type_mask & YAW_IGNORE else yaw
    yaw_rate_sp = None if type_mask & YAW_RATE_IGNORE else yaw_rate
    if yaw_sp is not None and not _finite_within(yaw_sp, 100.0):
        return "non-finite yaw"
    if yaw_rate_sp is not None and not _finite_within(yaw_rate_sp, MAX_ABS_YAW_RATE):
        return "non-finite yaw rate"
    has_p = any(x is not None for x in p)
    has_v = any(x is not None for x in v)
    has_a = any(x is not None for x in a)
    if has_a and type_mask & FORCE_SET:
        return "force not supported"
    if not (has_p or has_v or has_a):
        return "no position, velocity or acceleration"
    for i in range(3):
        if p[i] is None and v[i] is None and a[i] is None:
            return f"axis {'xyz'[i]} has no setpoint"
    for name, vec in (("position", p), ("velocity", v), ("acceleration", a)):
        if (vec[0] is None) != (vec[1] is None):
            return f"{name} x and y must come in pairs"
    return Setpoint(
        pos=(p[0], p[1], p[2]),
        vel=(v[0], v[1], v[2]),
        acc=(a[0], a[1], a[2]),
        yaw=yaw_sp,
        yaw_rate=yaw_rate_sp,
        type_mask=type_mask,
        frame=frame,
        stamp_ms=time_boot_ms,
    )
