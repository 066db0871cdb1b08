"""The landing platform's state on Eclipse Zenoh: the message, the subscriber, the session.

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
The bridge converts the position into its common frame and extrapolates the state to its
own cycle time with the velocity and acceleration (at most `max_extrapolation_s`).

Zenoh runs in peer mode with explicit loopback (or given) endpoints, multicast and gossip
scouting off: no router needed, and tests on one machine do not find each other.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from bridge.frames import CommonFrame, Geodetic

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
        raise PlatformMessageError(f"message: must be {PLATFORM_SIZE} bytes (got {len(data)})")
    f = struct.unpack(PLATFORM_FORMAT, data)
    if f[0] != MAGIC:
        raise PlatformMessageError(f"magic: must be {MAGIC!r} (got {f[0]!r})")
    if f[1] != VERSION:
        raise PlatformMessageError(f"version: must be {VERSION} (got {f[1]})")
    if f[2] not in (CLOCK_UNIX, CLOCK_SIM):
        raise PlatformMessageError(f"clock: must be 0 (UNIX) or 1 (sim) (got {f[2]})")
    try:
        origin = Geodetic(f[6], f[7], f[8])
    except ValueError as exc:
        raise PlatformMessageError(f"origin.{exc}") from None
    # NaN/inf in the vectors are kept: the safety layer must see them and hold.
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


def zenoh_config(listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
    """A peer configuration with explicit endpoints and scouting off."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def open_session(
    listen: list[str] | None = None, connect: list[str] | None = None
) -> zenoh.Session:
    for ep in [*(listen or []), *(connect or [])]:
        if "/" not in ep:
            raise ValueError(f"zenoh endpoint {ep!r}: must look like tcp/127.0.0.1:7447")
    return zenoh.open(zenoh_config(listen, connect))


@dataclass(frozen=True)
class PlatformFix:
    """The platform in the bridge's common frame at the bridge's cycle time."""

    pos: np.ndarray  # (3,) m, common NED
    vel: np.ndarray  # (3,)
    acc: np.ndarray  # (3,)
    age_s: float  # cycle time minus the message's time of validity
    seq: int
    a_max: float


class PlatformFeed:
    """Latest-value subscriber of the platform key (a callback keeps only the newest)."""

    def __init__(self, session: zenoh.Session, key: str = DEFAULT_KEY) -> None:
        self._lock = threading.Condition()
        self._latest: PlatformState | None = None
        self.received = 0
        self.rejected = 0
        self.last_error = ""
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            st = decode(sample.payload.to_bytes())
        except PlatformMessageError as exc:
            with self._lock:
                self.rejected += 1
                self.last_error = str(exc)
            return
        with self._lock:
            if self._latest is None or st.stamp_us >= self._latest.stamp_us:
                self._latest = st
            self.received += 1
            self._lock.notify_all()

    @property
    def latest(self) -> PlatformState | None:
        with self._lock:
            return self._latest

    def wait_for(
        self, min_stamp_us: int, timeout: float, running: bool = False
    ) -> PlatformState | None:
        """Wait (wall time) for a message valid at or after `min_stamp_us` (and running)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while (
                self._latest is None
                or self._latest.stamp_us < min_stamp_us
                or (running and not self._latest.running)
            ):
                left = deadline - time.monotonic()
                if left <= 0.0:
                    break
                self._lock.wait(left)
            return self._latest

    def fix(
        self, frame: CommonFrame, now_us: int, max_extrapolation_s: float = 0.1
    ) -> PlatformFix | None:
        """The latest state in `frame`, extrapolated to `now_us` (None before the first)."""
        st = self.latest
        if st is None:
            return None
        age = (now_us - st.stamp_us) * 1e-6
        tau = min(max(age, 0.0), max_extrapolation_s)
        pos = frame.from_local(st.origin, st.pos_ned)
        pos = pos + st.vel_ned * tau + 0.5 * st.acc_ned * tau * tau
        vel = st.vel_ned + st.acc_ned * tau
        return PlatformFix(
            pos=pos, vel=vel, acc=st.acc_ned.copy(), age_s=age, seq=st.seq, a_max=st.a_max
        )

    def close(self) -> None:
        with contextlib.suppress(zenoh.ZError):
            self._sub.undeclare()


class SimClock:
    """The lockstep clock on Zenoh: the bridge publishes it, the simulated platform reads it."""

    def __init__(self, session: zenoh.Session, key: str = CLOCK_KEY) -> None:
        self._pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

    def publish(self, now_us: int, engage_us: int = -1) -> None:
        """The mission clock and the engagement start (-1 before the guidance starts)."""
        self._pub.put(struct.pack(CLOCK_FORMAT, int(now_us), int(engage_us)))


CLOCK_FORMAT = "<qq"


def decode_clock(data: bytes) -> tuple[int, int]:
    if len(data) != struct.calcsize(CLOCK_FORMAT):
        raise PlatformMessageError(f"clock: must be 16 bytes (got {len(data)})")
    now_us, engage_us = struct.unpack(CLOCK_FORMAT, data)
    return now_us, engage_us


def finite_state(st: PlatformState) -> bool:
    return all(
        math.isfinite(float(x)) for v in (st.pos_ned, st.vel_ned, st.acc_ned) for x in v
    ) and math.isfinite(st.a_max)
