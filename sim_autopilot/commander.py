"""PX4 commander and navigator semantics for one vehicle: arming, modes, failsafes.

Pure logic on sim time (integer microseconds): commands return a MAV_RESULT, `update`
returns the `Targets` the flight controller should track this step, or None when the
motors are off or idling on the ground. Modes are PX4's (main, sub) pairs.

Without an RC, PX4 refuses the manual modes (MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED)
as user modes; they appear only as offboard-loss fallbacks (COM_OBL_RC_ACT 0-2), where
without stick input the vehicle brakes, holds its horizontal position and descends at
SIM_FS_DESC (PX4 v1.16 SITL: ~0.8 m/s) until it lands and disarms.
"""

from __future__ import annotations

import math

from sim_autopilot.params import ParamStore
from sim_autopilot.setpoint import Setpoint
from sim_autopilot.vehicle import Targets

# PX4 custom main modes and AUTO sub modes.
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STAB = range(1, 8)
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = range(1, 7)

Mode = tuple[int, int]
HOLD: Mode = (MAIN_AUTO, SUB_LOITER)
TAKEOFF: Mode = (MAIN_AUTO, SUB_TAKEOFF)
LAND: Mode = (MAIN_AUTO, SUB_LAND)
RTL: Mode = (MAIN_AUTO, SUB_RTL)
OFFBOARD: Mode = (MAIN_OFFBOARD, 0)
POSCTL: Mode = (MAIN_POSCTL, 0)
ALTCTL: Mode = (MAIN_ALTCTL, 0)
STABILIZED: Mode = (MAIN_STAB, 0)

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_LANDED_STATE
ON_GROUND, IN_AIR, LANDED_TAKEOFF, LANDING = 1, 2, 3, 4
# MAV_STATE
STATE_STANDBY, STATE_ACTIVE, STATE_CRITICAL, STATE_TERMINATION = 3, 4, 5, 8

FALLBACKS: dict[int, Mode | None] = {
    0: POSCTL,
    1: ALTCTL,
    2: STABILIZED,
    3: RTL,
    4: LAND,
    5: HOLD,
    6: None,  # terminate
    7: None,  # disarm
}

_MANUAL_MAINS = {MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_ACRO, MAIN_STAB}
_ARMABLE = {HOLD, TAKEOFF, LAND, OFFBOARD}
BRAKE_SPEED = 0.3  # m/s: below this, Hold latches its position


