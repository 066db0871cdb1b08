"""Units of the bridge: frames, the platform message and feed, setpoints, the reference."""

from __future__ import annotations

import math
import struct
import threading
import time

import numpy as np
import pytest
from bridge_helpers import MANEUVERING, STATIONARY, case_of

from bridge import setpoints as sp
from bridge.frames import CommonFrame, Geodetic, origin_from_home, project, reproject
from bridge.platform import (
    PlatformFeed,
    PlatformMessageError,
    PlatformState,
    SimClock,
    decode,
)
from guidance.controller import Plan
from guidance.reference import FormationReference, TerminalIntegral, terminal_command
from guidance.sim import simulate
from mavwire.platform_record import PLATFORM_SIZE
from mavwire.zenoh_session import open_session
from sim_autopilot.platform_sim import PlatformModel, PlatformPublisher, Profile
from tandem_cli.procs import free_port

O = Geodetic(47.397742, 8.545594, 488.0)


def test_projection_round_trip_and_frames():
    lat, lon = reproject(O, 123.4, -567.8)
    n, e = project(O, lat, lon)
    assert n == pytest.approx(123.4, abs=1e-6) and e == pytest.approx(-567.8, abs=1e-6)
    other = Geodetic(O.lat_deg + 0.001, O.lon_deg - 0.002, 500.0)
    common = CommonFrame(O)
    p_local = np.array([10.0, -4.0, -3.0])
    p = common.from_local(other, p_local)
    # down: the other origin is 12 m higher, so 3 m above it is 15 m above ours
    assert p[2] == pytest.approx(-15.0)
    # north offset of 0.001 deg is ~111 m
    assert p[0] == pytest.approx(10.0 + 111.2, abs=0.5)
    back = common.to_local(other, p)
    assert np.allclose(back, p_local, atol=1e-6)
    # a down alone goes over as to_local's third component, wherever the point lies
    for north, east in ((0.0, 0.0), (250.0, -80.0)):
        full = common.to_local(other, np.array([north, east, -7.5]))
        assert common.down_to_local(other, -7.5) == pytest.approx(full[2], abs=1e-12)
        there = common.from_local(other, np.array([north, east, -3.0]))
        assert common.down_from_local(other, -3.0) == pytest.approx(there[2], abs=1e-12)
    lat, lon = reproject(O, 250.0, -80.0)
    assert common.down_of(500.0) == pytest.approx(common.from_global(lat, lon, 500.0)[2])
    assert common.down_of(500.0) == pytest.approx(O.alt_m - 500.0)
    home = Geodetic(*reproject(O, 5.0, 7.0), O.alt_m - 2.0)
    o = origin_from_home(home, np.array([5.0, 7.0, 2.0]))
    assert o.lat_deg == pytest.approx(O.lat_deg, abs=1e-9) and o.alt_m == pytest.approx(O.alt_m)
    with pytest.raises(ValueError, match="lat_deg"):
        Geodetic(95.0, 0.0, 0.0)


def _state(**kw) -> PlatformState:
    base = dict(
        seq=7,
        stamp_us=123_456_789_012,
        clock=1,
        origin=O,
        pos_ned=np.array([1.0, 2.0, -0.5]),
        vel_ned=np.array([0.1, 0.2, 0.0]),
        acc_ned=np.array([0.01, 0.0, 0.0]),
        a_max=0.7,
    )
    return PlatformState(**{**base, **kw})


def test_platform_message_round_trip_and_errors():
    st = _state()
    data = st.encode()
    assert len(data) == PLATFORM_SIZE == 130
    back = decode(data)
    assert back.stamp_us == st.stamp_us  # int64: no 32-bit truncation
    assert np.allclose(back.pos_ned, st.pos_ned) and back.origin == O and back.running
    with pytest.raises(PlatformMessageError, match="must be 130 bytes"):
        decode(data[:-1])
    with pytest.raises(PlatformMessageError, match="magic"):
        decode(b"XXXX" + data[4:])
    with pytest.raises(PlatformMessageError, match="version"):
        decode(data[:4] + bytes([9]) + data[5:])
    bad_origin = data[:20] + struct.pack("<d", 123.0) + data[28:]
    with pytest.raises(PlatformMessageError, match=r"origin\.lat_deg"):
        decode(bad_origin)
    nan = decode(_state(pos_ned=np.array([math.nan, 0.0, 0.0])).encode())
    assert math.isnan(nan.pos_ned[0])  # kept: the service must see it and hold


def test_platform_model_matches_the_reference_simulation():
    case = case_of(MANEUVERING, "M1")
    model = PlatformModel(Profile.from_case(case))
    ref = simulate(case).series
    model.advance_to(10.0)
    k = 1000
    assert model.p[0] == pytest.approx(ref["x_p"][k], abs=1e-9)
    assert model.v[1] == pytest.approx(ref["vy_p"][k], abs=1e-9)


