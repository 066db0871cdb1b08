"""Shared runs of the paper's scenarios (simulated once per test session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from guidance.scenarios import Scenario, load_scenario
from guidance.sim import SimResult, simulate_batch

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def stationary() -> Scenario:
    return load_scenario(ROOT / "scenarios" / "paper-stationary.toml")


@pytest.fixture(scope="session")
def maneuvering() -> Scenario:
    return load_scenario(ROOT / "scenarios" / "paper-maneuvering.toml")


@pytest.fixture(scope="session")
def runs(stationary: Scenario, maneuvering: Scenario) -> dict[tuple[str, str], list[SimResult]]:
    """{(kind, law): results} for the four landing angles and M1-M5, both laws."""
    out = {}
    for law in ("paper", "smooth"):
        for kind, sc in (("stationary", stationary), ("maneuvering", maneuvering)):
            out[(kind, law)] = simulate_batch([c.with_law(law) for c in sc.cases], record=True)
    return out
