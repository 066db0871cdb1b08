"""Every result names the code that made it: version, git commit, or honestly none."""

from __future__ import annotations

import json
import shutil
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

from bridge import provenance as prov
from bridge.outputs import write_json

ROOT = Path(__file__).resolve().parents[2]


def test_version_is_the_installed_distribution() -> None:
    assert prov.version() == metadata.version("tandem-lift")


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_commit_from_a_checkout_is_head() -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("the tests run outside a git checkout")
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    commit, dirty = prov.git_state(ROOT)
    assert commit == head
    assert isinstance(dirty, bool)


def test_no_checkout_gives_none_not_a_guess(tmp_path: Path) -> None:
    """A wheel's tree has no .git: commit and dirty are None."""
    assert prov.git_state(tmp_path) == (None, None)


def test_a_broken_checkout_gives_none(tmp_path: Path) -> None:
    (tmp_path / ".git").write_text("gitdir: /nonexistent\n")
    assert prov.git_state(tmp_path) == (None, None)


def test_summaries_are_stamped_other_json_is_not(tmp_path: Path) -> None:
    write_json(tmp_path / "summary.json", {"case": "x"})
    write_json(tmp_path / "runs.json", {"case": "x"})
    write_json(tmp_path / "failed.json", [1, 2])
    stamped = json.loads((tmp_path / "summary.json").read_text())
    assert stamped["case"] == "x"
    assert stamped["provenance"] == json.loads(json.dumps(prov.provenance()))
    assert stamped["provenance"]["version"] == prov.version()
    assert "provenance" not in json.loads((tmp_path / "runs.json").read_text())
    assert json.loads((tmp_path / "failed.json").read_text()) == [1, 2]


def test_version_line_names_package_and_version() -> None:
    line = prov.version_line()
    assert line.startswith(f"tandem-lift {prov.version()}")
    commit = prov.provenance()["commit"]
    if commit is not None:
        assert commit[:12] in line


def test_recordings_carry_provenance(tmp_path: Path) -> None:
    import numpy as np
    from rerun.chunk import RrdReader

    from bridge.recorder import Recorder

    path = tmp_path / "engagement.rrd"
    rec = Recorder(path)
    rec.cycle(0.0, {k: np.zeros(3) for k in "ABUP"}, {"S1": 1.0}, {})
    rec.close()
    texts = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/provenance":
            assert chunk.is_static
            texts += chunk.to_record_batch().column("TextDocument:text").to_pylist()
    assert len(texts) == 1
    assert json.loads(texts[0][0]) == json.loads(json.dumps(prov.provenance()))
