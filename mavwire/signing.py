"""MAVLink 2 signing for the emulator and the bridge: key files, policy, checks, counters.

Key file (``load_key``): exactly 32 raw bytes, or 64 hexadecimal characters (optionally
followed by whitespace / a newline). The file must be a regular file that neither group nor
others may access (mode 0600 or stricter, like an ssh key); anything looser is refused. An
all-zero key is refused: in MAVLink it means "signing disabled". The key is never logged,
printed or put in a repr; errors name the path and the rule, never the content.

Signature (MAVLink 2 spec, as PX4 and pymavlink do it): a signed frame ends with link id (1
byte), timestamp (6 bytes, little endian, units of 10 us since 2015-01-01 00:00 UTC) and
``sha256(key + frame[:-6])[:6]``. ``LinkSigning.check`` decides per frame like PX4's
parser (c_library_v2 ``mavlink_signature_check`` + ``MavlinkSignControl::accept_unsigned``):

1. a signed frame is verified first; only a frame with the right signature can touch the
   replay state (pymavlink's own ``check_signature`` records the timestamp before it
   compares the signature, so one forged frame with a huge timestamp would make every
   later genuine frame of that stream look like a replay; we do not use it);
2. its timestamp must be newer than the last one accepted on its stream (link id, system
   id, component id); a new stream is refused when its timestamp is more than 60 s older
   than ours (our clock: max of the wall clock, our own sent stamps and accepted stamps);
3. a frame without a valid signature (unsigned, wrongly signed or replayed) is accepted only
   when the policy allows that message id unsigned (PX4: RADIO_STATUS, ADSB_VEHICLE,
   COLLISION when MAV_SIGN_CFG requires signing; everything when signing is optional).

pymavlink's ``allow_unsigned_callback`` is consulted for wrongly signed frames too, so it is
no authentication filter; and with a key set on a ``MAVLink`` object pymavlink drops
unsigned frames itself. ``sign_outgoing`` therefore sets a callback that lets every frame
up to the caller, who must then call ``LinkSigning.check(msg.get_msgbuf())`` per message.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

KEY_LEN = 32
SIGNATURE_LEN = 13  # link id + 6-byte timestamp + 6-byte signature
EPOCH_2015 = 1_420_070_400  # MAVLink signing timestamps count from 2015-01-01 00:00 UTC
TICKS_PER_S = 100_000  # 10 us units
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # a new stream may lag our clock by at most 60 s

# PX4 MavlinkSignControl (src/modules/mavlink/mavlink_sign_control.cpp, `unsigned_messages`):
# the only messages PX4 accepts unsigned (or wrongly signed) when signing is required. They
# come from radios and traffic receivers that cannot sign. HEARTBEAT is not among them.
PX4_UNSIGNED_OK: frozenset[int] = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
        mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
        mavlink.MAVLINK_MSG_ID_COLLISION,
    }
)


class KeyFileError(ValueError):
    """A signing key file that cannot be used; the message names the path and the rule."""


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte key in ``path`` (raw or 64 hex chars); KeyFileError when the file is
    missing, not a regular file, readable by group/others, of the wrong length or all zero."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO must not block us
    except FileNotFoundError:
        raise KeyFileError(f"{p}: signing key file not found") from None
    except OSError as exc:
        raise KeyFileError(f"{p}: cannot open signing key file ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"{p}: signing key must be a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise KeyFileError(
                f"{p}: permissions {mode:04o} are too open; a signing key file must not be "
                f"accessible by group or others (mode 0600 or stricter: chmod 600 {p})"
            )
        data = os.read(fd, 4096)
    finally:
        os.close(fd)
    key = _parse_key(data)
    if key is None:
        raise KeyFileError(
            f"{p}: expected {KEY_LEN} raw bytes or {2 * KEY_LEN} hexadecimal characters, "
            f"found {len(data)} bytes of another form"
        )
    if not any(key):
        raise KeyFileError(f"{p}: an all-zero key means 'signing disabled' in MAVLink")
    return key


def _parse_key(data: bytes) -> bytes | None:
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) != 2 * KEY_LEN:
        return None
    try:
        return bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        return None


def write_key(path: str | os.PathLike[str], key: bytes | None = None) -> bytes:
    """Create ``path`` (mode 0600, must not exist) holding ``key`` (default: a fresh random
    key) as 64 hex characters and a newline; returns the key."""
    key = os.urandom(KEY_LEN) if key is None else key
    if len(key) != KEY_LEN or not any(key):
        raise ValueError(f"key: must be {KEY_LEN} bytes, not all zero")
    fd = os.open(Path(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    return key


def now_ticks(clock: Callable[[], float] = time.time) -> int:
    """A MAVLink signing timestamp (10 us since 2015-01-01 UTC) from a Unix-time clock."""
    return max(0, int((clock() - EPOCH_2015) * TICKS_PER_S))


@dataclass(frozen=True)
class SigningPolicy:
    """Which frames a receiver accepts without a valid signature.

    require=False (PX4 MAV_SIGN_CFG 0): everything is accepted; signatures are still checked
    and counted. require=True (MAV_SIGN_CFG 1/2 on a non-USB link, as every UDP link is):
    only the ids in ``unsigned_ok`` pass without a valid signature."""

    require: bool = True
    unsigned_ok: frozenset[int] = PX4_UNSIGNED_OK

    def allows_unsigned(self, msg_id: int) -> bool:
        return not self.require or msg_id in self.unsigned_ok


class Verdict(Enum):
    """What ``LinkSigning.check`` found; ``accepted`` says whether to handle the frame."""

    SIGNED = "signed"  # valid signature, fresh timestamp
    UNSIGNED_OK = "unsigned_ok"  # no valid signature, but the policy allows this id
    UNSIGNED = "unsigned"  # refused: not signed
    BAD_SIGNATURE = "bad_signature"  # refused: signed with another key, or altered
    REPLAY = "replay"  # refused: timestamp not newer than the stream's last, or too old

    @property
    def accepted(self) -> bool:
        return self in (Verdict.SIGNED, Verdict.UNSIGNED_OK)


@dataclass
class SigningCounters:
    """Every checked frame lands in exactly one counter."""

    accepted_signed: int = 0
    accepted_unsigned: int = 0  # allowed by the policy without a valid signature
    refused_unsigned: int = 0
    refused_bad_signature: int = 0
    refused_replay: int = 0  # replayed or old timestamp

    def as_dict(self) -> dict[str, int]:
        return asdict(self)

    @property
    def refused(self) -> int:
        return self.refused_unsigned + self.refused_bad_signature + self.refused_replay


_REFUSED_COUNTER = {
    Verdict.UNSIGNED: "refused_unsigned",
    Verdict.BAD_SIGNATURE: "refused_bad_signature",
    Verdict.REPLAY: "refused_replay",
}


@dataclass(frozen=True)
class FrameInfo:
    """Header fields of a raw MAVLink frame that signing needs."""

    msg_id: int
    sysid: int
    compid: int
    signed: bool


def frame_info(frame: bytes | bytearray) -> FrameInfo | None:
    """Parse the header of a complete MAVLink 1/2 frame (None when it is not one)."""
    if len(frame) >= 8 and frame[0] == mavlink.PROTOCOL_MARKER_V1:
        return FrameInfo(frame[5], frame[3], frame[4], False)
    if len(frame) < 12 or frame[0] != mavlink.PROTOCOL_MARKER_V2:
        return None
    msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    signed = bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)
    return FrameInfo(msg_id, frame[5], frame[6], signed)


class LinkSigning:
    """Signing state of one MAVLink endpoint: checks incoming frames against a policy
    (replay state per stream, counters) and keeps an outgoing ``MAVLink`` signing."""

    def __init__(
        self,
        key: bytes,
        policy: SigningPolicy | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not isinstance(key, bytes) or len(key) != KEY_LEN or not any(key):
            raise ValueError(f"key: must be {KEY_LEN} bytes, not all zero")
        self._key = key
        self.policy = policy or SigningPolicy()
        self.counters = SigningCounters()
        self._clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = 0  # newest timestamp accepted or sent

    def __repr__(self) -> str:
        return f"LinkSigning(key=<redacted>, policy={self.policy!r}, counters={self.counters})"

    # -- incoming --------------------------------------------------------------------
    def timestamp(self) -> int:
        """Our signing clock: never behind the wall clock nor any accepted timestamp."""
        return max(now_ticks(self._clock), self._newest)

    def check(self, frame: bytes | bytearray) -> Verdict:
        """Decide on one complete frame (e.g. ``msg.get_msgbuf()``) and count it."""
        verdict = self._verify(frame)
        if verdict is not Verdict.SIGNED:
            info = frame_info(frame)
            if info is not None and self.policy.allows_unsigned(info.msg_id):
                verdict = Verdict.UNSIGNED_OK
        c = self.counters
        if verdict is Verdict.SIGNED:
            c.accepted_signed += 1
        elif verdict is Verdict.UNSIGNED_OK:
            c.accepted_unsigned += 1
        else:
            name = _REFUSED_COUNTER[verdict]
            setattr(c, name, getattr(c, name) + 1)
        return verdict

    def accepts(self, frame: bytes | bytearray) -> bool:
        return self.check(frame).accepted

    def _verify(self, frame: bytes | bytearray) -> Verdict:
        info = frame_info(frame)
        if info is None or not info.signed:
            return Verdict.UNSIGNED
        if len(frame) != 10 + frame[1] + 2 + SIGNATURE_LEN:
            return Verdict.BAD_SIGNATURE
        digest = hashlib.sha256(self._key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(frame[-6:])):
            return Verdict.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_LEN]
        (ts,) = struct.unpack("<Q", bytes(frame[-12:-6]) + b"\x00\x00")
        stream = (link_id, info.sysid, info.compid)
        last = self._streams.get(stream)
        if last is None:
            if ts + NEW_STREAM_WINDOW < self.timestamp():
                return Verdict.REPLAY
        elif ts <= last:
            return Verdict.REPLAY
        self._streams[stream] = ts
        self._newest = max(self._newest, ts)
        return Verdict.SIGNED

    # -- outgoing --------------------------------------------------------------------
    def sign_outgoing(self, mav: Any, link_id: int = 0) -> None:
        """Make pymavlink ``mav`` sign what it sends (and pass every received frame up,
        for ``check`` to decide). Call ``before_send(mav)`` before each send."""
        if not 0 <= link_id <= 255:
            raise ValueError("link_id: must be in [0, 255]")
        s = mav.signing
        s.secret_key = self._key
        s.sign_outgoing = True
        s.link_id = link_id
        s.timestamp = self.timestamp()
        s.allow_unsigned_callback = _pass_up

    def before_send(self, mav: Any) -> None:
        """Keep ``mav``'s signing timestamp at or after our clock (pymavlink only adds 1
        per frame); remembers what it sent so our clock never goes back."""
        s = mav.signing
        s.timestamp = max(s.timestamp, self.timestamp())
        self._newest = max(self._newest, s.timestamp)


def _pass_up(mav: Any, msg_id: int) -> bool:
    """pymavlink callback: let every frame through; ``LinkSigning.check`` decides."""
    return True
