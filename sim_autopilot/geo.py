"""Global <-> local conversion: PX4's azimuthal equidistant projection (MapProjection).

A vehicle's LOCAL_POSITION_NED is relative to its own origin (GPS_GLOBAL_ORIGIN);
GLOBAL_POSITION_INT is that local position reprojected through the same origin, so a
client that projects GLOBAL_POSITION_INT through GPS_GLOBAL_ORIGIN gets the local
position back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6371000.0  # PX4 CONSTANTS_RADIUS_OF_EARTH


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
    """North, east [m] of (lat, lon) from the origin."""
    lat0 = math.radians(origin.lat_deg)
    lon0 = math.radians(origin.lon_deg)
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    cos_d_lon = math.cos(lon - lon0)
    arg = math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_d_lon
    arg = max(-1.0, min(1.0, arg))
    c = math.acos(arg)
    k = 1.0 if abs(c) < 1e-12 else c / math.sin(c)
    north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_d_lon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east


def reproject(origin: Origin, north: float, east: float) -> tuple[float, float]:
    """Latitude, longitude [deg] of the point north, east [m] from the origin."""
    lat0 = math.radians(origin.lat_deg)
    lon0 = math.radians(origin.lon_deg)
    x = north / EARTH_RADIUS_M
    y = east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c < 1e-15:
        return origin.lat_deg, origin.lon_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon)
