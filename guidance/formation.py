"""The measured formation in the paper frame: equivalent agent U, link angle and rate.

The inverse of the allocation maps (`guidance.allocation`) as the service measures them
each cycle from two UAV states (paper-frame 2-vectors, SI units, radians):

- U's position and velocity: p_U = (1 - sigma) p_A + sigma p_B (ch8_eq:rau_rbu), the same
  for v_U;
- the link angle xi = atan2(y_A - y_B, x_A - x_B) (A sits at +sigma L e(xi) from U);
- its rate omega = (e x (v_A - v_B)) / |p_A - p_B| (eqn:compvab), finite as |p_A - p_B| -> 0.
"""

from __future__ import annotations

import math

import numpy as np


def agent_state(
    p_a: np.ndarray, v_a: np.ndarray, p_b: np.ndarray, v_b: np.ndarray, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """(p_U, v_U) of the equivalent agent U (ch8_eq:rau_rbu)."""
    return (1.0 - sigma) * p_a + sigma * p_b, (1.0 - sigma) * v_a + sigma * v_b


def link_length(p_a: np.ndarray, p_b: np.ndarray) -> float:
    """|p_A - p_B| in the horizontal plane [m]."""
    return float(np.hypot(*(p_a - p_b)))


def link_angle(p_a: np.ndarray, p_b: np.ndarray) -> float:
    """xi: the direction from B to A [rad], in (-pi, pi]."""
    return math.atan2(p_a[1] - p_b[1], p_a[0] - p_b[0])


def link_rate(p_a: np.ndarray, v_a: np.ndarray, p_b: np.ndarray, v_b: np.ndarray) -> float:
    """omega = d xi / dt from the relative velocity across the link (eqn:compvab)."""
    xi = link_angle(p_a, p_b)
    dv = v_a - v_b
    return float(math.cos(xi) * dv[1] - math.sin(xi) * dv[0]) / max(link_length(p_a, p_b), 1e-9)
