"""Coordinates south of the equator / west of Greenwich on every command line (issue 14).

argparse alone rejects `--origin -33.8688,151.2093,30` ("expected one argument");
`guidance.argv` joins such pairs before parsing, for every parser built on it.
"""

from __future__ import annotations

import argparse
import math

import pytest

from guidance.argv import ArgumentParser, join_negative_values, lat_lon_alt
from guidance.geodesy import parse_lat_lon_alt

# One coordinate per sign combination of (LAT, LON), ALT negative too in one of them.
SIGNS = {
    "north-east": (47.397742, 8.545594, 488.0),
    "south-east": (-33.8688, 151.2093, 30.0),  # Sydney
    "north-west": (40.7128, -74.006, 10.0),  # New York
    "south-west": (-34.6037, -58.3816, -5.0),  # Buenos Aires, ALT below sea level
}


def text(c: tuple[float, float, float]) -> str:
    return ",".join(repr(v) for v in c)


def test_plain_argparse_really_refuses_the_plain_spelling() -> None:
    """The bug: without the join, argparse reads '-33.8...' as an option."""
    p = argparse.ArgumentParser(exit_on_error=False)
    p.add_argument("--origin")
    with pytest.raises(argparse.ArgumentError, match="expected one argument"):
        p.parse_args(["--origin", "-33.8688,151.2093,30"])


@pytest.mark.parametrize("name", SIGNS)
def test_every_sign_combination_parses(name: str) -> None:
    p = ArgumentParser()
    p.add_argument("--origin", type=lat_lon_alt)
    p.add_argument("--flag", action="store_true")
    c = SIGNS[name]
    for argv in (["--origin", text(c)], [f"--origin={text(c)}"], ["--flag", "--origin", text(c)]):
        assert p.parse_args(argv).origin == pytest.approx(c), argv


def test_join_only_touches_an_option_followed_by_a_negative_list() -> None:
    argv = ["sim", "-5", "--rate", "-5", "--origin", "-1e-3,2,3", "--x=-1,2", "--", "--o", "-1,2"]
    assert join_negative_values(argv) == [
        "sim",
        "-5",
        "--rate",
        "-5",
        "--origin=-1e-3,2,3",
        "--x=-1,2",
        "--",
        "--o",
        "-1,2",
    ]
    assert join_negative_values(["--origin", "-.5,2,3"]) == ["--origin=-.5,2,3"]
    assert join_negative_values(["--origin", "--rate", "-h,1"]) == ["--origin", "--rate", "-h,1"]


def test_subparsers_inherit_the_join() -> None:
    p = ArgumentParser()
    sub = p.add_subparsers(dest="cmd")
    sub.add_parser("platform").add_argument("--origin", type=lat_lon_alt)
    assert p.parse_args(["platform", "--origin", "-33.8688,151.2093,30"]).origin == (
        -33.8688,
        151.2093,
        30.0,
    )


@pytest.mark.parametrize(
    ("bad", "rule"),
    [
        ("1,2", "expected LAT,LON,ALT"),
        ("-91,0,0", "|LAT| <= 90"),
        ("0,-180.5,0", "|LON| <= 180"),
        ("nan,0,0", "must be finite"),
        ("0,-inf,0", "must be finite"),
    ],
)
def test_bad_coordinates_name_the_rule(bad: str, rule: str) -> None:
    with pytest.raises(ValueError, match=rule.replace("|", r"\|")):
        parse_lat_lon_alt(bad)
    with pytest.raises(argparse.ArgumentTypeError, match=rule.replace("|", r"\|")):
        lat_lon_alt(bad)


def test_the_limits_themselves_are_accepted() -> None:
    assert parse_lat_lon_alt("-90,-180,0") == (-90.0, -180.0, 0.0)
    assert parse_lat_lon_alt("90,180,-0.0") == (90.0, 180.0, 0.0)
    assert math.copysign(1.0, parse_lat_lon_alt("0,-0.0,0")[1]) == -1.0
