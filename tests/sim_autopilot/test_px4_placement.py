"""Placing PX4 SIH homes on float32-representable coordinates (no PX4 needed)."""

from __future__ import annotations

import math

import pytest

from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.px4_sitl import float32, locate_install, place_formation


def test_placement_is_representable_and_nearest() -> None:
    """Each home is a float32 value within half a float32 step of the requested point."""
    homes = place_formation(DEFAULT_ORIGIN, [(0.0, 0.0), (1.5, 1.5), (-3.0, 7.25, -1.0)])
    lat_step_m = 2.0**-18 * math.pi / 180 * 6371000.0  # float32 ulp in [32, 64) deg
    lon_step_m = 2.0**-20 * math.pi / 180 * 6371000.0 * math.cos(math.radians(47.4))
    for h in homes:
        assert float32(h.lat_deg) == h.lat_deg and float32(h.lon_deg) == h.lon_deg
        assert abs(h.ned[0] - h.requested[0]) <= 0.5 * lat_step_m + 1e-6
        assert abs(h.ned[1] - h.requested[1]) <= 0.5 * lon_step_m + 1e-6
        assert abs(h.ned[2] - h.requested[2]) < 1e-4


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
