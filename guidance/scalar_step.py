"""One guidance cycle specialised to plain floats: the real-time path of `decide`.

`decide` (guidance.controller) is written once over an array namespace and serves both the
batch of runs and, with plain floats, the real-time loop. On one state its generic shape
costs: a namespace lookup per operation, the `PowerTerm` objects, the dataclass attribute
chains, and a fresh `Decision` of 28 fields. `step` below is the same cycle with every
constant of the `Plan` unpacked once into a flat tuple (`kernel_params`), every power term
inlined over `math`, and the value and slope of one term sharing their logarithm and
exponential. It is the code of eq:sr, ch8_eq:amr, eq:am_u_theta, ch8_eq:am_theta_prime,
eq:alpha and eqn:compamab in that order; tests hold it equal to the batched `decide`.

Decided by measurement (`make bench`, single-state section, same run): this code costs
about 5 us per cycle (20x the same step in C, 6x less than `decide` on floats); the same
source compiled by numba costs about 1.8 us, 2.7x less, below the 5x that would justify a
dependency, so numba is not one. See docs/performance.md.

Inputs must be finite and the UAVs distinct (`Guidance.step` checks); r = 0 is never
reached (the loop stops at the landing radius).
"""

from __future__ import annotations

import math
from math import atan2, cos, exp, hypot, log, sin, sqrt
from typing import Any

from guidance.engagement import R_MIN
from guidance.fixed_time import EXP_CAP, X_MAX

KIND = {"stationary": 0, "maneuvering": 1}
LAW = {"paper": 0, "smooth": 0, "baseline": 1}  # smooth = paper with layers > 0
SCHEME = {"radial_priority": 0, "direction_preserving": 1}
TWO_PI = 2.0 * math.pi

# the names of `step`'s results, in order (the fields of `Decision`, a_a/a_b split)
FIELDS = (
    "r", "theta", "r_dot", "theta_dot", "rho", "S1", "S_los", "S_xi", "e_xi",
    "a_ur_cmd", "a_ut_cmd", "a_ux_cmd", "a_uy_cmd", "a_ux", "a_uy", "alpha_cmd", "alpha",
    "vx_next", "vy_next", "omega_next", "a_ax", "a_ay", "a_bx", "a_by", "bias_next",
    "lim_radial", "lim_tangential", "lim_speed", "lim_alpha", "lim_omega",
)  # fmt: skip


def _term(t: Any) -> tuple[float, float, float, float, float]:
    """(lam, mu, layer, a, b) of a `PowerTerm`."""
    return (float(t.lam), float(t.mu), float(t.layer), float(t._a), float(t._b))


def kernel_params(plan: Any) -> tuple[float, ...]:
    """Every constant `step` needs from a `guidance.controller.Plan`, as one flat tuple."""
    laws, env, g = plan.laws, plan.envelope, plan.laws.gains
    baseline = laws.law == "baseline"
    if baseline:
        b = laws.base
        range_los = (b.c1, b.k1, b.q1, b.c2, b.k2, b.q2) + (0.0,) * 14
        ki = 0.0
    else:
        range_los = (
            *_term(laws.sig1), *_term(laws.sig2), *_term(laws.sig3), *_term(laws.sig4)
        )  # fmt: skip
        ki = float(laws.layers.ki_range)
    return (
        float(KIND[plan.kind]),
        float(LAW[laws.law]),
        float(SCHEME[plan.scheme]),
        1.0 if plan.uses_bias else 0.0,
        g.beta1, g.beta2, g.beta3, g.K1, g.K2, g.K3, g.K4, g.K5,
        *range_los,
        *(_term(laws.sig5) if not baseline else (1.0, 1.0, 0.0, 0.0, 0.0)),
        *_term(laws.sig6),
        *_term(laws.sig7),
        env.a_u_max, env.alpha_max, env.omega_max, env.v_u_max,
        plan.L, plan.sigma, plan.xi_d, plan.a_p_max, plan.dt, ki,
    )  # fmt: skip


def _power(x: float, lam: float, mu: float, layer: float, a: float, b: float) -> float:
    """The term's value at x (guidance.fixed_time.PowerTerm.value)."""
    ax = abs(x)
    if ax < layer:
        return x * (a + b * x * x)
    if ax > X_MAX:
        ax = X_MAX
    if ax > 0.0:
        x2 = ax * ax
        e = lam * x2 / (1.0 + mu * x2) * log(ax)
        mag = exp(e if e < EXP_CAP else EXP_CAP)
        return mag if x > 0.0 else -mag
    return 0.0


