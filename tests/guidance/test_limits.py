"""Limits of docs/limits.md and the speed limit of section 5."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.allocation import uav_accelerations, uav_velocities
from guidance.limits import Limits, direction_preserving, limit_rate, limit_speed, radial_priority


def test_envelope_values() -> None:
    env = Limits().envelope(2.0, 0.5)
    assert env.a_u_max == pytest.approx(20.0)
    assert env.alpha_max == pytest.approx(3.75)
    assert env.omega_max == pytest.approx(math.sqrt(1.125))
    assert env.v_u_max == pytest.approx(25.0 - math.sqrt(1.125))


def test_envelope_keeps_every_uav_inside_its_limits() -> None:
    """Worst case over directions: per-axis |a_A|, |a_B| <= a_max and |v| <= v_max."""
    lim = Limits()
    for sigma in (0.5, 0.2, 0.9):
        env = lim.envelope(2.0, sigma)
        rng = np.random.default_rng(0)
        n = 20000
        ang = rng.uniform(-np.pi, np.pi, n)
        a_u = env.a_u_max * np.stack([np.cos(ang), np.sin(ang)], -1)
        xi = rng.uniform(-np.pi, np.pi, n)
        om = env.omega_max * rng.choice([-1, 1], n)
        al = env.alpha_max * rng.choice([-1, 1], n)
        a_a, a_b = uav_accelerations(a_u, xi, om, al, 2.0, sigma)
        assert np.abs(a_a).max() <= lim.a_max + 1e-9
        assert np.abs(a_b).max() <= lim.a_max + 1e-9
        v_u = env.v_u_max * np.stack([np.cos(ang), np.sin(ang)], -1)
        v_a, v_b = uav_velocities(v_u, xi, om, 2.0, sigma)
        assert np.hypot(v_a[:, 0], v_a[:, 1]).max() <= lim.v_max + 1e-9
        assert np.hypot(v_b[:, 0], v_b[:, 1]).max() <= lim.v_max + 1e-9


def test_radial_priority() -> None:
    rng = np.random.default_rng(1)
    a_r, a_t = rng.uniform(-60, 60, 5000), rng.uniform(-600, 600, 5000)
    r, t, lr, lt = radial_priority(a_r, a_t, 20.0)
    assert np.all(np.hypot(r, t) <= 20.0 + 1e-12)
    inside = np.abs(a_r) <= 20.0
    np.testing.assert_array_equal(r[inside], a_r[inside])  # radial first, untouched
    np.testing.assert_array_equal(lr, np.abs(a_r) > 20.0)
    small = np.hypot(a_r, a_t) <= 20.0
    np.testing.assert_array_equal(t[small], a_t[small])
    assert not lt[small].any()
    # direction-preserving keeps the direction
    r2, t2, _, _ = direction_preserving(a_r, a_t, 20.0)
    np.testing.assert_allclose(np.arctan2(t2, r2), np.arctan2(a_t, a_r), atol=1e-12)


def test_speed_limit() -> None:
    rng = np.random.default_rng(2)
    n = 5000
    vx, vy = rng.uniform(-24, 24, n), rng.uniform(-24, 24, n)
    s = np.hypot(vx, vy)
    vx, vy = np.where(s > 23.9, vx * 23.9 / s, vx), np.where(s > 23.9, vy * 23.9 / s, vy)
    ax, ay = rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)
    ax1, ay1, vx1, vy1, active = limit_speed(vx, vy, ax, ay, 23.9, 0.01)
    assert np.all(np.hypot(vx1, vy1) <= 23.9 + 1e-9)
    np.testing.assert_allclose(vx + ax1 * 0.01, vx1, atol=1e-12)
    assert np.all(np.hypot(ax1, ay1) <= np.hypot(ax, ay) + 1e-9)  # never adds acceleration
    free = ~active
    np.testing.assert_array_equal(ax1[free], ax[free])
    # a measured velocity already beyond the limit: not forced back in one step, never grows
    fast = np.full(n, 30.0)
    ax2, ay2, vx2, vy2, _ = limit_speed(fast, 0 * fast, ax, ay, 23.9, 0.01)
    assert np.all(np.hypot(ax2, ay2) <= np.hypot(ax, ay) + 1e-9)
    assert np.all(np.hypot(vx2, vy2) <= 30.0 + 1e-9)
    assert np.all(np.hypot(vx2, vy2) >= 30.0 - 20 * np.sqrt(2) * 0.01 - 1e-9)
    w1 = limit_rate(np.array([1.0, -1.0, 0.0]), np.array([10.0, -10.0, 1.0]), 1.05, 0.01)
    np.testing.assert_allclose(w1[1], [1.05, -1.05, 0.01])
    np.testing.assert_array_equal(w1[2], [True, True, False])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"a_max": -1.0}, "a_max: must be > 0"),
        ({"v_max": float("nan")}, "v_max: must be a finite number"),
        ({"k_M": 0.9}, "k_M \\+ k_alpha \\+ k_omega: must be <= 1"),
    ],
)
def test_invalid_limits(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Limits(**kwargs)
