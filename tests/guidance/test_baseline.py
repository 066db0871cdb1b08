"""The baseline law (docs/metrics.md): closed-loop identity, gains file, tuning set, outcomes."""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from guidance.baseline import GAIN_RANGES, BaselineGains, BaselineLaw
from guidance.controller import Plan
from guidance.engagement import from_los, relative_state, wrap
from guidance.gains import Gains
from guidance.laws import LawSet
from guidance.scenarios import ScenarioError, parse_scenario
from guidance.sim import simulate_batch
from studies import compare
from studies.montecarlo import failure_reasons

ROOT = Path(__file__).resolve().parents[2]
H = 1e-5
GAINS = BaselineGains(c1=0.7, c2=1.3, k1=0.4, q1=3.0, k2=0.3, q2=1.5)


def _states(seed: int, n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "r": rng.uniform(0.3, 150.0, n),
        "theta": rng.uniform(-np.pi, np.pi, n),
        "r_dot": rng.uniform(-20.0, 20.0, n),
        "theta_dot": rng.uniform(-0.6, 0.6, n),
        "theta_d": rng.uniform(-np.pi, np.pi, n),
    }


def _motion(s: dict[str, np.ndarray], i: int) -> tuple[np.ndarray, np.ndarray]:
    """Platform position and velocity relative to U (Cartesian) for state i."""
    r, th = s["r"][i], s["theta"][i]
    e_r = np.array([np.cos(th), np.sin(th)])
    e_t = np.array([-np.sin(th), np.cos(th)])
    return r * e_r, s["r_dot"][i] * e_r + r * s["theta_dot"][i] * e_t


def _at(d0: np.ndarray, w0: np.ndarray, a_rel: np.ndarray, t: float) -> tuple[np.ndarray, ...]:
    d = d0 + w0 * t + 0.5 * a_rel * t * t
    w = w0 + a_rel * t
    return relative_state(0.0, 0.0, 0.0, 0.0, d[0], d[1], w[0], w[1])


def test_range_channel_gives_its_reaching_law() -> None:
    """S1_dot = -k1 sign(S1) - q1 S1, S1_dot by central differences of Cartesian motion."""
    law = BaselineLaw.build(Gains(), GAINS)
    s = _states(11, 300)
    checked = 0
    for i in range(300):
        d0, w0 = _motion(s, i)
        a_ur, s1 = law.range_command(s["r"][i], s["r_dot"][i], s["theta_dot"][i])
        s1 = float(s1)
        if abs(s1) < 1e-3:
            continue  # sign(S) jumps at 0
        a_u = np.array(from_los(a_ur, 0.0, s["theta"][i]))
        S = [float(law.range_surface(*_at(d0, w0, -a_u, t)[::2])) for t in (-H, H)]
        s1_dot = (S[1] - S[0]) / (2 * H)
        expected = -GAINS.k1 * np.sign(s1) - GAINS.q1 * s1
        assert s1_dot == pytest.approx(expected, rel=1e-5, abs=1e-5 * (1 + abs(float(a_ur))))
        checked += 1
    assert checked > 250


def test_los_channel_gives_its_reaching_law() -> None:
    """S2_dot = -k2 sign(S2) - q2 S2 on a stationary platform (rho_dot = theta_dot)."""
    law = BaselineLaw.build(Gains(), GAINS)
    s = _states(12, 300)
    checked = 0
    for i in range(300):
        d0, w0 = _motion(s, i)
        rho = float(wrap(s["theta"][i] - s["theta_d"][i]))
        a_ut, s2 = law.los_command(s["r"][i], s["r_dot"][i], s["theta_dot"][i], rho)
        s2 = float(s2)
        if abs(s2) < 1e-3 or abs(abs(rho) - np.pi) < 1e-3:
            continue
        a_u = np.array(from_los(0.0, a_ut, s["theta"][i]))
        S = []
        for t in (-H, H):
            _, theta, _, theta_dot = _at(d0, w0, -a_u, t)
            S.append(float(law.los_surface(wrap(theta - s["theta_d"][i]), theta_dot)))
        s2_dot = (S[1] - S[0]) / (2 * H)
        expected = -GAINS.k2 * np.sign(s2) - GAINS.q2 * s2
        scale = 1 + abs(float(a_ut)) / s["r"][i]
        assert s2_dot == pytest.approx(expected, rel=1e-5, abs=1e-5 * scale)
        checked += 1
    assert checked > 250


def test_link_controller_is_the_papers() -> None:
    e = np.linspace(-1.5, 1.5, 41)
    w = np.linspace(-1.0, 1.0, 41)
    a_b, s_b = BaselineLaw.build(Gains(), GAINS).link_command(e, w)
    a_p, s_p = LawSet.build(Gains(), "paper").link_command(e, w)
    np.testing.assert_array_equal(a_b, a_p)
    np.testing.assert_array_equal(s_b, s_p)


