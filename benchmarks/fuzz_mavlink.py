"""Fuzzing the emulator's MAVLink receive path: the case generator, the oracle, the runner.

Every case is a function of (seed, index) alone (`make_case`), so a finding is reproduced
from two integers. Kinds (each drawn with equal probability):

    random        random bytes (1-300)
    bitflip       a state-changing frame with 1-3 bits flipped (CRC-16 catches them all)
    truncated     a state-changing frame cut short (also: signed flag set, signature missing)
    absurd        valid-CRC frames whose used fields are NaN, inf, huge or out of range
    wrong_target  valid state-changing frames for another system or component
    oversized     valid-CRC frames with an absurd payload padded to 255 bytes
                  (oversized_frame), or one datagram of up to 60 kB of junk and broken
                  frames (oversized_datagram)
    bad_flags     valid CRC but incompatibility flags pymavlink must refuse, or
                  a MAVLink 2 signature block (random) on an absurd frame
    unknown_id    a well-formed frame of a message id the dialect does not know

All of them must be rejected: after each one the vehicle's state (commander, parameters,
stream intervals, proof-of-life and lockstep release flags) is unchanged. A case the oracle
(a fresh pymavlink parser, as the emulator uses) finds to contain a valid state-changing
frame where only bytes were expected (a CRC collision in random bytes) is counted as
`collision` and not judged. `signed_ok` frames (a signature block on a valid frame, on a
link without signing: PX4 accepts these) are sent too and only have to not raise.

Two paths (`run_fuzz`):
  * in-process: each datagram through `Endpoint.datagram` under the emulator's lock, the
    state compared before/after that one datagram, memory traced (tracemalloc);
  * UDP: the same datagrams to the running emulator's port, paced below the socket buffer;
    then: no error in the loop, state unchanged, telemetry kept its rate, a valid command
    is still answered.

Over 500 lines because the frame builders, the mutation kinds and both oracles (in process
and over UDP) of one fuzz target are read together.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import random
import socket
import struct
import threading
import time
import tracemalloc
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig

M = mavlink
KINDS = (
    "random",
    "bitflip",
    "truncated",
    "absurd",
    "wrong_target",
    "oversized",
    "bad_flags",
    "unknown_id",
)
BAD = (math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38)
STATE_CHANGING = {
    M.MAVLINK_MSG_ID_COMMAND_LONG,
    M.MAVLINK_MSG_ID_COMMAND_INT,
    M.MAVLINK_MSG_ID_SET_MODE,
    M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_PARAM_SET,
}
SIGNED = M.MAVLINK_IFLAG_SIGNED
FROM = ("127.0.0.1", 45454)  # the address in-process datagrams claim to come from


@dataclass(frozen=True)
class Case:
    seed: int
    index: int
    kind: str
    data: bytes
    must_reject: bool = True  # False: signed_ok (a valid frame that may be accepted)


# -- frame builders -------------------------------------------------------------------


def packer(rng: random.Random) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=rng.choice((245, 255, 1, 0)), srcComponent=190)
    mav.seq = rng.randrange(256)
    return mav


def v2_frame(
    msgid: int,
    payload: bytes,
    *,
    crc_extra: int | None = None,
    incompat: int = 0,
    sysid: int = 245,
    compid: int = 190,
    seq: int = 0,
    signature: bytes = b"",
) -> bytes:
    """A MAVLink 2 frame with a correct CRC for any payload and flags."""
    if crc_extra is None:
        crc_extra = M.mavlink_map[msgid].crc_extra
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, seq, sysid, compid,
                      msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    crc = x25crc(hdr[1:] + payload + bytes([crc_extra])).crc
    return hdr + payload + struct.pack("<H", crc) + signature


def _payload(frame: bytes) -> bytes:
    return frame[10:-2] if frame[0] == 0xFD else frame[6:-2]


def state_changing(mav: M.MAVLink, sysid: int, rng: random.Random) -> Any:
    """A valid message that would change the vehicle's state if it were accepted."""
    return rng.choice(
        [
            mav.command_long_encode(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196,
                                    0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0,
                                    0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0,
                                    0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0),
            mav.command_int_encode(sysid, 1, 0, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
                                   473977420, 85455940, 500.0),
            mav.set_position_target_local_ned_encode(0, sysid, 1, 1, 0x0DF8, 1, 2, -3,
                                                     0, 0, 0, 0, 0, 0, 0, 0),
            mav.param_set_encode(sysid, 1, b"MPC_XY_VEL_MAX", 7.0, 9),
            mav.param_set_encode(sysid, 1, b"COM_OBL_RC_ACT", 5.0, 6),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 1e6,
                                    0, 0, 0, 0, 0),
            mav.set_mode_encode(sysid, 1, 0x03040000),
        ]
    )  # fmt: skip


