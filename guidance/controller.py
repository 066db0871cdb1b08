"""One guidance cycle: engagement -> laws -> limits -> allocation.

`decide` is the implementation used by the reference simulator (a batch of runs, numpy
arrays of shape (N,)); it also runs on plain floats. The real-time loop (`Guidance`) runs
`guidance.scalar_step.step`, the same cycle specialised to plain floats (about 6x cheaper
per call; tests hold the two equal field by field).
Inputs are in the paper frame (X = North, Y = East); SI units and radians. Outputs are the
commanded and the applied (limited) accelerations of U, the link and both UAVs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from guidance.allocation import uav_accelerations_xy
from guidance.baseline import BaselineLaw
from guidance.engagement import from_los, relative_state, to_los, wrap
from guidance.laws import LawSet, update_range_bias
from guidance.limits import SCHEMES, Envelope, limit_rate, limit_speed
from guidance.scalar_step import kernel_params
from guidance.scalar_step import step as scalar_step
from guidance.scenarios import Case
from guidance.xp import ops


@dataclass(frozen=True)
class Plan:
    """What `decide` needs that does not change during a run."""

    kind: str  # "stationary" | "maneuvering"
    laws: LawSet | BaselineLaw
    envelope: Envelope
    scheme: str
    L: float
    sigma: float
    xi_d: float
    a_p_max: float
    dt: float

    @classmethod
    def from_case(cls, case: Case, dt: float | None = None) -> Plan:
        return cls(
            kind=case.kind,
            laws=BaselineLaw.build(case.gains, case.baseline, case.layers)
            if case.law == "baseline"
            else LawSet.build(case.gains, case.law, case.layers),
            envelope=case.envelope,
            scheme=case.scheme,
            L=case.link.L,
            sigma=case.link.sigma,
            xi_d=case.link.xi_d,
            a_p_max=case.a_p_max,
            dt=case.sim.dt if dt is None else dt,
        )

    @property
    def uses_bias(self) -> bool:
        return self.kind == "maneuvering" and self.laws.integral_range


class Decision(NamedTuple):
    """Every signal of one cycle (arrays of the batch's shape)."""

    r: np.ndarray
    theta: np.ndarray
    r_dot: np.ndarray
    theta_dot: np.ndarray
    rho: np.ndarray  # LOS error wrap(theta - theta_d) (stationary; theta - theta(0) unused)
    S1: np.ndarray
    S_los: np.ndarray  # S2 (stationary) or S3 = theta_dot (maneuvering)
    S_xi: np.ndarray
    e_xi: np.ndarray
    a_ur_cmd: np.ndarray
    a_ut_cmd: np.ndarray
    a_ux_cmd: np.ndarray
    a_uy_cmd: np.ndarray
    a_ux: np.ndarray  # applied (after acceleration and speed limits)
    a_uy: np.ndarray
    alpha_cmd: np.ndarray
    alpha: np.ndarray  # applied
    vx_next: np.ndarray  # U's velocity at the end of the held step
    vy_next: np.ndarray
    omega_next: np.ndarray
    a_a: np.ndarray  # (..., 2) UAV A acceleration (eqn:compamab), applied
    a_b: np.ndarray
    bias_next: np.ndarray  # integral state of the smooth maneuvering range channel
    lim_radial: np.ndarray
    lim_tangential: np.ndarray
    lim_speed: np.ndarray
    lim_alpha: np.ndarray
    lim_omega: np.ndarray


def decide(
    plan: Plan,
    xu: np.ndarray,
    yu: np.ndarray,
    vxu: np.ndarray,
    vyu: np.ndarray,
    xi: np.ndarray,
    omega: np.ndarray,
    xp: np.ndarray,
    yp: np.ndarray,
    vxp: np.ndarray,
    vyp: np.ndarray,
    theta_d: np.ndarray | float,
    bias: np.ndarray | float = 0.0,
) -> Decision:
    """One guidance cycle for U at (xu, yu, vxu, vyu), link (xi, omega), platform P.

    The caller never calls this at r = 0 (the laws are singular there, Remark
    rem:los_singularity); it stops at the landing radius.
    """
    laws, env, g = plan.laws, plan.envelope, plan.laws.gains
    ns = ops(xu, yu, vxu, vyu, xi, omega, xp, yp, vxp, vyp, theta_d, bias)
    r, theta, r_dot, theta_dot = relative_state(xu, yu, vxu, vyu, xp, yp, vxp, vyp)
    if plan.kind == "stationary":
        a_ur, s1 = laws.range_command(r, r_dot, theta_dot, g.K1)
        rho = wrap(theta - theta_d)
        a_ut, s_los = laws.los_command(r, r_dot, theta_dot, rho)
    else:
        a_ur, s1 = laws.range_command(r, r_dot, theta_dot, g.K3, bias)
        rho = wrap(theta - theta_d)
        a_ut, s_los = laws.los_rate_command(r, r_dot, theta_dot)
    a_r, a_t, lim_r, lim_t = SCHEMES[plan.scheme](a_ur, a_ut, env.a_u_max)
    ax_cmd, ay_cmd = from_los(a_ur, a_ut, theta)
    ax_l, ay_l = from_los(a_r, a_t, theta)
    ax, ay, vx1, vy1, lim_v = limit_speed(vxu, vyu, ax_l, ay_l, env.v_u_max, plan.dt)

    e_xi = wrap(xi - plan.xi_d)
    alpha_cmd, s_xi = laws.link_command(e_xi, omega)
    alpha_l = ns.clip(alpha_cmd, -env.alpha_max, env.alpha_max)
    alpha, w1, lim_w = limit_rate(omega, alpha_l, env.omega_max, plan.dt)
    lim_a = alpha_l != alpha_cmd

    aax, aay, abx, aby = uav_accelerations_xy(ax, ay, xi, omega, alpha, plan.L, plan.sigma)
    a_a, a_b = ns.vec(aax, aay), ns.vec(abx, aby)

    if plan.uses_bias:
        # anti-windup: hold the integral while the radial command is saturated outward
        a_r_along = to_los(ax, ay, theta)[0]
        frozen = (ns.abs(a_r_along - a_ur) > 1e-9) & (s1 * a_ur > 0.0)
        bias_next = update_range_bias(
            bias,
            s1,
            plan.laws.layers.ki_range,
            plan.a_p_max,
            frozen,
            plan.dt,
        )
    else:
        bias_next = 0.0 * r
    return Decision(
        r=r,
        theta=theta,
        r_dot=r_dot,
        theta_dot=theta_dot,
        rho=rho,
        S1=s1,
        S_los=s_los,
        S_xi=s_xi,
        e_xi=e_xi,
        a_ur_cmd=a_ur,
        a_ut_cmd=a_ut,
        a_ux_cmd=ax_cmd,
        a_uy_cmd=ay_cmd,
        a_ux=ax,
        a_uy=ay,
        alpha_cmd=alpha_cmd,
        alpha=alpha,
        vx_next=vx1,
        vy_next=vy1,
        omega_next=w1,
        a_a=a_a,
        a_b=a_b,
        bias_next=bias_next,
        lim_radial=lim_r,
        lim_tangential=lim_t,
        lim_speed=lim_v,
        lim_alpha=lim_a,
        lim_omega=lim_w,
    )


class Command(NamedTuple):
    """What the real-time loop sends: each UAV's acceleration (paper frame, m/s^2)."""

    a_a: np.ndarray  # (2,)
    a_b: np.ndarray  # (2,)
    decision: Decision


def _finite2(name: str, v: object) -> tuple[float, float]:
    """A finite 2-vector as two floats, or ValueError naming the field."""
    try:
        x, y = (float(c) for c in v)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        shape = np.shape(v)
        raise ValueError(f"{name}: must be a 2-vector of numbers (got shape {shape})") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name}: must be finite (got [{x}, {y}])")
    return x, y


