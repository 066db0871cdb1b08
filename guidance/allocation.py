"""Equivalent agent U <-> UAVs A and B (ch8_eq:rau_rbu, eqn:compvab, eqn:compamab).

A sits at ``+sigma L e`` from U and B at ``-(1 - sigma) L e``, ``e = (cos xi, sin xi)``.
The inverse maps (`equivalent_agent`, `agent_acceleration`) recover U, xi, omega, alpha
from the two UAVs. Every function takes (2,)-vectors or (..., 2) arrays.
"""

from __future__ import annotations

import math

import numpy as np

from guidance.xp import ops


def _unit(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e, n): the link's unit vector and its left normal (one xi: plain floats, the
    real-time loop's case; a batch: arrays)."""
    if np.ndim(xi) == 0:
        c, s = math.cos(float(xi)), math.sin(float(xi))
        return np.array((c, s)), np.array((-s, c))
    xi = np.asarray(xi, dtype=float)
    return np.stack([np.cos(xi), np.sin(xi)], axis=-1), np.stack([-np.sin(xi), np.cos(xi)], axis=-1)


def _col(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float)[..., None]


def uav_positions(
    p_u: np.ndarray, xi: np.ndarray, L: float, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """(p_A, p_B) from U's position and the link angle xi (ch8_eq:rau_rbu)."""
    e, _ = _unit(xi)
    p_u = np.asarray(p_u, dtype=float)
    return p_u + sigma * L * e, p_u - (1.0 - sigma) * L * e


def uav_velocities(
    v_u: np.ndarray, xi: np.ndarray, omega: np.ndarray, L: float, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """(v_A, v_B) from U's velocity, xi and omega (eqn:compvab)."""
    _, n = _unit(xi)
    v_u = np.asarray(v_u, dtype=float)
    w = float(omega) if np.ndim(omega) == 0 else _col(omega)
    return v_u + w * sigma * L * n, v_u - w * (1.0 - sigma) * L * n


def uav_states_xy(
    x: float, y: float, vx: float, vy: float, xi: float, omega: float, L: float, sigma: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """(x_A, y_A, vx_A, vy_A, x_B, y_B, vx_B, vy_B) of one state on plain floats
    (ch8_eq:rau_rbu, eqn:compvab): `uav_positions` and `uav_velocities` without arrays, for
    the real-time loop (tested equal to them)."""
    c, s = math.cos(xi), math.sin(xi)
    la, lb = sigma * L, (1.0 - sigma) * L
    return (
        x + la * c, y + la * s, vx - omega * la * s, vy + omega * la * c,
        x - lb * c, y - lb * s, vx + omega * lb * s, vy - omega * lb * c,
    )  # fmt: skip


def uav_accelerations_xy(
    ax: np.ndarray,
    ay: np.ndarray,
    xi: np.ndarray,
    omega: np.ndarray,
    alpha: np.ndarray,
    L: float,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(a_AX, a_AY, a_BX, a_BY) of eqn:compamab, component by component (scalar or batch)."""
    xp = ops(ax, ay, xi, omega, alpha)
    c, s = xp.cos(xi), xp.sin(xi)
    w2 = omega * omega
    la, lb = sigma * L, (1.0 - sigma) * L
    return (
        ax - alpha * la * s - w2 * la * c,
        ay + alpha * la * c - w2 * la * s,
        ax + alpha * lb * s + w2 * lb * c,
        ay - alpha * lb * c + w2 * lb * s,
    )


def uav_accelerations(
    a_u: np.ndarray,
    xi: np.ndarray,
    omega: np.ndarray,
    alpha: np.ndarray,
    L: float,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(a_A, a_B) from U's acceleration and the link's xi, omega, alpha (eqn:compamab)."""
    a_u = np.asarray(a_u, dtype=float)
    if a_u.ndim == 1 and all(np.ndim(v) == 0 for v in (xi, omega, alpha)):  # one state
        aax, aay, abx, aby = uav_accelerations_xy(
            float(a_u[0]), float(a_u[1]), float(xi), float(omega), float(alpha), L, sigma
        )
        return np.array((aax, aay)), np.array((abx, aby))
    xi, omega, alpha = (np.asarray(v, dtype=float) for v in (xi, omega, alpha))
    aax, aay, abx, aby = uav_accelerations_xy(a_u[..., 0], a_u[..., 1], xi, omega, alpha, L, sigma)
    return np.stack([aax, aay], axis=-1), np.stack([abx, aby], axis=-1)


def equivalent_agent_xy(
    xa: float,
    ya: float,
    vxa: float,
    vya: float,
    xb: float,
    yb: float,
    vxb: float,
    vyb: float,
    sigma: float,
) -> tuple[float, float, float, float, float, float, float]:
    """(x_U, y_U, vx_U, vy_U, xi, omega, L_measured), component by component (scalar or batch).

    ``p_U = (1 - sigma) p_A + sigma p_B``, ``xi = atan2(p_A - p_B)``,
    ``omega = cross(e, v_A - v_B) / |p_A - p_B|``.
    """  # fmt: skip
    xp = ops(xa, ya, xb, yb)
    dx, dy = xa - xb, ya - yb
    length = xp.hypot(dx, dy)
    xi = xp.arctan2(dy, dx)
    omega = (dx * (vya - vyb) - dy * (vxa - vxb)) / (length * length)
    k = 1.0 - sigma
    return (k * xa + sigma * xb, k * ya + sigma * yb, k * vxa + sigma * vxb,
            k * vya + sigma * vyb, xi, omega, length)  # fmt: skip


def equivalent_agent(
    p_a: np.ndarray, v_a: np.ndarray, p_b: np.ndarray, v_b: np.ndarray, sigma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(p_U, v_U, xi, omega, L_measured) from the two UAVs (inverse of the maps above).

    ``p_U = (1 - sigma) p_A + sigma p_B``, ``xi = atan2(p_A - p_B)``,
    ``omega = cross(e, v_A - v_B) / |p_A - p_B|``.
    """
    p_a, p_b = np.asarray(p_a, dtype=float), np.asarray(p_b, dtype=float)
    v_a, v_b = np.asarray(v_a, dtype=float), np.asarray(v_b, dtype=float)
    d = p_a - p_b
    length = np.hypot(d[..., 0], d[..., 1])
    xi = np.arctan2(d[..., 1], d[..., 0])
    dv = v_a - v_b
    e0, e1 = np.cos(xi), np.sin(xi)
    omega = (e0 * dv[..., 1] - e1 * dv[..., 0]) / length
    p_u = (1.0 - sigma) * p_a + sigma * p_b
    v_u = (1.0 - sigma) * v_a + sigma * v_b
    return p_u, v_u, xi, omega, length


def agent_acceleration(
    a_a: np.ndarray, a_b: np.ndarray, xi: np.ndarray, L: float, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """(a_U, alpha) from the two UAV accelerations (inverse of `uav_accelerations`)."""
    a_a, a_b = np.asarray(a_a, dtype=float), np.asarray(a_b, dtype=float)
    da = a_a - a_b
    xi = np.asarray(xi, dtype=float)
    alpha = (np.cos(xi) * da[..., 1] - np.sin(xi) * da[..., 0]) / L
    return (1.0 - sigma) * a_a + sigma * a_b, alpha
