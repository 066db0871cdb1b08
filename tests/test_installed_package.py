"""The package stands on its own: a wheel installed into a fresh virtual environment
outside the repository runs `tandem --version`, `tandem sim paper-stationary --no-figures`
and `tandem demo --moving` (both missions) from an empty directory (shipped scenarios, no
repository at hand).

It builds the wheel from this tree, creates a venv in a temporary directory and installs the
wheel with its dependencies through pip (which reuses its cache of already downloaded
packages; CI needs only the package registries). About two minutes.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = (".git", ".venv", "build", "dist", "runs", "*.egg-info", "__pycache__", ".*_cache",
        ".hypothesis", "*.rrd", "*.npz")  # fmt: skip


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (
        f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    )
    return proc.stdout


@pytest.mark.timeout(900)
def test_wheel_in_a_fresh_venv_runs_from_an_empty_directory(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    # build from a copy of the tree: setuptools writes build/ and *.egg-info beside the sources
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*SKIP))
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels),
          str(src)], tmp_path, env, 600)  # fmt: skip
    (wheel,) = wheels.glob("tandem_lift-*.whl")
    venv = tmp_path / "venv"
    # no pip of its own: this environment's pip installs into it (`--python`), saving the
    # bootstrap; the new venv still sees nothing but the standard library and the wheel's deps
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, env, 300)
    py, tandem = venv / "bin" / "python", venv / "bin" / "tandem"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet", "--no-compile",
          "--disable-pip-version-check", str(wheel)], tmp_path, env, 900)  # fmt: skip
    empty = tmp_path / "empty"
    empty.mkdir()
    # the installed code is the wheel's, not this tree
    where = _run([str(py), "-c", "import guidance, tandem_scenarios; print(guidance.__file__); "
                  "print(tandem_scenarios.__file__)"], empty, env, 120)  # fmt: skip
    assert str(ROOT) not in where and str(venv) in where
    version = _run([str(tandem), "--version"], empty, env, 120).strip()
    assert version.startswith("tandem-lift ")
    _run([str(tandem), "sim", "paper-stationary", "--no-figures", "--out", "sim"], empty, env,
         300)  # fmt: skip
    cases = json.loads((empty / "sim" / "summary.json").read_text())["cases"]
    assert [c["case"] for c in cases] == ["thetaL-45", "thetaL-90", "thetaL-135", "thetaL-180"]
    assert all(c["landed"] and c["soft"] for c in cases)
    prov = json.loads((empty / "sim" / "thetaL-90" / "summary.json").read_text())["provenance"]
    assert prov["version"] == version.split()[1]
    assert prov["commit"] is None  # a wheel has no checkout
    out = _run([str(tandem), "demo", "--moving", "--out", "demo"], empty, env, 600)
    assert "ALL DELIVERED" in out
    missions = {
        p.parent.name: json.loads(p.read_text()) for p in (empty / "demo").glob("*/summary.json")
    }
    assert sorted(missions) == ["M1", "thetaL-90"]
    assert all(m["delivered"] for m in missions.values())
    assert sorted(p.name for p in empty.iterdir()) == ["demo", "sim"]  # nothing else written
