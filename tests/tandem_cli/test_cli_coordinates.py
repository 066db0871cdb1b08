"""Every coordinate option of the `tandem` CLI (and `python -m sim_autopilot`) takes
southern latitudes and western longitudes written the plain way (issue 14)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_autopilot.__main__ import build_parser as emulator_parser
from sim_autopilot.cli import build_config
from tandem_cli.cli import build_parser
from tandem_cli.cmd_platform import build_profile

ROOT = Path(__file__).resolve().parents[2]
PX4_MANEUVERING = str(ROOT / "scenarios" / "px4-maneuvering.toml")

SIGNS = {
    "north-east": (47.397742, 8.545594, 488.0),
    "south-east": (-33.8688, 151.2093, 30.0),  # Sydney
    "north-west": (40.7128, -74.006, 10.0),  # New York
    "south-west": (-34.6037, -58.3816, -5.0),  # Buenos Aires
}
IDS = list(SIGNS)


def text(c: tuple[float, float, float]) -> str:
    return ",".join(repr(v) for v in c)


@pytest.mark.parametrize("name", IDS)
def test_platform_origin(name: str) -> None:
    """The issue's Sydney command, and the other three sign combinations."""
    c = SIGNS[name]
    args = build_parser().parse_args(
        ["platform", "--scenario", PX4_MANEUVERING, "--case", "M2", "--origin", text(c)]
    )
    origin = build_profile(args).origin
    assert (origin.lat_deg, origin.lon_deg, origin.alt_m) == pytest.approx(c)


@pytest.mark.parametrize("name", IDS)
@pytest.mark.parametrize("parser", [build_parser, emulator_parser], ids=["tandem", "module"])
def test_emulate_origin_and_vehicle_origin(name: str, parser) -> None:
    c = SIGNS[name]
    other = SIGNS[IDS[(IDS.index(name) + 1) % len(IDS)]]
    argv = ["--origin", text(c), "--vehicle-origin", f"1:{text(other)}"]
    args = parser().parse_args(["emulate", *argv] if parser is build_parser else argv)
    cfg = build_config(args)
    got = [(o.lat_deg, o.lon_deg, o.alt_m) for o in (cfg.origin, cfg.vehicles[1].origin)]
    assert got[0] == pytest.approx(c)
    assert got[1] == pytest.approx(other)
    assert cfg.vehicles[0].origin in (None, cfg.origin)


def test_bad_vehicle_origin_names_the_option_and_rule() -> None:
    args = build_parser().parse_args(["emulate", "--vehicle-origin", "1:-95,0,0"])
    with pytest.raises(ValueError, match=r"--vehicle-origin '1:-95,0,0'.*\|LAT\| <= 90"):
        build_config(args)
