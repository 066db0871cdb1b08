"""Actuator limits (docs/limits.md; the paper's cited scheme is unavailable).

Each UAV's per-axis limit ``a_max`` is split over the three terms of eqn:compamab with the
paper's fractions ``k_M, k_alpha, k_omega``, lever ``ell = max(sigma, 1 - sigma) L``:

    |a_U| <= k_M a_max (norm),  |alpha| <= k_alpha a_max / ell,
    |omega| <= sqrt(k_omega a_max / ell),  |v_U| <= v_max - omega_max ell,

so that no UAV exceeds ``a_max`` per axis or ``v_max`` and the link is never asked to
stretch. a_U is brought inside its limit in the LOS frame by a named, swappable scheme
(`SCHEMES`); the default is radial priority.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from guidance.xp import ops


@dataclass(frozen=True)
class Limits:
    """Per-vehicle limits and the fractions that split them (docs/limits.md)."""

    v_max: float = 25.0  # m/s, per vehicle (norm)
    a_max: float = 25.0  # m/s^2, per vehicle per axis
    k_M: float = 0.8
    k_alpha: float = 0.15
    k_omega: float = 0.045

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "k_M", "k_alpha", "k_omega"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{name}: must be a finite number (got {v!r})")
            if v <= 0.0:
                raise ValueError(f"{name}: must be > 0 (got {v!r})")
        total = self.k_M + self.k_alpha + self.k_omega
        if total > 1.0:
            raise ValueError(f"k_M + k_alpha + k_omega: must be <= 1 (got {total:.4g})")

    def envelope(self, L: float, sigma: float) -> Envelope:
        """The limits on U and the link for a link of length L with U at sigma."""
        ell = max(sigma, 1.0 - sigma) * L
        omega_max = math.sqrt(self.k_omega * self.a_max / ell)
        v_u_max = self.v_max - omega_max * ell
        if v_u_max <= 0.0:
            raise ValueError(
                f"v_max: must exceed omega_max ell = {omega_max * ell:.4g} m/s (got {self.v_max})"
            )
        return Envelope(
            a_u_max=self.k_M * self.a_max,
            alpha_max=self.k_alpha * self.a_max / ell,
            omega_max=omega_max,
            v_u_max=v_u_max,
            ell=ell,
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Envelope:
    """Derived limits of U and the link (see `Limits.envelope`)."""

    a_u_max: float  # m/s^2, norm of U's acceleration
    alpha_max: float  # rad/s^2
    omega_max: float  # rad/s
    v_u_max: float  # m/s
    ell: float  # m, the longer lever arm

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


AccelScheme = Callable[
    [np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
]


def radial_priority(
    a_r: np.ndarray, a_t: np.ndarray, a_limit: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Clip a_ur to +-a_limit, then a_utheta to the remaining norm (docs/limits.md).

    Returns (a_r, a_theta, radial_active, tangential_active).
    """
    xp = ops(a_r, a_t)
    a_r, a_t = xp.asfloat(a_r), xp.asfloat(a_t)
    r_lim = xp.clip(a_r, -a_limit, a_limit)
    room = xp.sqrt(xp.maximum(a_limit * a_limit - r_lim * r_lim, 0.0))
    t_lim = xp.clip(a_t, -room, room)
    return r_lim, t_lim, r_lim != a_r, t_lim != a_t


def direction_preserving(
    a_r: np.ndarray, a_t: np.ndarray, a_limit: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scale (a_r, a_theta) down to the limit keeping its direction (for comparison only)."""
    xp = ops(a_r, a_t)
    a_r, a_t = xp.asfloat(a_r), xp.asfloat(a_t)
    norm = xp.hypot(a_r, a_t)
    scale = xp.where(norm > a_limit, a_limit / xp.maximum(norm, 1e-300), 1.0)
    active = scale < 1.0
    return a_r * scale, a_t * scale, active, active


SCHEMES: dict[str, AccelScheme] = {
    "radial_priority": radial_priority,
    "direction_preserving": direction_preserving,
}


def limit_speed(
    vx: np.ndarray,
    vy: np.ndarray,
    ax: np.ndarray,
    ay: np.ndarray,
    v_limit: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Keep |v| <= v_limit over one held step (docs/simulation.md).

    If the step would take |v| beyond the limit, the excess of the acceleration component
    along v is removed, then the new velocity's norm is clipped. A velocity that is already
    beyond the limit (measured on a real vehicle) is not allowed to grow, and is brought back
    only by the commanded acceleration, so |applied| <= |commanded| always. Returns the applied
    acceleration, the new velocity and whether the limit acted: (ax, ay, vx1, vy1, active).
    """
    xp = ops(vx, vy, ax, ay)
    speed = xp.hypot(vx, vy)
    inv = xp.where(speed > 0.0, 1.0 / xp.maximum(speed, 1e-300), 0.0)
    ux, uy = vx * inv, vy * inv
    a_par = ax * ux + ay * uy
    allowed = xp.maximum((v_limit - speed) / dt, 0.0)
    excess = xp.where(a_par > allowed, a_par - allowed, 0.0)
    ax1 = ax - excess * ux
    ay1 = ay - excess * uy
    vx1 = vx + ax1 * dt
    vy1 = vy + ay1 * dt
    s1 = xp.hypot(vx1, vy1)
    # a velocity already beyond the limit (a real vehicle) may not grow, but is not forced back
    # in one step: the applied acceleration never exceeds the commanded one
    cap = xp.maximum(speed, v_limit)
    over = s1 > cap
    k = xp.where(over, cap / xp.maximum(s1, 1e-300), 1.0)
    vx1, vy1 = vx1 * k, vy1 * k
    active = over | (excess > 0.0)
    ax_out = xp.where(active, (vx1 - vx) / dt, ax)
    ay_out = xp.where(active, (vy1 - vy) / dt, ay)
    return ax_out, ay_out, vx1, vy1, active


def limit_rate(
    omega: np.ndarray, alpha: np.ndarray, omega_limit: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep |omega| <= omega_limit over one held step: (alpha_applied, omega_new, active)."""
    xp = ops(omega, alpha)
    w1 = omega + alpha * dt
    w1c = xp.clip(w1, -omega_limit, omega_limit)
    active = w1c != w1
    return xp.where(active, (w1c - omega) / dt, alpha), w1c, active
