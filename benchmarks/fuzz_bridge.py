"""Fuzzing the bridge's receive paths: MAVLink telemetry into `AutopilotLink` and platform
messages into `PlatformFeed` (`python -m benchmarks.fuzz --target bridge`).

Every case is a function of (seed, index) alone. Telemetry kinds (the frame builders of
`benchmarks.fuzz_mavlink`, with the messages a vehicle sends):

    random, bitflip, truncated   junk, or a valid telemetry frame with bits flipped / cut
    absurd        valid-CRC telemetry whose used fields are NaN, inf, huge or out of range,
                  or a LOCAL_POSITION_NED older than the one held, or a GCS heartbeat
    wrong_source  valid telemetry from another system or component
    oversized     an absurd frame padded to 255 bytes, or a datagram of up to 60 kB junk
    bad_flags     unknown incompatibility flags; a random signature on an absurd frame
    unknown_id    a well-formed frame of an id the dialect does not know
    forged        (signed link only) valid telemetry with a random signature block

Each goes through `AutopilotLink.receive` (pymavlink's `recv_msg`, the signing check,
`_take`) on a link that already holds a vehicle (heartbeat, position, origin, home,
parameters); half on an unsigned link, half on one requiring signatures. The oracle: no
exception, and the link's state digest (everything the service reads) is unchanged. A
junk case that a fresh parser finds to hold a valid telemetry frame (CRC luck) is counted
as a collision and not judged.

Platform kinds: random bytes (any length, or 130 bytes with the magic), a good message
with 1-8 bits flipped, one field overwritten with NaN / inf / huge / out-of-range values,
the seq or the stamp moved back or into the future, the version / magic / clock byte
changed, truncated or extended. Every 10th case is the next good message (the held state
moves on, so the seq and stamp rules are exercised). Through `PlatformFeed._on_sample`
(the subscriber callback, with a sample-like object): no exception, a dropped case leaves
the feed's digest unchanged, an accepted one is independently plausible, and the feed's
own catch-all (`dropped["internal"]`) stays 0. Memory is traced (tracemalloc) over the
last `traced` cases of each run.

Just over 500 lines: the telemetry and platform-message cases and their oracles of one
fuzz target.
"""

from __future__ import annotations

import gc
import math
import random
import struct
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as M  # noqa: N812 - as in fuzz_mavlink

from benchmarks.fuzz_mavlink import (
    BAD,
    SIGNED,
    Case,
    Finding,
    FuzzReport,
    _payload,
    junk_frames,
    v2_frame,
)
from bridge.frames import Geodetic
from bridge.links import AutopilotLink
from bridge.platform import (
    FeedRules,
    PlatformFeed,
    PlatformState,
    decode,
    seq_after,
)
from mavwire.platform_record import CLOCK_SIM, PLATFORM_FORMAT

VEHICLE = 1
TELEMETRY_KINDS = ("random", "bitflip", "truncated", "absurd", "wrong_source", "oversized",
                   "bad_flags", "unknown_id")  # fmt: skip
HANDLED = {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK", "EXTENDED_SYS_STATE",
           "GPS_GLOBAL_ORIGIN", "HOME_POSITION", "GLOBAL_POSITION_INT", "PARAM_VALUE",
           "NAMED_VALUE_FLOAT", "STATUSTEXT"}  # fmt: skip
T0_MS = 600_000
LINKS = (
    "link",
    "link-connecting",
    "link-signed",
)  # holding a vehicle / connecting / signed  # the time_boot_ms of the position the link holds


# -- telemetry cases ----------------------------------------------------------------------


def vpacker(rng: random.Random, sysid: int = VEHICLE, compid: int = 1) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = rng.randrange(256)
    return mav


def telemetry(mav: M.MAVLink, rng: random.Random) -> Any:
    """A valid telemetry message that would change the link's state if accepted."""
    t = T0_MS + rng.randrange(1, 10_000)
    return rng.choice(
        [
            mav.heartbeat_encode(2, 12, 0x9D, 6 << 16, 4),
            mav.local_position_ned_encode(t, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3),
            mav.command_ack_encode(M.MAV_CMD_COMPONENT_ARM_DISARM, 0),
            mav.extended_sys_state_encode(0, 2),
            mav.gps_global_origin_encode(473977420, 85455940, 500000),
            mav.home_position_encode(473977420, 85455940, 500000, 1.0, 2.0, 0.5, [1, 0, 0, 0],
                                     0, 0, 0),
            mav.global_position_int_encode(t, 473977420, 85455940, 510000, 10000, 0, 0, 0, 0),
            mav.param_value_encode(b"MPC_XY_VEL_MAX", 7.0, 9, 100, 3),
            mav.named_value_float_encode(t, b"LINK_N", 12.5),
            mav.statustext_encode(4, b"fuzz"),
        ]
    )  # fmt: skip


