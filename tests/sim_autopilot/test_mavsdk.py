"""An independent peer: MAVSDK 4.x (PX4's own client SDK) flies the emulated vehicles."""

from __future__ import annotations

import math
import time

import pytest
from sim_helpers import free_ports

from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import AccelerationNed, Offboard  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402


def wait(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def flown():
    (port,) = free_ports(1)
    cfg = EmulatorConfig(
        vehicles=(
            VehicleConfig(bind_port=0, target_port=port, params={"MPC_TKO_SPEED": 3.0}),
            VehicleConfig(start_ned=(0.0, 2.0, 0.0), bind_port=0, target_port=port),
        )
    )
    emu = Emulator(cfg).start()
    # Trap (docs/px4-mavlink.md): Configuration(ComponentType...) crashes; use the factory.
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    assert result.name == "SUCCESS"
    try:
        yield emu, sdk
    finally:
        sdk.destroy()
        emu.stop()
        assert not emu.errors, emu.errors[0]


def test_mavsdk_discovers_arms_takes_off_and_flies_offboard(flown):
    emu, sdk = flown
    wait(
        lambda: sdk.system_count() == 2 and all(s.has_autopilot() for s in sdk.get_systems()),
        10,
        "2 systems",
    )
    systems = {s.get_system_id(): s for s in sdk.get_systems()}
    assert set(systems) == {1, 2}
    sys1 = systems[1]
    # Plugins must stay referenced (docs/px4-mavlink.md): their streams stop when collected.
    action, offboard, telemetry = Action(sys1), Offboard(sys1), Telemetry(sys1)

    # Observed trap: right after discovery, before AUTOPILOT_VERSION has been answered,
    # MAVSDK 4.1's set_takeoff_altitude reports success without sending any PARAM_SET.
    wait(lambda: emu.stats(0)["sent"].get(148, 0) > 0, 3, "AUTOPILOT_VERSION answered")
    action.set_takeoff_altitude(3.0)  # PARAM_SET MIS_TAKEOFF_ALT through MAVSDK's param client
    wait(lambda: emu.param(0, "MIS_TAKEOFF_ALT") == 3.0, 2, "MIS_TAKEOFF_ALT = 3")
    action.arm()
    wait(lambda: telemetry.armed(), 3, "armed telemetry")
    action.takeoff()
    wait(lambda: emu.truth(0).mode == (4, 3) and not emu.truth(0).on_ground, 8, "takeoff done")
    wait(
        lambda: telemetry.flight_mode() == FlightMode.HOLD and telemetry.in_air(), 3, "HOLD in air"
    )
    assert abs(emu.truth(0).pos_local[2] + 3.0) < 0.15
    time.sleep(0.3)

    # position_velocity_ned matches the truth (hovering: no latency term).
    pv = telemetry.position_velocity_ned()
    truth = emu.truth(0)
    assert (
        math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), truth.pos_local)
        < 0.02
    )
    assert not emu.truth(1).armed  # vehicle 2 untouched

    # Offboard acceleration: MAVSDK re-sends at 20 Hz (type_mask 0x0C3F, LOCAL_NED).
    a = 1.0
    offboard.set_acceleration_ned(AccelerationNed(a, 0.0, 0.0))
    offboard.start()
    wait(lambda: emu.truth(0).mode == (6, 0), 3, "OFFBOARD")
    samples = []
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        t = emu.truth(0)
        samples.append((emu.time_ms / 1000.0, t.vel[0], t.pos_local, t.vel))
        pv = telemetry.position_velocity_ned()
        vel_tel = (pv.velocity.north_m_s, pv.velocity.east_m_s, pv.velocity.down_m_s)
        if t.vel[0] > 0.5:  # moving: telemetry lags the truth by at most a few samples
            assert math.dist(vel_tel, t.vel) < 0.1
        time.sleep(0.05)
    moving = [s for s in samples if s[1] > 0.05]
    (t1, v1, *_), (t2, v2, *_) = moving[0], moving[-1]
    t_start = t1 - v1 / ((v2 - v1) / (t2 - t1))
    v_at_2s = v1 + (v2 - v1) * (t_start + 2.0 - t1) / (t2 - t1)
    assert v_at_2s == pytest.approx(a * 2.0, rel=0.02)
    assert emu.truth(0).mode == (6, 0)  # MAVSDK kept streaming: its watchdog is satisfied
    # ideal response, afz = 0: vertical velocity unchanged (open loop, no altitude hold).
    assert abs(moving[-1][3][2] - moving[0][3][2]) < 1e-6

    # offboard.stop() -> Hold: brake and hold.
    offboard.stop()
    wait(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3, "HOLD after stop")
    wait(lambda: math.hypot(*emu.truth(0).vel) < 0.05, 8, "stopped")
    p0 = emu.truth(0).pos_local
    time.sleep(0.5)
    assert math.dist(p0, emu.truth(0).pos_local) < 0.05
    assert emu.truth(0).armed

    # The second vehicle answers MAVSDK too.
    action2 = Action(systems[2])
    action2.arm()
    wait(lambda: emu.truth(1).armed, 3, "vehicle 2 armed")
