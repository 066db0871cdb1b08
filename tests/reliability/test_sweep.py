"""The tolerance sweep, CI variant: missions through one relay per vehicle on the sim
clock, flown the radio way (the sweep's default): the stationary mission clean, both
missions at the target (10 % loss, 50 ms jitter each way); the multi-seed aggregation
(delivery rate, Wilson interval, worst touchdown, go-arounds) on its own rows; the grid
selection. The full grid is `tandem netem --sweep --seeds 5` (docs/reliability.md)."""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import asdict

import pytest

from tandem_cli.sweep import (
    MISSIONS,
    PAPER,
    RADIO,
    Cell,
    aggregate,
    grid,
    markdown_cells,
    run_sweep,
    wilson,
    write_reports,
)

SAFE_ENDS = {"landed, disarmed", "AUTO.LOITER (Hold)", "OFFBOARD on a zero-velocity setpoint"}


def test_wilson_interval_against_known_values() -> None:
    # the 95 % score interval: 0/5 -> [0, 0.434], 5/5 -> [0.566, 1], 8/10 -> [0.490, 0.943]
    for (k, n), (lo, hi) in {(0, 5): (0.0, 0.4345), (5, 5): (0.5655, 1.0),
                             (8, 10): (0.4902, 0.9433)}.items():  # fmt: skip
        got = wilson(k, n)
        assert got[0] == pytest.approx(lo, abs=1e-3) and got[1] == pytest.approx(hi, abs=1e-3)
    # it contains the observed rate and narrows with n
    a, b = wilson(40, 50), wilson(4, 5)
    assert a[0] <= 0.8 <= a[1] and (a[1] - a[0]) < (b[1] - b[0])
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="k"):
        wilson(6, 5)


def test_grid_selects_the_asked_axes_and_the_cli_refuses_bad_ones(capsys) -> None:
    full = grid()
    assert len(full) == 40 and full[0] == Cell(0.0, 0.0, False) and full[-1].dup_reorder
    sub = grid(losses=(0.0, 0.1, 0.2), jitters_ms=(0.0, 50.0, 100.0), dup_reorder=(False,))
    assert len(sub) == 9 and {c.loss for c in sub} == {0.0, 0.1, 0.2}
    assert [c.jitter_ms for c in sub[:3]] == [0.0, 50.0, 100.0] and not any(
        c.dup_reorder for c in sub
    )
    assert RADIO.law == "smooth" and RADIO.position_loop == "bridge" and PAPER.law is None
    from tandem_cli.cli import main

    for argv, msg in (
        (["--losses", "0,x"], "comma-separated"),
        (["--losses", "2"], "--losses: probabilities must be <= 1"),
        (["--jitters", "-5"], "finite numbers >= 0"),
        (["--jitters", "99999"], "--jitters: jitter_ms"),
    ):
        usage = "x" in argv[1] or "-" in argv[1]  # argparse's own refusal
        with pytest.raises(SystemExit) if usage else contextlib.nullcontext():
            assert main(["netem", "--sweep", *argv]) == 2
        assert msg in capsys.readouterr().err, argv


def _row(seed: int, result: str, td: float | None, ga: int, hard: bool = False) -> dict:
    return {"loss": 0.1, "jitter_ms": 50.0, "dup_reorder": False, "case": "M1", "seed": seed,
            "result": result, "touchdown_v_rel_mps": td, "go_arounds": ga,
            "hard_landing": hard, "spec": result == "delivered", "reason": f"r{seed}"}  # fmt: skip


def test_aggregate_counts_rates_worst_touchdown_and_go_arounds() -> None:
    rows = [_row(1, "delivered", 0.05, 0), _row(2, "held", None, 3),
            _row(3, "failed", 0.31, 1, hard=True), _row(4, "delivered", 0.12, 1)]  # fmt: skip
    (a,) = aggregate(rows)
    assert (a["runs"], a["delivered"], a["held"], a["failed"]) == (4, 2, 1, 1)
    assert a["hard_landings"] == 1 and a["go_arounds"] == 5
    assert a["worst_touchdown_mps"] == 0.31 and a["rate"] == 0.5
    assert a["ci95"] == wilson(2, 4) and a["seeds"] == [1, 2, 3, 4]
    md = markdown_cells([a])
    assert "| 4 | 2 | 50% [" in md and "hard landings 1" in md


