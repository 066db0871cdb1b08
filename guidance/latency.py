"""Latency compensation: how old a state is, and where it will be when a setpoint acts.

A state sampled at time t_s reaches the guidance `age` later, and the setpoint computed
from it acts one uplink latency after that. Over a radio link with 100 ms of jitter each
way that is 0.1-0.2 s, 2-4 m of a platform at 20 m/s. This module estimates the ages
(`ClockSync`, the MAVLink TIMESYNC exchange) and predicts each state forward by its
horizon h = age + uplink (`predict`, constant acceleration; `predict_platform`, the
platform's own maneuver model, guidance/platform.py). Beyond `max_horizon_s` nothing is
extrapolated: the state is stale (`horizon_problem`) and the caller holds.

TIMESYNC (MAVLink common): we send (tc1 = 0, ts1 = t1, our clock); the vehicle answers
(tc1 = t2 on its clock, ts1 = t1); it reaches us at t3. Then, assuming a symmetric
link, rtt = t3 - t1, the vehicle clock minus ours is offset = t2 - (t1 + t3) / 2 and
the one-way latency is rtt / 2. The window's median round trip is used (robust to a few
slow exchanges). The two clocks need not run at the same rate: PX4 SITL with SIH steps its
simulated clock against the host's and, measured on a quiet 2-core host, ran 0.976 s of
vehicle time per host second (the offset drifts 24 ms every second; a loaded host slows it
more). The offset is therefore a straight line through the window's least-delayed
exchanges (`estimate(t)` at the asked time, its slope `skew`); a plain median over 32 s
of such a drift was 0.38 s off, which read as a stale state and a hold. Pure: every time
is an argument (ns), no clocks are read here.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from guidance.platform import Maneuver, rk4_step_one

PLATFORM_STEP_S = 0.01  # the publisher's own RK4 step


@dataclass(frozen=True)
class SyncEstimate:
    """The clock relation to one vehicle from its TIMESYNC answers."""

    offset_s: float  # vehicle clock minus ours, at the time the estimate was asked for
    rtt_s: float  # round trip
    n: int  # exchanges in the window
    skew: float = 0.0  # d offset / dt: vehicle seconds per our second, minus 1

    @property
    def one_way_s(self) -> float:
        """The one-way latency, rtt / 2 (a symmetric link assumed)."""
        return 0.5 * self.rtt_s


MIN_FIT_SPAN_S = 2.0  # a slope needs exchanges at least this far apart
MAX_SKEW = 0.5  # |skew| beyond this is not a clock, it is a fault: clamped


class ClockSync:
    """TIMESYNC answers of one vehicle -> its clock offset (with drift) and latency."""

    def __init__(self, window: int = 16, max_rtt_s: float = 2.0) -> None:
        if window < 1:
            raise ValueError(f"window: must be >= 1 (got {window})")
        if not (math.isfinite(max_rtt_s) and max_rtt_s > 0.0):
            raise ValueError(f"max_rtt_s: must be finite and > 0 (got {max_rtt_s!r})")
        self.max_rtt_s = max_rtt_s
        self._t_mid: deque[float] = deque(maxlen=window)  # our clock, mid-exchange (s)
        self._offsets: deque[float] = deque(maxlen=window)
        self._rtts: deque[float] = deque(maxlen=window)
        self.rejected = 0
        self._fit: _Fit | None = None  # the window's fit, until the next answer

    def add(self, t1_ns: int, t2_ns: int, t3_ns: int) -> bool:
        """One answer (our send time, the vehicle's time, our receive time; ns). An
        answer with a negative or absurd round trip (an echo of a request we did not
        send, a restarted clock) is rejected and counted; True when it was used."""
        rtt = (t3_ns - t1_ns) * 1e-9
        if not (t1_ns > 0 and t2_ns > 0 and 0.0 <= rtt <= self.max_rtt_s):
            self.rejected += 1
            return False
        t_mid = 0.5 * (t1_ns + t3_ns) * 1e-9
        if self._t_mid and t_mid < self._t_mid[-1]:  # our clock went back: start over
            for q in (self._t_mid, self._offsets, self._rtts):
                q.clear()
        self._t_mid.append(t_mid)
        self._offsets.append((t2_ns - 0.5 * (t1_ns + t3_ns)) * 1e-9)
        self._rtts.append(rtt)
        self._fit = None
        return True

    def estimate(self, t_ns: int | None = None) -> SyncEstimate | None:
        """The offset at our time `t_ns` (default: the newest exchange's), from a line
        through the exchanges whose round trip is at most 1.5 x the median + 1 ms (a
        delayed answer's offset is off by half its extra delay); the median round trip.
        Fewer than three such exchanges, or spanning under `MIN_FIT_SPAN_S`: the median
        offset, no drift. None before the first answer."""
        if not self._rtts:
            return None
        if self._fit is None:  # the window changes once per answer, the estimate per cycle
            self._fit = self._fit_window()
        f = self._fit
        if f.skew is None:
            return SyncEstimate(f.offset_s, f.rtt_s, f.n)
        at = f.t_last if t_ns is None else t_ns * 1e-9
        return SyncEstimate(f.offset_s + f.skew * (at - f.t_mean), f.rtt_s, f.n, f.skew)

    def _fit_window(self) -> _Fit:
        """The fit `estimate` evaluates: the kept exchanges' mean offset at their mean
        time and the slope (None: too few or too close together for one)."""
        rtt = np.asarray(self._rtts)
        med = float(np.median(rtt))
        t = np.asarray(self._t_mid)
        off = np.asarray(self._offsets)
        keep = rtt <= 1.5 * med + 1e-3
        t, off = t[keep], off[keep]
        if len(t) < 3 or t[-1] - t[0] < MIN_FIT_SPAN_S:
            return _Fit(float(np.median(off)), med, len(rtt), None, float(t[-1]), 0.0)
        t_mean = float(t.mean())
        tc = t - t_mean
        skew = float(np.dot(tc, off - off.mean()) / np.dot(tc, tc))
        skew = min(MAX_SKEW, max(-MAX_SKEW, skew))
        return _Fit(float(off.mean()), med, len(rtt), skew, float(t[-1]), t_mean)


@dataclass(frozen=True)
class _Fit:
    offset_s: float  # at t_mean (no skew: the median offset)
    rtt_s: float
    n: int
    skew: float | None
    t_last: float  # the newest kept exchange (s, our clock)
    t_mean: float


def predict(
    p: np.ndarray, v: np.ndarray, a: np.ndarray | None, tau: float
) -> tuple[np.ndarray, np.ndarray]:
    """(p, v) after tau s at constant acceleration: p + v tau + a tau^2 / 2, v + a tau;
    `a` None: at constant velocity (p + v tau, v)."""
    p, v = np.asarray(p, dtype=float), np.asarray(v, dtype=float)
    if a is None:
        return p + v * tau, v.copy()
    a = np.asarray(a, dtype=float)
    return p + v * tau + 0.5 * a * tau * tau, v + a * tau


def maneuver_of(v: np.ndarray, a: np.ndarray, speed_cap: float = math.inf) -> Maneuver:
    """The (lateral, longitudinal) maneuver that gives acceleration `a` at velocity `v`
    (guidance/platform.py: longitudinal along v, lateral to its left); at rest: none."""
    vx, vy = float(v[0]), float(v[1])
    speed = math.hypot(vx, vy)
    if speed < 1e-6:
        return Maneuver(0.0, 0.0, speed_cap)
    tx, ty = vx / speed, vy / speed
    ax, ay = float(a[0]), float(a[1])
    return Maneuver(lateral=-ty * ax + tx * ay, longitudinal=tx * ax + ty * ay, speed_cap=speed_cap)


def predict_platform(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    tau: float,
    speed_cap: float = math.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The platform's (p, v, a) after tau s under its own motion model: the maneuver its
    message shows (acceleration fixed in the platform's frame, so a turn keeps turning)
    integrated by RK4 in steps of at most 10 ms. Horizontal (first two) components are
    propagated; any further component (the deck height) is kept. Negative tau: none."""
    p, v, a = (np.array(x, dtype=float) for x in (p, v, a))
    if not tau > 0.0:
        return p, v, a
    m = maneuver_of(v[:2], a[:2], speed_cap)
    n = max(1, math.ceil(tau / PLATFORM_STEP_S - 1e-9))
    dt = tau / n
    px, py, vx, vy = float(p[0]), float(p[1]), float(v[0]), float(v[1])
    for _ in range(n):  # plain floats: one deck, every cycle (guidance.platform)
        px, py, vx, vy = rk4_step_one(px, py, vx, vy, m, dt)
    speed = math.hypot(vx, vy)
    p[0], p[1], v[0], v[1] = px, py, vx, vy
    if speed > 1e-6:  # the same maneuver, in the turned frame
        tx, ty = vx / speed, vy / speed
        a[0] = m.longitudinal * tx - m.lateral * ty
        a[1] = m.longitudinal * ty + m.lateral * tx
    return p, v, a


def platform_at_sample(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    h_platform: float,
    h_sample: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The platform at the instant of one vehicle's sample: its message (whose state the
    cycle predicts h_platform s ahead) moved by h_platform - h_sample, the sample's own
    horizon taken off. Forward under the platform's motion model (`predict_platform`),
    back at constant acceleration. Each vehicle's own: over a jittery link A's and B's
    samples differ in age by up to the jitter, and at 20 m/s 50 ms is a metre of deck."""
    tau = h_platform - h_sample
    if tau >= 0.0:
        return predict_platform(p, v, a, tau)
    pp, pv = predict(p, v, a, tau)
    return pp, pv, np.array(a, dtype=float)


class AccelEstimator:
    """A vehicle's acceleration from its velocity samples (LOCAL_POSITION_NED has none):
    the difference quotient of successive samples, low-passed with time constant `tc_s`;
    a gap longer than `max_gap_s` (or time going back) starts over at zero."""

    def __init__(self, tc_s: float = 0.05, max_gap_s: float = 0.3) -> None:
        if not (tc_s > 0.0 and max_gap_s > 0.0):
            raise ValueError(f"tc_s, max_gap_s: must be > 0 (got {tc_s}, {max_gap_s})")
        self.tc_s, self.max_gap_s = tc_s, max_gap_s
        self._t: float | None = None
        self._v: np.ndarray | None = None
        self.a: np.ndarray | None = None

    def update(self, t_s: float, v: np.ndarray) -> np.ndarray:
        """One sample (time s, velocity); returns the filtered acceleration."""
        v = np.asarray(v, dtype=float)
        if self._t is None or self._v is None or self.a is None:
            self._t, self._v, self.a = t_s, v.copy(), np.zeros_like(v)
            return self.a
        dt = t_s - self._t
        if dt <= 0.0:
            if dt < 0.0 or not np.array_equal(v, self._v):
                # a sample of the same instant with another value, or time went back
                self._t, self._v, self.a = t_s, v.copy(), np.zeros_like(v)
            return self.a
        if dt > self.max_gap_s:
            self._t, self._v, self.a = t_s, v.copy(), np.zeros_like(v)
            return self.a
        raw = (v - self._v) / dt
        k = 1.0 - math.exp(-dt / self.tc_s)
        self.a = self.a + k * (raw - self.a)
        self._t, self._v = t_s, v.copy()
        return self.a


def horizon_problem(name: str, horizon_s: float, max_horizon_s: float) -> str | None:
    """Why a state must not be predicted `horizon_s` ahead (None: it may be)."""
    if not math.isfinite(horizon_s):
        return f"{name}: prediction horizon not finite (no state?)"
    if horizon_s > max_horizon_s:
        return (
            f"{name}: state would be predicted {horizon_s:.3f} s ahead "
            f"(bound {max_horizon_s:g} s): stale"
        )
    return None
