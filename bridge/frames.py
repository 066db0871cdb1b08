"""Frames: each vehicle's local NED -> one common NED frame -> the paper's X-Y plane.

Written once, used everywhere (docs/conventions.md):

- The paper frame is the horizontal plane of the common NED frame with **X = North,
  Y = East**; the paper's counter-clockwise angles are NED yaw angles. Altitude is kept
  apart (the paper is planar): `down` stays in NED.
- Every vehicle reports LOCAL_POSITION_NED relative to its *own* origin
  (GPS_GLOBAL_ORIGIN). The common frame is a chosen geodetic origin (by default vehicle
  A's); a vehicle's local position goes through WGS84 (PX4's azimuthal equidistant
  projection, as `MapProjection` does) into the common frame, and back for setpoints.
  Origins are never assumed to coincide.
- Velocities and accelerations are translated unchanged: the meridian convergence between
  origins a few km apart rotates them by < 1e-4 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance import geodesy
from mavwire.geodetic import Geodetic


def project(origin: Geodetic, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(north, east) in metres of (lat, lon) from `origin` (`guidance.geodesy.project`)."""
    return geodesy.project(origin.lat_deg, origin.lon_deg, lat_deg, lon_deg)


def reproject(origin: Geodetic, north: float, east: float) -> tuple[float, float]:
    """(lat, lon) in degrees of the point (north, east) metres from `origin`."""
    return geodesy.reproject(origin.lat_deg, origin.lon_deg, north, east)


@dataclass(frozen=True)
class CommonFrame:
    """The one NED frame the bridge works in, anchored at a geodetic origin."""

    origin: Geodetic

    def from_local(self, local_origin: Geodetic, ned: np.ndarray) -> np.ndarray:
        """A position in a frame anchored at `local_origin` -> this frame (3-vector)."""
        n, e, d = (float(x) for x in ned)
        if local_origin == self.origin:
            return np.array([n, e, d])
        lat, lon = reproject(local_origin, n, e)
        n1, e1 = project(self.origin, lat, lon)
        return np.array([n1, e1, d + (self.origin.alt_m - local_origin.alt_m)])

    def to_local(self, local_origin: Geodetic, ned: np.ndarray) -> np.ndarray:
        """A position in this frame -> the frame anchored at `local_origin` (3-vector)."""
        return CommonFrame(local_origin).from_local(self.origin, ned)

    def down_to_local(self, local_origin: Geodetic, down: float) -> float:
        """A down in this frame -> the frame anchored at `local_origin` (`to_local`'s
        third component: the origins' altitude difference, whatever the horizontal)."""
        return float(down) + (local_origin.alt_m - self.origin.alt_m)

    def down_from_local(self, local_origin: Geodetic, down: float) -> float:
        """A down in the frame anchored at `local_origin` -> this frame (`from_local`'s
        third component, without the horizontal reprojection)."""
        return float(down) + (self.origin.alt_m - local_origin.alt_m)

    def down_of(self, alt_m: float) -> float:
        """An altitude (m, as the origins') as a down in this frame (`from_global`'s third
        component)."""
        return self.origin.alt_m - float(alt_m)

    def from_global(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """A WGS84 point -> this frame (3-vector)."""
        n, e = project(self.origin, lat_deg, lon_deg)
        return np.array([n, e, self.origin.alt_m - alt_m])


def origin_from_home(home: Geodetic, home_local: np.ndarray) -> Geodetic:
    """The local origin implied by HOME_POSITION's global point and its local (x, y, z)."""
    lat, lon = reproject(home, -float(home_local[0]), -float(home_local[1]))
    return Geodetic(lat, lon, home.alt_m + float(home_local[2]))


def ned_to_paper(v_ned: np.ndarray) -> np.ndarray:
    """The horizontal part of an NED vector as a paper-frame 2-vector (X = N, Y = E)."""
    return np.array(v_ned[:2], dtype=float)


def paper_to_ned(v_xy: np.ndarray, down: float = 0.0) -> np.ndarray:
    """A paper-frame 2-vector as an NED 3-vector with the given down component."""
    return np.array([float(v_xy[0]), float(v_xy[1]), float(down)])
