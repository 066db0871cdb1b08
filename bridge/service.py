"""The guidance service: one mission as an explicit state machine, safety always on.

    CONNECT -> PREFLIGHT -> ARM -> TAKEOFF -> GUIDANCE -> TERMINAL -> LAND -> DONE
                                   (any flying state) --safety--> HOLD -> ABORTED

CONNECT: a heartbeat from both (PX4 autopilot, component 1), their origins
(GPS_GLOBAL_ORIGIN, else HOME_POSITION), telemetry rates. PREFLIGHT: both report
position, |A-B| within tolerance of L, the platform fresh and finite, the vehicle limits
(MPC_XY_VEL_MAX, MPC_ACC_HOR_MAX, MPC_TILTMAX_AIR) not below the mission's, the offboard
loss behaviour (COM_OF_LOSS_T, COM_OBL_RC_ACT) stated (or set to Hold). ARM: position
setpoints stream, both switch to OFFBOARD, both arm. TAKEOFF: one shared climb profile
so both reach the mission altitude together. GUIDANCE: each cycle the paper's guidance
on the measured states (`guidance.controller.Guidance`), setpoints per mode
(`bridge.setpoints`). TERMINAL: once delivered (range, relative speed, LOS error inside
tolerance), track the platform horizontally and descend onto it. LAND: disarm on the
ground (or HOLD above the platform when asked). Every transition is logged.

Safety, every cycle of every flying state: telemetry older than its timeout, platform
state older than its timeout, NaN anywhere, an exception, a geofence breach, the link
stretched beyond tolerance, SIGINT/SIGTERM, a vehicle leaving OFFBOARD -> zero-velocity
setpoints to both in that cycle, then the autopilots' Hold mode; the reason is logged,
printed and written to the summary.

Clocks: in lockstep the vehicles' `time_boot_ms` is the mission clock (one emulated
world), the cycle is paced by their telemetry and the platform publisher is paced by the
clock the service publishes (`bridge.platform.SimClock`); in real time the monotonic
clock paces a fixed-rate loop and ages are arrival ages.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bridge import setpoints as sp
from bridge.frames import CommonFrame, ned_to_paper
from bridge.links import (
    OFFBOARD,
    ON_GROUND,
    AutopilotLink,
    Result,
    configure_streams,
    discover,
    mode_name,
    wait_readable,
)
from bridge.loop_timing import LoopClock, StageTimer
from bridge.platform import FeedRules, PlatformFeed, SimClock, finite_state
from bridge.recorder import Recorder
from guidance.controller import Guidance
from guidance.engagement import relative_state, wrap
from guidance.reference import FormationReference, terminal_command
from guidance.scenarios import Case

G = 9.80665
ANGLE_TOL_DEG = 1.0  # SPEC 5: landing-angle and link errors under 1 deg
TOUCHDOWN_TOL_M = 0.1  # horizontal range at touchdown, after terminal tracking
TOUCH_PRESS_M = 0.3  # the descent reference ends this far below the deck: firm contact
FLYING = ("ARM", "TAKEOFF", "GUIDANCE", "TERMINAL")
OBL_ACTIONS = {
    0: "Position mode (without manual input PX4 descends until it lands)",
    1: "Altitude mode (without manual input PX4 descends)",
    2: "Stabilized mode (without manual input PX4 descends)",
    3: "Return (RTL)",
    4: "Land",
    5: "Hold",
    6: "Terminate (motors off)",
    7: "Disarm",
}


class SafetyStop(Exception):  # noqa: N818 - a stop, not an error
    """A safety trigger; the message is the reason."""


@dataclass(frozen=True)
class MissionConfig:
    """How a mission is flown (the scenario's Case says what is flown)."""

    case: Case
    setpoint_mode: str = "track"
    rate_hz: float = 100.0
    altitude_m: float = 10.0  # mission height above the common origin
    climb_mps: float = 1.5
    descent_mps: float = 1.0
    end: str = "land"  # "land" | "hold"
    lockstep: bool = False
    engage_airborne: bool = False  # PIL: vehicles start airborne in OFFBOARD, engage at once
    telemetry_timeout_s: float = 0.3
    platform_timeout_s: float = 0.3
    platform_period_s: float = 0.02
    # feed rules (bridge.platform.FeedRules): implausible platform messages are dropped
    platform_max_speed_mps: float = 40.0
    platform_max_accel_mps2: float = 20.0
    platform_future_tolerance_s: float = 0.2
    link_tolerance_m: float = 0.5
    geofence_m: float = 1000.0
    ceiling_m: float = 120.0
    r_terminal_m: float | None = None  # default: the scenario's landing radius
    los_terminal_deg: float = 0.5
    connect_timeout_s: float = 10.0
    reanchor_m: float = 3.0
    # track mode: the guidance closes its loop on the formation reference ("reference":
    # a trajectory generator PX4 tracks) or on the measured UAVs ("measured")
    track_feedback: str = "reference"
    set_failsafe_hold: bool = False
    check_params: bool = True
    # telemetry streams asked for: "all" (the vehicles' defaults, plus what the mission
    # needs) or "minimal" (only what it needs: a telemetry radio, bridge.links.STREAMS)
    streams: str = "all"
    # setpoints (and LOCAL_POSITION_NED) per second per vehicle when below the guidance
    # rate (a telemetry radio); None: one per cycle. In lockstep the radio is emulated (the
    # world steps on a setpoint): the held pair is re-sent each step, a new one every
    # 1/rate s, and the measured states move on at the same rate.
    setpoint_rate_hz: float | None = None
    t_max_s: float | None = None
    # real time: a cycle starts when the newest positions of both vehicles have arrived
    # ("telemetry"; rate-capped at twice rate_hz, the tick one period late as fallback) or
    # on the clock's tick ("tick"); lockstep and a lowered setpoint rate always tick
    trigger: str = "telemetry"

    def __post_init__(self) -> None:
        if self.setpoint_mode not in sp.MODES:
            raise ValueError(
                f"setpoint_mode: must be one of {sp.MODES} (got {self.setpoint_mode!r})"
            )
        if self.track_feedback not in ("reference", "measured"):
            raise ValueError(
                f"track_feedback: must be 'reference' or 'measured' (got {self.track_feedback!r})"
            )
        spr = self.setpoint_rate_hz
        if spr is not None and not (math.isfinite(spr) and 2.0 < spr <= self.rate_hz):
            raise ValueError(
                f"setpoint_rate_hz: must be above 2 Hz (PX4's offboard minimum) and at "
                f"most rate_hz = {self.rate_hz:g} (got {spr!r})"
            )
        if self.streams not in ("all", "minimal"):
            raise ValueError(f"streams: must be 'all' or 'minimal' (got {self.streams!r})")
        if self.trigger not in TRIGGERS:
            raise ValueError(f"trigger: must be one of {TRIGGERS} (got {self.trigger!r})")
        if self.end not in ("land", "hold"):
            raise ValueError(f"end: must be 'land' or 'hold' (got {self.end!r})")
        for name in (
            "rate_hz",
            "altitude_m",
            "climb_mps",
            "descent_mps",
            "telemetry_timeout_s",
            "platform_timeout_s",
            "platform_max_speed_mps",
            "platform_max_accel_mps2",
            "link_tolerance_m",
            "geofence_m",
            "ceiling_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {v!r})")
        v = self.platform_future_tolerance_s
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"platform_future_tolerance_s: must be finite and >= 0 (got {v!r})")
        r = self.r_terminal_m
        if r is not None and not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"r_terminal_m: must be finite and > 0 (got {r!r})")
        if self.altitude_m >= self.ceiling_m:
            raise ValueError(f"altitude_m: must be below ceiling_m ({self.ceiling_m})")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def telemetry_rate_hz(self) -> float:
        """LOCAL_POSITION_NED asked per vehicle: one per setpoint."""
        return self.setpoint_rate_hz or self.rate_hz

    @property
    def feed_rules(self) -> FeedRules:
        return FeedRules(
            self.platform_max_speed_mps,
            self.platform_max_accel_mps2,
            self.platform_future_tolerance_s,
        )

    @property
    def r_terminal(self) -> float:
        return self.case.sim.r_land if self.r_terminal_m is None else self.r_terminal_m


