"""A WGS84 point as MAVLink's global fields carry it (GPS_GLOBAL_ORIGIN, HOME_POSITION) and
as the platform record states its origin: validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Geodetic:
    """A WGS84 point: latitude, longitude in degrees, altitude AMSL in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite (got {getattr(self, name)!r})")
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"lat_deg: must be in (-90, 90) (got {self.lat_deg})")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg: must be in [-180, 180] (got {self.lon_deg})")

    @classmethod
    def from_mavlink(cls, lat_e7: int, lon_e7: int, alt_mm: int) -> Geodetic:
        """From the integer fields of GPS_GLOBAL_ORIGIN / HOME_POSITION."""
        return cls(lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)
