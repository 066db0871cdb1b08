"""One autopilot connection over MAVLink (pymavlink): heartbeat, arm, mode, setpoints,
telemetry, parameters. PX4 semantics (docs/px4-mavlink.md).

The shape follows MAVSDK's plugins: verbs as methods (`arm`, `set_mode`, `takeoff`,
`land`, `send_setpoint`, `get_param`), expected outcomes as `Result` values, never
exceptions. Nothing here blocks on its own: `poll()` drains the socket and updates the
latest telemetry; the blocking verbs call `poll()` and an optional `tick` (the caller's
setpoint streaming) while they wait, so a vehicle is never left without setpoints.

Telemetry is stamped twice: the vehicle's `time_boot_ms` (the clock that matters for
lockstep and for durations, docs/px4-mavlink.md) and the local monotonic arrival time.

MAVLink 2 signing (`enable_signing`, `mavwire.signing`): everything sent is signed;
every received frame is checked by `LinkSigning.check` before anything looks at it. With
`require` a frame without a valid, fresh signature is dropped (counted in
`signing.counters`, never used: the telemetry goes stale and the safety layer holds);
without it, it is used but counted, so a vehicle signing with another key is detected
(`signing_problem`). The key lives only in the `LinkSigning` and pymavlink objects.

Implausible telemetry (NaN/inf or out-of-range positions and velocities, a home or origin
that is not a place, a non-finite parameter value) is dropped and counted per type and
reason (`implausible`, in the summary's `rx_implausible`), never used: the telemetry goes
stale (or a parameter unanswered) and the safety layer holds. `receive(data)` takes one
datagram through the same path as `poll` (the fuzzer's entry point).

One connection for both vehicles (`SharedLink`: a telemetry radio, or a MAVLink router's
UDP endpoint): the shared connection is read once and every frame is routed by its source
system to the `AutopilotLink` of that system (`SharedLink.vehicle(name, sysid)`); frames
of other systems are counted, never used. Everything sent is addressed to the vehicle's
own system id (commands, parameter requests, setpoints); our heartbeat is a broadcast.
Each vehicle keeps its own signing (its own key and link id, installed on the shared
encoder for each send) and checks its own frames. `discover` lists the autopilots heard
and refuses a link where A's or B's id is missing or claimed by more than one autopilot.
Bytes per message type, both directions, are counted in `traffic` (plain links too).

Over 500 lines because one connection's verbs, telemetry parsing and parameter protocol
share one socket, one parser and one signing state (MAVSDK's plugins over one connection
core, here one class), and the shared connection routes frames to those links.
"""

from __future__ import annotations

import enum
import errno
import math
import os
import select
import struct
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2, as PX4 speaks on its API port

import contextlib

from pymavlink import mavutil

from bridge.frames import Geodetic, origin_from_home
from guidance.gnss import fix_velocity
from guidance.latency import ClockSync
from mavwire import px4_params, setpoint_frame
from mavwire.plausibility import implausible
from mavwire.signing import LinkSigning, SigningPolicy, Verdict, frame_info

mavutil.set_dialect("common")
mavlink = mavutil.mavlink

AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED

# PX4 (main, sub) modes (docs/px4-mavlink.md).
Mode = tuple[int, int]
POSCTL: Mode = (3, 0)
OFFBOARD: Mode = (6, 0)
HOLD: Mode = (4, 3)
TAKEOFF: Mode = (4, 2)
LAND: Mode = (4, 6)
RTL: Mode = (4, 5)
MODE_NAMES = {
    (1, 0): "MANUAL",
    (2, 0): "ALTCTL",
    POSCTL: "POSCTL",
    OFFBOARD: "OFFBOARD",
    (5, 0): "ACRO",
    (7, 0): "STABILIZED",
    (4, 1): "AUTO.READY",
    TAKEOFF: "AUTO.TAKEOFF",
    HOLD: "AUTO.LOITER",
    (4, 4): "AUTO.MISSION",
    RTL: "AUTO.RTL",
    LAND: "AUTO.LAND",
}

LANDED_UNDEFINED, ON_GROUND, IN_AIR, TAKING_OFF, LANDING = range(5)
# telemetry beyond mavwire.plausibility's bounds is dropped and counted
PARAM_MAX = 2.0**31  # |value| of any PX4 parameter (INT32 range)
MAX_KEPT = 256  # COMMAND_ACKs and STATUSTEXTs kept
# s/s: how fast a clock-offset estimate may drift up; PX4 SIH's clock ran 2.4 % slow on a
# quiet 2-core host (guidance/latency.py), so the leak must exceed that
CLOCK_LEAK = 0.05
YAW_IGNORE = 1 << 10  # SET_POSITION_TARGET_LOCAL_NED type_mask: yaw ignored
# a parameter request or set, or a command, is repeated this often within its timeout: over
# a link losing 20 % each way a round trip fails 36 % of the time, and three tries left one
# of the preflight's dozen parameters unanswered in 5 of 18 sweep runs, an arming command
# unacknowledged in 1 of 45 (0.36^8 = 3e-4 per request)
PARAM_ATTEMPTS = 8
# an accepted arm or mode change must show in a heartbeat within this: PX4 sends one a
# second; at 20 % loss each way the heartbeats of 2 s were lost in 2 of 45 sweep runs, and
# of 3 s still in one of them re-flown (0.2^5 = 3e-4; only the mission's start waits)
CONFIRM_S = 5.0
# in lockstep a verb waits on the mission clock (a heartbeat comes once a second of it);
# a lossy emulated link ran the world at 0.55-0.6 x wall time, so a 5 s wait on the wall
# saw 2-3 heartbeats. This many x the timeout of wall time still ends a frozen world's wait
WAIT_WALL_FACTOR = 3.0


class Result(enum.Enum):
    """Outcome of a verb (MAV_RESULT plus the link's own outcomes)."""

    SUCCESS = "success"
    TEMPORARILY_REJECTED = "temporarily rejected"
    DENIED = "denied"
    UNSUPPORTED = "unsupported"
    FAILED = "failed"
    IN_PROGRESS = "in progress"
    CANCELLED = "cancelled"
    TIMEOUT = "timeout"
    NO_SYSTEM = "no system"
    NOT_CONFIRMED = "accepted but not confirmed by the heartbeat"


