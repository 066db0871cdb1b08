"""The landing platform's state on Eclipse Zenoh: the message, the subscriber, the session.

The message `tandem.platform.state` (a fixed 130-byte record) and the lockstep clock are
defined in `mavwire.platform_record`, shared with the simulated platform publisher.

Feed rules (`PlatformFeed.offer`, every message): well-formed (size, magic, version,
clock, origin: `decode`), plausible (`check_values`: every number finite, |vel| and |acc|
within `FeedRules`, 0 <= a_max <= the acceleration bound), newer than the one held (seq
increasing in serial-number arithmetic, stamp not older, same clock) and not stamped
beyond `future_tolerance_s` ahead of the reader's clock on that message's clock. Anything
else is dropped and counted per reason (`PlatformFeed.counts`, in the run summary), never
used: the previous good state stays the latest, ages, and the service's staleness check
then holds. A publisher restarted from seq 0 is therefore refused until the bridge is.

The bridge converts the position into its common frame and extrapolates the state to its
own cycle time with the velocity and acceleration (at most `max_extrapolation_s`).

Zenoh runs in peer mode with explicit loopback (or given) endpoints, multicast and gossip
scouting off: no router needed, and tests on one machine do not find each other.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from bridge.frames import CommonFrame
from mavwire.platform_record import (
    CLOCK_FORMAT,
    CLOCK_KEY,
    CLOCK_UNIX,
    DEFAULT_KEY,
    PlatformMessageError,
    PlatformState,
    decode,
    finite_state,
    seq_after,
)

# why a message was dropped (the keys of PlatformFeed.counts()["dropped"])
REASONS = ("size", "magic", "version", "clock", "origin", "non_finite", "speed", "accel",
           "a_max", "seq", "stamp", "future")  # fmt: skip


@dataclass(frozen=True)
class FeedRules:
    """Plausibility bounds of the platform state (`tandem fly --platform-max-*`)."""

    max_speed_mps: float = 40.0
    max_accel_mps2: float = 20.0
    future_tolerance_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("max_speed_mps", "max_accel_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be finite and > 0 (got {v!r})")
        v = self.future_tolerance_s
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"future_tolerance_s: must be finite and >= 0 (got {v!r})")


def check_values(st: PlatformState, rules: FeedRules) -> None:
    """Raise PlatformMessageError (reason and field named) unless `st` is plausible."""
    if not finite_state(st) or not math.isfinite(st.heading_deg):
        raise PlatformMessageError(f"seq {st.seq}: non-finite value", "non_finite")
    speed = math.hypot(*map(float, st.vel_ned))
    if speed > rules.max_speed_mps:
        raise PlatformMessageError(
            f"vel_ned: |v| = {speed:.4g} m/s exceeds {rules.max_speed_mps} m/s", "speed"
        )
    acc = math.hypot(*map(float, st.acc_ned))
    if acc > rules.max_accel_mps2:
        raise PlatformMessageError(
            f"acc_ned: |a| = {acc:.4g} m/s^2 exceeds {rules.max_accel_mps2} m/s^2", "accel"
        )
    if not 0.0 <= st.a_max <= rules.max_accel_mps2:
        raise PlatformMessageError(
            f"a_max: must be in [0, {rules.max_accel_mps2}] m/s^2 (got {st.a_max:.4g})", "a_max"
        )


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
    """Latest-value subscriber of the platform key: `offer` judges every message (the
    module's feed rules) and keeps only the newest good one."""

    def __init__(
        self,
        session: zenoh.Session | None,
        key: str = DEFAULT_KEY,
        rules: FeedRules | None = None,
    ) -> None:
        self._lock = threading.Condition()
        self._latest: PlatformState | None = None
        self.rules = rules or FeedRules()
        # the reader's clock for CLOCK_SIM messages (the mission sets it in lockstep);
        # without one the future-stamp rule is not applied to them
        self.sim_now_us: Callable[[], int] | None = None
        self.received = 0
        self.accepted = 0
        self.dropped: Counter[str] = Counter()
        self.dropped_since_good: Counter[str] = Counter()
        self.last_error = ""
        self._sub = None if session is None else session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            data = sample.payload.to_bytes()
        except Exception as exc:  # never raise into Zenoh's thread
            data = b""
            self.last_error = f"payload: {exc}"
        self.offer(data)

    def _now_us(self, clock: int) -> int | None:
        if clock == CLOCK_UNIX:
            return time.time_ns() // 1000
        return None if self.sim_now_us is None else int(self.sim_now_us())

    def offer(self, data: bytes) -> bool:
        """One received message: True when it became the latest state; else it was
        dropped and counted under its reason. Never raises."""
        with self._lock:
            self.received += 1
            try:
                st = decode(data)
                check_values(st, self.rules)
                now = self._now_us(st.clock)
                if now is not None and st.stamp_us > now + self.rules.future_tolerance_s * 1e6:
                    raise PlatformMessageError(
                        f"stamp_us: {(st.stamp_us - now) * 1e-6:.3f} s in the future "
                        f"(tolerance {self.rules.future_tolerance_s} s)",
                        "future",
                    )
                held = self._latest
                if held is not None:
                    if st.clock != held.clock:
                        raise PlatformMessageError(
                            f"clock: changed from {held.clock} to {st.clock}", "clock"
                        )
                    if not seq_after(st.seq, held.seq):
                        raise PlatformMessageError(
                            f"seq: {st.seq} does not follow {held.seq}", "seq"
                        )
                    if st.stamp_us < held.stamp_us:
                        raise PlatformMessageError(
                            f"stamp_us: {st.stamp_us} older than the held {held.stamp_us}",
                            "stamp",
                        )
            except PlatformMessageError as exc:
                self.dropped[exc.reason] += 1
                self.dropped_since_good[exc.reason] += 1
                self.last_error = str(exc)
                return False
            except Exception as exc:  # a bug here must not kill the feed (fuzz: a finding)
                self.dropped["internal"] += 1
                self.dropped_since_good["internal"] += 1
                self.last_error = f"internal: {exc!r}"
                return False
            self._latest = st
            self.accepted += 1
            self.dropped_since_good.clear()
            self._lock.notify_all()
            return True

    @property
    def rejected(self) -> int:
        return sum(self.dropped.values())

    def counts(self) -> dict[str, Any]:
        """What the feed received, accepted and dropped (per reason): for the summary."""
        with self._lock:
            return {
                "received": self.received,
                "accepted": self.accepted,
                "dropped": dict(sorted(self.dropped.items())),
                "last_error": self.last_error,
                "rules": {
                    "max_speed_mps": self.rules.max_speed_mps,
                    "max_accel_mps2": self.rules.max_accel_mps2,
                    "future_tolerance_s": self.rules.future_tolerance_s,
                },
            }

    def drop_note(self) -> str:
        """The messages dropped since the last good one, for a hold reason ("" if none)."""
        with self._lock:
            if not self.dropped_since_good:
                return ""
            n = sum(self.dropped_since_good.values())
            why = ", ".join(f"{k} {v}" for k, v in sorted(self.dropped_since_good.items()))
            return f"; {n} message(s) dropped since the last good one ({why}: {self.last_error})"

    def digest(self) -> tuple[Any, ...]:
        """The state a message could change (the fuzzer compares it around one)."""
        with self._lock:
            st = self._latest
            return (self.accepted, None if st is None else st.encode())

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
        self,
        frame: CommonFrame,
        now_us: int,
        max_extrapolation_s: float = 0.1,
        state: PlatformState | None = None,
    ) -> PlatformFix | None:
        """The latest state (or `state`, one already taken) in `frame`, extrapolated to
        `now_us` (None before the first)."""
        st = self.latest if state is None else state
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
        if self._sub is not None:
            with contextlib.suppress(zenoh.ZError):
                self._sub.undeclare()


class SimClock:
    """The lockstep clock on Zenoh: the bridge publishes it, the simulated platform reads it."""

    def __init__(self, session: zenoh.Session, key: str = CLOCK_KEY) -> None:
        self._pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

    def publish(self, now_us: int, engage_us: int = -1) -> None:
        """The mission clock and the engagement start (-1 before the guidance starts)."""
        self._pub.put(struct.pack(CLOCK_FORMAT, int(now_us), int(engage_us)))
