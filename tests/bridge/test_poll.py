"""`AutopilotLink` on a real socket: `poll(until)` (the event-driven cycle takes in a
datagram only up to the position sample that completes its pair, and a backlog still to
the newest sample) and `send_setpoint` (what reaches the vehicle, and what never does)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from bridge.links import AutopilotLink
from tandem_cli.procs import free_port


@pytest.fixture
def wire():
    port = free_port()
    link = AutopilotLink(f"udpin:127.0.0.1:{port}", "A")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def send(*msgs: mavlink.MAVLink_message) -> None:
        tx.sendto(b"".join(m.pack(mav) for m in msgs), ("127.0.0.1", port))
        time.sleep(0.02)  # on loopback: in the link's socket by then

    send(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3
        )
    )
    link.poll()
    assert link.sysid == 1
    yield link, send, tx
    tx.close()
    link.close()


def _position(t_ms: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0)


def _attitude(t_ms: int, yaw: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def test_poll_until_leaves_the_rest_of_the_datagram_for_the_next_poll(wire) -> None:
    link, send, _ = wire
    send(_position(100), _attitude(100, 0.5))
    link.poll(until=lambda: True)
    assert link.kin is not None and link.kin.t_boot_ms == 100
    assert link.yaw_rad is None  # after the position in the same datagram: not yet
    link.poll()
    assert link.yaw_rad == pytest.approx(0.5)


def test_poll_until_false_drains_everything(wire) -> None:
    link, send, _ = wire
    send(_position(100), _attitude(100, 0.5))
    link.poll(until=lambda: False)
    assert link.kin is not None and link.kin.t_boot_ms == 100
    assert link.yaw_rad == pytest.approx(0.5)


def test_poll_until_drains_a_backlog_to_the_newest_sample(wire) -> None:
    link, send, _ = wire
    send(_position(110), _attitude(110, 0.25))
    send(_position(120), _attitude(120, 0.5))
    link.poll(until=lambda: True)
    assert link.kin is not None and link.kin.t_boot_ms == 120  # not stopped at 110
    assert link.yaw_rad == pytest.approx(0.25)  # the newest datagram's rest: next poll
    link.poll()
    assert link.yaw_rad == pytest.approx(0.5)


def test_send_setpoint_sends_the_setpoint_and_refuses_a_non_finite_one(wire) -> None:
    from bridge.links import Setpoint

    link, _, tx = wire
    tx.settimeout(1.0)
    pos, vel, acc = np.array([1.0, -2.0, -5.0]), np.array([0.5, 0.0, 0.0]), np.zeros(3)
    assert link.send_setpoint(Setpoint(3072, pos, vel, acc), 1234)
    msg = mavlink.MAVLink(None, 1, 1).parse_char(tx.recv(512))
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system == 1
    assert (msg.time_boot_ms, msg.type_mask, msg.x, msg.y, msg.z, msg.vx) == (
        1234, 3072, 1.0, -2.0, -5.0, 0.5,
    )  # fmt: skip
    tx.settimeout(0.1)
    for bad in (math.nan, math.inf):
        for field in ("pos", "vel", "acc"):
            vecs = {"pos": pos.copy(), "vel": vel.copy(), "acc": acc.copy()}
            vecs[field][2] = bad
            assert not link.send_setpoint(Setpoint(3072, **vecs), 1235), field
    with pytest.raises(TimeoutError):  # nothing was sent
        tx.recv(512)


def test_gnss_fixes_are_kept_in_time_order(wire) -> None:
    """A GPS_RAW_INT older than the newest fix held (a reordered datagram) is not kept:
    the history the GNSS correction searches from its newest end stays in time order."""
    link, send, _ = wire

    def fix(t_us: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_gps_raw_int_message(
            t_us, 3, 473977420, 85455940, 488000, 100, 100, 0, 0, 10
        )

    for t_us in (1_000_000, 1_200_000, 1_100_000, 1_200_000, 1_400_000):
        send(fix(t_us))
        link.poll()
    assert [f.t_s for f in link.gnss_fixes] == [1.0, 1.2, 1.4]
