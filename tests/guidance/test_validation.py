"""Bad input gets a clear error naming the field and the rule; edge cases on purpose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from guidance.allocation import uav_positions, uav_velocities
from guidance.controller import Guidance, Plan, decide
from guidance.engagement import relative_state, wrap
from guidance.gains import Gains, SmoothLayers
from guidance.scenarios import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
BASE = (ROOT / "scenarios" / "paper-stationary.toml").read_text()
MAN = (ROOT / "scenarios" / "paper-maneuvering.toml").read_text()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lam2": 2.0}, r"lam2, mu2: Upsilon2 = lam2/\(1\+mu2\) must be > 1"),
        ({"mu6": 3.0}, r"lam6, mu6: Upsilon6 = lam6/\(1\+mu6\) must be > 1"),
        ({"K1": 0.0}, r"K1: must be finite and > 0"),
        ({"beta3": float("inf")}, r"beta3: must be finite and > 0"),
        ({"K2": "5"}, r"K2: must be a number"),
    ],
)
def test_broken_gain_conditions(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Gains(**kwargs)


def test_k3_condition_and_k4_validity_radius() -> None:
    g = Gains()
    with pytest.raises(ValueError, match=r"K3: must be > e\^\(lam2/2e\) a_pr_max"):
        g.check_maneuver(2.5)
    g.check_maneuver(0.75)
    r = g.los_rate_validity_radius(math.hypot(0.5, 0.5))
    assert r == pytest.approx(math.hypot(0.5, 0.5) * math.exp(2.1 / (2 * math.e)) / 10.0)


def test_smooth_layers_validated() -> None:
    with pytest.raises(ValueError, match="S2: must be finite and > 0"):
        SmoothLayers(S2=-0.1)


def _err(text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, "bad.toml")
    return str(info.value)


def test_scenario_errors_name_file_field_rule() -> None:
    msg = _err(BASE.replace("speed_mps = 10.0", "speed_mps = -1.0"))
    assert msg.startswith("bad.toml: cases[0].agent.speed_mps: must be >= 0")
    msg = _err(BASE.replace("K1 = 0.5", "K1 = -0.5"))
    assert "bad.toml: cases[0].gains.K1: must be finite and > 0" in msg
    msg = _err(BASE.replace("lam2 = 2.1", "lam2 = 1.5"))
    assert "gains.lam2, mu2: Upsilon2" in msg
    assert "unknown field" in _err(BASE.replace("sigma = 0.5", "sigma = 0.5\nsigmaa = 1"))
    assert "not valid TOML" in _err("name = ")
    assert "at least one [[cases]]" in _err('name = "x"\n')
    msg = _err(MAN.replace('name = "M1"', 'name = "M1"\nlanding_angle_deg = 10.0'))
    assert "landing_angle_deg: must be 0 on a maneuvering platform" in msg
    msg = _err(MAN.replace("lateral_mps2 = 0.5, longitudinal_mps2 = 0.5", "lateral_mps2 = 3.0"))
    assert "cases[0].gains.K3: must be > e^(lam2/2e) a_pr_max" in msg
    assert "must be <= the equivalent agent's limit" in _err(
        BASE.replace("speed_mps = 10.0", "speed_mps = 24.5")
    )
    assert "must be unique" in _err(BASE.replace('"thetaL-90"', '"thetaL-45"'))
    assert "must be finite" in _err(BASE.replace("range_m = 100.0", "range_m = nan"))
    msg = _err(BASE.replace("length_m = 2.0", "length_m = 0.0"))
    assert msg == "bad.toml: cases[0].link.length_m: must be > 0 (got 0.0)"
    msg = _err(BASE.replace("v_max_mps = 25.0", "v_max_mps = 0.0"))
    assert msg == "bad.toml: cases[0].limits.v_max_mps: must be > 0 (got 0.0)"
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(ROOT / "scenarios" / "does-not-exist.toml")


def test_guidance_rejects_non_finite_states(stationary) -> None:
    g = Guidance(stationary.cases[0])
    ok = np.array([1.0, 2.0])
    with pytest.raises(ValueError, match="p_b: must be finite"):
        g.step(ok, ok, np.array([np.nan, 0.0]), ok, ok * 10, ok)
    with pytest.raises(ValueError, match="v_p: must be finite"):
        g.step(ok, ok, ok + 2, ok, ok * 10, np.array([0.0, np.inf]))
    with pytest.raises(ValueError, match="must be a 2-vector of numbers"):
        g.step(ok, ok, ok + 2, ok, np.zeros(3), ok)
    with pytest.raises(ValueError, match="must not coincide"):
        g.step(ok, ok, ok, ok, ok * 10, ok)


def test_single_state_equals_batch_element(stationary, maneuvering) -> None:
    """One implementation: Guidance.step (0-d) == decide on a batch, element by element."""
    rng = np.random.default_rng(7)
    for case in (*stationary.cases, *maneuvering.cases):
        for law in ("paper", "smooth"):
            c = case.with_law(law)
            plan = Plan.from_case(c)
            n = 50
            p_u, v_u = rng.uniform(-50, 50, (n, 2)), rng.uniform(-10, 10, (n, 2))
            xi, om = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, n)
            p_p, v_p = rng.uniform(-50, 50, (n, 2)), rng.uniform(-3, 3, (n, 2))
            batch = decide(plan, p_u[:, 0], p_u[:, 1], v_u[:, 0], v_u[:, 1], xi, om,
                           p_p[:, 0], p_p[:, 1], v_p[:, 0], v_p[:, 1], c.theta_d, 0.0)  # fmt: skip
            p_a, p_b = uav_positions(p_u, xi, c.link.L, c.link.sigma)
            v_a, v_b = uav_velocities(v_u, xi, om, c.link.L, c.link.sigma)
            for i in range(n):
                g = Guidance(c)
                cmd = g.step(p_a[i], v_a[i], p_b[i], v_b[i], p_p[i], v_p[i])
                np.testing.assert_allclose(cmd.a_a, batch.a_a[i], rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(cmd.a_b, batch.a_b[i], rtol=1e-9, atol=1e-9)


def test_numerical_edge_cases() -> None:
    """r -> 0 gives finite kinematics; angles wrap to [-pi, pi)."""
    out = relative_state(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert all(np.isfinite(x) for x in out)
    assert float(wrap(math.pi)) == -math.pi
    assert float(wrap(-math.pi)) == -math.pi
    assert float(wrap(3 * math.pi + 0.1)) == pytest.approx(-math.pi + 0.1)
    assert float(wrap(-0.0)) == 0.0
