"""Allocation U <-> A, B (eqn:compvab, eqn:compamab) and its inverse."""

from __future__ import annotations

import numpy as np
import pytest

from guidance.allocation import (
    agent_acceleration,
    equivalent_agent,
    uav_accelerations,
    uav_positions,
    uav_states_xy,
    uav_velocities,
)
from guidance.reference import FormationReference

L, SIGMAS = 2.0, (0.5, 0.3, 0.8)


@pytest.mark.parametrize("sigma", SIGMAS)
def test_round_trip(sigma: float) -> None:
    """(U, xi, omega, alpha) -> (A, B) -> (U, xi, omega, alpha) to 1e-12."""
    rng = np.random.default_rng(5)
    n = 1000
    p_u, v_u, a_u = (rng.uniform(-100, 100, (n, 2)) for _ in range(3))
    xi = rng.uniform(-np.pi, np.pi, n)
    omega, alpha = rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)
    p_a, p_b = uav_positions(p_u, xi, L, sigma)
    v_a, v_b = uav_velocities(v_u, xi, omega, L, sigma)
    a_a, a_b = uav_accelerations(a_u, xi, omega, alpha, L, sigma)
    p2, v2, xi2, w2, length = equivalent_agent(p_a, v_a, p_b, v_b, sigma)
    a2, al2 = agent_acceleration(a_a, a_b, xi2, L, sigma)
    np.testing.assert_allclose(p2, p_u, atol=1e-12)
    np.testing.assert_allclose(v2, v_u, atol=1e-12)
    np.testing.assert_allclose(np.cos(xi2 - xi), 1.0, atol=1e-12)
    np.testing.assert_allclose(w2, omega, atol=1e-12)
    np.testing.assert_allclose(length, L, atol=1e-12)
    np.testing.assert_allclose(a2, a_u, atol=1e-11)
    np.testing.assert_allclose(al2, alpha, atol=1e-11)