def absurd(mav: M.MAVLink, sysid: int, rng: random.Random) -> Any:
    """A valid-CRC message addressed to the vehicle whose used fields are invalid."""
    b = rng.choice(BAD)
    v9 = [rng.choice(BAD) for _ in range(9)]
    masks = (0x0DF8, 0x0DC7, 0x0C3F, 0x0DC0, 0x0C00, 2048, 2363)
    cmd = M.MAV_CMD_COMPONENT_ARM_DISARM
    return rng.choice(
        [
            # every field a valid mask uses is bad
            mav.set_position_target_local_ned_encode(
                rng.randrange(2**32), sysid, 1, rng.choice((1, 8)), rng.choice(masks),
                *v9, 0, 0),
            # a frame PX4 drops (only LOCAL_NED 1 and BODY_NED 8)
            mav.set_position_target_local_ned_encode(
                0, sysid, 1, rng.choice((0, 2, 3, 7, 9, 12, 21, 255)), 0x0DC7,
                0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0),
            # nothing given, or FORCE with acceleration
            mav.set_position_target_local_ned_encode(
                0, sysid, 1, 1, rng.choice((0x01FF, 0x0FFF, 0x0E3F)), 0, 0, 0, 0, 0, 0,
                1, 1, 1, 0, 0),
            mav.command_long_encode(sysid, 1, cmd, 0, rng.choice((*BAD, 0.5, 7.0, -1.0)),
                                    21196, 0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1,
                                    rng.choice((*BAD, 99.0, 393216.0, 0.0, 6.5)), 0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, rng.choice(BAD), 6, 0,
                                    0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0,
                                    rng.choice(BAD[1:])),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                    rng.choice((*BAD, 32.5, -3.0, 2.0**25)),
                                    rng.choice((*BAD, -5.0, 1e9)), 0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, b, b, b),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0,
                                    rng.choice((91.0, -95.0)), 8.0, 500.0),
            mav.command_long_encode(sysid, 1, M.MAV_CMD_DO_FLIGHTTERMINATION, 0,
                                    rng.choice((*BAD[:3], 0.0, 0.4)), 0, 0, 0, 0, 0, 0),
            mav.command_long_encode(sysid, 1, rng.choice((0, 1, 31999, 65535)), 0,
                                    *[rng.choice(BAD) for _ in range(7)]),
            mav.command_int_encode(sysid, 1, 0, cmd, 0, 0, rng.choice(BAD), 0, 0, 0, 0, 0, 0),
            mav.command_int_encode(sysid, 1, 0, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
                                   rng.choice((2**31 - 1, -(2**31))), 0, b),
            mav.param_set_encode(sysid, 1, b"MPC_XY_VEL_MAX",
                                 rng.choice((*BAD, -1.0, 1e4)), 9),
            mav.param_set_encode(sysid, 1, b"COM_OBL_RC_ACT", rng.choice((*BAD, 3.5, 99.0)), 9),
            mav.param_set_encode(sysid, 1, bytes(rng.randrange(1, 256) for _ in range(16)),
                                 1.0, 9),
            mav.set_mode_encode(sysid, 1, (rng.choice((0, 8, 9, 200, 255)) << 16) | 1),
            mav.set_mode_encode(sysid, 1, (4 << 16) | (rng.choice((0, 4, 7, 9, 255)) << 24)),
        ]
    )  # fmt: skip


