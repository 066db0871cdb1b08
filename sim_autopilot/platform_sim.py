"""The simulated landing platform: `tandem platform` and the template for a real one.

A profile is the platform's initial state (paper frame, X = North, Y = East, about the
publisher's stated origin) and a list of maneuver segments (duration, lateral and
longitudinal acceleration as in docs/parameters.md); the last segment lasts forever. The
motion uses the reference simulator's model in 10 ms steps (`guidance.platform`: its
one-platform path `rk4_step_one`, equal to the batched `rk4_step`).

Clocks: in real time the publisher stamps UNIX time and publishes at `rate_hz`, moving
from its own start, or (`engage_key`, `tandem platform --start-on-engage`) standing at
its start until the bridge announces the engagement on the clock key, then moving from
its start state, so a real-time flight (PX4 SITL) meets the platform where the scenario
puts it at engagement, as a lockstep flight does. In lockstep (`clock_key` given) it
follows the mission clock the bridge publishes: it sits at its initial position (zero
velocity) until the engagement starts, then moves from its initial state; it publishes at
`rate_hz` of mission time on boundaries counted from the engagement (so which sample a
cycle sees is deterministic).

A TOML profile:

    [platform]
    position_m = [-30.0, 100.0]   # paper frame about the origin
    speed_mps = 2.0
    heading_deg = 235.0
    down_m = 0.0                  # deck height: NED down about the origin
    origin = [47.397742, 8.545594, 488.0]
    [[segments]]
    duration_s = 10.0
    lateral_mps2 = 0.5
    longitudinal_mps2 = 0.5
"""

from __future__ import annotations

import math
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from guidance.platform import Maneuver, acceleration_one, rk4_step_one
from guidance.scenarios import Case
from mavwire.geodetic import Geodetic
from mavwire.platform_record import (
    CLOCK_SIM,
    CLOCK_UNIX,
    PlatformMessageError,
    PlatformState,
    decode_clock,
)

DEFAULT_ORIGIN = Geodetic(47.397742, 8.545594, 488.0)  # PX4 SITL's default home
STEP_S = 0.01


@dataclass(frozen=True)
class Segment:
    duration_s: float  # inf for the last
    maneuver: Maneuver


@dataclass(frozen=True)
class Profile:
    """Where the platform starts and how it moves."""

    p0: np.ndarray
    v0: np.ndarray
    segments: tuple[Segment, ...] = field(default_factory=lambda: (Segment(math.inf, Maneuver()),))
    down_m: float = 0.0
    origin: Geodetic = DEFAULT_ORIGIN

    @property
    def stationary(self) -> bool:
        moving = any(s.maneuver.magnitude > 0.0 for s in self.segments)
        return not moving and float(np.hypot(*self.v0)) == 0.0

    @property
    def a_max(self) -> float:
        return max(s.maneuver.magnitude for s in self.segments)

    @classmethod
    def from_case(
        cls, case: Case, origin: Geodetic = DEFAULT_ORIGIN, down_m: float = 0.0
    ) -> Profile:
        ini = case.initial
        return cls(
            p0=np.array(ini.p_p, float),
            v0=np.array(ini.v_p, float),
            segments=(Segment(math.inf, case.maneuver),),
            down_m=down_m,
            origin=origin,
        )


