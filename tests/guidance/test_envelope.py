"""guidance.envelope: what a tilt- and drag-limited multirotor can fly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.envelope import (
    EnvelopeError,
    G,
    VehicleCapability,
    check_mission,
    fit_limits,
)
from guidance.limits import Limits

SIH = VehicleCapability(tilt_max_deg=45.0, drag_per_s=1.0, v_limit=12.0, a_limit=5.0)


def test_sih_numbers() -> None:
    # the stock SIH quadrotor: g tan 45 deg of lateral acceleration, top speed ~9.8 m/s,
    # ~2 m/s^2 left at 8 m/s
    assert SIH.a_lateral == pytest.approx(G)
    assert SIH.top_speed == pytest.approx(G)
    assert SIH.a_available(8.0) == pytest.approx(G - 8.0)
    assert VehicleCapability(45.0).top_speed == math.inf


def test_thrust_bounds_before_tilt() -> None:
    # T/W 1.2 at 70 deg tilt: sqrt(1.44 - 1) g < g tan 70
    c = VehicleCapability(70.0, thrust_to_weight=1.2)
    assert c.a_lateral == pytest.approx(G * math.sqrt(0.44))


def _fly(cap: VehicleCapability, v_max: float, a_max: float, dt: float = 0.01) -> float:
    """Accelerate a point mass with drag at a_max up to v_max, the thrust (lateral
    acceleration) clipped at cap.a_lateral: the largest shortfall of the realised
    acceleration against the commanded one (0: the vehicle did what it was asked)."""
    v, worst = 0.0, 0.0
    while v < v_max - 1e-6:
        a_cmd = min(a_max, (v_max - v) / dt)
        thrust = min(a_cmd + cap.drag_per_s * v, cap.a_lateral)
        a = thrust - cap.drag_per_s * v
        worst = max(worst, a_cmd - a)
        if a <= 1e-9:
            return math.inf  # never reaches v_max
        v += a * dt
    return worst


def test_stock_mission_is_derated_into_what_the_vehicle_flies() -> None:
    asked = Limits(v_max=12.0, a_max=5.0)
    assert _fly(SIH, 12.0, 5.0) == math.inf  # beyond the top speed: never there
    fit = fit_limits(asked, [SIH], eta=0.7)
    lim = fit.limits
    assert fit.derated
    # a_max + k v_max exactly on the budget; the two scaled together
    assert lim.a_max + 1.0 * lim.v_max == pytest.approx(0.7 * G)
    assert lim.v_max / lim.a_max == pytest.approx(12.0 / 5.0)
    # the budget fractions are kept
    assert (lim.k_M, lim.k_alpha, lim.k_omega) == (asked.k_M, asked.k_alpha, asked.k_omega)
    # flown by the model: no shortfall, with 30 % of the thrust to spare at the worst point
    assert _fly(SIH, lim.v_max, lim.a_max) == pytest.approx(0.0, abs=1e-9)
    assert lim.a_max + lim.v_max <= 0.7 * SIH.a_lateral + 1e-9
    assert any("scaled by" in n for n in fit.notes)


def test_a_feasible_mission_is_left_alone() -> None:
    asked = Limits(v_max=4.0, a_max=2.0)
    fit = fit_limits(asked, [SIH, SIH])
    assert not fit.derated and fit.limits == asked and fit.notes == ()


def test_weakest_vehicle_governs_and_autopilot_limits_cap() -> None:
    weak = VehicleCapability(35.0, drag_per_s=1.5, v_limit=3.0, a_limit=1.0)
    fit = fit_limits(Limits(v_max=4.0, a_max=2.0), [SIH, weak], eta=1.0)
    assert fit.drag_per_s == 1.5 and fit.a_lateral == pytest.approx(weak.a_lateral)
    assert fit.limits.v_max <= 3.0 and fit.limits.a_max <= 1.0
    assert fit.limits.a_max + 1.5 * fit.limits.v_max <= weak.a_lateral + 1e-9


def test_refuses_a_platform_faster_than_u_may_fly() -> None:
    env = fit_limits(Limits(v_max=12.0, a_max=5.0), [SIH]).limits.envelope(2.0, 0.5)
    check_mission(env, platform_speed=2.0, platform_accel=0.5)
    with pytest.raises(EnvelopeError, match=r"platform speed 6 m/s: U may fly only [\d.]+ m/s"):
        check_mission(env, platform_speed=6.0, platform_accel=0.5)
    with pytest.raises(EnvelopeError, match="platform acceleration 3 m/s\\^2"):
        check_mission(env, platform_speed=1.0, platform_accel=3.0)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"tilt_max_deg": 90.0}, "tilt_max_deg"),
        ({"tilt_max_deg": float("nan")}, "tilt_max_deg"),
        ({"tilt_max_deg": 30.0, "drag_per_s": -1.0}, "drag_per_s"),
        ({"tilt_max_deg": 30.0, "v_limit": 0.0}, "v_limit"),
        ({"tilt_max_deg": 30.0, "thrust_to_weight": 0.9}, "thrust_to_weight"),
    ],
)
def test_bad_capability_names_the_field(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        VehicleCapability(**kw)


def test_bad_fit_input() -> None:
    with pytest.raises(ValueError, match="caps"):
        fit_limits(Limits(), [])
    with pytest.raises(ValueError, match="eta"):
        fit_limits(Limits(), [SIH], eta=0.0)


def test_available_acceleration_is_symmetric_in_direction() -> None:
    vs = np.linspace(-9.0, 9.0, 7)
    assert [SIH.a_available(v) for v in vs] == [SIH.a_available(-v) for v in vs]
