"""Monte Carlo: seeding, batched == single, worker-count independence, the paper's claims."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from guidance.scenarios import parse_scenario
from guidance.sim import simulate, simulate_batch
from studies import montecarlo as mc

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "scenarios" / "montecarlo-case1.toml"
CASE2 = ROOT / "scenarios" / "montecarlo-case2.toml"


@pytest.fixture(scope="module")
def spec1() -> mc.MonteCarloSpec:
    return mc.load_montecarlo_spec(CASE1)


@pytest.fixture(scope="module")
def spec2() -> mc.MonteCarloSpec:
    return mc.load_montecarlo_spec(CASE2)


def test_shipped_specs_are_the_papers(spec1: mc.MonteCarloSpec, spec2: mc.MonteCarloSpec) -> None:
    assert spec1.runs == spec2.runs == 500
    assert spec1.sample == {"landing_angle_deg": (-180.0, 180.0)}
    assert spec2.sample == {"range_m": (40.0, 160.0), "los_deg": (-180.0, 180.0),
                            "heading_deg": (-180.0, 180.0), "speed_mps": (2.0, 15.0)}  # fmt: skip
    c = mc.build_case(spec2, 3)
    assert math.degrees(c.landing_angle) == pytest.approx(-90.0)
    base = mc.build_case(spec1, 0)
    np.testing.assert_allclose(base.initial.p_u, [50.0, -86.6025403784], atol=1e-9)
    assert float(np.hypot(*base.initial.v_u)) == pytest.approx(10.0)


def test_parameters_depend_only_on_seed_and_index(spec2: mc.MonteCarloSpec) -> None:
    a = mc.draw(5, 17, spec2.sample)
    assert a == mc.draw(5, 17, spec2.sample)
    assert a != mc.draw(6, 17, spec2.sample) and a != mc.draw(5, 18, spec2.sample)
    # adding a sampled field does not change the others
    wider = {**spec2.sample, "landing_angle_deg": (-180.0, 180.0)}
    b = mc.draw(5, 17, wider)
    assert {k: b[k] for k in a} == a
    draws = [mc.draw(1, i, spec2.sample) for i in range(300)]
    for key, (lo, hi) in spec2.sample.items():
        v = np.array([d[key] for d in draws])
        assert v.min() >= lo and v.max() <= hi
        assert v.max() - v.min() > 0.9 * (hi - lo)  # covers the range
    # the sampled values are what the case is built from
    c = mc.build_case(spec2, 17, seed=5)
    d = c.initial.p_p - c.initial.p_u
    assert float(np.hypot(*d)) == pytest.approx(a["range_m"])
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(a["los_deg"])
    assert float(np.hypot(*c.initial.v_u)) == pytest.approx(a["speed_mps"])


def test_chunks_are_fixed_whatever_the_workers() -> None:
    assert mc.chunks(10, 4) == [range(0, 4), range(4, 8), range(8, 10)]


def test_results_identical_for_one_and_two_workers(spec2: mc.MonteCarloSpec) -> None:
    spec = spec2.with_(runs=6, chunk=3, seed=99)
    one = mc.run_montecarlo(spec, workers=1)
    two = mc.run_montecarlo(spec, workers=2)
    assert [r.index for r in one.records] == [r.index for r in two.records] == list(range(6))
    for a, b in zip(one.records, two.records, strict=True):
        assert a.summary == b.summary
        assert a.sample == b.sample
        np.testing.assert_array_equal(a.traj, b.traj)


def test_batched_equals_single_runs(spec2: mc.MonteCarloSpec) -> None:
    """Landing times to 1e-6 s, trajectories over the first 10 s to 1e-9, same outcomes."""
    cases = [mc.build_case(spec2, i, seed=4242) for i in range(3)]
    batch = simulate_batch(cases)
    for c, b in zip(cases, batch, strict=True):
        s = simulate_batch([c])[0]
        assert b.summary["t_land_s"] == pytest.approx(s.summary["t_land_s"], abs=1e-6)
        for key in ("landed", "soft", "outcome", "limits_exceeded"):
            assert b.summary[key] == s.summary[key]
        for key in ("r_final_m", "landing_angle_error_deg", "los_error_deg", "link_error_deg"):
            assert b.summary[key] == pytest.approx(s.summary[key], abs=1e-9), key
    first10 = [replace(c, sim=replace(c.sim, t_max=10.0)) for c in cases]
    for c, b in zip(first10, simulate_batch(first10, record=True), strict=True):
        s = simulate(c)
        for key in ("x_u", "y_u", "vx_u", "vy_u", "xi", "omega", "r", "rho", "e_xi", "a_ux"):
            np.testing.assert_allclose(b.series[key], s.series[key], rtol=0, atol=1e-9,
                                       err_msg=key)  # fmt: skip


def test_failed_run_document_reruns_alone_exactly(spec2: mc.MonteCarloSpec) -> None:
    doc = mc.run_document(spec2, 7)
    text = mc.scenario_toml(doc, "a header\nline two")
    assert text.startswith("# a header\n# line two\n")
    case = parse_scenario(text, "rerun.toml").cases[0]
    ref = mc.build_case(spec2, 7)
    np.testing.assert_array_equal(case.initial.p_u, ref.initial.p_u)
    np.testing.assert_array_equal(case.initial.v_u, ref.initial.v_u)
    assert case.params() == ref.params()
    assert simulate(case, record=False).summary == simulate_batch([ref])[0].summary


def test_failures_are_listed_with_seed_index_and_initial_state(spec1: mc.MonteCarloSpec) -> None:
    tight = {"landing_angle_error_deg": 1e-9, "los_error_deg": 0.5, "link_error_deg": 1.0}
    spec = spec1.with_(runs=3, chunk=3, tolerances=tight)
    res = mc.run_montecarlo(spec)
    s = mc.summarise(res, wall_s=1.0)
    assert s["success"]["succeeded"] == 0 and s["success"]["landed"] == 3
    assert [f["index"] for f in s["failed"]] == [0, 1, 2]
    f = s["failed"][1]
    assert f["seed"] == spec.seed and f["spawn_key"] == [1]
    assert "landing_angle_error_deg" in f["reasons"][0]
    assert f["initial"]["p_u_m"] == pytest.approx([50.0, -86.6025403784])
    assert f["sample"] == mc.draw(spec.seed, 1, spec.sample)


def test_summary_and_table_fields(spec1: mc.MonteCarloSpec) -> None:
    res = mc.run_montecarlo(spec1.with_(runs=4, chunk=2, trajectory_every=50,
                                        max_trajectories=2))  # fmt: skip
    s = mc.summarise(res, wall_s=2.0)
    assert s["runs"] == 4 and s["success"]["rate"] == 1.0
    for key in ("errors_abs", "landing_time_s", "limit_activity", "bounds_vs_measured",
                "bounds_s", "failed", "params", "residual"):  # fmt: skip
        assert key in s
    lt = s["landing_time_s"]
    assert lt["min"] <= lt["p50"] <= lt["max"] < 40.0
    assert {b["bound"] for b in s["bounds_vs_measured"]} == {"T_r", "T_theta"}
    rows = mc.table_rows(res)
    assert len(rows) == 4
    for key in ("index", "seed", "success", "sample.landing_angle_deg", "landed", "soft",
                "t_land_s", "r_final_m", "v_rel_final_mps", "landing_angle_error_deg",
                "los_error_deg", "link_error_deg", "touchdown_speed_mps", "peak_accel_mps2.A.x",
                "peak_speed_mps.B", "limit_active_fraction.radial", "metrics.T_s1_s",
                "metrics.T_s2_s", "metrics.RMSE_r_m", "metrics.RMSE_rho_deg", "metrics.IACE",
                "metrics.ISCE", "metrics.E_A", "metrics.E_B", "bounds_s.T_r",
                "initial.p_u_m.x"):  # fmt: skip
        assert key in rows[0], key
    # decimated trajectories, at most max_trajectories of them (every 2nd run)
    kept = [r for r in res.records if r.traj is not None]
    assert [r.index for r in kept] == [0, 2]
    steps = res.records[0].summary["steps"]
    assert len(kept[0].traj) == pytest.approx(steps / 50, abs=1)
    assert kept[0].traj.dtype == np.float32


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("runs = 0", "runs: must be an integer >= 1"),
        ("bogus = 1", "bogus: unknown field"),
        ('law = "fast"', "law: must be one of"),
        ("[sample]\nrange_m = [160.0, 40.0]", r"sample\.range_m: must have lo <= hi"),
        ("[sample]\nwind = [0.0, 1.0]", r"sample\.wind: unknown field"),
        ("[sample]\nrange_m = [1.0]", r"sample\.range_m: must be \[lo, hi\]"),
        ("[sample]\nspeed_mps = [30.0, 40.0]", "speed_mps: must be <= the equivalent agent"),
        ('case = "nope"', "case: no case 'nope'"),
        ("[tolerances]\nlink_error_deg = -1", r"tolerances\.link_error_deg: must be a number > 0"),
    ],
)
def test_spec_errors_name_field_and_rule(text: str, match: str) -> None:
    import tomllib

    base = tomllib.loads(CASE2.read_text())
    over = tomllib.loads(text)
    data = {**base, **{k: v for k, v in over.items() if not isinstance(v, dict)}}
    for k, v in over.items():
        if isinstance(v, dict):
            data[k] = v
    load = lambda rel: tomllib.loads((ROOT / "scenarios" / rel).read_text())  # noqa: E731
    with pytest.raises(ValueError, match=match):
        mc.parse_montecarlo_spec(data, "spec.toml", load)


@pytest.mark.parametrize("law", ["paper", "smooth"])
@pytest.mark.parametrize("which", ["case1", "case2"])
def test_paper_claims_at_100_runs(which: str, law: str, spec1, spec2) -> None:
    """docs/simulation.md: every run lands softly, errors within tolerance, no limit exceeded."""
    spec = (spec1 if which == "case1" else spec2).with_(runs=100, chunk=100, law=law,
                                                         trajectory_every=0)  # fmt: skip
    s = mc.summarise(mc.run_montecarlo(spec))
    assert s["failed"] == [], s["failed"][:3]
    assert s["success"]["succeeded"] == 100
    assert s["errors_abs"]["landing_angle_error_deg"]["max"] < 1.0
    assert s["errors_abs"]["los_error_deg"]["max"] < 0.5
    assert s["errors_abs"]["link_error_deg"]["max"] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("which", ["case1", "case2"])
def test_paper_claims_at_full_scale(which: str, spec1, spec2) -> None:
    """Both Monte Carlo cases, 500/500, paper law, two workers (~10 s each on 2 cores)."""
    spec = (spec1 if which == "case1" else spec2).with_(trajectory_every=0)
    s = mc.summarise(mc.run_montecarlo(spec, workers=2))
    assert s["runs"] == 500 and s["failed"] == [], s["failed"][:3]
