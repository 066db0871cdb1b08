"""Fuzzing the emulator's receive path (10,000 cases; 100,000 in `python -m benchmarks.fuzz`):
nothing raises out of it, no invalid frame changes the vehicle, telemetry keeps flowing,
memory stays flat. Plus the checks that make the fuzzing able to fail."""

from __future__ import annotations

import random
from collections import Counter

import pytest
from pymavlink.dialects.v20 import common as mavlink

from benchmarks.fuzz_mavlink import (
    KINDS,
    STATE_CHANGING,
    Case,
    FuzzReport,
    fuzz_config,
    inject,
    make_case,
    oracle_collision,
    packer,
    run_fuzz,
    signed_ok_case,
    state_changing,
)
from sim_autopilot import Emulator

SEED = 20261212
# (seed, index) of cases that once found something: replayed on every run, on the ground
# and airborne. (1, 73174): an oversized SET_POSITION_TARGET_LOCAL_NED whose padding filled
# the fields MAVLink 2 had truncated (coordinate_frame became 8), so it was a valid setpoint
# and changed the vehicle: a generator bug, fixed; the case must now stay rejected.
REGRESSIONS: list[tuple[int, int]] = [(1, 73174)]


def _valid(data: bytes) -> list:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return [m for m in p.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def test_ten_thousand_cases_in_process_and_over_udp() -> None:
    rep = run_fuzz(10_000, seed=SEED, udp=True, traced=1000)
    s = rep.summary()
    print("fuzz summary:", s)
    assert s["findings"] == []
    assert set(s["by_kind"]) >= {*KINDS} - {"oversized"} | {"oversized_frame", "signed_ok"}
    assert min(s["by_kind"].values()) >= 100
    # memory: flat over each traced window (10 samples); a leak of ~100 B per frame is 100 kB
    assert len(rep.memory_growth_bytes) == 2
    assert max(rep.memory_growth_bytes) < 32_000, rep.memory_samples
    # over UDP every datagram was handled, telemetry kept flowing, commands still answered
    assert s["udp_handled"] >= 0.99 * (
        s["frames"] - s["signed_ok_sent"] - s["collisions_not_judged"]
    )
    # telemetry during the flood bursts vs the idle windows interleaved with them (the same
    # machine load on both; an absolute rate failed once under heavy load, 5.4 vs 25 Hz).
    # The flood (5000 datagrams/s) takes most of a core in the same process, so on a loaded
    # 2-core machine the rate halves (measured 0.38 at load 6); a receive loop that stopped
    # publishing while it drains would give ~0.
    assert s["telemetry_idle_hz"] > 5.0  # LOCAL_POSITION_NED streams at 50 Hz
    assert s["telemetry_hz"] >= 0.2 * s["telemetry_idle_hz"], s
    assert s["answers_after"] is True


@pytest.mark.parametrize("airborne", [False, True])
@pytest.mark.parametrize(("seed", "index"), REGRESSIONS)
def test_recorded_cases_stay_rejected(seed: int, index: int, airborne: bool) -> None:
    emu = Emulator(fuzz_config(airborne=airborne, lockstep=airborne)).start()
    try:
        rep = FuzzReport()
        inject(emu, make_case(seed, index), rep)
        assert rep.findings == []
        assert emu.stats(0)["received"] == 1  # it passed the CRC: the vehicle refused it
    finally:
        emu.stop()


def test_cases_are_a_function_of_seed_and_index() -> None:
    assert make_case(3, 17) == make_case(3, 17)
    assert signed_ok_case(3, 17) == signed_ok_case(3, 17)
    assert [make_case(3, i).data for i in range(50)] != [make_case(4, i).data for i in range(50)]


def test_the_cases_test_what_they_claim() -> None:
    """Semantic kinds carry frames that pass the CRC (so the vehicle's own checks are what
    rejects them); byte-level kinds carry none; signed_ok frames carry a signature."""
    kinds: Counter = Counter()
    for i in range(3000):
        c = make_case(SEED, i)
        kinds[c.kind] += 1
        valid = _valid(c.data)
        if c.kind in ("absurd", "wrong_target", "oversized_frame"):
            assert len(valid) == 1 and valid[0].get_msgId() in STATE_CHANGING, c
        elif c.kind == "unknown_id":
            assert valid and valid[0].get_type().startswith("UNKNOWN_"), c
        elif c.kind in ("random", "bitflip", "truncated", "oversized_datagram"):
            assert not oracle_collision(c), c
        elif c.kind == "bad_flags":
            flags = c.data[2]
            assert flags & ~1 or (flags == 1 and valid and valid[0].get_msgId() in STATE_CHANGING)
    assert len(kinds) == len(KINDS) + 1  # oversized comes in two shapes
    s = signed_ok_case(SEED, 1)
    assert s.data[2] == 1 and len(_valid(s.data)) == 1 and not s.must_reject


def test_the_state_check_sees_a_change() -> None:
    """Positive control: valid state-changing frames injected as if they had to be rejected
    are reported; so a silent fuzz run means the frames really were refused."""
    emu = Emulator(fuzz_config(airborne=False, lockstep=False)).start()
    try:
        rep = FuzzReport()
        rng = random.Random(1)
        mav = packer(rng)
        for i in range(40):
            msg = state_changing(mav, 1, rng)
            inject(emu, Case(0, i, "control", bytes(msg.pack(mav))), rep)
        assert len(rep.findings) >= 10
        assert {f.what for f in rep.findings} == {"state changed"}
    finally:
        emu.stop()
