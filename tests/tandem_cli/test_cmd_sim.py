"""`tandem sim` end to end on a one-case scenario."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tandem_cli.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_sim_writes_summary_series_and_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    code = main(["sim", str(ROOT / "scenarios/paper-stationary.toml"), "--case", "thetaL-90",
                 "--law", "smooth", "--out", str(out)])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "thetaL-90" in text and "landed" in text
    summary = json.loads((out / "thetaL-90" / "summary.json").read_text())
    for key in ("scenario", "case", "law", "landed", "soft", "t_land_s", "r_final_m",
                "v_rel_final_mps", "landing_angle_error_deg", "los_error_deg", "link_error_deg",
                "touchdown_speed_mps", "peak_accel_mps2", "peak_speed_mps",
                "limit_active_fraction", "metrics", "bounds_s", "params"):  # fmt: skip
        assert key in summary
    assert summary["law"] == "smooth" and summary["landed"] is True
    series = np.load(out / "thetaL-90" / "series.npz")
    assert series["r"][-1] < 0.01 and len(series["t"]) == summary["steps"] + 1
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert (out / "thetaL-90" / "panels.png").exists()
    # nothing is overwritten without --force
    assert main(["sim", str(ROOT / "scenarios/paper-stationary.toml"), "--case", "thetaL-90",
                 "--out", str(out), "--no-figures"]) == 2  # fmt: skip
    assert "use --force" in capsys.readouterr().err


def test_sim_reports_bad_scenario(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[[cases]]\nname = "x"\nlanding_angle_deg = 0\n')
    assert main(["sim", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: cases[0].agent.range_m: is required" in err
