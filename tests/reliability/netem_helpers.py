"""Helpers for the reliability tests: MAVLink frames, loopback sockets, bounded receives."""

from __future__ import annotations

import math
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

SETPOINT = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT


def encoder(sysid: int = 245, compid: int = 190) -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def setpoint_frame(mav: mavlink.MAVLink, i: int) -> bytes:
    """A SET_POSITION_TARGET_LOCAL_NED frame that carries its index in time_boot_ms."""
    msg = mav.set_position_target_local_ned_encode(i, 1, 1, 1, 0x0FF8, 0.0, 0.0, -5.0,
                                                   *([0.0] * 8))  # fmt: skip
    return bytes(msg.pack(mav))


def heartbeat_frame(mav: mavlink.MAVLink, i: int) -> bytes:
    """A HEARTBEAT frame that carries its index in custom_mode."""
    return bytes(mav.heartbeat_encode(6, 8, 0, i, 0).pack(mav))


def parse_valid(data: bytes) -> list[object]:
    """The messages a receiver accepts from one datagram (CRC checked, BAD_DATA dropped)."""
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    try:
        msgs = p.parse_buffer(data) or []
    except Exception:
        return []
    return [m for m in msgs if m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNK")]


def udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.05)
    return s


def addr_of(s: socket.socket) -> tuple[str, int]:
    return s.getsockname()


def recv_until_quiet(
    s: socket.socket, quiet_s: float = 0.3, limit_s: float = 10.0
) -> list[tuple[float, bytes]]:
    """(arrival time, datagram) until nothing arrives for quiet_s (at most limit_s)."""
    out: list[tuple[float, bytes]] = []
    end = time.monotonic() + limit_s
    last = time.monotonic()
    while time.monotonic() < end and time.monotonic() - last < quiet_s:
        try:
            data, _ = s.recvfrom(65535)
        except (TimeoutError, BlockingIOError):
            continue
        last = time.monotonic()
        out.append((last, data))
    return out


def binomial_bound(n: int, p: float, z: float = 4.5) -> float:
    """Half-width of a z-sigma normal interval of a binomial count."""
    return z * math.sqrt(n * p * (1 - p)) + 1.0
