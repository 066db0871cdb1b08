"""The MAVLink side of one emulated vehicle: socket, parser, handlers, telemetry streams.

Like PX4 SITL instance i, the endpoint binds one UDP port and sends every message to its
configured target (127.0.0.1:14540+i by default) and to the last address that sent it a
valid frame. In one-link mode all endpoints share one socket (a MAVLink router's or a
radio's single endpoint): every datagram reaches every vehicle, each handles what is
addressed to it (target system 0 or its own) and signs with its own key.

Each datagram is parsed on its own (pymavlink, robust parsing), so a
truncated or corrupt frame never swallows the next one. Messages are handled with PX4's
semantics (see docs/px4-mavlink.md); the vehicle state lives in the node (`Node` in node.py).

With signing (`mavwire.signing`), everything sent is signed, and each received frame
is checked before anything else looks at it: a refused frame is dropped silently, as PX4's
parser drops it (no COMMAND_ACK, no state change, no proof of life, not taken as the peer
address), and counted in `signing.counters`.

Over 500 lines because it holds one handler per MAVLink message PX4 answers, all over the
same socket, parser and stream state.
"""

from __future__ import annotations

import contextlib
import math
import socket
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from mavwire.signing import LinkSigning
from sim_autopilot import commander as cm
from sim_autopilot import geo
from sim_autopilot.params import SPEC_BY_NAME, SPECS, decode_wire, encode_wire
from sim_autopilot.setpoint import parse_setpoint

if TYPE_CHECKING:
    from sim_autopilot.node import Node

MSG = mavlink
# Streams: message id -> default rate [Hz] (PX4's API-port rates; LOCAL_POSITION_NED 50).
DEFAULT_RATES_HZ: dict[int, float] = {
    MSG.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    MSG.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    MSG.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    MSG.MAVLINK_MSG_ID_ALTITUDE: 10.0,
    MSG.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    MSG.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    MSG.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    MSG.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.5,
    MSG.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,
}
REQUESTABLE = set(DEFAULT_RATES_HZ) | {MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

CAPABILITIES = (
    MSG.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MSG.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | MSG.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | MSG.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
FLIGHT_SW_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | 255  # 1.16.0 official
FORCE_MAGIC = 21196
SECOND_ACK_US = 8_000  # PX4 v1.16 answers DO_SET_MODE a second time, ~8 ms after the first
SENSORS = 0x3FFFFFFF & ~0  # gyro, accel, mag, baro, gps, ... all present
PREARM_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
DATAGRAM_MAX = 1400  # bytes of frames per UDP datagram (under a 1500-byte Ethernet MTU)


def _i32(x: float) -> int:
    return int(max(-(2**31), min(2**31 - 1, round(x))))


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))


