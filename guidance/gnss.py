"""A vehicle's local estimate corrected by its raw GNSS fix (beyond the paper).

An autopilot's local position/velocity estimate (PX4 EKF2's LOCAL_POSITION_NED) can drift
from the truth slowly by decimetres, and its velocity estimate with it: measured on PX4
SIH, 0.3-0.6 m of position and up to ~0.7 m/s of velocity error with a period of ~10 s,
while the raw GNSS fix (GPS_RAW_INT) scattered white about the truth (0.2 m, no bias).
The vehicle flies its own estimate, so the formation then wanders by as much.

`GnssCorrection` estimates the estimate's slow offsets from the fixes with a small Kalman
filter on (p, v) that uses the fixes alone (constant velocity between them): on PX4 SIH the
EKF's own short-term change was no better a guide than that. At each fix the offset is
the estimate at the fix's time minus the filtered state; between fixes the estimate's
change carries the corrected state on. Fixes beyond a gate are outliers, counted and not
used. The corrected state is estimate - offset; a setpoint for a true position p is
p + offset in the vehicle's own estimate. `at_time` (`at_time_recent` on the bridge's history)
brings the estimate to the fix's time.
Horizontal 2-vectors in one frame, SI units; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


def at_time(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray | None:
    """values (N, k) linearly interpolated at t; None outside [times[0], times[-1]]."""
    times = np.asarray(times, float)
    if times.size == 0 or not (times[0] <= t <= times[-1]):
        return None
    values = np.asarray(values, float)
    return np.array([np.interp(t, times, values[:, j]) for j in range(values.shape[1])])


def at_time_recent(history: Sequence[Sequence[float]], t: float) -> list[float] | None:
    """`at_time` on rows (time, values...), oldest first, searched from the newest end: a
    recent instant's values without converting the whole history (the bridge asks for
    one a fraction of a second back each cycle, of a 300-sample history). Interpolated
    as `np.interp` does; None outside the history."""
    n = len(history)
    if n == 0 or not (history[0][0] <= t <= history[-1][0]):
        return None
    i = n - 1
    while history[i][0] > t:  # stops: history[0][0] <= t
        i -= 1
    lo = history[i]
    if lo[0] == t or i == n - 1:
        return [float(x) for x in lo[1:]]
    hi = history[i + 1]
    dt = hi[0] - lo[0]
    return [(b - a) / dt * (t - lo[0]) + a for a, b in zip(lo[1:], hi[1:], strict=True)]


@dataclass
class GnssCorrection:
    """Slow offsets of a local estimate from the GNSS fixes (position and velocity).

    A Kalman filter per axis pair on (p, v): between fixes it is propagated by the
    estimate's own change (short-term good), at each fix it is corrected by the fix's
    position (sigma_p) and velocity (sigma_v); the estimate's drift between two fixes is
    the process noise (q_p, q_v per second). offset = estimate - filtered, at the fix."""

    sigma_p: float = 0.2  # m, fix position noise (PX4 SIH: 0.2 m)
    sigma_v: float = 0.1  # m/s, fix velocity noise (PX4 SIH: 0.06-0.08 m/s)
    q_p: float = 0.05  # m/sqrt(s), the estimate's position drift
    q_v: float = 0.3  # m/s/sqrt(s), its velocity drift
    gate_m: float = 3.0  # |innovation| beyond this is an outlier
    q_a: float = 2.0  # m/s^2, white acceleration (constant-velocity propagation)
    # fixes before the offsets are used (until then the estimate as it is): a few fixes
    # of 0.2 m scatter would move it by decimetres (a false link stretch at the preflight)
    min_fixes: int = 20
    propagate: str = "cv"  # "cv" (the fixes alone) or "estimate" (the estimate's change)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    vel_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    fixes: int = 0
    outliers: int = 0
    _t_last: float | None = None
    _est_last: np.ndarray | None = None
    _x: np.ndarray | None = None  # (4,) p_n, p_e, v_n, v_e
    _P: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.propagate not in ("cv", "estimate"):
            raise ValueError(f"propagate: must be 'cv' or 'estimate' (got {self.propagate!r})")
        for n in ("sigma_p", "sigma_v", "q_p", "q_v", "gate_m", "q_a"):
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
        est = np.concatenate([np.asarray(est_pos, float)[:2], np.asarray(est_vel, float)[:2]])
        zp = np.asarray(fix_pos, float)[:2]
        if not (np.all(np.isfinite(est)) and np.all(np.isfinite(zp))):
            self.outliers += 1
            return False
        if self._x is None or self._P is None or self._est_last is None:
            x = np.concatenate([zp, est[2:] if fix_vel is None else np.asarray(fix_vel, float)])
            P = np.diag([self.sigma_p**2] * 2 + [self.sigma_v**2] * 2)
        else:
            dt = min(t - self._t_last, 2.0)
            F = np.eye(4)
            F[0, 2] = F[1, 3] = dt
            if self.propagate == "estimate":  # by the estimate's own change
                x = self._x + (est - self._est_last)
                Q = np.diag([self.q_p**2 * dt] * 2 + [self.q_v**2 * dt] * 2)
            else:  # constant velocity, white acceleration of q_a
                x = F @ self._x
                q = self.q_a**2
                Q = q * np.array(
                    [
                        [dt**4 / 4, 0, dt**3 / 2, 0],
                        [0, dt**4 / 4, 0, dt**3 / 2],
                        [dt**3 / 2, 0, dt**2, 0],
                        [0, dt**3 / 2, 0, dt**2],
                    ]
                )
            P = F @ self._P @ F.T + Q if self.propagate != "estimate" else self._P + Q
            if float(np.hypot(*(zp - x[:2]))) > self.gate_m:
                self.outliers += 1
                self._t_last, self._est_last, self._x, self._P = t, est, x, P
                return False
            if fix_vel is None:
                H = np.eye(4)[:2]
                z, R = zp, np.diag([self.sigma_p**2] * 2)
            else:
                H = np.eye(4)
                z = np.concatenate([zp, np.asarray(fix_vel, float)[:2]])
                R = np.diag([self.sigma_p**2] * 2 + [self.sigma_v**2] * 2)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (z - H @ x)
            P = (np.eye(4) - K @ H) @ P
        self._t_last, self._est_last, self._x, self._P = t, est, x, P
        self.fixes += 1
        if self.fixes >= self.min_fixes:
            self.offset = est[:2] - x[:2]
            self.vel_offset = est[2:] - x[2:]
        return True

    @property
    def t_last(self) -> float | None:
        """Time of the last fix taken (or judged an outlier)."""
        return self._t_last

    def position(self, est_pos: np.ndarray) -> np.ndarray:
        """The corrected horizontal position (est - offset); extra components kept."""
        p = np.array(est_pos, dtype=float)
        p[:2] -= self.offset
        return p

    def velocity(self, est_vel: np.ndarray) -> np.ndarray:
        v = np.array(est_vel, dtype=float)
        v[:2] -= self.vel_offset
        return v

    def corrected(
        self, north: float, east: float, v_north: float, v_east: float
    ) -> tuple[float, float, float, float]:
        """`position` and `velocity` of one estimate on plain floats (the bridge, every
        cycle): its horizontal position and velocity less the offsets."""
        (on, oe), (von, voe) = self.offset.tolist(), self.vel_offset.tolist()
        return north - on, east - oe, v_north - von, v_east - voe


def fix_velocity(ground_speed_cms: int, cog_cdeg: int) -> np.ndarray | None:
    """GPS_RAW_INT's ground speed (cm/s) and course over ground (cdeg) as (north, east)
    m/s; None when either is unknown (UINT16_MAX)."""
    if ground_speed_cms == 65535 or cog_cdeg == 65535:
        return None
    v, c = ground_speed_cms * 0.01, math.radians(cog_cdeg * 0.01)
    return np.array([v * math.cos(c), v * math.sin(c)])