_MAV_RESULT = {
    mavlink.MAV_RESULT_ACCEPTED: Result.SUCCESS,
    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: Result.TEMPORARILY_REJECTED,
    mavlink.MAV_RESULT_DENIED: Result.DENIED,
    mavlink.MAV_RESULT_UNSUPPORTED: Result.UNSUPPORTED,
    mavlink.MAV_RESULT_FAILED: Result.FAILED,
    mavlink.MAV_RESULT_IN_PROGRESS: Result.IN_PROGRESS,
    6: Result.CANCELLED,  # MAV_RESULT_CANCELLED (newer dialects)
}


@dataclass(frozen=True)
class Kinematics:
    """One LOCAL_POSITION_NED sample in the vehicle's own frame."""

    t_boot_ms: int
    pos: np.ndarray  # (3,) m, NED about the vehicle's origin
    vel: np.ndarray  # (3,) m/s
    t_rx: float  # local monotonic arrival time, s


@dataclass(frozen=True)
class GnssFix:
    """One GPS_RAW_INT fix (3D or better): where and how fast the receiver says it is."""

    t_s: float  # the fix's time on the vehicle clock (time_usec), s
    lat_deg: float
    lon_deg: float
    vel_ne: np.ndarray | None  # (2,) m/s north, east; None when unknown
    t_rx: float
    alt_m: float = math.nan  # MSL altitude (guidance.baro: the ground under the barometer)


@dataclass
class Setpoint:
    """A SET_POSITION_TARGET_LOCAL_NED in the vehicle's own LOCAL_NED frame.

    `type_mask` bit = 1 ignores the field (docs/px4-mavlink.md). Built by `bridge.setpoints`.
    """

    type_mask: int
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    yaw_rate: float = 0.0

    def components(self) -> list[float]:
        """Position, velocity and acceleration as plain floats (x, y, z each)."""
        xs: list[float] = np.ravel(self.pos).tolist() + np.ravel(self.vel).tolist()
        return xs + np.ravel(self.acc).tolist()

    def is_finite(self) -> bool:
        """Every position, velocity and acceleration component finite."""
        return all(map(math.isfinite, self.components()))  # plain floats: half numpy's time


@dataclass
class Heartbeat:
    mode: Mode
    armed: bool
    system_status: int
    autopilot: int
    t_rx: float


