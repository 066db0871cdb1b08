"""PX4's map projection: round trip and known distances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.geodesy import EARTH_RADIUS_M, project, reproject


def test_one_degree_of_latitude_is_r_pi_over_180() -> None:
    north, east = project(47.0, 8.0, 48.0, 8.0)
    assert north == pytest.approx(EARTH_RADIUS_M * math.pi / 180.0, rel=1e-12)
    assert east == pytest.approx(0.0, abs=1e-9)


def test_round_trip_and_origin() -> None:
    rng = np.random.default_rng(3)
    for _ in range(500):
        lat0, lon0 = rng.uniform(-80, 80), rng.uniform(-180, 180)
        n, e = rng.uniform(-5000, 5000, 2)
        lat, lon = reproject(lat0, lon0, n, e)
        n2, e2 = project(lat0, lon0, lat, lon)
        assert n2 == pytest.approx(n, abs=1e-6)
        assert e2 == pytest.approx(e, abs=1e-6)
    assert project(47.0, 8.0, 47.0, 8.0) == (0.0, 0.0)
    assert reproject(47.0, 8.0, 0.0, 0.0) == (47.0, 8.0)
    # equidistant: the distance from the origin is the great-circle distance
    lat, lon = reproject(10.0, 20.0, 3000.0, 4000.0)
    d = EARTH_RADIUS_M * math.acos(
        math.sin(math.radians(10.0)) * math.sin(math.radians(lat))
        + math.cos(math.radians(10.0))
        * math.cos(math.radians(lat))
        * math.cos(math.radians(lon - 20.0))
    )
    assert d == pytest.approx(5000.0, abs=1e-3)
