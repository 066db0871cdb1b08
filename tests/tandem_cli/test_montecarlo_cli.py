"""`tandem montecarlo` and `tandem compare` end to end (small runs)."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import pytest

from tandem_cli.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _spec(tmp_path: Path, **over: str) -> Path:
    text = (ROOT / "scenarios/montecarlo-case2.toml").read_text()
    text = text.replace('scenario = "paper-stationary.toml"',
                        f'scenario = "{ROOT / "scenarios/paper-stationary.toml"}"')  # fmt: skip
    for key, val in over.items():
        text = text.replace(f"{key} = ", f"{key} = {val}\n# was ", 1)
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


def test_montecarlo_writes_outputs_and_rerunnable_failures(tmp_path: Path, capsys) -> None:
    # a link tolerance no run can meet, so every run is listed as failed
    spec = _spec(tmp_path, link_error_deg="1e-12", chunk="2")
    out = tmp_path / "mc"
    code = main(["montecarlo", str(spec), "--runs", "3", "--workers", "2", "--seed", "5",
                 "--out", str(out), "--no-progress"])  # fmt: skip
    assert code == 1
    text = capsys.readouterr().out
    assert "success 0/3" in text and "FAILED run 0" in text
    with (out / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["index"] for r in rows] == ["0", "1", "2"]
    assert all(r["landed"] == "True" and r["success"] == "False" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 3 and summary["seed"] == 5 and len(summary["failed"]) == 3
    for name in ("panels.png", "histograms.png", "trajectories.npz", "failed.json"):
        assert (out / name).stat().st_size > 0
    failed = out / "failed" / "run-00001.toml"
    doc = tomllib.loads(failed.read_text())
    assert doc["cases"][0]["name"] == "run-00001"
    assert summary["failed"][1]["rerun"] == f"tandem sim {failed}"
    # the failed run reruns alone through tandem sim, to the same landing
    code = main(["sim", str(failed), "--out", str(tmp_path / "rerun"), "--no-figures"])
    assert code == 0
    again = json.loads((tmp_path / "rerun" / "run-00001" / "summary.json").read_text())
    assert again["t_land_s"] == pytest.approx(float(rows[1]["t_land_s"]), abs=1e-6)
    assert again["link_error_deg"] == pytest.approx(float(rows[1]["link_error_deg"]), abs=1e-6)


def test_montecarlo_errors_are_clear(tmp_path: Path, capsys) -> None:
    assert main(["montecarlo", str(_spec(tmp_path)), "--runs", "0"]) == 2
    assert "runs: must be an integer >= 1" in capsys.readouterr().err
    assert main(["montecarlo", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_compare_writes_tables_and_charts(tmp_path: Path, capsys) -> None:
    text = (ROOT / "scenarios/paper-stationary.toml").read_text()
    one = (
        text[: text.index("[[cases]]")]
        + '[[cases]]\nname = "thetaL-90"\nlanding_angle_deg = -90.0\n'
    )
    sc = tmp_path / "one.toml"
    sc.write_text(one)
    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", str(sc), "--out", str(out)]) == 0
    md = (out / "metrics.md").read_text()
    assert "Where the paper's law does not beat the baseline" in md
    with (out / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["law"] for r in rows] == ["paper", "baseline", "smooth"]
    for name in ("bars_convergence.png", "bars_rmse.png", "bars_effort.png", "bars_energy.png",
                 "radar.png", "trajectories.png", "surfaces.png", "summary.json"):  # fmt: skip
        assert (out / name).stat().st_size > 0
    assert "results:" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[baseline]\nc1 = -1.0\n")
    assert main(["compare", "--scenario", str(sc), "--gains", str(bad), "--out",
                 str(tmp_path / "x")]) == 2  # fmt: skip