class AutopilotLink:
    """One autopilot (one MAVLink system, component 1) on one pymavlink connection."""

    def __init__(
        self,
        url: str,
        name: str,
        source_system: int = 245,
        source_component: int = 191,
        on_message: Callable[[str, Any], None] | None = None,
        shared: SharedLink | None = None,
        sysid: int | None = None,
    ) -> None:
        self.url, self.name = url, name
        self.shared = shared
        self.expect_sysid = sysid  # None: the first autopilot heard (one vehicle per URL)
        if shared is None:
            self.conn = mavutil.mavlink_connection(
                url,
                source_system=source_system,
                source_component=source_component,
                dialect="common",
            )
            self.traffic = Traffic()
            self.traffic.watch_sends(self.conn.mav)
        else:
            self.conn, self.traffic = shared.conn, shared.traffic
        # pymavlink's signing state for what this vehicle is sent (swapped in on a shared
        # encoder: each vehicle its own key and link id)
        self._mav_signing: Any = self.conn.mav.signing
        if shared is not None:
            self._mav_signing = type(self.conn.mav.signing)()
        self.on_message = on_message
        self.sysid: int | None = None
        self.heartbeat: Heartbeat | None = None
        self.kin: Kinematics | None = None
        # recent LOCAL_POSITION_NED samples (t_boot s, n, e, vn, ve, d, vd): the estimate at a
        # GNSS fix's or a barometer sample's time (guidance.gnss, guidance.baro); ~3 s at 100 Hz
        self.kin_history: deque[tuple[float, ...]] = deque(maxlen=300)
        # the barometer (ALTITUDE.altitude_monotonic: PX4's uncorrected baro altitude), the
        # recent samples (t_boot s, m up), oldest first
        self.baro: deque[tuple[float, float]] = deque(maxlen=100)
        self.gnss: GnssFix | None = None
        self.gnss_fixes: deque[GnssFix] = deque(maxlen=50)  # the recent ones, oldest first
        self.landed_state = LANDED_UNDEFINED
        self.origin: Geodetic | None = None
        self.origin_source = ""
        self.home: Geodetic | None = None
        self.home_local: np.ndarray | None = None
        self.global_alt_m: float | None = None
        # heading: the vehicle's yaw (ATTITUDE, rad) and the one every setpoint holds
        # (None: yaw ignored, PX4 then holds no heading; docs/px4-calibration.md)
        self.yaw_rad: float | None = None
        self.hold_yaw_rad: float | None = None
        self.last_t_boot_ms = 0
        self.link_force_n: float | None = None
        self.statustext: list[str] = []
        self._acks: list[tuple[int, int, float]] = []
        self._params: dict[str, float] = {}
        self._last_hb_sent = -1.0
        self.rx_count = 0  # frames from the vehicle that got past the source and value checks
        self.bad_count = 0
        self.signing: LinkSigning | None = None
        self.sig_invalid = 0  # frames whose signature did not verify
        self.stale_count = 0  # LOCAL_POSITION_NED older than the one we hold (dropped)
        self.implausible: Counter[str] = Counter()  # "TYPE: why" -> frames dropped
        # TIMESYNC (guidance.latency): our clock (ns; the mission sets it), the requests
        # in flight (an answer to anything else is not ours), the clock relation
        self.clock_ns: Callable[[], int] = time.monotonic_ns
        # what a verb's timeout is measured on (s): wall time, or in lockstep the mission's
        # clock, which a lossy emulated link slows (the world waits for the setpoints)
        self.wait_clock_s: Callable[[], float] = time.monotonic
        self.sync = ClockSync()
        self._ts_sent: list[int] = []
        # vehicle boot clock -> our monotonic clock: min over samples of (arrival - stamp),
        # the least-delayed sample's (queueing only adds); leaks up for clock drift
        self.clock_offset_s: float | None = None
        self._clock_seen = (0.0, -1)

    # ------------------------------------------------------------------ signing

    def enable_signing(self, key: bytes, require: bool = False, link_id: int = 0) -> None:
        """Sign everything sent from now on; with `require` drop telemetry frames that are
        not validly signed (PX4's unsigned-ok radio messages excepted)."""
        self.signing = LinkSigning(key, SigningPolicy(require=require))
        self.signing.sign_outgoing(_SigningHolder(self._mav_signing), link_id)

    def signing_counts(self) -> dict[str, int] | None:
        return None if self.signing is None else self.signing.counters.as_dict()

    def signing_problem(self) -> str | None:
        """Why signing fails on this link, from what was received (None when fine)."""
        if self.signing is None or self.signing.counters.accepted_signed > 0:
            return None
        if self.sig_invalid > 0:
            return (
                f"{self.name}: {self.sig_invalid} frame(s) signed with another key "
                f"(check --signing-key: the vehicle drops what we send)"
            )
        if self.signing.policy.require and self.signing.counters.refused_unsigned > 0:
            return (
                f"{self.name}: {self.signing.counters.refused_unsigned} unsigned frame(s) "
                f"refused (--require-signed-telemetry, but the vehicle does not sign)"
            )
        return None

    def _tx(self) -> Any:
        """The pymavlink object to send with (this vehicle's signing installed, its clock
        brought up to date)."""
        mav = self.conn.mav
        mav.signing = self._mav_signing
        if self.signing is not None:
            self.signing.before_send(mav)
        return mav

    # ------------------------------------------------------------------ receive

    def fileno(self) -> int:
        return self.conn.port.fileno()

    def poll(self, until: Callable[[], bool] | None = None) -> int:
        """Drain every pending message; returns how many were taken in (on a shared link:
        every vehicle's, each routed to its own link). With `until`: stop as soon as it
        holds after a LOCAL_POSITION_NED and no further datagram is waiting (a backlog is
        still drained to the newest); the rest of that datagram stays in pymavlink's
        buffer, taken in by the next poll."""
        if self.shared is not None:
            return self.shared.poll(until)
        n = 0
        while True:
            try:
                msg = self.conn.recv_msg()
            except (OSError, struct.error, ValueError, IndexError):
                self.bad_count += 1
                continue
            if msg is None:
                break
            n += 1
            self.traffic.received(msg)
            self._receive(msg)
            if until is not None and _position_done(msg, until, self.conn.port):
                break
        return n

    def _receive(self, msg: Any) -> None:
        """One parsed message: forget unknown ids, check its signature, take it in."""
        if msg.get_type().startswith("UNKNOWN_"):
            self._forget(msg.get_type())
        if self.signing is not None and not self._signed_ok(msg):
            return
        self._take(msg)

    def discover(self, timeout: float, tick: Callable[[], None] | None = None) -> Discovery | None:
        """On a shared link: which autopilots it carries (`SharedLink.discover`, done once
        for all its vehicles); None for a link of its own."""
        if self.shared is None:
            return None
        return self.shared.discover(timeout, tick)

    def link_stats(self) -> dict[str, Any]:
        """Traffic of this link (shared: of the whole connection) for the summary."""
        out: dict[str, Any] = {"url": self.url, "traffic": self.traffic.as_dict()}
        if self.shared is not None:
            out.update(self.shared.stats())
        return out

    def _forget(self, mtype: str) -> None:
        """pymavlink keeps the last message of every type per system: an unknown id (24 bits
        of them) would grow it without bound (found by the bridge fuzzer, seed 1)."""
        _forget(self.conn, mtype)

    def receive(self, data: bytes) -> int:
        """One datagram through `poll`'s path (pymavlink's `recv_msg`, signing, `_take`)
        as if it had just arrived, from a clean parser: the fuzzer's and tests' entry."""
        mav = self.conn.mav
        mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1
        pending = [bytes(data)]
        before = self.conn.__dict__.get("recv")
        self.conn.recv = lambda n=None: pending.pop() if pending else b""
        try:
            return self.poll()
        finally:
            if before is None:
                del self.conn.recv  # back to the class's socket read
            else:
                self.conn.recv = before

    def _signed_ok(self, msg: Any) -> bool:
        """The signing verdict on one received message (BAD_DATA is not judged)."""
        if msg.get_type() == "BAD_DATA":
            return True
        assert self.signing is not None
        try:
            buf = msg.get_msgbuf()
        except Exception:
            return False
        verdict = self.signing.check(bytes(buf))
        if verdict is not Verdict.SIGNED:
            info = frame_info(buf)
            if info is not None and info.signed:
                self.sig_invalid += 1  # a signature that does not verify (key, replay)
        return verdict.accepted

    def _take(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.bad_count += 1
            return
        src = msg.get_srcSystem()
        if msg.get_srcComponent() != 1 or (self.sysid is not None and src != self.sysid):
            return
        if self.expect_sysid is not None and src != self.expect_sysid:
            return
        now = time.monotonic()
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                return
            if self.sysid is None:
                self.sysid = src
                if self.shared is None:
                    self.conn.target_system, self.conn.target_component = src, 1
            self.heartbeat = Heartbeat(
                mode=_decode_mode(msg.base_mode, msg.custom_mode),
                armed=bool(msg.base_mode & SAFETY_ARMED),
                system_status=msg.system_status,
                autopilot=msg.autopilot,
                t_rx=now,
            )
        elif self.sysid is None:
            return
        why = implausible(msg)
        if why is not None:
            self.implausible[f"{mtype}: {why}"] += 1  # dropped: never used, goes stale
            return
        self.rx_count += 1
        if mtype == "LOCAL_POSITION_NED":
            if self.kin is not None and int(msg.time_boot_ms) < self.kin.t_boot_ms:
                self.stale_count += 1  # reordered or duplicated: never go back in time
                return
            self._track_clock(int(msg.time_boot_ms), now)
            vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            self.kin = Kinematics(
                t_boot_ms=int(msg.time_boot_ms),
                pos=np.array(vals[:3], dtype=float),
                vel=np.array(vals[3:], dtype=float),
                t_rx=now,
            )
            self.last_t_boot_ms = max(self.last_t_boot_ms, int(msg.time_boot_ms))
            self.kin_history.append(
                (msg.time_boot_ms * 1e-3, *vals[:2], *vals[3:5], vals[2], vals[5])
            )
        elif mtype == "GPS_RAW_INT":
            if msg.fix_type >= 3:
                self.gnss = GnssFix(
                    msg.time_usec * 1e-6,
                    msg.lat * 1e-7,
                    msg.lon * 1e-7,
                    fix_velocity(msg.vel, msg.cog),
                    now,
                    msg.alt * 1e-3,
                )
                if not self.gnss_fixes or self.gnss.t_s > self.gnss_fixes[-1].t_s:
                    self.gnss_fixes.append(self.gnss)  # in time order, as the barometer's
        elif mtype == "ALTITUDE":
            t_s, alt = msg.time_usec * 1e-6, float(msg.altitude_monotonic)
            if math.isfinite(alt) and (not self.baro or t_s > self.baro[-1][0]):
                self.baro.append((t_s, alt))
        elif mtype == "TIMESYNC":
            if msg.tc1 != 0 and msg.ts1 in self._ts_sent:  # an answer to one of ours
                self._ts_sent.remove(msg.ts1)
                self.sync.add(int(msg.ts1), int(msg.tc1), self.clock_ns())
        elif mtype == "COMMAND_ACK":
            self._acks.append((msg.command, msg.result, now))
            del self._acks[:-MAX_KEPT]  # a vehicle acking what we never sent: bounded
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif mtype == "GPS_GLOBAL_ORIGIN":
            try:
                self.origin = Geodetic.from_mavlink(msg.latitude, msg.longitude, msg.altitude)
                self.origin_source = "GPS_GLOBAL_ORIGIN"
            except ValueError:
                self.implausible["GPS_GLOBAL_ORIGIN: position"] += 1
        elif mtype == "HOME_POSITION":
            try:  # all or nothing: a home whose origin cannot be derived is not taken
                home = Geodetic.from_mavlink(msg.latitude, msg.longitude, msg.altitude)
                home_local = np.array([msg.x, msg.y, msg.z], dtype=float)
                origin = origin_from_home(home, home_local)
            except ValueError:
                self.implausible["HOME_POSITION: position"] += 1
            else:
                self.home, self.home_local = home, home_local
                if self.origin is None:
                    self.origin, self.origin_source = origin, "HOME_POSITION"
        elif mtype == "ATTITUDE":
            if math.isfinite(msg.yaw) and abs(msg.yaw) <= 2.0 * math.pi:
                self.yaw_rad = float(msg.yaw)
        elif mtype == "GLOBAL_POSITION_INT":
            self.global_alt_m = msg.alt * 1e-3
            self.last_t_boot_ms = max(self.last_t_boot_ms, int(msg.time_boot_ms))
        elif mtype == "PARAM_VALUE":
            value = _param_decode(msg.param_value, msg.param_type)
            if not (math.isfinite(value) and abs(value) <= PARAM_MAX):
                self.implausible["PARAM_VALUE: non-finite or out of range"] += 1
                return
            self._params[_param_name(msg.param_id)] = value
        elif mtype == "NAMED_VALUE_FLOAT" and _param_name(msg.name) == "LINK_N":
            self.link_force_n = float(msg.value)
        elif mtype == "STATUSTEXT":
            self.statustext.append(str(msg.text))
            del self.statustext[:-MAX_KEPT]
        if self.on_message is not None:
            self.on_message(self.name, msg)

    def _track_clock(self, t_boot_ms: int, now: float) -> None:
        off = now - t_boot_ms * 1e-3
        t_prev, boot_prev = self._clock_seen
        if self.clock_offset_s is None or t_boot_ms < boot_prev:
            self.clock_offset_s = off
        else:
            leak = CLOCK_LEAK * max(0.0, now - t_prev)
            self.clock_offset_s = min(self.clock_offset_s + leak, off)
        self._clock_seen = (now, t_boot_ms)

    def sample_time_s(self) -> float | None:
        """When the held LOCAL_POSITION_NED was taken, on our monotonic clock (its stamp
        through the vehicle's clock offset): unlike its arrival time, not delayed by a
        queue. None without a sample."""
        if self.kin is None or self.clock_offset_s is None:
            return None
        return self.kin.t_boot_ms * 1e-3 + self.clock_offset_s

    def telemetry_age_s(self, now_ms: int) -> float:
        """Age of the latest LOCAL_POSITION_NED on the vehicle clock (inf if none)."""
        if self.kin is None:
            return math.inf
        return max(0.0, (now_ms - self.kin.t_boot_ms) * 1e-3)

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat and self.heartbeat.armed)

    @property
    def mode(self) -> Mode | None:
        return self.heartbeat.mode if self.heartbeat else None

    # ------------------------------------------------------------------ send

    def send_heartbeat(self, now: float | None = None) -> None:
        """Our own 1 Hz heartbeat (onboard controller), as MAVSDK sends."""
        now = time.monotonic() if now is None else now
        if now - self._last_hb_sent >= 1.0:
            self._last_hb_sent = now
            self._tx().heartbeat_send(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )

    def send_timesync(self) -> None:
        """A TIMESYNC request stamped with our clock (`clock_ns`); the answer updates
        `sync`. At most the last 16 requests are awaited."""
        t1 = int(self.clock_ns())
        if t1 <= 0 or self.sysid is None:
            return
        self._ts_sent.append(t1)
        del self._ts_sent[:-16]
        self._tx().timesync_send(0, t1)

    def send_setpoint(self, sp: Setpoint, t_boot_ms: int) -> bool:
        """Send one setpoint in LOCAL_NED; refuses (False) a non-finite one."""
        if self.sysid is None:
            return False
        values = sp.components()
        if len(values) != 9 or not all(map(math.isfinite, values)):  # Setpoint.is_finite
            return False
        mask, yaw = sp.type_mask, sp.yaw
        if self.hold_yaw_rad is not None and mask & YAW_IGNORE:
            mask, yaw = mask & ~YAW_IGNORE, self.hold_yaw_rad  # hold the heading
        values += (float(yaw), float(sp.yaw_rate))
        mav = self._tx()  # one pass (mavwire.setpoint_frame): pymavlink's bytes
        frame = setpoint_frame.encode(
            mav, int(t_boot_ms) & 0xFFFFFFFF, self.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask,
            values,
        )  # fmt: skip
        setpoint_frame.send(mav, frame)
        self.traffic.sent(setpoint_frame.MSG_NAME, len(frame))
        return True

    def send_command(self, command: int, params: tuple[float, ...], confirmation: int = 0) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self._tx().command_long_send(self.sysid or 0, 1, command, confirmation, *p)

    # ------------------------------------------------------------------ verbs

    def wait_heartbeat(self, timeout: float, tick: Callable[[], None] | None = None) -> Result:
        """Wait for the first heartbeat of a PX4 autopilot on component 1."""
        ok = self._wait(lambda: self.heartbeat is not None, timeout, tick)
        if not ok:
            return Result.NO_SYSTEM
        return Result.SUCCESS

    def command(
        self,
        command: int,
        params: tuple[float, ...],
        timeout: float = 3.0,
        retries: int = PARAM_ATTEMPTS,
        tick: Callable[[], None] | None = None,
    ) -> Result:
        """COMMAND_LONG and its COMMAND_ACK (matched by command; duplicates tolerated),
        sent up to `retries` times within `timeout` (a lossy link: see PARAM_ATTEMPTS)."""
        if self.sysid is None:
            return Result.NO_SYSTEM
        per_try = timeout / max(1, retries)
        for attempt in range(max(1, retries)):
            t_sent = time.monotonic()
            self.send_command(command, params, confirmation=attempt)
            got: list[int] = []

            def acked(t_sent: float = t_sent, got: list[int] = got) -> bool:
                for i, (cmd, res, t_rx) in enumerate(self._acks):
                    if cmd == command and t_rx >= t_sent and res != mavlink.MAV_RESULT_IN_PROGRESS:
                        got.append(res)
                        del self._acks[: i + 1]
                        return True
                return False

            if self._wait(acked, per_try, tick):
                return _MAV_RESULT.get(got[0], Result.FAILED)
        return Result.TIMEOUT

    def arm(self, tick: Callable[[], None] | None = None) -> Result:
        res = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), tick=tick)
        if res is Result.SUCCESS and not self._wait(lambda: self.armed, CONFIRM_S, tick):
            return Result.NOT_CONFIRMED
        return res

    def disarm(self, force: bool = False, tick: Callable[[], None] | None = None) -> Result:
        return self.command(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 21196.0 if force else 0.0), tick=tick
        )

    def set_mode(
        self, mode: Mode, tick: Callable[[], None] | None = None, confirm_s: float = CONFIRM_S
    ) -> Result:
        """DO_SET_MODE(base CUSTOM, main, sub); success once the heartbeat shows the mode."""
        res = self.command(
            mavlink.MAV_CMD_DO_SET_MODE, (float(CUSTOM_MODE_ENABLED), *map(float, mode)), tick=tick
        )
        if res is not Result.SUCCESS:
            return res
        if not self._wait(lambda: self.mode == mode, confirm_s, tick):
            return Result.NOT_CONFIRMED
        return Result.SUCCESS

    def request_hold(self) -> None:
        """Fire-and-forget DO_SET_MODE to Hold (the safety path never waits)."""
        self.send_command(mavlink.MAV_CMD_DO_SET_MODE, (float(CUSTOM_MODE_ENABLED), *HOLD))

    def takeoff(self, alt_amsl_m: float, tick: Callable[[], None] | None = None) -> Result:
        nan = math.nan
        return self.command(
            mavlink.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, nan, nan, nan, alt_amsl_m), tick=tick
        )

    def land(self, tick: Callable[[], None] | None = None) -> Result:
        nan = math.nan
        return self.command(
            mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan), tick=tick
        )

    def request_message(self, msg_id: int, tick: Callable[[], None] | None = None) -> Result:
        return self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), tick=tick)

    def set_message_interval(
        self, msg_id: int, rate_hz: float, tick: Callable[[], None] | None = None
    ) -> Result:
        return self.command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / rate_hz), tick=tick
        )

    def get_param(
        self,
        name: str,
        timeout: float = 2.0,
        tick: Callable[[], None] | None = None,
        attempts: int = PARAM_ATTEMPTS,
    ) -> float | None:
        """PARAM_REQUEST_READ by name, asked up to `attempts` times within `timeout`; the
        value (INT32 decoded byte-wise, as PX4 sends)."""
        if self.sysid is None:
            return None
        self._params.pop(name, None)
        for _ in range(attempts):
            self._tx().param_request_read_send(self.sysid, 1, name.encode(), -1)
            if self._wait(lambda: name in self._params, timeout / attempts, tick):
                return self._params[name]
        return None

    def set_param(
        self,
        name: str,
        value: float,
        integer: bool,
        timeout: float = 2.0,
        tick: Callable[[], None] | None = None,
        attempts: int = PARAM_ATTEMPTS,
    ) -> Result:
        """PARAM_SET (INT32 byte-wise), sent up to `attempts` times within `timeout`;
        success when the PARAM_VALUE echo carries it."""
        if self.sysid is None:
            return Result.NO_SYSTEM
        if integer:
            wire = px4_params.int_to_wire(int(value))
            ptype = mavlink.MAV_PARAM_TYPE_INT32
        else:
            wire, ptype = float(value), mavlink.MAV_PARAM_TYPE_REAL32
        self._params.pop(name, None)
        for _ in range(attempts):
            self._tx().param_set_send(self.sysid, 1, name.encode(), wire, ptype)
            if self._wait(lambda: name in self._params, timeout / attempts, tick):
                ok = abs(self._params[name] - value) <= 1e-6 * max(1.0, abs(value))
                return Result.SUCCESS if ok else Result.DENIED
        return Result.TIMEOUT

    def resolve_heading(self, timeout: float, tick: Callable[[], None] | None = None) -> Result:
        """The vehicle's heading now (ATTITUDE, asked for once), to be held."""
        self.yaw_rad = None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.send_command(
                mavlink.MAV_CMD_REQUEST_MESSAGE, (float(mavlink.MAVLINK_MSG_ID_ATTITUDE),)
            )
            if self._wait(lambda: self.yaw_rad is not None, 0.5, tick):
                return Result.SUCCESS
        return Result.TIMEOUT

    def resolve_origin(self, timeout: float, tick: Callable[[], None] | None = None) -> Result:
        """Find the vehicle's local origin: GPS_GLOBAL_ORIGIN, else HOME_POSITION."""
        if self.origin is not None:
            return Result.SUCCESS
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg_id in (
                mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                mavlink.MAVLINK_MSG_ID_HOME_POSITION,
            ):
                self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, (float(msg_id),))
            if self._wait(lambda: self.origin is not None, 0.5, tick):
                return Result.SUCCESS
        return Result.TIMEOUT

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()

    # ------------------------------------------------------------------ waiting

    def _wait(
        self, cond: Callable[[], bool], timeout: float, tick: Callable[[], None] | None
    ) -> bool:
        """Poll until `cond()` or `timeout` s of the wait clock (`wait_clock_s`; in lockstep
        the mission's) have passed; never longer than `timeout` of wall time while that
        clock stands still (no telemetry), WAIT_WALL_FACTOR x `timeout` once it moves."""
        clock = self.wait_clock_s
        start = clock()
        deadline = start + timeout
        wall0 = time.monotonic()
        while True:
            self.poll()
            if cond():
                return True
            if tick is not None:
                tick()
            now = clock()
            wall_limit = timeout if now <= start else WAIT_WALL_FACTOR * timeout
            left = deadline - now
            if left <= 0.0 or time.monotonic() - wall0 >= wall_limit:
                return False
            wait_readable([self], min(left, 0.01))


