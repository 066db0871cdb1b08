"""A second, independent client stack: the same mission step (arm, take off, OFFBOARD,
acceleration setpoints, hold) through MAVSDK and through the bridge's pymavlink link gives
the same vehicle response (this keeps us honest about PX4 semantics)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from bridge.links import HOLD, OFFBOARD, AutopilotLink, Result, Setpoint
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from tandem_cli.procs import free_port

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import AccelerationNed, Offboard  # noqa: E402

A_CMD = 1.0
MASK_ACC_ONLY = 0x0C3F  # what MAVSDK's set_acceleration_ned sends


def _wait(pred, timeout: float, what: str, tick=None) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if tick is not None:
            tick()
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _emulator(port: int) -> Emulator:
    cfg = EmulatorConfig(vehicles=(VehicleConfig(bind_port=0, target_port=port),))
    return Emulator(cfg).start()


def _velocity_after(emu: Emulator, seconds: float) -> float:
    """North velocity `seconds` after the acceleration started (truth, sim clock)."""
    _wait(lambda: emu.truth(0).vel[0] > 0.02, 3, "moving")
    t0 = emu.time_ms / 1000.0 - emu.truth(0).vel[0] / A_CMD
    _wait(lambda: emu.time_ms / 1000.0 >= t0 + seconds, seconds + 2, "time")
    return emu.truth(0).vel[0]


def _mavsdk_path() -> tuple[float, tuple[int, int]]:
    port = free_port()
    emu = _emulator(port)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    try:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
        _wait(
            lambda: sdk.system_count() == 1 and sdk.get_systems()[0].has_autopilot(), 10, "system"
        )
        system = sdk.get_systems()[0]
        action, offboard = Action(system), Offboard(system)  # keep referenced (docs/px4-mavlink.md)
        _wait(lambda: emu.stats(0)["sent"].get(148, 0) > 0, 3, "AUTOPILOT_VERSION")
        action.arm()
        action.takeoff()
        _wait(lambda: emu.truth(0).mode == HOLD and not emu.truth(0).on_ground, 10, "airborne")
        offboard.set_acceleration_ned(AccelerationNed(A_CMD, 0.0, 0.0))
        offboard.start()
        _wait(lambda: emu.truth(0).mode == OFFBOARD, 3, "OFFBOARD")
        v = _velocity_after(emu, 2.0)
        offboard.stop()
        _wait(lambda: emu.truth(0).mode == HOLD, 3, "Hold")
        return v, emu.truth(0).mode
    finally:
        sdk.destroy()
        emu.stop()


def _pymavlink_path() -> tuple[float, tuple[int, int]]:
    port = free_port()
    link = AutopilotLink(f"udpin:127.0.0.1:{port}", "A")
    emu = _emulator(port)
    last = [0.0]

    def stream() -> None:
        if time.monotonic() - last[0] >= 0.05:  # 20 Hz, as MAVSDK
            last[0] = time.monotonic()
            link.send_setpoint(
                Setpoint(MASK_ACC_ONLY, acc=np.array([A_CMD, 0.0, 0.0])), link.last_t_boot_ms
            )

    try:
        assert link.wait_heartbeat(10) is Result.SUCCESS
        _wait(lambda: link.global_alt_m is not None, 5, "GLOBAL_POSITION_INT", link.poll)
        assert link.arm() is Result.SUCCESS
        assert link.takeoff(link.global_alt_m + 2.5) is Result.SUCCESS
        _wait(
            lambda: emu.truth(0).mode == HOLD and not emu.truth(0).on_ground,
            10,
            "airborne",
            link.poll,
        )
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:  # stream before the switch, as PX4 wants
            link.poll()
            stream()
            time.sleep(0.01)
        assert link.set_mode(OFFBOARD, tick=stream) is Result.SUCCESS
        end = time.monotonic() + 6.0
        v = None
        while time.monotonic() < end and v is None:
            link.poll()
            stream()
            if emu.truth(0).vel[0] > 0.02:
                break
            time.sleep(0.01)
        t0 = emu.time_ms / 1000.0 - emu.truth(0).vel[0] / A_CMD
        while emu.time_ms / 1000.0 < t0 + 2.0:
            link.poll()
            stream()
            time.sleep(0.005)
        v = emu.truth(0).vel[0]
        assert link.set_mode(HOLD) is Result.SUCCESS
        return v, emu.truth(0).mode
    finally:
        link.close()
        emu.stop()


def test_mavsdk_and_pymavlink_paths_agree():
    v_sdk, mode_sdk = _mavsdk_path()
    v_pym, mode_pym = _pymavlink_path()
    assert v_sdk == pytest.approx(A_CMD * 2.0, rel=0.03)
    assert v_pym == pytest.approx(A_CMD * 2.0, rel=0.03)
    assert math.isclose(v_sdk, v_pym, rel_tol=0.03)
    assert mode_sdk == mode_pym == HOLD
