"""The platform feed's rules, one by one: a message that breaks one is dropped and counted
under its reason, the state held before stays the latest, and the next good one is taken.
(In flight, the stale feed that follows ends in the safety hold: test_faults.py.)"""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest

from bridge.frames import Geodetic
from bridge.platform import (
    REASONS,
    FeedRules,
    PlatformFeed,
    PlatformState,
    seq_after,
)
from bridge.service import MissionConfig
from guidance.scenarios import load_scenario
from mavwire.platform_record import CLOCK_SIM, CLOCK_UNIX

O = Geodetic(47.397742, 8.545594, 488.0)
NOW_US = 5_000_000


def state(seq: int, stamp_us: int, **kw) -> PlatformState:
    base = dict(
        seq=seq,
        stamp_us=stamp_us,
        clock=CLOCK_SIM,
        origin=O,
        pos_ned=np.array([1.0, 2.0, -0.5]),
        vel_ned=np.array([3.0, -4.0, 0.0]),
        acc_ned=np.array([0.5, 0.0, 0.0]),
        a_max=0.7,
    )
    return PlatformState(**{**base, **kw})


def feed_holding_one() -> PlatformFeed:
    feed = PlatformFeed(None, rules=FeedRules(max_speed_mps=10.0, max_accel_mps2=5.0))
    feed.sim_now_us = lambda: NOW_US
    assert feed.offer(state(10, NOW_US - 20_000).encode())
    return feed


def _version(data: bytes) -> bytes:
    return data[:4] + bytes([2]) + data[5:]


def _patch(data: bytes, offset: int, fmt: str, value: float) -> bytes:
    field = struct.pack(fmt, value)
    return data[:offset] + field + data[offset + len(field) :]


GOOD = state(11, NOW_US)
BROKEN: list[tuple[str, bytes]] = [
    ("size", GOOD.encode()[:-1]),
    ("size", GOOD.encode() + b"\0"),
    ("size", b""),
    ("magic", b"TLPX" + GOOD.encode()[4:]),
    ("version", _version(GOOD.encode())),
    ("clock", GOOD.encode()[:5] + bytes([7]) + GOOD.encode()[6:]),
    ("origin", _patch(GOOD.encode(), 20, "<d", 91.0)),  # lat_deg
    ("origin", _patch(GOOD.encode(), 28, "<d", math.nan)),  # lon_deg
    ("non_finite", state(11, NOW_US, pos_ned=np.array([math.nan, 0, 0])).encode()),
    ("non_finite", state(11, NOW_US, vel_ned=np.array([0, math.inf, 0])).encode()),
    ("non_finite", state(11, NOW_US, acc_ned=np.array([0, 0, -math.inf])).encode()),
    ("non_finite", state(11, NOW_US, a_max=math.nan).encode()),
    ("non_finite", state(11, NOW_US, heading_deg=math.nan).encode()),
    ("speed", state(11, NOW_US, vel_ned=np.array([8.0, 0.0, 6.1])).encode()),  # |v| 10.06
    ("accel", state(11, NOW_US, acc_ned=np.array([0.0, 5.01, 0.0])).encode()),
    ("a_max", state(11, NOW_US, a_max=-0.1).encode()),
    ("a_max", state(11, NOW_US, a_max=5.5).encode()),
    ("seq", state(10, NOW_US).encode()),  # a duplicate
    ("seq", state(9, NOW_US).encode()),  # older
    ("seq", state(0, NOW_US).encode()),  # a publisher restarted from 0
    ("seq", state(10 + 2**31, NOW_US).encode()),  # half the sequence space away
    ("stamp", state(11, NOW_US - 40_000).encode()),  # newer seq, older time of validity
    ("clock", state(11, NOW_US, clock=CLOCK_UNIX).encode()),  # the held state is sim time
    ("future", state(11, NOW_US + 200_001).encode()),  # tolerance 0.2 s
    ("future", state(11, 2**62).encode()),
]


@pytest.mark.parametrize(("reason", "data"), BROKEN, ids=[f"{r}-{i}" for i, (r, _) in
                                                        enumerate(BROKEN)])  # fmt: skip
def test_a_message_breaking_a_rule_is_dropped_counted_and_never_used(
    reason: str, data: bytes
) -> None:
    feed = feed_holding_one()
    held = feed.latest
    assert held is not None
    assert feed.offer(data) is False
    assert feed.latest is held  # the previous good state stays in use
    c = feed.counts()
    assert c["dropped"] == {reason: 1}, feed.last_error
    assert c["received"] == 2 and c["accepted"] == 1
    assert feed.drop_note().startswith(f"; 1 message(s) dropped since the last good one ({reason}")
    # the next good message is taken and clears the note, the totals stay
    assert feed.offer(GOOD.encode())
    assert feed.latest is not None and feed.latest.seq == 11
    assert feed.drop_note() == ""
    assert feed.counts()["dropped"] == {reason: 1}


def test_every_reason_has_a_case() -> None:
    assert {r for r, _ in BROKEN} == set(REASONS)


def test_what_the_rules_accept() -> None:
    feed = feed_holding_one()
    assert feed.offer(state(11, NOW_US - 20_000).encode())  # same stamp, next seq
    assert feed.offer(state(15, NOW_US + 200_000).encode())  # gaps; at the tolerance
    # exactly at the bounds: |v| = 10, |a| = 5, a_max = 5
    assert feed.offer(state(16, NOW_US + 200_000, vel_ned=np.array([6.0, 8.0, 0.0]),
                            acc_ned=np.array([3.0, 0.0, -4.0]), a_max=5.0).encode())  # fmt: skip
    assert feed.counts()["dropped"] == {}
    # uint32 wrap-around is "after"
    assert seq_after(0, 0xFFFFFFFF) and seq_after(5, 0xFFFFFFF0)
    assert not seq_after(0xFFFFFFFF, 0) and not seq_after(3, 3)


def test_unix_stamps_are_judged_against_the_wall_clock() -> None:
    feed = PlatformFeed(None)  # no sim clock set: only UNIX stamps are judged
    now = time.time_ns() // 1000
    assert feed.offer(state(1, now, clock=CLOCK_UNIX).encode())
    assert not feed.offer(state(2, now + 5_000_000, clock=CLOCK_UNIX).encode())
    assert feed.counts()["dropped"] == {"future": 1}
    other = PlatformFeed(None)
    assert other.offer(state(1, 2**62, clock=CLOCK_SIM).encode())  # not judged without a clock


def test_rules_and_mission_config_validate() -> None:
    with pytest.raises(ValueError, match="max_speed_mps: must be finite and > 0"):
        FeedRules(max_speed_mps=0.0)
    with pytest.raises(ValueError, match="future_tolerance_s"):
        FeedRules(future_tolerance_s=math.nan)
    case = load_scenario("scenarios/paper-stationary.toml").cases[0]
    with pytest.raises(ValueError, match="platform_max_accel_mps2: must be finite and > 0"):
        MissionConfig(case=case, platform_max_accel_mps2=-1.0)
    with pytest.raises(ValueError, match="platform_future_tolerance_s: must be finite and >= 0"):
        MissionConfig(case=case, platform_future_tolerance_s=-0.1)
    cfg = MissionConfig(case=case, platform_max_speed_mps=12.0)
    assert cfg.feed_rules == FeedRules(12.0, 20.0, 0.2)