class _SigningHolder:
    """What `LinkSigning.sign_outgoing` configures: an object with a `signing` state."""

    def __init__(self, signing: Any) -> None:
        self.signing = signing


class Traffic:
    """Bytes and frames per message type, received and sent (whole MAVLink frames, signature
    included), since `reset`: what a link costs a radio."""

    def __init__(self) -> None:
        self.rx_bytes: Counter[str] = Counter()
        self.rx_frames: Counter[str] = Counter()
        self.tx_bytes: Counter[str] = Counter()
        self.tx_frames: Counter[str] = Counter()
        self.t0 = time.monotonic()

    def reset(self) -> None:
        for c in (self.rx_bytes, self.rx_frames, self.tx_bytes, self.tx_frames):
            c.clear()
        self.t0 = time.monotonic()

    def watch_sends(self, mav: Any) -> None:
        """Count every frame `mav` (a pymavlink MAVLink object) sends."""
        mav.send_callback, mav.send_callback_args, mav.send_callback_kwargs = self._sent, (), {}

    def _sent(self, msg: Any) -> None:
        self.sent(msg.get_type(), len(msg.get_msgbuf()))

    def sent(self, msg_type: str, nbytes: int) -> None:
        """One frame sent (also for frames built without pymavlink's send)."""
        self.tx_bytes[msg_type] += nbytes
        self.tx_frames[msg_type] += 1

    def received(self, msg: Any) -> None:
        t = msg.get_type()
        with contextlib.suppress(Exception):
            self.rx_bytes[t] += len(msg.get_msgbuf())
        self.rx_frames[t] += 1

    def snapshot(self) -> TrafficSnapshot:
        """The counts so far, to measure a phase (`TrafficSnapshot.rates_to`)."""
        return TrafficSnapshot(
            time.monotonic(),
            Counter(self.rx_bytes),
            Counter(self.rx_frames),
            Counter(self.tx_bytes),
            Counter(self.tx_frames),
        )

    def as_dict(self) -> dict[str, Any]:
        """Per type and in total: bytes/s and frames/s received and sent since `reset`."""
        zero = TrafficSnapshot(self.t0, Counter(), Counter(), Counter(), Counter())
        return zero.rates_to(self.snapshot())


