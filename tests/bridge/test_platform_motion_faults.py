"""The simulated platform's motion faults (brake, swerve): the model against the physics
they claim, and the publisher's trigger."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_autopilot.platform_sim import (
    BRAKE_MPS2,
    SWERVE_MPS2,
    SWERVE_S,
    PlatformModel,
    Profile,
)

PROFILE = Profile(p0=np.zeros(2), v0=np.array([20.0, 0.0]))


def test_brake_stops_at_the_braking_distance_and_stays() -> None:
    m = PlatformModel(PROFILE, "brake", 1.0)
    m.advance_to(1.0)
    assert m.p[0] == pytest.approx(20.0, abs=1e-9)
    m.advance_to(1.5)
    assert float(np.hypot(*m.v)) == pytest.approx(20.0 - BRAKE_MPS2 * 0.5, abs=1e-6)
    m.advance_to(10.0)
    assert np.all(m.v == 0.0) and m.stopped
    stop = 20.0 + 20.0**2 / (2 * BRAKE_MPS2)
    assert m.p[0] == pytest.approx(stop, abs=0.01)
    st = m.state(1, 0, 0)
    assert np.all(st.acc_ned == 0.0) and np.all(st.vel_ned == 0.0)
    m.advance_to(12.0)
    assert m.p[0] == pytest.approx(stop, abs=0.01)  # never backs up


def test_swerve_turns_at_its_lateral_acceleration_then_goes_straight() -> None:
    m = PlatformModel(PROFILE, "swerve", 0.5)
    m.advance_to(0.5 + 0.5 * SWERVE_S)
    st = m.state(1, 0, 0)
    assert float(np.hypot(*st.acc_ned[:2])) == pytest.approx(SWERVE_MPS2)
    assert float(st.acc_ned[:2] @ st.vel_ned[:2]) == pytest.approx(0.0, abs=1e-9)
    m.advance_to(0.5 + SWERVE_S + 1.0)
    heading = math.atan2(m.v[1], m.v[0])
    assert heading == pytest.approx(SWERVE_MPS2 * SWERVE_S / 20.0, abs=1e-3)  # omega = a/v
    assert float(np.hypot(*m.v)) == pytest.approx(20.0, abs=1e-6)
    assert np.all(m.state(2, 0, 0).acc_ned == 0.0)


def test_unknown_motion_fault_is_refused() -> None:
    with pytest.raises(ValueError, match="fault"):
        PlatformModel(PROFILE, "nan", 1.0)
