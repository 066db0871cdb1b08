"""World and vehicle physics, in-process (no sockets): coupling, conservation, limits,
responses."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from guidance.allocation import uav_accelerations
from sim_autopilot.params import ParamStore
from sim_autopilot.vehicle import Targets, Vehicle
from sim_autopilot.world import Start, World

DT = 0.01


def rigid(xi=0.7, omega=0.3, sigma=0.5, masses=(1.5, 1.5), m_p=1.0, L=2.0, v=(3.0, -1.0)):
    u = np.array([10.0, -5.0])
    e = np.array([math.cos(xi), math.sin(xi)])
    n = np.array([-math.sin(xi), math.cos(xi)])
    pa, pb = u + sigma * L * e, u - (1 - sigma) * L * e
    va = np.array(v) + omega * sigma * L * n
    vb = np.array(v) - omega * (1 - sigma) * L * n
    return World(
        [
            Start((pa[0], pa[1], -10.0), (va[0], va[1], 0.0)),
            Start((pb[0], pb[1], -10.0), (vb[0], vb[1], 0.0)),
        ],
        list(masses),
        "rigid",
        L,
        sigma,
        m_p,
    )


def state(w):
    """U, xi, omega of the body read back from the two vehicles (docs/conventions.md inverse)."""
    pa, pb = np.array(w.p[0][:2]), np.array(w.p[1][:2])
    va, vb = np.array(w.v[0][:2]), np.array(w.v[1][:2])
    d = pa - pb
    L = float(np.hypot(*d))
    e = d / L
    return pa, pb, math.atan2(d[1], d[0]), float(e[0] * (va - vb)[1] - e[1] * (va - vb)[0]) / L


@pytest.mark.parametrize("sigma,masses", [(0.5, (1.5, 1.5)), (0.3, (1.0, 2.5)), (0.8, (2.0, 1.2))])
def test_rigid_link_length_exact_for_any_commands(sigma, masses):
    w = rigid(sigma=sigma, masses=masses)
    rng = random.Random(1)
    worst = 0.0
    for _ in range(3000):
        thrust = [
            [rng.uniform(-25, 25), rng.uniform(-25, 25), rng.uniform(-0.5, 0.5)] for _ in range(2)
        ]
        w.step(DT, thrust, [0.3, 0.0], [[0.0] * 3, [0.0] * 3])
        worst = max(worst, abs(math.dist(w.p[0], w.p[1]) - 2.0))
        assert w.p[0][2] == w.p[1][2]  # common altitude
    assert worst < 1e-9


@pytest.mark.parametrize("sigma,masses", [(0.5, (1.5, 1.5)), (0.3, (1.0, 2.5))])
def test_consistent_commands_give_no_link_force(sigma, masses):
    w = rigid(sigma=sigma, masses=masses)
    rng = np.random.default_rng(2)
    for k in range(500):
        _, _, xi, omega = state(w)
        a_u = rng.uniform(-5, 5, 2) if k % 50 else np.zeros(2)
        alpha = rng.uniform(-2, 2)
        a_a, a_b = uav_accelerations(a_u, xi, omega, alpha, 2.0, sigma)
        w.step(DT, [[*a_a, 0.0], [*a_b, 0.0]], [0.0, 0.0], [[0.0] * 3, [0.0] * 3])
        assert abs(w.link_force) < 1e-6
        # ... and the body does what was asked: each vehicle got its commanded acceleration.
        assert np.allclose(w.acc[0][:2], a_a, atol=1e-6) or k == 0


def test_inconsistent_commands_show_up_as_force():
    w = rigid(omega=0.0, v=(0.0, 0.0))
    e = np.array(w.p[0][:2]) - np.array(w.p[1][:2])
    e /= np.linalg.norm(e)
    # A pulls outward along the link, B not at all: tension, and the link does not stretch.
    w.step(DT, [[*(4.0 * e), 0.0], [0.0, 0.0, 0.0]], [0.0, 0.0], [[0.0] * 3, [0.0] * 3])
    assert w.link_force > 1.0
    assert abs(math.dist(w.p[0], w.p[1]) - 2.0) < 1e-12
    # Both push inward: compression.
    w.step(DT, [[*(-3.0 * e), 0.0], [*(3.0 * e), 0.0]], [0.0, 0.0], [[0.0] * 3, [0.0] * 3])
    assert w.link_force < -1.0


def test_momentum_and_angular_momentum_follow_applied_forces():
    w = rigid(sigma=0.3, masses=(1.0, 2.5), m_p=0.7)
    rng = random.Random(3)
    for _ in range(1000):
        p0, h0 = w.momentum(), w.angular_momentum()
        e = (math.cos(w.phi), math.sin(w.phi))
        thrust = [[rng.uniform(-10, 10), rng.uniform(-10, 10), 0.0] for _ in range(2)]
        w.step(DT, thrust, [0.2, 0.5], [[0.1, 0.0, 0.0], [0.0, -0.2, 0.0]])
        fa, fb = w.forces
        tau = w.r_A * (e[0] * fa[1] - e[1] * fa[0]) - w.r_B * (e[0] * fb[1] - e[1] * fb[0])
        p1, h1 = w.momentum(), w.angular_momentum()
        assert p1[0] - p0[0] == pytest.approx((fa[0] + fb[0]) * DT, abs=1e-11)
        assert p1[1] - p0[1] == pytest.approx((fa[1] + fb[1]) * DT, abs=1e-11)
        assert h1 - h0 == pytest.approx(tau * DT, abs=1e-11)
    # With no force at all, both are conserved exactly.
    p0, h0 = w.momentum(), w.angular_momentum()
    for _ in range(100):
        w.step(DT, [[0.0] * 3, [0.0] * 3], [0.0, 0.0], [[0.0] * 3, [0.0] * 3])
    assert w.momentum() == pytest.approx(p0, abs=1e-12)
    assert w.angular_momentum() == pytest.approx(h0, abs=1e-12)


def test_link_force_agrees_from_both_ends():
    w = rigid()
    rng = random.Random(4)
    for _ in range(200):
        thrust = [[rng.uniform(-8, 8), rng.uniform(-8, 8), 0.0] for _ in range(2)]
        e = (math.cos(w.phi), math.sin(w.phi))
        w0 = w.omega
        w.step(DT, thrust, [0.0, 0.0], [[0.0] * 3, [0.0] * 3])
        fb = w.forces[1]
        ac = [(w.forces[0][k] + fb[k]) / w.M for k in range(2)]
        # Newton on B along the link: M_B a_B.e = F_B.e + T  (T pulls B toward A).
        t_b = w.M_B * (ac[0] * e[0] + ac[1] * e[1] + w0 * w0 * w.r_B) - (
            fb[0] * e[0] + fb[1] * e[1]
        )
        assert t_b == pytest.approx(w.link_force, abs=1e-9)


def vehicle(response="ideal", **params):
    defaults = {"ideal": {}, "lag": {"SIM_RESPONSE": 1}, "px4": {"SIM_RESPONSE": 2, "SIM_KDV": 1.0}}
    prm = ParamStore({**defaults[response], **params})
    return Vehicle(prm, seed=0), prm


def fly(veh, prm, targets_fn, seconds, v0=(0.0, 0.0, 0.0)):
    """A free vehicle in the air for `seconds`; returns (p, v) history."""
    w = World([Start((0.0, 0.0, -50.0), v0)], [1.5])
    hist = []
    for k in range(round(seconds / DT)):
        p, v = w.p[0], w.v[0]
        a = veh.actuate(p, v, targets_fn(k * DT, p, v), DT)
        w.step(DT, [a], [prm["SIM_KDV"]], [[0.0, 0.0, 0.0]])
        hist.append((list(w.p[0]), list(w.v[0])))
    return hist


def test_ideal_acceleration_is_exact_and_limits_hold():
    veh, prm = vehicle()
    hist = fly(veh, prm, lambda t, p, v: Targets(acc=(2.0, -1.0, 0.0)), 2.0)
    assert hist[-1][1][0] == pytest.approx(4.0, rel=1e-9)
    assert hist[-1][1][1] == pytest.approx(-2.0, rel=1e-9)
    veh, prm = vehicle()
    peak_a, peak_v, prev = 0.0, 0.0, [0.0, 0.0, 0.0]
    for _, v in fly(veh, prm, lambda t, p, v: Targets(acc=(80.0, 60.0, 0.0)), 3.0):
        peak_a = max(peak_a, math.hypot(v[0] - prev[0], v[1] - prev[1]) / DT)
        peak_v = max(peak_v, math.hypot(v[0], v[1]))
        prev = v
    assert peak_a <= 25.0 + 1e-9
    assert peak_v <= 25.0 + 1e-9
    assert peak_v > 24.9


def test_lag_response_is_first_order():
    veh, prm = vehicle("lag", SIM_RESP_TAU=0.2)
    hist = fly(veh, prm, lambda t, p, v: Targets(acc=(1.0, 0.0, 0.0)), 2.0)
    tau = 0.2
    expected = 2.0 - tau * (1.0 - math.exp(-2.0 / tau))  # integral of 1 - exp(-t/tau)
    assert hist[-1][1][0] == pytest.approx(expected, abs=0.02)


def test_px4_acceleration_is_open_loop_and_drag_limited():
    # docs/px4-mavlink.md: with SIH_KDV = 1, a_x = 1 m/s^2 for ~2.9 s gave only ~1 m/s.
    veh, prm = vehicle("px4")
    hist = fly(veh, prm, lambda t, p, v: Targets(acc=(1.0, 0.0, 0.0)), 2.9)
    assert 0.8 < hist[-1][1][0] < 1.0
    # ... and acceleration-only does not hold altitude once the hover bias drifts.
    veh, prm = vehicle("px4", SIM_BIAS_STD=0.1)
    hist = fly(veh, prm, lambda t, p, v: Targets(acc=(0.0, 0.0, 0.0)), 9.0)
    assert abs(hist[-1][0][2] + 50.0) > 0.05


def test_px4_feed_forward_tracking_compensates_drag():
    # docs/px4-mavlink.md: position + velocity + acceleration feed-forward gave ~89% of a t.
    veh, prm = vehicle("px4")
    a = 1.0

    def ref(t, p, v):
        return Targets(pos=(0.5 * a * t * t, 0.0, -50.0), vel=(a * t, 0.0, 0.0), acc=(a, 0.0, 0.0))

    hist = fly(veh, prm, ref, 2.8)
    ratio = hist[-1][1][0] / (a * 2.8)
    assert 0.8 < ratio < 1.0
    veh, prm = vehicle("px4")
    open_loop = fly(
        veh, prm, lambda t, p, v: Targets(pos=(None, None, -50.0), acc=(a, 0.0, None)), 2.8
    )
    assert open_loop[-1][1][0] / (a * 2.8) < 0.45


def test_px4_tilt_limit():
    veh, prm = vehicle("px4", SIM_KDV=0.0, SIM_RESP_TAU=0.0)
    hist = fly(veh, prm, lambda t, p, v: Targets(acc=(20.0, 0.0, 0.0)), 0.5)
    assert hist[-1][1][0] == pytest.approx(0.5 * 9.80665 * math.tan(math.radians(45)), rel=1e-6)


def test_ground_contact_and_free_fall():
    w = World([Start((0.0, 0.0, 0.0))], [1.5])
    for _ in range(100):
        w.step(DT, [None], [0.0], [[0.0, 0.0, 0.0]])
    assert w.p[0] == [0.0, 0.0, 0.0] and w.grounded[0]
    w = World([Start((0.0, 0.0, -1.0))], [1.5])
    for _ in range(100):
        w.step(DT, [None], [0.0], [[0.0, 0.0, 0.0]])
    assert w.grounded[0] and w.p[0][2] == 0.0 and w.v[0] == [0.0, 0.0, 0.0]