@dataclass(frozen=True)
class TrafficSnapshot:
    t: float
    rx_bytes: Counter[str]
    rx_frames: Counter[str]
    tx_bytes: Counter[str]
    tx_frames: Counter[str]

    def rates_to(self, later: TrafficSnapshot) -> dict[str, Any]:
        """Bytes/s and frames/s per type, received and sent, from this snapshot to `later`."""
        dt = max(1e-9, later.t - self.t)

        def rates(b: Counter[str], f: Counter[str]) -> dict[str, Any]:
            per = {
                k: {"bytes_per_s": b[k] / dt, "frames_per_s": f[k] / dt}
                for k in sorted(b, key=lambda k: -b[k])
            }
            return {"bytes_per_s": sum(b.values()) / dt, "by_type": per}

        rx = rates(later.rx_bytes - self.rx_bytes, later.rx_frames - self.rx_frames)
        tx = rates(later.tx_bytes - self.tx_bytes, later.tx_frames - self.tx_frames)
        return {
            "seconds": dt,
            "received": rx,
            "sent": tx,
            "total_bytes_per_s": rx["bytes_per_s"] + tx["bytes_per_s"],
        }


# MAV_TYPEs that are no vehicle: a ground station, an onboard computer, a router, ...
NOT_VEHICLES = frozenset(
    {
        mavlink.MAV_TYPE_GCS,
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_TYPE_GIMBAL,
        mavlink.MAV_TYPE_ADSB,
        mavlink.MAV_TYPE_CAMERA,
        mavlink.MAV_TYPE_CHARGING_STATION,
        mavlink.MAV_TYPE_FLARM,
        mavlink.MAV_TYPE_SERVO,
        mavlink.MAV_TYPE_ODID,
        mavlink.MAV_TYPE_GENERIC,
    }
)
CLOCK_JUMP_MS = 1000  # a boot clock this far behind its newest stamp: another autopilot
CLOCK_JUMPS_MAX = 2  # more such jumps in discovery than a single reboot explains


