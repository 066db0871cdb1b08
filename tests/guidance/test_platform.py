"""The platform's RK4 propagation: the one-platform plain-float path against the batched."""

from __future__ import annotations

import math

import numpy as np

from guidance.platform import Maneuver, ManeuverBatch, acceleration_one, rk4_step, rk4_step_one

# turning, accelerating, braking, at the speed cap, no cap, straight, at rest
MANEUVERS = [
    Maneuver(2.0, 0.5, 20.0),
    Maneuver(-1.5, 1.0, 8.0),
    Maneuver(0.0, -2.0, 20.0),
    Maneuver(0.7, 3.0, math.inf),
    Maneuver(0.0, 0.0, 20.0),
]
VELOCITIES = [(5.0, 1.0), (8.0, 0.0), (-3.0, 4.0), (0.0, 0.0), (1e-12, 0.0), (0.0, 7.999)]


def test_one_platform_step_equals_the_batched_step() -> None:
    """Every maneuver at every velocity, over 50 steps of 10 ms: the plain-float path and
    the numpy one agree to rounding (they differ only in hypot's last bit)."""
    for m in MANEUVERS:
        for vx0, vy0 in VELOCITIES:
            one = (1.0, -2.0, vx0, vy0)
            batch = tuple(np.array([x, x]) for x in one)
            mb = ManeuverBatch.of([m, m])
            for _ in range(50):
                one = rk4_step_one(*one, m, 0.01)
                batch = rk4_step(*batch, mb, 0.01)
            for got, want in zip(one, batch, strict=True):
                assert isinstance(got, float)
                assert math.isclose(got, float(want[0]), rel_tol=1e-12, abs_tol=1e-12), (m, vx0)


def test_one_platform_acceleration_is_the_maneuver_and_stops_at_the_cap() -> None:
    m = Maneuver(lateral=2.0, longitudinal=1.0, speed_cap=10.0)
    ax, ay = acceleration_one(3.0, 4.0, m)  # along (0.6, 0.8), left of it (-0.8, 0.6)
    assert math.isclose(ax, 1.0 * 0.6 - 2.0 * 0.8) and math.isclose(ay, 1.0 * 0.8 + 2.0 * 0.6)
    ax, ay = acceleration_one(6.0, 8.0, m)  # at the cap: the turn only
    assert math.isclose(ax, -2.0 * 0.8) and math.isclose(ay, 2.0 * 0.6)
    assert acceleration_one(0.0, 0.0, m) == (0.0, 0.0)  # at rest: no heading, nothing
