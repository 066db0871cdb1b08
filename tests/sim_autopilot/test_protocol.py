"""The wire protocol against PX4's semantics (docs/px4-mavlink.md), with a pymavlink client."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sim_helpers import NAN, two_vehicles

from sim_autopilot import EmulatorConfig, Origin, VehicleConfig, geo
from sim_autopilot.params import SPECS

M = mavlink
ACCEPTED, TEMP_REJ, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
HOLD = 0x03040000
OFFBOARD = 0x00060000
POSCTL = 0x00030000
# type_mask values
POSITION = 0b1101_1111_1000  # x y z, yaw rate ignored
VELOCITY = 0b1101_1100_0111
ACCEL_ONLY = 0x0C3F  # what MAVSDK's set_acceleration_ned sends
POS_VEL = 0b1101_1100_0000
POS_VEL_ACC = 0b1000_0000_0000  # 2048
Z_POS_XY_ACC = 2363  # docs/px4-mavlink.md: z position + horizontal acceleration


def airborne(**kw):
    return EmulatorConfig(
        vehicles=(
            VehicleConfig(start_ned=(0.0, 0.0, -10.0), **kw),
            VehicleConfig(start_ned=(0.0, 2.0, -10.0), **kw),
        ),
        airborne=True,
    )


def test_heartbeat_identity_and_ids(emu_factory):
    _emu, c = emu_factory(vehicles=two_vehicles())
    for sysid in (1, 2):
        hb = c.heartbeat(sysid)
        assert hb.get_srcComponent() == 1
        assert (hb.type, hb.autopilot) == (2, 12)
        assert hb.base_mode & 1 and not hb.base_mode & 128
        assert hb.custom_mode == HOLD
        assert hb.system_status == 3  # STANDBY
    assert {
        c.wait("ATTITUDE", lambda m, s=s: m.get_srcSystem() == s).get_srcSystem() for s in (1, 2)
    } == {1, 2}


def test_arm_disarm_and_prearm_refusal(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles())
    ack = c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == ACCEPTED
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    assert (ack.target_system, ack.target_component) == (245, 190)
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.base_mode & 128)
    assert hb.system_status == 4  # ACTIVE
    assert not emu.truth(1).armed  # the other vehicle is untouched
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == ACCEPTED
    assert not emu.truth(0).armed
    emu.set_ready(1, False)
    assert c.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == TEMP_REJ
    assert not emu.truth(1).armed
    sys_status = c.wait(
        "SYS_STATUS",
        lambda m: m.get_srcSystem() == 2 and not m.onboard_control_sensors_health & 0x10000000,
    )
    assert sys_status is not None
    assert c.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196).result == ACCEPTED
    assert emu.truth(1).armed
    assert c.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5).result == DENIED
    assert emu.truth(1).armed


def test_auto_disarm_without_takeoff(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles(params={"COM_DISARM_PRFLT": 0.3}))
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert emu.wait_until(lambda e: not e.truth(0).armed, 2.0)


def test_disarm_in_air_needs_force(emu_factory):
    emu, c = emu_factory(airborne())
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == TEMP_REJ
    assert emu.truth(0).armed
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == ACCEPTED
    assert not emu.truth(0).armed
    assert emu.wait_until(lambda e: e.truth(0).vel[2] > 1.0, 2.0)  # motors off: it falls


def test_offboard_refused_without_setpoints_then_accepted(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles())
    ack = c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    assert ack.result == TEMP_REJ
    time.sleep(0.05)
    assert emu.truth(0).mode == (4, 3)
    c.setpoint(1, POSITION, pos=(0.0, 0.0, -2.0))
    time.sleep(0.05)
    c.clear("HEARTBEAT")
    c.clear("COMMAND_ACK")
    c.route(1)
    c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    a1 = c.wait("COMMAND_ACK", lambda m: m.command == 176)
    assert a1.result == ACCEPTED
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout=0.5)
    assert hb.custom_mode == OFFBOARD  # reported at once, not a second later
    time.sleep(0.1)
    acks = [m for m in c.msgs["COMMAND_ACK"] if m.command == 176]
    assert len(acks) == 2 and all(m.result == ACCEPTED for m in acks)  # PX4 answers twice


def test_set_mode_variants(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles())
    # A packed 32-bit custom mode in param2 does nothing on PX4.
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, OFFBOARD, 0).result != ACCEPTED
    # Manual modes need an RC: refused.
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == TEMP_REJ
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == TEMP_REJ  # no mission
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 9).result == DENIED
    assert emu.truth(0).mode == (4, 3)
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 6).result == ACCEPTED
    assert emu.truth(0).mode == (4, 6)
    # SET_MODE carries the packed word.
    c.clear("COMMAND_ACK")
    c.route(1)
    c.mav.set_mode_send(1, 1, HOLD)
    assert c.wait("COMMAND_ACK", lambda m: m.command == 176).result == ACCEPTED
    assert emu.truth(0).mode == (4, 3)


def test_unknown_command_unsupported(emu_factory):
    _emu, c = emu_factory(vehicles=two_vehicles())
    assert c.command(1, 31337).result == UNSUPPORTED
    assert c.command(2, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, NAN, NAN, NAN).result == UNSUPPORTED


def test_request_message(emu_factory):
    _emu, c = emu_factory(vehicles=two_vehicles())
    assert c.command(2, M.MAV_CMD_REQUEST_MESSAGE, 148).result == ACCEPTED
    av = c.wait("AUTOPILOT_VERSION", lambda m: m.get_srcSystem() == 2)
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.flight_sw_version >> 16 == 0x0110  # 1.16
    c.clear("HOME_POSITION")
    assert c.command(1, M.MAV_CMD_REQUEST_MESSAGE, 242).result == ACCEPTED
    home = c.wait("HOME_POSITION", lambda m: m.get_srcSystem() == 1, timeout=0.5)
    assert home.latitude == round(geo.DEFAULT_ORIGIN.lat_deg * 1e7)
    assert c.command(1, M.MAV_CMD_REQUEST_MESSAGE, 49).result == ACCEPTED
    assert c.command(1, M.MAV_CMD_REQUEST_MESSAGE, 9999).result == DENIED
    assert c.command(1, M.MAV_CMD_REQUEST_MESSAGE, NAN).result == DENIED


def _rate(c, kind, sysid, seconds):
    c.clear(kind)
    time.sleep(seconds)
    return c.count(kind, sysid) / seconds


def test_set_message_interval_changes_rates(emu_factory):
    _emu, c = emu_factory(vehicles=two_vehicles())
    assert 40 <= _rate(c, "LOCAL_POSITION_NED", 1, 1.0) <= 55  # default 50 Hz
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 100_000).result == ACCEPTED
    assert 8 <= _rate(c, "LOCAL_POSITION_NED", 1, 1.0) <= 11
    assert 40 <= c.count("LOCAL_POSITION_NED", 2) <= 55  # vehicle 2 unchanged
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1).result == ACCEPTED
    assert _rate(c, "ATTITUDE", 1, 0.5) == 0
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0).result == ACCEPTED
    assert _rate(c, "ATTITUDE", 1, 0.5) >= 80
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 32, NAN).result == DENIED
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 147, 1000).result == FAILED
    c.clear("MESSAGE_INTERVAL")
    assert c.command(1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 32).result == ACCEPTED
    assert c.wait("MESSAGE_INTERVAL").interval_us == 100_000


@pytest.mark.parametrize(
    ("mask", "frame", "ok"),
    [
        (POSITION, 1, True),
        (VELOCITY, 1, True),
        (ACCEL_ONLY, 1, True),
        (POS_VEL, 1, True),
        (POS_VEL_ACC, 1, True),
        (Z_POS_XY_ACC, 1, True),
        (VELOCITY, 8, True),  # BODY_NED velocity
        (ACCEL_ONLY, 8, True),
        (POSITION, 8, False),  # BODY_NED drops positions: nothing left
        (POSITION, 7, False),  # LOCAL_OFFSET_NED unsupported
        (VELOCITY, 0, False),  # GLOBAL
        (ACCEL_ONLY | (1 << 9), 1, False),  # FORCE with acceleration
        (0x0FFF, 1, False),  # everything ignored
        (0b1101_1111_1001, 1, False),  # x ignored, y given: unpaired
        (0b1101_1111_1100, 1, False),  # z has no setpoint at all
    ],
)
def test_type_mask_combinations(emu_factory, mask, frame, ok):
    emu, c = emu_factory(vehicles=two_vehicles())
    c.setpoint(1, mask, pos=(1.0, 2.0, -3.0), vel=(0.5, 0.0, 0.0), acc=(0.2, 0.1, 0.0), frame=frame)
    time.sleep(0.05)
    assert (emu.last_setpoint(0) is not None) == ok
    assert emu.last_setpoint(1) is None  # addressed to vehicle 1 only
    result = c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result
    assert result == (ACCEPTED if ok else TEMP_REJ)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e30])
def test_non_finite_setpoints_rejected(emu_factory, bad):
    emu, c = emu_factory(airborne())
    time.sleep(0.05)
    before = emu.last_setpoint(0)
    c.setpoint(1, ACCEL_ONLY, acc=(bad, 0.0, 0.0))
    c.setpoint(1, POSITION, pos=(0.0, bad, -10.0))
    c.setpoint(1, VELOCITY, vel=(0.0, 0.0, bad))
    time.sleep(0.05)
    assert emu.last_setpoint(0) is before
    assert all(math.isfinite(x) for x in emu.truth(0).pos_world + emu.truth(0).vel)


def test_setpoints_act_only_in_offboard(emu_factory):
    emu, c = emu_factory(airborne())
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == ACCEPTED  # Hold
    time.sleep(0.3)
    p0 = emu.truth(0).pos_world
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        c.setpoint(1, ACCEL_ONLY, acc=(3.0, 0.0, 0.0))
        time.sleep(0.02)
    p1 = emu.truth(0).pos_world
    assert math.dist(p0, p1) < 0.05  # Hold ignores the stream ...
    assert (
        c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
    )  # ... which is proof of life
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        c.setpoint(1, ACCEL_ONLY, acc=(3.0, 0.0, 0.0))
        time.sleep(0.02)
    assert emu.truth(0).vel[0] > 1.0


def _offboard_loss(c, emu, action):
    emu.set_param(0, "COM_OBL_RC_ACT", action)
    assert c.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 10_000).result == ACCEPTED
    for _ in range(20):
        c.setpoint(1, VELOCITY, vel=(0.0, 0.0, 0.0))
        time.sleep(0.02)
    c.clear("LOCAL_POSITION_NED")
    c.setpoint(1, VELOCITY, vel=(0.0, 0.0, 0.0))
    t_sp = c.wait("LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == 1).time_boot_ms
    c.clear("HEARTBEAT")
    hb = c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode != OFFBOARD, 3.0)
    c.clear("LOCAL_POSITION_NED")
    t_fb = c.wait("LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == 1).time_boot_ms
    return hb, t_fb - t_sp


def test_offboard_loss_position_fallback_descends_and_disarms(emu_factory):
    cfg = EmulatorConfig(
        vehicles=(VehicleConfig(start_ned=(0.0, 0.0, -1.5), params={"COM_DISARM_LAND": 0.5}),),
        airborne=True,
    )
    emu, c = emu_factory(cfg)
    hb, dt_ms = _offboard_loss(c, emu, 0)
    # Sim time from the step that took the last setpoint to the fallback: COM_OF_LOSS_T
    # plus one 10 ms cycle (plus the 10 ms sample of the stamp).
    assert 1000 <= dt_ms <= 1030
    assert hb.custom_mode == POSCTL and hb.system_status == 5  # CRITICAL
    time.sleep(0.5)
    assert 0.6 < emu.truth(0).vel[2] < 1.0  # descends at ~0.8 m/s
    assert emu.wait_until(lambda e: not e.truth(0).armed, 4.0)
    assert emu.truth(0).on_ground


def test_offboard_loss_hold_fallback_holds(emu_factory):
    emu, c = emu_factory(airborne())
    hb, dt_ms = _offboard_loss(c, emu, 5)
    assert 1000 <= dt_ms <= 1030
    assert hb.custom_mode == HOLD
    z0 = emu.truth(0).pos_world[2]
    time.sleep(0.5)
    assert abs(emu.truth(0).pos_world[2] - z0) < 0.05 and emu.truth(0).armed


def test_takeoff_then_land_disarms(emu_factory):
    params = {
        "MIS_TAKEOFF_ALT": 2.0,
        "MPC_TKO_SPEED": 3.0,
        "MPC_LAND_SPEED": 2.0,
        "COM_DISARM_LAND": 0.3,
    }
    emu, c = emu_factory(vehicles=two_vehicles(params=params))
    assert c.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    assert emu.truth(0).mode == (4, 2)  # Takeoff mode, waiting for arming
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    c.wait("EXTENDED_SYS_STATE", lambda m: m.get_srcSystem() == 1 and m.landed_state == 3)
    assert emu.wait_until(lambda e: e.truth(0).mode == (4, 3), 4.0)  # Hold after takeoff
    assert abs(emu.truth(0).pos_local[2] + 2.0) < 0.15
    gp = c.wait("GLOBAL_POSITION_INT", lambda m: m.get_srcSystem() == 1 and m.relative_alt > 1800)
    amsl = gp.alt / 1000.0
    assert c.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, amsl + 1e6).result == DENIED
    assert c.command(1, M.MAV_CMD_NAV_LAND).result == ACCEPTED
    c.wait("EXTENDED_SYS_STATE", lambda m: m.get_srcSystem() == 1 and m.landed_state == 4)
    assert emu.wait_until(lambda e: not e.truth(0).armed, 4.0)
    assert emu.truth(0).on_ground and not emu.truth(1).armed


def test_takeoff_to_amsl_altitude(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles(params={"MPC_TKO_SPEED": 3.0}))
    assert c.command(2, M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == ACCEPTED
    assert c.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    alt0 = c.wait("GLOBAL_POSITION_INT", lambda m: m.get_srcSystem() == 2).alt / 1000
    assert (
        c.command(2, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, alt0 + 3.0).result == ACCEPTED
    )
    assert emu.wait_until(lambda e: e.truth(1).mode == (4, 3), 4.0)
    assert abs(emu.truth(1).pos_local[2] + 3.0) < 0.15


def _param(c, sysid, name):
    c.clear("PARAM_VALUE")
    c.route(sysid)
    c.mav.param_request_read_send(sysid, 1, name.encode(), -1)
    return c.wait("PARAM_VALUE", lambda m: m.param_id == name)


def _int_of(pv):
    return struct.unpack("<i", struct.pack("<f", pv.param_value))[0]


def test_param_protocol(emu_factory):
    emu, c = emu_factory(vehicles=two_vehicles())
    c.clear("PARAM_VALUE")
    c.route(1)
    c.mav.param_request_list_send(1, 1)
    deadline = time.monotonic() + 2
    while c.count("PARAM_VALUE", 1) < len(SPECS) and time.monotonic() < deadline:
        time.sleep(0.01)
    names = {m.param_id for m in c.msgs["PARAM_VALUE"]}
    assert names == {s.name for s in SPECS}
    assert all(m.param_count == len(SPECS) for m in c.msgs["PARAM_VALUE"])
    pv = _param(c, 1, "COM_OF_LOSS_T")
    assert pv.param_type == 9 and pv.param_value == pytest.approx(1.0)
    pv = _param(c, 1, "COM_OBL_RC_ACT")
    assert pv.param_type == 6 and _int_of(pv) == 0
    # PARAM_SET is echoed with the value in force; INT32 byte-wise as PX4 does.
    c.clear("PARAM_VALUE")
    wire = struct.unpack("<f", struct.pack("<i", 5))[0]
    c.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, 6)
    assert _int_of(c.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")) == 5
    assert emu.param(0, "COM_OBL_RC_ACT") == 5 and emu.param(1, "COM_OBL_RC_ACT") == 0
    c.clear("PARAM_VALUE")
    c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 12.0, 9)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_VEL_MAX").param_value == 12.0
    for bad in (NAN, math.inf, -3.0):
        c.clear("PARAM_VALUE")
        c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", bad, 9)
        assert c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_VEL_MAX").param_value == 12.0
    c.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, 9)
    assert "unknown param" in c.wait("STATUSTEXT").text


def test_ping_and_timesync(emu_factory):
    _emu, c = emu_factory(vehicles=two_vehicles())
    c.route(1)
    c.mav.ping_send(123456, 7, 0, 0)
    pong = c.wait("PING")
    assert (pong.seq, pong.target_system, pong.target_component) == (7, 245, 190)
    c.mav.timesync_send(0, 987654321)
    ts = c.wait("TIMESYNC")
    assert ts.ts1 == 987654321 and ts.tc1 > 0


def test_origins_and_global_position_consistent(emu_factory):
    o2 = Origin(geo.DEFAULT_ORIGIN.lat_deg + 0.001, geo.DEFAULT_ORIGIN.lon_deg, 500.0)
    cfg = EmulatorConfig(
        vehicles=(
            VehicleConfig(start_ned=(10.0, 5.0, -20.0)),
            VehicleConfig(start_ned=(10.0, 7.0, -20.0), origin=o2),
        ),
        airborne=True,
    )
    emu, c = emu_factory(cfg)
    for sysid in (1, 2):
        assert c.command(sysid, M.MAV_CMD_REQUEST_MESSAGE, 49).result == ACCEPTED
    worlds = []
    for sysid in (1, 2):
        org = c.wait("GPS_GLOBAL_ORIGIN", lambda m, s=sysid: m.get_srcSystem() == s)
        origin = Origin(org.latitude * 1e-7, org.longitude * 1e-7, org.altitude * 1e-3)
        c.clear("GLOBAL_POSITION_INT")
        c.clear("LOCAL_POSITION_NED")
        gp = c.wait("GLOBAL_POSITION_INT", lambda m, s=sysid: m.get_srcSystem() == s)
        lp = c.wait(
            "LOCAL_POSITION_NED",
            lambda m, s=sysid, t=gp.time_boot_ms: m.get_srcSystem() == s and m.time_boot_ms == t,
        )
        n, e = geo.project(origin, gp.lat * 1e-7, gp.lon * 1e-7)
        assert abs(n - lp.x) < 0.02 and abs(e - lp.y) < 0.02  # 1e-7 deg ~ 1 cm
        assert abs((origin.alt_m - gp.alt / 1000) - lp.z) < 0.002
        worlds.append(geo.project(geo.DEFAULT_ORIGIN, gp.lat * 1e-7, gp.lon * 1e-7))
    # Vehicle 2's origin is 111 m north and 12 m higher; both vehicles sit where they are.
    assert abs(emu.truth(1).pos_local[0] - (10.0 - 111.19)) < 0.1
    assert abs(emu.truth(1).pos_local[2] - (-20.0 + 12.0)) < 0.01
    assert abs(worlds[1][1] - worlds[0][1] - 2.0) < 0.05 and abs(worlds[1][0] - worlds[0][0]) < 0.05
