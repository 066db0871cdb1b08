"""PX4's azimuthal equidistant projection (MapProjection), written once.

Used by the emulator (its GLOBAL_POSITION_INT is its local position reprojected through
its origin) and by the bridge (each vehicle's local frame -> one common frame), so the two
sides cannot drift apart. Degrees in and out, metres north/east.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0  # PX4 CONSTANTS_RADIUS_OF_EARTH


def project(
    lat0_deg: float, lon0_deg: float, lat_deg: float, lon_deg: float
) -> tuple[float, float]:
    """(north, east) in metres of (lat, lon) from the origin (lat0, lon0)."""
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    cos_dlon = math.cos(lon - lon0)
    arg = math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_dlon
    c = math.acos(max(-1.0, min(1.0, arg)))
    k = 1.0 if abs(c) < 1e-12 else c / math.sin(c)
    north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_dlon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east


def reproject(lat0_deg: float, lon0_deg: float, north: float, east: float) -> tuple[float, float]:
    """(lat, lon) in degrees of the point (north, east) metres from the origin."""
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c < 1e-15:
        return lat0_deg, lon0_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon)


def parse_lat_lon_alt(text: str) -> tuple[float, float, float]:
    """`"LAT,LON,ALT"` (degrees, degrees, metres AMSL) -> floats; south and west negative.

    ValueError names the rule: three comma-separated finite numbers, |LAT| <= 90,
    |LON| <= 180.
    """
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{text!r}: expected LAT,LON,ALT") from None
    if not all(map(math.isfinite, (lat, lon, alt))):
        raise ValueError(f"{text!r}: LAT, LON and ALT must be finite")
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise ValueError(f"{text!r}: needs |LAT| <= 90, |LON| <= 180")
    return lat, lon, alt
