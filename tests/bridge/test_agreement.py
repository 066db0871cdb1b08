"""Agreement: with the ideal response and accel setpoints the closed loop over MAVLink
matches the reference simulation of the same case from the same engagement state."""

from __future__ import annotations

import numpy as np
import pytest
from bridge_helpers import MANEUVERING, STATIONARY, cli_args

from tandem_cli.cmd_pil import pil


@pytest.mark.parametrize(("scenario", "case"), [(STATIONARY, "thetaL-90"), (MANEUVERING, "M1")])
def test_pil_matches_simulation(tmp_path, scenario, case):
    # the smooth law: the paper law's bang-bang limit cycle turns float32 rounding on the
    # wire into a different chatter phase (|z3| up to the cycle's +-0.8 deg amplitude)
    args = cli_args(
        "pil",
        "--scenario",
        scenario,
        "--case",
        case,
        "--law",
        "smooth",
        "--out",
        str(tmp_path),
        "--no-figure",
    )
    outcome, res = pil(args, tmp_path)
    assert outcome.delivered, outcome.reason
    z = res["discrepancy"]["max_abs"]
    assert z["z1_m"] < 0.05
    assert z["z2_deg"] < 0.2
    assert z["z3_deg"] < 0.2
    assert res["discrepancy"]["samples"] > 3000
    d = np.load(tmp_path / "pil_z.npz")
    assert np.max(np.abs(d["z1_m"])) == pytest.approx(z["z1_m"])
    assert res["compute_ms"]["n"] == res["discrepancy"]["samples"]