@dataclass
class Heard:
    """One (system, component) heard on a shared link during discovery."""

    sysid: int
    compid: int
    autopilot: int | None = None  # MAV_AUTOPILOT of its heartbeat (None: no heartbeat)
    mav_type: int | None = None
    frames: int = 0
    addrs: set[tuple[str, int]] = field(default_factory=set)
    newest_boot_ms: int = -1
    clock_jumps: int = 0  # boot-clock stamps far behind the newest: two clocks interleave

    @property
    def is_autopilot(self) -> bool:
        return (
            self.autopilot is not None
            and self.autopilot != mavlink.MAV_AUTOPILOT_INVALID
            and self.mav_type not in NOT_VEHICLES
        )

    def describe(self) -> str:
        ap = _enum_name("MAV_AUTOPILOT", self.autopilot)
        kind = _enum_name("MAV_TYPE", self.mav_type)
        where = ", ".join(f"{a}:{p}" for a, p in sorted(self.addrs))
        return (
            f"system {self.sysid} component {self.compid} ({ap}, {kind}, {self.frames} frames"
            + (f", from {where}" if where else "")
            + ")"
        )


@dataclass(frozen=True)
class Discovery:
    """What discovery found on a shared link: the listing, and the refusal (None: fine)."""

    url: str
    heard: tuple[Heard, ...]
    problem: str | None

    @property
    def listing(self) -> str:
        aps = [h.describe() for h in self.heard if h.is_autopilot]
        others = [h.describe() for h in self.heard if not h.is_autopilot]
        text = f"one link {self.url}: autopilots heard: " + ("; ".join(aps) or "none")
        if others:
            text += "; other systems: " + "; ".join(others)
        return text


