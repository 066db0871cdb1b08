"""The README's reference-simulation tables cannot go stale: they are re-run here.

`make results` (`python -m benchmarks.results`) writes them from fresh `tandem sim` runs;
this test runs the same simulations (`simulate_batch`, the code `tandem sim` runs, bit for
bit) and compares every cell with the README (`benchmarks.results.check_sim`: exact where
this machine's floating-point fingerprint matches the one recorded in the README; elsewhere
the paper law's limit-cycle samples are held to the tolerances instead).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.results import (
    README,
    SIM_HEAD,
    check_sim,
    numerics_fingerprint,
    parse_markdown_rows,
    read_blocks,
    replace_block,
    sim_block,
)
from guidance.scenarios import load_scenario
from guidance.sim import simulate_batch

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fresh() -> list[dict]:
    out = []
    for name in ("paper-stationary", "paper-maneuvering"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        for law in ("paper", "smooth"):
            out += [r.summary for r in simulate_batch([c.with_law(law) for c in sc.cases])]
    return out


def test_readme_sim_tables_match_a_fresh_run(fresh: list[dict]) -> None:
    block = read_blocks(README.read_text(encoding="utf-8"))["sim"]
    problems = check_sim(block.body, block.attrs.get("numerics"), fresh)
    assert not problems, "README results:sim is stale; run `make results`:\n" + "\n".join(problems)


def _edit(body: str, case: str, law: str, col: str, value: str) -> str:
    """`body` with one table cell replaced."""
    j = SIM_HEAD.index(col)
    out = []
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[:2] == [case, law]:
            cells[j] = value
            line = "| " + " | ".join(cells) + " |"
        out.append(line)
    return "\n".join(out)


def test_the_check_catches_a_stale_cell(fresh: list[dict]) -> None:
    body = sim_block(fresh)
    fp = numerics_fingerprint()
    assert check_sim(body, fp, fresh) == []
    # the smooth law is reproducible anywhere: a changed cell fails with any fingerprint
    for stamp in (fp, "another-machine"):
        bad = _edit(body, "thetaL-90", "smooth", "t_land s", "35.99")
        assert any("thetaL-90 smooth, t_land s" in p for p in check_sim(bad, stamp, fresh))
    # the paper law's limit-cycle samples: exact on this machine's numerics ...
    moved = _edit(body, "thetaL-45", "paper", "landing-angle err deg", "+0.512")
    assert check_sim(moved, fp, fresh)
    # ... within the tolerances where the numerics differ, and nothing beyond them
    assert check_sim(moved, "another-machine", fresh) == []
    outside = _edit(body, "thetaL-45", "paper", "landing-angle err deg", "+1.200")
    assert check_sim(outside, "another-machine", fresh)
    hard = _edit(body, "M1", "paper", "touchdown m/s", "0.2500")
    assert check_sim(hard, "another-machine", fresh)
    # the residual angles of the paper law's limit cycle likewise (rho / e_xi, 1 deg each)
    col = "residual rho / e_xi deg"
    near = _edit(body, "thetaL-90", "paper", col, "0.33 / 0.91")
    assert check_sim(near, fp, fresh) and check_sim(near, "another-machine", fresh) == []
    for cell in ("0.33 / 1.20", "1.05 / 0.50", "- / 1.20", "0.33"):
        wide = _edit(body, "M2" if cell.startswith("-") else "thetaL-90", "paper", col, cell)
        assert check_sim(wide, "another-machine", fresh), cell
    # a missing or extra row is always stale
    rows = parse_markdown_rows(body)
    assert len(rows) == 18
    fewer = "\n".join(line for line in body.splitlines() if "| M5 | smooth |" not in line)
    assert check_sim(fewer, fp, fresh)


def test_blocks_round_trip() -> None:
    text = "a\n<!-- results:sim numerics=x -->\nold\n<!-- /results:sim -->\nb\n"
    new = replace_block(text, "sim", "new body", {"numerics": "y"})
    assert new == "a\n<!-- results:sim numerics=y -->\nnew body\n<!-- /results:sim -->\nb\n"
    assert read_blocks(new)["sim"].attrs == {"numerics": "y"}
    with pytest.raises(ValueError, match="no <!-- results:demo"):
        replace_block(text, "demo", "x")


def _bench(mc_key: str, stack: bool) -> dict:
    """A bench.json of `python -m benchmarks --quick`'s shape, with distinct figures."""
    b = {
        "machine": {"cpus": 2, "python": "3.11.7", "numpy": "2.4.6"},
        "quick": True,
        "single_step": {
            "Guidance.step": {"p50_us": 10.0, "mean_us": 11.0, "p99_us": 30.0},
            "vs_c": {"ratio_to_c": {"scalar_step": 14.2, "Guidance.step": 24.7}},
        },
        "batch": {"10000": {"sim_per_run_step_us": 1.23}},
        "montecarlo": {"1": {"total_s": 19.9}, f"{mc_key}-2": {"total_s": 13.04}},
        "sequential": {"wall_s": 1715.0},
        "targets": {"mc_speedup_2_workers": 131.6},
    }
    if stack:
        b["stack"] = {
            "lockstep": {"loop_speed_x": 7.86},
            "ceiling": {"speed_x": 20.8},
            "px4_sih": {"best_stable": {"factor": 12.0, "speed_x": 11.49}},
            "realtime": {
                "telemetry_to_setpoint_ms": {"p50": 0.961, "p99": 1.694},
                "cycle_jitter_ms": {"p99": 0.904},
                "start_delay_ms": {"p99": 0.087},
            },
        }
    return b


@pytest.mark.parametrize("mc_key", ["dask", "pool"])
def test_speed_block_reports_each_figure_of_the_run(mc_key: str) -> None:
    """Every row of the README's speed table is the bench run's own figure: the Monte Carlo
    time on Dask or on the process pool, and issue 13's whole-stack figures side by side."""
    from benchmarks.results import speed_block

    rows = dict(parse_markdown_rows(speed_block(_bench(mc_key, True))))
    assert rows["one guidance cycle (`Guidance.step`)"] == "10 us median, 11 us mean, 30 us p99"
    assert rows["both Monte Carlo cases (1,000 runs), 2 workers"] == "13.0 s"
    assert "`scalar_step` 14.2x, `Guidance.step` 24.7x" in rows.values()
    values = " | ".join(rows.values())
    for figure in ("7.9x real time", "20.8x real time", "11.5x real time (factor 12)",
                   "p50 0.96 ms, p99 1.69 ms", "jitter p99 0.90 ms",
                   "completing sample p99 0.09 ms"):  # fmt: skip
        assert figure in values, (figure, rows)
    without = dict(parse_markdown_rows(speed_block(_bench(mc_key, False))))
    assert not any("real time" in v for v in without.values()), without
