"""`tandem scenarios`: lists every shipped file, copies one out, never overwrites silently."""

from __future__ import annotations

from pathlib import Path

from guidance import shipped
from guidance.scenarios import load_scenario
from studies.montecarlo import load_montecarlo_spec
from tandem_cli.cli import main


def test_lists_every_shipped_file(capsys) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in shipped.names():
        assert f"  {name} " in out
    assert "scenario (stationary, 4 cases)" in out
    assert "montecarlo" in out


def test_copy_writes_a_file_that_loads_and_refuses_to_overwrite(tmp_path: Path, capsys) -> None:
    dest = tmp_path / "mine.toml"
    assert main(["scenarios", "--copy", "paper-maneuvering", "--to", str(dest)]) == 0
    assert dest.read_bytes() == (shipped.folder() / "paper-maneuvering.toml").read_bytes()
    assert [c.name for c in load_scenario(dest).cases] == ["M1", "M2", "M3", "M4", "M5"]
    dest.write_text("# edited\n")
    assert main(["scenarios", "--copy", "paper-maneuvering", "--to", str(dest)]) == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert dest.read_text() == "# edited\n"
    assert main(["scenarios", "--copy", "paper-maneuvering", "--to", str(dest), "--force"]) == 0
    assert dest.read_bytes() == (shipped.folder() / "paper-maneuvering.toml").read_bytes()


def test_a_copied_study_brings_its_base_scenario(tmp_path: Path) -> None:
    assert main(["scenarios", "--copy", "montecarlo-case1", "--to", str(tmp_path)]) == 0
    assert (tmp_path / "montecarlo-case1.toml").is_file()
    assert (tmp_path / "paper-stationary.toml").is_file()
    spec = load_montecarlo_spec(tmp_path / "montecarlo-case1.toml")
    assert spec.runs == 500


def test_unknown_name_and_stray_options_exit_2(capsys) -> None:
    assert main(["scenarios", "--copy", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--copy nope: not a shipped file" in err and "paper-stationary" in err
    assert main(["scenarios", "--force"]) == 2
    assert "need --copy NAME" in capsys.readouterr().err


def test_version_flag(capsys) -> None:
    from bridge.provenance import version_line

    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert capsys.readouterr().out.strip() == version_line()