def test_zenoh_feed_and_clocked_publisher_over_loopback():
    port = free_port(__import__("socket").SOCK_STREAM)
    s_bridge = open_session([f"tcp/127.0.0.1:{port}"], [])
    s_pub = open_session([], [f"tcp/127.0.0.1:{port}"])
    try:
        feed = PlatformFeed(s_bridge)
        case = case_of(MANEUVERING, "M1")
        PlatformPublisher(
            s_pub, Profile.from_case(case), "tandem/platform/state", 50.0, "tandem/clock"
        )
        clock = SimClock(s_bridge)
        deadline = time.monotonic() + 10
        while feed.latest is None and time.monotonic() < deadline:
            clock.publish(0, -1)
            time.sleep(0.05)
        st = feed.latest
        assert st is not None and not st.running and np.allclose(st.vel_ned, 0.0)
        # engaged at 1.00 s: states on 20 ms boundaries from the engagement
        for now in range(1_000_000, 1_100_001, 10_000):
            clock.publish(now, 1_000_000)
            got = feed.wait_for(now - 20_000 + 1, 2.0, running=True)
            assert got is not None and got.running
            assert (got.stamp_us - 1_000_000) % 20_000 == 0
        fix = feed.fix(CommonFrame(O), 1_110_000)
        assert fix is not None and fix.age_s == pytest.approx(0.01)
        # M1: +0.5 m/s^2 along the velocity, 0.11 s into the engagement
        assert np.hypot(*fix.vel[:2]) == pytest.approx(2.0 + 0.5 * 0.11, abs=1e-3)
    finally:
        s_pub.close()
        s_bridge.close()


