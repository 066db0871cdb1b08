"""Measure the emulator: `python -m sim_autopilot.bench [--seconds S] [--steps N]`.

1. Real time, two vehicles on the ground: the rate of every stream a client receives.
2. Lockstep, two airborne vehicles, one client answering every LOCAL_POSITION_NED pair
   with two setpoints: world steps per second of wall time.
CPU use in real-time mode is printed by `tandem emulate --duration S` (its DONE line).
"""

from __future__ import annotations

import argparse
import json
import socket
import time
from collections import Counter

from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot.config import EmulatorConfig, VehicleConfig
from sim_autopilot.emulator import Emulator


class Peer:
    """The thinnest MAVLink client: one UDP socket on 127.0.0.1, pymavlink's parser."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.port = self.sock.getsockname()[1]
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.dest: tuple[str, int] = ("127.0.0.1", 0)
        self.mav = mavlink.MAVLink(self, srcSystem=245, srcComponent=190)

    def write(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.dest)

    def recv(self) -> list:
        data, _ = self.sock.recvfrom(65535)
        self.parser.buf = bytearray()
        self.parser.buf_index = 0
        self.parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        return [m for m in self.parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def _config(peer: Peer, **kw: object) -> EmulatorConfig:
    alt = -10.0 if kw.get("airborne") else 0.0
    return EmulatorConfig(
        vehicles=(
            VehicleConfig(start_ned=(0.0, 0.0, alt), bind_port=0, target_port=peer.port),
            VehicleConfig(start_ned=(0.0, 2.0, alt), bind_port=0, target_port=peer.port),
        ),
        **kw,  # type: ignore[arg-type]
    )


def rates(seconds: float) -> dict[str, float]:
    peer = Peer()
    emu = Emulator(_config(peer)).start()
    counts: Counter[str] = Counter()
    time.sleep(0.5)
    peer.sock.setblocking(False)
    try:
        while True:  # drop what queued up before the measurement
            peer.sock.recvfrom(65535)
    except BlockingIOError:
        pass
    peer.sock.settimeout(1.0)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for m in peer.recv():
            counts[m.get_type()] += 1
    emu.stop()
    peer.sock.close()
    return {k: round(v / seconds / 2, 2) for k, v in sorted(counts.items())}  # per vehicle


def lockstep(steps: int) -> dict[str, float]:
    peer = Peer()
    emu = Emulator(_config(peer, lockstep=True, airborne=True, lockstep_timeout_s=2.0)).start()
    ports = {node.sysid: port for node, port in zip(emu.nodes, emu.ports, strict=True)}
    t = 0
    t0 = time.monotonic()
    for _ in range(steps):
        got: set[int] = set()
        while len(got) < 2:
            for m in peer.recv():
                if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms == t:
                    got.add(m.get_srcSystem())
        for sysid, port in ports.items():
            peer.dest = ("127.0.0.1", port)
            peer.mav.set_position_target_local_ned_send(
                t, sysid, 1, 1, 2363, 0, 0, -10.0, 0, 0, 0, 0.5, 0, 0, 0, 0
            )
        t += 10
    wall = time.monotonic() - t0
    stalls = emu.stats(0)["stalls"]
    emu.stop()
    peer.sock.close()
    return {"steps": steps, "wall_s": round(wall, 3), "steps_per_s": round(steps / wall, 1),
            "sim_speed_x": round(steps * 0.01 / wall, 1), "stalls": stalls}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_autopilot.bench", description=__doc__)
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--steps", type=int, default=3000)
    args = p.parse_args(argv)
    print("rates_hz_per_vehicle " + json.dumps(rates(args.seconds)))
    print("lockstep " + json.dumps(lockstep(args.steps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