class Guidance:
    """The real-time guidance: UAV and platform states in, UAV accelerations out.

    Stateful only for the integral of the smooth maneuvering range channel. Raises
    ValueError for non-finite or malformed input (the caller must then hold). The cycle is
    `guidance.scalar_step.step`, the plain-float specialisation of `decide` (tested equal).
    """

    def __init__(self, case: Case, dt: float | None = None) -> None:
        self.case = case
        self.plan = Plan.from_case(case, dt)
        self.bias = 0.0
        self.theta_d = case.theta_d
        self._params = kernel_params(self.plan)

    def step(
        self,
        p_a: np.ndarray,
        v_a: np.ndarray,
        p_b: np.ndarray,
        v_b: np.ndarray,
        p_p: np.ndarray,
        v_p: np.ndarray,
    ) -> Command:
        """One cycle from measured states (paper frame)."""
        try:  # the fast path: six 2-vectors of finite numbers, one finiteness test
            xa, ya = p_a.tolist() if type(p_a) is np.ndarray else p_a
            vxa, vya = v_a.tolist() if type(v_a) is np.ndarray else v_a
            xb, yb = p_b.tolist() if type(p_b) is np.ndarray else p_b
            vxb, vyb = v_b.tolist() if type(v_b) is np.ndarray else v_b
            xp, yp = p_p.tolist() if type(p_p) is np.ndarray else p_p
            vxp, vyp = v_p.tolist() if type(v_p) is np.ndarray else v_p
            ok = math.isfinite(xa + ya + vxa + vya + xb + yb + vxb + vyb + xp + yp + vxp + vyp)
        except (TypeError, ValueError):
            ok = False
        if not ok:  # name the field (or go on: a finite sum that overflowed)
            (xa, ya), (vxa, vya) = _finite2("p_a", p_a), _finite2("v_a", v_a)
            (xb, yb), (vxb, vyb) = _finite2("p_b", p_b), _finite2("v_b", v_b)
            (xp, yp), (vxp, vyp) = _finite2("p_p", p_p), _finite2("v_p", v_p)
        if not math.hypot(xa - xb, ya - yb) > 0.0:
            raise ValueError("p_a, p_b: the two UAVs must not coincide")
        out = scalar_step(
            self._params, xa, ya, vxa, vya, xb, yb, vxb, vyb, xp, yp, vxp, vyp,
            self.theta_d, self.bias,
        )  # fmt: skip
        if out[0] <= 0.0:  # r
            raise ValueError("p_p: range is zero; the laws are singular at r = 0")
        if not math.isfinite(out[20] + out[21] + out[22] + out[23]):
            raise ValueError("guidance produced a non-finite command")
        self.bias = out[24]
        a_a, a_b = np.array(out[20:22]), np.array(out[22:24])
        d = tuple.__new__(Decision, (*out[:20], a_a, a_b, *out[24:]))
        return Command(a_a, a_b, d)
