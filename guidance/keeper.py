"""Formation keeping for two vehicles that are not physically coupled (beyond the paper).

The paper assumes a rigid link; two independently controlled autopilots are not one. Each
tracks its own reference with its own lag (drag, integrator, estimator), so when the link
rotates and A and B fly different speeds the formation stretches or shrinks. Three parts
fix that, all on top of one `FormationReference` (U, xi, omega and their derivatives) that
gives both vehicles' references every cycle:

1. `close_reference`: the reference is pulled towards the measured formation (U and the
   link angle), and never further than `max_offset_m` / `max_xi_offset` from it, so it
   cannot run metres away from vehicles that fall behind.
2. `link_correction`: PI feedback on the measured relative position d = p_A - p_B against
   the reference's d_ref = L e(xi_ref) (link length and link angle at once), plus damping
   on the relative velocity; split between A and B so that U's position is unchanged
   (`split`: (1 - sigma) dA + sigma dB = 0).
3. `drag_feedforward`: each vehicle's identified linear drag k v (and a constant bias) is
   added to its acceleration feed-forward, so the autopilot's velocity integrator need not
   learn it while the reference accelerates.

`FormationKeeper` holds the one piece of state (the integral of the relative error) and
composes them into both vehicles' position / velocity / acceleration setpoints. Paper frame
2-vectors, SI units, radians; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from guidance.allocation import equivalent_agent_xy
from guidance.engagement import wrap
from guidance.reference import FormationReference, UavReference


@dataclass(frozen=True)
class KeeperGains:
    """Gains of the formation keeper (defaults measured on PX4 SIH, stock parameters)."""

    k_pull: float = 0.1  # 1/s: the reference's drift towards the measured formation
    max_offset_m: float = 1.0  # |p_U,ref - p_U| bound
    max_v_offset_mps: float = 2.0  # |v_U,ref - v_U| bound
    max_xi_offset: float = 0.25  # rad, |xi_ref - xi| bound
    k_p: float = 1.5  # relative position shift per metre of relative error
    k_i: float = 0.5  # 1/s, its integral
    k_v: float = 0.5  # relative velocity shift per m/s of relative velocity error
    i_max_m: float = 0.6  # bound of the integral's shift
    shift_max_m: float = 1.5  # bound of the total relative shift
    k_abs_p: float = 0.5  # both vehicles' common shift per metre of U's error
    k_abs_i: float = 0.3  # 1/s, its integral (the autopilot has none on position)
    abs_max_m: float = 1.0  # bound of the common shift

    def __post_init__(self) -> None:
        for n, v in self.__dict__.items():
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{n}: must be finite and >= 0 (got {v!r})")
        for n in ("max_offset_m", "max_v_offset_mps", "max_xi_offset", "shift_max_m", "abs_max_m"):
            if getattr(self, n) <= 0.0:
                raise ValueError(f"{n}: must be > 0 (got {getattr(self, n)!r})")


Pair = tuple[float, float]  # a paper-frame 2-vector on plain floats (x, y)


def _pair(v: Sequence[float] | np.ndarray) -> Pair:
    """A 2-vector (array, tuple) as two plain floats."""
    return float(v[0]), float(v[1])


def _bound_xy(x: float, y: float, limit: float) -> Pair:
    """(x, y) scaled into the norm `limit`."""
    n = math.hypot(x, y)
    return (x, y) if n <= limit else (x * (limit / n), y * (limit / n))


def close_reference(
    ref: FormationReference,
    p_u: Sequence[float] | np.ndarray,
    v_u: Sequence[float] | np.ndarray,
    xi: float,
    omega: float,
    gains: KeeperGains,
    dt: float,
) -> FormationReference:
    """`ref` pulled towards the measured formation (p_U, v_U, xi, omega) at rate k_pull
    and bounded to within max_offset_m, max_v_offset_mps, max_xi_offset of it (new object).

    omega is pulled only together with xi (a link rate bound would fight the link law).
    Plain floats: once a cycle in the real-time loop."""
    if not dt > 0.0:
        raise ValueError(f"dt: must be > 0 (got {dt!r})")
    keep = math.exp(-gains.k_pull * dt)  # 1 - c: what is left of the offset after dt
    (x, y), (vx, vy) = _pair(p_u), _pair(v_u)
    (rx, ry), (rvx, rvy) = ref.p_u.tolist(), ref.v_u.tolist()
    dx, dy = _bound_xy((rx - x) * keep, (ry - y) * keep, gains.max_offset_m)
    dvx, dvy = _bound_xy((rvx - vx) * keep, (rvy - vy) * keep, gains.max_v_offset_mps)
    dxi = float(wrap(ref.xi - float(xi))) * keep
    dxi = max(-gains.max_xi_offset, min(gains.max_xi_offset, dxi))
    omega_ref = ref.omega + (1.0 - keep) * (float(omega) - ref.omega)
    return FormationReference(
        np.array((x + dx, y + dy)),
        np.array((vx + dvx, vy + dvy)),
        float(wrap(float(xi) + dxi)),
        float(omega_ref),
        ref.L,
        ref.sigma,
    )


def split(x: Sequence[float], sigma: float) -> tuple[Pair, Pair]:
    """A relative shift x of d = p_A - p_B shared so U = (1 - sigma) A + sigma B stays:
    dA = sigma x, dB = -(1 - sigma) x."""
    x0, x1 = _pair(x)
    return (sigma * x0, sigma * x1), (-(1.0 - sigma) * x0, -(1.0 - sigma) * x1)


def _pi(e: Pair, integral: Pair, kp: float, ki: float, i_max: float, out_max: float,
        dt: float) -> tuple[Pair, Pair]:  # fmt: skip
    """(out, integral): kp e + ki int(e), the integral's share bounded by i_max (anti-windup
    by clamping), the output by out_max."""
    if ki > 0.0:
        ix, iy = _bound_xy(integral[0] + e[0] * dt, integral[1] + e[1] * dt, i_max / ki)
    else:
        ix = iy = 0.0
    return _bound_xy(kp * e[0] + ki * ix, kp * e[1] + ki * iy, out_max), (ix, iy)


class LinkCorrection(NamedTuple):
    shift: Pair  # relative position shift of d (m), before `split`
    vel: Pair  # relative velocity shift (m/s)
    integral: Pair  # next integral state (m s)
    error: Pair  # d_ref - d (m)


def link_correction(
    d_ref: Sequence[float],
    dd_ref: Sequence[float],
    d: Sequence[float],
    dd: Sequence[float],
    integral: Sequence[float],
    gains: KeeperGains,
    dt: float,
) -> LinkCorrection:
    """PI on the relative position error e = d_ref - d, plus k_v on its rate.

    shift = k_p e + k_i int(e) (the integral's share bounded by i_max_m, anti-windup by
    clamping), vel = k_v (dd_ref - dd); the total shift bounded by shift_max_m."""
    (rx, ry), (x, y) = _pair(d_ref), _pair(d)
    (rvx, rvy), (vx, vy) = _pair(dd_ref), _pair(dd)
    e, ev = (rx - x, ry - y), (rvx - vx, rvy - vy)
    g = gains
    shift, integ = _pi(e, _pair(integral), g.k_p, g.k_i, g.i_max_m, g.shift_max_m, dt)
    return LinkCorrection(shift, (g.k_v * ev[0], g.k_v * ev[1]), integ, e)


def drag_feedforward(v: Sequence[float], drag_per_s: float, bias: Sequence[float]) -> Pair:
    """The acceleration a vehicle needs to cancel its linear drag at velocity v: k v + b."""
    return drag_per_s * v[0] + bias[0], drag_per_s * v[1] + bias[1]


class KeeperOutput(NamedTuple):
    a: UavReference  # A's setpoint (position, velocity, acceleration feed-forward)
    b: UavReference
    reference: FormationReference  # the closed reference (advance it next cycle)
    link_error: np.ndarray  # d_ref - d, m
    length_error: float  # |d| - L, m


@dataclass
class FormationKeeper:
    """Both vehicles' setpoints from one formation reference, closed on the measured
    formation. drag: per vehicle linear drag over mass (1/s); bias: per vehicle constant
    acceleration (m/s^2) the autopilot would otherwise integrate."""

    gains: KeeperGains = field(default_factory=KeeperGains)
    drag_a: float = 0.0
    drag_b: float = 0.0
    bias_a: np.ndarray = field(default_factory=lambda: np.zeros(2))
    bias_b: np.ndarray = field(default_factory=lambda: np.zeros(2))
    integral: np.ndarray = field(default_factory=lambda: np.zeros(2))
    integral_u: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def close(
        self,
        ref: FormationReference,
        p_a: np.ndarray,
        v_a: np.ndarray,
        p_b: np.ndarray,
        v_b: np.ndarray,
        dt: float,
    ) -> FormationReference:
        """The reference closed on the measured UAVs (`close_reference`)."""
        (xa, ya), (vxa, vya), (xb, yb), (vxb, vyb) = map(_pair, (p_a, v_a, p_b, v_b))
        x, y, vx, vy, xi, omega, _ = equivalent_agent_xy(
            xa, ya, vxa, vya, xb, yb, vxb, vyb, ref.sigma
        )
        return close_reference(ref, (x, y), (vx, vy), xi, omega, self.gains, dt)

    def setpoints(
        self,
        ref: FormationReference,
        a_u: np.ndarray,
        alpha: float,
        p_a: np.ndarray,
        v_a: np.ndarray,
        p_b: np.ndarray,
        v_b: np.ndarray,
        dt: float,
        refs: tuple[UavReference, UavReference] | None = None,
    ) -> KeeperOutput:
        """Setpoints of A and B for the (already advanced) reference and its input; `refs`:
        its `uavs(a_u, alpha)` where the caller has them. Plain floats inside: once a
        cycle in the real-time loop."""
        ra, rb = ref.uavs(a_u, alpha) if refs is None else refs
        g, sigma = self.gains, ref.sigma
        (rxa, rya), (rvxa, rvya) = ra.pos.tolist(), ra.vel.tolist()
        (rxb, ryb), (rvxb, rvyb) = rb.pos.tolist(), rb.vel.tolist()
        (xa, ya), (vxa, vya), (xb, yb), (vxb, vyb) = map(_pair, (p_a, v_a, p_b, v_b))
        d, dd = (xa - xb, ya - yb), (vxa - vxb, vya - vyb)
        corr = link_correction(
            (rxa - rxb, rya - ryb), (rvxa - rvxb, rvya - rvyb), d, dd, self.integral, g, dt
        )
        self.integral = np.array(corr.integral)
        sa, sb = split(corr.shift, sigma)
        wa, wb = split(corr.vel, sigma)
        # U's own error moves both alike (a translation: no internal force on a rigid
        # payload, no change of the link)
        (rux, ruy), iu = ref.p_u.tolist(), self.integral_u.tolist()
        e_u = (rux - ((1.0 - sigma) * xa + sigma * xb), ruy - ((1.0 - sigma) * ya + sigma * yb))
        ou, iu = _pi(e_u, iu, g.k_abs_p, g.k_abs_i, g.abs_max_m, g.abs_max_m, dt)
        self.integral_u = np.array(iu)
        va = (rvxa + wa[0], rvya + wa[1])
        vb = (rvxb + wb[0], rvyb + wb[1])
        fa = drag_feedforward(va, self.drag_a, self.bias_a.tolist())
        fb = drag_feedforward(vb, self.drag_b, self.bias_b.tolist())
        (axa, aya), (axb, ayb) = ra.acc.tolist(), rb.acc.tolist()
        out_a = UavReference(
            np.array((rxa + sa[0] + ou[0], rya + sa[1] + ou[1])),
            np.array(va),
            np.array((axa + fa[0], aya + fa[1])),
        )
        out_b = UavReference(
            np.array((rxb + sb[0] + ou[0], ryb + sb[1] + ou[1])),
            np.array(vb),
            np.array((axb + fb[0], ayb + fb[1])),
        )
        length_err = math.hypot(*d) - ref.L
        return KeeperOutput(out_a, out_b, ref, np.array(corr.error), length_err)

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self.integral_u = np.zeros(2)