def telemetry_absurd(mav: M.MAVLink, rng: random.Random, holding: bool = True) -> Any:
    """A valid-CRC telemetry message whose used fields are not plausible (`holding`: the
    link holds a position, so an older one is not plausible either)."""
    b = rng.choice(BAD)
    v6 = [rng.choice((*BAD, 0.0)) for _ in range(6)]
    if all(math.isfinite(x) and abs(x) < 1e29 for x in v6):
        v6[rng.randrange(6)] = b
    t = T0_MS + rng.randrange(1, 10_000)
    big = (2**31 - 1, -(2**31))
    old = rng.randrange(T0_MS) if holding else t
    return rng.choice(
        [
            mav.local_position_ned_encode(t, *v6),
            mav.local_position_ned_encode(old, 1.0, 2.0, -3.0, math.inf, 0, 0),
            mav.local_position_ned_encode(old, 1.0, 2.0, -3.0, 0, 0, 0) if holding
            else mav.local_position_ned_encode(t, 1.0, 2.0, -3.0, 0, 0, 400.0),
            mav.gps_global_origin_encode(rng.choice((*big, 900_000_001)), 0, 0),
            mav.gps_global_origin_encode(0, rng.choice((*big, 1_800_000_001)), 0),
            mav.home_position_encode(473977420, 85455940, 500000, b, 0.0, 0.0, [1, 0, 0, 0],
                                     0, 0, 0),
            mav.home_position_encode(473977420, 85455940, 500000, 0.0, rng.choice(BAD), b,
                                     [1, 0, 0, 0], 0, 0, 0),
            mav.home_position_encode(rng.choice(big), 0, 0, 0.0, 0.0, 0.0, [1, 0, 0, 0],
                                     0, 0, 0),
            mav.param_value_encode(rng.choice((b"MPC_XY_VEL_MAX", b"MPC_ACC_HOR_MAX",
                                               b"COM_OF_LOSS_T")), b, 9, 100, 3),
            mav.named_value_float_encode(t, b"LINK_N", b),
            mav.heartbeat_encode(M.MAV_TYPE_GCS, 8, 0x9D, 4 << 16, 4),  # a GCS, not a vehicle
        ]
    )  # fmt: skip