@dataclass
class Outcome:
    state: str
    delivered: bool
    reason: str
    summary: dict[str, Any] = field(default_factory=dict)


class _Stop:
    """SIGINT/SIGTERM -> a flag the loop checks every cycle."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict[int, Any] = {}

    def install(self) -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(ValueError):  # not the main thread: no handler
                self._old[s] = signal.signal(s, self._handler)

    def _handler(self, signum: int, frame: Any) -> None:
        self.signal = signal.Signals(signum).name

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


TRIGGERS = ("telemetry", "tick")
RATE_CAP = 0.5  # event-driven: no cycle sooner than this many periods after the last
DEADLINE = 1.5  # event-driven: the tick fallback, this many periods after the last cycle


class Mission:
    """One mission with two autopilots and one platform feed."""

    def __init__(
        self,
        cfg: MissionConfig,
        link_a: AutopilotLink,
        link_b: AutopilotLink,
        feed: PlatformFeed,
        out: Path,
        recorder: Recorder | None = None,
        clock_pub: SimClock | None = None,
        log: Callable[[str], None] = print,
    ) -> None:
        self.cfg, self.case = cfg, cfg.case
        self.a, self.b = link_a, link_b
        self.links = (link_a, link_b)
        self.feed, self.out, self.rec, self.clock_pub = feed, out, recorder, clock_pub
        self._print = log
        self.state = "CONNECT"
        self.guidance = Guidance(self.case, cfg.dt)
        self.frame: CommonFrame | None = None
        self.stop = _Stop()
        self.events: list[dict[str, Any]] = []
        self.series: dict[str, list[float]] = {}
        self.timing: dict[str, list[float]] = {"compute_s": [], "latency_s": [], "jitter_s": []}
        self.stages = StageTimer()
        self.loop = LoopClock()
        self.triggers = dict.fromkeys(TRIGGERS, 0)
        self._used_ms: dict[str, int] = {}  # t_boot_ms of each vehicle's sample last used
        self._last_cycle_wall: float | None = None
        self._clock_sent_us, self._engage_sent = -1, -1
        self.safety: dict[str, Any] = {}
        self.t_engage_s: float | None = None
        self.last_cycle_ms = -1
        self.standing: tuple[Any, Any] | None = None  # setpoint builders while waiting
        self._last_stream = 0.0
        self.reference: FormationReference | None = None
        self.down_ref = 0.0
        self.deck_down = 0.0
        self.gate: dict[str, Any] = {}
        self.terminal_info: dict[str, Any] = {}
        # line-buffered: every record is on disk as it is written (a SIGKILL loses nothing)
        # flushed at the end of every cycle and wait tick: whole lines on disk at a crash,
        # one write per cycle instead of one per message
        self._tlog: TextIO = open(out / "telemetry.jsonl", "w", encoding="utf-8", buffering=1 << 20)  # noqa: SIM115
        self._elog: TextIO = open(out / "events.jsonl", "w", encoding="utf-8", buffering=1)  # noqa: SIM115
        self._tlog_n = 0
        self.params_read: dict[str, float | None] = {}
        self.streams: dict[str, dict[str, str]] = {}
        self._last_pair_s = -math.inf
        self._held_pair: tuple[Any, Any] | None = None
        self._sampled: dict[str, Any] = {}  # lockstep radio: the sample in use per vehicle
        self._takeoff_xy: tuple[np.ndarray, np.ndarray] | None = None
        self._land_started = 0.0
        self._lockstep_missed = False
        self._cycle_dt = cfg.dt  # time the current cycle covers (lockstep: steps x dt)
        for link in self.links:
            link.on_message = self._telemetry
        feed.rules = cfg.feed_rules
        if cfg.lockstep:  # sim-clock stamps are judged against the mission clock
            feed.sim_now_us = self.platform_now_us

    # ------------------------------------------------------------------ logging

    def _telemetry(self, name: str, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype in ("ATTITUDE", "ALTITUDE", "TIMESYNC", "SYS_STATUS"):
            return
        d = msg.to_dict()
        d["vehicle"], d["t_rx"] = name, time.monotonic()
        self._tlog.write(json.dumps(d, default=str) + "\n")
        self._tlog_n += 1

    def _event(self, text: str, level: str = "INFO") -> None:
        t = self.now_s()
        te = t - self.t_engage_s if self.t_engage_s is not None else t
        self.events.append({"t_s": t, "state": self.state, "text": text, "level": level})
        if not self._elog.closed:
            self._elog.write(json.dumps(self.events[-1]) + "\n")
        self._print(f"[{t:9.3f}] {self.state:<9} {text}")
        if self.rec is not None:
            self.rec.event(te, f"{self.state}: {text}", level)

    def _goto(self, state: str, why: str) -> None:
        old, self.state = self.state, state
        self._event(f"{old} -> {state}: {why}")

    # ------------------------------------------------------------------ clocks

    def now_s(self) -> float:
        if self.cfg.lockstep:
            return max(link.last_t_boot_ms for link in self.links) * 1e-3
        return time.monotonic()

    def now_ms(self) -> int:
        return max(link.last_t_boot_ms for link in self.links)

    def telemetry_age(self, link: AutopilotLink) -> float:
        if link.kin is None:
            return math.inf
        wall = time.monotonic() - link.kin.t_rx
        if self.cfg.lockstep:
            # one emulated world: the others' clock runs on; 2 s of wall silence = dead
            return math.inf if wall > 2.0 else link.telemetry_age_s(self.now_ms())
        return wall

    def platform_now_us(self) -> int:
        if self.cfg.lockstep:
            return self.now_ms() * 1000
        return time.time_ns() // 1000

    # ------------------------------------------------------------------ streaming

    def _stream(self, force: bool = False) -> None:
        """Keep the standing setpoints flowing while a verb waits (>= 20 Hz)."""
        for link in self.links:
            link.poll()
            link.send_heartbeat()
        self._tlog.flush()
        if self.standing is None:
            return
        now = time.monotonic()
        fresh = self.now_ms() > self.last_cycle_ms
        if not (force or fresh or now - self._last_stream > 0.05):
            return
        self._last_stream = now
        self.last_cycle_ms = self.now_ms()
        self._publish_clock(self.platform_now_us())
        for link, build in zip(self.links, self.standing, strict=True):
            link.send_setpoint(build(), link.last_t_boot_ms)

    def _publish_clock(self, now_us: int, force: bool = False) -> None:
        """The mission clock to the platform publisher: forward only (it may run one step
        ahead, see `_fly`; the platform's future tolerance covers that)."""
        engage = self._engage_us()
        if self.clock_pub is None:
            return
        if not force and now_us <= self._clock_sent_us and engage == self._engage_sent:
            return
        now_us = max(now_us, self._clock_sent_us)
        self.clock_pub.publish(now_us, engage)
        self._clock_sent_us, self._engage_sent = now_us, engage

    def _engage_us(self) -> int:
        if self.t_engage_s is None or not self.cfg.lockstep:
            return -1
        return round(self.t_engage_s * 1e6)

    # ------------------------------------------------------------------ phases

    def run(self) -> Outcome:
        self.stop.install()
        reason, delivered = "", False
        try:
            self._connect()
            self._preflight()
            if self.cfg.engage_airborne:
                self._engage_airborne()
            else:
                self._arm()
            self._fly()
            delivered = bool(self.gate.get("delivered"))
            reason = "mission complete"
        except _EndHold as exc:
            reason = str(exc)
            delivered = bool(self.gate.get("delivered"))
            self._hold(reason, fault=False)
        except SafetyStop as exc:
            reason = str(exc)
            self._hold(reason)
        except Exception as exc:
            reason = f"exception: {type(exc).__name__}: {exc}"
            self._hold(reason)
        finally:
            self.stop.restore()
            summary = self._finish(reason, delivered)
        return Outcome(self.state, delivered, reason, summary)

    def _check_signal(self) -> None:
        if self.stop.signal:
            raise SafetyStop(f"{self.stop.signal} received")

    def _connect(self) -> None:
        self._event(f"connecting to A at {self.a.url}, B at {self.b.url}")
        for found in discover(self.links, self.cfg.connect_timeout_s, tick=self._check_signal):
            self._event(found.listing)  # one connection for both: who is on it
            if found.problem is not None:
                raise SafetyStop(found.problem)
        for link in self.links:
            res = link.wait_heartbeat(self.cfg.connect_timeout_s, tick=self._check_signal)
            if res is not Result.SUCCESS:
                raise SafetyStop(
                    f"{link.name}: no heartbeat within {self.cfg.connect_timeout_s} s" + _why(link)
                )
            hb = link.heartbeat
            assert hb is not None
            if hb.autopilot != 12:
                raise SafetyStop(f"{link.name}: autopilot {hb.autopilot} is not PX4 (12)")
            problem = link.signing_problem()
            if problem is not None:  # before anything is sent that the vehicle would drop
                raise SafetyStop(f"signing: {problem}")
            self._event(f"{link.name}: system {link.sysid}, mode {mode_name(hb.mode)}")
        for link in self.links:
            self.streams[link.name] = configure_streams(
                link, self.cfg.telemetry_rate_hz, self.cfg.streams, self.cfg.lockstep, self._stream
            )
            if (
                link.resolve_origin(self.cfg.connect_timeout_s, tick=self._stream)
                is not Result.SUCCESS
            ):
                raise SafetyStop(f"{link.name}: no GPS_GLOBAL_ORIGIN or HOME_POSITION" + _why(link))
            o = link.origin
            assert o is not None
            self._event(
                f"{link.name}: origin {o.lat_deg:.7f}, {o.lon_deg:.7f}, {o.alt_m:.2f} m "
                f"({link.origin_source})"
            )
        assert self.a.origin is not None
        self.frame = CommonFrame(self.a.origin)
        self._goto("PREFLIGHT", "both autopilots connected")

    def _positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_A, v_A, p_B, v_B) in the common NED frame (3-vectors).

        Both are brought to the instant of the newer sample with their velocities: over a
        jittery link, or at a radio's 20 Hz, A's and B's latest samples are of different
        instants, and at 25 m/s 50 ms is 1.25 m of false link stretch. In lockstep the
        vehicles share one clock; in real time each sample's instant is its stamp through
        its vehicle's clock offset (`AutopilotLink.sample_time_s`; arrival times would
        carry the queueing of a busy moment). The shift is bounded by the telemetry
        timeout (older samples are a safety stop anyway)."""
        assert self.frame is not None
        out = []
        now_ms = self.now_ms()
        t_sample = [link.sample_time_s() for link in self.links]
        newest = max((t for t in t_sample if t is not None), default=0.0)
        for link, t_s in zip(self.links, t_sample, strict=True):
            if link.kin is None or link.origin is None:
                raise SafetyStop(f"{link.name}: no position")
            kin = self._sample(link)
            pos = self.frame.from_local(link.origin, kin.pos)
            if self.cfg.lockstep:
                lag = max(now_ms - kin.t_boot_ms, 0) * 1e-3
            else:
                lag = max(newest - t_s, 0.0) if t_s is not None else 0.0
            pos = pos + kin.vel * min(lag, self.cfg.telemetry_timeout_s)
            out.append(pos)
            out.append(kin.vel.copy())
        return out[0], out[1], out[2], out[3]

    def _sample(self, link: AutopilotLink) -> Any:
        """The LOCAL_POSITION_NED in use: the latest, or in lockstep with a setpoint rate
        (an emulated radio) one per 1/rate s of vehicle time."""
        kin = link.kin
        assert kin is not None
        rate = self.cfg.setpoint_rate_hz
        if not self.cfg.lockstep or rate is None:
            return kin
        held = self._sampled.get(link.name)
        if held is None or kin.t_boot_ms - held.t_boot_ms >= 1000.0 / rate - 0.5:
            self._sampled[link.name] = held = kin
        return held

    def _platform(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self.frame is not None
        st = self.feed.latest
        if st is None:
            raise SafetyStop("platform: no state received" + self.feed.drop_note())
        if not finite_state(st):
            raise SafetyStop(f"platform: non-finite state (seq {st.seq})")
        fix = self.feed.fix(self.frame, self.platform_now_us())
        assert fix is not None
        if fix.age_s > self.cfg.platform_timeout_s:
            raise SafetyStop(
                f"platform: state {fix.age_s:.3f} s old (timeout {self.cfg.platform_timeout_s} s)"
                + self.feed.drop_note()
            )
        return fix.pos, fix.vel, fix.acc

    def _preflight(self) -> None:
        cfg, case = self.cfg, self.case
        for link in self.links:
            # a restarted bridge never takes over vehicles already flying (someone else's
            # mission, or ours before a crash: their failsafe is in charge)
            if link.armed and not cfg.engage_airborne:
                raise SafetyStop(
                    f"preflight: {link.name} is already armed ({mode_name(link.mode)}): "
                    f"not taking over a vehicle in flight; land it or let its failsafe act"
                )
        wait_until = time.monotonic() + cfg.connect_timeout_s
        while any(link.kin is None for link in self.links) or self.feed.latest is None:
            self._check_signal()
            self._stream(force=True)
            if self.clock_pub is not None:  # again and again: the publisher may join late
                self._publish_clock(self.platform_now_us(), force=True)
            if time.monotonic() > wait_until:
                missing = [link.name for link in self.links if link.kin is None]
                if self.feed.latest is None:
                    missing.append("platform")
                note = self.feed.drop_note() if self.feed.latest is None else ""
                raise SafetyStop(f"preflight: no state from {', '.join(missing)}{note}")
            wait_readable(list(self.links), 0.02)
        if cfg.lockstep:
            self.feed.wait_for(self._platform_min_stamp(), 1.0)
        p_a, _, p_b, _ = self._positions()
        length = float(np.hypot(*(p_a[:2] - p_b[:2])))
        if abs(length - case.link.L) > cfg.link_tolerance_m:
            raise SafetyStop(
                f"preflight: |A-B| = {length:.3f} m, L = {case.link.L} m "
                f"(tolerance {cfg.link_tolerance_m} m)"
            )
        p_p, _, _ = self._platform()
        self.deck_down = float(p_p[2])
        self._event(
            f"|A-B| = {length:.3f} m (L = {case.link.L} m); platform at "
            f"N {p_p[0]:.2f} E {p_p[1]:.2f} D {p_p[2]:.2f}"
        )
        if cfg.check_params:
            self._check_limits()
        self._goto("ARM", "preflight passed")

    def _check_limits(self) -> None:
        lim = self.case.limits
        for link in self.links:
            vals = {
                n: link.get_param(n, tick=self._stream)
                for n in (
                    "MPC_XY_VEL_MAX",
                    "MPC_ACC_HOR_MAX",
                    "MPC_TILTMAX_AIR",
                    "COM_OF_LOSS_T",
                    "COM_OBL_RC_ACT",
                )
            }
            self.params_read.update({f"{link.name}.{k}": v for k, v in vals.items()})
            for n, v in vals.items():
                if v is None:
                    raise SafetyStop(f"preflight: {link.name} did not answer parameter {n}")
            v_max, a_hor, tilt = (
                vals["MPC_XY_VEL_MAX"],
                vals["MPC_ACC_HOR_MAX"],
                vals["MPC_TILTMAX_AIR"],
            )
            assert v_max is not None and a_hor is not None and tilt is not None
            a_tilt = G * math.tan(math.radians(tilt))
            if lim.v_max > v_max + 1e-6:
                raise SafetyStop(
                    f"preflight: mission speed limit {lim.v_max} m/s exceeds {link.name}'s "
                    f"MPC_XY_VEL_MAX = {v_max:g} m/s"
                )
            if lim.a_max > a_hor + 1e-6:
                raise SafetyStop(
                    f"preflight: mission acceleration limit {lim.a_max} m/s^2 exceeds "
                    f"{link.name}'s MPC_ACC_HOR_MAX = {a_hor:g} m/s^2"
                )
            if lim.a_max > a_tilt + 1e-6:
                raise SafetyStop(
                    f"preflight: mission acceleration limit {lim.a_max} m/s^2 exceeds what "
                    f"{link.name}'s MPC_TILTMAX_AIR = {tilt:g} deg allows ({a_tilt:.2f} m/s^2)"
                )
            if self.cfg.set_failsafe_hold:
                res = link.set_param("COM_OBL_RC_ACT", 5, integer=True, tick=self._stream)
                if res is not Result.SUCCESS:
                    raise SafetyStop(
                        f"preflight: {link.name}: COM_OBL_RC_ACT = 5 not set ({res.value})"
                    )
                vals["COM_OBL_RC_ACT"] = 5.0
            act = int(vals["COM_OBL_RC_ACT"] or 0)
            self._event(
                f"{link.name}: on offboard link loss ({vals['COM_OF_LOSS_T']:g} s without "
                f"setpoints) PX4 switches to {OBL_ACTIONS.get(act, f'action {act}')} "
                f"(COM_OBL_RC_ACT = {act})"
            )

    def _platform_min_stamp(self) -> int:
        # the publisher stamps on period boundaries; the newest one is within a period
        return self.platform_now_us() - round(self.cfg.platform_period_s * 1e6) + 1

    def _hover_builders(self, down: float | None = None) -> tuple[Any, Any]:
        assert self.frame is not None
        p_a, _, p_b, _ = self._positions()
        frame = self.frame

        def make(link: AutopilotLink, p: np.ndarray) -> Callable[[], Any]:
            target = p.copy()
            if down is not None:
                target[2] = down
            return lambda: sp.position(frame, link.origin, target)

        return make(self.a, p_a), make(self.b, p_b)

    def _arm(self) -> None:
        self.standing = self._hover_builders()
        t0 = self.now_s()
        while self.now_s() - t0 < 1.0:  # PX4: setpoints must stream before OFFBOARD
            self._check_signal()
            self._stream()
            wait_readable(list(self.links), 0.01)
        for link in self.links:
            res = link.set_mode(OFFBOARD, tick=self._stream)
            if res is not Result.SUCCESS:
                raise SafetyStop(f"{link.name}: OFFBOARD refused ({res.value})" + _why(link))
        self._event("both in OFFBOARD")
        for link in self.links:
            res = link.arm(tick=self._stream)
            if res is not Result.SUCCESS:
                raise SafetyStop(f"{link.name}: arming refused ({res.value})" + _why(link))
        self._goto("TAKEOFF", "both armed")

    def _engage_airborne(self) -> None:
        """PIL: the vehicles start airborne in the scenario's state; engage now."""
        p_a, _, _, _ = self._positions()
        self.down_ref = float(p_a[2])
        for link in self.links:
            if link.mode != OFFBOARD or not link.armed:
                raise SafetyStop(f"{link.name}: not airborne in OFFBOARD ({mode_name(link.mode)})")
        self.state = "TAKEOFF"
        self._goto("GUIDANCE", "airborne start")
        self.t_engage_s = self.now_s()

    # ------------------------------------------------------------------ the loop

    def _wait_cycle(self, deadline: float) -> float:
        """Block until the next cycle; returns the scheduling jitter (s)."""
        if self.cfg.lockstep:
            # both vehicles' states of the same step (the handshake); longer than the
            # emulator's own stall timeout, short again once a vehicle has gone quiet
            budget = time.monotonic() + (0.02 if self._lockstep_missed else 0.5)
            while True:
                for link in self.links:
                    link.poll()
                if all(
                    link.kin is not None and link.kin.t_boot_ms > self.last_cycle_ms
                    for link in self.links
                ):
                    self._lockstep_missed = False
                    break
                if time.monotonic() >= budget:
                    self._lockstep_missed = True
                    break
                wait_readable(list(self.links), 0.005)
            return 0.0
        event = self._event_driven()
        earliest = (self._last_cycle_wall or 0.0) + RATE_CAP * self.cfg.dt
        while True:
            for link in self.links:
                link.poll()
            now = time.monotonic()
            left = deadline - now
            if event and now >= earliest and self._fresh_pair():
                self.triggers["telemetry"] += 1
                return 0.0
            if left <= 0.0:
                self.triggers["tick"] += 1
                return -left
            if event:  # until data comes (or the rate cap lifts), at the latest the tick
                until = earliest - now if self._fresh_pair() else left
                wait_readable(list(self.links), max(0.0, min(left, until)))
                continue
            wait_readable(list(self.links), min(left, 0.002) if left < 0.003 else left - 0.002)

    def _event_driven(self) -> bool:
        cfg = self.cfg
        return cfg.trigger == "telemetry" and not cfg.lockstep and cfg.setpoint_rate_hz is None

    def _fresh_pair(self) -> bool:
        """Both vehicles have a position sample newer than the one the last cycle used."""
        for link in self.links:
            if link.kin is None or link.kin.t_boot_ms <= self._used_ms.get(link.name, -1):
                return False
        return True

    def _fly(self) -> None:
        cfg = self.cfg
        t_max = cfg.t_max_s if cfg.t_max_s is not None else self.case.sim.t_max
        self.standing = None
        next_t = time.monotonic()
        p_a, _, _, _ = self._positions()
        if self.state == "TAKEOFF":
            self.down_ref = float(p_a[2])
        target_down = -cfg.altitude_m if not cfg.engage_airborne else self.down_ref
        event = self._event_driven()
        timer = self.stages
        while self.state not in ("DONE",):
            if event and self._last_cycle_wall is not None:
                next_t = self._last_cycle_wall + DEADLINE * cfg.dt
            else:
                next_t += cfg.dt
            timer.start()
            jitter = self._wait_cycle(next_t)
            timer.lap("telemetry_wait")
            if not cfg.lockstep and jitter > 0.5:
                next_t = time.monotonic()
            t_cycle_wall = time.monotonic()
            if event:  # the loop's own regularity: |period - dt|
                last = self._last_cycle_wall
                jitter = abs(t_cycle_wall - last - cfg.dt) if last is not None else 0.0
            self._last_cycle_wall = t_cycle_wall
            self._used_ms = {
                link.name: link.kin.t_boot_ms for link in self.links if link.kin is not None
            }
            self.loop.cycle(self.now_s())
            if cfg.lockstep and self.last_cycle_ms >= 0:
                # steps this cycle covers: over a lossy or jittery link samples come in
                # bunches; the reference and the profiles advance by the time that passed
                gap = (self.now_ms() - self.last_cycle_ms) * 1e-3
                self._cycle_dt = min(max(gap, cfg.dt), 10 * cfg.dt)
            self.last_cycle_ms = self.now_ms()
            for link in self.links:
                link.send_heartbeat(t_cycle_wall)
            if self.clock_pub is not None:
                self._publish_clock(self.platform_now_us())
                self.feed.wait_for(self._platform_min_stamp(), 0.05, self.t_engage_s is not None)
            timer.lap("platform_wait")
            self._check_signal()
            self._check_links()
            pa, va, pb, vb = self._positions()
            pp, vp, ap = self._platform()
            self._check_geometry(pa, pb)
            timer.lap("state")
            if self.state == "TAKEOFF":
                self._takeoff_cycle(pa, pb, target_down)
            elif self.state in ("GUIDANCE", "TERMINAL"):
                t0 = time.perf_counter()
                self._guidance_cycle(pa, va, pb, vb, pp, vp, ap, target_down)
                self.timing["compute_s"].append(time.perf_counter() - t0)
                rx = max(link.kin.t_rx for link in self.links if link.kin is not None)
                self.timing["latency_s"].append(time.monotonic() - rx)
                self.timing["jitter_s"].append(jitter)
                if self.t_engage_s is not None and self.now_s() - self.t_engage_s > t_max:
                    raise SafetyStop(f"time-out: not delivered within {t_max:g} s")
            elif self.state == "LAND":
                self._land_cycle(pa, pb, pp, vp)
            self._tlog.flush()
            timer.lap("telemetry_log")
            if cfg.lockstep:  # the next step's clock now: its platform state comes back
                # while the emulator steps, not after (one round trip per cycle saved)
                self._publish_clock(self.platform_now_us() + round(cfg.dt * 1e6))

    def _check_links(self) -> None:
        for link in self.links:
            age = self.telemetry_age(link)
            if age > self.cfg.telemetry_timeout_s:
                raise SafetyStop(
                    f"{link.name}: telemetry {age:.3f} s old "
                    f"(timeout {self.cfg.telemetry_timeout_s} s)" + _why(link)
                )
            assert link.kin is not None
            if not (np.all(np.isfinite(link.kin.pos)) and np.all(np.isfinite(link.kin.vel))):
                raise SafetyStop(f"{link.name}: non-finite telemetry")
            if self.state in ("TAKEOFF", "GUIDANCE", "TERMINAL") and link.mode != OFFBOARD:
                raise SafetyStop(f"{link.name}: left OFFBOARD (now {mode_name(link.mode)})")

    def _check_geometry(self, pa: np.ndarray, pb: np.ndarray) -> None:
        cfg = self.cfg
        length = float(np.hypot(*(pa[:2] - pb[:2])))
        if abs(length - self.case.link.L) > cfg.link_tolerance_m:
            raise SafetyStop(
                f"link stretched: |A-B| = {length:.3f} m, L = {self.case.link.L} m "
                f"(tolerance {cfg.link_tolerance_m} m)"
            )
        for name, p in (("A", pa), ("B", pb)):
            if float(np.hypot(p[0], p[1])) > cfg.geofence_m or -p[2] > cfg.ceiling_m:
                raise SafetyStop(
                    f"geofence: {name} at N {p[0]:.1f} E {p[1]:.1f} alt {-p[2]:.1f} m "
                    f"(radius {cfg.geofence_m} m, ceiling {cfg.ceiling_m} m)"
                )

    def _send_pair(self, sp_a: Any, sp_b: Any) -> None:
        for link, s in ((self.a, sp_a), (self.b, sp_b)):  # every cycle, sent or not
            if not s.is_finite():
                raise SafetyStop(f"{link.name}: setpoint not finite, not sent")
        rate = self.cfg.setpoint_rate_hz
        if rate is not None:  # a radio: every cycle computed, a new pair every 1/rate s
            now = self.now_s()
            if now - self._last_pair_s < 1.0 / rate - 0.5 * self.cfg.dt:
                if self.cfg.lockstep and self._held_pair is not None:
                    sp_a, sp_b = self._held_pair  # the world steps on a setpoint: the held one
                else:
                    return
            else:
                self._last_pair_s, self._held_pair = now, (sp_a, sp_b)
        for link, s in ((self.a, sp_a), (self.b, sp_b)):
            if not link.send_setpoint(s, link.last_t_boot_ms):
                raise SafetyStop(f"{link.name}: setpoint not finite, not sent")

    def _takeoff_cycle(self, pa: np.ndarray, pb: np.ndarray, target_down: float) -> None:
        assert self.frame is not None
        cfg = self.cfg
        self.down_ref = max(target_down, self.down_ref - cfg.climb_mps * self._cycle_dt)
        if self._takeoff_xy is None:
            self._takeoff_xy = (pa.copy(), pb.copy())
        ta, tb = self._takeoff_xy
        v_down = -cfg.climb_mps if self.down_ref > target_down else 0.0
        self._send_pair(
            sp.position(self.frame, self.a.origin, np.array([ta[0], ta[1], self.down_ref]), v_down),
            sp.position(self.frame, self.b.origin, np.array([tb[0], tb[1], self.down_ref]), v_down),
        )
        ok = all(abs(p[2] - target_down) < 0.15 for p in (pa, pb))
        still = all(
            link.kin is not None and float(np.linalg.norm(link.kin.vel)) < 0.2
            for link in self.links
        )
        if self.down_ref <= target_down and ok and still:
            self._goto("GUIDANCE", f"both at {-target_down:.1f} m")
            self.t_engage_s = self.now_s()

    def _guidance_cycle(
        self,
        pa: np.ndarray,
        va: np.ndarray,
        pb: np.ndarray,
        vb: np.ndarray,
        pp: np.ndarray,
        vp: np.ndarray,
        ap: np.ndarray,
        target_down: float,
    ) -> None:
        assert self.frame is not None and self.t_engage_s is not None
        cfg, case = self.cfg, self.case
        xa, xva, xb, xvb = ned_to_paper(pa), ned_to_paper(va), ned_to_paper(pb), ned_to_paper(vb)
        xp, xvp = ned_to_paper(pp), ned_to_paper(vp)
        p_u = (1.0 - case.link.sigma) * xa + case.link.sigma * xb
        v_u = (1.0 - case.link.sigma) * xva + case.link.sigma * xvb
        t = self.now_s() - self.t_engage_s
        meas = (xa, xva, xb, xvb, p_u, v_u)
        if cfg.setpoint_mode == "track" and cfg.track_feedback == "reference":
            ref = self._reference(xa, xva, xb, xvb)
            ra, rb = ref.uavs(np.zeros(2), 0.0)
            xa, xva, xb, xvb = ra.pos, ra.vel, rb.pos, rb.vel
            p_u, v_u = ref.p_u.copy(), ref.v_u.copy()
        if self.state == "GUIDANCE":
            r, theta, _r_dot, _theta_dot = (float(x) for x in relative_state(*p_u, *v_u, *xp, *xvp))
            rho = float(wrap(theta - case.theta_d))
            v_rel = float(np.hypot(*(xvp - v_u)))
            if r < cfg.r_terminal:
                self._deliver(t, meas, xp, xvp, {"r": r, "rho": rho, "v_rel": v_rel, "v_u": v_u})
            else:
                self.stages.lap("state")
                cmd = self.guidance.step(xa, xva, xb, xvb, xp, xvp)
                d = cmd.decision
                a_u = np.array([float(d.a_ux), float(d.a_uy)])
                alpha = float(d.alpha)
                self.stages.lap("guidance")
                self._record_guidance(t, *meas[:4], xp, xvp, *meas[4:], d)
                self.stages.lap("series")
                self._command(*meas[:4], a_u, alpha, cmd.a_a, cmd.a_b, target_down, 0.0)
                self.stages.lap("setpoints")
                self._record_rerun(
                    t,
                    pa,
                    pb,
                    pp,
                    p_u,
                    d.S1,
                    d.S_los,
                    d.S_xi,
                    r,
                    theta,
                    d.rho,
                    d.e_xi,
                    a_u,
                    cmd.a_a,
                    cmd.a_b,
                )
                self.stages.lap("rerun")
                return
        # TERMINAL: track the platform, descend onto it
        xi = math.atan2(xa[1] - xb[1], xa[0] - xb[0])
        e = np.array([math.cos(xi), math.sin(xi)])
        length = float(np.hypot(*(xa - xb)))
        dv = xva - xvb
        omega = float(e[0] * dv[1] - e[1] * dv[0]) / max(length, 1e-9)
        tc = terminal_command(self.guidance.plan, p_u, v_u, xi, omega, xp, xvp, ned_to_paper(ap))
        deck = float(pp[2])
        self.down_ref = min(deck + TOUCH_PRESS_M, self.down_ref + cfg.descent_mps * self._cycle_dt)
        v_down = cfg.descent_mps if self.down_ref < deck + TOUCH_PRESS_M else 0.0
        self._command(*meas[:4], tc.a_u, tc.alpha, tc.a_a, tc.a_b, self.down_ref, v_down)
        r = float(np.hypot(*(xp - p_u)))
        theta = math.atan2(xp[1] - p_u[1], xp[0] - p_u[0])
        self._record_rerun(
            t,
            pa,
            pb,
            pp,
            p_u,
            math.nan,
            math.nan,
            tc.S_xi,
            r,
            theta,
            math.nan,
            tc.e_xi,
            tc.a_u,
            tc.a_a,
            tc.a_b,
        )
        self.terminal_info["max_range_m"] = max(self.terminal_info.get("max_range_m", 0.0), r)
        height = min(deck - float(pa[2]), deck - float(pb[2]))
        on_ground = all(link.landed_state == ON_GROUND for link in self.links)
        if on_ground or height < 0.02:
            self.terminal_info.update(
                touchdown_t_s=t,
                touchdown_range_m=r,
                touchdown_v_rel_mps=float(np.hypot(*(xvp - v_u))),
                touchdown_link_error_deg=math.degrees(tc.e_xi),
                touchdown_link_length_m=length,
            )
            ok = r < TOUCHDOWN_TOL_M
            self.gate.setdefault("checks", {})["touchdown_range"] = ok
            self.gate["delivered"] = bool(self.gate.get("delivered")) and ok
            self._goto("LAND", f"on the deck (range {r:.3f} m, height {height:.2f} m): disarming")
            self._land_started = self.now_s()

    def _deliver(
        self,
        t: float,
        meas: tuple[np.ndarray, ...],
        xp: np.ndarray,
        xvp: np.ndarray,
        guid: dict[str, float],
    ) -> None:
        """The terminal gate: judge the delivery (measured states; LOS from the guidance)."""
        case, cfg = self.case, self.cfg
        xa, _xva, xb, _xvb, p_u, v_u = meas
        r, theta, r_dot, _ = (float(x) for x in relative_state(*p_u, *v_u, *xp, *xvp))
        v_rel = float(np.hypot(*(xvp - v_u)))
        ref_dir = case.theta_d if case.kind == "stationary" else math.atan2(xvp[1], xvp[0])
        # landing angle of the guided formation (in track/reference mode the reference the
        # vehicles track; at ~0.1 m/s a measured heading is the autopilot's tracking noise)
        g_vu = guid["v_u"]
        angle_err = math.degrees(float(wrap(math.atan2(g_vu[1], g_vu[0]) - ref_dir)))
        heading_err = math.degrees(float(wrap(math.atan2(v_u[1], v_u[0]) - ref_dir)))
        xi = math.atan2(xa[1] - xb[1], xa[0] - xb[0])
        link_err = math.degrees(float(wrap(xi - case.link.xi_d)))
        los_err = math.degrees(guid["rho"]) if case.kind == "stationary" else None
        checks = {
            "soft": v_rel < case.sim.soft_speed,
            "landing_angle": abs(angle_err) < ANGLE_TOL_DEG,
            "link": abs(link_err) < ANGLE_TOL_DEG,
            "los": los_err is None or abs(los_err) < cfg.los_terminal_deg,
        }
        self.gate = {
            "t_s": t,
            "r_m": r,
            "v_rel_mps": v_rel,
            "touchdown_speed_mps": -r_dot,
            "los_error_deg": los_err,
            "los_error_measured_deg": math.degrees(float(wrap(theta - case.theta_d)))
            if case.kind == "stationary"
            else None,
            "landing_angle_error_deg": angle_err,
            "heading_error_measured_deg": heading_err,
            "tracking_error_m": self.reference.tracking_error(xa, xb)
            if self.reference is not None
            else None,
            "link_error_deg": link_err,
            "guidance_r_m": guid["r"],
            "checks": checks,
            "delivered": all(checks.values()),
        }
        bad = [k for k, ok in checks.items() if not ok]
        self._goto(
            "TERMINAL",
            f"delivered at t = {t:.2f} s: r = {r:.4f} m, v_rel = {v_rel:.3f} m/s, "
            f"angle error {angle_err:.2f} deg, link error {link_err:.2f} deg"
            + (f" (OUTSIDE tolerance: {', '.join(bad)})" if bad else ""),
        )
        if cfg.end == "hold":
            raise _EndHold("delivered; holding as asked")

    def _command(
        self,
        xa: np.ndarray,
        xva: np.ndarray,
        xb: np.ndarray,
        xvb: np.ndarray,
        a_u: np.ndarray,
        alpha: float,
        a_a: np.ndarray,
        a_b: np.ndarray,
        down: float,
        v_down: float,
    ) -> None:
        assert self.frame is not None
        f = self.frame
        # the last word on limits before anything is sent: no UAV beyond a_max, U and the
        # link inside their envelope (the guidance's speed limiter can ask more than a_max
        # when a real vehicle's measured speed is already above the limit)
        env, a_max = self.guidance.plan.envelope, self.case.limits.a_max
        a_u, c_u = _clamp(a_u, env.a_u_max)
        alpha_c = float(np.clip(alpha, -env.alpha_max, env.alpha_max))
        a_a, c_a = _clamp(a_a, a_max)
        a_b, c_b = _clamp(a_b, a_max)
        if c_u or c_a or c_b or alpha_c != alpha:
            self.terminal_info["clamped_cycles"] = self.terminal_info.get("clamped_cycles", 0) + 1
        alpha = alpha_c
        if self.cfg.setpoint_mode == "accel":
            self._send_pair(
                sp.accel_with_altitude(f, self.a.origin, a_a, down),
                sp.accel_with_altitude(f, self.b.origin, a_b, down),
            )
            return
        ref = self._reference(xa, xva, xb, xvb)
        ref.advance(a_u, alpha, self._cycle_dt)
        ra, rb = ref.uavs(a_u, alpha)
        self._send_pair(
            sp.track(f, self.a.origin, ra.pos, ra.vel, ra.acc, down, v_down),
            sp.track(f, self.b.origin, rb.pos, rb.vel, rb.acc, down, v_down),
        )

    def _reference(
        self, xa: np.ndarray, xva: np.ndarray, xb: np.ndarray, xvb: np.ndarray
    ) -> FormationReference:
        """The formation reference, anchored (again) at the measured UAVs when off."""
        ref, case = self.reference, self.case
        if ref is not None and ref.tracking_error(xa, xb) <= self.cfg.reanchor_m:
            return ref
        if ref is not None:
            err = ref.tracking_error(xa, xb)
            self.terminal_info["reanchors"] = self.terminal_info.get("reanchors", 0) + 1
            self._event(f"track reference re-anchored (tracking error {err:.2f} m)", "WARN")
        self.reference = FormationReference.from_uavs(
            xa, xva, xb, xvb, case.link.L, case.link.sigma
        )
        return self.reference

    def _land_cycle(self, pa: np.ndarray, pb: np.ndarray, pp: np.ndarray, vp: np.ndarray) -> None:
        if all(not link.armed for link in self.links):
            self._goto("DONE", "both disarmed on the deck")
            return
        assert self.frame is not None
        for link, p in ((self.a, pa), (self.b, pb)):
            if link.armed:  # keep it pressed onto the deck while the disarm is acknowledged
                target = np.array([p[0], p[1], float(pp[2]) + TOUCH_PRESS_M])
                link.send_setpoint(
                    sp.position(self.frame, link.origin, target), link.last_t_boot_ms
                )
                if self.now_ms() % 100 < 10:
                    link.send_command(400, (0.0,))
        if self.now_s() - self._land_started > 30.0:
            raise SafetyStop("land: not disarmed within 30 s")

    # ------------------------------------------------------------------ recording

    def _record_guidance(
        self,
        t: float,
        xa: np.ndarray,
        xva: np.ndarray,
        xb: np.ndarray,
        xvb: np.ndarray,
        xp: np.ndarray,
        xvp: np.ndarray,
        p_u: np.ndarray,
        v_u: np.ndarray,
        d: Any,
    ) -> None:
        row = {
            "t": t,
            "x_u": p_u[0],
            "y_u": p_u[1],
            "vx_u": v_u[0],
            "vy_u": v_u[1],
            "x_a": xa[0],
            "y_a": xa[1],
            "vx_a": xva[0],
            "vy_a": xva[1],
            "x_b": xb[0],
            "y_b": xb[1],
            "vx_b": xvb[0],
            "vy_b": xvb[1],
            "x_p": xp[0],
            "y_p": xp[1],
            "vx_p": xvp[0],
            "vy_p": xvp[1],
            "link_m": float(np.hypot(*(xa - xb))),
        }
        xi = math.atan2(xa[1] - xb[1], xa[0] - xb[0])
        dv = xva - xvb
        row["xi"] = xi
        row["omega"] = (math.cos(xi) * dv[1] - math.sin(xi) * dv[0]) / max(row["link_m"], 1e-9)
        for k in (
            "r",
            "theta",
            "r_dot",
            "theta_dot",
            "rho",
            "S1",
            "S_los",
            "S_xi",
            "e_xi",
            "a_ux",
            "a_uy",
            "a_ux_cmd",
            "a_uy_cmd",
            "alpha",
            "lim_radial",
            "lim_tangential",
            "lim_speed",
            "lim_alpha",
            "lim_omega",
        ):
            row[k] = float(getattr(d, k))
        row["a_ax"], row["a_ay"] = float(d.a_a[0]), float(d.a_a[1])
        row["a_bx"], row["a_by"] = float(d.a_b[0]), float(d.a_b[1])
        for k, v in row.items():
            self.series.setdefault(k, []).append(float(v))

    def _record_rerun(
        self,
        t: float,
        pa: np.ndarray,
        pb: np.ndarray,
        pp: np.ndarray,
        p_u: np.ndarray,
        s1: float,
        s_los: float,
        s_xi: float,
        r: float,
        theta: float,
        rho: float,
        e_xi: float,
        a_u: np.ndarray,
        a_a: np.ndarray,
        a_b: np.ndarray,
    ) -> None:
        if self.rec is None:
            return
        u3 = np.array([p_u[0], p_u[1], 0.5 * (pa[2] + pb[2])])
        length = float(np.hypot(*(pa[:2] - pb[:2])))
        self.rec.cycle(
            t,
            {"A": pa, "B": pb, "U": u3, "P": pp},
            {
                "S1": float(s1),
                "S_los": float(s_los),
                "S_xi": float(s_xi),
                "r": r,
                "theta_deg": math.degrees(theta),
                "rho_deg": math.degrees(float(rho)),
                "e_xi_deg": math.degrees(float(e_xi)),
                "link_error_m": length - self.case.link.L,
                "alt_m": -float(u3[2]),
            },
            {"a_U": a_u, "a_A": a_a, "a_B": a_b},
        )

    # ------------------------------------------------------------------ hold and finish

    def _hold(self, reason: str, fault: bool = True) -> None:
        """Zero-velocity setpoints now, then Hold; confirmed from the heartbeat."""
        armed_before = any(link.armed for link in self.links)
        t_detect = self.now_s()
        for link in self.links:
            with contextlib.suppress(OSError):
                link.send_setpoint(sp.hold(), link.last_t_boot_ms)
        self.safety = {
            "reason": reason,
            "state": self.state,
            "t_detect_s": t_detect,
            "t_engage_s": self.t_engage_s,
            "hold_sent_s": self.now_s(),
        }
        was = self.state
        self._goto("HOLD", reason)
        if not armed_before and was in ("CONNECT", "PREFLIGHT"):
            self.state = "ABORTED"
            return
        self.standing = (sp.hold, sp.hold)
        confirmed = {link.name: False for link in self.links}
        deadline = time.monotonic() + 3.0
        for link in self.links:
            link.request_hold()
        last_req = time.monotonic()
        while time.monotonic() < deadline and not all(confirmed.values()):
            with contextlib.suppress(OSError):
                self._stream()
            for link in self.links:
                confirmed[link.name] = (
                    link.mode is not None and link.mode[0] == 4
                ) or not link.armed
            if time.monotonic() - last_req > 0.5:
                for link in self.links:
                    if not confirmed[link.name]:
                        link.request_hold()
                last_req = time.monotonic()
            wait_readable(list(self.links), 0.01)
        self.standing = None
        self.safety["hold_confirmed"] = confirmed
        self.safety["modes_after"] = {link.name: mode_name(link.mode) for link in self.links}
        self._event(
            "hold: "
            + ", ".join(
                f"{k} {'confirmed' if v else 'NOT confirmed'}" for k, v in confirmed.items()
            ),
            "WARN",
        )
        self.state = "HOLD" if not fault else "ABORTED"

    def _finish(self, reason: str, delivered: bool) -> dict[str, Any]:
        from bridge.outputs import write_json, write_series
        from guidance.flight_summary import summarize

        series = {k: np.asarray(v) for k, v in self.series.items()}
        outcome = "landed" if self.gate else ("aborted" if self.safety else "incomplete")
        summary = summarize(self.case, series, bool(self.gate), outcome, self.cfg.dt)
        if self.gate:
            summary.update(
                {
                    "r_final_m": self.gate["r_m"],
                    "v_rel_final_mps": self.gate["v_rel_mps"],
                    "touchdown_speed_mps": self.gate["touchdown_speed_mps"],
                    "landing_angle_error_deg": self.gate["landing_angle_error_deg"],
                    "los_error_deg": self.gate["los_error_deg"],
                    "link_error_deg": self.gate["link_error_deg"],
                    "t_land_s": self.gate["t_s"],
                    "gate": self.gate,
                    "soft": self.gate["v_rel_mps"] < self.case.sim.soft_speed,
                }
            )
        link_len = series.get("link_m")
        summary.update(
            {
                "delivered": bool(delivered),
                "final_state": self.state,
                "reason": reason,
                "setpoint_mode": self.cfg.setpoint_mode,
                "lockstep": self.cfg.lockstep,
                "rate_hz": self.cfg.rate_hz,
                "setpoint_rate_hz": self.cfg.setpoint_rate_hz,
                "terminal": self.terminal_info,
                "safety": self.safety,
                "link_length_max_error_m": float(np.max(np.abs(link_len - self.case.link.L)))
                if link_len is not None and link_len.size
                else None,
                "timing": {
                    **_timing_stats(self.timing),
                    "stages": self.stages.stats(),
                    "loop": self.loop.as_dict(self.now_s()),
                    "trigger": {
                        "mode": "telemetry" if self._event_driven() else "tick",
                        "cycles": self.triggers,
                    },
                },
                "recorded_cycles": self.rec.cycles if self.rec is not None else 0,
                "vehicle_params": self.params_read,
                "signing": {link.name: link.signing_counts() for link in self.links},
                "rx_dropped": {link.name: link.bad_count for link in self.links},
                "rx_stale": {link.name: link.stale_count for link in self.links},
                "rx_implausible": {link.name: dict(link.implausible) for link in self.links},
                "platform_feed": self.feed.counts(),
                "links": {link.name: link.link_stats() for link in self.links},
                "streams": self.streams,
                "events": self.events,
            }
        )
        self._tlog.close()
        self._elog.close()
        write_json(self.out / "summary.json", summary)
        if series:
            write_series(self.out / "series.npz", series)
        if self.rec is not None:
            self.rec.close()
        return summary


def _why(link: AutopilotLink) -> str:
    """The signing refusals behind a link failure, when there are any."""
    c = link.signing_counts()
    if c is None:
        return ""
    problem = link.signing_problem()
    refused = c["refused_unsigned"] + c["refused_bad_signature"] + c["refused_replay"]
    if problem is None and refused == 0:
        return ""
    return f" [signing: {problem or ''}{'; ' if problem else ''}{refused} frame(s) refused: {c}]"


class _EndHold(SafetyStop):
    """Not a fault: the mission ends in Hold because the user asked."""


def _clamp(a: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """`a` scaled into the norm `limit`; and whether it had to be."""
    a = np.asarray(a, dtype=float)
    n = float(np.hypot(a[0], a[1]))
    if n <= limit:
        return a, False
    return a * (limit / n), True


def _timing_stats(timing: dict[str, list[float]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in timing.items():
        if not v:
            continue
        a = np.asarray(v)
        out[k] = {
            "mean": float(np.mean(a)),
            "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)),
            "max": float(np.max(a)),
            "n": int(a.size),
        }
    return out