@pytest.mark.slow
def test_ci_sweep_delivers_at_the_target_and_ends_safely(tmp_path) -> None:
    """The radio flight (the sweep's default) at the issue's target cell, 10 % loss and
    50 ms of jitter each way: both missions deliver softly (5 of 5 seeds each in
    docs/reliability.md), every run ends safely on the emulator's truth."""
    clean = run_sweep([Cell(0.0, 0.0, False)], tmp_path / "a", seed=1, jobs=1,
                      missions=MISSIONS[:1])  # fmt: skip
    target = run_sweep([Cell(0.10, 50.0, False)], tmp_path / "b", jobs=2, seeds=(1,))
    rows = clean + target
    assert [r["case"] for r in target] == ["thetaL-90", "M1"]
    for r in rows:
        assert r["flight"] == asdict(RADIO), r
        assert set(r["vehicles_after"]) <= SAFE_ENDS, r
        assert not r["hard_landing"], r  # never a hard landing
        assert r["result"] == "delivered", r
        assert r["touchdown_v_rel_mps"] < 0.2 and r["t_land_s"] is not None
    assert clean[0]["relay_lost"] == [0, 0]
    # the relay really dropped ~10 % of each vehicle's traffic
    for r in target:
        for lost, sent in zip(r["relay_lost"], r["relay_sent"], strict=True):
            assert 0.07 < lost / (lost + sent) < 0.13, r
        # TIMESYNC saw the relay's delay: 50 ms jitter each way, 25 ms mean one way
        for v in ("A", "B"):
            assert 0.01 < r["one_way_latency_s"][v] < 0.06, r["one_way_latency_s"]
    paths = write_reports(rows, tmp_path, {"test": True})
    cells = json.loads(paths["json"].read_text())["cells"]
    assert [(c["case"], c["runs"], c["delivered"]) for c in cells] == [
        ("thetaL-90", 1, 1),
        ("thetaL-90", 1, 1),
        ("M1", 1, 1),
    ]
    lo, hi = cells[2]["ci95"]
    assert lo <= cells[2]["rate"] <= hi and not math.isnan(lo)
    assert "| 10% | 50 | off | M1 | 1 |" in paths["cells"].read_text()
    assert paths["png"].stat().st_size > 10_000


def test_a_port_taken_by_a_parallel_job_flies_the_mission_again(monkeypatch, tmp_path) -> None:
    """`free_port` returns a port another job may bind first (a sweep lost one run of 41
    to 'Address already in use'): the mission is flown again from a clean directory; any
    other error, or the collision every time, is reported as the run's failure."""
    import errno

    import tandem_cli.sweep as sw

    cell = sw.Cell(0.1, 0.0, True)
    out = tmp_path / "run"
    calls: list[int] = []
    leftovers: list[bool] = []  # did a try find the one before it's files?

    def flaky(scenario, case_name, c, seed, d, flight, fail=(errno.EADDRINUSE,)):
        calls.append(seed)
        leftovers.append((d / "partial.txt").exists())
        d.mkdir(parents=True, exist_ok=True)
        (d / "partial.txt").write_text("from a try that did not fly")
        if len(calls) <= len(fail):
            raise OSError(fail[len(calls) - 1], "Address already in use")
        return {"case": case_name, "seed": seed, "result": "delivered"}

    monkeypatch.setattr(sw, "run_one", flaky)
    row = sw._job(("s.toml", "M1", cell, 7, str(out), sw.RADIO))
    assert row["result"] == "delivered" and row["port_retries"] == 1 and calls == [7, 7]
    assert leftovers == [False, False]  # flown again from a clean directory

    calls.clear()
    monkeypatch.setattr(sw, "run_one", lambda *a: flaky(*a, fail=(errno.EADDRINUSE,) * 9))
    row = sw._job(("s.toml", "M1", cell, 7, str(out), sw.RADIO))
    assert row["result"] == "failed" and "Address already in use" in row["reason"]
    assert len(calls) == sw.PORT_TRIES

    calls.clear()
    monkeypatch.setattr(sw, "run_one", lambda *a: flaky(*a, fail=(errno.EACCES,)))
    row = sw._job(("s.toml", "M1", cell, 7, str(out), sw.RADIO))
    assert row["result"] == "failed" and len(calls) == 1  # not a collision: not retried