def telemetry_case(seed: int, index: int, link: str = "link") -> Case:
    """Telemetry case `index` of stream `seed` for `link` (one of LINKS)."""
    rng = random.Random((seed << 32) | index | (1 << 30))
    kinds = (*TELEMETRY_KINDS, "forged") if link == "link-signed" else TELEMETRY_KINDS
    holding = link != "link-connecting"

    def absurd(mav: M.MAVLink, rng: random.Random) -> Any:
        return telemetry_absurd(mav, rng, holding)

    kind = kinds[rng.randrange(len(kinds))]
    mav = vpacker(rng)
    v1 = rng.random() < 0.15

    def pack(msg: Any, m: M.MAVLink = mav) -> bytes:
        return bytes(msg.pack(m, force_mavlink1=v1))

    if kind == "random":
        data = rng.randbytes(rng.randrange(1, 301))
        if rng.random() < 0.5:
            data = bytes([rng.choice((0xFD, 0xFE))]) + data
    elif kind == "bitflip":
        frame = bytearray(pack(rng.choice((telemetry, absurd))(mav, rng)))
        for bit in rng.sample(range(8 * len(frame)), rng.randrange(1, 4)):
            frame[bit // 8] ^= 1 << (bit % 8)
        data = bytes(frame)
    elif kind == "truncated":
        frame = bytes(telemetry(mav, rng).pack(mav))
        if rng.random() < 0.3:
            mid = frame[7] | frame[8] << 8 | frame[9] << 16
            data = v2_frame(mid, _payload(frame), incompat=SIGNED, sysid=VEHICLE, compid=1,
                            signature=rng.randbytes(rng.randrange(13)))  # fmt: skip
        else:
            data = frame[: rng.randrange(1, len(frame))]
    elif kind == "absurd":
        data = pack(absurd(mav, rng))
    elif kind == "wrong_source":
        other = vpacker(rng, *rng.choice(((2, 1), (255, 1), (0, 1), (VEHICLE, 0),
                                          (VEHICLE, 190), (VEHICLE, 2))))  # fmt: skip
        data = pack(telemetry(other, rng), other)
    elif kind == "oversized":
        if rng.random() < 0.6:
            msg = absurd(mav, rng)
            full = M.mavlink_map[msg.get_msgId()].unpacker.size
            body = _payload(bytes(msg.pack(mav))).ljust(full, b"\0")
            body = body + rng.randbytes(255 - len(body))
            data = v2_frame(msg.get_msgId(), body, sysid=VEHICLE, compid=1)
            kind = "oversized_frame"
        else:
            kind = "oversized_datagram"
            parts = []
            while sum(map(len, parts)) < rng.randrange(1000, 60_000):
                frame = bytearray(telemetry(mav, rng).pack(mav))
                frame[-1] ^= 0x5A
                parts.append(bytes(frame) if rng.random() < 0.5 else rng.randbytes(500))
            data = b"".join(parts)
    elif kind == "bad_flags":
        msg = telemetry(mav, rng) if rng.random() < 0.5 else absurd(mav, rng)
        body = _payload(bytes(msg.pack(mav)))
        if rng.random() < 0.5:
            flags = rng.choice((0x02, 0x04, 0x80, 0xFE, 0x03))
            data = v2_frame(msg.get_msgId(), body, incompat=flags, sysid=VEHICLE, compid=1)
        else:
            msg = absurd(mav, rng)
            body = _payload(bytes(msg.pack(mav)))
            data = v2_frame(msg.get_msgId(), body, incompat=SIGNED, sysid=VEHICLE, compid=1,
                            signature=rng.randbytes(13))  # fmt: skip
    elif kind == "forged":  # a valid frame, a signature block that cannot verify
        msg = telemetry(mav, rng)
        body = _payload(bytes(msg.pack(mav)))
        data = v2_frame(msg.get_msgId(), body, incompat=SIGNED, sysid=VEHICLE, compid=1,
                        signature=rng.randbytes(13))  # fmt: skip
    else:
        mid = rng.choice((3, 6, 13, 60000, 2**24 - 1, rng.randrange(20000, 2**24)))
        while mid in M.mavlink_map:
            mid += 1
        data = v2_frame(mid, rng.randbytes(rng.randrange(0, 256)), crc_extra=rng.randrange(256),
                        sysid=VEHICLE, compid=1)  # fmt: skip
    return Case(seed, index, kind, data)


def telemetry_collision(case: Case) -> bool:
    """Junk that holds a valid frame a link would take (CRC luck): not judged."""
    return any(m.get_type() in HANDLED for m in junk_frames(case))


def link_digest(link: AutopilotLink) -> tuple[Any, ...]:
    """Everything on a link the service reads (its receive and drop counters excluded)."""

    def arr(a: np.ndarray | None) -> bytes | None:
        return None if a is None else np.asarray(a, dtype=float).tobytes()

    k, hb = link.kin, link.heartbeat
    return (
        link.sysid,
        None if hb is None else (hb.mode, hb.armed, hb.system_status, hb.autopilot, hb.t_rx),
        None if k is None else (k.t_boot_ms, arr(k.pos), arr(k.vel), k.t_rx),
        link.landed_state,
        link.origin,
        link.origin_source,
        link.home,
        arr(link.home_local),
        link.global_alt_m,
        link.last_t_boot_ms,
        link.link_force_n,
        tuple(link.statustext),
        tuple(link._acks),
        tuple(sorted(link._params.items())),
        (link.conn.target_system, link.conn.target_component),
    )


KEY = bytes(range(32))


def make_link(signed: bool, connecting: bool = False) -> AutopilotLink:
    """A link holding one vehicle: heartbeat, position, origin, home, a parameter (only
    the heartbeat when `connecting`: no position, origin or home yet)."""
    link = AutopilotLink("udpin:127.0.0.1:0", "A")
    if signed:
        link.enable_signing(KEY, require=True)
    mav = M.MAVLink(None, srcSystem=VEHICLE, srcComponent=1)
    if signed:
        from mavwire.signing import LinkSigning, SigningPolicy

        vs = LinkSigning(KEY, SigningPolicy(require=True))
        vs.sign_outgoing(mav, 3)
        vs.before_send(mav)
    for msg in (
        mav.heartbeat_encode(2, 12, 0x9D, 6 << 16, 4),
        mav.local_position_ned_encode(T0_MS, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0),
        mav.gps_global_origin_encode(473977420, 85455940, 488000),
        mav.home_position_encode(473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1, 0, 0, 0],
                                 0, 0, 0),
        mav.param_value_encode(b"MPC_XY_VEL_MAX", 12.0, 9, 100, 3),
    )[: 1 if connecting else 5]:  # fmt: skip
        link.receive(bytes(msg.pack(mav)))
    assert link.sysid == VEHICLE and (connecting or link.origin is not None)
    return link


