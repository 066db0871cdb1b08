"""The tolerance sweep, fast variant: the stationary mission through one relay per vehicle
on the sim clock, clean and at the target (10 % loss, 50 ms jitter each way); the full
grid is `tandem netem --sweep` (docs/reliability.md)."""

from __future__ import annotations

import json

import pytest

from tandem_cli.sweep import MISSIONS, Cell, run_sweep, write_reports

SAFE_ENDS = {"landed, disarmed", "AUTO.LOITER (Hold)", "OFFBOARD on a zero-velocity setpoint"}


@pytest.mark.slow
def test_fast_sweep_delivers_at_the_target_and_ends_safely(tmp_path) -> None:
    cells = [Cell(0.0, 0.0, False), Cell(0.10, 50.0, False)]
    rows = run_sweep(cells, tmp_path, seed=1, jobs=2, missions=MISSIONS[:1])
    assert len(rows) == 2
    for r in rows:
        assert r["result"] == "delivered", r
        assert set(r["vehicles_after"]) <= SAFE_ENDS, r
        assert r["t_land_s"] is not None and r["v_rel_final_mps"] < 0.2
    clean, lossy = rows
    assert clean["relay_lost"] == [0, 0]
    # the relay really dropped ~10 % of each vehicle's traffic
    for lost, sent in zip(lossy["relay_lost"], lossy["relay_sent"], strict=True):
        assert 0.07 < lost / (lost + sent) < 0.13, lossy
    paths = write_reports(rows, tmp_path, {"test": True})
    md = paths["md"].read_text()
    assert md.count("| delivered |") == 2 and "delivered: 2" in md
    assert paths["png"].stat().st_size > 10_000
    assert len(json.loads(paths["json"].read_text())["rows"]) == 2
