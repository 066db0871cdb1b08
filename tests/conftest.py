"""Shared runs of the paper's scenarios (simulated once per test session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from guidance.scenarios import Scenario, load_scenario
from guidance.sim import SimResult, simulate_batch

ROOT = Path(__file__).resolve().parents[1]
PX4_DIR = ROOT / "tests" / "px4"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Scheduling for `make test`'s two workers (pytest-xdist, `--dist loadgroup`): each
    module is one group, so its module fixtures are built once; every PX4 flight is in
    one group, since the flights share the PX4 instances. The PX4 flights come first: they
    are the longest group and mostly wait on real time while the other worker computes."""
    for item in items:
        px4 = PX4_DIR in Path(item.path).parents
        item.add_marker(pytest.mark.xdist_group("px4" if px4 else item.nodeid.split("::")[0]))
    items.sort(key=lambda item: PX4_DIR not in Path(item.path).parents)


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