def _power2(
    x: float, lam: float, mu: float, layer: float, a: float, b: float
) -> tuple[float, float]:
    """The term's value and slope at x (PowerTerm.value, PowerTerm.slope)."""
    ax = abs(x)
    if ax < layer:
        x2 = x * x
        return x * (a + b * x2), a + 3.0 * b * x2
    big = ax >= X_MAX
    if ax > X_MAX:
        ax = X_MAX
    x2 = ax * ax
    if ax > 0.0:
        log_ax = log(ax)
        e = lam * x2 / (1.0 + mu * x2) * log_ax
        mag = exp(e if e < EXP_CAP else EXP_CAP)
        val = mag if x > 0.0 else -mag
    else:
        log_ax, mag, val = 0.0, 1.0, 0.0
    if big:
        return val, 0.0
    d = 1.0 + mu * x2
    return val, lam * (mag * ax) * (2.0 * log_ax + 1.0 + mu * x2) / (d * d)


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def step(
    P: tuple[float, ...],
    xa: float,
    ya: float,
    vxa: float,
    vya: float,
    xb: float,
    yb: float,
    vxb: float,
    vyb: float,
    xp: float,
    yp: float,
    vxp: float,
    vyp: float,
    theta_d: float,
    bias: float,
) -> tuple[Any, ...]:
    """One cycle from both UAVs and the platform (paper frame): the values of `FIELDS`."""
    (kind, law, scheme, uses_bias, beta1, beta2, beta3, K1, K2, K3, K4, K5,
     l1, m1, w1, a1, b1, l2, m2, w2, a2, b2, l3, m3, w3, a3, b3, l4, m4, w4, a4, b4,
     l5, m5, w5, a5, b5, l6, m6, w6, a6, b6, l7, m7, w7, a7, b7,
     a_u_max, alpha_max, omega_max, v_u_max, L, sigma, xi_d, a_p_max, dt, ki) = P  # fmt: skip

    # equivalent agent U and the link (equivalent_agent_xy)
    dx, dy = xa - xb, ya - yb
    length = hypot(dx, dy)
    xi = atan2(dy, dx)
    omega = (dx * (vya - vyb) - dy * (vxa - vxb)) / (length * length)
    k = 1.0 - sigma
    xu, yu = k * xa + sigma * xb, k * ya + sigma * yb
    vxu, vyu = k * vxa + sigma * vxb, k * vya + sigma * vyb

    # range and line of sight (eq:rdot, eq:rthetadot)
    ex, ey = xp - xu, yp - yu
    dvx, dvy = vxp - vxu, vyp - vyu
    r = hypot(ex, ey)
    rs = r if r > R_MIN else R_MIN
    theta = atan2(ey, ex)
    r_dot = (ex * dvx + ey * dvy) / rs
    td = (ex * dvy - ey * dvx) / (rs * rs)
    rho = (theta - theta_d + math.pi) % TWO_PI - math.pi

    if law == 0.0:  # the paper's law (layers > 0: smooth)
        sv, ss = _power2(r, l1, m1, w1, a1, b1)
        s1 = r_dot + beta1 * sv
        if kind == 0.0:
            a_ur = r * td * td + r_dot * (beta1 * ss) + K1 * _power(s1, l2, m2, w2, a2, b2) + 0.0
            rv, rsl = _power2(rho, l3, m3, w3, a3, b3)
            s_los = td + beta2 * rv
            a_ut = -2.0 * r_dot * td + r * (beta2 * rsl) * td
            a_ut += K2 * r * _power(s_los, l4, m4, w4, a4, b4)
        else:
            a_ur = r * td * td + r_dot * (beta1 * ss) + K3 * _power(s1, l2, m2, w2, a2, b2) + bias
            s_los = td
            a_ut = -2.0 * r_dot * td + K4 * r * _power(td, l5, m5, w5, a5, b5)
    else:  # baseline: (c1, k1, q1, c2, k2, q2) in the first slots of the range/LOS terms
        c1, kk1, q1, c2, kk2, q2 = l1, m1, w1, a1, b1, l2
        s1 = r_dot + c1 * r
        a_ur = r * td * td + c1 * r_dot + (kk1 * _sign(s1) + q1 * s1)
        if kind == 0.0:
            s_los = td + c2 * rho
            a_ut = -2.0 * r_dot * td + c2 * r * td + r * (kk2 * _sign(s_los) + q2 * s_los)
        else:
            s_los = td
            a_ut = -2.0 * r_dot * td + r * (kk2 * _sign(td) + q2 * td)

    # U's acceleration inside its limit (limits.SCHEMES)
    if scheme == 0.0:
        a_r = -a_u_max if a_ur < -a_u_max else (a_u_max if a_ur > a_u_max else a_ur)
        room2 = a_u_max * a_u_max - a_r * a_r
        room = sqrt(room2 if room2 > 0.0 else 0.0)
        a_t = -room if a_ut < -room else (room if a_ut > room else a_ut)
        lim_r, lim_t = a_r != a_ur, a_t != a_ut
    else:
        norm = hypot(a_ur, a_ut)
        scale = a_u_max / (norm if norm > 1e-300 else 1e-300) if norm > a_u_max else 1.0
        a_r, a_t = a_ur * scale, a_ut * scale
        lim_r = lim_t = scale < 1.0
    c, s = cos(theta), sin(theta)
    ax_cmd, ay_cmd = c * a_ur - s * a_ut, s * a_ur + c * a_ut
    ax_l, ay_l = c * a_r - s * a_t, s * a_r + c * a_t

    # speed limit over the held step (limits.limit_speed)
    speed = hypot(vxu, vyu)
    inv = 1.0 / (speed if speed > 1e-300 else 1e-300) if speed > 0.0 else 0.0
    ux, uy = vxu * inv, vyu * inv
    a_par = ax_l * ux + ay_l * uy
    allowed = (v_u_max - speed) / dt
    if allowed < 0.0:
        allowed = 0.0
    excess = a_par - allowed if a_par > allowed else 0.0
    vx1 = vxu + (ax_l - excess * ux) * dt
    vy1 = vyu + (ay_l - excess * uy) * dt
    s_next = hypot(vx1, vy1)
    cap = speed if speed > v_u_max else v_u_max
    over = s_next > cap
    if over:
        kk = cap / (s_next if s_next > 1e-300 else 1e-300)
        vx1, vy1 = vx1 * kk, vy1 * kk
    lim_v = over or excess > 0.0
    if lim_v:
        ax, ay = (vx1 - vxu) / dt, (vy1 - vyu) / dt
    else:
        ax, ay = ax_l, ay_l

    # link (eq:s_xi, eq:alpha) and its limits (limits.limit_rate)
    e_xi = (xi - xi_d + math.pi) % TWO_PI - math.pi
    xv, xs = _power2(e_xi, l6, m6, w6, a6, b6)
    s_xi = omega + beta3 * xv
    alpha_cmd = -(beta3 * xs) * omega - K5 * _power(s_xi, l7, m7, w7, a7, b7)
    if alpha_cmd < -alpha_max:
        alpha_l = -alpha_max
    elif alpha_cmd > alpha_max:
        alpha_l = alpha_max
    else:
        alpha_l = alpha_cmd
    w_next = omega + alpha_l * dt
    w_c = -omega_max if w_next < -omega_max else (omega_max if w_next > omega_max else w_next)
    lim_w = w_c != w_next
    alpha = (w_c - omega) / dt if lim_w else alpha_l

    # each UAV's acceleration (eqn:compamab)
    cx, sx = cos(xi), sin(xi)
    om2 = omega * omega
    la, lb = sigma * L, (1.0 - sigma) * L
    aax = ax - alpha * la * sx - om2 * la * cx
    aay = ay + alpha * la * cx - om2 * la * sx
    abx = ax + alpha * lb * sx + om2 * lb * cx
    aby = ay - alpha * lb * cx + om2 * lb * sx

    if uses_bias != 0.0:  # integral of ki S1 with anti-windup (laws.update_range_bias)
        a_r_along = c * ax + s * ay
        frozen = abs(a_r_along - a_ur) > 1e-9 and s1 * a_ur > 0.0
        nb = bias + (0.0 if frozen else ki * s1 * dt)
        bias_next = -a_p_max if nb < -a_p_max else (a_p_max if nb > a_p_max else nb)
    else:
        bias_next = 0.0
    return (
        r, theta, r_dot, td, rho, s1, s_los, s_xi, e_xi,
        a_ur, a_ut, ax_cmd, ay_cmd, ax, ay, alpha_cmd, alpha,
        vx1, vy1, w_c, aax, aay, abx, aby, bias_next,
        lim_r, lim_t, lim_v, alpha_l != alpha_cmd, lim_w,
    )  # fmt: skip
