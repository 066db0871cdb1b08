"""The summary (docs/summary-schema.md) of a *flown* engagement, from its recorded time series.

The reference simulator accumulates its metrics online; a flight (bridge, PIL) records
one sample per guidance cycle instead and is summarised here with the same field names
and definitions: the delivery ends at the terminal gate (the planar landing), the
landing-angle error is U's heading there against theta_d (stationary) or the platform's
heading (maneuvering), convergence times use eps = 0.001 (first entry, and from the
sample after the last violation). Series are numpy arrays named as in `guidance.sim`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from guidance.bounds import theorem_bounds
from guidance.engagement import wrap
from guidance.scenarios import Case
from guidance.sim import EPS_SURFACE, FLAGS, TAIL_S


def _conv(t: np.ndarray, s: np.ndarray, t_end: float, dt: float) -> tuple[Any, Any]:
    inside = np.abs(s) < EPS_SURFACE
    if not np.any(inside):
        return None, None
    first = float(t[np.argmax(inside)])
    out = np.flatnonzero(~inside)
    if out.size == 0:
        return first, first
    last_out = float(t[out[-1]])
    return first, (None if last_out + dt > t_end - 1e-12 else last_out + dt)


def summarize(
    case: Case, series: dict[str, np.ndarray], delivered: bool, outcome: str, dt: float
) -> dict[str, Any]:
    """The summary dict (same schema as `tandem sim`) of one flown engagement."""
    t = np.asarray(series.get("t", []), dtype=float)
    n = int(t.size)
    base: dict[str, Any] = {
        "scenario": case.scenario,
        "case": case.name,
        "kind": case.kind,
        "law": case.law,
        "outcome": outcome,
        "landed": bool(delivered),
        "params": case.params(),
        "bounds_s": theorem_bounds(case),
        "steps": n,
    }
    if n == 0:
        return {**base, "soft": False, "t_land_s": None, "t_end_s": 0.0}
    s = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    i = n - 1
    t_end = float(t[i])
    dvx, dvy = s["vx_p"][i] - s["vx_u"][i], s["vy_p"][i] - s["vy_u"][i]
    v_rel = float(math.hypot(dvx, dvy))
    psi_u = math.atan2(s["vy_u"][i], s["vx_u"][i])
    if case.kind == "stationary":
        angle_err = float(wrap(psi_u - case.theta_d))
        los_err: float | None = math.degrees(float(s["rho"][i]))
    else:
        angle_err = float(wrap(psi_u - math.atan2(s["vy_p"][i], s["vx_p"][i])))
        los_err = None
    a2 = s["a_ux"] ** 2 + s["a_uy"] ** 2
    duration = max(t_end, dt)
    tail = t >= t_end - TAIL_S

    def tail_max(key: str) -> float:
        return float(np.max(np.abs(s[key][tail])))

    def peak(*keys: str) -> list[float]:
        return [float(np.max(np.abs(s[k]))) for k in keys]

    def speed(vx: str, vy: str) -> float:
        return float(np.max(np.hypot(s[vx], s[vy])))

    s1_enter, s1_stay = _conv(t, s["S1"], t_end, dt)
    sl_enter, sl_stay = _conv(t, s["S_los"], t_end, dt)
    s_los_name = "S2" if case.kind == "stationary" else "S3"
    tv = np.abs(np.diff(s["a_ux"])) + np.abs(np.diff(s["a_uy"]))
    return {
        **base,
        "soft": bool(delivered and v_rel < case.sim.soft_speed),
        "t_land_s": t_end if delivered else None,
        "t_end_s": t_end,
        "r_final_m": float(s["r"][i]),
        "v_rel_final_mps": v_rel,
        "touchdown_speed_mps": float(-s["r_dot"][i]) if delivered else None,
        "landing_angle_error_deg": math.degrees(angle_err),
        "los_error_deg": los_err,
        "link_error_deg": math.degrees(float(s["e_xi"][i])),
        "peak_accel_mps2": {
            "U": peak("a_ux", "a_uy"),
            "A": peak("a_ax", "a_ay"),
            "B": peak("a_bx", "a_by"),
        },
        "peak_speed_mps": {
            "U": speed("vx_u", "vy_u"),
            "A": speed("vx_a", "vy_a"),
            "B": speed("vx_b", "vy_b"),
        },
        "limit_active_fraction": {f[4:]: float(np.mean(s[f])) for f in FLAGS if f in s},
        "metrics": {
            "T_s1_s": s1_stay,
            "T_s1_enter_s": s1_enter,
            "T_s2_s": sl_stay,
            "T_s2_enter_s": sl_enter,
            "surface_los": s_los_name,
            "RMSE_r_m": float(np.sqrt(np.mean(s["r"] ** 2))),
            "RMSE_rho_deg": math.degrees(float(np.sqrt(np.mean(s["rho"] ** 2))))
            if case.kind == "stationary"
            else None,
            "IACE": float(np.sum(np.sqrt(a2)) * dt),
            "ISCE": float(np.sum(a2) * dt),
            "E_A": float(np.sum(s["a_ax"] ** 2 + s["a_ay"] ** 2) * dt),
            "E_B": float(np.sum(s["a_bx"] ** 2 + s["a_by"] ** 2) * dt),
            "TV_aU_per_s": float(np.sum(tv)) / duration,
        },
        "residual": {
            "window_s": TAIL_S,
            f"{s_los_name}_max": tail_max("S_los"),
            "S_xi_max": tail_max("S_xi"),
            "e_xi_max_deg": math.degrees(tail_max("e_xi")),
        },
    }


R_LOS_MIN = 0.1  # m, z2 is judged where the range is at least this


def flight_discrepancy(case: Case, series: dict[str, np.ndarray]) -> dict[str, Any]:
    """z1 (range), z2 (LOS-angle error), z3 (link error) of a flight against the reference
    simulation of the same case started from the flight's state at engagement.

    Sample k of both is engagement time k dt; compared over their common length. The LOS
    angle is ill-conditioned as r -> 0 (a 0.1 mm offset at 1 cm range is 0.6 deg), so
    `max_abs` takes z2 where the simulated range is at least `R_LOS_MIN`; `max_abs_all`
    is over every sample.
    """
    from dataclasses import replace

    from guidance.scenarios import Initial
    from guidance.sim import simulate

    s = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    if s.get("t") is None or s["t"].size == 0:
        raise ValueError("series: empty, nothing to compare")
    ini = Initial(
        p_u=np.array([s["x_u"][0], s["y_u"][0]]),
        v_u=np.array([s["vx_u"][0], s["vy_u"][0]]),
        xi=float(s["xi"][0]),
        omega=float(s["omega"][0]),
        p_p=np.array([s["x_p"][0], s["y_p"][0]]),
        v_p=np.array([s["vx_p"][0], s["vy_p"][0]]),
    )
    ref = simulate(replace(case, initial=ini)).series
    n = min(s["t"].size, ref["t"].size - 1)
    if case.kind == "stationary":
        los_f, los_s = s["rho"][:n], ref["rho"][:n]
    else:
        los_f, los_s = s["theta"][:n], ref["theta"][:n]
    z1 = s["r"][:n] - ref["r"][:n]
    z2 = np.degrees(wrap(los_f - los_s))
    z3 = np.degrees(wrap(s["e_xi"][:n] - ref["e_xi"][:n]))
    far = ref["r"][:n] >= R_LOS_MIN
    return {
        "t": s["t"][:n],
        "z1_m": z1,
        "z2_deg": z2,
        "z3_deg": z3,
        "max_abs": {
            "z1_m": float(np.max(np.abs(z1))),
            "z2_deg": float(np.max(np.abs(z2[far]))) if np.any(far) else 0.0,
            "z3_deg": float(np.max(np.abs(z3))),
        },
        "max_abs_all": {
            "z1_m": float(np.max(np.abs(z1))),
            "z2_deg": float(np.max(np.abs(z2))),
            "z3_deg": float(np.max(np.abs(z3))),
        },
        "r_los_min_m": R_LOS_MIN,
        "samples": int(n),
        "t_land_sim_s": float(ref["t"][-1]),
    }
