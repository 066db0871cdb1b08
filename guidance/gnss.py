"""A vehicle's local estimate corrected by its raw GNSS fix (beyond the paper).

An autopilot's local position/velocity estimate (PX4 EKF2's LOCAL_POSITION_NED) can drift
from the truth slowly by decimetres, and its velocity estimate with it: measured on PX4
SIH, 0.3-0.6 m of position and up to ~0.7 m/s of velocity error with a period of ~10 s,
while the raw GNSS fix (GPS_RAW_INT) scattered white about the truth (0.2 m, no bias).
The vehicle flies its own estimate, so the formation then wanders by as much.

`GnssCorrection` estimates the estimate's slow offsets from the fix: at each new fix,
the innovation (estimate at the fix's time minus the fix) passes a first-order low-pass
(time constant tau_s for position, tau_v_s for velocity); innovations beyond a gate are
outliers, counted and not used. The corrected state is estimate - offset; a setpoint for
a true position p is p + offset in the vehicle's own estimate. `at_time` brings the
estimate to the fix's time (the two come at different rates and instants).
Horizontal 2-vectors in one frame, SI units; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def at_time(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray | None:
    """values (N, k) linearly interpolated at t; None outside [times[0], times[-1]]."""
    times = np.asarray(times, float)
    if times.size == 0 or not (times[0] <= t <= times[-1]):
        return None
    values = np.asarray(values, float)
    return np.array([np.interp(t, times, values[:, j]) for j in range(values.shape[1])])


@dataclass
class GnssCorrection:
    """Slow offsets of a local estimate from the GNSS fix (position and velocity)."""

    tau_s: float = 2.0  # s, position offset low-pass
    tau_v_s: float = 1.0  # s, velocity offset low-pass
    gate_m: float = 3.0  # |innovation| beyond this is an outlier
    gate_mps: float = 3.0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    vel_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    fixes: int = 0
    outliers: int = 0
    _t_last: float | None = None

    def __post_init__(self) -> None:
        for n in ("tau_s", "tau_v_s", "gate_m", "gate_mps"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{n}: must be finite and > 0 (got {v!r})")

    def update(
        self,
        t: float,
        est_pos: np.ndarray,
        est_vel: np.ndarray,
        fix_pos: np.ndarray,
        fix_vel: np.ndarray | None,
    ) -> bool:
        """One fix at time t (s) with the estimate at that time; False if not used."""
        if self._t_last is not None and t <= self._t_last:
            return False  # the same fix again, or an older one
        e_p = np.asarray(est_pos, float)[:2] - np.asarray(fix_pos, float)[:2]
        if not np.all(np.isfinite(e_p)) or float(np.hypot(*(e_p - self.offset))) > self.gate_m:
            self.outliers += 1
            return False
        dt = 0.1 if self._t_last is None else min(t - self._t_last, 1.0)
        self._t_last = t
        self.fixes += 1
        # the running mean of the first fixes, then the low-pass (no single noisy fix
        # sets the start)
        c = max(1.0 / self.fixes, 1.0 - math.exp(-dt / self.tau_s))
        self.offset = self.offset + c * (e_p - self.offset)
        if fix_vel is not None:
            e_v = np.asarray(est_vel, float)[:2] - np.asarray(fix_vel, float)[:2]
            if np.all(np.isfinite(e_v)) and float(np.hypot(*(e_v - self.vel_offset))) <= (
                self.gate_mps
            ):
                c = max(1.0 / self.fixes, 1.0 - math.exp(-dt / self.tau_v_s))
                self.vel_offset = self.vel_offset + c * (e_v - self.vel_offset)
        return True

    def position(self, est_pos: np.ndarray) -> np.ndarray:
        """The corrected horizontal position (est - offset); extra components kept."""
        p = np.array(est_pos, dtype=float)
        p[:2] -= self.offset
        return p

    def velocity(self, est_vel: np.ndarray) -> np.ndarray:
        v = np.array(est_vel, dtype=float)
        v[:2] -= self.vel_offset
        return v


def fix_velocity(ground_speed_cms: int, cog_cdeg: int) -> np.ndarray | None:
    """GPS_RAW_INT's ground speed (cm/s) and course over ground (cdeg) as (north, east)
    m/s; None when either is unknown (UINT16_MAX)."""
    if ground_speed_cms == 65535 or cog_cdeg == 65535:
        return None
    v, c = ground_speed_cms * 0.01, math.radians(cog_cdeg * 0.01)
    return np.array([v * math.cos(c), v * math.sin(c)])
