"""Lockstep: the documented handshake, determinism, and faster-than-real-time stepping."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot import EmulatorConfig, VehicleConfig
from sim_autopilot.scenario import config_from_case, load_case

STATIONARY = Path(__file__).resolve().parents[2] / "scenarios" / "paper-stationary.toml"
ACCEL_Z_POS = 2363  # z position + horizontal acceleration (docs/px4-mavlink.md)


def lockstep_flight(emu_factory, n_steps, response="px4", coupling="rigid", seed=7):
    """Fly the paper's stationary case in lockstep with a client whose setpoints depend only
    on the states it receives. Returns (LOCAL_POSITION_NED stream, wall seconds, emulator)."""
    base = EmulatorConfig(
        vehicles=(
            VehicleConfig(response=response),
            VehicleConfig(response=response, start_ned=(0.0, 2.0, 0.0)),
        ),
        coupling=coupling,
        lockstep=True,
        lockstep_timeout_s=2.0,  # a loaded CI machine must not trigger the fallback
        airborne=True,
        seed=seed,
    )
    cfg = config_from_case(load_case(STATIONARY, "thetaL-90"), base)
    emu, c = emu_factory(cfg)
    stream: list[tuple] = []
    t_expected = 0
    t0 = time.monotonic()
    for k in range(n_steps):
        states = {}
        for sysid in (1, 2):
            m = c.wait(
                "LOCAL_POSITION_NED",
                lambda m, s=sysid, t=t_expected: m.get_srcSystem() == s and m.time_boot_ms == t,
                timeout=2.0,
            )
            states[sysid] = m
            stream.append((sysid, m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz))
        c.clear("LOCAL_POSITION_NED")
        if k == 100:  # an in-band command: handled before the step it precedes
            c.route(1)
            c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 9.0, 9)
        for sysid, m in states.items():
            # A deterministic law of the received state: steer both toward (0, 0).
            ax = -0.05 * m.x - 0.4 * m.vx
            ay = -0.05 * m.y - 0.4 * m.vy
            c.setpoint(
                sysid, ACCEL_Z_POS, pos=(0.0, 0.0, m.z), acc=(ax, ay, 0.0), time_boot_ms=t_expected
            )
        t_expected += 10
    wall = time.monotonic() - t0
    return stream, wall, emu


def test_lockstep_is_deterministic_and_faster_than_real_time(emu_factory):
    n = 400
    s1, wall1, emu1 = lockstep_flight(emu_factory, n)
    s2, wall2, emu2 = lockstep_flight(emu_factory, n)
    assert len(s1) == 2 * n
    assert s1 == s2  # bit-identical telemetry
    assert emu1.stats(0)["stalls"] == 0 and emu2.stats(0)["stalls"] == 0
    assert emu1.param(0, "MPC_XY_VEL_MAX") == 9.0
    # The stream is a real flight, not a frozen one: the vehicles moved.
    assert math.dist(s1[0][2:4], s1[-2][2:4]) > 10.0
    # 4 s of flight took less wall time than 4 s.
    steps_per_s = n / min(wall1, wall2)
    print(f"lockstep: {steps_per_s:.0f} steps/s with 2 vehicles and a client")
    assert steps_per_s > 100.0
    # Rigid coupling held throughout.
    assert abs(math.dist(emu1.truth(0).pos_world, emu1.truth(1).pos_world) - 2.0) < 1e-9


def test_a_different_seed_changes_the_px4_drift(emu_factory):
    s1, _, _ = lockstep_flight(emu_factory, 150, seed=1)
    s2, _, _ = lockstep_flight(emu_factory, 150, seed=2)
    assert s1 != s2


def test_lockstep_waits_for_the_client_then_times_out(emu_factory):
    cfg = EmulatorConfig(
        vehicles=(VehicleConfig(start_ned=(0, 0, -5.0)),),
        lockstep=True,
        lockstep_timeout_s=0.3,
        airborne=True,
    )
    emu, c = emu_factory(cfg)
    time.sleep(0.15)
    assert emu.steps == 0  # waiting for the first setpoint
    c.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms == 0)  # repeated while waiting
    # A stale stamp does not release the step; a current one does.
    c.setpoint(1, 0b1101_1100_0111, time_boot_ms=0)
    c.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms == 10, timeout=1.0)
    assert emu.stats(0)["stalls"] == 0
    c.setpoint(1, 0b1101_1100_0111, time_boot_ms=0)  # stale: T is now 10
    time.sleep(0.15)
    assert emu.time_ms == 10
    # Nobody answers: after the timeout the world keeps real-time pace (no deadlock) and the
    # offboard-loss failsafe runs.
    assert emu.wait_until(lambda e: e.time_ms > 1500, 3.0)
    assert emu.stats(0)["stalls"] == 1
    assert emu.truth(0).mode != (6, 0)


def test_lockstep_ground_start_steps_without_participants(emu_factory):
    cfg = EmulatorConfig(
        vehicles=(VehicleConfig(), VehicleConfig(start_ned=(0, 2, 0))),
        lockstep=True,
        lockstep_timeout_s=0.1,
    )
    emu, c = emu_factory(cfg)
    assert emu.wait_until(lambda e: e.time_ms >= 500, 2.0)
    ack = c.command(2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == 0


def test_config_rejects_bad_values():
    import pytest

    for kw, word in (
        ({"coupling": "elastic"}, "coupling"),
        ({"dt_s": 0.0105}, "dt_s"),
        ({"sigma": 1.0}, "sigma"),
        ({"lockstep_timeout_s": 0.0}, "lockstep_timeout_s"),
        ({"vehicles": ()}, "vehicles"),
        (
            {
                "coupling": "rigid",
                "vehicles": (VehicleConfig(), VehicleConfig(start_ned=(0, 5, 0))),
            },
            "vehicles",
        ),
    ):
        with pytest.raises(ValueError, match=word):
            EmulatorConfig(**kw)
    for kw, word in (
        ({"response": "perfect"}, "response"),
        ({"start_ned": (0.0, math.nan, 0.0)}, "start_ned"),
        ({"params": {"NOPE": 1.0}}, "params"),
        ({"mass_kg": -1.0}, "mass_kg"),
    ):
        with pytest.raises(ValueError, match=word):
            VehicleConfig(**kw)
    with pytest.raises(ValueError, match="COM_OBL_RC_ACT"):
        from sim_autopilot import Emulator

        Emulator(replace(EmulatorConfig(), vehicles=(VehicleConfig(params={"COM_OBL_RC_ACT": 9}),)))
