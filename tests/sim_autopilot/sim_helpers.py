"""Test helpers for sim_autopilot: a small pymavlink client and config shortcuts."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot import Emulator, VehicleConfig

NAN = math.nan


class MavClient:
    """A GCS-like pymavlink peer on its own loopback socket, recording what it receives."""

    def __init__(self, sysid: int = 245, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.dest: tuple[str, int] | None = None
        self.routes: dict[int, int] = {}  # sysid -> emulator port
        self.msgs: dict[str, list[Any]] = defaultdict(list)
        self.arrivals: dict[str, list[float]] = defaultdict(list)
        self.cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._rx, daemon=True)
        self._thread.start()

    # pymavlink writes packed frames here
    def write(self, buf: bytes) -> None:
        assert self.dest is not None
        self.sock.sendto(buf, self.dest)

    def route(self, sysid: int) -> None:
        if sysid in self.routes:
            self.dest = ("127.0.0.1", self.routes[sysid])

    def raw(self, data: bytes) -> None:
        assert self.dest is not None
        self.sock.sendto(data, self.dest)

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            self.parser.buf = bytearray()
            self.parser.buf_index = 0
            self.parser.expected_length = mavlink.HEADER_LEN_V1 + 2
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    continue
                now = time.monotonic()
                with self.cond:
                    self.msgs[m.get_type()].append(m)
                    self.arrivals[m.get_type()].append(now)
                    self.cond.notify_all()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        self.sock.close()

    def clear(self, kind: str | None = None) -> None:
        with self.cond:
            if kind is None:
                self.msgs.clear()
                self.arrivals.clear()
            else:
                self.msgs.pop(kind, None)
                self.arrivals.pop(kind, None)

    def wait(
        self, kind: str, pred: Callable[[Any], bool] = lambda m: True, timeout: float = 3.0
    ) -> Any:
        """The first message of this type (received from now on or already stored and
        unconsumed) that satisfies pred; AssertionError on timeout."""
        end = time.monotonic() + timeout
        seen = 0
        with self.cond:
            while True:
                lst = self.msgs.get(kind, [])
                for m in lst[seen:]:
                    if pred(m):
                        return m
                seen = len(lst)
                left = end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {kind} matching within {timeout} s")
                self.cond.wait(left)

    def count(self, kind: str, sysid: int | None = None) -> int:
        with self.cond:
            return sum(
                1 for m in self.msgs.get(kind, []) if sysid is None or m.get_srcSystem() == sysid
            )

    def command(self, sysid: int, cmd: int, *params: float, timeout: float = 3.0) -> Any:
        """COMMAND_LONG and its COMMAND_ACK (from the target's sysid/compid)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.clear("COMMAND_ACK")
        self.route(sysid)
        self.mav.command_long_send(sysid, 1, cmd, 0, *p)
        return self.wait(
            "COMMAND_ACK",
            lambda m: m.command == cmd and m.get_srcSystem() == sysid,
            timeout,
        )

    def setpoint(
        self,
        sysid: int,
        type_mask: int,
        pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
        vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
        acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
        frame: int = 1,
        time_boot_ms: int = 0,
        yaw: float = 0.0,
        yaw_rate: float = 0.0,
    ) -> None:
        self.route(sysid)
        self.mav.set_position_target_local_ned_send(
            time_boot_ms, sysid, 1, frame, type_mask, *pos, *vel, *acc, yaw, yaw_rate
        )

    def heartbeat(self, sysid: int) -> Any:
        return self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == sysid)


def free_ports(n: int) -> list[int]:
    """n currently free UDP ports on loopback (bound and released)."""
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def two_vehicles(**kw: Any) -> tuple[VehicleConfig, VehicleConfig]:
    return (VehicleConfig(**kw), VehicleConfig(start_ned=(0.0, 2.0, 0.0), **kw))


def to(client: MavClient, emu: Emulator, i: int) -> MavClient:
    """Point the client's outgoing frames at vehicle i."""
    client.dest = ("127.0.0.1", emu.ports[i])
    return client
