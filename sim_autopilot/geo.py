"""Global <-> local conversion: PX4's azimuthal equidistant projection (MapProjection).

A vehicle's LOCAL_POSITION_NED is relative to its own origin (GPS_GLOBAL_ORIGIN);
GLOBAL_POSITION_INT is that local position reprojected through the same origin, so a
client that projects GLOBAL_POSITION_INT through GPS_GLOBAL_ORIGIN gets the local
position back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance import geodesy


@dataclass(frozen=True)
class Origin:
    """A geodetic origin: latitude and longitude in degrees, altitude AMSL in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"origin.{name}: must be finite")
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ValueError("origin.lat_deg: must be in [-89, 89]")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError("origin.lon_deg: must be in [-180, 180]")


# PX4 SITL's default home (Zurich), shared by every instance unless configured.
DEFAULT_ORIGIN = Origin(47.397742, 8.545594, 488.0)


def project(origin: Origin, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(north, east) in metres of (lat, lon) from `origin` (`guidance.geodesy.project`)."""
    return geodesy.project(origin.lat_deg, origin.lon_deg, lat_deg, lon_deg)


def reproject(origin: Origin, north: float, east: float) -> tuple[float, float]:
    """(lat, lon) in degrees of the point (north, east) metres from `origin`."""
    return geodesy.reproject(origin.lat_deg, origin.lon_deg, north, east)