def load_profile(path: str | Path) -> Profile:
    """A TOML profile (see the module docstring); errors name the field and rule."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{p}: cannot read profile: {exc}") from None
    plat = data.get("platform", {})

    def num(table: dict, key: str, default: float | None, where: str) -> float:
        v = table.get(key, default)
        if v is None:
            raise ValueError(f"{p}: {where}.{key}: is required")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{p}: {where}.{key}: must be a finite number (got {v!r})")
        return float(v)

    pos = plat.get("position_m", [0.0, 0.0])
    if not (isinstance(pos, list) and len(pos) == 2):
        raise ValueError(f"{p}: platform.position_m: must be a list of two numbers")
    speed = num(plat, "speed_mps", 0.0, "platform")
    if speed < 0.0:
        raise ValueError(f"{p}: platform.speed_mps: must be >= 0 (got {speed})")
    hdg = math.radians(num(plat, "heading_deg", 0.0, "platform"))
    origin = DEFAULT_ORIGIN
    if "origin" in plat:
        o = plat["origin"]
        if not (isinstance(o, list) and len(o) == 3):
            raise ValueError(f"{p}: platform.origin: must be [lat_deg, lon_deg, alt_m]")
        origin = Geodetic(float(o[0]), float(o[1]), float(o[2]))
    segs = []
    raw = data.get("segments", [])
    if not isinstance(raw, list):
        raise ValueError(f"{p}: segments: must be an array of tables")
    cap = num(plat, "speed_cap_mps", 20.0, "platform")
    for i, s in enumerate(raw):
        dur = num(s, "duration_s", math.inf if i == len(raw) - 1 else None, f"segments[{i}]")
        if not dur > 0.0:
            raise ValueError(f"{p}: segments[{i}].duration_s: must be > 0 (got {dur})")
        segs.append(
            Segment(
                dur,
                Maneuver(
                    num(s, "lateral_mps2", 0.0, f"segments[{i}]"),
                    num(s, "longitudinal_mps2", 0.0, f"segments[{i}]"),
                    cap,
                ),
            )
        )
    if not segs:
        segs = [Segment(math.inf, Maneuver(0.0, 0.0, cap))]
    return Profile(
        p0=np.array([float(pos[0]), float(pos[1])]),
        v0=np.array([speed * math.cos(hdg), speed * math.sin(hdg)]),
        segments=tuple(segs),
        down_m=num(plat, "down_m", 0.0, "platform"),
        origin=origin,
    )


# motion faults: the platform itself does something its profile did not say (a truck
# braking hard, swerving to dodge): the messages stay well-formed and true
MOTION_FAULTS = ("brake", "swerve")
BRAKE_MPS2 = 6.0  # to a standstill
SWERVE_MPS2 = 5.0  # lateral, to the left ...
SWERVE_S = 1.0  # ... for this long, then straight on


class PlatformModel:
    """The profile's motion, advanced in fixed 10 ms RK4 steps; a motion fault
    (`MOTION_FAULTS`) from `fault_at_s` on overrides the profile's maneuver."""

    def __init__(
        self, profile: Profile, fault: str | None = None, fault_at_s: float = math.inf
    ) -> None:
        if fault is not None and fault not in MOTION_FAULTS:
            raise ValueError(f"fault: must be one of {MOTION_FAULTS} (got {fault!r})")
        self.profile = profile
        self.fault, self.fault_at_s = fault, fault_at_s
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self.k = 0
        self.p = self.profile.p0.copy()
        self.v = self.profile.v0.copy()
        self.stopped = False  # braked to a standstill

    def maneuver(self) -> Maneuver:
        if self.fault is not None and self.t >= self.fault_at_s - 1e-9:
            if self.fault == "brake":
                return Maneuver(0.0, 0.0 if self.stopped else -BRAKE_MPS2, math.inf)
            if self.t < self.fault_at_s + SWERVE_S - 1e-9:
                return Maneuver(SWERVE_MPS2, 0.0, math.inf)
            return Maneuver(0.0, 0.0, math.inf)
        t_end = 0.0
        for s in self.profile.segments:
            t_end += s.duration_s
            if self.t < t_end - 1e-9:
                return s.maneuver
        return self.profile.segments[-1].maneuver

    def advance_to(self, t: float) -> None:
        while self.t < t - 1e-9:
            m = self.maneuver()
            if self.fault == "brake" and m.longitudinal < 0.0:
                speed = float(np.hypot(*self.v))
                if speed <= -m.longitudinal * STEP_S:  # stops within this step: stay stopped
                    self.p = self.p + 0.5 * self.v * (speed / -m.longitudinal)
                    self.v = np.zeros(2)
                    self.stopped = True
                    self.k += 1
                    self.t = self.k * STEP_S
                    continue
            px, py, vx, vy = rk4_step_one(
                float(self.p[0]), float(self.p[1]), float(self.v[0]), float(self.v[1]), m, STEP_S
            )
            self.p = np.array([px, py])
            self.v = np.array([vx, vy])
            self.k += 1
            self.t = self.k * STEP_S

    def state(self, seq: int, stamp_us: int, clock: int, moving: bool = True) -> PlatformState:
        prof = self.profile
        if moving:
            ax, ay = acceleration_one(float(self.v[0]), float(self.v[1]), self.maneuver())
            vel, acc = self.v, np.array([ax, ay])
        else:
            vel, acc = np.zeros(2), np.zeros(2)
        return PlatformState(
            seq=seq,
            stamp_us=stamp_us,
            clock=clock,
            origin=prof.origin,
            pos_ned=np.array([self.p[0], self.p[1], prof.down_m]),
            vel_ned=np.array([vel[0], vel[1], 0.0]),
            acc_ned=np.array([acc[0], acc[1], 0.0]),
            a_max=prof.a_max,
            heading_deg=math.degrees(math.atan2(self.v[1], self.v[0])),
            stationary=prof.stationary,
            running=moving,
        )


# faults a publisher can inject from `fault_at_s` on (tests, `tandem platform --fault`):
# stop publishing, publish messages the bridge's feed rules must drop, or move otherwise
# than the profile says (MOTION_FAULTS; `PlatformPublisher.trigger` starts one at once)
MESSAGE_FAULTS = ("nan", "stop", "speed", "accel", "future", "seq", "version")
FAULTS = MESSAGE_FAULTS + MOTION_FAULTS