class SharedLink:
    """One MAVLink connection carrying several vehicles, told apart by system id.

    `vehicle(name, sysid)` gives that system's `AutopilotLink`; `poll` reads the connection
    once and routes each frame by its source system (other systems: counted in `unrouted`).
    `discover` listens for `discovery_s` (at least two heartbeat periods) and refuses the
    link, naming what it heard, when a vehicle's id is not heard from an autopilot on
    component 1, or when more than one autopilot claims it: another autopilot component
    of that system, heartbeats of that system from two addresses, or two boot clocks
    interleaving in its telemetry (two autopilots behind one router)."""

    def __init__(
        self,
        url: str,
        source_system: int = 245,
        source_component: int = 191,
        discovery_s: float = 2.2,
    ) -> None:
        self.url = url
        self.conn = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=source_component, dialect="common"
        )
        self.traffic = Traffic()
        self.traffic.watch_sends(self.conn.mav)
        self.discovery_s = discovery_s
        self.vehicles: dict[int, AutopilotLink] = {}
        self.heard: dict[tuple[int, int], Heard] = {}
        self.unrouted: Counter[int] = Counter()  # frames of systems that are no vehicle of ours
        self.bad_count = 0
        self._addr: tuple[str, int] | None = None
        self._discovery: Discovery | None = None
        if isinstance(self.conn, mavutil.mavudp) and self.conn.udp_server:
            self.conn.recv = self._recv_udp  # the same read, remembering the sender

    def vehicle(self, name: str, sysid: int) -> AutopilotLink:
        """The link of system `sysid` on this connection (ValueError: bad or taken id)."""
        if not (isinstance(sysid, int) and 1 <= sysid <= 255):
            raise ValueError(f"sysid: must be an integer in [1, 255] (got {sysid!r})")
        if sysid in self.vehicles:
            raise ValueError(
                f"sysid: system {sysid} is already vehicle {self.vehicles[sysid].name} "
                f"on {self.url} (each vehicle needs its own id)"
            )
        link = AutopilotLink(f"{self.url} system {sysid}", name, shared=self, sysid=sysid)
        self.vehicles[sysid] = link
        return link

    def _recv_udp(self, n: int | None = None) -> bytes:
        conn = self.conn
        try:
            data, addr = conn.port.recvfrom(65535)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return b""
            raise
        conn.clients.add(addr)
        conn.clients_last_alive[addr] = time.time()
        self._addr = addr
        return data

    def poll(self, until: Callable[[], bool] | None = None) -> int:
        """Drain the connection; route every frame to its vehicle by source system (with
        `until`, as `AutopilotLink.poll`)."""
        n = 0
        while True:
            try:
                msg = self.conn.recv_msg()
            except (OSError, struct.error, ValueError, IndexError):
                self.bad_count += 1
                continue
            if msg is None:
                break
            n += 1
            self.traffic.received(msg)
            if msg.get_type() == "BAD_DATA":
                self.bad_count += 1
                continue
            self._note(msg)
            link = self.vehicles.get(msg.get_srcSystem())
            if link is None:
                self.unrouted[msg.get_srcSystem()] += 1
                if msg.get_type().startswith("UNKNOWN_"):
                    _forget(self.conn, msg.get_type())
                continue
            link._receive(msg)
            if until is not None and _position_done(msg, until, self.conn.port):
                break
        return n

    def _note(self, msg: Any) -> None:
        """Who is on the link: heartbeats, frames, sender addresses, boot clocks."""
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        h = self.heard.get(key)
        if h is None:
            if len(self.heard) >= 64:  # a flood of made-up systems stays bounded
                return
            h = self.heard[key] = Heard(*key)
        h.frames += 1
        if msg.get_type() == "HEARTBEAT":
            h.autopilot, h.mav_type = int(msg.autopilot), int(msg.type)
            if self._addr is not None and len(h.addrs) < 8:
                h.addrs.add(self._addr)
        boot = getattr(msg, "time_boot_ms", None)
        if isinstance(boot, int):
            if h.newest_boot_ms - boot > CLOCK_JUMP_MS:
                h.clock_jumps += 1
            h.newest_boot_ms = max(h.newest_boot_ms, boot)

    def discover(self, timeout: float, tick: Callable[[], None] | None = None) -> Discovery:
        """Listen at least `discovery_s` (and until every vehicle's id is heard, or
        `timeout`); the same answer for every later call."""
        if self._discovery is not None:
            return self._discovery
        t0 = time.monotonic()
        while True:
            self.poll()
            waited = time.monotonic() - t0
            have = all(self._autopilots(s) for s in self.vehicles)
            if (have and waited >= self.discovery_s) or waited >= max(timeout, self.discovery_s):
                break
            if tick is not None:
                tick()
            _select([self.conn.port.fileno()], 0.02)
        heard = tuple(sorted(self.heard.values(), key=lambda h: (h.sysid, h.compid)))
        self._discovery = Discovery(self.url, heard, self._problem(waited))
        return self._discovery

    def _autopilots(self, sysid: int) -> list[Heard]:
        return [h for h in self.heard.values() if h.sysid == sysid and h.is_autopilot]

    def _problem(self, waited: float) -> str | None:
        names = {s: link.name for s, link in self.vehicles.items()}
        ids = ", ".join(f"{n} = {s}" for s, n in names.items())
        for sysid, name in names.items():
            aps = self._autopilots(sysid)
            heard = "; ".join(h.describe() for h in self.heard.values() if h.is_autopilot)
            if not aps or all(h.compid != 1 for h in aps):
                return (
                    f"one link {self.url}: no autopilot with system id {sysid} (vehicle {name}) "
                    f"on component 1 within {waited:.1f} s; autopilots heard: {heard or 'none'}"
                    f" (asked for {ids})"
                )
            why = []
            if len(aps) > 1:
                why.append(f"{len(aps)} autopilot components")
            addrs = set().union(*(h.addrs for h in aps))
            if len(addrs) > 1:
                why.append(f"heartbeats from {len(addrs)} addresses")
            jumps = sum(h.clock_jumps for h in aps)
            if jumps > CLOCK_JUMPS_MAX:
                why.append(f"its boot clock jumped back {jumps} times (two clocks interleave)")
            if why:
                return (
                    f"one link {self.url}: system id {sysid} (vehicle {name}) is claimed by more "
                    f"than one autopilot ({', '.join(why)}): "
                    + "; ".join(h.describe() for h in aps)
                    + "; give every vehicle its own MAV_SYS_ID"
                )
        return None

    def stats(self) -> dict[str, Any]:
        return {
            "one_link": True,
            "vehicles": {link.name: s for s, link in self.vehicles.items()},
            "heard": [h.describe() for h in self.heard.values()],
            "unrouted_frames": {str(k): v for k, v in self.unrouted.items()},
            "bad_frames": self.bad_count,
        }

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


