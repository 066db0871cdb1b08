"""Helpers for the reliability tests: MAVLink frames, loopback sockets, bounded receives."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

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


class Client:
    """A ground-side pymavlink peer on its own loopback socket; records what it receives."""

    def __init__(self, dest: tuple[str, int], sysid: int = 245, compid: int = 190) -> None:
        self.sock = udp_socket()
        self.port = self.sock.getsockname()[1]
        self.dest = dest
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.got: list[tuple[float, object]] = []
        self.cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._rx, daemon=True)
        self._thread.start()

    def write(self, buf: bytes) -> None:  # pymavlink writes packed frames here
        self.sock.sendto(buf, self.dest)

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            now = time.monotonic()
            with self.cond:
                self.got.extend((now, m) for m in parse_valid(data))
                self.cond.notify_all()

    def wait(self, pred: Callable[[Any], bool], timeout: float = 3.0, start: int = 0) -> Any:
        """The first received message (from index `start`) with pred true; None on timeout."""
        end = time.monotonic() + timeout
        seen = start
        with self.cond:
            while True:
                for _, m in self.got[seen:]:
                    if pred(m):
                        return m
                seen = len(self.got)
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)

    def types(self) -> list[str]:
        with self.cond:
            return [m.get_type() for _, m in self.got]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        self.sock.close()


class Collector:
    """Receives on a socket in a thread, stamping each datagram on arrival."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.got: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._rx, daemon=True)
        self._thread.start()

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            self.got.append((time.monotonic(), data))

    def stop(self, quiet_s: float = 0.3) -> list[tuple[float, bytes]]:
        """Wait until nothing arrived for quiet_s (at most 10 s), then stop."""
        end = time.monotonic() + 10.0
        n = -1
        while time.monotonic() < end and n != len(self.got):
            n = len(self.got)
            time.sleep(quiet_s)
        self._stop.set()
        self._thread.join(timeout=1)
        return list(self.got)