class _Sink:
    """File-like object pymavlink writes packed frames to; fans out to the targets."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint

    def write(self, buf: bytes) -> None:
        self.endpoint.transmit(buf)


class Endpoint:
    """One vehicle's MAVLink endpoint (PX4 semantics on the wire)."""

    def __init__(
        self,
        node: Node,
        host: str,
        bind_port: int,
        target: tuple[str, int] | None,
        lockstep: bool,
        signing: LinkSigning | None = None,
        sock: socket.socket | None = None,
    ) -> None:
        self.node = node
        if sock is None:  # a port of its own (PX4 SITL); else one shared by all (a router)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind((host, bind_port))
            sock.setblocking(False)
        self.sock = sock
        self.port: int = self.sock.getsockname()[1]
        self.target = target
        self.peer: tuple[str, int] | None = None
        self.lockstep = lockstep
        self.mav = MSG.MAVLink(_Sink(self), srcSystem=node.sysid, srcComponent=node.compid)
        self.mav.robust_parsing = True
        self.signing = signing
        if signing is not None:
            signing.sign_outgoing(self.mav)
        # The parser has no key: pymavlink does no signature checks of its own here.
        self.parser = MSG.MAVLink(None, srcSystem=node.sysid, srcComponent=node.compid)
        self.parser.robust_parsing = True
        self.interval_us: dict[int, int] = {
            mid: round(1e6 / hz) for mid, hz in DEFAULT_RATES_HZ.items()
        }
        self.next_due_us: dict[int, int] = dict.fromkeys(self.interval_us, 0)
        self.muted = False
        self.deaf = False
        self.last_lpn_ms = -1
        self.released = False
        self.sent: dict[int, int] = {}
        self.received = 0
        self.rejected = 0
        # answers due later: (due us, command, result, to sysid, to compid)
        self.pending_acks: list[tuple[int, int, int, int, int]] = []
        self.sp_reject_reasons: dict[str, int] = {}
        self._batch: list[bytes] | None = None

    # -- transport -------------------------------------------------------------------
    def transmit(self, buf: bytes) -> None:
        if self.muted:
            return
        if self._batch is not None:  # inside after_step: one datagram per step (below)
            self._batch.append(buf)
            return
        self._sendto(buf)

    def _sendto(self, buf: bytes) -> None:
        addrs = [self.target] if self.target is not None else []
        if self.peer is not None and self.peer != self.target:
            addrs.append(self.peer)
        for addr in addrs:
            # A peer gone or a full buffer drops the datagram, as on a real UDP link.
            with contextlib.suppress(OSError):
                self.sock.sendto(buf, addr)

    def send(self, msg: Any) -> None:
        if self.signing is not None:
            self.signing.before_send(self.mav)
        self.mav.send(msg)
        mid = msg.get_msgId()
        self.sent[mid] = self.sent.get(mid, 0) + 1

    def close(self) -> None:
        self.sock.close()

    def drain(self, t_us: int) -> None:
        """Read and handle every datagram waiting on the socket."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.deaf:
                continue
            self.datagram(data, addr, t_us)

    def datagram(self, data: bytes, addr: tuple[str, int], t_us: int) -> None:
        p = self.parser
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = MSG.HEADER_LEN_V1 + 2
        p.have_prefix_error = False
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage
            self.rejected += 1
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.rejected += 1
                continue
            if self.signing is not None and not self.signing.accepts(msg.get_msgbuf()):
                continue
            self.received += 1
            self.peer = addr
            self.handle(msg, t_us)

    # -- incoming --------------------------------------------------------------------
    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.node.sysid):
            return False
        return target_component is None or target_component in (0, self.node.compid)

    def handle(self, msg: Any, t_us: int) -> None:
        mid = msg.get_msgId()
        handler = _HANDLERS.get(mid)
        if handler is not None:
            handler(self, msg, t_us)

    def _on_command_long(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        self._command(msg, msg.command, params, t_us)

    def _on_command_int(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z)
        self._command(msg, msg.command, params, t_us)

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self.send(
            self.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _command(self, msg: Any, command: int, p: tuple[float, ...], t_us: int) -> None:
        node = self.node
        c = node.commander
        result = cm.UNSUPPORTED
        after: Any = None
        if command == MSG.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
                result = cm.DENIED
            else:
                forced = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
                result = c.arm(t_us, forced) if p[0] == 1.0 else c.disarm(forced)
                if result == cm.ACCEPTED and p[0] == 1.0:
                    node.on_armed()
        elif command == MSG.MAV_CMD_DO_SET_MODE:
            result = self._set_mode_params(p[0], p[1], p[2], t_us)
            if result == cm.ACCEPTED:
                # PX4 v1.16 answers DO_SET_MODE twice, ~8 ms apart
                self.pending_acks.append(
                    (t_us + SECOND_ACK_US, command, result, msg.get_srcSystem(),
                     msg.get_srcComponent())
                )  # fmt: skip
        elif command == MSG.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            if math.isnan(alt):
                result = c.takeoff(None, node.home_global[2], node.origin.alt_m)
            elif not math.isfinite(alt):
                result = cm.DENIED
            else:
                result = c.takeoff(alt, node.home_global[2], node.origin.alt_m)
        elif command == MSG.MAV_CMD_NAV_LAND:
            result = c.land()
        elif command == MSG.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = c.rtl()
        elif command == MSG.MAV_CMD_DO_FLIGHTTERMINATION:
            result = c.terminate() if math.isfinite(p[0]) and p[0] > 0.5 else cm.DENIED
        elif command == MSG.MAV_CMD_REQUEST_MESSAGE:
            mid = self._msg_id(p[0])
            if mid is None or mid not in REQUESTABLE:
                result = cm.DENIED
            else:
                result = cm.ACCEPTED
                after = mid
        elif command == MSG.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = cm.ACCEPTED
            after = MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        elif command == MSG.MAV_CMD_GET_HOME_POSITION:
            result = cm.ACCEPTED
            after = MSG.MAVLINK_MSG_ID_HOME_POSITION
        elif command == MSG.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(p[0], p[1], t_us)
        elif command == MSG.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = self._msg_id(p[0])
            if mid is None:
                result = cm.DENIED
            else:
                result = cm.ACCEPTED
                after = ("interval", mid)
        elif command == MSG.MAV_CMD_DO_SET_HOME:
            result = self._set_home(p)
        self._ack(msg, command, result)
        if isinstance(after, int):
            self.publish(after, t_us)
        elif isinstance(after, tuple):
            self.send(
                self.mav.message_interval_encode(after[1], self.interval_us.get(after[1], -1))
            )
        if c.changed:
            self.heartbeat_now(t_us)

    @staticmethod
    def _msg_id(x: float) -> int | None:
        if not math.isfinite(x) or x != int(x) or not 0 <= x <= 2**24 - 1:
            return None
        return int(x)

    def _set_mode_params(self, base: float, main: float, sub: float, t_us: int) -> int:
        vals = (base, main, sub)
        if not all(math.isfinite(x) and x == int(x) and 0 <= x <= 255 for x in vals):
            return cm.DENIED
        return self.node.commander.set_mode(t_us, int(base), int(main), int(sub))

    def _set_interval(self, mid_f: float, interval: float, t_us: int) -> int:
        mid = self._msg_id(mid_f)
        if mid is None or not math.isfinite(interval) or interval < -1 or interval > 1e8:
            return cm.DENIED
        if mid not in DEFAULT_RATES_HZ:
            return cm.FAILED
        if interval == -1:
            self.interval_us[mid] = 0
        elif interval == 0:
            self.interval_us[mid] = round(1e6 / DEFAULT_RATES_HZ[mid])
        else:
            self.interval_us[mid] = max(1, int(interval))
        self.next_due_us[mid] = t_us
        return cm.ACCEPTED

    def _set_home(self, p: tuple[float, ...]) -> int:
        node = self.node
        if math.isfinite(p[0]) and p[0] > 0.5:
            node.set_home_here()
            return cm.ACCEPTED
        lat, lon, alt = p[4], p[5], p[6]
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
            return cm.DENIED
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -1000 <= alt <= 10000):
            return cm.DENIED
        node.set_home_global(lat, lon, alt)
        return cm.ACCEPTED

    def _on_set_mode(self, msg: Any, t_us: int) -> None:
        if msg.target_system != self.node.sysid:
            return
        custom = msg.custom_mode
        main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
        result = self.node.commander.set_mode(t_us, msg.base_mode, main, sub)
        self._ack(msg, MSG.MAV_CMD_DO_SET_MODE, result)
        if self.node.commander.changed:
            self.heartbeat_now(t_us)

    def _on_setpoint(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        sp = parse_setpoint(
            time_boot_ms=msg.time_boot_ms,
            frame=msg.coordinate_frame,
            type_mask=msg.type_mask,
            pos=(msg.x, msg.y, msg.z),
            vel=(msg.vx, msg.vy, msg.vz),
            acc=(msg.afx, msg.afy, msg.afz),
            yaw=msg.yaw,
            yaw_rate=msg.yaw_rate,
            vehicle_yaw=self.node.vehicle.yaw,
        )
        if isinstance(sp, str):
            self.sp_reject_reasons[sp] = self.sp_reject_reasons.get(sp, 0) + 1
            return
        self.node.commander.on_setpoint(sp, t_us)
        self.node.got_setpoint = True
        if sp.stamp_ms >= self.last_lpn_ms:
            self.released = True

    def _on_param_request_list(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        for i in range(len(SPECS)):
            self._param_value(i)

    def _on_param_request_read(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        if msg.param_index >= 0:
            if msg.param_index < len(SPECS):
                self._param_value(msg.param_index)
            return
        name = _param_name(msg.param_id)
        if name in SPEC_BY_NAME:
            self._param_value(self.node.params.index(name))

    def _on_param_set(self, msg: Any, t_us: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        name = _param_name(msg.param_id)
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            self.send(self.mav.statustext_encode(4, f"[pm] unknown param: {name}"[:50].encode()))
            return
        value = decode_wire(spec, msg.param_value, msg.param_type)
        if value is not None:
            self.node.set_param(name, value)  # invalid values leave the parameter unchanged
        self._param_value(self.node.params.index(name))  # echo the value in force

    def _param_value(self, index: int) -> None:
        spec = SPECS[index]
        value = self.node.params[spec.name]
        self.send(
            self.mav.param_value_encode(
                spec.name.encode(), encode_wire(spec, value), spec.ptype, len(SPECS), index
            )
        )

    def _on_ping(self, msg: Any, t_us: int) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self.send(
                self.mav.ping_encode(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )

    def _on_timesync(self, msg: Any, t_us: int) -> None:
        if msg.tc1 == 0:
            self.send(self.mav.timesync_encode(max(1, t_us * 1000), msg.ts1))  # 0 means a request

    # -- outgoing --------------------------------------------------------------------
    def heartbeat_now(self, t_us: int) -> None:
        self.node.commander.changed = False
        self.publish(MSG.MAVLINK_MSG_ID_HEARTBEAT, t_us)

    def after_step(self, t_us: int) -> None:
        """Send what is due at sim time t_us (and LOCAL_POSITION_NED every step in lockstep).

        As PX4's MAVLink module does, the frames of one iteration leave together, packed
        into datagrams of at most `DATAGRAM_MAX` bytes: one send per step, not per frame.
        """
        self._batch = []
        try:
            self._due(t_us)
        finally:
            batch, self._batch = self._batch, None
            chunk = b""
            for buf in batch:
                if chunk and len(chunk) + len(buf) > DATAGRAM_MAX:
                    self._sendto(chunk)
                    chunk = b""
                chunk += buf
            if chunk:
                self._sendto(chunk)

    def _due(self, t_us: int) -> None:
        due = [a for a in self.pending_acks if a[0] <= t_us]
        self.pending_acks = [a for a in self.pending_acks if a[0] > t_us]
        for _, command, result, sysid, compid in due:
            self.send(self.mav.command_ack_encode(command, result, 0, 0, sysid, compid))
        if self.node.commander.changed:
            self.heartbeat_now(t_us)
        for mid, interval in self.interval_us.items():
            if mid == MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED and self.lockstep:
                continue
            if interval <= 0 or t_us < self.next_due_us[mid]:
                continue
            if mid == MSG.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT and not self.node.coupled:
                continue
            self.publish(mid, t_us)
            nxt = self.next_due_us[mid] + interval
            self.next_due_us[mid] = nxt if nxt > t_us else t_us + interval
        if self.lockstep:
            self.publish(MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED, t_us)

    def publish(self, mid: int, t_us: int) -> None:
        """Send one message of the given id from the current state."""
        build = _BUILDERS.get(mid)
        if build is not None:
            self.send(build(self, t_us))
            if mid == MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                ms = t_us // 1000
                if ms != self.last_lpn_ms:
                    self.released = False
                self.last_lpn_ms = ms

    def _heartbeat(self, t_us: int) -> Any:
        c = self.node.commander
        base = MSG.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.armed:
            base |= MSG.MAV_MODE_FLAG_SAFETY_ARMED
        main, sub = c.mode
        return self.mav.heartbeat_encode(
            MSG.MAV_TYPE_QUADROTOR,
            MSG.MAV_AUTOPILOT_PX4,
            base,
            (main << 16) | (sub << 24),
            c.system_status(),
        )

    def _sys_status(self, t_us: int) -> Any:
        health = SENSORS if self.node.commander.ready else SENSORS & ~PREARM_BIT
        return self.mav.sys_status_encode(
            SENSORS, SENSORS, health, 250, 16200, 1000, 90, 0, 0, 0, 0, 0, 0
        )

    def _extended_sys_state(self, t_us: int) -> Any:
        return self.mav.extended_sys_state_encode(0, self.node.commander.landed_state())

    def _local_position(self, t_us: int) -> Any:
        p, v = self.node.estimate()
        return self.mav.local_position_ned_encode(t_us // 1000, p[0], p[1], p[2], v[0], v[1], v[2])

    def _global_position(self, t_us: int) -> Any:
        node = self.node
        p, v = node.estimate()
        lat, lon = geo.reproject(node.origin, p[0], p[1])
        alt = node.origin.alt_m - p[2]
        hdg = math.degrees(node.vehicle.yaw) % 360.0
        return self.mav.global_position_int_encode(
            t_us // 1000,
            _i32(lat * 1e7),
            _i32(lon * 1e7),
            _i32(alt * 1000),
            _i32((alt - node.home_global[2]) * 1000),
            _i16(v[0] * 100),
            _i16(v[1] * 100),
            _i16(v[2] * 100),
            round(hdg * 100) % 36000,
        )

    def _gps_raw(self, t_us: int) -> Any:
        node = self.node
        # the receiver's fix is the truth, whatever the estimate (its drift fault) says
        p, v = node.pos_local(), node.estimate()[1]
        lat, lon = geo.reproject(node.origin, p[0], p[1])
        alt = node.origin.alt_m - p[2]
        vel = math.hypot(v[0], v[1])
        cog = math.degrees(math.atan2(v[1], v[0])) % 360.0
        return self.mav.gps_raw_int_encode(
            t_us, 3, _i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000), 70, 90,
            min(65534, int(vel * 100)), int(cog * 100) % 36000, 12,
        )  # fmt: skip

    def _attitude(self, t_us: int) -> Any:
        veh = self.node.vehicle
        roll, pitch = veh.attitude()
        return self.mav.attitude_encode(t_us // 1000, roll, pitch, veh.yaw, 0.0, 0.0, veh.yaw_rate)

    def _altitude(self, t_us: int) -> Any:
        node = self.node
        p, _ = node.estimate()
        amsl = node.origin.alt_m - p[2]
        rel = amsl - node.home_global[2]
        clearance = node.height_above_ground()
        # altitude_monotonic is the barometer, as PX4 sends it: the true altitude, whatever
        # the estimate (its drift fault) says (guidance.baro corrects the estimate by it)
        baro = node.origin.alt_m - node.pos_local()[2]
        return self.mav.altitude_encode(t_us, baro, amsl, -p[2], rel, math.nan, clearance)

    def _home(self, t_us: int) -> Any:
        node = self.node
        lat, lon, alt = node.home_global
        h = node.commander.home
        return self.mav.home_position_encode(
            _i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000), h[0], h[1], h[2],
            (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, t_us,
        )  # fmt: skip

    def _origin(self, t_us: int) -> Any:
        o = self.node.origin
        return self.mav.gps_global_origin_encode(
            _i32(o.lat_deg * 1e7), _i32(o.lon_deg * 1e7), _i32(o.alt_m * 1000), t_us
        )

    def _position_target(self, t_us: int) -> Any:
        t = self.node.targets
        nan = math.nan
        mask = 0
        vals = []
        for k, vec in enumerate((t.pos, t.vel, t.acc) if t is not None else ((None,) * 3,) * 3):
            for i in range(3):
                if vec[i] is None:
                    mask |= 1 << (3 * k + i)
                    vals.append(nan)
                else:
                    vals.append(vec[i])
        yaw = t.yaw if t is not None and t.yaw is not None else nan
        yaw_rate = t.yaw_rate if t is not None and t.yaw_rate is not None else nan
        if math.isnan(yaw):
            mask |= 1 << 10
        if math.isnan(yaw_rate):
            mask |= 1 << 11
        return self.mav.position_target_local_ned_encode(
            t_us // 1000, 1, mask, *vals, yaw, yaw_rate
        )

    def _link(self, t_us: int) -> Any:
        return self.mav.named_value_float_encode(t_us // 1000, b"LINK_N", self.node.link_force())

    def _version(self, t_us: int) -> Any:
        sysid = self.node.sysid
        return self.mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
            0, 0, 0x54414E44454D0000 + sysid,
        )  # fmt: skip


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


_HANDLERS = {
    MSG.MAVLINK_MSG_ID_COMMAND_LONG: Endpoint._on_command_long,
    MSG.MAVLINK_MSG_ID_COMMAND_INT: Endpoint._on_command_int,
    MSG.MAVLINK_MSG_ID_SET_MODE: Endpoint._on_set_mode,
    MSG.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: Endpoint._on_setpoint,
    MSG.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: Endpoint._on_param_request_list,
    MSG.MAVLINK_MSG_ID_PARAM_REQUEST_READ: Endpoint._on_param_request_read,
    MSG.MAVLINK_MSG_ID_PARAM_SET: Endpoint._on_param_set,
    MSG.MAVLINK_MSG_ID_PING: Endpoint._on_ping,
    MSG.MAVLINK_MSG_ID_TIMESYNC: Endpoint._on_timesync,
}

_BUILDERS = {
    MSG.MAVLINK_MSG_ID_HEARTBEAT: Endpoint._heartbeat,
    MSG.MAVLINK_MSG_ID_SYS_STATUS: Endpoint._sys_status,
    MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: Endpoint._extended_sys_state,
    MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: Endpoint._local_position,
    MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: Endpoint._global_position,
    MSG.MAVLINK_MSG_ID_GPS_RAW_INT: Endpoint._gps_raw,
    MSG.MAVLINK_MSG_ID_ATTITUDE: Endpoint._attitude,
    MSG.MAVLINK_MSG_ID_ALTITUDE: Endpoint._altitude,
    MSG.MAVLINK_MSG_ID_HOME_POSITION: Endpoint._home,
    MSG.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: Endpoint._origin,
    MSG.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: Endpoint._position_target,
    MSG.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: Endpoint._link,
    MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION: Endpoint._version,
}
