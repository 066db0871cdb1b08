"""Placing PX4 SIH homes on float32-representable coordinates (no PX4 needed)."""

from __future__ import annotations

import math

import pytest

from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.px4_sitl import float32, locate_install, place_formation


def test_placement_is_representable_and_keeps_the_formation() -> None:
    """Homes are float32 values; the first within half a float32 step of its request, every
    other one's offset from the first within half a step of the requested offset."""
    req = [(49.181, -86.029, 0.0), (50.819, -87.176, 0.0), (1.5, 1.5, 0.0), (-3.0, 7.25, -1.0)]
    homes = place_formation(DEFAULT_ORIGIN, req)
    lat_step_m = 2.0**-18 * math.pi / 180 * 6371000.0  # float32 ulp in [32, 64) deg
    lon_step_m = 2.0**-20 * math.pi / 180 * 6371000.0 * math.cos(math.radians(47.4))
    tol = (0.5 * lat_step_m + 1e-6, 0.5 * lon_step_m + 1e-6, 1e-4)
    h0 = homes[0]
    for h, r in zip(homes, req, strict=True):
        assert float32(h.lat_deg) == h.lat_deg and float32(h.lon_deg) == h.lon_deg
        assert h.requested == r
        for k in range(3):
            assert abs((h.ned[k] - h0.ned[k]) - (r[k] - req[0][k])) <= tol[k]
    for k in range(3):
        assert abs(h0.ned[k] - req[0][k]) <= tol[k]
    # rounding each home on its own would have shortened this 2 m link by 0.29 m
    link = math.dist(homes[0].ned[:2], homes[1].ned[:2])
    assert abs(link - math.dist(req[0][:2], req[1][:2])) < 0.06


def test_placement_refuses_bad_offsets() -> None:
    with pytest.raises(ValueError, match=r"offsets\[1\]"):
        place_formation(DEFAULT_ORIGIN, [(0.0, 0.0), (1.0,)])
    with pytest.raises(ValueError, match=r"home\.east"):
        place_formation(DEFAULT_ORIGIN, [(0.0, math.nan)])


def test_locate_install_names_what_is_missing(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="make px4_sitl"):
        locate_install(tmp_path)
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "px4").write_text("")
    (tmp_path / "etc" / "init.d-posix").mkdir(parents=True)
    assert locate_install(tmp_path).kind == "build"
