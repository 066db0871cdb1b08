"""References for autopilots that track position: the formation reference and the
terminal tracking law (beyond the paper, which commands accelerations only).

`FormationReference` integrates the equivalent agent U and the link (xi, omega) as the
reference simulator does (double integrators, exact for the held input) and maps them to
both UAVs with eqn:compvab / eqn:compamab, so the two references are always one rigid
motion: |p_A_ref - p_B_ref| = L exactly. An autopilot's position controller tracking them
(position + velocity + acceleration feed-forward) rejects drag and thrust bias, which an
open-loop acceleration setpoint cannot (docs/px4-mavlink.md).

`terminal_command` keeps U over a moving platform once the guidance has delivered it
(r below the terminal radius, where the paper's laws are singular): PD tracking of the
platform with its acceleration as feed-forward, the paper's link controller for xi, the
same limits and allocation. All inputs in the paper frame, SI units, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from guidance.allocation import (
    equivalent_agent,
    uav_accelerations,
    uav_accelerations_xy,
    uav_states_xy,
)
from guidance.controller import Plan
from guidance.engagement import wrap
from guidance.limits import limit_rate, limit_speed


class UavReference(NamedTuple):
    """Reference of one UAV (paper frame 2-vectors)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass
class FormationReference:
    """The reference state of U and the link; `advance` integrates it for a held input."""

    p_u: np.ndarray
    v_u: np.ndarray
    xi: float
    omega: float
    L: float
    sigma: float

    @classmethod
    def from_uavs(
        cls,
        p_a: np.ndarray,
        v_a: np.ndarray,
        p_b: np.ndarray,
        v_b: np.ndarray,
        L: float,
        sigma: float,
    ) -> FormationReference:
        """Anchor at the measured UAVs (the nominal L, not the measured one, is kept)."""
        p_u, v_u, xi, omega, _ = equivalent_agent(p_a, v_a, p_b, v_b, sigma)
        return cls(
            np.asarray(p_u, float), np.asarray(v_u, float), float(xi), float(omega), L, sigma
        )

    def advance(self, a_u: np.ndarray, alpha: float, dt: float) -> None:
        """Exact double-integrator step for the held (a_U, alpha)."""
        a_u = np.asarray(a_u, dtype=float)
        self.p_u = self.p_u + self.v_u * dt + 0.5 * a_u * dt * dt
        self.v_u = self.v_u + a_u * dt
        self.xi = float(self.xi + self.omega * dt + 0.5 * alpha * dt * dt)
        self.omega = float(self.omega + alpha * dt)

    def uavs(self, a_u: np.ndarray, alpha: float) -> tuple[UavReference, UavReference]:
        """Both UAVs' references, with a_U and alpha as the acceleration feed-forward
        (ch8_eq:rau_rbu, eqn:compvab, eqn:compamab on plain floats: three times a cycle)."""
        (x, y), (vx, vy) = self.p_u.tolist(), self.v_u.tolist()
        xi, omega, L, sigma = self.xi, self.omega, self.L, self.sigma
        xa, ya, vxa, vya, xb, yb, vxb, vyb = uav_states_xy(x, y, vx, vy, xi, omega, L, sigma)
        aax, aay, abx, aby = uav_accelerations_xy(
            float(a_u[0]), float(a_u[1]), xi, omega, float(alpha), L, sigma
        )
        return (
            UavReference(np.array((xa, ya)), np.array((vxa, vya)), np.array((aax, aay))),
            UavReference(np.array((xb, yb)), np.array((vxb, vyb)), np.array((abx, aby))),
        )

    def tracking_error(self, p_a: np.ndarray, p_b: np.ndarray) -> float:
        """The larger of the two UAVs' distances from their reference positions."""
        x, y = self.p_u.tolist()
        xa, ya, _, _, xb, yb, _, _ = uav_states_xy(x, y, 0.0, 0.0, self.xi, 0.0, self.L, self.sigma)
        return max(math.hypot(xa - p_a[0], ya - p_a[1]), math.hypot(xb - p_b[0], yb - p_b[1]))


@dataclass
class TerminalIntegral:
    """Integral action for `terminal_command` (beyond the paper): b_dot = ki (p_P - p_U),
    |b| <= `bound`, frozen while the command is limited. The PD law alone leaves a steady
    offset under a steady unmodelled acceleration: through a radio link delaying each
    way by 0-100 ms, U sat 0.14 m across the track of a 20 m/s platform (std 0.01 m) for
    45 s and the gate's 0.1 m was never met. With kp 1, kd 2 the loop stays stable for
    ki < 2 (s^3 + kd s^2 + kp s + ki, Routh); the default settles the offset in ~10 s."""

    ki: float = 0.3  # 1/s^2
    bound: float = 2.0  # m/s^2
    b: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ki) and 0.0 <= self.ki < 2.0):
            raise ValueError(f"ki: must be in [0, 2) 1/s^2 (got {self.ki!r})")
        if not (math.isfinite(self.bound) and self.bound >= 0.0):
            raise ValueError(f"bound: must be finite and >= 0 (got {self.bound!r})")

    def update(self, e: np.ndarray, dt: float, limited: bool) -> np.ndarray:
        """One step on the position error e = p_P - p_U; the bias to add from now."""
        if not limited and bool(np.all(np.isfinite(e))):
            b = self.b + self.ki * np.asarray(e, float) * dt
            n = float(np.hypot(*b))
            self.b = b if n <= self.bound else b * (self.bound / n)
        return self.b.copy()


class TerminalCommand(NamedTuple):
    a_u: np.ndarray  # applied (limited)
    alpha: float
    a_a: np.ndarray
    a_b: np.ndarray
    e_xi: float
    S_xi: float


def terminal_command(
    plan: Plan,
    p_u: np.ndarray,
    v_u: np.ndarray,
    xi: float,
    omega: float,
    p_p: np.ndarray,
    v_p: np.ndarray,
    a_p: np.ndarray,
    kp: float = 1.0,
    kd: float = 2.0,
    bias: np.ndarray | None = None,
) -> TerminalCommand:
    """Keep U on the platform: a_U = a_P + kp (p_P - p_U) + kd (v_P - v_U) (+ `bias`, the
    integral term of `TerminalIntegral`), limited."""
    if not (kp > 0.0 and kd > 0.0):
        raise ValueError(f"kp, kd: must be > 0 (got {kp}, {kd})")
    env = plan.envelope
    a = np.asarray(a_p, float) + kp * (np.asarray(p_p, float) - p_u) + kd * (v_p - v_u)
    if bias is not None:
        a = a + np.asarray(bias, float)
    n = float(np.hypot(*a))
    if n > env.a_u_max:
        a = a * (env.a_u_max / n)
    ax, ay, _, _, _ = limit_speed(v_u[0], v_u[1], a[0], a[1], env.v_u_max, plan.dt)
    a_u = np.array([float(ax), float(ay)])
    e_xi = float(wrap(xi - plan.xi_d))
    alpha_cmd, s_xi = plan.laws.link_command(np.asarray(e_xi), np.asarray(omega))
    alpha_l = float(np.clip(alpha_cmd, -env.alpha_max, env.alpha_max))
    alpha, _, _ = limit_rate(np.asarray(omega), np.asarray(alpha_l), env.omega_max, plan.dt)
    a_a, a_b = uav_accelerations(a_u, xi, omega, float(alpha), plan.L, plan.sigma)
    return TerminalCommand(a_u, float(alpha), np.asarray(a_a), np.asarray(a_b), e_xi, float(s_xi))
