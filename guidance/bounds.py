"""Settling-time bounds of the theorems, as printed and as corrected (docs/errata.md).

Thm stat_amr (eq:Tr), Thm stat_amtheta (ch8_eq:T_theta), Thm man_amr (eq:Tr_prime),
Thm man_amtheta (ch8_eq:T_theta_prime) and the link theorem. The maneuvering bounds as
printed omit the platform's acceleration; corrected they are
``1/((K - d)(Ups - 1)) + 1/(K M - d)`` for the reaching phase. For the LOS rate the
disturbance is a_ptheta/r, so the bound exists only for r above the validity radius
``a_ptheta_max e^(lam5/2e) / K4``; we evaluate it for r >= `R_REF_LOS_RATE`.
All bounds assume unlimited acceleration: with the limits of docs/limits.md they are
loose for the range and can be exceeded for the LOS rate (the tangential command
K4 r sig(S3) is far above the limit at long range).
"""

from __future__ import annotations

import math
from typing import Any

from guidance.fixed_time import reaching_bound, sliding_bound
from guidance.gains import Gains

R_REF_LOS_RATE = 1.0  # m, range down to which the corrected LOS-rate bound is evaluated


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def stationary_bounds(g: Gains) -> dict[str, Any]:
    reach_r = reaching_bound(g.K1, g.lam2, g.mu2)
    slide_r = sliding_bound(g.beta1, g.lam1, g.mu1)
    reach_t = reaching_bound(g.K2, g.lam4, g.mu4)
    slide_t = sliding_bound(g.beta2, g.lam3, g.mu3)
    return {
        "T_r_reach": reach_r,
        "T_r": reach_r + slide_r,
        "T_theta_reach": reach_t,
        "T_theta": reach_t + slide_t,
    }


def maneuvering_bounds(g: Gains, a_p_max: float) -> dict[str, Any]:
    slide_r = sliding_bound(g.beta1, g.lam1, g.mu1)
    printed_reach = reaching_bound(g.K3, g.lam2, g.mu2)
    corr_reach = reaching_bound(g.K3, g.lam2, g.mu2, a_p_max)
    los_printed = reaching_bound(g.K4, g.lam5, g.mu5)
    r_valid = g.los_rate_validity_radius(a_p_max)
    los_corr = reaching_bound(g.K4, g.lam5, g.mu5, a_p_max / R_REF_LOS_RATE)
    return {
        "T_r_prime_reach_printed": printed_reach,
        "T_r_prime_printed": printed_reach + slide_r,
        "T_r_prime_reach": _finite(corr_reach),
        "T_r_prime": _finite(corr_reach + slide_r),
        "T_theta_prime_printed": los_printed,
        "T_theta_prime": _finite(los_corr),
        "T_theta_prime_r_ref_m": R_REF_LOS_RATE,
        "K4_validity_radius_m": r_valid,
    }


def link_bound(g: Gains) -> dict[str, float]:
    reach = reaching_bound(g.K5, g.lam7, g.mu7)
    return {"T_xi_reach": reach, "T_xi": reach + sliding_bound(g.beta3, g.lam6, g.mu6)}


def theorem_bounds(case: Any) -> dict[str, Any]:
    """Every bound that applies to the case (seconds; None where it does not exist)."""
    g = case.gains
    out = stationary_bounds(g) if case.kind == "stationary" else maneuvering_bounds(g, case.a_p_max)
    out.update(link_bound(g))
    out["assumes_unlimited_acceleration"] = True
    return out
