"""A vehicle's vertical estimate corrected by its barometer (beyond the paper).

PX4 EKF2 (v1.16, stock: GNSS is the height reference) lets its altitude estimate wander
with the GNSS altitude's noise: measured on PX4 SIH, +-0.9 m of height and up to 0.35 m/s
of vertical velocity error over tens of seconds, while the barometer's altitude change
since the vehicle stood on the ground followed the true height within 0.08 m (1 sigma, no
drift over a two-minute flight). A flare judged on the estimate met the ground at the
descent speed (1.02 m/s true, a CI flight) or at twice the landing speed.

`BaroCorrection` holds the estimate's vertical offsets from the barometer: calibrated at
rest (`rest`: the barometer's reading and the estimate's down while the vehicle stands
on the ground, averaged), then at each barometer sample (`update`) the true down is the
ground's down minus the barometer's climb since then; the offset is the estimate's down
minus that, low-passed (`tau_s`). The vertical velocity offset compares the estimate's
down rate with the barometer's over a window (a least-squares slope, centred, from
running sums: `SlidingSlope`), low-passed (`tau_v_s`). Each GNSS fix's altitude (`fix`)
less the barometer's climb at its time is one more measurement of the ground, weighted
against the estimate at rest (the estimate standing on the ground was 0.1-0.2 m off; 100
fixes of 0.5 m make 0.05 m). The corrected down is est - offset; a setpoint for a true
down d is d + offset in the vehicle's own estimate (and a rate likewise). NED down, SI
units; no I/O. Over a flight of minutes a barometer's weather drift (~0.1 m per minute
at worst) is below its noise; over a long hover it would bias the ground's average,
which nothing here detects.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from guidance.gnss import at_time_recent


@dataclass
class SlidingSlope:
    """The rows (t, y, ...) of the last `span_s`, oldest first, and the least-squares slope
    of y against t over them, per row in O(1): running sums of t, y, t^2 and t*y about a
    reference row, rebuilt from the rows once a window's worth has passed, so that their
    rounding cannot grow over a long flight. Equal to `slope_of` on the rows (tested)."""

    span_s: float  # s
    rows: deque[tuple[float, ...]] = field(default_factory=deque)
    _ref_t: float = 0.0  # s, the sums' reference instant and value (cancellation)
    _ref_y: float = 0.0
    _st: float = 0.0  # sums of (t - ref_t), (y - ref_y), their squares and product
    _sy: float = 0.0
    _stt: float = 0.0
    _sty: float = 0.0
    _changes: int = 0  # rows added and removed since the sums were built

    def push(self, row: tuple[float, ...]) -> None:
        """A row newer than the last; the rows older than `span_s` before it leave."""
        if not self.rows:
            self._rebuild(row)
        self._add(row, 1.0)
        self.rows.append(row)
        t_min = row[0] - self.span_s
        while self.rows[0][0] < t_min:  # stops: the newest row is inside
            self._add(self.rows.popleft(), -1.0)

    def slope(self) -> float | None:
        """dy/dt over the rows; None as `slope_of` (fewer than 5 rows, no time span)."""
        n = len(self.rows)
        if n < 5 or self.rows[-1][0] - self.rows[0][0] <= 0.0:
            return None
        if self._changes > 2 * n:
            self._rebuild(self.rows[0])
            for row in self.rows:
                self._add(row, 1.0)
        den = self._stt - self._st * self._st / n  # sum (t - mean t)^2
        if den <= 0.0:
            return None
        return (self._sty - self._st * self._sy / n) / den

    def _add(self, row: tuple[float, ...], sign: float) -> None:
        dt, dy = row[0] - self._ref_t, row[1] - self._ref_y
        self._st += sign * dt
        self._sy += sign * dy
        self._stt += sign * dt * dt
        self._sty += sign * dt * dy
        self._changes += 1

    def _rebuild(self, ref: tuple[float, ...]) -> None:
        self._ref_t, self._ref_y = ref[0], ref[1]
        self._st = self._sy = self._stt = self._sty = 0.0
        self._changes = 0


@dataclass
class BaroCorrection:
    """The slow vertical offsets of a local estimate from the barometer (down, down rate)."""

    tau_s: float = 0.5  # s, low-pass of the height offset (baro noise 0.08 m at 50 Hz)
    tau_v_s: float = 1.0  # s, low-pass of the vertical velocity offset
    window_s: float = 1.0  # s, the barometer's slope is fitted over this
    min_rest: int = 10  # barometer samples at rest before the correction is used
    gate_m: float = 5.0  # |offset innovation| beyond this is an outlier (a baro fault)
    sigma_rest_m: float = 0.2  # the estimate's down at rest against the truth (PX4 SIH)
    sigma_fix_m: float = 0.5  # a GNSS fix's altitude (PX4 SIH: 0.5 m, white)
    offset: float = 0.0  # m, estimate's down - true down
    vel_offset: float = 0.0  # m/s, estimate's down rate - true down rate
    outliers: int = 0
    samples: int = 0
    _rest_baro: list[float] = field(default_factory=list)
    _rest_down: list[float] = field(default_factory=list)
    _baro0: float | None = None  # m, the barometer at rest
    _ground: float | None = None  # m, the ground's down in the common frame
    _t_last: float | None = None
    _off_init: bool = False
    _vel_init: bool = False
    _win: SlidingSlope = field(init=False)  # (t, true down, est down rate) of window_s
    _hist: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=400))
    _fix_sum: float = 0.0
    _fix_n: int = 0

    def __post_init__(self) -> None:
        for n in ("tau_s", "tau_v_s", "window_s", "gate_m", "sigma_rest_m", "sigma_fix_m"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{n}: must be finite and > 0 (got {v!r})")
        if self.min_rest < 1:
            raise ValueError(f"min_rest: must be >= 1 (got {self.min_rest!r})")
        self._win = SlidingSlope(self.window_s)

    @property
    def calibrated(self) -> bool:
        """At rest long enough: the ground's down and the barometer's reading there known."""
        return self._baro0 is not None

    @property
    def t_last(self) -> float | None:
        """Time of the last barometer sample taken."""
        return self._t_last

    @property
    def ground_down(self) -> float | None:
        """The ground's down (common frame) under the vehicle's take-off: the estimate's at
        rest and every GNSS fix's altitude less the barometer's climb, inverse-variance
        weighted (0.5 m per fix: 100 fixes make it 0.05 m)."""
        if self._ground is None:
            return None
        if self._fix_n == 0:
            return self._ground
        w_rest, w_fix = self.sigma_rest_m**-2, self._fix_n * self.sigma_fix_m**-2
        mean_fix = self._fix_sum / self._fix_n
        return (w_rest * self._ground + w_fix * mean_fix) / (w_rest + w_fix)

    def fix(self, t: float, fix_down: float) -> bool:
        """One GNSS fix's altitude as a down (common frame) at time t (s): the ground it
        says, through the barometer's climb then; False if not used (before the
        calibration, outside the barometer's recent samples, non-finite, an outlier)."""
        if self._baro0 is None or not self._hist or not math.isfinite(fix_down):
            return False
        at = at_time_recent(self._hist, t)  # a fix is recent: searched from the newest end
        if at is None:
            return False
        g = fix_down + (at[0] - self._baro0)
        ground = self.ground_down
        if ground is not None and abs(g - ground) > self.gate_m:
            self.outliers += 1
            return False
        self._fix_sum += g
        self._fix_n += 1
        return True

    def rest(self, baro_alt: float, est_down: float) -> None:
        """One sample while the vehicle stands on the ground (disarmed): the barometer's
        altitude (m, up) and the estimate's down in the common frame (m)."""
        if not (math.isfinite(baro_alt) and math.isfinite(est_down)):
            self.outliers += 1
            return
        self._rest_baro.append(float(baro_alt))
        self._rest_down.append(float(est_down))
        if len(self._rest_baro) >= self.min_rest:
            self._baro0 = float(np.mean(self._rest_baro))
            self._ground = float(np.mean(self._rest_down))

    def true_down(self, baro_alt: float) -> float | None:
        """The down the barometer says (common frame), or None before the calibration."""
        ground = self.ground_down
        if self._baro0 is None or ground is None:
            return None
        return ground - (baro_alt - self._baro0)

    def update(self, t: float, baro_alt: float, est_down: float, est_vz: float) -> bool:
        """One barometer sample at time t (s) with the estimate's down and down rate at that
        time; False if not used (before the calibration, repeated, non-finite, outlier)."""
        true = self.true_down(baro_alt)
        if true is None or (self._t_last is not None and t <= self._t_last):
            return False
        if not all(math.isfinite(x) for x in (t, true, est_down, est_vz)):
            self.outliers += 1
            return False
        dt = 0.0 if self._t_last is None else min(t - self._t_last, 1.0)
        raw = est_down - true
        if self._off_init and abs(raw - self.offset) > self.gate_m:
            self.outliers += 1
            return False
        self._t_last = t
        self.samples += 1
        self._hist.append((t, float(baro_alt)))
        if not self._off_init:
            self.offset, self._off_init = raw, True
        else:
            self.offset += (raw - self.offset) * min(1.0, dt / self.tau_s)
        self._win.push((t, true, est_vz))
        slope = self._win.slope()
        if slope is not None:
            rows = self._win.rows
            mid = 0.5 * (rows[0][0] + t)  # the slope's instant: the window's centre
            at = at_time_recent(rows, mid)
            assert at is not None  # mid is inside the window
            raw_v = at[1] - slope
            if not self._vel_init:
                self.vel_offset, self._vel_init = raw_v, True
            else:
                self.vel_offset += (raw_v - self.vel_offset) * min(1.0, dt / self.tau_v_s)
        return True

    def down(self, est_down: float) -> float:
        """The corrected down (est - offset)."""
        return est_down - self.offset

    def down_rate(self, est_vz: float) -> float:
        return est_vz - self.vel_offset

    def report(self) -> dict[str, float | int | bool | None]:
        return {
            "calibrated": self.calibrated,
            "ground_down_m": self.ground_down,
            "ground_at_rest_m": self._ground,
            "gnss_fixes": self._fix_n,
            "offset_m": self.offset,
            "vel_offset_mps": self.vel_offset,
            "samples": self.samples,
            "outliers": self.outliers,
        }


def slope_of(win: Sequence[Sequence[float]]) -> float | None:
    """The least-squares slope of the rows' y (second column) against t (first), m/s for
    the barometer's downs; None with fewer than 5 samples or no time span."""
    if len(win) < 5:
        return None
    t = np.array([w[0] for w in win])
    span = t[-1] - t[0]
    if span <= 0.0:
        return None
    y = np.array([w[1] for w in win])
    tc = t - t.mean()
    den = float(tc @ tc)
    return float(tc @ (y - y.mean()) / den) if den > 0.0 else None
