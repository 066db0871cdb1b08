"""The landing platform's maneuver model (docs/parameters.md) and its RK4 propagation.

A maneuver is a constant (lateral, longitudinal) acceleration in the platform's own frame:
longitudinal along its velocity, lateral perpendicular to it, positive to the left in the
paper's X-Y drawing (counter-clockwise: it increases the heading psi_p; with X = North,
Y = East this is a positive NED yaw rate). The speed is capped (a longitudinal
acceleration stops acting at the cap); without a cap a constant longitudinal acceleration
outruns U (M2 and M4 then never land).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class Maneuver:
    """Platform acceleration in its own frame, m/s^2, and its speed cap, m/s."""

    lateral: float = 0.0
    longitudinal: float = 0.0
    speed_cap: float = 20.0

    def __post_init__(self) -> None:
        for name in ("lateral", "longitudinal"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name}: must be finite (got {v!r})")
        if not (self.speed_cap > 0.0):  # inf allowed: no cap
            raise ValueError(f"speed_cap: must be > 0 (got {self.speed_cap!r})")

    @property
    def magnitude(self) -> float:
        """|a_p|: the bound used for a_pr_max and a_ptheta_max (docs/parameters.md)."""
        return math.hypot(self.lateral, self.longitudinal)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class ManeuverBatch(NamedTuple):
    """Maneuvers of a batch of runs: arrays of shape (N,)."""

    lateral: np.ndarray
    longitudinal: np.ndarray
    speed_cap: np.ndarray

    @classmethod
    def of(cls, maneuvers: list[Maneuver]) -> ManeuverBatch:
        return cls(
            np.array([m.lateral for m in maneuvers]),
            np.array([m.longitudinal for m in maneuvers]),
            np.array([m.speed_cap for m in maneuvers]),
        )

    def take(self, keep: np.ndarray) -> ManeuverBatch:
        return ManeuverBatch(self.lateral[keep], self.longitudinal[keep], self.speed_cap[keep])


def acceleration(
    vx: np.ndarray, vy: np.ndarray, m: Maneuver | ManeuverBatch
) -> tuple[np.ndarray, np.ndarray]:
    """(a_pX, a_pY) of the maneuver at velocity (vx, vy); zero while at rest."""
    speed = np.hypot(vx, vy)
    moving = speed > 1e-9
    inv = np.where(moving, 1.0 / np.maximum(speed, 1e-300), 0.0)
    tx, ty = vx * inv, vy * inv
    lon = np.where((speed >= m.speed_cap) & (m.longitudinal > 0.0), 0.0, m.longitudinal)
    lat = np.where(moving, m.lateral, 0.0)
    return lon * tx - lat * ty, lon * ty + lat * tx


def acceleration_one(vx: float, vy: float, m: Maneuver) -> tuple[float, float]:
    """`acceleration` for one platform in plain floats (the bridge predicts one deck per
    cycle: numpy's per-call cost on scalars was 40x the arithmetic)."""
    speed = math.hypot(vx, vy)
    if not speed > 1e-9:
        return 0.0, 0.0
    tx, ty = vx / speed, vy / speed
    lon = 0.0 if (speed >= m.speed_cap and m.longitudinal > 0.0) else m.longitudinal
    lat = m.lateral
    return lon * tx - lat * ty, lon * ty + lat * tx


def rk4_step_one(
    px: float, py: float, vx: float, vy: float, m: Maneuver, dt: float
) -> tuple[float, float, float, float]:
    """`rk4_step` for one platform in plain floats (equal to it: tests/guidance)."""
    if not (m.lateral or m.longitudinal):
        return px + vx * dt, py + vy * dt, vx, vy
    h = 0.5 * dt
    a1x, a1y = acceleration_one(vx, vy, m)
    v2x, v2y = vx + h * a1x, vy + h * a1y
    a2x, a2y = acceleration_one(v2x, v2y, m)
    v3x, v3y = vx + h * a2x, vy + h * a2y
    a3x, a3y = acceleration_one(v3x, v3y, m)
    v4x, v4y = vx + dt * a3x, vy + dt * a3y
    a4x, a4y = acceleration_one(v4x, v4y, m)
    k = dt / 6.0
    return (
        px + k * (vx + 2.0 * v2x + 2.0 * v3x + v4x),
        py + k * (vy + 2.0 * v2y + 2.0 * v3y + v4y),
        vx + k * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
        vy + k * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
    )


def rk4_step(
    px: np.ndarray,
    py: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    m: Maneuver | ManeuverBatch,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One classical Runge-Kutta step of p_dot = v, v_dot = a(v)."""
    if not (np.any(m.lateral) or np.any(m.longitudinal)):
        return px + vx * dt, py + vy * dt, vx, vy
    a1x, a1y = acceleration(vx, vy, m)
    v2x, v2y = vx + 0.5 * dt * a1x, vy + 0.5 * dt * a1y
    a2x, a2y = acceleration(v2x, v2y, m)
    v3x, v3y = vx + 0.5 * dt * a2x, vy + 0.5 * dt * a2y
    a3x, a3y = acceleration(v3x, v3y, m)
    v4x, v4y = vx + dt * a3x, vy + dt * a3y
    a4x, a4y = acceleration(v4x, v4y, m)
    px1 = px + dt / 6.0 * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
    py1 = py + dt / 6.0 * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
    vx1 = vx + dt / 6.0 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
    vy1 = vy + dt / 6.0 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
    return px1, py1, vx1, vy1
