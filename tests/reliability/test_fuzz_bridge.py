"""Fuzzing the bridge's receive paths (10,000 telemetry frames and 10,000 platform messages;
100,000 in `python -m benchmarks.fuzz --target bridge`): nothing raises out of them, no
invalid frame changes the link's or the feed's state, memory stays flat. Plus the cases
the fuzzer once found, replayed, and the checks that make it able to fail."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from benchmarks.fuzz_bridge import (
    LINKS,
    TELEMETRY_KINDS,
    FuzzReport,
    link_digest,
    link_one,
    make_link,
    run_bridge_fuzz,
    telemetry_case,
)

SEED = 20261213
# (seed, index, link) of cases that found something in bridge/links.py before it was
# fixed (all replayed on every run):
#   (1, 4182 | 4025 | 4139, connecting): HOME_POSITION with a NaN / huge / inf local
#     position or altitude on a link without GPS_GLOBAL_ORIGIN: origin_from_home raised
#     ValueError out of poll() (lat_deg NaN, math domain error, alt_m inf);
#   (1, 1 | 11 | 68, holding) and (1, 4008, connecting): NaN/inf/1e30 values taken as
#     telemetry (LOCAL_POSITION_NED, PARAM_VALUE - a NaN MPC_XY_VEL_MAX passed the
#     preflight limit check -, NAMED_VALUE_FLOAT LINK_N), also inside oversized frames and
#     behind a random signature on an unsigned link.
# (1, 4012, connecting) was a generator bug: an "older" LOCAL_POSITION_NED sent to a link
# holding no position is plausible; the generator now sends absurd values there.
REGRESSIONS = [(1, 4182, "link-connecting"), (1, 4025, "link-connecting"),
               (1, 4139, "link-connecting"), (1, 1, "link"), (1, 11, "link"), (1, 68, "link"),
               (1, 4008, "link-connecting")]  # fmt: skip


def test_ten_thousand_frames_and_platform_messages() -> None:
    rep = run_bridge_fuzz(10_000, seed=SEED, traced=1000)
    s = rep.summary()
    print("bridge fuzz:", s, rep.platform_counts)
    assert s["findings"] == []
    kinds = set(TELEMETRY_KINDS) - {"oversized"} | {"oversized_frame", "oversized_datagram"}
    assert set(s["by_kind"]) >= kinds | {"forged", "platform_good", "platform_field"}
    assert min(v for k, v in s["by_kind"].items() if not k.startswith("platform")) >= 100
    # memory flat over each traced window (a leak of 100 B per case is 70 kB)
    assert len(rep.memory_growth_bytes) == 4
    assert max(rep.memory_growth_bytes) < 40_000, rep.memory_samples
    # the platform stream: every rule was hit and the good messages were taken
    pc = rep.platform_counts
    assert pc["accepted"] >= 1000 and "internal" not in pc["dropped"]
    assert set(pc["dropped"]) >= {"size", "magic", "version", "non_finite", "speed", "seq",
                                  "stamp", "future", "origin"}  # fmt: skip


@pytest.mark.parametrize(("seed", "index", "path"), REGRESSIONS)
def test_recorded_cases_stay_rejected(seed: int, index: int, path: str) -> None:
    link = make_link(path == "link-signed", path == "link-connecting")
    try:
        rep = FuzzReport()
        assert link_one(link, telemetry_case(seed, index, path), path, rep) is False
        assert rep.findings == []
        assert sum(link.implausible.values()) == 1  # it parsed: the value check refused it
    finally:
        link.close()


def test_the_oracle_sees_a_state_change_and_an_exception() -> None:
    """A valid frame does change the digest (so 'unchanged' means something), and a link
    whose receive path raises is reported."""
    link = make_link(False)
    try:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        ok = bytes(mav.local_position_ned_encode(700_000, 5, 6, -7, 0, 0, 0).pack(mav))
        case = telemetry_case(1, 0)
        rep = FuzzReport()
        assert link_one(link, type(case)(1, 0, "valid", ok), "link", rep) is True
        assert rep.findings[-1].what == "state changed"

        def boom(data: bytes) -> int:
            raise ValueError("boom")

        link.receive = boom  # type: ignore[method-assign]
        assert link_one(link, case, "link", rep) is True
        assert "boom" in rep.findings[-1].what
    finally:
        link.close()


def test_unknown_message_ids_do_not_grow_the_link() -> None:
    """pymavlink caches the last message of every type per system; 24-bit unknown ids made
    that cache grow by one entry per id (the fuzzer's memory finding)."""
    from benchmarks.fuzz_mavlink import v2_frame

    link = make_link(False)
    try:
        before = sum(len(s.messages) for s in link.conn.sysid_state.values())
        for mid in range(100_000, 102_000):
            link.receive(v2_frame(mid, b"\1" * 20, crc_extra=0, sysid=1, compid=1))
        after = sum(len(s.messages) for s in link.conn.sysid_state.values())
        assert after == before
    finally:
        link.close()


def test_cases_are_a_function_of_seed_index_and_link() -> None:
    for path in LINKS:
        a, b = telemetry_case(7, 123, path), telemetry_case(7, 123, path)
        assert a == b
    assert telemetry_case(7, 123) != telemetry_case(7, 124)


def test_a_plausible_stream_is_taken() -> None:
    """The link does take valid telemetry after the fuzz (it still works)."""
    link = make_link(False)
    try:
        d0 = link_digest(link)
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        link.receive(bytes(mav.local_position_ned_encode(700_000, 5, 6, -7, 1, 0, 0).pack(mav)))
        assert link_digest(link) != d0 and link.kin is not None
        assert link.kin.t_boot_ms == 700_000 and math.isclose(link.kin.vel[0], 1.0)
    finally:
        link.close()
