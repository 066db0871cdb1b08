"""The calibration replay's attitude error: Euler angles from SIH's quaternion, their
rotation matrix, and R_true R_est^T taking a thrust PX4 aims in its estimated attitude to
where it really points (docs/px4-calibration.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_autopilot.calibration import attitude_error, quat_rpy, rpy_matrix


def _quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of ZYX Euler angles, composed from the three axis rotations."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.1, -0.2, 2.9), (-0.4, 0.3, -3.1)])
def test_quaternion_angles_and_matrix_agree(rpy):
    assert np.allclose(quat_rpy(_quat(*rpy)), rpy, atol=1e-12)
    m = np.array(rpy_matrix(rpy))
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(m), 1.0)
    # body x (forward) of a pure yaw points along the heading
    fwd = np.array(rpy_matrix((0.0, 0.0, rpy[2]))) @ [1.0, 0.0, 0.0]
    assert np.allclose(fwd, [math.cos(rpy[2]), math.sin(rpy[2]), 0.0])


def test_attitude_error_moves_the_thrust_from_the_estimated_to_the_true_attitude():
    true, est = (-0.026, 0.012, 0.033), (0.0, -0.012, -0.011)  # ~1.5 deg roll, 2.5 deg yaw
    body_thrust = np.array([0.0, 0.0, -9.80665])  # along -z of the body
    aimed = np.array(rpy_matrix(est)) @ body_thrust
    real = np.array(attitude_error(true, est)) @ aimed
    assert np.allclose(real, np.array(rpy_matrix(true)) @ body_thrust, atol=1e-12)
    # a true roll of -1.5 deg that PX4 does not see pushes it west at g tan(1.5 deg)
    level = np.array(attitude_error((math.radians(-1.5), 0.0, 0.0), (0.0, 0.0, 0.0)))
    west = (level @ body_thrust)[1]
    assert west == pytest.approx(-9.80665 * math.sin(math.radians(1.5)), rel=1e-12)
    assert np.allclose(attitude_error(est, est), np.eye(3), atol=1e-12)
