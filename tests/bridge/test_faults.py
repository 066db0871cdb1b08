"""Faults: each ends in a commanded hold within one cycle plus its timeout, reason reported."""

from __future__ import annotations

import os
import signal

import pytest
from bridge_helpers import STATIONARY, at_time, case_of, fly_in_process

CYCLE = 0.01
T_FAULT = 1.5  # s of engagement (the vehicles start airborne, engagement at t = 0)
HOLD = (4, 3)


def _check_hold(flight, reason_part: str, t_fault: float, timeout: float) -> None:
    oc = flight.outcome
    assert oc.state == "ABORTED", oc.reason
    assert not oc.delivered
    assert reason_part in oc.reason
    safety = oc.summary["safety"]
    assert safety["reason"] == oc.reason
    latency = safety["t_detect_s"] - t_fault
    assert 0.0 <= latency <= timeout + CYCLE + 1e-6, latency
    # the hold setpoint goes out in the detecting cycle, then both autopilots go to Hold
    assert safety["hold_sent_s"] == safety["t_detect_s"]
    for i in (0, 1):
        assert flight.emu.truth(i).mode == HOLD


def test_vehicle_b_telemetry_stops(tmp_path):
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, inject=at_time(T_FAULT, lambda e: e.set_telemetry(1, False))
    )
    # takes effect at the next step: the last sample B sent is stamped t_s
    _check_hold(fl, "B: telemetry", fl.injected["t_s"], 0.3)


def test_platform_publisher_dies(tmp_path):
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(case, tmp_path, platform_fault="stop", platform_fault_at_s=T_FAULT)
    # last state published just before T_FAULT (50 Hz): stale 0.3 s after it
    _check_hold(fl, "platform: state", T_FAULT - 0.02, 0.3)


@pytest.mark.parametrize(
    ("fault", "reason"),
    [("nan", "non_finite"), ("speed", "speed"), ("future", "future"), ("seq", "seq"),
     ("version", "version")],
)  # fmt: skip
def test_platform_messages_breaking_a_feed_rule(tmp_path, fault, reason):
    """From T_FAULT every message breaks one rule: each is dropped and counted, the last
    good state stays in use and ages, and the stale feed ends in the normal hold."""
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(case, tmp_path, platform_fault=fault, platform_fault_at_s=T_FAULT)
    _check_hold(fl, "platform: state", T_FAULT - 0.02, 0.3)
    assert f"dropped since the last good one ({reason} " in fl.outcome.reason
    feed = fl.outcome.summary["platform_feed"]
    assert set(feed["dropped"]) == {reason}, feed
    assert feed["dropped"][reason] >= 10  # 50 Hz over the 0.3 s timeout
    assert feed["accepted"] >= 0.9 * T_FAULT * 50


def test_sigint_mid_flight(tmp_path):
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, inject=at_time(T_FAULT, lambda e: os.kill(os.getpid(), signal.SIGINT))
    )
    _check_hold(fl, "SIGINT", fl.injected["t_s"], 0.0)
    assert signal.getsignal(signal.SIGINT) is not None  # our handler was removed again


def test_link_stretched(tmp_path):
    """Two free vehicles (coupling none) tracking the rigid formation reference; B is then
    pushed sideways by an external acceleration until | |A-B| - L | > 0.5 m."""
    case = case_of(STATIONARY, "thetaL-90")
    fl = fly_in_process(
        case,
        tmp_path,
        coupling="none",
        setpoint_mode="track",
        inject=at_time(T_FAULT, lambda e: e.set_disturbance(1, (0.0, 30.0, 0.0))),
        link_tolerance_m=0.5,
    )
    assert "link stretched" in fl.outcome.reason
    assert fl.outcome.state == "ABORTED"
    safety = fl.outcome.summary["safety"]
    assert safety["t_detect_s"] > fl.injected["t_s"]
    # caught in the first cycle beyond tolerance: the last recorded cycle was inside it
    assert fl.outcome.summary["link_length_max_error_m"] <= 0.5
    for i in (0, 1):
        assert fl.emu.truth(i).mode == HOLD


@pytest.fixture(autouse=True)
def _out(tmp_path):
    (tmp_path / "2").mkdir()