class Commander:
    """Arming state, mode and mode-specific targets of one vehicle."""

    def __init__(self, params: ParamStore, home_local: tuple[float, float, float]) -> None:
        self.params = params
        self.armed = False
        self.mode: Mode = HOLD
        self.failsafe = False
        self.terminated = False
        self.ready = True
        self.setpoint: Setpoint | None = None
        self.px4_land_detector = False  # fault: the land detector as PX4's (_detector_blind)
        self.setpoint_us: int | None = None
        self.home = list(home_local)
        self.on_ground = True
        self.has_flown = False
        self.landed_us = 0
        self.hold: list[float] | None = None
        self.braking = True
        self.takeoff_z: float | None = None
        self.anchor: list[float] | None = None  # horizontal hold point for land/descend/takeoff
        self.rtl_landing = False
        self.changed = False  # heartbeat-visible change since the endpoint last looked

    # -- queries ---------------------------------------------------------------------
    def offboard_available(self, t_us: int) -> bool:
        """PX4's OffboardChecks: a valid setpoint within COM_OF_LOSS_T."""
        if self.setpoint_us is None:
            return False
        return t_us - self.setpoint_us <= self.params["COM_OF_LOSS_T"] * 1e6

    def system_status(self) -> int:
        if self.terminated:
            return STATE_TERMINATION
        if self.failsafe and self.armed:
            return STATE_CRITICAL
        return STATE_ACTIVE if self.armed else STATE_STANDBY

    def landed_state(self) -> int:
        if self.on_ground and not self._detector_blind():
            return ON_GROUND
        if self.armed and self.mode == TAKEOFF:
            return LANDED_TAKEOFF
        if self.armed and (self.mode == LAND or (self.mode == RTL and self.rtl_landing)):
            return LANDING
        return IN_AIR

    # -- transitions -----------------------------------------------------------------
    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.mode = mode
            self.changed = True
        self.hold = None
        self.braking = True
        self.anchor = None
        self.rtl_landing = False
        if mode != TAKEOFF:
            self.takeoff_z = None

    def _disarm(self) -> None:
        if self.armed:
            self.armed = False
            self.changed = True
        self.failsafe = False
        self.landed_us = 0

    def arm(self, t_us: int, forced: bool) -> int:
        if self.armed:
            return ACCEPTED
        if not forced:
            if not self.ready:
                return TEMPORARILY_REJECTED
            if self.mode not in _ARMABLE:
                return TEMPORARILY_REJECTED
            if self.mode == OFFBOARD and not self.offboard_available(t_us):
                return TEMPORARILY_REJECTED
        self.armed = True
        self.terminated = False
        self.has_flown = not self.on_ground
        self.landed_us = 0
        self.changed = True
        return ACCEPTED

    def _detector_blind(self) -> bool:
        """Fault `px4_land_detector`: armed on the ground, PX4's land detector reports
        ground contact only while the setpoint asks a descent of at least 0.9
        MPC_LAND_SPEED (measured on PX4 SIH: pressed by a position alone it stays "in
        air" and refuses the disarm)."""
        if not (self.px4_land_detector and self.armed):
            return False
        vz = self.setpoint.vel[2] if self.setpoint is not None else None
        return vz is None or vz < 0.9 * self.params["MPC_LAND_SPEED"]

    def disarm(self, forced: bool) -> int:
        if not self.armed:
            return ACCEPTED
        if (not self.on_ground or self._detector_blind()) and not forced:
            return TEMPORARILY_REJECTED
        self._disarm()
        return ACCEPTED

    def set_mode(self, t_us: int, base_mode: int, main: int, sub: int) -> int:
        """DO_SET_MODE / SET_MODE with PX4's result codes."""
        if not base_mode & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED not set: base-mode flags
            if base_mode & (4 | 64 | 16 | 8):  # AUTO, MANUAL, STABILIZE, GUIDED: need a mission/RC
                return TEMPORARILY_REJECTED
            return ACCEPTED
        if main == MAIN_OFFBOARD:
            if not self.offboard_available(t_us):
                return TEMPORARILY_REJECTED
            target: Mode = OFFBOARD
        elif main == MAIN_AUTO:
            if sub == SUB_LOITER:
                target = HOLD
            elif sub == SUB_TAKEOFF:
                target = TAKEOFF
            elif sub == SUB_LAND:
                target = LAND
            elif sub == SUB_RTL:
                target = RTL
            elif sub in (0, SUB_MISSION):
                return TEMPORARILY_REJECTED  # no mission uploaded
            else:
                return DENIED  # "Unsupported auto mode"
        elif main in _MANUAL_MAINS:
            return TEMPORARILY_REJECTED  # no manual control input
        else:
            return DENIED
        if target != self.mode or self.failsafe:
            self.failsafe = False
            self._set_mode(target)
            self.changed = True
        return ACCEPTED

    def takeoff(self, alt_amsl: float | None, home_alt_amsl: float, origin_alt: float) -> int:
        """NAV_TAKEOFF: param7 AMSL altitude, NaN for MIS_TAKEOFF_ALT above home."""
        if alt_amsl is None:
            z = self.home[2] - self.params["MIS_TAKEOFF_ALT"]
        else:
            height = alt_amsl - home_alt_amsl
            if not (0.0 < height <= 1000.0):
                return DENIED
            z = -(alt_amsl - origin_alt)
        self.failsafe = False
        self._set_mode(TAKEOFF)
        self.takeoff_z = z
        self.changed = True
        return ACCEPTED

    def land(self) -> int:
        self.failsafe = False
        self._set_mode(LAND)
        return ACCEPTED

    def rtl(self) -> int:
        self.failsafe = False
        self._set_mode(RTL)
        return ACCEPTED

    def terminate(self) -> int:
        if not self.armed:
            return DENIED
        self._disarm()
        self.terminated = True
        self.changed = True
        return ACCEPTED

    def on_setpoint(self, sp: Setpoint, t_us: int) -> None:
        self.setpoint = sp
        self.setpoint_us = t_us

    # -- per step --------------------------------------------------------------------
    def update(
        self, t_us: int, dt: float, p: list[float], v: list[float], on_ground: bool
    ) -> Targets | None:
        """Advance timers and failsafes; the targets for this step or None (motors off)."""
        self.on_ground = on_ground
        if not on_ground:
            self.has_flown = True
        if self.mode == OFFBOARD and not self.offboard_available(t_us):
            self._offboard_lost()
        if self.armed and on_ground and not self._detector_blind():  # PX4: landed -> auto-disarm
            self.landed_us += round(dt * 1e6)
            limit = self.params["COM_DISARM_LAND" if self.has_flown else "COM_DISARM_PRFLT"]
            if limit > 0 and self.landed_us >= limit * 1e6:
                self._disarm()
        else:
            self.landed_us = 0
        if not self.armed:
            return None
        mode = self.mode
        if mode == OFFBOARD:
            sp = self.setpoint
            assert sp is not None
            return Targets(sp.pos, sp.vel, sp.acc, sp.yaw, sp.yaw_rate)
        if mode == TAKEOFF:
            return self._takeoff(p)
        if on_ground:
            return None  # idle on the ground until taken off
        if mode == HOLD:
            return self._hold(p, v)
        if mode == LAND:
            return self._descend(p, v, self.params["MPC_LAND_SPEED"])
        if mode == RTL:
            return self._return(p, v)
        # POSCTL / ALTCTL / STABILIZED without manual input: PX4's descend failsafe.
        return self._descend(p, v, self.params["SIM_FS_DESC"])

    def _offboard_lost(self) -> None:
        action = int(self.params["COM_OBL_RC_ACT"])
        fallback = FALLBACKS.get(action, POSCTL)
        if fallback is None:
            self._disarm()
            self.terminated = action == 6
            self._set_mode(HOLD if action == 7 else self.mode)
            self.changed = True
            return
        self._set_mode(fallback)
        self.failsafe = True
        self.changed = True

    def _hold(self, p: list[float], v: list[float]) -> Targets:
        if self.braking:
            if math.hypot(v[0], v[1], v[2]) < BRAKE_SPEED:
                self.braking = False
                self.hold = list(p)
            else:
                return Targets(vel=(0.0, 0.0, 0.0))
        assert self.hold is not None
        return Targets(pos=(self.hold[0], self.hold[1], self.hold[2]))

    def _takeoff(self, p: list[float]) -> Targets:
        if self.takeoff_z is None:
            self.takeoff_z = self.home[2] - self.params["MIS_TAKEOFF_ALT"]
        if self.anchor is None:
            self.anchor = list(p)
        if abs(p[2] - self.takeoff_z) < 0.1 and not self.on_ground:
            hold = [self.anchor[0], self.anchor[1], self.takeoff_z]
            self._set_mode(HOLD)  # PX4 switches to Hold when the takeoff is done
            self.braking = False
            self.hold = hold
            return Targets(pos=(hold[0], hold[1], hold[2]))
        return Targets(
            pos=(self.anchor[0], self.anchor[1], self.takeoff_z),
            climb_max=self.params["MPC_TKO_SPEED"],
        )

    def _descend(self, p: list[float], v: list[float], speed: float) -> Targets:
        if self.anchor is None:
            if math.hypot(v[0], v[1]) > BRAKE_SPEED:
                return Targets(vel=(0.0, 0.0, 0.0))
            self.anchor = list(p)
        return Targets(pos=(self.anchor[0], self.anchor[1], None), vel=(None, None, speed))

    def _return(self, p: list[float], v: list[float]) -> Targets:
        if not self.rtl_landing:
            dn, de = self.home[0] - p[0], self.home[1] - p[1]
            dist = math.hypot(dn, de)
            if dist < 0.5:
                self.rtl_landing = True
                self.anchor = [self.home[0], self.home[1], p[2]]
                self.changed = True
            else:
                speed = min(self.params["RTL_SPEED"], self.params["MPC_XY_P"] * dist)
                z = self.hold[2] if self.hold is not None else p[2]
                if self.hold is None:
                    self.hold = [p[0], p[1], p[2]]
                return Targets(
                    pos=(None, None, z), vel=(speed * dn / dist, speed * de / dist, None)
                )
        return self._descend(p, v, self.params["MPC_LAND_SPEED"])
