"""The safety triggers: each a pure check over measured values that names its reason.

Every check returns None when all is well, else the reason as it is logged, printed and
written to the summary; the service raises `SafetyStop(reason)` in that cycle, which sends
zero-velocity setpoints to both vehicles and then asks for the autopilots' Hold.
"""

from __future__ import annotations

import math

import numpy as np

G = 9.80665


class SafetyStop(Exception):  # noqa: N818 - a stop, not an error
    """A safety trigger; the message is the reason."""


class EndHold(SafetyStop):
    """Not a fault: the mission ends in Hold because the user asked."""


class GateHold(EndHold):
    """Not a fault: the terminal gate gave up (attempts or time budget spent); a commanded
    hold away from the deck, with the reason; not delivered."""


def stale_telemetry(name: str, age_s: float, timeout_s: float) -> str | None:
    """A vehicle's telemetry older than its timeout (a lost link)."""
    if age_s > timeout_s:
        return f"{name}: telemetry {age_s:.3f} s old (timeout {timeout_s} s)"
    return None


def non_finite_telemetry(name: str, pos: np.ndarray, vel: np.ndarray) -> str | None:
    if not all(map(math.isfinite, [*np.ravel(pos).tolist(), *np.ravel(vel).tolist()])):
        return f"{name}: non-finite telemetry"
    return None


def left_offboard(name: str, in_offboard: bool, mode: str) -> str | None:
    """A vehicle that left OFFBOARD while the mission commands it (pilot or failsafe)."""
    return None if in_offboard else f"{name}: left OFFBOARD (now {mode})"


def stretched_link(length_m: float, L: float, tolerance_m: float, what: str) -> str | None:
    """|A-B| further from the payload's L than the tolerance (`what`: how it is reported)."""
    if abs(length_m - L) > tolerance_m:
        return f"{what}: |A-B| = {length_m:.3f} m, L = {L} m (tolerance {tolerance_m} m)"
    return None


def geofence(name: str, p_ned: np.ndarray, radius_m: float, ceiling_m: float) -> str | None:
    """A vehicle beyond the horizontal radius about the common origin or above the ceiling."""
    p = p_ned
    if math.hypot(p[0], p[1]) > radius_m or -p[2] > ceiling_m:
        return (
            f"geofence: {name} at N {p[0]:.1f} E {p[1]:.1f} alt {-p[2]:.1f} m "
            f"(radius {radius_m} m, ceiling {ceiling_m} m)"
        )
    return None


def stale_platform(age_s: float, timeout_s: float) -> str | None:
    if age_s > timeout_s:
        return f"platform: state {age_s:.3f} s old (timeout {timeout_s} s)"
    return None


def timed_out(t_since_engage_s: float, t_max_s: float) -> str | None:
    if t_since_engage_s > t_max_s:
        return f"time-out: not delivered within {t_max_s:g} s"
    return None


def vehicle_limits(
    name: str, v_max: float, a_max: float, mpc_xy_vel_max: float, mpc_acc_hor_max: float,
    mpc_tiltmax_air_deg: float,
) -> str | None:  # fmt: skip
    """The mission's speed and acceleration limits above what the vehicle allows."""
    a_tilt = G * math.tan(math.radians(mpc_tiltmax_air_deg))
    if v_max > mpc_xy_vel_max + 1e-6:
        return (
            f"preflight: mission speed limit {v_max} m/s exceeds {name}'s "
            f"MPC_XY_VEL_MAX = {mpc_xy_vel_max:g} m/s"
        )
    if a_max > mpc_acc_hor_max + 1e-6:
        return (
            f"preflight: mission acceleration limit {a_max} m/s^2 exceeds "
            f"{name}'s MPC_ACC_HOR_MAX = {mpc_acc_hor_max:g} m/s^2"
        )
    if a_max > a_tilt + 1e-6:
        return (
            f"preflight: mission acceleration limit {a_max} m/s^2 exceeds what "
            f"{name}'s MPC_TILTMAX_AIR = {mpc_tiltmax_air_deg:g} deg allows ({a_tilt:.2f} m/s^2)"
        )
    return None
