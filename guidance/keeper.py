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
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from guidance.allocation import equivalent_agent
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


def _bound(x: np.ndarray, limit: float) -> np.ndarray:
    """x scaled into the norm `limit`."""
    n = float(np.hypot(x[0], x[1]))
    return x if n <= limit else x * (limit / n)


def close_reference(
    ref: FormationReference,
    p_u: np.ndarray,
    v_u: np.ndarray,
    xi: float,
    omega: float,
    gains: KeeperGains,
    dt: float,
) -> FormationReference:
    """`ref` pulled towards the measured formation (p_U, v_U, xi, omega) at rate k_pull
    and bounded to within max_offset_m, max_v_offset_mps, max_xi_offset of it (new object).

    omega is pulled only together with xi (a link rate bound would fight the link law)."""
    if not dt > 0.0:
        raise ValueError(f"dt: must be > 0 (got {dt!r})")
    c = 1.0 - math.exp(-gains.k_pull * dt)
    p_u, v_u = np.asarray(p_u, float), np.asarray(v_u, float)
    dp = _bound((ref.p_u - p_u) * (1.0 - c), gains.max_offset_m)
    dv = _bound((ref.v_u - v_u) * (1.0 - c), gains.max_v_offset_mps)
    dxi = float(wrap(ref.xi - xi)) * (1.0 - c)
    dxi = max(-gains.max_xi_offset, min(gains.max_xi_offset, dxi))
    omega_ref = ref.omega + c * (omega - ref.omega)
    return FormationReference(
        p_u + dp, v_u + dv, float(wrap(xi + dxi)), float(omega_ref), ref.L, ref.sigma
    )


def split(x: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """A relative shift x of d = p_A - p_B shared so U = (1 - sigma) A + sigma B stays:
    dA = sigma x, dB = -(1 - sigma) x."""
    x = np.asarray(x, float)
    return sigma * x, -(1.0 - sigma) * x


class LinkCorrection(NamedTuple):
    shift: np.ndarray  # relative position shift of d (m), before `split`
    vel: np.ndarray  # relative velocity shift (m/s)
    integral: np.ndarray  # next integral state (m s)
    error: np.ndarray  # d_ref - d (m)


def link_correction(
    d_ref: np.ndarray,
    dd_ref: np.ndarray,
    d: np.ndarray,
    dd: np.ndarray,
    integral: np.ndarray,
    gains: KeeperGains,
    dt: float,
) -> LinkCorrection:
    """PI on the relative position error e = d_ref - d, plus k_v on its rate.

    shift = k_p e + k_i int(e) (the integral's share bounded by i_max_m, anti-windup by
    clamping), vel = k_v (dd_ref - dd); the total shift bounded by shift_max_m."""
    e = np.asarray(d_ref, float) - np.asarray(d, float)
    ev = np.asarray(dd_ref, float) - np.asarray(dd, float)
    integ = np.asarray(integral, float) + e * dt
    integ = _bound(integ, gains.i_max_m / gains.k_i) if gains.k_i > 0.0 else np.zeros(2)
    shift = _bound(gains.k_p * e + gains.k_i * integ, gains.shift_max_m)
    return LinkCorrection(shift, gains.k_v * ev, integ, e)


def drag_feedforward(
    v: np.ndarray, drag_per_s: float, bias: np.ndarray | None = None
) -> np.ndarray:
    """The acceleration a vehicle needs to cancel its linear drag at velocity v: k v + b."""
    out = drag_per_s * np.asarray(v, float)
    return out if bias is None else out + np.asarray(bias, float)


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

    def _own(self, err: np.ndarray, integ: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The common PI shift on U's position error (bounded, clamped integral)."""
        g = self.gains
        integ = integ + err * dt
        integ = _bound(integ, g.abs_max_m / g.k_abs_i) if g.k_abs_i > 0.0 else np.zeros(2)
        return _bound(g.k_abs_p * err + g.k_abs_i * integ, g.abs_max_m), integ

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
        p_u, v_u, xi, omega, _ = equivalent_agent(p_a, v_a, p_b, v_b, ref.sigma)
        return close_reference(ref, p_u, v_u, float(xi), float(omega), self.gains, dt)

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
    ) -> KeeperOutput:
        """Setpoints of A and B for the (already advanced) reference and its input."""
        ra, rb = ref.uavs(a_u, alpha)
        d = np.asarray(p_a, float) - np.asarray(p_b, float)
        dd = np.asarray(v_a, float) - np.asarray(v_b, float)
        corr = link_correction(
            ra.pos - rb.pos, ra.vel - rb.vel, d, dd, self.integral, self.gains, dt
        )
        self.integral = corr.integral
        sa, sb = split(corr.shift, ref.sigma)
        wa, wb = split(corr.vel, ref.sigma)
        # U's own error moves both alike (a translation: no internal force on a rigid
        # payload, no change of the link)
        p_u = (1.0 - ref.sigma) * np.asarray(p_a, float) + ref.sigma * np.asarray(p_b, float)
        ou, self.integral_u = self._own(ref.p_u - p_u, self.integral_u, dt)
        sa, sb = sa + ou, sb + ou
        acc_a = ra.acc + drag_feedforward(ra.vel + wa, self.drag_a, self.bias_a)
        acc_b = rb.acc + drag_feedforward(rb.vel + wb, self.drag_b, self.bias_b)
        out_a = UavReference(ra.pos + sa, ra.vel + wa, acc_a)
        out_b = UavReference(rb.pos + sb, rb.vel + wb, acc_b)
        length_err = float(np.hypot(*d)) - ref.L
        return KeeperOutput(out_a, out_b, ref, corr.error, length_err)

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self.integral_u = np.zeros(2)
