"""A small MAVLink router on loopback UDP: several autopilots' links merged into one endpoint.

What mavlink-router or MAVProxy do for a ground computer, reduced to what the tests and a
SITL set-up need: each autopilot keeps its own UDP link (PX4 SITL instance N sends to
127.0.0.1:14540+N and listens on 14580+N); the ground side (the bridge, a GCS) sees all of
them on one port and tells them apart by system id.

    autopilot 0 ──> vehicle bind 0 ─┐                      ┌─> ground (fixed, or the last
    autopilot 1 ──> vehicle bind 1 ─┤ Router (one thread)  │   address that sent to listen)
                                    └── frames, unchanged ─┘
    ground ──> listen ──> each frame to the autopilot whose system id it targets
                          (target system 0 or none: to every autopilot)

Frames pass byte for byte (signatures stay valid). Down traffic goes out as it came, one
datagram each; up datagrams are split into frames (pymavlink, robust parsing), each sent
to the link where its target system was heard (learned from that link's traffic); a frame
for a system not heard yet, or for none, goes to every link. Everything is 127.0.0.1.
"""

from __future__ import annotations

import argparse
import contextlib
import select
import socket
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from mavwire.signing import frame_info

LOOPBACK = "127.0.0.1"
Addr = tuple[str, int]


@dataclass(frozen=True)
class VehicleSide:
    """One autopilot's link: we bind `bind` (where it sends) and send to `target`."""

    bind: int
    target: int


def px4_sitl(instance: int) -> VehicleSide:
    """PX4 SITL instance N's offboard link: it sends to 14540+N and listens on 14580+N."""
    if not 0 <= instance <= 9:
        raise ValueError(f"instance: must be in [0, 9] (got {instance})")
    return VehicleSide(bind=14540 + instance, target=14580 + instance)


class Router:
    """Merge `vehicles`' links into one UDP endpoint bound at `listen` (0: a free port)."""

    def __init__(
        self, vehicles: list[VehicleSide], listen: int = 0, ground: int | None = None
    ) -> None:
        if not vehicles:
            raise ValueError("vehicles: need at least one")
        self.vehicles = list(vehicles)
        self.ground_fixed: Addr | None = None if ground is None else (LOOPBACK, ground)
        self.ground_peer: Addr | None = None
        self.socks: list[socket.socket] = []
        try:
            self.listen = self._bind(listen)
            self.sides = [self._bind(v.bind) for v in self.vehicles]
        except OSError:
            self.close()
            raise
        self.sysid_side: dict[int, int] = {}  # system id -> index of the link it is heard on
        self.down: Counter[int] = Counter()  # datagrams from each autopilot link
        self.up: Counter[str] = Counter()  # frames to "i" / "all" / "bad"
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _bind(self, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socks.append(s)
        s.bind((LOOPBACK, port))
        s.setblocking(False)
        return s

    @property
    def listen_port(self) -> int:
        return int(self.listen.getsockname()[1])

    @property
    def side_ports(self) -> list[int]:
        return [int(s.getsockname()[1]) for s in self.sides]

    def start(self) -> Router:
        self._thread = threading.Thread(target=self._run, name="mav-router", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.close()

    def close(self) -> None:
        for s in self.socks:
            s.close()

    def __enter__(self) -> Router:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- the loop --------------------------------------------------------------------
    def _run(self) -> None:
        socks = [self.listen, *self.sides]
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select(socks, [], [], 0.05)
            except (OSError, ValueError):
                return
            for s in readable:
                while True:
                    try:
                        data, addr = s.recvfrom(65535)
                    except (BlockingIOError, InterruptedError, OSError):
                        break
                    if s is self.listen:
                        self._from_ground(data, addr)
                    else:
                        self._from_vehicle(self.sides.index(s), data)

    def _from_vehicle(self, i: int, data: bytes) -> None:
        info = frame_info(data)
        if info is not None:
            self.sysid_side[info.sysid] = i
        self.down[i] += 1
        ground = self.ground_fixed or self.ground_peer
        if ground is not None:
            with contextlib.suppress(OSError):
                self.listen.sendto(data, ground)

    def _from_ground(self, data: bytes, addr: Addr) -> None:
        if self.ground_fixed is None:
            self.ground_peer = addr
        p = self._parser
        p.buf, p.buf_index, p.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage
            msgs = []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.up["bad"] += 1
                continue
            frame = bytes(msg.get_msgbuf())
            side = self.sysid_side.get(int(getattr(msg, "target_system", 0) or 0))
            targets = range(len(self.sides)) if side is None else (side,)
            self.up["all" if side is None else str(side)] += 1
            for k in targets:
                with contextlib.suppress(OSError):
                    self.sides[k].sendto(frame, (LOOPBACK, self.vehicles[k].target))

    def counters(self) -> dict[str, Any]:
        return {
            "down_datagrams": {str(k): v for k, v in self.down.items()},
            "up_frames": dict(self.up),
            "systems": {str(k): v for k, v in sorted(self.sysid_side.items())},
        }


def main(argv: list[str] | None = None) -> int:
    """`python -m sim_autopilot.router --px4 0,1 --listen 14600`: PX4 SITL instances 0 and 1
    on one UDP port (a client: `tandem fly --link udpout:127.0.0.1:14600`)."""
    ap = argparse.ArgumentParser(prog="python -m sim_autopilot.router", description=__doc__)
    ap.add_argument("--px4", default="0,1", help="PX4 SITL instances to merge (default 0,1)")
    ap.add_argument("--listen", type=int, default=14600, help="the one ground port")
    ap.add_argument("--ground", type=int, default=None, help="send to this port (else peer)")
    args = ap.parse_args(argv)
    try:
        sides = [px4_sitl(int(x)) for x in args.px4.split(",")]
        router = Router(sides, args.listen, args.ground).start()
    except (ValueError, OSError) as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    print(f"READY listen {LOOPBACK}:{router.listen_port}", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        router.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