def run_link(cases: list[Case], path: str, report: FuzzReport, traced: int) -> None:
    """The cases through one link's receive path, the digest compared around each; after a
    finding the link is rebuilt, so every case is judged from the same known state."""
    links = [make_link(path == "link-signed", path == "link-connecting")]

    def one(case: Case) -> None:
        if link_one(links[0], case, path, report):
            links[0].close()
            links[0] = make_link(path == "link-signed", path == "link-connecting")

    try:
        _traced_loop(cases, traced, report, one)
    finally:
        links[0].close()


def link_one(link: AutopilotLink, case: Case, path: str, report: FuzzReport) -> bool:
    """One case into `link`; a finding (True) when it raises or changes the link's state."""
    judged = not telemetry_collision(case)
    if not judged:
        report.collisions += 1
    before = link_digest(link)
    try:
        link.receive(case.data)
    except Exception as exc:
        report.findings.append(Finding(case.seed, case.index, case.kind, path, repr(exc)))
        return True
    if judged and link_digest(link) != before:
        report.findings.append(Finding(case.seed, case.index, case.kind, path, "state changed"))
        return True
    return False


# -- platform cases -----------------------------------------------------------------------

O = Geodetic(47.397742, 8.545594, 488.0)
RULES = FeedRules()
# (offset, struct format) of every field after the header (platform.py's table)
FIELDS = [(8, "<I"), (12, "<q"), *[(20 + 8 * i, "<d") for i in range(12)], (116, "<d"),
          (124, "<f")]  # fmt: skip
PERIOD_US = 20_000


def good_platform(k: int, rng: random.Random) -> PlatformState:
    """The k-th good message of the stream (seq k + 1, 20 ms apart)."""
    return PlatformState(
        seq=k + 1,
        stamp_us=1_000_000 + k * PERIOD_US,
        clock=CLOCK_SIM,
        origin=O,
        pos_ned=np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), -0.5]),
        vel_ned=np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), 0.0]),
        acc_ned=np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0]),
        a_max=rng.uniform(0.0, 3.0),
        heading_deg=rng.uniform(-180, 180),
    )


