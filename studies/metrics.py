"""The paper's eight performance indices (docs/metrics.md), offline on a time series.

Section "Comparative performance analysis" of the paper, made precise by docs/metrics.md.
Over the samples at which a command was computed (100 Hz, until landing):

* convergence times T(s_r0), T(s_rho0): the first time after which |S1| (resp. |S2|) stays
  below eps = 0.001 until landing ("stay"), and separately the first time it is below eps
  ("enter"); ``None`` means never (the paper law's S2 limit cycle never stays, docs/errata.md);
* RMSE_r = sqrt(mean r^2), RMSE_rho = sqrt(mean rho^2);
* IACE = sum |a_U| dt, ISCE = sum |a_U|^2 dt, E_A = sum |a_A|^2 dt, E_B = sum |a_B|^2 dt,
  all on the applied (limited) accelerations;
* command total variation per second, TV = sum (|d a_UX| + |d a_UY|) / t_end.

The simulator accumulates the same quantities online (`guidance.sim`, so large studies keep
no time series); `metrics_from_series` recomputes them from a recorded run and the tests
hold the two equal. Functions are pure and take numpy arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

EPS_SURFACE = 1e-3  # the paper's epsilon


def convergence_times(
    t: np.ndarray, s: np.ndarray, eps: float = EPS_SURFACE
) -> tuple[float | None, float | None]:
    """(enter, stay) of |s| < eps over the samples (t, s); None where it never happens.

    `enter` is the first sample inside; `stay` the first sample from which every later
    sample is inside. If the only inside samples are after the last one given, there is
    no "stay": a surface that is still outside at the last commanded sample never stayed.
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(s, dtype=float)
    if t.shape != s.shape or t.ndim != 1:
        raise ValueError(f"t, s: must be 1-d arrays of one length (got {t.shape}, {s.shape})")
    inside = np.abs(s) < eps
    if not inside.any():
        return None, None
    enter = float(t[int(np.argmax(inside))])
    outside = np.flatnonzero(~inside)
    if outside.size == 0:
        return enter, float(t[0])
    last_out = int(outside[-1])
    if last_out == t.size - 1:
        return enter, None
    return enter, float(t[last_out + 1])


def rmse(x: np.ndarray) -> float:
    """sqrt(mean x^2)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("x: needs at least one sample")
    return math.sqrt(float(np.mean(x * x)))


def iace(ax: np.ndarray, ay: np.ndarray, dt: float) -> float:
    """Integral of absolute control effort, sum sqrt(a_X^2 + a_Y^2) dt."""
    return float(np.sum(np.hypot(ax, ay)) * dt)


def isce(ax: np.ndarray, ay: np.ndarray, dt: float) -> float:
    """Integral of squared control effort, sum (a_X^2 + a_Y^2) dt (also E_A, E_B)."""
    ax, ay = np.asarray(ax, dtype=float), np.asarray(ay, dtype=float)
    return float(np.sum(ax * ax + ay * ay) * dt)


def total_variation_per_s(ax: np.ndarray, ay: np.ndarray, duration: float) -> float:
    """sum(|a_X[k+1] - a_X[k]| + |a_Y[k+1] - a_Y[k]|) / duration (command chatter)."""
    if not duration > 0.0:
        raise ValueError(f"duration: must be > 0 (got {duration!r})")
    tv = np.sum(np.abs(np.diff(ax))) + np.sum(np.abs(np.diff(ay)))
    return float(tv) / duration


def metrics_from_series(
    series: dict[str, np.ndarray], dt: float, kind: str = "stationary"
) -> dict[str, Any]:
    """The summary's `metrics` recomputed from a recorded run (`guidance.sim.SERIES`).

    RMSE_rho is None on a maneuvering platform (no desired LOS angle). Command samples are
    those with a finite applied acceleration (the last sample of a run is its final state,
    where no command is computed). t_end is the last sample's time.
    """
    t = np.asarray(series["t"], dtype=float)
    cmd = np.isfinite(series["a_ux"])
    if not cmd.any():
        raise ValueError("series: has no commanded sample")
    tc = t[cmd]
    t_end = max(float(t[-1]), dt)

    def pick(key: str) -> np.ndarray:
        return np.asarray(series[key], dtype=float)[cmd]

    s1_enter, s1_stay = convergence_times(tc, pick("S1"))
    s2_enter, s2_stay = convergence_times(tc, pick("S_los"))
    rho = pick("rho")
    ax, ay = pick("a_ux"), pick("a_uy")
    return {
        "T_s1_s": s1_stay,
        "T_s1_enter_s": s1_enter,
        "T_s2_s": s2_stay,
        "T_s2_enter_s": s2_enter,
        "RMSE_r_m": rmse(pick("r")),
        "RMSE_rho_deg": math.degrees(rmse(rho)) if kind == "stationary" else None,
        "IACE": iace(ax, ay, dt),
        "ISCE": isce(ax, ay, dt),
        "E_A": isce(pick("a_ax"), pick("a_ay"), dt),
        "E_B": isce(pick("a_bx"), pick("a_by"), dt),
        "TV_aU_per_s": total_variation_per_s(ax, ay, t_end),
        "TV_alpha_per_s": float(np.sum(np.abs(np.diff(pick("alpha"))))) / t_end,
    }


# The eight indices of the paper's comparison, in its order, with their units.
EIGHT: tuple[tuple[str, str, str], ...] = (
    ("T_s1_s", "T(s_r0)", "s"),
    ("T_s2_s", "T(s_rho0)", "s"),
    ("RMSE_r_m", "RMSE_r", "m"),
    ("RMSE_rho_deg", "RMSE_rho", "deg"),
    ("IACE", "IACE", "m/s"),
    ("ISCE", "ISCE", "m^2/s^3"),
    ("E_A", "E_A", "m^2/s^3"),
    ("E_B", "E_B", "m^2/s^3"),
)