def faulty(st: PlatformState, fault: str) -> bytes:
    """The message `st` broken as `fault` says."""
    kw: dict = {}
    if fault == "nan":
        kw["pos_ned"] = np.array([math.nan, 0.0, 0.0])
    elif fault == "speed":
        kw["vel_ned"] = np.array([500.0, 0.0, 0.0])
    elif fault == "accel":
        kw["acc_ned"] = np.array([0.0, 100.0, 0.0])
    elif fault == "future":
        kw["stamp_us"] = st.stamp_us + 10_000_000
    elif fault == "seq":
        kw["seq"] = 0  # a restarted (or replaying) publisher
    data = PlatformState(**{**st.__dict__, **kw}).encode()
    if fault == "version":
        data = data[:4] + bytes([2]) + data[5:]
    return data


class PlatformPublisher:
    """Publishes a profile on Zenoh, in real time or on the mission clock."""

    def __init__(
        self,
        session: zenoh.Session,
        profile: Profile,
        key: str,
        rate_hz: float = 50.0,
        clock_key: str | None = None,
        fault: str | None = None,
        fault_at_s: float = math.inf,
        engage_key: str | None = None,
    ) -> None:
        """clock_key: follow the lockstep mission clock there; engage_key (real time):
        stand at the profile's start, at rest, until the bridge's engagement announced
        there, then move from the start state on (`run_realtime`)."""
        if clock_key is not None and engage_key is not None:
            raise ValueError("clock_key, engage_key: one or the other (lockstep or real time)")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz: must be > 0 (got {rate_hz})")
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"fault: must be one of {FAULTS} (got {fault!r})")
        motion = fault if fault in MOTION_FAULTS else None
        self.model = PlatformModel(profile, motion, fault_at_s if motion else math.inf)
        self.period_us = round(1e6 / rate_hz)
        self.pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        self.seq = 0
        self.fault, self.fault_at_s = fault, fault_at_s
        self.stopped = threading.Event()
        self._last_slot: tuple[int, int] | None = None
        self._sub = None
        if clock_key is not None:
            self._sub = session.declare_subscriber(clock_key, self._on_clock)
        self.follow_engagement = engage_key is not None
        self.engage_us: int | None = None  # the bridge's engagement, UNIX time [us]
        if engage_key is not None:
            self._sub = session.declare_subscriber(engage_key, self._on_engage)

    def trigger(self, fault: str) -> None:
        """Start motion fault `fault` now (at the model's current time): a test watching
        the vehicles (e.g. within 1 m of the deck) calls this from its own thread."""
        if fault not in MOTION_FAULTS:
            raise ValueError(f"fault: must be one of {MOTION_FAULTS} (got {fault!r})")
        self.fault = fault
        self.model.fault, self.model.fault_at_s = fault, self.model.t
        self.fault_at_s = self.model.t

    def _publish(self, t_rel: float, stamp_us: int, clock: int, moving: bool) -> None:
        if self.fault in MESSAGE_FAULTS and t_rel >= self.fault_at_s:
            if self.fault == "stop":
                return
            data = faulty(self.model.state(self.seq, stamp_us, clock, moving), self.fault)
        else:
            data = self.model.state(self.seq, stamp_us, clock, moving).encode()
        self.pub.put(data)
        self.seq += 1

    def _on_clock(self, sample: zenoh.Sample) -> None:
        try:
            now_us, engage_us = decode_clock(sample.payload.to_bytes())
        except PlatformMessageError:
            return
        engaged = engage_us >= 0 and now_us >= engage_us
        base = engage_us if engaged else 0
        slot = (int(engaged), (now_us - base) // self.period_us)
        if slot == self._last_slot:
            return
        self._last_slot = slot
        stamp = base + slot[1] * self.period_us
        if engaged:
            self.model.advance_to((stamp - engage_us) * 1e-6)
        t_rel = (stamp - engage_us) * 1e-6 if engaged else -1.0
        self._publish(t_rel, stamp, CLOCK_SIM, engaged)

    def _on_engage(self, sample: zenoh.Sample) -> None:
        try:
            _, engage_us = decode_clock(sample.payload.to_bytes())
        except PlatformMessageError:
            return
        if engage_us >= 0 and self.engage_us is None:  # the first engagement holds
            self.engage_us = engage_us

    def run_realtime(self, duration_s: float = math.inf) -> None:
        """Publish at rate_hz on the wall clock until `stop()` or `duration_s`: moving
        from the start, or (engage_key) at rest at the start until the engagement and
        moving from it, the profile's time (and a fault's) counted from the engagement."""
        t0 = time.monotonic()
        k = 0
        while not self.stopped.is_set():
            if k * self.period_us * 1e-6 > duration_s:
                break
            now_us = time.time_ns() // 1000
            t_rel, moving = k * self.period_us * 1e-6, True
            if self.follow_engagement:
                e = self.engage_us
                moving = e is not None and now_us >= e
                t_rel = (now_us - e) * 1e-6 if moving and e is not None else -1.0
            if moving:
                self.model.advance_to(t_rel)
            self._publish(t_rel, now_us, CLOCK_UNIX, moving)
            k += 1
            delay = t0 + k * self.period_us * 1e-6 - time.monotonic()
            if delay > 0:
                self.stopped.wait(delay)

    def stop(self) -> None:
        self.stopped.set()
