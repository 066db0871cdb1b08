"""What a multirotor can really fly: the achievable horizontal envelope (beyond the paper).

The paper's limits (docs/limits.md, `guidance.limits.Limits`) are a speed v_max and an
acceleration a_max per vehicle. An autopilot's configured limits (PX4 MPC_XY_VEL_MAX,
MPC_ACC_HOR_MAX) say nothing about what the airframe can do: a multirotor tilted to its
limit tilt_max has g tan(tilt_max) of horizontal acceleration, and linear drag k (drag
force / mass, 1/s) takes k v of it at speed v. What is left for guidance at speed v:

    a_avail(v) = min(g tan(tilt_max), g sqrt((T/W)^2 - 1)) - k v

A mission fits when its worst case does: a_max + k v_max <= eta a_lat, eta < 1 keeping
headroom for the autopilot's own feedback and the formation corrections (`fit_limits`).
When it does not, v_max and a_max are scaled down together (the budget's fractions k_M,
k_alpha, k_omega are kept, so the link's share shrinks with them) and the caller is told
by how much; a mission the derated envelope cannot serve (a platform faster than U may
fly, or accelerating harder) is refused with the numbers (`check_mission`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from guidance.limits import Envelope, Limits

G = 9.80665
ETA = 0.7  # share of the lateral acceleration the guidance may plan with


class EnvelopeError(ValueError):
    """The mission is beyond what the vehicles can fly (the message has the numbers)."""


@dataclass(frozen=True)
class VehicleCapability:
    """One vehicle's horizontal capability (from its parameters or identified in flight).

    tilt_max_deg: limit tilt (PX4 MPC_TILTMAX_AIR); drag_per_s: linear drag over mass
    (SIH_KDV / SIH_MASS), 0 when unknown; v_limit, a_limit: the autopilot's configured
    horizontal limits (MPC_XY_VEL_MAX, MPC_ACC_HOR_MAX), inf when none; thrust_to_weight:
    maximum thrust over weight, None when unknown (then the tilt alone bounds)."""

    tilt_max_deg: float
    drag_per_s: float = 0.0
    v_limit: float = math.inf
    a_limit: float = math.inf
    thrust_to_weight: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        t = self.tilt_max_deg
        if not (math.isfinite(t) and 0.0 < t < 90.0):
            raise ValueError(f"tilt_max_deg: must be in (0, 90) deg (got {t!r})")
        k = self.drag_per_s
        if not (math.isfinite(k) and k >= 0.0):
            raise ValueError(f"drag_per_s: must be finite and >= 0 (got {k!r})")
        for n in ("v_limit", "a_limit"):
            v = getattr(self, n)
            if math.isnan(v) or v <= 0.0:
                raise ValueError(f"{n}: must be > 0 (got {v!r})")
        tw = self.thrust_to_weight
        if tw is not None and not (math.isfinite(tw) and tw > 1.0):
            raise ValueError(f"thrust_to_weight: must be finite and > 1 (got {tw!r})")

    @property
    def a_lateral(self) -> float:
        """Horizontal acceleration at the tilt (and thrust) limit, holding altitude."""
        a = G * math.tan(math.radians(self.tilt_max_deg))
        if self.thrust_to_weight is not None:
            a = min(a, G * math.sqrt(self.thrust_to_weight**2 - 1.0))
        return a

    def a_available(self, v: float) -> float:
        """Horizontal acceleration left at speed v after drag (may be < 0 past top speed)."""
        return self.a_lateral - self.drag_per_s * abs(v)

    @property
    def top_speed(self) -> float:
        """Speed at which drag takes all of a_lateral (inf without drag)."""
        return math.inf if self.drag_per_s == 0.0 else self.a_lateral / self.drag_per_s


@dataclass(frozen=True)
class EnvelopeFit:
    """The limits to fly with and why (`fit_limits`)."""

    limits: Limits
    requested: Limits
    a_lateral: float  # m/s^2, the weakest vehicle's (times eta: the planning budget)
    drag_per_s: float  # 1/s, the draggiest vehicle's
    eta: float
    derated: bool
    notes: tuple[str, ...]

    @property
    def budget(self) -> float:
        """eta a_lateral: what a_max + k v_max may use."""
        return self.eta * self.a_lateral

    def as_dict(self) -> dict[str, object]:
        return {
            "v_max_mps": self.limits.v_max,
            "a_max_mps2": self.limits.a_max,
            "requested_v_max_mps": self.requested.v_max,
            "requested_a_max_mps2": self.requested.a_max,
            "a_lateral_mps2": self.a_lateral,
            "drag_per_s": self.drag_per_s,
            "eta": self.eta,
            "derated": self.derated,
            "notes": list(self.notes),
        }


def fit_limits(limits: Limits, caps: Sequence[VehicleCapability], eta: float = ETA) -> EnvelopeFit:
    """`limits` brought inside every vehicle's capability: a_max + k v_max <= eta a_lat.

    First each limit is capped by the autopilots' configured ones (v_limit, a_limit); if
    the worst case still asks more than eta a_lat, v_max and a_max are scaled by the same
    factor s = eta a_lat / (a_max + k v_max)."""
    if not caps:
        raise ValueError("caps: need at least one vehicle")
    if not (math.isfinite(eta) and 0.0 < eta <= 1.0):
        raise ValueError(f"eta: must be in (0, 1] (got {eta!r})")
    a_lat = min(c.a_lateral for c in caps)
    k = max(c.drag_per_s for c in caps)
    v_lim = min(c.v_limit for c in caps)
    a_lim = min(c.a_limit for c in caps)
    v, a = limits.v_max, limits.a_max
    notes: list[str] = []
    if v > v_lim:
        notes.append(f"v_max {v:g} -> {v_lim:g} m/s (the autopilot's limit)")
        v = v_lim
    if a > a_lim:
        notes.append(f"a_max {a:g} -> {a_lim:g} m/s^2 (the autopilot's limit)")
        a = a_lim
    budget = eta * a_lat
    need = a + k * v
    if need > budget:
        s = budget / need
        notes.append(
            f"a_max + k v_max = {a:.3g} + {k:.3g} x {v:.3g} = {need:.3g} m/s^2 exceeds "
            f"{eta:g} x {a_lat:.3g} = {budget:.3g} m/s^2 (tilt {_tilt(caps):g} deg, drag "
            f"{k:g} /s): v_max and a_max scaled by {s:.3f} to {s * v:.3g} m/s, {s * a:.3g} m/s^2"
        )
        v, a = s * v, s * a
    fitted = replace(limits, v_max=v, a_max=a)
    derated = (v, a) != (limits.v_max, limits.a_max)
    return EnvelopeFit(fitted, limits, a_lat, k, eta, derated, tuple(notes))


def check_mission(
    envelope: Envelope, platform_speed: float, platform_accel: float, margin: float = 1.0
) -> None:
    """EnvelopeError unless U may fly faster and accelerate harder than `margin` times the
    platform (a platform U cannot outrun is never caught)."""
    if platform_speed * margin >= envelope.v_u_max:
        raise EnvelopeError(
            f"platform speed {platform_speed:g} m/s: U may fly only {envelope.v_u_max:.3g} m/s "
            f"(needs more than {margin:g} x the platform's)"
        )
    if platform_accel * margin >= envelope.a_u_max:
        raise EnvelopeError(
            f"platform acceleration {platform_accel:g} m/s^2: U may use only "
            f"{envelope.a_u_max:.3g} m/s^2 (needs more than {margin:g} x the platform's)"
        )


def _tilt(caps: Sequence[VehicleCapability]) -> float:
    return min(c.tilt_max_deg for c in caps)
