"""guidance.position_loop: the position loop closed by the guidance on predicted states."""

from __future__ import annotations

import numpy as np
import pytest

from guidance.position_loop import velocity_setpoint


def test_on_the_reference_the_feed_forward_alone() -> None:
    v = velocity_setpoint(
        np.array([3.0, 4.0]), np.array([20.0, -1.0]), np.array([3.0, 4.0]), 0.95, 25.0
    )
    assert np.allclose(v, [20.0, -1.0])


def test_the_position_error_times_kp_is_added() -> None:
    v = velocity_setpoint(np.array([1.0, 0.0]), np.zeros(2), np.array([0.0, 0.5]), 2.0, 25.0)
    assert np.allclose(v, [2.0, -1.0])


def test_a_loop_closed_on_it_converges_at_kp() -> None:
    """A vehicle that flies the velocity it is sent closes on a moving reference with the
    error decaying as exp(-kp t)."""
    kp, dt = 0.95, 0.01
    p, p_ref, v_ref = np.array([0.0, 0.0]), np.array([1.0, -0.5]), np.array([20.0, 3.0])
    e0 = np.linalg.norm(p_ref - p)
    for _ in range(100):  # 1 s
        p = p + velocity_setpoint(p_ref, v_ref, p, kp, 50.0) * dt
        p_ref = p_ref + v_ref * dt
    assert np.linalg.norm(p_ref - p) == pytest.approx(e0 * (1 - kp * dt) ** 100, rel=1e-9)


def test_bounded_to_v_max_in_the_same_direction() -> None:
    v = velocity_setpoint(np.array([100.0, 0.0]), np.array([0.0, 30.0]), np.zeros(2), 1.0, 25.0)
    assert np.linalg.norm(v) == pytest.approx(25.0)
    assert v[1] / v[0] == pytest.approx(30.0 / 100.0)


def test_no_state_no_feedback() -> None:
    v = velocity_setpoint(np.zeros(2), np.array([5.0, 0.0]), np.array([np.nan, 0.0]), 1.0, 25.0)
    assert np.allclose(v, [5.0, 0.0])


@pytest.mark.parametrize("kp", [-1.0, float("nan"), float("inf")])
def test_a_bad_gain_is_refused(kp: float) -> None:
    with pytest.raises(ValueError, match="kp"):
        velocity_setpoint(np.zeros(2), np.zeros(2), np.zeros(2), kp, 25.0)
