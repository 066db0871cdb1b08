"""End to end: `tandem demo` in lockstep (px4 response, rigid payload) delivers the payload,
and the recording holds the expected entities with a row per cycle."""

from __future__ import annotations

from pathlib import Path

import pytest
from bridge_helpers import MANEUVERING, STATIONARY, cli_args
from rerun.chunk import RrdReader

from tandem_cli.cmd_demo import fly_emulated

ENTITIES = {
    "/world/A",
    "/world/B",
    "/world/U",
    "/world/P",
    "/world/link",
    "/series/S1",
    "/series/S_los",
    "/series/S_xi",
    "/series/r",
    "/series/theta_deg",
    "/series/e_xi_deg",
    "/series/a_U",
    "/series/a_A",
    "/series/a_B",
    "/events",
}


def _rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.mark.parametrize(("scenario", "case"), [(STATIONARY, "thetaL-90"), (MANEUVERING, "M1")])
def test_demo_delivers(tmp_path, scenario, case):
    args = cli_args("demo", "--out", str(tmp_path))
    oc = fly_emulated(args, scenario, case, tmp_path)
    s = oc.summary
    assert oc.delivered, oc.reason
    assert oc.state == "DONE"
    # the tolerances of docs/simulation.md at the delivery, touchdown on the deck within 0.1 m
    assert s["soft"] and s["v_rel_final_mps"] < 0.2
    assert abs(s["landing_angle_error_deg"]) < 1.0
    assert abs(s["link_error_deg"]) < 1.0
    if case.startswith("theta"):
        assert abs(s["los_error_deg"]) < 0.5
    assert s["terminal"]["touchdown_range_m"] < 0.1
    assert s["link_length_max_error_m"] < 1e-3  # rigid payload
    # the recording: expected entities, one row per cycle for the per-cycle entities
    rrd = tmp_path / "engagement.rrd"
    rows = _rows(rrd)
    assert set(rows) >= ENTITIES
    n = s["recorded_cycles"]
    assert n >= len(s["events"]) and n > 3000
    for e in ("/world/A", "/world/U", "/series/S1", "/series/r", "/series/a_A", "/world/link"):
        assert rows[e] == n, e
    assert (tmp_path / "telemetry.jsonl").stat().st_size > 0
    assert (tmp_path / "summary.json").exists()
