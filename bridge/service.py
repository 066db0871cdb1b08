"""The guidance service: one mission, sequenced by a small state machine, safety always on.

    CONNECT -> PREFLIGHT -> ARM -> TAKEOFF -> GUIDANCE -> TERMINAL -> LAND -> DONE
                                   (any flying state) --safety--> HOLD -> ABORTED

This module does the I/O and the sequencing only; the parts are pure and tested apart:
the states and transitions (`bridge.states`, every transition with its named condition),
the guidance cycle from measured states to setpoints (`bridge.cycle`), the safety
triggers (`bridge.safety`), the terminal phase: gate, descent, touchdown
(`bridge.terminal`), the configuration (`bridge.mission_config`).

CONNECT: a heartbeat from both (PX4 autopilot, component 1), their origins
(GPS_GLOBAL_ORIGIN, else HOME_POSITION), telemetry rates. PREFLIGHT: both report
position, |A-B| within tolerance of L, the platform fresh and finite, the vehicle limits
(MPC_XY_VEL_MAX, MPC_ACC_HOR_MAX, MPC_TILTMAX_AIR) not below the mission's, the offboard
loss behaviour (COM_OF_LOSS_T, COM_OBL_RC_ACT) stated (or set to Hold). ARM: position
setpoints stream, both switch to OFFBOARD, both arm. TAKEOFF: one shared climb profile
so both reach the mission altitude together. GUIDANCE: each cycle the paper's guidance
on the measured states. TERMINAL: once delivered (range, relative speed, LOS error inside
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

Over 500 lines because the I/O of one mission is one sequence (connect, preflight, arm,
take off, fly, hold, finish) that reads best in one place; each step's computation lives
in the pure modules above.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numpy as np

from bridge import safety
from bridge import setpoints as sp
from bridge import states as st
from bridge.cycle import Formation, GuidanceCycle, Measured, engagement
from bridge.frames import CommonFrame
from bridge.links import (
    OFFBOARD,
    ON_GROUND,
    AutopilotLink,
    GnssFix,
    Result,
    Setpoint,
    configure_streams,
    discover,
    mode_name,
    wait_readable,
)
from bridge.loop_timing import LoopClock, StageTimer
from bridge.mission_config import TRIGGERS, MissionConfig
from bridge.platform import PlatformFeed, SimClock, finite_state
from bridge.recorder import Recorder
from bridge.safety import EndHold, GateHold, SafetyStop
from bridge.terminal import (
    DECK_MARGIN_M,
    FLARE_LEAD_M,
    LAND_MPS,
    SETTLE_MAX_S,
    contact,
    deck_hold_target,
    delivery_text,
    gated_step,
    judge_delivery,
    landing_reason,
    press_target,
)
from guidance.baro import BaroCorrection
from guidance.controller import Guidance
from guidance.envelope import EnvelopeError, VehicleCapability, check_mission, fit_limits
from guidance.gate import (
    DESCEND,
    GIVE_UP,
    ApproachWindow,
    ContactWatch,
    GateSmoother,
    TerminalGate,
    evaluate,
    on_deck_position,
)
from guidance.gnss import GnssCorrection, at_time_recent
from guidance.latency import (
    ClockSync,
    horizon_problem,
    platform_at_sample,
    predict,
    predict_platform,
)
from guidance.rehearsal import Rehearsal, rehearse

__all__ = ["Mission", "MissionConfig", "Outcome", "SafetyStop"]

TAKEOFF_SETTLE_S = 3.0
REALTIME_CLOCK_S = 0.5  # real time: the engagement repeated this often to the platform
# TIMESYNC on a radio ("minimal" streams): twice a second took two PX4 through one 57,600
# baud link from 89 to 90.1 % (measured); once a second, the 16-answer fit spans 16 s
RADIO_TIMESYNC_PERIOD_S = 1.0  # at the mission altitude this long: guidance starts
LAND_PUSH_MPS = 1.0  # descent-rate feed-forward while pressed onto the deck (land detector)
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


GNSS_HZ = 10.0  # GPS_RAW_INT rate for the GNSS correction
GNSS_RADIO_HZ = 2.0  # the same over a real radio (minimal streams)
BARO_HZ = 50.0  # ALTITUDE (the barometer) for guidance.baro; PX4 SIH's baro runs at 50 Hz
# the same over a real radio (minimal streams): 2 x 88 bytes/s, and the correction's
# filters stretched to match (a 5 s slope, 2-3 s low-passes; EKF2's wander is ~30 s)
BARO_RADIO_HZ = 1.0
RADIO_BARO = {"window_s": 5.0, "tau_s": 2.0, "tau_v_s": 3.0, "min_rest": 3}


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


T = TypeVar("T")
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
        for link in self.links:  # the clock relation as configured (guidance.latency)
            link.sync = ClockSync(cfg.timesync_window)
        self.feed, self.out, self.rec, self.clock_pub = feed, out, recorder, clock_pub
        self._print = log
        self.machine = st.StateMachine(self._event)
        self.cycle = GuidanceCycle(cfg)
        self.frame: CommonFrame | None = None
        self.stop = _Stop()
        self.events: list[dict[str, Any]] = []
        self.series: dict[str, list[float]] = {}
        self.timing: dict[str, list[float]] = {
            "compute_s": [], "latency_s": [], "jitter_s": [], "start_delay_s": [],
        }  # fmt: skip
        self.stages = StageTimer()
        self.loop = LoopClock()
        self.triggers = dict.fromkeys(TRIGGERS, 0)
        self._used_ms: dict[str, int] = {}  # t_boot_ms of each vehicle's sample last used
        self._last_cycle_wall: float | None = None
        self._clock_sent_us, self._engage_sent = -1, -1
        self.safety: dict[str, Any] = {}
        self.t_engage_s: float | None = None
        self._engage_platform_us: int | None = None  # the engagement on the platform's clock
        self.last_cycle_ms = -1
        self.standing: tuple[Any, Any] | None = None  # setpoint builders while waiting
        self._last_stream = 0.0
        self.down_ref = 0.0
        self._downs: dict[str, float] = {}  # each vehicle's altitude reference (terminal)
        self.deck_down = 0.0
        self.gate: dict[str, Any] = {}
        self.terminal_info: dict[str, Any] = self.cycle.info
        self.tgate = TerminalGate(cfg.max_attempts, cfg.gate_budget_s)
        self.touchdown: dict[str, Any] | None = None
        # each vehicle's contact with the deck (guidance.gate.ContactWatch), the raw
        # formation at the first contact and where each touched (the press targets)
        self.contacts = {link.name: ContactWatch() for link in self.links}
        self._first_contact: Formation | None = None
        self._touched_at: dict[str, np.ndarray] = {}
        self._deck_at_touch: dict[str, np.ndarray] = {}  # the platform's position then
        # the landing after it: each vehicle's settle watch, descent reference, press point
        self._settled: dict[str, ContactWatch] = {}
        self._land_ref: dict[str, float] = {}
        self._pressed: dict[str, np.ndarray] = {}
        self._approach: tuple[float | None, float | None] = (None, None)  # at delivery (deg)
        # a stationary platform's final approach, judged over its last 3 m where the
        # states are GNSS estimates (at delivery range their heading and LOS are noise);
        # with exact states (the emulator) the guided formation's at delivery
        self._approach_window = ApproachWindow()
        self._gate_limits = cfg.gate_limits
        self._smoother = GateSmoother()
        self.terminal_hist: dict[str, list[float]] = {}
        # latency compensation: this cycle's ages and horizons, their history (summary),
        # the raw (unpredicted) samples
        self.ages: dict[str, float] = {}
        self.horizons: dict[str, float] = {}
        self.latency_hist: dict[str, list[float]] = {}
        self._raw: tuple[np.ndarray, ...] | None = None
        self._platform_msg: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_timesync = -math.inf
        self._lat_used: dict[str, tuple[float, float]] = {}  # (offset, one-way) flown on
        # line-buffered: every record is on disk as it is written (a SIGKILL loses nothing)
        # flushed at the end of every cycle and wait tick: whole lines on disk at a crash,
        # one write per cycle instead of one per message
        self._tlog: TextIO = open(out / "telemetry.jsonl", "w", encoding="utf-8", buffering=1 << 20)  # noqa: SIM115
        self._elog: TextIO = open(out / "events.jsonl", "w", encoding="utf-8", buffering=1)  # noqa: SIM115
        self._tlog_n = 0
        self._tlog_pending: list[tuple[str, float, Any]] = []  # (vehicle, t_rx, message)
        self.params_read: dict[str, float | None] = {}
        self.streams: dict[str, dict[str, str]] = {}
        self._last_pair_s = -math.inf
        self._t_sent: float | None = None  # monotonic time of this cycle's setpoint pair
        self._held_pair: tuple[Any, Any] | None = None
        self._sampled: dict[str, Any] = {}  # lockstep radio: the sample in use per vehicle
        self._takeoff_xy: tuple[np.ndarray, np.ndarray] | None = None
        self._at_altitude_s: float | None = None
        self._land_started = 0.0
        self._lockstep_missed = False
        self._cycle_dt = cfg.dt  # time the current cycle covers (lockstep: steps x dt)
        # each vehicle's estimate corrected by its GNSS fixes (guidance.gnss); the envelope
        # the mission was fitted into (guidance.envelope)
        self.gnss = {link.name: GnssCorrection() for link in self.links}
        self._gnss_on = cfg.gnss_correction != "off" and not cfg.lockstep
        # each vehicle's vertical estimate corrected by its barometer (guidance.baro),
        # calibrated while the vehicles stand on the ground before the arming
        radio = RADIO_BARO if cfg.streams == "minimal" else {}
        self.baro = {link.name: BaroCorrection(**radio) for link in self.links}
        self._baro_on = cfg.baro_correction != "off"
        self._baro_rest = True
        self._baro_used: dict[str, float] = {link.name: -math.inf for link in self.links}
        self._baro_fix: dict[str, float] = {link.name: -math.inf for link in self.links}
        self._emulator = False  # the vehicles answered SIM_KDV (the project's emulator)
        self.envelope_fit: dict[str, Any] = {}
        self.rehearsal: Rehearsal | None = None  # the mission flown first in the reference sim
        for link in self.links:
            link.on_message = self._telemetry
            link.clock_ns = self.clock_ns
            if cfg.lockstep:  # a verb's timeout in the world's time (AutopilotLink._wait)
                link.wait_clock_s = self.now_s
        feed.rules = cfg.feed_rules
        if cfg.lockstep:  # sim-clock stamps are judged against the mission clock
            feed.sim_now_us = self.platform_now_us

    @property
    def state(self) -> str:
        return self.machine.state

    @property
    def guidance(self) -> Guidance:
        return self.cycle.guidance

    # ------------------------------------------------------------------ logging

    def _telemetry(self, name: str, msg: Any) -> None:
        """Kept for the telemetry log, written at the cycle's end (`_flush_tlog`): the
        encoding is off the path from the vehicles' positions to the setpoints."""
        if msg.get_type() in ("ATTITUDE", "ALTITUDE", "TIMESYNC", "SYS_STATUS"):
            return
        self._tlog_pending.append((name, time.monotonic(), msg))

    def _flush_tlog(self) -> None:
        """The kept messages as JSON lines, whole lines on disk (a crash loses none)."""
        pending, self._tlog_pending = self._tlog_pending, []
        for name, t_rx, msg in pending:
            d = msg.to_dict()
            d["vehicle"], d["t_rx"] = name, t_rx
            self._tlog.write(json.dumps(d, default=str) + "\n")
        self._tlog_n += len(pending)
        self._tlog.flush()

    def _event(self, text: str, level: str = "INFO") -> None:
        t = self.now_s()
        te = t - self.t_engage_s if self.t_engage_s is not None else t
        self.events.append({"t_s": t, "state": self.state, "text": text, "level": level})
        if not self._elog.closed:
            self._elog.write(json.dumps(self.events[-1]) + "\n")
        self._print(f"[{t:9.3f}] {self.state:<9} {text}")
        if self.rec is not None:
            self.rec.event(te, f"{self.state}: {text}", level)

    def _goto(self, state: str, condition: str, why: str) -> None:
        self.machine.goto(state, condition, why)

    def _notes(self) -> None:
        """Log what the pure cycle noted (re-anchors)."""
        for text, level in self.cycle.drain():
            self._event(text, level)

    # ------------------------------------------------------------------ clocks

    def now_s(self) -> float:
        if self.cfg.lockstep:
            return max(link.last_t_boot_ms for link in self.links) * 1e-3
        return time.monotonic()

    def now_ms(self) -> int:
        return max(link.last_t_boot_ms for link in self.links)

    def clock_ns(self) -> int:
        """The bridge's clock for TIMESYNC: the mission clock in lockstep (the newest
        vehicle time we have seen; it lags the world by the downlink), else monotonic."""
        if self.cfg.lockstep:
            return self.now_ms() * 1_000_000
        return time.monotonic_ns()

    def _timesync(self) -> None:
        """A TIMESYNC request to each vehicle every `timesync_period_s` (bridge clock)."""
        now = self.clock_ns() * 1e-9
        period = self.cfg.timesync_period_s
        if self.cfg.streams == "minimal":  # a radio: once a second fits 57,600 baud
            period = max(period, RADIO_TIMESYNC_PERIOD_S)
        if now - self._last_timesync < period:
            return
        self._last_timesync = now
        for link in self.links:
            with contextlib.suppress(OSError):
                link.send_timesync()

    def _update_latency(self, platform_age_s: float | None = None) -> None:
        """This cycle's age of every state and its prediction horizon (guidance.latency).

        A vehicle sample's age is the vehicle's clock now (ours + the TIMESYNC offset)
        minus its time_boot_ms; the platform's is its clock now minus its stamp (in
        lockstep the platform runs on the vehicles' clock, one world). The setpoint
        computed now acts one uplink (rtt / 2) later: each state is predicted by its
        age + that. Without a TIMESYNC answer yet (or compensation off) both vehicles are
        brought to the newer sample's instant (lockstep: the newest vehicle time; real
        time: each stamp through its vehicle's clock offset, `sample_time_s`), no uplink."""
        ages, ups, offsets = {}, [], []
        t_sample = [link.sample_time_s() for link in self.links]
        newest = max((t for t in t_sample if t is not None), default=0.0)
        for link in self.links:
            est = link.sync.estimate(self.clock_ns()) if self.cfg.latency_compensation else None
            if est is None or link.kin is None:
                if self.cfg.lockstep:
                    ages[link.name] = self.telemetry_age(link)
                else:  # brought to the newer sample's instant (stamps through clock offsets)
                    t_s = link.sample_time_s()
                    ages[link.name] = max(newest - t_s, 0.0) if t_s is not None else 0.0
                continue
            offset, one_way = est.offset_s, est.one_way_s
            if self.cfg.lockstep:
                # one step of quantization: a request is answered within the step it
                # arrives in, the answer comes with that step's or the next one's
                # sample, so a clean link measures rtt 0 or dt (offset 0 or -dt/2);
                # the world is never behind the newest sample we hold
                q = self.cfg.dt
                offset, one_way = max(0.0, offset), max(0.0, 0.5 * (est.rtt_s - q))
            self._lat_used[link.name] = (offset, one_way)
            now_v = self.clock_ns() * 1e-9 + offset
            ages[link.name] = max(0.0, now_v - link.kin.t_boot_ms * 1e-3)
            ups.append(one_way)
            offsets.append(offset)
        up = sum(ups) / len(ups) if ups else 0.0
        if platform_age_s is not None:
            extra = 0.0
            if self.cfg.lockstep and offsets:  # the world is ahead of our mission clock
                extra = max(0.0, sum(offsets) / len(offsets))
            ages["platform"] = (
                max(0.0, platform_age_s + extra) if self.cfg.latency_compensation else 0.0
            )
        self.ages = ages
        self.horizons = {k: v + up for k, v in ages.items()}
        self.horizons["uplink"] = up

    def _record_latency(self) -> None:
        for k, v in self.ages.items():
            self.latency_hist.setdefault(f"age_{k}_s", []).append(v)
        for k, v in self.horizons.items():
            self.latency_hist.setdefault(f"horizon_{k}_s", []).append(v)

    def latency_summary(self) -> dict[str, Any]:
        """The estimated one-way latencies (TIMESYNC) and the ages/horizons flown on."""
        out: dict[str, Any] = {"compensation": self.cfg.latency_compensation}
        for link in self.links:
            est = link.sync.estimate(self.clock_ns())
            used = self._lat_used.get(link.name, (None, None))
            out[link.name] = {
                "one_way_s": est.one_way_s if est else None,
                "rtt_s": est.rtt_s if est else None,
                "clock_offset_s": est.offset_s if est else None,
                "clock_skew": est.skew if est else None,  # vehicle s per our s, minus 1
                "exchanges": est.n if est else 0,
                # what the prediction used (lockstep: less one step of quantization)
                "clock_offset_used_s": used[0],
                "one_way_used_s": used[1],
                "rejected": link.sync.rejected,
            }
        out["stats"] = _timing_stats(self.latency_hist)
        return out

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
        self._update_gnss()  # no fix is skipped while a verb waits
        self._update_baro()
        self._flush_tlog()
        if all(link.sysid is not None for link in self.links):
            self._timesync()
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
            self._send(link, build())

    def _publish_clock(self, now_us: int, force: bool = False) -> None:
        """The mission clock and the engagement to the platform publisher: forward only
        (it may run one step ahead, see `_fly`; the platform's future tolerance covers
        that). In real time the clock is the UNIX time and only the engagement matters
        (`tandem platform --start-on-engage`): sent when it changes and every
        REALTIME_CLOCK_S for a publisher that joins late, not every cycle."""
        engage = self._engage_us()
        if self.clock_pub is None:
            return
        if not force and now_us <= self._clock_sent_us and engage == self._engage_sent:
            return
        if (
            not self.cfg.lockstep
            and not force
            and engage == self._engage_sent
            and now_us - self._clock_sent_us < REALTIME_CLOCK_S * 1e6
        ):
            return
        now_us = max(now_us, self._clock_sent_us)
        self.clock_pub.publish(now_us, engage)
        self._clock_sent_us, self._engage_sent = now_us, engage

    def _engage_us(self) -> int:
        """The engagement on the platform's clock (`platform_now_us`); -1 before it."""
        return -1 if self._engage_platform_us is None else self._engage_platform_us

    def _engaged(self) -> None:
        """The guidance starts now: its time origin, also on the platform's clock."""
        self.t_engage_s = self.now_s()
        self._engage_platform_us = self.platform_now_us()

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
            td = self.touchdown
            reason = landing_reason(td)
        except GateHold as exc:
            reason = str(exc)
            self._hold(reason, fault=False, condition="gate_gave_up")
        except EndHold as exc:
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
            if self._gnss_on:  # the raw fixes for guidance.gnss (also with "minimal")
                # 10 Hz, or 2 Hz with "minimal" streams: a 57,600 baud radio has no room for
                # 2 x 10 Hz of fixes beside the setpoints (docs/one-link.md)
                gnss_hz = GNSS_RADIO_HZ if self.cfg.streams == "minimal" else GNSS_HZ
                link.set_message_interval(24, gnss_hz, tick=self._stream)  # GPS_RAW_INT
            if self._baro_on:  # the barometer for guidance.baro (ALTITUDE)
                baro_hz = BARO_RADIO_HZ if self.cfg.streams == "minimal" else BARO_HZ
                link.set_message_interval(141, baro_hz, tick=self._stream)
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
            # every setpoint holds the heading the vehicle has now: with yaw ignored PX4
            # holds none, its heading and EKF2's heading estimate wander, and it tracks
            # in a rotated frame (docs/px4-calibration.md)
            if link.resolve_heading(2.0, tick=self._stream) is Result.SUCCESS:
                assert link.yaw_rad is not None
                link.hold_yaw_rad = link.yaw_rad
                self._event(f"{link.name}: holding heading {math.degrees(link.yaw_rad):.1f} deg")
            else:
                self._event(f"{link.name}: no ATTITUDE within 2 s: yaw left to the vehicle", "WARN")
        assert self.a.origin is not None and self.b.origin is not None
        self.frame = CommonFrame(self.a.origin)
        self.cycle.bind(self.frame, self.a.origin, self.b.origin)
        self._goto(st.PREFLIGHT, "connected", "both autopilots connected")

    def _positions(
        self, update: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_A, v_A, p_B, v_B) in the common NED frame (3-vectors), each predicted to the
        moment the setpoint computed from it acts (`_update_latency`: its age + the
        uplink; by its velocity). Beyond
        `max_horizon_s` nothing is extrapolated: the state is stale, a safety stop. With
        compensation off, in lockstep both are brought to the newest vehicle clock with
        their velocities (A's and B's samples can be of different steps). The raw
        samples stay in `_raw` (the touchdown is judged on them). `update` False: the GNSS
        and barometer corrections as they stand."""
        assert self.frame is not None
        if update:
            self._update_corrections()
        out, raw = [], []
        if not self.ages:
            self._update_latency()
        for link in self.links:
            if link.kin is None or link.origin is None:
                raise SafetyStop(f"{link.name}: no position")
            kin = self._sample(link)
            pn, pe, pd = self.frame.from_local(link.origin, kin.pos).tolist()
            vn, ve, vd = np.ravel(kin.vel).tolist()
            # guidance.gnss: the estimate's wander removed; guidance.baro: its vertical one
            pn, pe, vn, ve = self.gnss[link.name].corrected(pn, pe, vn, ve)
            baro = self.baro[link.name]
            pos = np.array((pn, pe, baro.down(pd)))
            vel = np.array((vn, ve, baro.down_rate(vd)))
            raw += [pos, vel]
            # velocity only: an acceleration estimated from successive velocity samples
            # (`guidance.latency.AccelEstimator`) amplifies their noise, and predicting A
            # and B with it broke a rigid link by 1.4 cm under load; over the horizons
            # flown (< 0.4 s) a few m/s^2 are a few cm
            h = self.horizons.get(link.name, 0.0)
            if h > self.cfg.max_horizon_s:
                why = horizon_problem(link.name, h, self.cfg.max_horizon_s)
                if self.state in st.FLYING:
                    raise SafetyStop(str(why))
                h = 0.0
            pos, vel = predict(pos, vel, None, h)
            out += [pos, vel]
        self._raw = tuple(raw)
        ga, gb = self.gnss[self.a.name], self.gnss[self.b.name]
        self.cycle.offsets = ((ga.offset, ga.vel_offset), (gb.offset, gb.vel_offset))
        return out[0], out[1], out[2], out[3]

    def _update_corrections(self) -> None:
        """The GNSS and barometer corrections (guidance.gnss, guidance.baro) brought up to
        the samples received: before the cycle's positions (0.3-1.3 ms per cycle on PX4
        SIH, most of it the barometer's fit). Moved after the send, a CI rehearsal's PX4
        flight broke the true link by 0.90 m at touchdown: not established why, so the
        order is back (docs/performance.md)."""
        self._update_gnss()
        self._update_baro()

    def _update_gnss(self) -> None:
        """Each new GNSS fix against the estimate at its time (guidance.gnss)."""
        if not self._gnss_on or self.frame is None:
            return
        delay = self.cfg.gnss_delay_s

        def at(fix: GnssFix) -> float:  # the instant the fix describes
            return fix.t_s - delay

        for link in self.links:
            hist, corr = link.kin_history, self.gnss[link.name]
            if link.origin is None or len(hist) < 2:
                continue
            after = -math.inf if corr.t_last is None else corr.t_last
            for fix in _since(link.gnss_fixes, after, at):  # not yet used, oldest first
                t = at(fix)
                est = at_time_recent(hist, t)  # from the newest end: t is recent
                if est is None:
                    continue
                est_pos = self.frame.from_local(link.origin, np.array([est[0], est[1], 0.0]))
                fix_pos = self.frame.from_global(fix.lat_deg, fix.lon_deg, 0.0)
                corr.update(t, est_pos[:2], est[2:4], fix_pos[:2], fix.vel_ne)

    def _update_baro(self) -> None:
        """Each new barometer sample against the estimate at its time (guidance.baro): at
        rest on the ground before the arming the calibration, after it the offsets; each
        new GNSS fix's altitude refines the ground under the barometer."""
        if not self._baro_on or self.frame is None:
            return
        for link in self.links:
            hist, corr = link.kin_history, self.baro[link.name]
            if link.origin is None or len(hist) < 2 or not link.baro:
                continue
            newest_fix = link.gnss_fixes[-1].t_s if link.gnss_fixes else -math.inf
            if (
                link.baro[-1][0] <= self._baro_used[link.name]
                and newest_fix <= self._baro_fix[link.name]
            ):
                continue  # nothing new (the hot path: called every cycle)
            for t, alt in _since(link.baro, self._baro_used[link.name], _sample_time):
                est = at_time_recent(hist, t)  # from the newest end: t is recent
                if est is None:
                    if t > hist[-1][0]:
                        break  # the estimate at its time has not come yet
                    self._baro_used[link.name] = t
                    continue
                self._baro_used[link.name] = t
                down = self.frame.down_from_local(link.origin, est[4])
                if self._baro_rest and not link.armed:
                    corr.rest(alt, down)
                elif not self._baro_rest:
                    corr.update(t, alt, down, float(est[5]))
            if self._baro_rest:
                continue
            # oldest first; each once the barometer is past it
            for fix in _since(link.gnss_fixes, self._baro_fix[link.name], _fix_time):
                if not math.isfinite(fix.alt_m):
                    continue
                if corr.t_last is None or fix.t_s > corr.t_last:
                    break
                self._baro_fix[link.name] = fix.t_s
                corr.fix(fix.t_s, self.frame.down_of(fix.alt_m))

    def _send(self, link: AutopilotLink, s: Setpoint) -> bool:
        """A setpoint in true (corrected) terms -> the vehicle's own estimate: its down and
        down rate moved by the barometer's offsets (guidance.baro; the horizontal offsets
        are in the setpoint already, `_veh` and the cycle's `offsets`)."""
        b = self.baro[link.name]
        if b.offset or b.vel_offset:
            pos, vel = s.pos.copy(), s.vel.copy()
            pos[2] += b.offset
            vel[2] += b.vel_offset
            s = Setpoint(s.type_mask, pos, vel, s.acc, s.yaw, s.yaw_rate)
        return link.send_setpoint(s, link.last_t_boot_ms)

    def _veh(self, link: AutopilotLink, pos: Any) -> np.ndarray:
        """A corrected (true) common-frame position -> where the vehicle's estimate must go."""
        p = np.array(pos, dtype=float)
        p[:2] += self.gnss[link.name].offset
        return p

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
        latest = self.feed.latest
        if latest is None:
            raise SafetyStop("platform: no state received" + self.feed.drop_note())
        if not finite_state(latest):
            raise SafetyStop(f"platform: non-finite state (seq {latest.seq})")
        now_us = self.platform_now_us()  # one state and one instant for the whole cycle
        age_s = (now_us - latest.stamp_us) * 1e-6
        stale = safety.stale_platform(age_s, self.cfg.platform_timeout_s)
        if stale is not None:
            raise SafetyStop(stale + self.feed.drop_note())
        self._update_latency(age_s)
        pos = self.frame.from_local(latest.origin, latest.pos_ned)
        self._platform_msg = (pos, latest.vel_ned.copy(), latest.acc_ned.copy())
        if not self.cfg.latency_compensation:  # the feed's constant-acceleration fix
            fix = self.feed.fix(self.frame, now_us, state=latest)
            assert fix is not None
            return fix.pos, fix.vel, fix.acc
        h = self.horizons["platform"]
        why = horizon_problem("platform", h, self.cfg.max_horizon_s)
        if why is not None:
            raise SafetyStop(why + self.feed.drop_note())
        # from the message itself (not the feed's constant-acceleration fix), by the
        # platform's own maneuver model
        return predict_platform(pos, latest.vel_ned, latest.acc_ned, h)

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
        _raise(safety.stretched_link(length, case.link.L, cfg.link_tolerance_m, "preflight"))
        p_p, _, _ = self._platform()
        self.deck_down = float(p_p[2])
        self._event(
            f"|A-B| = {length:.3f} m (L = {case.link.L} m); platform at "
            f"N {p_p[0]:.2f} E {p_p[1]:.2f} D {p_p[2]:.2f}"
        )
        if cfg.check_params:
            self._check_limits()
        self._rehearse()
        # formation keeping (guidance.keeper): "auto" is on unless the vehicles are the
        # project's emulator (exact estimates; its rigid payload would only feel the force)
        self.cycle.keeper_on = cfg.keeper == "on" or (cfg.keeper == "auto" and not self._emulator)
        self._goto(st.ARM, "preflight_passed", "preflight passed")

    def _rehearse(self) -> None:
        """The mission flown first in the reference simulator at the limits the vehicles
        will fly (guidance.rehearsal); refused before the arming when it does not deliver
        well within its time-out. "auto": for vehicles whose parameters were read and are
        not the project's emulator (a flight on it is itself the rehearsal). The links are
        served meanwhile."""
        cfg = self.cfg
        known_real = cfg.check_params and not self._emulator
        if cfg.rehearsal == "off" or (cfg.rehearsal == "auto" and not known_real):
            return
        t_max = cfg.t_max_s if cfg.t_max_s is not None else self.case.sim.t_max
        box: dict[str, Any] = {}

        def work() -> None:
            try:
                box["result"] = rehearse(self.case, t_budget_s=t_max)
            except Exception as exc:  # reported below, never lost in the thread
                box["error"] = exc

        worker = threading.Thread(target=work, name="rehearsal", daemon=True)
        worker.start()
        while worker.is_alive():
            self._check_signal()
            self._stream()
            worker.join(0.02)
        if "error" in box:
            raise SafetyStop(f"preflight: rehearsal failed: {box['error']!r}")
        self.rehearsal = box["result"]
        why = self.rehearsal.refusal()
        if why is not None:
            raise SafetyStop(f"preflight: {why} (--rehearsal off flies it anyway)")
        self._event(self.rehearsal.text())

    def _drag(self, link: AutopilotLink) -> tuple[float, str]:
        """The vehicle's linear drag over mass (1/s) and where it came from.

        The project's emulator states it (SIM_KDV, per unit mass); PX4's SIH simulator
        has SIH_KDV (N s/m) and SIH_MASS (kg); a real vehicle has neither: 0, said so."""
        kdv = link.get_param("SIM_KDV", timeout=1.0, tick=self._stream)
        if kdv is not None:
            if self.cfg.gnss_correction == "auto":
                self._gnss_on = False  # the emulator: its estimate is its state
                self.gnss = {n: GnssCorrection() for n in self.gnss}
            if self.cfg.baro_correction == "auto":
                self._baro_on = False
                self.baro = {n: BaroCorrection() for n in self.baro}
            self._emulator = True
            return float(kdv), "SIM_KDV"
        kdv = link.get_param("SIH_KDV", timeout=1.0, tick=self._stream)
        if kdv is not None:
            mass = link.get_param("SIH_MASS", timeout=1.0, tick=self._stream)
            if mass is not None and mass > 0.0:
                return float(kdv) / float(mass), "SIH_KDV / SIH_MASS"
            return float(kdv), "SIH_KDV (SIH_MASS unread: 1 kg assumed)"
        return 0.0, "unknown (no SIM_KDV or SIH_KDV): no drag feed-forward, none in the envelope"

    def _fit_envelope(self, caps: list[VehicleCapability]) -> None:
        """Derate the mission's v_max, a_max into what the vehicles can fly, or refuse."""
        case = self.case
        margin = self.cfg.envelope_margin if max(c.drag_per_s for c in caps) > 0.0 else 1.0
        fit = fit_limits(case.limits, caps, margin)
        self.envelope_fit = fit.as_dict()
        for note in fit.notes:
            self._event(f"envelope: {note}", "WARN")
        if fit.derated:
            self.case = replace(case, limits=fit.limits)
            self.cycle.case = self.case
            self.cycle.guidance = Guidance(self.case, self.cfg.dt)
        env = self.case.envelope
        self._event(
            f"envelope: v_max {fit.limits.v_max:.3g} m/s, a_max {fit.limits.a_max:.3g} m/s^2 "
            f"(|v_U| <= {env.v_u_max:.3g} m/s, |a_U| <= {env.a_u_max:.3g} m/s^2; lateral "
            f"{fit.a_lateral:.3g} m/s^2, drag {fit.drag_per_s:.3g} /s)"
        )
        if case.kind == "maneuvering":
            try:
                check_mission(env, case.maneuver.speed_cap, case.a_p_max)
            except EnvelopeError as exc:
                raise SafetyStop(f"preflight: mission beyond the vehicles: {exc}") from None

    def _check_limits(self) -> None:
        lim = self.case.limits
        caps: list[VehicleCapability] = []
        for link in self.links:
            vals = {
                n: link.get_param(n, timeout=4.0, tick=self._stream)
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
            _raise(safety.vehicle_limits(link.name, lim.v_max, lim.a_max, v_max, a_hor, tilt))
            if self.cfg.set_failsafe_hold:
                res = link.set_param(
                    "COM_OBL_RC_ACT", 5, integer=True, timeout=4.0, tick=self._stream
                )
                if res is not Result.SUCCESS:
                    raise SafetyStop(
                        f"preflight: {link.name}: COM_OBL_RC_ACT = 5 not set ({res.value})"
                    )
                vals["COM_OBL_RC_ACT"] = 5.0
            drag, source = self._drag(link)
            self.params_read[f"{link.name}.drag_per_s"] = drag
            self._event(f"{link.name}: linear drag {drag:g} /s ({source})")
            caps.append(VehicleCapability(tilt, drag, v_max, a_hor, name=link.name))
            if link is self.a:
                self.cycle.keeper.drag_a = drag
            else:
                self.cycle.keeper.drag_b = drag
            act = int(vals["COM_OBL_RC_ACT"] or 0)
            self._event(
                f"{link.name}: on offboard link loss ({vals['COM_OF_LOSS_T']:g} s without "
                f"setpoints) PX4 switches to {OBL_ACTIONS.get(act, f'action {act}')} "
                f"(COM_OBL_RC_ACT = {act})"
            )
        self._fit_envelope(caps)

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
            target = self._veh(link, target)
            v_off = self.gnss[link.name].vel_offset.copy()
            return lambda: sp.position(frame, link.origin, target, 0.0, v_off)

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
        self._baro_close_rest()  # still disarmed on the ground until here
        for link in self.links:
            res = link.arm(tick=self._stream)
            if res is not Result.SUCCESS:
                raise SafetyStop(f"{link.name}: arming refused ({res.value})" + _why(link))
        self._goto(st.TAKEOFF, "armed", "both armed")

    def _baro_close_rest(self) -> None:
        """The vehicles stood on the ground until now: the barometer's calibration ends."""
        self._update_baro()
        self._baro_rest = False
        if not self._baro_on:
            return
        for link in self.links:
            b = self.baro[link.name]
            if b.calibrated:
                self._event(
                    f"{link.name}: barometer at rest, ground at D {b.ground_down:.2f} m "
                    "(the vertical estimate corrected by it: guidance.baro)"
                )
            else:
                self._event(f"{link.name}: no barometer at rest (ALTITUDE): vertical estimate kept")

    def _engage_airborne(self) -> None:
        """PIL: the vehicles start airborne in the scenario's state; engage now."""
        p_a, _, _, _ = self._positions()
        self.down_ref = float(p_a[2])
        for link in self.links:
            if link.mode != OFFBOARD or not link.armed:
                raise SafetyStop(f"{link.name}: not airborne in OFFBOARD ({mode_name(link.mode)})")
        self._goto(st.GUIDANCE, "airborne_start", "airborne start")
        self._engaged()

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
        # event-driven: the newest pair complete is enough, the rest of its datagram is
        # taken in after the send
        pair_in = self._fresh_pair if event else None
        while True:
            for link in self.links:
                link.poll(pair_in)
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

    def _start_delay(self, t_start: float) -> float | None:
        """The bridge's own part of an event-driven cycle's jitter: from the arrival of the
        sample that completed the pair (the newer one) to the cycle's start (s)."""
        rx = [link.kin.t_rx for link in self.links if link.kin is not None]
        return t_start - max(rx) if len(rx) == len(self.links) else None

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
        if self.state == st.TAKEOFF:
            self.down_ref = float(p_a[2])
        target_down = -cfg.altitude_m if not cfg.engage_airborne else self.down_ref
        event = self._event_driven()
        timer = self.stages
        while self.state != st.DONE:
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
            start_delay = None
            if event:  # the loop's own regularity: |period - dt|
                last = self._last_cycle_wall
                jitter = abs(t_cycle_wall - last - cfg.dt) if last is not None else 0.0
                start_delay = self._start_delay(t_cycle_wall)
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
                if cfg.lockstep:
                    self.feed.wait_for(
                        self._platform_min_stamp(), 0.05, self.t_engage_s is not None
                    )
            timer.lap("platform_wait")
            self._check_signal()
            self._check_links()
            self._timesync()
            pp, vp, ap = self._platform()  # first: this cycle's ages and horizons
            pa, va, pb, vb = self._positions()
            try:
                m = self._on_deck_measured(Measured(pa, va, pb, vb, pp, vp, ap))
                self._check_geometry(*self._on_deck(pa, pb, pp))
                timer.lap("state")
                if self.state == st.TAKEOFF:
                    self._takeoff_cycle(pa, pb, target_down, va, vb)
                elif self.state in st.GUIDED:
                    t0 = time.perf_counter()
                    self._t_sent = None
                    self._guided_cycle(m, target_down)
                    self.timing["compute_s"].append(time.perf_counter() - t0)
                    if self._t_sent is not None:  # from the newer position sample to the send
                        rx = max(link.kin.t_rx for link in self.links if link.kin is not None)
                        self.timing["latency_s"].append(self._t_sent - rx)
                    self.timing["jitter_s"].append(jitter)
                    if start_delay is not None:
                        self.timing["start_delay_s"].append(start_delay)
                    if self.t_engage_s is not None:
                        _raise(safety.timed_out(self.now_s() - self.t_engage_s, t_max))
                elif self.state == st.LAND:
                    self._land_cycle(pa, va, pb, vb)
            finally:  # this cycle's ages and horizons: records, kept after the send
                self._record_latency()
            self._flush_tlog()
            timer.lap("telemetry_log")
            if cfg.lockstep:  # the next step's clock now: its platform state comes back
                # while the emulator steps, not after (one round trip per cycle saved)
                self._publish_clock(self.platform_now_us() + round(cfg.dt * 1e6))

    def _check_links(self) -> None:
        timeout = self.cfg.telemetry_timeout_s
        for link in self.links:
            stale = safety.stale_telemetry(link.name, self.telemetry_age(link), timeout)
            if stale is not None:
                raise SafetyStop(stale + _why(link))
            assert link.kin is not None
            _raise(safety.non_finite_telemetry(link.name, link.kin.pos, link.kin.vel))
            if self.state in st.OFFBOARD_REQUIRED:
                _raise(safety.left_offboard(link.name, link.mode == OFFBOARD, mode_name(link.mode)))

    def _on_deck(
        self, pa: np.ndarray, pb: np.ndarray, pp: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A and B for the link and geofence checks: a vehicle in contact with the deck
        counts where it touched, carried with the deck (guidance.gate.on_deck_position)."""
        if self.state not in (st.TERMINAL, st.LAND):
            return pa, pb
        a, b = (
            on_deck_position(self._touched_at[n], self._deck_at_touch[n], pp)
            if n in self._touched_at
            else p
            for n, p in (("A", pa), ("B", pb))
        )
        return a, b

    def _on_deck_measured(self, m: Measured) -> Measured:
        """What the terminal phase flies and judges on: a vehicle already found on the deck
        counts where it touched, carried with the deck, at the deck's velocity (its
        estimate drifts while it stands: on PX4 SIH the gate read the drift of the first
        vehicle down as U's relative speed, 0.202 m/s, and sent both round again while
        the second was still descending). The touchdown itself is judged on raw samples."""
        if self.state != st.TERMINAL or not self._touched_at:
            return m
        (pa, va), (pb, vb) = (
            (on_deck_position(self._touched_at[n], self._deck_at_touch[n], m.pp), m.vp.copy())
            if n in self._touched_at
            else (p, v)
            for n, p, v in ((self.a.name, m.pa, m.va), (self.b.name, m.pb, m.vb))
        )
        return replace(m, pa=pa, va=va, pb=pb, vb=vb)

    def _check_geometry(self, pa: np.ndarray, pb: np.ndarray) -> None:
        cfg = self.cfg
        (xa, ya), (xb, yb) = pa[:2].tolist(), pb[:2].tolist()
        length = math.hypot(xa - xb, ya - yb)
        _raise(
            safety.stretched_link(length, self.case.link.L, cfg.link_tolerance_m, "link stretched")
        )
        for name, p in (("A", pa), ("B", pb)):
            _raise(safety.geofence(name, p, cfg.geofence_m, cfg.ceiling_m))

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
            if not self._send(link, s):
                raise SafetyStop(f"{link.name}: setpoint not finite, not sent")
        self._t_sent = time.monotonic()  # telemetry-to-setpoint ends here, not after logging

    def _takeoff_cycle(
        self,
        pa: np.ndarray,
        pb: np.ndarray,
        target_down: float,
        va: np.ndarray | None = None,
        vb: np.ndarray | None = None,
    ) -> None:
        assert self.frame is not None
        cfg = self.cfg
        self.down_ref = max(target_down, self.down_ref - cfg.climb_mps * self._cycle_dt)
        if self._takeoff_xy is None:
            self._takeoff_xy = (pa.copy(), pb.copy())
        ta, tb = self._takeoff_xy
        v_down = -cfg.climb_mps if self.down_ref > target_down else 0.0
        if self.cycle.keeper_on and cfg.setpoint_mode == "track":
            # the formation kept from the ground up (guidance.keeper)
            f = Formation.measured(Measured(pa, va, pb, vb, pa, va, va), self.case.link.sigma)
            self.cycle.t_now = self.now_s()
            self._send_pair(*self.cycle.hold_formation(f, self.down_ref, v_down, self._cycle_dt))
        else:
            ga, gb = self.gnss[self.a.name], self.gnss[self.b.name]
            self._send_pair(
                sp.position(
                    self.frame, self.a.origin, self._veh(self.a, [ta[0], ta[1], self.down_ref]),
                    v_down, ga.vel_offset,
                ),
                sp.position(
                    self.frame, self.b.origin, self._veh(self.b, [tb[0], tb[1], self.down_ref]),
                    v_down, gb.vel_offset,
                ),
            )  # fmt: skip
        # at the altitude and calm; PX4 SIH's EKF2 velocity estimates wander by 0.2-0.7
        # m/s at hover (measured), so "calm" is under 0.5 m/s, and after TAKEOFF_SETTLE_S at
        # the altitude the guidance starts whatever the estimates say
        ok = all(abs(p[2] - target_down) < 0.25 for p in (pa, pb))
        still = all(
            link.kin is not None and float(np.linalg.norm(link.kin.vel)) < 0.5
            for link in self.links
        )
        if self.down_ref > target_down or not ok:
            self._at_altitude_s = None
        elif self._at_altitude_s is None:
            self._at_altitude_s = self.now_s()
        settled = (
            self._at_altitude_s is not None
            and self.now_s() - self._at_altitude_s >= TAKEOFF_SETTLE_S
        )
        if self.down_ref <= target_down and ok and (still or settled):
            self._goto(st.GUIDANCE, "at_altitude", f"both at {-target_down:.1f} m")
            self._engaged()

    def _guided_cycle(self, m: Measured, target_down: float) -> None:
        """GUIDANCE and TERMINAL: the pure cycle's setpoints sent, its records kept."""
        assert self.t_engage_s is not None
        cfg, case, cycle = self.cfg, self.case, self.cycle
        t = self.now_s() - self.t_engage_s
        cycle.t_now = self.now_s()
        f = Formation.measured(m, case.link.sigma)
        g = cycle.guided(f)
        self._notes()
        if self.state == st.GUIDANCE:
            eng = engagement(g, case.theta_d)
            if case.kind == "stationary":
                self._approach_window.add(f.p_u, f.xp)
            if eng.r >= cfg.r_terminal:
                self.stages.lap("state")
                out = cycle.step(t, m, f, g, eng, target_down, self._cycle_dt)
                self._notes()
                self.stages.lap("guidance")  # and the setpoints built
                try:
                    self._send_pair(*out.setpoints)
                finally:  # the records after the send (CycleOut), kept if it refused
                    self.stages.lap("setpoints_sent")
                    for k, v in out.row.items():
                        self.series.setdefault(k, []).append(v)
                    self.stages.lap("series")
                self._draw(t, out.drawn)
                self.stages.lap("rerun")
                return
            # the guidance delivered: the gate's first judgement (reported), then this
            # same cycle flies the terminal phase, descending only while the gate allows
            # uncoupled vehicles (the keeper on) wander by centimetres about their references
            # and GNSS estimates by as much: the approach is judged over its last stretch
            windowed = self._gnss_on or self.cycle.keeper_on
            window = self._approach_window.judged(case.theta_d) if windowed else None
            self.gate = judge_delivery(
                case, cfg.los_terminal_deg, t, f, g, eng, cycle.reference, cfg.gate_angle_deg,
                window, cfg.approach_tol_deg,
            )  # fmt: skip
            self._gate_limits = cfg.approach_limits(window is not None)[2]
            self._approach = (self.gate["landing_angle_error_deg"], self.gate["los_error_deg"])
            self._goto(
                st.TERMINAL,
                "delivered",
                delivery_text(self.gate) + "; tracking the platform at the mission height",
            )
            # --end hold: the terminal phase tracks the platform until the gate clears the
            # descent (that is the delivery), then holds instead of descending
        out_t = gated_step(
            cycle, self.tgate, self._gate_limits, t, m, f, g, self.down_ref, target_down,
            self._cycle_dt, self.ages, self._approach,
            self._smoother if self._gnss_on else None,  # estimates: noisy quantities smoothed
            (self.contacts[self.a.name].in_contact, self.contacts[self.b.name].in_contact),
        )  # fmt: skip
        self.down_ref = out_t.down_ref
        self._downs = dict(zip((self.a.name, self.b.name), out_t.downs, strict=True))
        if out_t.decision.event:
            self._event(out_t.decision.event, out_t.decision.level)
        if out_t.decision.phase == DESCEND and out_t.decision.event:  # an attempt cleared:
            # the gate's entry verdict is what the delivery stands on (the first judgement
            # at delivery may have been before the link settled)
            entry = evaluate(out_t.state, self._gate_limits, descent=False)
            checks = self.gate.setdefault("checks", {})
            checks.update({k: v for k, v in entry.checks.items() if k in ("soft", "link")})
            if cfg.end == "hold":
                self.gate["delivered"] = all(checks.values())
                raise EndHold("delivered (the gate cleared the descent); holding as asked")
        if out_t.decision.phase == GIVE_UP:
            raise GateHold(self.tgate.give_up_reason)
        gs = out_t.state
        for k, v in (("v_rel_mps", gs.v_rel), ("range_m", gs.r), ("link_err_deg", gs.link_err_deg)):
            self.terminal_hist.setdefault(k, []).append(abs(v))
        self._notes()
        self._send_pair(*self._held_on_deck(out_t.setpoints, m.pp))
        out_t.drawn.scalars["horizon_s"] = max(
            self.horizons.get("A", 0.0), self.horizons.get("B", 0.0)
        )
        self._draw(t, out_t.drawn)
        self._check_contact(t, float(m.pp[2]))

    def _held_on_deck(self, setpoints: tuple[Any, Any], pp: np.ndarray) -> tuple[Any, Any]:
        """On a stationary deck a vehicle already on it is held where it touched, at its own
        flare reference, instead of the formation's place for it: on PX4 SIH a vehicle
        standing on the ground under the formation's reference slid 1.2 m while the other
        came down, and the true link came 0.86 m off L. Over a moving deck the formation's
        reference, which moves with the deck, is kept."""
        if self.case.kind != "stationary" or not self._touched_at:
            return setpoints
        assert self.frame is not None
        out = list(setpoints)
        for i, link in enumerate((self.a, self.b)):
            if link.name in self._touched_at:
                target = deck_hold_target(
                    self._touched_at[link.name], self._deck_at_touch[link.name], pp,
                    self._downs[link.name],
                )  # fmt: skip
                out[i] = sp.position(self.frame, link.origin, self._veh(link, target), LAND_MPS)
        return out[0], out[1]

    def _check_contact(self, t: float, deck: float) -> None:
        """Contact with the deck, vehicle by vehicle (guidance.gate.ContactWatch, on the
        raw samples, not predictions); the touchdown once both are on it, judged at the
        first contact on what the vehicles measured (against the platform at the same
        instant) and on the faster of their descents onto the deck."""
        assert self._raw is not None
        if self.tgate.phase != DESCEND:  # contacts count within one descent
            if any(c.in_contact for c in self.contacts.values()):
                self.contacts = {link.name: ContactWatch() for link in self.links}
                self._first_contact, self._touched_at, self._deck_at_touch = None, {}, {}
            return
        pa, va, pb, vb = self._raw
        deck_now = self._platform_now()
        raw = Formation.measured(Measured(pa, va, pb, vb, *deck_now), self.case.link.sigma)
        for link, p, v in ((self.a, pa, va), (self.b, pb, vb)):
            w = self.contacts[link.name]
            was = w.in_contact
            w.update(
                t, deck - float(p[2]), float(v[2]), self._downs[link.name] - float(p[2]),
                link.landed_state == ON_GROUND, float(p[2]),
            )  # fmt: skip
            if w.in_contact and not was:
                self._touched_at[link.name] = np.array(p, dtype=float)
                # the deck where this vehicle's sample was taken (A's and B's samples
                # differ in age by up to the jitter: at 20 m/s and 100 ms jitter the
                # mean instant put A's touch point 0.35 m off, a -10 deg link error)
                at_sample = self._platform_now(link.name)[0]
                self._deck_at_touch[link.name] = np.array(at_sample, dtype=float)
                self._event(
                    f"{link.name}: on the deck ({w.how}; descending "
                    f"{w.vz_contact_mps:.2f} m/s before)"
                )
                if self._first_contact is None:
                    self._first_contact = raw
        if not all(c.in_contact for c in self.contacts.values()):
            return
        assert self._first_contact is not None
        td = contact(
            self.case, self._first_contact, raw, deck, (float(pa[2]), float(pb[2])),
            max(c.vz_contact_mps for c in self.contacts.values()), len(self.tgate.attempts), t,
        )  # fmt: skip
        self.touchdown = td
        self.tgate.contact(t)
        self.terminal_info.update(
            touchdown_t_s=t,
            touchdown_range_m=td["range_m"],
            touchdown_v_rel_mps=td["v_rel_mps"],
            touchdown_link_error_deg=td["link_error_deg"],
            touchdown_link_length_m=td["link_length_m"],
        )
        checks = self.gate.setdefault("checks", {})
        checks["touchdown_range"], checks["touchdown_soft"] = td["on_deck"], td["soft"]
        self.gate["delivered"] = all(checks.values())
        words = (
            f"range {td['range_m']:.3f} m, v_rel {td['v_rel_mps']:.3f} m/s, descending "
            f"{td['v_down_mps']:.2f} m/s at contact"
        )
        if td["soft"]:
            self._goto(st.LAND, "on_deck", f"on the deck ({words}): disarming")
        else:
            self._event(td["reason"], "ERROR")
            self._goto(st.LAND, "on_deck", f"on the deck HARD ({td['reason']}; {words}): disarming")
        self._land_started = self.now_s()

    def _platform_now(self, name: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The platform's message predicted (or taken back) to vehicle `name`'s raw
        sample's instant (`guidance.latency.platform_at_sample`); None: to the mean of
        A's and B's."""
        if self._platform_msg is None:
            return np.zeros(3), np.zeros(3), np.zeros(3)
        hs = [self.horizons.get(n, 0.0) for n in ((name,) if name else ("A", "B"))]
        h = self.horizons.get("platform", 0.0)
        return platform_at_sample(*self._platform_msg, h, sum(hs) / len(hs))

    def _land_cycle(self, pa: np.ndarray, va: np.ndarray, pb: np.ndarray, vb: np.ndarray) -> None:
        """On the deck (touchdown judged): each vehicle goes on down at the landing speed
        until it has stopped (a deck lower than its altitude says: `ContactWatch`), then
        is pressed onto it and disarmed."""
        if all(not link.armed for link in self.links):
            self._goto(st.DONE, "disarmed", "both disarmed on the deck")
            return
        assert self.frame is not None
        t = self.now_s()
        for link, p, v in ((self.a, pa, va), (self.b, pb, vb)):
            if not link.armed:
                continue
            touched = self._touched_at.get(link.name, p)
            w = self._settled.setdefault(link.name, ContactWatch(touch_height_m=0.0))
            z_ref = self._land_ref.get(link.name, float(touched[2]))
            settled = w.update(
                t, math.nan, float(v[2]), z_ref - float(p[2]), link.landed_state == ON_GROUND,
                float(p[2]),
            )  # fmt: skip
            pushed_s = t - self._land_started
            if not settled and pushed_s >= SETTLE_MAX_S:
                settled, w.how = True, f"pushed {pushed_s:.1f} s since the touchdown"
            if not settled:
                z_ref = min(
                    float(touched[2]) + DECK_MARGIN_M,
                    z_ref + LAND_MPS * self._cycle_dt,
                    float(p[2]) + FLARE_LEAD_M,
                )
                self._land_ref[link.name] = z_ref
                target = self._veh(link, [touched[0], touched[1], z_ref])
                self._send(link, sp.position(self.frame, link.origin, target, LAND_MPS))
                continue
            if link.name not in self._pressed:
                self._pressed[link.name] = np.array(p, dtype=float)
                self._event(f"{link.name}: settled on the deck ({w.how}): disarming")
            # pressed onto the deck while the disarm is acknowledged, with a descent-rate
            # feed-forward: PX4's land detector sees ground contact only while the
            # vertical velocity setpoint asks a descent of at least 0.9 MPC_LAND_SPEED
            # (0.63 m/s); pressed by a position alone PX4 stays "in air" and refuses the
            # disarm (measured on PX4 SIH)
            target = self._veh(link, press_target(self._pressed[link.name]))
            self._send(link, sp.position(self.frame, link.origin, target, LAND_PUSH_MPS))
            if self.now_ms() % 100 < 10:
                link.send_command(400, (0.0,))
        if self.now_s() - self._land_started > 30.0:
            raise SafetyStop("land: not disarmed within 30 s")

    # ------------------------------------------------------------------ recording

    def _draw(self, t: float, drawn: Any) -> None:
        if self.rec is not None:
            self.rec.cycle(t, drawn.positions, drawn.scalars, drawn.vectors)

    # ------------------------------------------------------------------ hold and finish

    def _hold(self, reason: str, fault: bool = True, condition: str | None = None) -> None:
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
        self._goto(st.HOLD, condition or ("safety_trigger" if fault else "end_hold"), reason)
        if not armed_before and was in (st.CONNECT, st.PREFLIGHT):
            self._goto(st.ABORTED, "fault", "nothing armed, nothing to hold")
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
        if fault:
            self._goto(st.ABORTED, "fault", "held after a fault")

    def _finish(self, reason: str, delivered: bool) -> dict[str, Any]:
        from bridge.outputs import write_json, write_series
        from guidance.flight_summary import summarize

        series = {k: np.asarray(v) for k, v in self.series.items()}
        td = self.touchdown
        if td is not None:
            outcome = "landed" if td["soft"] else "landed hard"
        else:
            outcome = "aborted" if self.safety else "incomplete"
        summary = summarize(self.case, series, td is not None, outcome, self.cfg.dt)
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
        if td is not None:  # judged on what the vehicles measured at contact
            summary.update(
                {
                    "v_rel_final_mps": td["v_rel_mps"],
                    "touchdown_speed_mps": td["v_rel_mps"],
                    "soft": td["soft"],
                    "hard_landing": not td["soft"],
                    "touchdown": td,
                }
            )
        else:
            summary.update({"soft": False, "hard_landing": False, "touchdown": None})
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
                "terminal": {
                    **self.terminal_info,
                    "gate": self.tgate.summary(),
                    "stats": _timing_stats(self.terminal_hist),
                },
                "go_arounds": self.tgate.go_arounds,
                "latency": self.latency_summary(),
                "envelope_fit": self.envelope_fit,
                "rehearsal": self.rehearsal.as_dict() if self.rehearsal is not None else None,
                "formation_keeper": {"on": self.cycle.keeper_on, **self.cycle.keeper_info}
                if self.cfg.setpoint_mode == "track"
                else None,
                "baro_correction": {
                    link.name: {"on": self._baro_on, **self.baro[link.name].report()}
                    for link in self.links
                },
                "gnss_correction": {
                    link.name: {
                        "on": self._gnss_on,
                        "fixes": self.gnss[link.name].fixes,
                        "outliers": self.gnss[link.name].outliers,
                    }
                    for link in self.links
                },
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
        self._flush_tlog()
        self._tlog.close()
        self._elog.close()
        write_json(self.out / "summary.json", summary)
        if series:
            write_series(self.out / "series.npz", series)
        if self.cycle.keeper_rows:
            np.save(self.out / "keeper.npy", np.asarray(self.cycle.keeper_rows))
        if self.rec is not None:
            self.rec.close()
        return summary


def _since(entries: Sequence[T], after: float, time_of: Callable[[T], float]) -> list[T]:
    """The entries of a time-ordered history (oldest first) newer than `after`, oldest
    first, found from the newest end: each cycle asks for the few not yet used of up to
    100 (walking the whole history was most of the state stage on PX4 SIH)."""
    out = []
    for e in reversed(entries):
        if time_of(e) <= after:
            break
        out.append(e)
    out.reverse()
    return out


def _fix_time(fix: GnssFix) -> float:
    return fix.t_s


def _sample_time(sample: tuple[float, float]) -> float:
    return sample[0]


def _raise(reason: str | None) -> None:
    """A safety trigger's verdict: raise SafetyStop with its reason, if it has one."""
    if reason is not None:
        raise SafetyStop(reason)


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