def platform_case(seed: int, index: int) -> tuple[str, bytes]:
    """(kind, message) `index` of stream `seed`; messages refer to the good stream, whose
    last delivered message is number index // 10 (every 10th case is the next one)."""
    rng = random.Random((seed << 32) | index | (1 << 29))
    held = index // 10
    if index % 10 == 9:
        return "good", good_platform(held + 1, rng).encode()
    st = good_platform(held + 1, rng)
    data = bytearray(st.encode())
    kind = rng.choice(("random", "bitflip", "field", "seq", "stamp", "header", "length"))
    if kind == "random":
        n = rng.choice((rng.randrange(0, 400), 130))
        data = bytearray(rng.randbytes(n))
        if n == 130 and rng.random() < 0.5:
            data[:6] = b"TLPS\x01" + bytes([rng.randrange(2)])
    elif kind == "bitflip":
        for bit in rng.sample(range(8 * 130), rng.randrange(1, 9)):
            data[bit // 8] ^= 1 << (bit % 8)
    elif kind == "field":
        off, fmt = rng.choice(FIELDS)
        if fmt in ("<d", "<f"):
            v = rng.choice((*BAD, -1.0, 1e6, 91.0, -181.0, 45.0, 1e-300))
            with_val = struct.pack(fmt, v) if fmt == "<d" or abs(v) < 3e38 else b"\x00\x00\x80\x7f"
        else:
            v = rng.choice((0, 1, 2**31, 2**32 - 1)) if fmt == "<I" else rng.choice(
                (0, -1, 2**62, -(2**63), 2**63 - 1))  # fmt: skip
            with_val = struct.pack(fmt, v)
        data[off : off + len(with_val)] = with_val
    elif kind == "seq":
        seq = rng.choice((held, held + 1 - 2**31, 0, held - 5, held + 2**31 + 1)) & 0xFFFFFFFF
        data[8:12] = struct.pack("<I", seq)
    elif kind == "stamp":
        back = 1_000_000 + (held - rng.randrange(1, 50)) * PERIOD_US
        data[12:20] = struct.pack("<q", rng.choice((back, 10**15, st.stamp_us + 10**7)))
    elif kind == "header":
        pos = rng.choice((0, 1, 2, 3, 4, 5))
        data[pos] = rng.choice([b for b in range(256) if b != data[pos]])
    else:
        data = data[: rng.randrange(130)] if rng.random() < 0.5 else data + rng.randbytes(
            rng.randrange(1, 64))  # fmt: skip
    return kind, bytes(data)


class _Payload:
    def __init__(self, data: bytes) -> None:
        self._data = data

    def to_bytes(self) -> bytes:
        return self._data


@dataclass
class _Sample:
    payload: _Payload


def plausible(data: bytes, held: PlatformState | None, now_us: int) -> bool:
    """The oracle: would a correct feed take `data` after `held`? (independent checks)"""
    if len(data) != 130:
        return False
    f = struct.unpack(PLATFORM_FORMAT, data)
    if f[0] != b"TLPS" or f[1] != 1 or f[2] not in (0, 1):
        return False
    nums = f[6:20]
    if not all(math.isfinite(x) for x in nums):
        return False
    if not (-90 < f[6] < 90 and -180 <= f[7] <= 180):
        return False
    if math.hypot(*f[12:15]) > RULES.max_speed_mps or math.hypot(*f[15:18]) > RULES.max_accel_mps2:
        return False
    if not 0 <= f[18] <= RULES.max_accel_mps2:
        return False
    if f[2] == CLOCK_SIM and f[5] > now_us + RULES.future_tolerance_s * 1e6:
        return False
    return held is None or (
        f[2] == held.clock and seq_after(f[4], held.seq) and f[5] >= held.stamp_us
    )


def run_platform(seed: int, n: int, report: FuzzReport, traced: int) -> PlatformFeed:
    """n platform cases through the subscriber callback of one feed."""
    feed = PlatformFeed(None, rules=RULES)
    clock = [1_000_000]
    feed.sim_now_us = lambda: clock[0]
    assert feed.offer(good_platform(0, random.Random(seed)).encode())

    def one(i: int) -> None:
        kind, data = platform_case(seed, i)
        report.by_kind[f"platform_{kind}"] += 1
        clock[0] = 1_000_000 + (i // 10 + 1) * PERIOD_US
        held = feed.latest
        before = feed.digest()
        want = plausible(data, held, clock[0])
        try:
            feed._on_sample(_Sample(_Payload(data)))
        except Exception as exc:
            report.findings.append(Finding(seed, i, kind, "platform", repr(exc)))
            return
        took = feed.digest() != before
        if took != want:
            what = "accepted an implausible message" if took else "dropped a plausible one"
            report.findings.append(
                Finding(seed, i, kind, "platform", what + f" ({feed.last_error})")
            )
        if took and feed.latest is not None:
            st = decode(data)
            assert feed.latest.seq == st.seq

    idx = list(range(n))
    _traced_loop(idx, traced, report, one)
    if feed.dropped.get("internal"):
        report.findings.append(Finding(seed, -1, "platform", "platform", feed.last_error))
    return feed


# -- the runner ---------------------------------------------------------------------------


def _traced_loop(items: list, traced: int, report: FuzzReport, fn: Callable[[Any], None]) -> None:
    split = max(0, len(items) - traced)
    for it in items[:split]:
        fn(it)
    window = items[split:]
    every = max(1, len(window) // 10)
    mem: list[int] = []
    tracemalloc.start()
    try:
        for k, it in enumerate(window):
            fn(it)
            if k % every == every - 1:
                gc.collect()
                mem.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    report.memory_samples.extend(mem)
    if len(mem) >= 5:  # from the 4th sample: objects cached before tracing started are
        report.memory_growth_bytes.append(mem[-1] - mem[3])  # replaced (counted, never freed)


def run_bridge_fuzz(
    n: int, seed: int = 1, traced: int = 1000, progress: Callable[[str], None] | None = None
) -> FuzzReport:
    """n telemetry cases (40 % on an unsigned link holding a vehicle, 20 % on one still
    connecting, 40 % on a signing-required one) and n platform messages; returns the
    report (seconds per path)."""
    report = FuzzReport()
    bounds = (0, 2 * n // 5, 3 * n // 5, n)
    for path, lo, hi in zip(LINKS, bounds[:-1], bounds[1:], strict=True):
        cases = [telemetry_case(seed, i, path) for i in range(lo, hi)]
        for c in cases:
            report.by_kind[c.kind] += 1
        if progress:
            progress(f"telemetry: {len(cases)} cases, {path}")
        t0 = time.perf_counter()
        run_link(cases, path, report, traced)
        report.seconds[path] = time.perf_counter() - t0
    report.frames = n
    if progress:
        progress(f"platform: {n} messages")
    t0 = time.perf_counter()
    feed = run_platform(seed, n, report, traced)
    report.seconds["platform"] = time.perf_counter() - t0
    report.signed_ok = 0
    report.telemetry_hz = 0.0
    report.platform_counts = feed.counts()
    return report