def test_gains_validation_names_field_and_rule() -> None:
    with pytest.raises(ValueError, match="c1: must be > 0"):
        BaselineGains(c1=0.0)
    with pytest.raises(ValueError, match="q2: must be >= 0"):
        BaselineGains(q2=-1.0)
    with pytest.raises(ValueError, match="k1: must be a finite number"):
        BaselineGains(k1=float("nan"))


def test_scenario_selects_baseline_with_its_table() -> None:
    text = (ROOT / "scenarios/paper-stationary.toml").read_text()
    text = text.replace('law = "paper"', 'law = "baseline"\n\n[baseline]\nc1 = 0.6\nq2 = 2.0', 1)
    case = parse_scenario(text).cases[0]
    assert case.law == "baseline" and case.baseline.c1 == 0.6 and case.baseline.q2 == 2.0
    plan = Plan.from_case(case)
    assert isinstance(plan.laws, BaselineLaw)
    assert case.params()["baseline"]["c1"] == 0.6
    bad = text.replace("c1 = 0.6", "c9 = 0.6")
    with pytest.raises(ScenarioError, match=r"baseline\.c9: unknown field"):
        parse_scenario(bad)


def test_shipped_gains_file_equals_code_defaults_and_ranges() -> None:
    shipped = compare.load_gains(ROOT / "scenarios/baseline-gains.toml")
    assert shipped == BaselineGains()
    data = tomllib.loads((ROOT / "scenarios/baseline-gains.toml").read_text())
    assert data["tuning"]["tuning_seed"] == compare.TUNING_SEED
    for key, (lo, hi) in GAIN_RANGES.items():
        assert lo <= getattr(shipped, key) <= hi, key


def test_gains_file_errors() -> None:
    with pytest.raises(ValueError, match=r"g\.toml: baseline: a \[baseline\] table is required"):
        compare.parse_gains("[tuning]\nx = 1\n", "g.toml")
    with pytest.raises(ValueError, match=r"baseline\.q1: is required"):
        compare.parse_gains("[baseline]\nc1 = 1.0\nc2 = 1.0\nk1 = 1.0\nk2 = 1.0\nq2 = 1.0\n", "g")
    text = compare.gains_toml(compare.TuneResult(
        gains=GAINS, best={"mean_t_land_s": 1.0, "isce_sum": 2.0}))  # fmt: skip
    assert compare.parse_gains(text, "round trip") == GAINS


def test_tuning_set_is_disjoint_from_the_monte_carlo_seeds() -> None:
    for name in ("montecarlo-case1", "montecarlo-case2"):
        data = tomllib.loads((ROOT / f"scenarios/{name}.toml").read_text())
        assert data["seed"] != compare.TUNING_SEED


def test_tuning_set_is_reproducible(stationary) -> None:
    a = compare.tuning_cases(stationary.cases[0])
    b = compare.tuning_cases(stationary.cases[0])
    assert len(a) == compare.TUNING_RUNS
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.initial.p_u, y.initial.p_u)
        assert x.landing_angle == y.landing_angle
    ranges = [float(np.hypot(*(c.initial.p_u - c.initial.p_p))) for c in a]
    assert min(ranges) >= 40.0 and max(ranges) <= 160.0


def test_tuned_baseline_succeeds_on_the_angles_and_tuning_set(stationary) -> None:
    """The shipped gains meet the search's own constraint (every run succeeds)."""
    angles = [replace(c, law="baseline") for c in stationary.cases]
    cases = angles + compare.tuning_cases(angles[0])
    for res in simulate_batch(cases):
        assert failure_reasons(res.summary, compare.TOLERANCES) == [], res.summary["case"]


def test_tune_baseline_picks_the_best_succeeding_gains(stationary, monkeypatch) -> None:
    """The search on a two-point grid: deterministic, inside the grid, the best evaluated."""
    monkeypatch.setattr(compare, "GRID_RANGE", {"c1": (0.8,), "k1": (1.0,), "q1": (4.0, 8.0)})
    monkeypatch.setattr(compare, "GRID_LOS", {"c2": (1.0,), "k2": (0.2,), "q2": (1.0,)})
    monkeypatch.setattr(compare, "TUNING_RUNS", 2)
    messages: list[str] = []
    t = compare.tune_baseline(stationary, progress=messages.append)
    assert [e["stage"] for e in t.evaluated] == [1, 1, 2]  # stage 3 would repeat stage 1
    assert len(messages) == 2
    ok = [e for e in t.evaluated if e["mean_t_land_s"] is not None]
    assert ok and t.best["mean_t_land_s"] == min(e["mean_t_land_s"] for e in ok)
    assert t.gains.q1 in (4.0, 8.0) and t.gains.c1 == 0.8
    assert compare.parse_gains(compare.gains_toml(t), "tuned") == t.gains
    monkeypatch.setattr(compare, "GRID_LOS", {"c2": (9.0,), "k2": (0.2,), "q2": (1.0,)})
    with pytest.raises(
        ValueError,
        match=r"c2: grid \(9.0,\) leaves the documented range \[0.2, 4.0\]",
    ):
        compare.tune_baseline(stationary)