@pytest.mark.parametrize("sigma", SIGMAS)
def test_one_state_equals_its_row_of_the_batch(sigma: float) -> None:
    """The single-state path (plain floats: the real-time loop's) gives the batch's row
    to the last bit or two, for floats and 0-d numpy inputs alike."""
    rng = np.random.default_rng(8)
    n = 50
    p_u, v_u, a_u = (rng.uniform(-100, 100, (n, 2)) for _ in range(3))
    xi = rng.uniform(-np.pi, np.pi, n)
    omega, alpha = rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)
    batch = (
        uav_positions(p_u, xi, L, sigma),
        uav_velocities(v_u, xi, omega, L, sigma),
        uav_accelerations(a_u, xi, omega, alpha, L, sigma),
    )
    for i in range(n):
        for cast in (float, np.float64):
            w, al, x = cast(omega[i]), cast(alpha[i]), cast(xi[i])
            one = (
                uav_positions(p_u[i], x, L, sigma),
                uav_velocities(v_u[i], x, w, L, sigma),
                uav_accelerations(a_u[i], x, w, al, L, sigma),
            )
            for (ba, bb), (oa, ob) in zip(batch, one, strict=True):
                assert oa.shape == ob.shape == (2,)
                np.testing.assert_allclose(oa, ba[i], rtol=1e-14, atol=1e-12)
                np.testing.assert_allclose(ob, bb[i], rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("sigma", SIGMAS)
def test_the_plain_float_maps_equal_the_array_maps(sigma: float) -> None:
    """`uav_states_xy` and the formation reference's `uavs` / `tracking_error` (plain
    floats, the real-time loop's) against `uav_positions` / `uav_velocities` /
    `uav_accelerations` over random states, angles all round."""
    rng = np.random.default_rng(9)
    for _ in range(200):
        p_u, v_u, a_u = (rng.uniform(-100, 100, 2) for _ in range(3))
        xi, omega, alpha = rng.uniform(-7, 7), rng.uniform(-1, 1), rng.uniform(-4, 4)
        p_a, p_b = uav_positions(p_u, xi, L, sigma)
        v_a, v_b = uav_velocities(v_u, xi, omega, L, sigma)
        a_a, a_b = uav_accelerations(a_u, xi, omega, alpha, L, sigma)
        got = uav_states_xy(*p_u, *v_u, xi, omega, L, sigma)
        np.testing.assert_allclose(got, [*p_a, *v_a, *p_b, *v_b], rtol=1e-14, atol=1e-12)
        ref = FormationReference(p_u, v_u, xi, omega, L, sigma)
        ra, rb = ref.uavs(a_u, alpha)
        for got_, want in ((ra, (p_a, v_a, a_a)), (rb, (p_b, v_b, a_b))):
            for g, w in zip(got_, want, strict=True):
                np.testing.assert_allclose(g, w, rtol=1e-14, atol=1e-12)
        q_a, q_b = rng.uniform(-100, 100, 2), rng.uniform(-100, 100, 2)
        want_err = max(np.hypot(*(p_a - q_a)), np.hypot(*(p_b - q_b)))
        assert ref.tracking_error(q_a, q_b) == pytest.approx(want_err, rel=1e-12)


@pytest.mark.parametrize("sigma", SIGMAS)
def test_velocities_and_accelerations_are_derivatives_of_positions(sigma: float) -> None:
    """eqn:compvab / eqn:compamab against finite differences of ch8_eq:rau_rbu."""

    def state(t: float):
        p_u = np.array([3 * t + 0.4 * t**2, -2 * t + np.sin(t)])
        v_u = np.array([3 + 0.8 * t, -2 + np.cos(t)])
        a_u = np.array([0.8, -np.sin(t)])
        xi, omega, alpha = 0.3 + 0.7 * t - 0.2 * t**2, 0.7 - 0.4 * t, -0.4
        return p_u, v_u, a_u, xi, omega, alpha

    h = 1e-4
    for t in (0.0, 0.7, 2.3):
        p_u, v_u, a_u, xi, omega, alpha = state(t)
        pm, pp = (uav_positions(state(t + s)[0], state(t + s)[3], L, sigma) for s in (-h, h))
        p0 = uav_positions(p_u, xi, L, sigma)
        v_a, v_b = uav_velocities(v_u, xi, omega, L, sigma)
        a_a, a_b = uav_accelerations(a_u, xi, omega, alpha, L, sigma)
        for j, (v, a) in enumerate(((v_a, a_a), (v_b, a_b))):
            np.testing.assert_allclose((pp[j] - pm[j]) / (2 * h), v, atol=1e-7)
            np.testing.assert_allclose((pp[j] - 2 * p0[j] + pm[j]) / h**2, a, atol=1e-5)


def test_integrating_allocated_accelerations_keeps_the_link_rigid() -> None:
    """A and B integrated each with its own allocated acceleration stay L apart (RK4)."""
    sigma, dt, steps = 0.5, 1e-3, 5000

    def accel(y: np.ndarray, t: float) -> np.ndarray:
        p_a, v_a, p_b, v_b = y[0:2], y[2:4], y[4:6], y[6:8]
        _, _, xi, omega, _ = equivalent_agent(p_a, v_a, p_b, v_b, sigma)
        a_u = np.array([2 * np.sin(1.3 * t), 1.5 * np.cos(0.7 * t)])
        alpha = 1.2 * np.sin(2.1 * t)
        a_a, a_b = uav_accelerations(a_u, xi, omega, alpha, L, sigma)
        return np.concatenate([v_a, a_a, v_b, a_b])

    p_a, p_b = uav_positions(np.zeros(2), 0.4, L, sigma)
    v_a, v_b = uav_velocities(np.array([1.0, 0.5]), 0.4, 0.8, L, sigma)
    y = np.concatenate([p_a, v_a, p_b, v_b])
    worst = 0.0
    for k in range(steps):
        t = k * dt
        k1 = accel(y, t)
        k2 = accel(y + 0.5 * dt * k1, t + 0.5 * dt)
        k3 = accel(y + 0.5 * dt * k2, t + 0.5 * dt)
        k4 = accel(y + dt * k3, t + dt)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, abs(np.hypot(*(y[0:2] - y[4:6])) - L))
    assert worst < 1e-9
