"""Engagement kinematics between the equivalent agent U and the platform P.

Range and line of sight from the Cartesian relative state (docs/conventions.md):
``theta = atan2(yP - yU, xP - xU)``, ``r = |pP - pU|``; the LOS-frame rotation
(ch8_eq:am_transformation) and its inverse; angle wrap-around.

Every function works on scalars or on numpy arrays of any common shape (a batch of runs).
"""

from __future__ import annotations

import math

import numpy as np

from guidance.xp import ops

R_MIN = 1e-12  # denominators never see r below this (the laws are singular at r = 0)


def wrap(angle: float | np.ndarray) -> np.ndarray:
    """Wrap to [-pi, pi)."""
    xp = ops(angle)
    return xp.mod(xp.asfloat(angle) + math.pi, 2.0 * math.pi) - math.pi


def relative_state(
    xu: np.ndarray,
    yu: np.ndarray,
    vxu: np.ndarray,
    vyu: np.ndarray,
    xp: np.ndarray,
    yp: np.ndarray,
    vxp: np.ndarray,
    vyp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(r, theta, r_dot, theta_dot) of P seen from U (eq:rdot, eq:rthetadot)."""
    ns = ops(xu, yu, vxu, vyu, xp, yp, vxp, vyp)
    dx = ns.asfloat(xp - xu)
    dy = ns.asfloat(yp - yu)
    dvx = vxp - vxu
    dvy = vyp - vyu
    r = ns.hypot(dx, dy)
    rs = ns.maximum(r, R_MIN)
    theta = ns.arctan2(dy, dx)
    r_dot = (dx * dvx + dy * dvy) / rs
    theta_dot = (dx * dvy - dy * dvx) / (rs * rs)
    return r, theta, r_dot, theta_dot


def to_los(ax: np.ndarray, ay: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a_r, a_theta) = R(theta) (a_X, a_Y) (ch8_eq:am_transformation)."""
    xp = ops(theta)
    c, s = xp.cos(theta), xp.sin(theta)
    return c * ax + s * ay, -s * ax + c * ay


def from_los(
    a_r: np.ndarray, a_theta: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(a_X, a_Y) = R(theta)^T (a_r, a_theta), the inverse of `to_los`."""
    xp = ops(theta)
    c, s = xp.cos(theta), xp.sin(theta)
    return c * a_r - s * a_theta, s * a_r + c * a_theta


def heading(vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """Heading psi = atan2(vY, vX) (eqn:vix_viy)."""
    return ops(vx, vy).arctan2(vy, vx)
