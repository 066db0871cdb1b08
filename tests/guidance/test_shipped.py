"""Shipped scenario files are found by name from anywhere; paths still win."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from guidance import shipped
from guidance.scenarios import ScenarioError, load_scenario
from studies.montecarlo import load_montecarlo_spec

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = {p.stem for p in (ROOT / "scenarios").glob("*.toml")}


def test_every_file_in_scenarios_is_shipped() -> None:
    assert set(shipped.names()) == SHIPPED
    for name in SHIPPED:
        found = shipped.shipped(name)
        assert found is not None
        assert found.read_bytes() == (ROOT / "scenarios" / f"{name}.toml").read_bytes()


@pytest.mark.parametrize("arg", ["paper-stationary", "paper-stationary.toml",
                                 "scenarios/paper-stationary.toml"])  # fmt: skip
def test_names_resolve_from_any_directory(arg: str, tmp_path: Path) -> None:
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        sc = load_scenario(arg)
    finally:
        os.chdir(cwd)
    assert sc.name == "paper-stationary"
    assert [c.name for c in sc.cases] == ["thetaL-45", "thetaL-90", "thetaL-135", "thetaL-180"]


def test_an_existing_path_wins_over_a_shipped_name(tmp_path: Path) -> None:
    text = (ROOT / "scenarios" / "paper-stationary.toml").read_text()
    own = tmp_path / "paper-stationary"
    own.write_text(text.replace('name = "paper-stationary"', 'name = "mine"'))
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert load_scenario("paper-stationary").name == "mine"
    finally:
        os.chdir(cwd)


@pytest.mark.parametrize("arg", ["nope", "../paper-stationary", "/abs/paper-stationary.toml",
                                 "other/paper-stationary.toml", ".toml", ""])  # fmt: skip
def test_what_is_neither_is_not_guessed(arg: str, tmp_path: Path) -> None:
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert shipped.resolve(arg) == Path(arg)
        with pytest.raises(ScenarioError, match="cannot read"):
            load_scenario(arg or "missing")
    finally:
        os.chdir(cwd)


def test_the_error_for_an_unknown_name_points_at_the_list(tmp_path: Path) -> None:
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with pytest.raises(ScenarioError, match="tandem scenarios` lists them"):
            load_scenario("paper-stationery")
    finally:
        os.chdir(cwd)


def test_a_montecarlo_study_by_name_finds_its_base_scenario(tmp_path: Path) -> None:
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        spec = load_montecarlo_spec("montecarlo-case2")
    finally:
        os.chdir(cwd)
    assert spec.name == "montecarlo-case2"
    assert spec.runs == 500