def discover(
    links: tuple[AutopilotLink, ...] | list[AutopilotLink],
    timeout: float,
    tick: Callable[[], None] | None = None,
) -> list[Discovery]:
    """Discovery of every shared connection among `links`, once each (none: [])."""
    out: list[Discovery] = []
    for link in links:
        d = link.discover(timeout, tick)
        if d is not None and d not in out:
            out.append(d)
    return out


def _enum_name(enum: str, value: int | None) -> str:
    if value is None:
        return "no heartbeat"
    entry = mavlink.enums.get(enum, {}).get(value)
    if entry is None:
        return f"{enum} {value}"
    return entry.name.removeprefix(enum + "_")


def _forget(conn: Any, mtype: str) -> None:
    for st in conn.sysid_state.values():
        st.messages.pop(mtype, None)


def _select(fds: list[int], timeout: float) -> None:
    try:
        select.select(fds, [], [], max(0.0, timeout))
    except (OSError, ValueError):
        time.sleep(max(0.0, timeout))


# Streams the mission uses: LOCAL_POSITION_NED at the guidance rate, EXTENDED_SYS_STATE
# (landed state), HEARTBEAT (mode, armed; always on). "minimal" turns off the rest of what
# PX4 (and the emulator) stream by default on an offboard link: on a telemetry radio every
# byte of them is a byte less for setpoints.
STREAMS = ("all", "minimal")
UNUSED_STREAMS = (
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    mavlink.MAVLINK_MSG_ID_ALTITUDE,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
    mavlink.MAVLINK_MSG_ID_ODOMETRY,
    mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
    mavlink.MAVLINK_MSG_ID_UTM_GLOBAL_POSITION,
    mavlink.MAVLINK_MSG_ID_VIBRATION,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink.MAVLINK_MSG_ID_TIMESYNC,
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR,
    mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
    mavlink.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION,
    mavlink.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM,
    8,  # LINK_NODE_STATUS (development dialect; PX4 v1.16 streams it)
    380,  # TIME_ESTIMATE_TO_TARGET
    411,  # CURRENT_EVENT_SEQUENCE
    436,  # CURRENT_MODE
)


def configure_streams(
    link: AutopilotLink,
    rate_hz: float,
    streams: str,
    lockstep: bool,
    tick: Callable[[], None] | None = None,
) -> dict[str, str]:
    """Ask for the mission's telemetry: LOCAL_POSITION_NED at `rate_hz` (not in lockstep:
    there it comes every step) and EXTENDED_SYS_STATE at 5 Hz; with `streams="minimal"`
    also turn every other default stream off. Returns {message: outcome} (refusals of
    streams a vehicle does not have are normal)."""
    if streams not in STREAMS:
        raise ValueError(f"streams: must be one of {STREAMS} (got {streams!r})")
    out: dict[str, str] = {}
    plan: list[tuple[int, float]] = []
    if not lockstep:
        plan.append((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate_hz))
        plan.append((mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0))
    if streams == "minimal":
        plan += [(mid, 0.0) for mid in UNUSED_STREAMS]
    for mid, hz in plan:
        if hz > 0.0:
            res = link.set_message_interval(mid, hz, tick=tick)
        else:  # interval -1: off
            res = link.command(
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(mid), -1.0), timeout=1.0, tick=tick
            )
        known = mavlink.mavlink_map.get(mid)
        out[known.msgname if known is not None else f"id {mid}"] = res.value
    return out


def _position_done(msg: Any, until: Callable[[], bool], sock: Any) -> bool:
    """A poll's early stop: just after a position sample was taken in, `until` holds and
    nothing more waits on the socket."""
    if msg.get_type() != "LOCAL_POSITION_NED" or not until():
        return False
    try:
        return not select.select([sock], [], [], 0.0)[0]
    except (OSError, ValueError):
        return False


def wait_readable(links: list[AutopilotLink], timeout: float) -> bool:
    """Block until one of the links has data or `timeout` passes."""
    try:
        r, _, _ = select.select([link.fileno() for link in links], [], [], max(0.0, timeout))
    except (OSError, ValueError):
        time.sleep(max(0.0, timeout))
        return False
    return bool(r)


def _decode_mode(base_mode: int, custom_mode: int) -> Mode:
    if not base_mode & CUSTOM_MODE_ENABLED:
        return (0, 0)
    return ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


def mode_name(mode: Mode | None) -> str:
    if mode is None:
        return "unknown"
    return MODE_NAMES.get(mode, f"{mode[0]}.{mode[1]}")


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).rstrip("\x00")


def _param_decode(wire: float, ptype: int) -> float:
    """PX4 sends INT32 values byte-wise in the float field."""
    return px4_params.decode(wire, ptype)
