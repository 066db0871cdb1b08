"""`tandem demo --predict`: the emulator's prediction of `tandem demo --px4` flies the same
PX4 mission on stock, uncoupled emulated vehicles with the real-vehicle gate settings and
the formation keeper on, and delivers within issue 11's targets on its own truth."""

from __future__ import annotations

import json

from tandem_cli.cli import main


def test_predict_flies_the_px4_mission_on_stock_uncoupled_vehicles(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["demo", "--predict", "--out", str(out), "--no-rrd"]) == 0
    printed = capsys.readouterr().out
    assert "none payload" in printed and "stock PX4 SIH" in printed
    s = json.loads((out / "thetaL-90" / "summary.json").read_text())
    assert s["scenario"] == "px4-stationary" and s["delivered"], s["reason"]
    assert s["formation_keeper"]["on"]
    # stock PX4 SIH values, not the capable quadrotor of the paper's missions
    assert s["vehicle_params"]["A.MPC_TILTMAX_AIR"] == 45.0
    assert s["vehicle_params"]["A.drag_per_s"] == 1.0
    # two uncoupled vehicles really were free: the link moved, within issue 11's bound
    assert 1e-3 < s["formation_keeper"]["max_length_error_m"] < 0.4
    # the approach judged over its last stretch (uncoupled vehicles wander by centimetres)
    assert s["gate"]["approach_judged"] == "final approach"
    assert abs(s["gate"]["landing_angle_error_deg"]) < 2.0
    assert s["terminal"]["touchdown_range_m"] < 0.1
    assert not s["hard_landing"]


def test_predict_is_not_for_real_px4(tmp_path, capsys):
    code = main(["demo", "--predict", "--px4", str(tmp_path), "--out", str(tmp_path / "r")])
    assert code == 2
    assert "--predict" in capsys.readouterr().err


def test_scenario_without_px4_or_predict_is_refused(tmp_path, capsys):
    code = main(["demo", "--case", "thetaL-45", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "only with --px4 or --predict" in capsys.readouterr().err
