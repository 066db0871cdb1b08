"""Real time: the emulator reads what arrived at its next step, not on arrival (so a client
on this host is not preempted in its sendto; sim_autopilot package docstring)."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot import EmulatorConfig, VehicleConfig

DT = 0.05  # a long step, so "at the next step" and "on arrival" are far apart


def test_a_command_is_answered_at_the_next_step_not_on_arrival(emu_factory) -> None:
    _emu, c = emu_factory(EmulatorConfig(vehicles=(VehicleConfig(),), dt_s=DT))
    latencies = []
    for _ in range(5):
        c.clear("LOCAL_POSITION_NED")
        c.wait("LOCAL_POSITION_NED", timeout=2.0)  # a step has just been taken
        t0 = time.monotonic()
        ack = c.command(1, mavlink.MAV_CMD_REQUEST_MESSAGE, 148)  # AUTOPILOT_VERSION
        latencies.append(time.monotonic() - t0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    # sent just after a step: handled at the next one, most of a step later (on arrival it
    # takes 0.3 ms); the median, as a late-woken client sends later in the step; and no
    # answer waits steps longer (the bound leaves a loaded machine its scheduling slack)
    assert sorted(latencies)[2] > 0.5 * DT, latencies
    assert max(latencies) < 3 * DT, latencies
