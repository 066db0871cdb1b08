"""The landing platform's state on Zenoh, as its publisher writes it and the bridge reads it.

Message `tandem.platform.state` version 1: a fixed 130-byte little-endian record (struct
format `PLATFORM_FORMAT`). Binary rather than JSON because the state is read at 100 Hz:
every field has an explicit width (no 32-bit-int surprise, no float-to-text rounding),
decoding is one `struct.unpack`, and a ground vehicle's publisher in C, Rust or Python
writes it with one line. The version byte lets a reader refuse what it cannot parse.

    offset size field
         0    4 magic b"TLPS"
         4    1 version (1)
         5    1 clock: 0 = UNIX time, 1 = simulation time (a lockstep run)
         6    2 flags, uint16: bit 0 the platform is stationary; bit 1 its motion runs
                (always in real time; in lockstep once the engagement has started)
         8    4 seq, uint32, +1 per message
        12    8 stamp_us, int64: time of validity of the state, on `clock`
        20   24 origin: lat_deg, lon_deg (float64), alt_m AMSL (float64) of the NED frame
        44   24 pos_ned_m: north, east, down of the platform about `origin` (float64)
        68   24 vel_ned_mps (float64)
        92   24 acc_ned_mps2 (float64)
       116    8 a_max_mps2: bound of the platform's horizontal acceleration (float64)
       124    4 heading_deg, float32 (informative)
       128    2 reserved (0)

A WGS84-only publisher sets `origin` to its fix and the NED vectors' position to zero.

The lockstep clock (`CLOCK_KEY`): two int64 LE, (now_us, engage_us), engage_us < 0 before
the engagement starts; the bridge publishes it, a simulated platform follows it.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from mavwire.geodetic import Geodetic

MAGIC = b"TLPS"
VERSION = 1
CLOCK_UNIX, CLOCK_SIM = 0, 1
FLAG_STATIONARY = 1
FLAG_RUNNING = 2
PLATFORM_FORMAT = "<4sBBHIq3d3d3d3ddf2x"
PLATFORM_SIZE = struct.calcsize(PLATFORM_FORMAT)
DEFAULT_KEY = "tandem/platform/state"
CLOCK_KEY = "tandem/clock"  # lockstep: (now_us, engage_us) int64 LE; engage_us < 0: not yet


class PlatformMessageError(ValueError):
    """A platform message that cannot be used; the text names the field and rule."""

    def __init__(self, text: str, reason: str = "size") -> None:
        super().__init__(text)
        self.reason = reason


@dataclass(frozen=True)
class PlatformState:
    """One decoded platform message."""

    seq: int
    stamp_us: int
    clock: int
    origin: Geodetic
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    a_max: float
    heading_deg: float = 0.0
    stationary: bool = False
    running: bool = True

    def encode(self) -> bytes:
        o = self.origin
        return struct.pack(
            PLATFORM_FORMAT,
            MAGIC,
            VERSION,
            self.clock,
            (FLAG_STATIONARY if self.stationary else 0) | (FLAG_RUNNING if self.running else 0),
            self.seq & 0xFFFFFFFF,
            int(self.stamp_us),
            o.lat_deg,
            o.lon_deg,
            o.alt_m,
            *map(float, self.pos_ned),
            *map(float, self.vel_ned),
            *map(float, self.acc_ned),
            float(self.a_max),
            float(self.heading_deg),
        )


def decode(data: bytes) -> PlatformState:
    """Parse and validate one message (raises PlatformMessageError naming the field)."""
    if len(data) != PLATFORM_SIZE:
        raise PlatformMessageError(
            f"message: must be {PLATFORM_SIZE} bytes (got {len(data)})", "size"
        )
    f = struct.unpack(PLATFORM_FORMAT, data)
    if f[0] != MAGIC:
        raise PlatformMessageError(f"magic: must be {MAGIC!r} (got {f[0]!r})", "magic")
    if f[1] != VERSION:
        raise PlatformMessageError(f"version: must be {VERSION} (got {f[1]})", "version")
    if f[2] not in (CLOCK_UNIX, CLOCK_SIM):
        raise PlatformMessageError(f"clock: must be 0 (UNIX) or 1 (sim) (got {f[2]})", "clock")
    try:
        origin = Geodetic(f[6], f[7], f[8])
    except ValueError as exc:
        raise PlatformMessageError(f"origin.{exc}", "origin") from None
    # NaN/inf in the vectors are kept here (`check_values` judges them): the feed drops them
    return PlatformState(
        seq=f[4],
        stamp_us=f[5],
        clock=f[2],
        origin=origin,
        pos_ned=np.array(f[9:12]),
        vel_ned=np.array(f[12:15]),
        acc_ned=np.array(f[15:18]),
        a_max=f[18],
        heading_deg=f[19],
        stationary=bool(f[3] & FLAG_STATIONARY),
        running=bool(f[3] & FLAG_RUNNING),
    )


def seq_after(seq: int, last: int) -> bool:
    """`seq` comes after `last` (uint32 serial-number arithmetic, RFC 1982)."""
    d = (seq - last) & 0xFFFFFFFF
    return 0 < d < 0x80000000


CLOCK_FORMAT = "<qq"


def decode_clock(data: bytes) -> tuple[int, int]:
    if len(data) != struct.calcsize(CLOCK_FORMAT):
        raise PlatformMessageError(f"clock: must be 16 bytes (got {len(data)})")
    now_us, engage_us = struct.unpack(CLOCK_FORMAT, data)
    return now_us, engage_us


def finite_state(st: PlatformState) -> bool:
    xs = [*np.ravel(st.pos_ned).tolist(), *np.ravel(st.vel_ned).tolist()]
    xs += np.ravel(st.acc_ned).tolist()  # plain floats: checked every cycle
    return all(map(math.isfinite, xs)) and math.isfinite(st.a_max)