def test_realtime_publisher_starts_its_motion_on_the_engagement():
    """`--start-on-engage`: in real time the platform stands at its start, at rest, until
    the bridge announces the engagement, then moves from its start state with the
    profile's time counted from it (so PX4 meets it where a lockstep flight does)."""
    port = free_port(__import__("socket").SOCK_STREAM)
    s_bridge = open_session([f"tcp/127.0.0.1:{port}"], [])
    s_pub = open_session([], [f"tcp/127.0.0.1:{port}"])
    case = case_of(MANEUVERING, "M1")
    prof = Profile.from_case(case)
    pub = PlatformPublisher(s_pub, prof, "tandem/platform/state", 50.0, engage_key="tandem/clock")
    runner = threading.Thread(target=pub.run_realtime, daemon=True)
    try:
        feed = PlatformFeed(s_bridge)
        clock = SimClock(s_bridge)
        runner.start()
        assert feed.wait_for(0, 10.0) is not None, "no platform message within 10 s"
        time.sleep(0.3)
        clock.publish(time.time_ns() // 1000, -1)  # not engaged yet: still at rest
        time.sleep(0.2)
        st = feed.latest
        assert st is not None and not st.running and np.allclose(st.vel_ned, 0.0)
        assert np.allclose(st.pos_ned[:2], prof.p0)
        engage_us = time.time_ns() // 1000
        clock.publish(engage_us, engage_us)
        moving = feed.wait_for(engage_us + 400_000, 5.0, running=True)
        assert moving is not None and moving.running
        t = (moving.stamp_us - engage_us) * 1e-6
        model = PlatformModel(prof)
        model.advance_to(round(t, 2))  # the publisher's 10 ms steps
        assert np.allclose(moving.pos_ned[:2], model.p, atol=0.05), (t, moving.pos_ned, model.p)
        assert np.hypot(*moving.vel_ned[:2]) == pytest.approx(2.0 + 0.5 * t, abs=0.02)
    finally:
        pub.stop()
        runner.join(2.0)
        s_pub.close()
        s_bridge.close()


def test_setpoint_masks_and_frames():
    other = Geodetic(O.lat_deg, O.lon_deg, 478.0)  # 10 m lower origin
    common = CommonFrame(O)
    a = sp.accel_with_altitude(common, other, np.array([1.0, -2.0]), -5.0)
    assert a.type_mask == 3387 and a.pos[2] == pytest.approx(-15.0)
    assert list(a.acc) == [1.0, -2.0, 0.0]
    t = sp.track(common, O, np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.zeros(2), -5.0)
    assert t.type_mask == 3072 and list(t.pos) == [1.0, 2.0, -5.0]
    assert sp.hold().type_mask == 3527 and not np.any(sp.hold().vel)


def test_formation_reference_is_rigid_and_exact():
    case = case_of(STATIONARY, "thetaL-90")
    L, sigma = case.link.L, case.link.sigma
    ref = FormationReference(np.zeros(2), np.array([1.0, 0.0]), 0.3, 0.5, L, sigma)
    rng = np.random.default_rng(1)
    for _ in range(500):
        a_u, alpha = rng.normal(0, 5, 2), float(rng.normal(0, 2))
        ref.advance(a_u, alpha, 0.01)
        ra, rb = ref.uavs(a_u, alpha)
        assert np.hypot(*(ra.pos - rb.pos)) == pytest.approx(L, abs=1e-12)
    ref2 = FormationReference(np.zeros(2), np.zeros(2), 0.0, 0.0, L, sigma)
    for _ in range(100):
        ref2.advance(np.array([2.0, 0.0]), 0.0, 0.01)
    assert ref2.p_u[0] == pytest.approx(0.5 * 2.0 * 1.0**2, abs=1e-12)  # exact, held input


def test_terminal_command_tracks_and_limits():
    case = case_of(MANEUVERING, "M1")
    plan = Plan.from_case(case)
    tc = terminal_command(
        plan,
        np.zeros(2),
        np.zeros(2),
        math.radians(90),
        0.0,
        np.array([100.0, 0.0]),
        np.zeros(2),
        np.zeros(2),
    )
    assert np.hypot(*tc.a_u) == pytest.approx(plan.envelope.a_u_max)
    assert tc.a_u[0] > 0 and abs(tc.a_u[1]) < 1e-9
    with pytest.raises(ValueError, match="kp, kd"):
        terminal_command(
            plan, np.zeros(2), np.zeros(2), 0.0, 0.0, np.ones(2), np.zeros(2), np.zeros(2), kp=0.0
        )


def _track_with_disturbance(plan, ti, d: np.ndarray, t_s: float = 40.0) -> np.ndarray:
    """U as a double integrator under the terminal law over a platform at 20 m/s, with a
    steady acceleration `d` the law does not know of; the final p_P - p_U."""
    dt = plan.dt
    p_u, v_u = np.zeros(2), np.array([20.0, 0.0])
    p_p, v_p = np.array([0.3, 0.2]), np.array([20.0, 0.0])
    for _ in range(round(t_s / dt)):
        bias = ti.b.copy() if ti is not None else None
        tc = terminal_command(plan, p_u, v_u, 0.0, 0.0, p_p, v_p, np.zeros(2), bias=bias)
        if ti is not None:
            ti.update(p_p - p_u, dt, float(np.hypot(*tc.a_u)) >= plan.envelope.a_u_max - 1e-9)
        v_u = v_u + (tc.a_u + d) * dt
        p_u = p_u + v_u * dt
        p_p = p_p + v_p * dt
    return p_p - p_u


def test_terminal_integral_removes_the_steady_offset_the_pd_law_leaves():
    """A steady unmodelled acceleration d: the PD law settles at p_P - p_U = -d / kp;
    with the integral (TerminalIntegral) the offset goes to zero, the bias to -d."""
    plan = Plan.from_case(case_of(MANEUVERING, "M1"))
    d = np.array([0.05, -0.14])
    e_pd = _track_with_disturbance(plan, None, d)
    np.testing.assert_allclose(e_pd, -d / 1.0, atol=1e-3)
    ti = TerminalIntegral(ki=0.3)
    e_i = _track_with_disturbance(plan, ti, d)
    assert float(np.hypot(*e_i)) < 0.01 * float(np.hypot(*e_pd))
    np.testing.assert_allclose(ti.b, -d, atol=2e-3)
    bounded = TerminalIntegral(ki=0.3, bound=0.05)  # the bias never beyond its bound
    _track_with_disturbance(plan, bounded, d, 10.0)
    assert float(np.hypot(*bounded.b)) <= 0.05 + 1e-12
    with pytest.raises(ValueError, match="ki"):
        TerminalIntegral(ki=2.5)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_setpoint_is_finite_checks_every_component(bad: float) -> None:
    """A setpoint with any one non-finite position, velocity or acceleration component is
    refused (`Setpoint.is_finite`, what `send_setpoint` checks before sending)."""
    from bridge.links import Setpoint

    assert Setpoint(0, np.array([1.0, -2.0, 3e30]), np.zeros(3), np.ones(3)).is_finite()
    for field in ("pos", "vel", "acc"):
        for i in range(3):
            vecs = {k: np.array([0.5, -1.0, 2.0]) for k in ("pos", "vel", "acc")}
            vecs[field][i] = bad
            assert not Setpoint(0, **vecs).is_finite(), (field, i)


def test_since_is_the_entries_after_a_time_oldest_first() -> None:
    """`_since` (the GNSS fixes and barometer samples not yet used, from the newest end)
    is the plain filter over a time-ordered history, at every threshold."""
    from collections import deque

    from bridge.service import _since

    hist = deque(((0.1 * k, float(k)) for k in range(100)), maxlen=100)
    for after in (-math.inf, -1.0, 0.0, 0.05, 4.2, 9.85, 9.9, 10.0):
        want = [e for e in hist if e[0] > after]
        assert _since(hist, after, lambda e: e[0]) == want, after
    assert _since(deque(), 0.0, lambda e: e[0]) == []
