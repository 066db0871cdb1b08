"""What each UAV is sent: SET_POSITION_TARGET_LOCAL_NED in its own local frame.

Modes (docs/px4-mavlink.md: PX4 realises acceleration setpoints open loop):

- `accel`: the allocated horizontal acceleration with a z position holding the altitude
  (type_mask 3387: x, y, velocities, afz, yaw and yaw rate ignored). The paper's
  interface; exact with an ideal vehicle, drag- and bias-limited on PX4.
- `track`: position + velocity + acceleration feed-forward of the formation reference
  (type_mask 3072: only yaw and yaw rate ignored); PX4's own position controller closes
  the loop, so drag and thrust bias are rejected and the formation holds.
- `track` with the position loop in the bridge (`velocity_track`, guidance.position_loop):
  horizontal velocity + acceleration feed-forward, z position (type_mask 3075: x, y
  positions, yaw and yaw rate ignored); over a radio link whose delay varies a velocity
  that acts late is only a x delay wrong, a position v x delay.
- hold: zero velocity (type_mask 3527), the first thing sent on any safety trigger.
- position: position only (type_mask 3576), for take-off and hover.

Targets arrive in the common NED frame (paper X-Y horizontal); the conversion into the
vehicle's frame is `CommonFrame.to_local` (a position) or none (velocity, acceleration).
"""

from __future__ import annotations

import numpy as np

from bridge.frames import CommonFrame, Geodetic
from bridge.links import Setpoint

MODES = ("accel", "track")

MASK_ACCEL_ALT = 0b1101_0011_1011  # 3387
MASK_PVA = 0b1100_0000_0000  # 3072
MASK_VA_ALT = 0b1100_0000_0011  # 3075
MASK_VELOCITY = 0b1101_1100_0111  # 3527
MASK_POSITION = 0b1101_1111_1000  # 3576
MASK_POSITION_VEL = 0b1101_1100_0000  # 3520


def accel_with_altitude(
    frame: CommonFrame, origin: Geodetic, a_xy: np.ndarray, down: float
) -> Setpoint:
    """Horizontal acceleration (paper frame), altitude held at common-frame `down`."""
    z = frame.down_to_local(origin, down)
    return Setpoint(
        MASK_ACCEL_ALT, pos=np.array([0.0, 0.0, z]), acc=np.array([a_xy[0], a_xy[1], 0.0])
    )


def track(
    frame: CommonFrame,
    origin: Geodetic,
    pos_xy: np.ndarray,
    vel_xy: np.ndarray,
    acc_xy: np.ndarray,
    down: float,
    v_down: float = 0.0,
) -> Setpoint:
    """Position + velocity + acceleration feed-forward (paper frame horizontal)."""
    p = frame.to_local(origin, np.array([pos_xy[0], pos_xy[1], down]))
    return Setpoint(
        MASK_PVA,
        pos=p,
        vel=np.array([vel_xy[0], vel_xy[1], v_down]),
        acc=np.array([acc_xy[0], acc_xy[1], 0.0]),
    )


def velocity_track(
    frame: CommonFrame,
    origin: Geodetic,
    vel_xy: np.ndarray,
    acc_xy: np.ndarray,
    down: float,
    v_down: float = 0.0,
) -> Setpoint:
    """Horizontal velocity + acceleration feed-forward (paper frame), altitude held at
    common-frame `down` with `v_down` feed-forward (PX4 takes the mix axis by axis)."""
    z = frame.down_to_local(origin, down)
    return Setpoint(
        MASK_VA_ALT,
        pos=np.array([0.0, 0.0, z]),
        vel=np.array([vel_xy[0], vel_xy[1], v_down]),
        acc=np.array([acc_xy[0], acc_xy[1], 0.0]),
    )


def hold() -> Setpoint:
    """Zero velocity: brake where you are."""
    return Setpoint(MASK_VELOCITY)


def position(
    frame: CommonFrame,
    origin: Geodetic,
    pos_ned: np.ndarray,
    v_down: float = 0.0,
    vel_ne: np.ndarray | None = None,
) -> Setpoint:
    """A position (common NED) with a vertical (and horizontal) velocity feed-forward."""
    p = frame.to_local(origin, np.asarray(pos_ned, float))
    vn, ve = (0.0, 0.0) if vel_ne is None else (float(vel_ne[0]), float(vel_ne[1]))
    return Setpoint(MASK_POSITION_VEL, pos=p, vel=np.array([vn, ve, v_down]))
