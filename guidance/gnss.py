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


_Axis = tuple[float, float, float, float, float]  # p, v, P_pp, P_pv, P_vv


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
    _est_last: tuple[float, float, float, float] | None = None  # p_n, p_e, v_n, v_e
    # per axis (north, east): (p, v, P_pp, P_pv, P_vv); the axes never couple (F, Q, H
    # and R are block-diagonal by axis), so the 4-state filter is two 2-state ones
    _axes: tuple[_Axis, _Axis] | None = None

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
        est_pos: Sequence[float],
        est_vel: Sequence[float],
        fix_pos: Sequence[float],
        fix_vel: Sequence[float] | None,
    ) -> bool:
        """One fix at time t (s) with the estimate at that time; False if not used."""
        if self._t_last is not None and t <= self._t_last:
            return False  # the same fix again, or an older one
        est = (float(est_pos[0]), float(est_pos[1]), float(est_vel[0]), float(est_vel[1]))
        zn, ze = float(fix_pos[0]), float(fix_pos[1])
        if not all(math.isfinite(x) for x in (*est, zn, ze)):
            self.outliers += 1
            return False
        zv = None if fix_vel is None else (float(fix_vel[0]), float(fix_vel[1]))
        rp, rv = self.sigma_p**2, self.sigma_v**2
        if self._axes is None or self._est_last is None:
            v0 = est[2:] if zv is None else zv
            axes = ((zn, v0[0], rp, 0.0, rv), (ze, v0[1], rp, 0.0, rv))
        else:
            dt = min(t - self._t_last, 2.0)
            an, ae = self._axes
            if self.propagate == "estimate":  # by the estimate's own change
                d = [e - e0 for e, e0 in zip(est, self._est_last, strict=True)]
                qp, qv = self.q_p**2 * dt, self.q_v**2 * dt
                axes = (
                    (an[0] + d[0], an[1] + d[2], an[2] + qp, an[3], an[4] + qv),
                    (ae[0] + d[1], ae[1] + d[3], ae[2] + qp, ae[3], ae[4] + qv),
                )
            else:  # constant velocity, white acceleration of q_a
                q = self.q_a**2
                axes = (_predict_cv(an, dt, q), _predict_cv(ae, dt, q))
            if math.hypot(zn - axes[0][0], ze - axes[1][0]) > self.gate_m:
                self.outliers += 1
                self._t_last, self._est_last, self._axes = t, est, axes
                return False
            axes = (
                _correct(axes[0], zn, None if zv is None else zv[0], rp, rv),
                _correct(axes[1], ze, None if zv is None else zv[1], rp, rv),
            )
        self._t_last, self._est_last, self._axes = t, est, axes
        self.fixes += 1
        if self.fixes >= self.min_fixes:
            (pn, vn, *_), (pe, ve, *_) = axes
            self.offset = np.array([est[0] - pn, est[1] - pe])
            self.vel_offset = np.array([est[2] - vn, est[3] - ve])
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


def _predict_cv(ax: _Axis, dt: float, q: float) -> _Axis:
    """One axis carried dt at constant velocity: x = F x, P = F P F' + Q, with F = [[1, dt],
    [0, 1]] and Q of a white acceleration of variance q."""
    p, v, ppp, ppv, pvv = ax
    return (
        p + v * dt,
        v,
        ppp + 2.0 * dt * ppv + dt * dt * pvv + q * dt**4 / 4.0,
        ppv + dt * pvv + q * dt**3 / 2.0,
        pvv + q * dt * dt,
    )


def _correct(ax: _Axis, zp: float, zv: float | None, rp: float, rv: float) -> _Axis:
    """One axis corrected by a fix's position zp (variance rp) and, if known, its velocity
    zv (variance rv): the Kalman gain K = P H' (H P H' + R)^-1, x += K (z - H x),
    P = (I - K H) P, in closed form for the 2-state filter."""
    p, v, a, b, d = ax  # P = [[a, b], [b, d]]
    if zv is None:  # H = [1, 0]
        k0, k1 = a / (a + rp), b / (a + rp)
        y = zp - p
        return p + k0 * y, v + k1 * y, a - k0 * a, b - k0 * b, d - k1 * b
    det = (a + rp) * (d + rv) - b * b  # H = I: S = P + R
    k00, k01 = (a * (d + rv) - b * b) / det, b * rp / det
    k10, k11 = b * rv / det, (d * (a + rp) - b * b) / det
    yp, yv = zp - p, zv - v
    return (
        p + k00 * yp + k01 * yv,
        v + k10 * yp + k11 * yv,
        a - (k00 * a + k01 * b),
        b - (k00 * b + k01 * d),
        d - (k10 * b + k11 * d),
    )


def fix_velocity(ground_speed_cms: int, cog_cdeg: int) -> np.ndarray | None:
    """GPS_RAW_INT's ground speed (cm/s) and course over ground (cdeg) as (north, east)
    m/s; None when either is unknown (UINT16_MAX)."""
    if ground_speed_cms == 65535 or cog_cdeg == 65535:
        return None
    v, c = ground_speed_cms * 0.01, math.radians(cog_cdeg * 0.01)
    return np.array([v * math.cos(c), v * math.sin(c)])
