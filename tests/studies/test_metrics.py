"""The eight metrics (docs/metrics.md) on synthetic series with hand-computed values, and the
simulator's online metrics against the offline functions on recorded runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.sim import simulate
from studies import metrics as mt

DT = 0.01


def test_exponential_decay_enters_and_stays_at_tau_ln_ratio() -> None:
    tau, s0 = 0.5, 2.0
    t = np.arange(0, 1000) * DT
    s = s0 * np.exp(-t / tau)
    enter, stay = mt.convergence_times(t, s, 1e-3)
    # |s| < eps first for t > tau ln(s0/eps) = 3.8005 s: the sample at 3.81 s
    t_star = tau * math.log(s0 / 1e-3)
    expected = math.ceil(t_star / DT) * DT
    assert enter == pytest.approx(expected, abs=1e-12)
    assert stay == pytest.approx(expected, abs=1e-12)


def test_enter_then_leave_then_stay() -> None:
    t = np.arange(10) * 1.0
    s = np.array([1.0, 0.0005, 0.0005, 0.5, 0.0001, 0.0, 0.0009, 0.0, 0.0, 0.0])
    assert mt.convergence_times(t, s, 1e-3) == (1.0, 4.0)


def test_never_enters_and_never_stays() -> None:
    t = np.arange(100) * DT
    limit_cycle = 0.25 * np.sign(np.sin(2 * np.pi * 3 * t) + 1e-9)
    assert mt.convergence_times(t, limit_cycle) == (None, None)
    # inside except at the last commanded sample: entered, but never stays
    s = np.zeros(50)
    s[-1] = 0.01
    assert mt.convergence_times(np.arange(50) * DT, s) == (0.0, None)
    # inside throughout: stays from the first sample
    assert mt.convergence_times(np.arange(5) * DT, np.zeros(5)) == (0.0, 0.0)
    # boundary: |s| = eps is not below eps
    assert mt.convergence_times(np.arange(3.0), np.full(3, 1e-3)) == (None, None)


def test_rmse_of_a_geometric_decay() -> None:
    q, r0, n = 0.99, 100.0, 500
    r = r0 * q ** np.arange(n)
    # mean r^2 = r0^2 (1 - q^(2n)) / (n (1 - q^2))
    expected = math.sqrt(r0**2 * (1 - q ** (2 * n)) / (n * (1 - q**2)))
    assert mt.rmse(r) == pytest.approx(expected, rel=1e-12)
    assert mt.rmse(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))


def test_efforts_of_constant_and_ramped_acceleration() -> None:
    n = 1000  # 10 s at 100 Hz
    ax, ay = np.full(n, 3.0), np.full(n, 4.0)  # |a| = 5
    assert mt.iace(ax, ay, DT) == pytest.approx(5.0 * 10.0)
    assert mt.isce(ax, ay, DT) == pytest.approx(25.0 * 10.0)
    k = np.arange(n)
    ramp = 0.01 * k  # sum (0.01 k)^2 dt = 1e-4 dt (n-1) n (2n-1) / 6
    assert mt.isce(ramp, np.zeros(n), DT) == pytest.approx(
        1e-4 * DT * (n - 1) * n * (2 * n - 1) / 6
    )


def test_total_variation_of_a_bang_bang_command() -> None:
    ax = np.tile([1.0, -1.0], 50)  # flips every sample: 99 jumps of 2
    assert mt.total_variation_per_s(ax, np.zeros(100), 1.0) == pytest.approx(198.0)
    with pytest.raises(ValueError, match="duration: must be > 0"):
        mt.total_variation_per_s(ax, ax, 0.0)


def _synthetic_series() -> dict[str, np.ndarray]:
    n = 400
    t = np.arange(n + 1) * DT
    s = {
        k: np.full(n + 1, np.nan)
        for k in (
            "r",
            "rho",
            "S1",
            "S_los",
            "a_ux",
            "a_uy",
            "a_ax",
            "a_ay",
            "a_bx",
            "a_by",
            "alpha",
        )
    }
    tt = t[:n]
    s["r"][:n] = 10.0 * np.exp(-tt)
    s["rho"][:n] = 0.2
    s["S1"][:n] = np.exp(-tt / 0.3)
    s["S_los"][:n] = 0.25 * np.cos(np.pi * (np.arange(n) + 1) / 2)  # 0, -.25, 0, .25, ...
    s["a_ux"][:n], s["a_uy"][:n] = 1.0, 0.0
    s["a_ax"][:n], s["a_ay"][:n] = 0.0, 2.0
    s["a_bx"][:n], s["a_by"][:n] = 1.0, 1.0
    s["alpha"][:n] = 0.0
    s["t"] = t
    return s


def test_metrics_from_series_hand_values() -> None:
    m = mt.metrics_from_series(_synthetic_series(), DT)
    n = 400
    # S1 = exp(-t/0.3) < 1e-3 for t > 0.3 ln 1000 = 2.0723 s
    assert m["T_s1_s"] == pytest.approx(2.08) and m["T_s1_enter_s"] == pytest.approx(2.08)
    assert m["T_s2_s"] is None and m["T_s2_enter_s"] == 0.0  # passes through 0, never stays
    q = math.exp(-DT)
    assert m["RMSE_r_m"] == pytest.approx(math.sqrt(100 * (1 - q ** (2 * n)) / (n * (1 - q**2))))
    assert m["RMSE_rho_deg"] == pytest.approx(math.degrees(0.2))
    assert m["IACE"] == pytest.approx(n * DT)  # |a_U| = 1 over 4 s
    assert m["ISCE"] == pytest.approx(n * DT)
    assert m["E_A"] == pytest.approx(4.0 * n * DT)
    assert m["E_B"] == pytest.approx(2.0 * n * DT)
    assert m["TV_aU_per_s"] == 0.0
    assert mt.metrics_from_series(_synthetic_series(), DT, "maneuvering")["RMSE_rho_deg"] is None


def _assert_equal(res) -> None:
    case = res.case
    off = mt.metrics_from_series(res.series, case.sim.dt, case.kind)
    on = res.summary["metrics"]
    for key, val in off.items():
        if val is None or on[key] is None:
            assert val is None and on[key] is None, (case.name, key)
        else:
            assert on[key] == pytest.approx(val, rel=1e-9, abs=1e-9), (case.name, key)


@pytest.mark.parametrize("law", ["paper", "smooth"])
@pytest.mark.parametrize("kind", ["stationary", "maneuvering"])
def test_online_metrics_equal_offline(runs, kind: str, law: str) -> None:
    for res in runs[(kind, law)]:
        _assert_equal(res)


def test_online_metrics_equal_offline_baseline(stationary) -> None:
    _assert_equal(simulate(stationary.case("thetaL-135").with_law("baseline")))
