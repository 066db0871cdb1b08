"""Fixtures for tests against real PX4 v1.16 SITL (SIH): two vehicles and their ground truth.

Where PX4 is: the environment variable TANDEM_PX4_SITL (a px4-sitl directory, a
`make px4_sitl` build directory or a PX4-Autopilot checkout), else ../shared/px4-sitl from
the repository root. Without either, every test here skips with one line saying so.

Instances: TANDEM_PX4_INSTANCE_BASE (default 0) is the first PX4 instance number; the
fixtures use it and the next one (ports 14540+N / 14580+N offboard, 18570+N GCS), so two
users on one machine pick different bases. Every test here is marked `px4`
(`pytest -m "not px4"` leaves them out).

Fixtures:
  px4_install  -> Px4Install (session; skips when absent)
  px4_instances -> (base, base + 1)
  px4_factory  -> make(offsets, params=None, speed_factor=None) starts Px4Sitl vehicles at
                  NED offsets about DEFAULT_ORIGIN, waits until ready, and stops them at
                  teardown whatever happened
  px4_pair     -> a ready Px4Sitl of two vehicles 2 m apart east (the scenarios' default)
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.px4_sitl import Px4Install, Px4Sitl, locate_install, place_formation

REPO = Path(__file__).resolve().parents[2]
READY_TIMEOUT_S = 60.0


def px4_location() -> Path | None:
    env = os.environ.get("TANDEM_PX4_SITL")
    if env:
        return Path(env)
    default = REPO.parent / "shared" / "px4-sitl"
    return default if default.exists() else None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in Path(item.fspath).parents:
            item.add_marker(pytest.mark.px4)


@pytest.fixture(scope="session")
def px4_install() -> Px4Install:
    where = px4_location()
    if where is None:
        pytest.skip(
            "no PX4 SITL: set TANDEM_PX4_SITL to a px4-sitl dir or a `make px4_sitl` build "
            "(PX4-Autopilot/build/px4_sitl_default)"
        )
    try:
        return locate_install(where)
    except FileNotFoundError as exc:
        pytest.skip(f"no PX4 SITL usable at {where} ({exc}); set TANDEM_PX4_SITL")


@pytest.fixture(scope="session")
def px4_instances() -> tuple[int, int]:
    raw = os.environ.get("TANDEM_PX4_INSTANCE_BASE", "0")
    if not raw.isdigit() or int(raw) > 8:
        raise pytest.UsageError(f"TANDEM_PX4_INSTANCE_BASE: {raw!r} must be an integer in 0..8")
    base = int(raw)
    return base, base + 1


@pytest.fixture
def px4_factory(
    px4_install: Px4Install, px4_instances: tuple[int, int], tmp_path: Path
) -> Iterator[Callable[..., Px4Sitl]]:
    started: list[Px4Sitl] = []

    def make(
        offsets: Sequence[Sequence[float]],
        params: dict[str, float] | None = None,
        speed_factor: float | None = None,
    ) -> Px4Sitl:
        homes = place_formation(DEFAULT_ORIGIN, offsets)
        sitl = Px4Sitl(
            px4_install,
            homes,
            instances=px4_instances[: len(homes)],
            params=params,
            speed_factor=speed_factor,
            run_root=tmp_path / "px4-run",
        )
        started.append(sitl)
        sitl.start()
        sitl.wait_ready(READY_TIMEOUT_S)
        return sitl

    yield make
    for sitl in started:
        sitl.stop()


@pytest.fixture
def px4_pair(px4_factory: Callable[..., Px4Sitl]) -> Px4Sitl:
    return px4_factory([(0.0, 0.0), (0.0, 2.0)])
