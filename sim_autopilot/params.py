"""The parameters one emulated vehicle honours, with PX4's names where PX4 has them.

Values are kept as float32 (REAL32) or int32 (INT32), as PX4 stores them. On the wire
INT32 values use PX4's byte-wise encoding: the int's four bytes are sent in the float
field of PARAM_VALUE / PARAM_SET (MAVSDK and QGroundControl expect that from PX4).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from mavwire import px4_params

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), type, default, inclusive bounds, meaning."""

    name: str
    ptype: int
    default: float
    lo: float
    hi: float
    doc: str


RESPONSES = ("ideal", "lag", "px4")

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "offboard loss timeout [s]"),
    ParamSpec(
        "COM_OBL_RC_ACT",
        INT32,
        0,
        0,
        7,
        "offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, "
        "5 Hold, 6 Terminate, 7 Disarm",
    ),
    ParamSpec("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0, "auto-disarm after landing [s]"),
    ParamSpec("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 60.0, "auto-disarm without takeoff [s]"),
    ParamSpec("MPC_XY_VEL_MAX", REAL32, 25.0, 0.0, 100.0, "horizontal speed limit [m/s]"),
    ParamSpec("MPC_ACC_HOR_MAX", REAL32, 25.0, 0.0, 100.0, "horizontal accel limit [m/s^2]"),
    ParamSpec("MPC_TILTMAX_AIR", REAL32, 45.0, 1.0, 89.0, "tilt limit, px4 response [deg]"),
    ParamSpec("MPC_ACC_UP_MAX", REAL32, 4.0, 0.1, 30.0, "upward accel limit [m/s^2]"),
    ParamSpec("MPC_ACC_DOWN_MAX", REAL32, 3.0, 0.1, 30.0, "downward accel limit [m/s^2]"),
    ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.1, 20.0, "climb rate limit [m/s]"),
    ParamSpec("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.1, 20.0, "descent rate limit [m/s]"),
    ParamSpec("MPC_TKO_SPEED", REAL32, 1.5, 0.1, 10.0, "takeoff climb rate [m/s]"),
    ParamSpec("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 10.0, "landing descent rate [m/s]"),
    ParamSpec("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.1, 500.0, "default takeoff height [m]"),
    ParamSpec("MPC_XY_P", REAL32, 0.95, 0.0, 10.0, "horizontal position gain [1/s]"),
    ParamSpec("MPC_XY_VEL_P_ACC", REAL32, 1.8, 0.0, 20.0, "horizontal velocity P [1/s]"),
    ParamSpec("MPC_XY_VEL_I_ACC", REAL32, 0.4, 0.0, 20.0, "horizontal velocity I [1/s^2]"),
    ParamSpec("MPC_Z_P", REAL32, 1.0, 0.0, 10.0, "vertical position gain [1/s]"),
    ParamSpec("MPC_Z_VEL_P_ACC", REAL32, 4.0, 0.0, 30.0, "vertical velocity P [1/s]"),
    ParamSpec("MPC_Z_VEL_I_ACC", REAL32, 2.0, 0.0, 30.0, "vertical velocity I [1/s^2]"),
    # PX4 v1.16 stock values; used by the px4 response only
    ParamSpec("MPC_XY_VEL_D_ACC", REAL32, 0.2, 0.0, 2.0, "horizontal velocity D [-], px4 resp."),
    ParamSpec("MPC_Z_VEL_D_ACC", REAL32, 0.0, 0.0, 2.0, "vertical velocity D [-], px4 resp."),
    ParamSpec("MPC_VELD_LP", REAL32, 5.0, 0.0, 10.0, "velocity derivative low-pass [Hz]"),
    ParamSpec("COM_SPOOLUP_TIME", REAL32, 1.0, 0.0, 5.0, "motor spool-up after arming [s]"),
    ParamSpec("MPC_TKO_RAMP_T", REAL32, 3.0, 0.0, 5.0, "take-off climb-limit ramp [s]"),
    ParamSpec("RTL_SPEED", REAL32, 5.0, 0.1, 25.0, "emulated return speed [m/s]"),
    ParamSpec(
        "SIM_RESPONSE", INT32, 0, 0, 2, "vehicle response: 0 ideal, 1 lag, 2 px4 (open loop)"
    ),
    ParamSpec("SIM_RESP_TAU", REAL32, 0.2, 0.0, 5.0, "lag / tilt time constant [s]"),
    ParamSpec("SIM_KDV", REAL32, 0.0, 0.0, 20.0, "linear drag per unit mass [1/s]"),
    ParamSpec("SIM_BIAS_STD", REAL32, 0.0, 0.0, 5.0, "hover-thrust bias drift std [m/s^2]"),
    ParamSpec("SIM_BIAS_TAU", REAL32, 5.0, 0.1, 600.0, "bias drift correlation time [s]"),
    # PX4's estimation error (sim_autopilot/estimator.py); zero: the estimate is the truth
    ParamSpec("SIM_EST_P_STD", REAL32, 0.0, 0.0, 5.0, "est. position error std, x/y [m]"),
    ParamSpec("SIM_EST_PZ_STD", REAL32, 0.0, 0.0, 5.0, "est. position error std, z [m]"),
    ParamSpec("SIM_EST_V_STD", REAL32, 0.0, 0.0, 5.0, "est. velocity error std, x/y [m/s]"),
    ParamSpec("SIM_EST_VZ_STD", REAL32, 0.0, 0.0, 5.0, "est. velocity error std, z [m/s]"),
    ParamSpec("SIM_EST_TAU", REAL32, 1.7, 0.05, 600.0, "est. error correlation time [s]"),
    ParamSpec("SIM_FS_DESC", REAL32, 0.8, 0.0, 5.0, "failsafe descent without sticks [m/s]"),
    ParamSpec("SIM_MASS", REAL32, 1.5, 0.01, 100.0, "vehicle mass [kg]"),
)

SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in SPECS}


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def encode_wire(spec: ParamSpec, value: float) -> float:
    """The float carried in PARAM_VALUE for this value (byte-wise for INT32)."""
    if spec.ptype == INT32:
        return px4_params.int_to_wire(int(value))
    return _f32(value)


def decode_wire(spec: ParamSpec, wire: float, ptype: int) -> float | None:
    """The value a PARAM_SET carries, or None when it cannot be decoded."""
    if not math.isfinite(wire) and spec.ptype == REAL32:
        return None
    if spec.ptype == INT32:
        if ptype == INT32:
            return float(px4_params.wire_to_int(wire))
        # A client that sends the int as a plain float value (ArduPilot style).
        if math.isfinite(wire) and wire == int(wire):
            return float(int(wire))
        return None
    return _f32(wire)


class ParamStore:
    """The parameter table of one vehicle."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._values: dict[str, float] = {s.name: float(s.default) for s in SPECS}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                spec = SPEC_BY_NAME.get(name)
                if spec is None:
                    raise ValueError(f"params: unknown parameter {name!r}")
                raise ValueError(
                    f"params.{name}: {value!r} must be a finite number in [{spec.lo}, {spec.hi}]"
                    + (" and an integer" if spec.ptype == INT32 else "")
                )

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(SPECS)

    def set(self, name: str, value: float) -> bool:
        """Set a value; False (and no change) when unknown, non-finite or out of bounds."""
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            return False
        try:
            v = float(value)
        except (TypeError, ValueError):
            return False
        if not math.isfinite(v) or v < spec.lo or v > spec.hi:
            return False
        if spec.ptype == INT32:
            if v != int(v):
                return False
            v = float(int(v))
        else:
            v = _f32(v)
        self._values[name] = v
        return True

    def index(self, name: str) -> int:
        return next(i for i, s in enumerate(SPECS) if s.name == name)

    def snapshot(self) -> dict[str, float]:
        return dict(self._values)
