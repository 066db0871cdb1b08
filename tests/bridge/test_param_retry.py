"""Parameter reads and sets, and commands, over a lossy link: asked again until answered
(bridge.links).

Over 20 % loss each way a round trip fails 36 % of the time; with three tries the sweep's
preflight found one of its dozen parameters unanswered in 5 of 18 runs. The link now asks
`PARAM_ATTEMPTS` times within the timeout."""

from __future__ import annotations

import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from bridge.links import PARAM_ATTEMPTS, WAIT_WALL_FACTOR, AutopilotLink, Result
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from tandem_cli.procs import free_port


class Swallow:
    """Wraps the link's MAVLink sender: the first `n` calls of `method` are lost."""

    def __init__(self, mav: Any, method: str, n: int) -> None:
        self.mav, self.method, self.left, self.sent = mav, method, n, 0

    def __getattr__(self, name: str) -> Any:
        fn = getattr(self.mav, name)
        if name != self.method:
            return fn

        def send(*a: Any, **k: Any) -> Any:
            self.sent += 1
            if self.left > 0:
                self.left -= 1
                return None
            return fn(*a, **k)

        return send


@pytest.fixture
def link():
    p = free_port()
    emu = Emulator(EmulatorConfig(vehicles=(VehicleConfig(bind_port=0, target_port=p),))).start()
    lk = AutopilotLink(f"udpin:127.0.0.1:{p}", "A")
    try:
        assert lk.wait_heartbeat(5.0) is Result.SUCCESS
        yield lk
    finally:
        lk.close()
        emu.stop()


def _swallow(lk: AutopilotLink, method: str, n: int) -> Swallow:
    sw = Swallow(lk._tx(), method, n)
    lk._tx = lambda: sw  # type: ignore[method-assign]
    return sw


def test_a_read_lost_up_to_attempts_minus_one_times_is_still_answered(link) -> None:
    clean = link.get_param("MPC_XY_VEL_MAX")
    assert clean is not None
    sw = _swallow(link, "param_request_read_send", PARAM_ATTEMPTS - 1)
    assert link.get_param("MPC_XY_VEL_MAX", timeout=1.6) == clean
    assert sw.sent == PARAM_ATTEMPTS  # the last try got through


def test_a_read_lost_every_time_is_none_after_attempts_tries(link) -> None:
    sw = _swallow(link, "param_request_read_send", 10**6)
    assert link.get_param("MPC_XY_VEL_MAX", timeout=0.8, attempts=4) is None
    assert sw.sent == 4


def test_a_set_lost_several_times_is_still_confirmed(link) -> None:
    sw = _swallow(link, "param_set_send", 5)
    assert link.set_param("COM_OBL_RC_ACT", 5, integer=True, timeout=1.6) is Result.SUCCESS
    assert sw.sent == 6
    assert link.get_param("COM_OBL_RC_ACT") == 5


def test_a_command_lost_several_times_is_still_acknowledged(link) -> None:
    """COMMAND_LONG is sent again within its timeout until acknowledged (here a
    MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION, the first 5 sends lost)."""
    sw = _swallow(link, "command_long_send", 5)
    res = link.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (148.0,), timeout=1.6)
    assert res is Result.SUCCESS and sw.sent == 6


def _timed_wait(clock: Any, timeout: float) -> float:
    """Wall seconds an unanswerable wait of `timeout` takes on the wait clock `clock`."""
    link = AutopilotLink("udpin:127.0.0.1:0", "A")
    try:
        if clock is not None:
            link.wait_clock_s = clock
        t0 = time.monotonic()
        assert not link._wait(lambda: False, timeout, None)
        return time.monotonic() - t0
    finally:
        link.conn.close()


def test_a_wait_runs_on_the_mission_clock_in_lockstep() -> None:
    """A lossy emulated world runs slower than the wall (0.55-0.6 x in the sweep): a wait
    for a heartbeat measured on the wall saw too few of them. On a mission clock at half
    the wall's rate a 0.4 s wait lasts 0.8 s of wall time, at most WAIT_WALL_FACTOR x its
    timeout; on a clock that stands still (no telemetry) the wall's timeout ends it."""
    t0 = time.monotonic()
    half = _timed_wait(lambda: 0.5 * (time.monotonic() - t0) + 1.0, 0.4)
    assert 0.79 <= half < WAIT_WALL_FACTOR * 0.4
    assert 0.39 <= _timed_wait(lambda: 7.0, 0.4) < 0.8  # frozen: the wall timeout
    assert 0.39 <= _timed_wait(None, 0.4) < 0.8  # the default: wall time
    crawl = _timed_wait(lambda: 0.01 * (time.monotonic() - t0) + 2.0, 0.2)
    assert 0.59 <= crawl < 0.9  # the wall bound: 3 x 0.2 s