def wrong_target(mav: M.MAVLink, sysid: int, rng: random.Random) -> Any:
    """A valid state-changing message for another system or another component."""
    other = rng.choice([s for s in (2, 3, 7, 100, 200, 254, 255) if s != sysid])
    msg = state_changing(mav, sysid, rng)
    if msg.get_msgId() == M.MAVLINK_MSG_ID_SET_MODE or rng.random() < 0.5:
        msg.target_system = other
    else:
        msg.target_component = rng.choice((2, 99, 190, 255))
    return msg


def make_case(seed: int, index: int, sysid: int = 1) -> Case:
    """Case `index` of the stream `seed` (for vehicle `sysid`)."""
    rng = random.Random((seed << 32) | index)
    kind = KINDS[rng.randrange(len(KINDS))]
    mav = packer(rng)
    v1 = rng.random() < 0.15

    def pack(msg: Any) -> bytes:
        return bytes(msg.pack(mav, force_mavlink1=v1))

    if kind == "random":
        data = rng.randbytes(rng.randrange(1, 301))
        if rng.random() < 0.5:  # start like a frame to get past the prefix check
            data = bytes([rng.choice((0xFD, 0xFE))]) + data
    elif kind == "bitflip":
        frame = bytearray(pack(rng.choice((state_changing, absurd))(mav, sysid, rng)))
        for bit in rng.sample(range(8 * len(frame)), rng.randrange(1, 4)):
            frame[bit // 8] ^= 1 << (bit % 8)
        data = bytes(frame)
    elif kind == "truncated":
        frame = bytes(state_changing(mav, sysid, rng).pack(mav))
        if rng.random() < 0.3:  # signed flag set, signature block cut off
            mid = frame[7] | frame[8] << 8 | frame[9] << 16
            sig = rng.randbytes(rng.randrange(13))
            data = v2_frame(mid, _payload(frame), incompat=SIGNED, signature=sig)
        else:
            data = frame[: rng.randrange(1, len(frame))]
    elif kind == "absurd":
        data = pack(absurd(mav, sysid, rng))
    elif kind == "wrong_target":
        data = pack(wrong_target(mav, sysid, rng))
    elif kind == "oversized":
        if rng.random() < 0.6:
            msg = absurd(mav, sysid, rng)
            # MAVLink 2 drops trailing zero bytes: restore them before padding, or the
            # padding would fill real fields (found by seed 1, index 73174)
            full = M.mavlink_map[msg.get_msgId()].unpacker.size
            body = _payload(bytes(msg.pack(mav))).ljust(full, b"\0")
            body = body + rng.randbytes(255 - len(body))
            data = v2_frame(msg.get_msgId(), body, seq=rng.randrange(256))
            kind = "oversized_frame"
        else:
            kind = "oversized_datagram"
            parts = []
            while sum(map(len, parts)) < rng.randrange(1000, 60_000):
                frame = bytearray(state_changing(mav, sysid, rng).pack(mav))
                frame[-1] ^= 0x5A  # broken CRC
                parts.append(bytes(frame) if rng.random() < 0.5 else rng.randbytes(500))
            data = b"".join(parts)
    elif kind == "bad_flags":
        msg = absurd(mav, sysid, rng) if rng.random() < 0.5 else state_changing(mav, sysid, rng)
        body = _payload(bytes(msg.pack(mav)))
        if rng.random() < 0.5:
            flags = rng.choice((0x02, 0x04, 0x80, 0xFE, 0x03))  # unknown incompat bits
            data = v2_frame(msg.get_msgId(), body, incompat=flags)
        else:  # a signature on an unsigned link carrying an absurd frame
            msg = absurd(mav, sysid, rng)
            body = _payload(bytes(msg.pack(mav)))
            data = v2_frame(msg.get_msgId(), body, incompat=SIGNED, signature=rng.randbytes(13))
    else:  # unknown_id
        mid = rng.choice((3, 6, 13, 60000, 2**24 - 1, rng.randrange(20000, 2**24)))
        while mid in M.mavlink_map:
            mid += 1
        data = v2_frame(mid, rng.randbytes(rng.randrange(0, 256)), crc_extra=rng.randrange(256))
    return Case(seed, index, kind, data)


def signed_ok_case(seed: int, index: int, sysid: int = 1) -> Case:
    """A valid frame carrying a random signature block on an unsigned link (accepted, as
    PX4 accepts it when signing is off): it only has to not raise."""
    rng = random.Random((seed << 32) | index | (1 << 31))
    mav = packer(rng)
    msg = rng.choice(
        [
            mav.command_long_encode(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
            mav.ping_encode(rng.randrange(2**63), 0, 0, 0),
            mav.param_request_read_encode(sysid, 1, b"COM_OF_LOSS_T", -1),
            mav.heartbeat_encode(6, 8, 0, 0, 0),
        ]
    )
    body = _payload(bytes(msg.pack(mav)))
    data = v2_frame(msg.get_msgId(), body, incompat=SIGNED, signature=rng.randbytes(13))
    return Case(seed, index, "signed_ok", data, must_reject=False)


def junk_frames(case: Case) -> list[Any]:
    """The valid frames hidden in a junk case's bytes by CRC luck ([] for crafted kinds)."""
    if case.kind not in ("random", "bitflip", "truncated", "oversized_datagram"):
        return []
    p = M.MAVLink(None)
    p.robust_parsing = True
    try:
        msgs = p.parse_buffer(case.data) or []
    except Exception:
        return []
    return [m for m in msgs if m.get_type() != "BAD_DATA"]


def oracle_collision(case: Case) -> bool:
    """True when bytes meant to be junk contain a valid state-changing frame (CRC luck)."""
    return any(m.get_msgId() in STATE_CHANGING for m in junk_frames(case))


# -- the emulator side ------------------------------------------------------------------


def vehicle_state(emu: Emulator, i: int, schedule: bool = True) -> str:
    """Everything a frame could change on vehicle i (`Emulator.state_digest`)."""
    return emu.state_digest(i, schedule)


@dataclass
class Finding:
    seed: int
    index: int
    kind: str
    path: str
    what: str


@dataclass
class FuzzReport:
    frames: int = 0
    by_kind: Counter = field(default_factory=Counter)
    collisions: int = 0
    signed_ok: int = 0
    findings: list[Finding] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    memory_growth_bytes: list[int] = field(default_factory=list)  # tracemalloc, per window
    rss_growth_bytes: int = 0  # whole run, after the cases were generated
    memory_samples: list[int] = field(default_factory=list)
    telemetry_hz: float = 0.0  # LOCAL_POSITION_NED received during the UDP flood bursts
    telemetry_idle_hz: float = 0.0  # ... and in the idle windows interleaved with them
    udp_handled: int = 0
    answers_after: bool | None = None  # a valid command answered after the UDP flood

    def summary(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "by_kind": dict(sorted(self.by_kind.items())),
            "collisions_not_judged": self.collisions,
            "signed_ok_sent": self.signed_ok,
            "findings": [vars(f) for f in self.findings],
            "seconds": {k: round(v, 2) for k, v in self.seconds.items()},
            "memory_growth_bytes": self.memory_growth_bytes,
            "rss_growth_bytes": self.rss_growth_bytes,
            "telemetry_hz": round(self.telemetry_hz, 1),
            "telemetry_idle_hz": round(self.telemetry_idle_hz, 1),
            "udp_handled": self.udp_handled,
            "answers_after": self.answers_after,
        }


def fuzz_config(airborne: bool, lockstep: bool, target_port: int = -1) -> EmulatorConfig:
    v = (VehicleConfig(bind_port=0, target_port=target_port, start_ned=(0.0, 0.0, -10.0)),)
    if not airborne:
        v = (VehicleConfig(bind_port=0, target_port=target_port),)
    return EmulatorConfig(vehicles=v, airborne=airborne, lockstep=lockstep)


def inject(emu: Emulator, case: Case, report: FuzzReport) -> None:
    """One case through vehicle 0's receive path under the emulator's lock; the state is
    compared around it when it must be rejected."""
    judged = case.must_reject and not oracle_collision(case)
    with emu.paused():  # no step between the digests and the datagram
        before = vehicle_state(emu, 0) if judged else ""
        try:
            emu.inject(0, case.data, FROM)
        except Exception as exc:
            report.findings.append(
                Finding(case.seed, case.index, case.kind, "in-process", repr(exc))
            )
            return
        if judged and vehicle_state(emu, 0) != before:
            report.findings.append(
                Finding(case.seed, case.index, case.kind, "in-process", "state changed")
            )


def run_in_process(
    emu: Emulator, cases: list[Case], report: FuzzReport, traced: int = 2000, samples: int = 10
) -> None:
    """Every case through the receive path (`inject`); the last `traced` of them under
    tracemalloc (it slows Python ~10x), memory sampled `samples` times in that window."""
    t0 = time.perf_counter()
    split = max(0, len(cases) - traced)
    for case in cases[:split]:
        inject(emu, case, report)
    window = cases[split:]
    every = max(1, len(window) // samples)
    mem: list[int] = []
    tracemalloc.start()
    try:
        for k, case in enumerate(window):
            inject(emu, case, report)
            if k % every == every - 1:
                gc.collect()
                mem.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    report.seconds["in_process"] = report.seconds.get("in_process", 0.0) + (
        time.perf_counter() - t0
    )
    report.memory_samples.extend(mem)
    if len(mem) >= 3:  # from the second sample (caches warm) to the last
        report.memory_growth_bytes.append(mem[-1] - mem[1])


def rss_bytes() -> int:
    """Resident set size of this process (Linux), 0 where unknown."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def run_udp(
    cases: list[Case],
    report: FuzzReport,
    pace_every: int = 50,
    pace_s: float = 0.01,
    chunks: int = 8,
    idle_window_s: float = 0.15,
) -> None:
    """The same cases over UDP into a running (real-time) emulator, in `chunks` bursts
    each preceded by an idle window (telemetry counted in both)."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.05)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    emu = Emulator(fuzz_config(False, False, rx.getsockname()[1])).start()
    lpn = [0]
    stop = [False]

    def count() -> None:
        p = M.MAVLink(None)
        p.robust_parsing = True
        while not stop[0]:
            try:
                data, _ = rx.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            p.buf, p.buf_index, p.expected_length = bytearray(), 0, 8
            for m in p.parse_buffer(data) or []:
                if m.get_msgId() == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                    lpn[0] += 1

    th = threading.Thread(target=count, daemon=True)
    th.start()
    try:
        time.sleep(0.1)
        judged = [c for c in cases if c.must_reject and not oracle_collision(c)]
        before = vehicle_state(emu, 0, schedule=False)
        st0 = emu.stats(0)
        dest = ("127.0.0.1", emu.ports[0])
        # idle and flood windows interleaved, so a load spike on the machine hits both
        # rates alike: the ratio measures what the flood costs, not what the machine did
        idle_n = idle_s = flood_n = flood_s = 0.0
        chunks = max(1, min(chunks, len(judged)))
        per = -(-len(judged) // chunks)
        for c0 in range(0, len(judged), per):
            lpn[0] = 0
            t_idle = time.perf_counter()
            time.sleep(idle_window_s)
            idle_n += lpn[0]
            idle_s += time.perf_counter() - t_idle
            lpn[0] = 0
            t0 = time.perf_counter()
            for k, case in enumerate(judged[c0 : c0 + per]):
                tx.sendto(case.data, dest)
                if k % pace_every == pace_every - 1:
                    time.sleep(pace_s)  # below the socket buffer: every datagram is handled
            flood_n += lpn[0]
            flood_s += time.perf_counter() - t0
        time.sleep(0.2)
        report.seconds["udp"] = report.seconds.get("udp", 0.0) + flood_s
        report.telemetry_hz = flood_n / max(flood_s, 1e-9)
        report.telemetry_idle_hz = idle_n / max(idle_s, 1e-9)
        st1 = emu.stats(0)
        report.udp_handled += (st1["received"] + st1["rejected"]) - (
            st0["received"] + st0["rejected"]
        )
        after = vehicle_state(emu, 0, schedule=False)
        if emu.errors:
            report.findings.append(Finding(-1, -1, "udp", "udp", emu.errors[0][-500:]))
        if not emu.running:
            report.findings.append(Finding(-1, -1, "udp", "udp", "emulator loop stopped"))
        if after != before:
            report.findings.append(
                Finding(
                    -1,
                    -1,
                    "udp",
                    "udp",
                    "state changed over the UDP batch (the in-process findings name the case)",
                )
            )
        report.answers_after = _answers(tx, dest)
    finally:
        stop[0] = True
        th.join(timeout=1)
        emu.stop()
        rx.close()
        tx.close()


def _answers(sock: socket.socket, dest: tuple[str, int]) -> bool:
    """Does the vehicle still answer a valid command (COMMAND_ACK within 2 s)?"""
    sock.setblocking(False)
    with contextlib.suppress(OSError):  # drop the replies to the flood (a full buffer
        while True:  # would drop the answer we are waiting for)
            sock.recvfrom(65535)
    mav = M.MAVLink(None, srcSystem=245, srcComponent=190)
    sock.sendto(
        mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(
            mav
        ),
        dest,
    )
    sock.settimeout(0.1)
    end = time.monotonic() + 2.0
    p = M.MAVLink(None)
    p.robust_parsing = True
    while time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(65535)
        except (TimeoutError, OSError):
            continue
        p.buf, p.buf_index, p.expected_length = bytearray(), 0, 8
        for m in p.parse_buffer(data) or []:
            if m.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_ACK and m.command == 512:
                return m.result == M.MAV_RESULT_ACCEPTED
    return False


def generate(seed: int, n: int, signed_ok_every: int = 50) -> list[Case]:
    cases = []
    for i in range(n):
        if signed_ok_every and i % signed_ok_every == signed_ok_every - 1:
            cases.append(signed_ok_case(seed, i))
        else:
            cases.append(make_case(seed, i))
    return cases


def run_fuzz(
    n: int,
    seed: int = 1,
    udp: bool = True,
    traced: int = 1000,
    progress: Callable[[str], None] | None = None,
) -> FuzzReport:
    """n cases in-process (half on a vehicle on the ground, half airborne in lockstep
    OFFBOARD; the last `traced` of each half under tracemalloc), then the same n over UDP;
    returns the report."""
    report = FuzzReport()
    cases = generate(seed, n)
    rss0 = rss_bytes()
    report.frames = len(cases)
    for c in cases:
        report.by_kind[c.kind] += 1
        report.collisions += c.must_reject and oracle_collision(c)
        report.signed_ok += not c.must_reject
    half = len(cases) // 2
    for airborne, part in ((False, cases[:half]), (True, cases[half:])):
        emu = Emulator(fuzz_config(airborne, lockstep=airborne)).start()
        try:
            if progress:
                progress(f"in-process: {len(part)} cases, airborne={airborne}")
            run_in_process(emu, part, report, traced=traced)
            if emu.errors:
                report.findings.append(Finding(seed, -1, "loop", "in-process", emu.errors[0]))
        finally:
            emu.stop()
    if udp:
        if progress:
            progress(f"udp: {len(cases)} cases")
        run_udp(cases, report)
    report.rss_growth_bytes = rss_bytes() - rss0
    return report
