"""SET_POSITION_TARGET_LOCAL_NED (#84) as a MAVLink 2 frame, built in one pass.

The bridge sends two of these every cycle, and the real-time loop waits on them. pymavlink
builds each through a message object, a header object and a generic packer; run once
after the loop has slept most of a cycle, that was 117 us against 10 us hot on this
machine (docs/performance.md). This builds the same bytes with two precompiled structs and
the same CRC, on pymavlink's own `MAVLink` object: its sequence number, its system and
component ids and its signing state (link id, timestamp, key) are used and advanced as
its `send` would (tests/mavwire: byte for byte against pymavlink, signed and unsigned).

Frame (MAVLink 2): 0xFD, payload length, incompat flags (1: signed), compat flags, seq,
sysid, compid, message id (3 bytes, little endian); the payload with its trailing zero
bytes cut (at least one byte kept); CRC-16/MCRF4XX over everything after 0xFD and the
message's CRC extra (143); signed: link id, 6-byte timestamp, sha256(key + frame)[:6].
"""

from __future__ import annotations

import hashlib
import struct
from typing import Any

from pymavlink.generator.mavcrc import x25crc

MSG_ID = 84
MSG_NAME = "SET_POSITION_TARGET_LOCAL_NED"
CRC_EXTRA = 143
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_EXTRA = bytes((CRC_EXTRA,))
# wire order: time_boot_ms, x y z, vx vy vz, afx afy afz, yaw, yaw_rate, type_mask,
# target system, target component, coordinate frame
_PAYLOAD = struct.Struct("<I11fHBBB")
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN = struct.Struct("<BQ")


def encode(
    mav: Any, time_boot_ms: int, target_system: int, target_component: int,
    coordinate_frame: int, type_mask: int, values: list[float],
) -> bytes:  # fmt: skip
    """The frame `mav.set_position_target_local_ned_send` would send now; `values` are
    x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate. Advances the signing timestamp
    when it signs (the caller advances `mav.seq` once the frame is out: `send`)."""
    payload = _PAYLOAD.pack(
        time_boot_ms, *values, type_mask, target_system, target_component, coordinate_frame
    )
    payload = payload.rstrip(b"\0") or payload[:1]
    signing = mav.signing
    signed = bool(signing.sign_outgoing)
    frame = _HEADER.pack(
        0xFD, len(payload), SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
        mav.srcComponent, MSG_ID & 0xFFFF, MSG_ID >> 16,
    ) + payload  # fmt: skip
    crc = x25crc(frame[1:])
    crc.accumulate(_EXTRA)
    frame += _CRC.pack(crc.crc)
    if signed:
        frame += _SIGN.pack(signing.link_id, signing.timestamp)[:7]
        frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
        signing.timestamp += 1
    return frame


def send(mav: Any, frame: bytes) -> None:
    """Out through `mav`'s connection, its counters and sequence advanced as its `send`
    does (its send callback is not called: the caller counts the frame itself)."""
    mav.file.write(frame)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(frame)
