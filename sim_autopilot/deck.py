"""The landing deck under the emulated vehicles: a platform that carries what stands on it.

Without a deck the emulator's ground stands still everywhere, as PX4 SIH's does. Over a
moving platform that is wrong in a way that matters to the terminal phase: the first
vehicle to touch down stops dead while the platform and the other vehicle go on at the
platform's speed (in a tolerance sweep this turned a good M1 touchdown into a link error
and then a stretched link). A real deck, a truck bed or a ship's pad, carries a vehicle
standing on it. `Deck` is that deck: the platform's latest motion (fed from its messages
by `sim_autopilot.deck_feed`), extrapolated to the world's time, and the horizontal
velocity of the ground at a point: the deck's within its footprint, zero elsewhere.

Pure state and arithmetic (no sockets, no clocks); one lock, since the feed writes from
Zenoh's thread while the emulator steps.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

DECK_RADIUS_M = 2.5  # footprint: a 2 m link lands its vehicles 1 m either side of U
ACCEL_HORIZON_S = 0.2  # the acceleration term is extrapolated this far at most
# what a deck can do (a truck, a ship): a message beyond it is a broken message (the
# publisher's fault injection sends such), not a motion the deck made, and is not taken
MAX_SPEED_MPS = 60.0
MAX_ACCEL_MPS2 = 20.0
MAX_AHEAD_S = 1.0  # stamped further ahead of the world's time than this: not taken


@dataclass(frozen=True)
class DeckFix:
    """The deck's motion at world time t_s: centre, velocity, acceleration (north, east)."""

    centre: tuple[float, float]
    vel: tuple[float, float]
    acc: tuple[float, float]
    t_s: float


class Deck:
    """The platform's deck: where it is at a time, and the ground velocity it gives."""

    def __init__(self, radius_m: float = DECK_RADIUS_M) -> None:
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise ValueError(f"radius_m: must be a finite number > 0 (got {radius_m!r})")
        self.radius_m = radius_m
        self._fix: DeckFix | None = None
        self._lock = threading.Lock()

    def update(self, fix: DeckFix, now_s: float) -> str | None:
        """Take a fix at world time now_s; why it was not taken (None when it was):
        non-finite, beyond what a deck does, stamped ahead of the world, older than held."""
        values = (*fix.centre, *fix.vel, *fix.acc, fix.t_s)
        if not all(math.isfinite(x) for x in values):
            return "non-finite"
        if math.hypot(*fix.vel) > MAX_SPEED_MPS or math.hypot(*fix.acc) > MAX_ACCEL_MPS2:
            return "beyond a deck's motion"
        if fix.t_s > now_s + MAX_AHEAD_S:
            return "stamped ahead of the world's time"
        with self._lock:
            if self._fix is not None and fix.t_s < self._fix.t_s:
                return "older than the fix held"
            self._fix = fix
        return None

    @property
    def fix(self) -> DeckFix | None:
        with self._lock:
            return self._fix

    def motion(self, t_s: float) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """(centre, velocity) at world time t_s, from the newest fix (None before one):
        constant acceleration up to ACCEL_HORIZON_S past the fix, constant velocity on."""
        f = self.fix
        if f is None:
            return None
        tau = t_s - f.t_s
        ta = min(max(tau, -ACCEL_HORIZON_S), ACCEL_HORIZON_S)
        vel = (f.vel[0] + f.acc[0] * ta, f.vel[1] + f.acc[1] * ta)
        centre = tuple(
            f.centre[k] + f.vel[k] * tau + f.acc[k] * ta * (tau - 0.5 * ta) for k in range(2)
        )
        return (centre[0], centre[1]), vel

    def ground_velocity(self, north: float, east: float, t_s: float) -> tuple[float, float]:
        """Horizontal velocity of the ground at (north, east) at t_s: the deck's within
        radius_m of its centre, zero elsewhere (and before the first fix)."""
        m = self.motion(t_s)
        if m is None:
            return 0.0, 0.0
        (cn, ce), vel = m
        if math.hypot(north - cn, east - ce) > self.radius_m:
            return 0.0, 0.0
        return vel
