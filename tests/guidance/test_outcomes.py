"""The expected outcomes of docs/simulation.md, and the errata's consequences, measured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from guidance.engagement import wrap
from guidance.rehearsal import DEFAULT_MARGIN
from guidance.scenarios import load_scenario
from guidance.sim import SimResult, simulate_batch

Runs = dict[tuple[str, str], list[SimResult]]


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_every_stationary_landing_angle_lands_softly(runs: Runs, law: str) -> None:
    for res in runs[("stationary", law)]:
        s = res.summary
        assert s["landed"] and s["soft"], s["case"]
        assert s["r_final_m"] < 0.01
        assert abs(s["landing_angle_error_deg"]) < 1.0, s["case"]
        assert abs(s["los_error_deg"]) < 0.5, s["case"]
        assert abs(s["link_error_deg"]) < 1.0, s["case"]
        assert not s["limits_exceeded"]


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_every_maneuver_lands_softly_heading_matched(runs: Runs, law: str) -> None:
    for res in runs[("maneuvering", law)]:
        s = res.summary
        assert s["landed"] and s["soft"], s["case"]
        assert abs(s["landing_angle_error_deg"]) < 1.0, s["case"]
        assert abs(s["link_error_deg"]) < 1.0, s["case"]
        assert not s["limits_exceeded"]


@pytest.mark.parametrize("kind", ["stationary", "maneuvering"])
@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_no_uav_exceeds_its_limits(runs: Runs, kind: str, law: str) -> None:
    """Recorded applied accelerations and speeds of A and B against 25 m/s^2, 25 m/s."""
    for res in runs[(kind, law)]:
        s = res.series
        for key in ("a_ax", "a_ay", "a_bx", "a_by"):
            assert np.nanmax(np.abs(s[key])) <= 25.0 + 1e-9
        for w in ("a", "b"):
            assert np.nanmax(np.hypot(s[f"vx_{w}"], s[f"vy_{w}"])) <= 25.0 + 1e-9
        link = np.hypot(s["x_a"] - s["x_b"], s["y_a"] - s["y_b"])
        np.testing.assert_allclose(link, 2.0, atol=1e-9)


def test_paper_law_touches_down_at_beta1_and_keeps_a_limit_cycle(runs: Runs) -> None:
    """docs/errata.md: |x|^g -> 1 at 0, so closing speed -> beta1 and S2/S_xi keep cycling."""
    for res in runs[("stationary", "paper")]:
        s = res.summary
        assert 0.07 < s["touchdown_speed_mps"] < 0.13
        assert s["residual"]["S2_max"] > 0.1
        assert s["residual"]["S_xi_max"] > 0.2
        assert s["residual"]["e_xi_max_deg"] > 0.3
        assert s["metrics"]["T_s2_s"] is None  # S2 never stays within eps = 0.001
        assert s["metrics"]["TV_aU_per_s"] > 100.0  # bang-bang


def test_smooth_law_lands_slower_than_beta1_without_limit_cycle(runs: Runs) -> None:
    """Our continuous variant: touchdown < 0.02 m/s, no residual oscillation, no chatter."""
    paper = {r.case.name: r.summary for r in runs[("stationary", "paper")]}
    for res in runs[("stationary", "smooth")]:
        s = res.summary
        assert s["touchdown_speed_mps"] < 0.02
        assert s["touchdown_speed_mps"] < 0.25 * paper[s["case"]]["touchdown_speed_mps"]
        assert s["residual"]["S2_max"] < 1e-3
        assert s["residual"]["S_xi_max"] < 1e-3
        assert s["residual"]["e_xi_max_deg"] < 0.01
        assert s["residual"]["rho_max_deg"] < 0.01
        assert s["metrics"]["T_s1_s"] is not None and s["metrics"]["T_s2_s"] is not None
        assert s["metrics"]["TV_aU_per_s"] < 10.0
    for res in runs[("maneuvering", "smooth")]:
        s = res.summary
        assert s["touchdown_speed_mps"] < 0.02
        assert s["residual"]["S_xi_max"] < 1e-3
        assert s["metrics"]["TV_aU_per_s"] < 10.0


def test_landing_angle_follows_theta_d(runs: Runs) -> None:
    """eq:thetad: U arrives along theta_d = -theta_L; the LOS at landing equals it."""
    for res in runs[("stationary", "smooth")]:
        th = res.series["theta"]
        last = th[np.isfinite(th)][-1]
        assert abs(float(wrap(last - res.case.theta_d))) < np.radians(0.5)


def test_stationary_bounds_hold_against_measured_times(runs: Runs) -> None:
    """Thm stat_amr / stat_amtheta / link: measured times below the (loose) bounds."""
    for law in ("paper", "smooth"):
        for res in runs[("stationary", law)]:
            s, b = res.summary, res.summary["bounds_s"]
            assert s["t_land_s"] < b["T_r"]
            assert s["metrics"]["T_s1_enter_s"] < b["T_r_reach"]
            assert s["metrics"]["T_s2_enter_s"] < b["T_theta_reach"]
            e = np.abs(res.series["e_xi"])
            t = res.series["t"]
            settled = t[np.flatnonzero(e > np.radians(1.0))[-1] + 1]
            assert settled < b["T_xi"]


def test_maneuvering_bound_corrected_for_the_disturbance(runs: Runs) -> None:
    for res in runs[("maneuvering", "paper")]:
        b = res.summary["bounds_s"]
        assert b["T_r_prime"] > b["T_r_prime_printed"]  # the disturbance lengthens it
        assert res.summary["t_land_s"] < b["T_r_prime"]
        assert 0.0 < b["K4_validity_radius_m"] < 0.2


@pytest.mark.parametrize("name", ["px4-stationary", "px4-maneuvering"])
def test_stock_px4_limit_scenarios_land_softly(name: str) -> None:
    """The scenarios for stock PX4 SIH vehicles meet docs/simulation.md's tolerances, within
    the limits PX4 allows, and deliver early enough for the preflight's rehearsal
    (guidance.rehearsal: within 0.7 of the time-out)."""
    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / f"{name}.toml")
    for res in simulate_batch(list(sc.cases)):
        s = res.summary
        assert s["landed"] and s["soft"], s["case"]
        assert s["t_land_s"] <= DEFAULT_MARGIN * sc.case(s["case"]).sim.t_max, s["case"]
        assert abs(s["landing_angle_error_deg"]) < 1.0, s["case"]
        assert abs(s["link_error_deg"]) < 1.0, s["case"]
        assert max(max(s["peak_accel_mps2"][w]) for w in ("A", "B")) <= 5.0 + 1e-9
        assert max(s["peak_speed_mps"][w] for w in ("A", "B")) <= 12.0 + 1e-9
