"""The reference simulator (docs/simulation.md), batched over runs.

Fixed step dt with commands held over the step. U and the link are double integrators
integrated exactly for the held (limited) input: velocity by the applied acceleration,
position by the trapezoid of velocities; the speed limits act as in
`guidance.limits.limit_speed` / `limit_rate`. The platform follows its maneuver by RK4.
A run is landed when r < r_land (the laws are never evaluated there), times out at t_max,
and fails on any non-finite state. Runs that end leave the active set and keep their
final state.

`simulate_batch` advances N runs of one plan at once (numpy over runs) and returns their
summaries (docs/summary-schema.md); `simulate` is the one-run case with the full time series.
Metrics accumulate online, so a 10,000-run study keeps no full time series in memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from guidance.allocation import uav_accelerations, uav_positions, uav_velocities
from guidance.bounds import theorem_bounds
from guidance.controller import Decision, Plan, decide
from guidance.engagement import heading, relative_state, wrap
from guidance.platform import ManeuverBatch, rk4_step
from guidance.scenarios import Case

EPS_SURFACE = 1e-3  # the paper's epsilon for convergence times of S1, S2
TAIL_S = 3.0  # s, trailing window for residual oscillation of S2/S3, S_xi, rho, e_xi

SERIES = (
    "t", "x_u", "y_u", "vx_u", "vy_u", "x_a", "y_a", "vx_a", "vy_a", "x_b", "y_b", "vx_b",
    "vy_b", "x_p", "y_p", "vx_p", "vy_p", "r", "theta", "r_dot", "theta_dot", "rho", "psi_u",
    "S1", "S_los", "S_xi", "e_xi", "xi", "omega", "a_ux_cmd", "a_uy_cmd", "a_ur_cmd",
    "a_ut_cmd", "a_ux", "a_uy", "alpha_cmd", "alpha", "a_ax_cmd", "a_ay_cmd", "a_bx_cmd",
    "a_by_cmd", "a_ax", "a_ay", "a_bx", "a_by", "bias", "lim_radial", "lim_tangential",
    "lim_speed", "lim_alpha", "lim_omega",
)  # fmt: skip
FLAGS = ("lim_radial", "lim_tangential", "lim_speed", "lim_alpha", "lim_omega")


@dataclass
class SimResult:
    """One run: its case, summary (docs/summary-schema.md) and, if recorded, the time series."""

    case: Case
    summary: dict[str, Any]
    series: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def landed(self) -> bool:
        return bool(self.summary["landed"])


class _Acc:
    """Online accumulators of the metrics, one entry per run (original index)."""

    def __init__(self, n: int, tail: int) -> None:
        z = np.zeros(n)
        self.samples = np.zeros(n, dtype=np.int64)
        self.sum_r2, self.sum_rho2 = z.copy(), z.copy()
        self.iace, self.isce, self.e_a, self.e_b = z.copy(), z.copy(), z.copy(), z.copy()
        self.tv_u, self.tv_alpha = z.copy(), z.copy()
        self.prev_ax = np.full(n, np.nan)
        self.prev_ay = np.full(n, np.nan)
        self.prev_alpha = np.full(n, np.nan)
        self.peak_acc = {k: np.zeros((n, 2)) for k in ("U", "A", "B")}
        self.peak_speed = {k: z.copy() for k in ("U", "A", "B")}
        self.flag_counts = {k: np.zeros(n, dtype=np.int64) for k in FLAGS}
        self.s1_enter, self.slos_enter = np.full(n, np.nan), np.full(n, np.nan)
        self.s1_last_out, self.slos_last_out = np.full(n, -1.0), np.full(n, -1.0)
        self.tail = tail
        self.ring = {k: np.zeros((n, tail), dtype=np.float32) for k in _TAIL}
        self.ring_n = np.zeros(n, dtype=np.int64)


_TAIL = ("S_los", "S_xi", "rho", "e_xi", "omega")


def _initial_arrays(cases: list[Case]) -> dict[str, np.ndarray]:
    ini = [c.initial for c in cases]
    return {
        "xu": np.array([i.p_u[0] for i in ini]),
        "yu": np.array([i.p_u[1] for i in ini]),
        "vxu": np.array([i.v_u[0] for i in ini]),
        "vyu": np.array([i.v_u[1] for i in ini]),
        "xi": np.array([i.xi for i in ini]),
        "omega": np.array([i.omega for i in ini]),
        "xp": np.array([i.p_p[0] for i in ini]),
        "yp": np.array([i.p_p[1] for i in ini]),
        "vxp": np.array([i.v_p[0] for i in ini]),
        "vyp": np.array([i.v_p[1] for i in ini]),
        "bias": np.zeros(len(cases)),
        "theta_d": np.array([c.theta_d for c in cases]),
    }


def _check_same_plan(cases: list[Case]) -> Plan:
    plan = Plan.from_case(cases[0])
    for c in cases[1:]:
        other = Plan.from_case(c)
        if replace(other, a_p_max=plan.a_p_max) != plan or c.sim != cases[0].sim:
            raise ValueError(
                f"cases: a batch must share kind, law, gains, limits, link and sim settings "
                f"({c.name!r} differs from {cases[0].name!r})"
            )
    return plan


def simulate_batch(
    cases: list[Case],
    record: bool = False,
    trajectory_every: int = 0,
) -> list[SimResult]:
    """Run every case to landing, time-out or failure; one implementation for N >= 1.

    `record` keeps the full time series (for a few runs); `trajectory_every = k > 0`
    keeps U's position every k steps (for trajectory figures of large studies).
    """
    if not cases:
        return []
    plan = _check_same_plan(cases)
    sim = cases[0].sim
    dt, n = sim.dt, len(cases)
    n_steps = math.floor(sim.t_max / dt + 1e-9)
    tail = max(1, round(TAIL_S / dt))
    st = _initial_arrays(cases)
    man = ManeuverBatch.of([c.maneuver for c in cases])
    a_p_max = np.array([c.a_p_max for c in cases])
    ids = np.arange(n)
    acc = _Acc(n, tail)
    env = plan.envelope
    series: dict[str, np.ndarray] = {}
    if record:
        series = {k: np.full((n, n_steps + 1), np.nan) for k in SERIES}
    traj: list[np.ndarray] = []
    outcome = np.array(["running"] * n, dtype=object)
    end_step = np.zeros(n, dtype=np.int64)
    final: dict[str, np.ndarray] = {
        k: np.full(n, np.nan) for k in ("r", "r_dot", "theta", "vrel", "psi_u", "psi_p", "rho",
                                        "e_xi", "t")
    }  # fmt: skip

    for k in range(n_steps + 1):
        t = k * dt
        r, theta, r_dot, _ = relative_state(
            st["xu"], st["yu"], st["vxu"], st["vyu"], st["xp"], st["yp"], st["vxp"], st["vyp"]
        )
        finite = np.isfinite(r) & np.isfinite(st["vxu"]) & np.isfinite(st["omega"])
        landed = finite & (r < sim.r_land)
        timeout = finite & ~landed & (k == n_steps)
        stop = landed | timeout | ~finite
        if np.any(stop):
            sel = np.flatnonzero(stop)
            oid = ids[sel]
            outcome[oid] = np.where(landed[sel], "landed", np.where(timeout[sel], "timeout",
                                                                        "non-finite"))  # fmt: skip
            end_step[oid] = k
            dvx = st["vxp"][sel] - st["vxu"][sel]
            dvy = st["vyp"][sel] - st["vyu"][sel]
            final["t"][oid] = t
            final["r"][oid] = r[sel]
            final["r_dot"][oid] = r_dot[sel]
            final["theta"][oid] = theta[sel]
            final["vrel"][oid] = np.hypot(dvx, dvy)
            final["psi_u"][oid] = heading(st["vxu"][sel], st["vyu"][sel])
            final["psi_p"][oid] = heading(st["vxp"][sel], st["vyp"][sel])
            final["rho"][oid] = wrap(theta[sel] - st["theta_d"][sel])
            final["e_xi"][oid] = wrap(st["xi"][sel] - plan.xi_d)
            if record:
                _record_final_state(series, st, sel, oid, k, plan)
            keep = ~stop
            ids = ids[keep]
            st = {key: v[keep] for key, v in st.items()}
            man = man.take(keep)
            a_p_max = a_p_max[keep]
            if ids.size == 0:
                break
        step_plan = replace(plan, a_p_max=a_p_max) if plan.uses_bias else plan
        d = decide(
            step_plan, st["xu"], st["yu"], st["vxu"], st["vyu"], st["xi"], st["omega"],
            st["xp"], st["yp"], st["vxp"], st["vyp"], st["theta_d"], st["bias"],
        )  # fmt: skip
        _accumulate(acc, ids, d, st, t, plan, dt)
        if record:
            _record(series, ids, k, t, d, st, plan)
        if trajectory_every and k % trajectory_every == 0:
            row = np.full((n, 2), np.nan)
            row[ids, 0], row[ids, 1] = st["xu"], st["yu"]
            traj.append(row)
        # integrate U and the link exactly for the held input (docs/simulation.md)
        st["xu"] = st["xu"] + 0.5 * (st["vxu"] + d.vx_next) * dt
        st["yu"] = st["yu"] + 0.5 * (st["vyu"] + d.vy_next) * dt
        st["vxu"], st["vyu"] = d.vx_next, d.vy_next
        st["xi"] = st["xi"] + 0.5 * (st["omega"] + d.omega_next) * dt
        st["omega"] = d.omega_next
        st["bias"] = d.bias_next
        st["xp"], st["yp"], st["vxp"], st["vyp"] = rk4_step(
            st["xp"], st["yp"], st["vxp"], st["vyp"], man, dt
        )

    results = []
    for i, c in enumerate(cases):
        summ = _summary(c, plan, acc, final, outcome, end_step, i, dt, env)
        res = SimResult(case=c, summary=summ)
        if record:
            m = int(end_step[i]) + 1
            res.series = {key: v[i, :m].copy() for key, v in series.items()}
        if trajectory_every:
            res.series["traj_xy"] = np.array([row[i] for row in traj])
        results.append(res)
    return results


def simulate(case: Case, record: bool = True) -> SimResult:
    """Run one case with its full time series (the reference simulator)."""
    return simulate_batch([case], record=record)[0]


def _accumulate(
    acc: _Acc,
    ids: np.ndarray,
    d: Decision,
    st: dict[str, np.ndarray],
    t: float,
    plan: Plan,
    dt: float,
) -> None:
    acc.samples[ids] += 1
    acc.sum_r2[ids] += d.r * d.r
    if plan.kind == "stationary":
        acc.sum_rho2[ids] += d.rho * d.rho
    a2 = d.a_ux * d.a_ux + d.a_uy * d.a_uy
    acc.iace[ids] += np.sqrt(a2) * dt
    acc.isce[ids] += a2 * dt
    acc.e_a[ids] += (d.a_a[..., 0] ** 2 + d.a_a[..., 1] ** 2) * dt
    acc.e_b[ids] += (d.a_b[..., 0] ** 2 + d.a_b[..., 1] ** 2) * dt
    px, py, pw = acc.prev_ax[ids], acc.prev_ay[ids], acc.prev_alpha[ids]
    acc.tv_u[ids] += np.nan_to_num(np.abs(d.a_ux - px) + np.abs(d.a_uy - py))
    acc.tv_alpha[ids] += np.nan_to_num(np.abs(d.alpha - pw))
    acc.prev_ax[ids], acc.prev_ay[ids], acc.prev_alpha[ids] = d.a_ux, d.a_uy, d.alpha
    for key, a in (("U", np.stack([d.a_ux, d.a_uy], -1)), ("A", d.a_a), ("B", d.a_b)):
        acc.peak_acc[key][ids] = np.maximum(acc.peak_acc[key][ids], np.abs(a))
    v_a, v_b = uav_velocities(
        np.stack([st["vxu"], st["vyu"]], -1), st["xi"], st["omega"], plan.L, plan.sigma
    )
    for key, sp in (
        ("U", np.hypot(st["vxu"], st["vyu"])),
        ("A", np.hypot(v_a[..., 0], v_a[..., 1])),
        ("B", np.hypot(v_b[..., 0], v_b[..., 1])),
    ):
        acc.peak_speed[key][ids] = np.maximum(acc.peak_speed[key][ids], sp)
    for f in FLAGS:
        acc.flag_counts[f][ids] += getattr(d, f)
    for s, enter, last_out in (
        (d.S1, acc.s1_enter, acc.s1_last_out),
        (d.S_los, acc.slos_enter, acc.slos_last_out),
    ):
        inside = np.abs(s) < EPS_SURFACE
        first = inside & np.isnan(enter[ids])
        enter[ids[first]] = t
        out = ~inside
        last_out[ids[out]] = t
    slot = acc.ring_n[ids] % acc.tail
    for key, v in (
        ("S_los", d.S_los), ("S_xi", d.S_xi), ("rho", d.rho), ("e_xi", d.e_xi),
        ("omega", st["omega"]),
    ):  # fmt: skip
        acc.ring[key][ids, slot] = v
    acc.ring_n[ids] += 1


def _record(
    series: dict[str, np.ndarray],
    ids: np.ndarray,
    k: int,
    t: float,
    d: Decision,
    st: dict[str, np.ndarray],
    plan: Plan,
) -> None:
    p_u = np.stack([st["xu"], st["yu"]], -1)
    v_u = np.stack([st["vxu"], st["vyu"]], -1)
    p_a, p_b = uav_positions(p_u, st["xi"], plan.L, plan.sigma)
    v_a, v_b = uav_velocities(v_u, st["xi"], st["omega"], plan.L, plan.sigma)
    a_a_cmd, a_b_cmd = uav_accelerations(
        np.stack([d.a_ux_cmd, d.a_uy_cmd], -1), st["xi"], st["omega"], d.alpha_cmd, plan.L,
        plan.sigma,
    )  # fmt: skip
    vals = {
        "t": t, "x_u": st["xu"], "y_u": st["yu"], "vx_u": st["vxu"], "vy_u": st["vyu"],
        "x_a": p_a[..., 0], "y_a": p_a[..., 1], "vx_a": v_a[..., 0], "vy_a": v_a[..., 1],
        "x_b": p_b[..., 0], "y_b": p_b[..., 1], "vx_b": v_b[..., 0], "vy_b": v_b[..., 1],
        "x_p": st["xp"], "y_p": st["yp"], "vx_p": st["vxp"], "vy_p": st["vyp"], "r": d.r,
        "theta": d.theta, "r_dot": d.r_dot, "theta_dot": d.theta_dot, "rho": d.rho,
        "psi_u": heading(st["vxu"], st["vyu"]), "S1": d.S1, "S_los": d.S_los, "S_xi": d.S_xi,
        "e_xi": d.e_xi, "xi": st["xi"], "omega": st["omega"], "a_ux_cmd": d.a_ux_cmd,
        "a_uy_cmd": d.a_uy_cmd, "a_ur_cmd": d.a_ur_cmd, "a_ut_cmd": d.a_ut_cmd, "a_ux": d.a_ux,
        "a_uy": d.a_uy, "alpha_cmd": d.alpha_cmd, "alpha": d.alpha,
        "a_ax_cmd": a_a_cmd[..., 0], "a_ay_cmd": a_a_cmd[..., 1], "a_bx_cmd": a_b_cmd[..., 0],
        "a_by_cmd": a_b_cmd[..., 1], "a_ax": d.a_a[..., 0], "a_ay": d.a_a[..., 1],
        "a_bx": d.a_b[..., 0], "a_by": d.a_b[..., 1], "bias": st["bias"],
    }  # fmt: skip
    for f in FLAGS:
        vals[f] = getattr(d, f)
    for key, v in vals.items():
        series[key][ids, k] = v


def _record_final_state(
    series: dict[str, np.ndarray],
    st: dict[str, np.ndarray],
    sel: np.ndarray,
    oid: np.ndarray,
    k: int,
    plan: Plan,
) -> None:
    """The last sample of an ended run: its state (no command is computed at r < r_land)."""
    sub = {key: v[sel] for key, v in st.items()}
    p_u = np.stack([sub["xu"], sub["yu"]], -1)
    v_u = np.stack([sub["vxu"], sub["vyu"]], -1)
    p_a, p_b = uav_positions(p_u, sub["xi"], plan.L, plan.sigma)
    v_a, v_b = uav_velocities(v_u, sub["xi"], sub["omega"], plan.L, plan.sigma)
    r, theta, r_dot, theta_dot = relative_state(
        sub["xu"], sub["yu"], sub["vxu"], sub["vyu"], sub["xp"], sub["yp"], sub["vxp"],
        sub["vyp"],
    )  # fmt: skip
    vals = {
        "t": k * plan.dt, "x_u": sub["xu"], "y_u": sub["yu"], "vx_u": sub["vxu"],
        "vy_u": sub["vyu"], "x_a": p_a[..., 0], "y_a": p_a[..., 1], "vx_a": v_a[..., 0],
        "vy_a": v_a[..., 1], "x_b": p_b[..., 0], "y_b": p_b[..., 1], "vx_b": v_b[..., 0],
        "vy_b": v_b[..., 1], "x_p": sub["xp"], "y_p": sub["yp"], "vx_p": sub["vxp"],
        "vy_p": sub["vyp"], "r": r, "theta": theta, "r_dot": r_dot, "theta_dot": theta_dot,
        "rho": wrap(theta - sub["theta_d"]), "psi_u": heading(sub["vxu"], sub["vyu"]),
        "e_xi": wrap(sub["xi"] - plan.xi_d), "xi": sub["xi"], "omega": sub["omega"],
        "bias": sub["bias"],
    }  # fmt: skip
    for key, v in vals.items():
        series[key][oid, k] = v


def _t_or_none(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _summary(
    c: Case,
    plan: Plan,
    acc: _Acc,
    final: dict[str, np.ndarray],
    outcome: np.ndarray,
    end_step: np.ndarray,
    i: int,
    dt: float,
    env: Any,
) -> dict[str, Any]:
    n = max(int(acc.samples[i]), 1)
    landed = outcome[i] == "landed"
    t_end = float(final["t"][i])
    v_rel = float(final["vrel"][i])
    soft = bool(landed and v_rel < c.sim.soft_speed)
    if c.kind == "stationary":
        angle_err = float(wrap(final["psi_u"][i] - c.theta_d))
        los_err: float | None = math.degrees(float(final["rho"][i]))
    else:
        angle_err = float(wrap(final["psi_u"][i] - final["psi_p"][i]))
        los_err = None

    def conv(enter: np.ndarray, last_out: np.ndarray) -> tuple[float | None, float | None]:
        first = _t_or_none(float(enter[i]))
        lo = float(last_out[i])
        # stays below eps from the sample after its last violation, if that is before the end
        stay = None if first is None or lo + dt > t_end - 1e-12 else lo + dt
        if first is not None and lo < 0.0:
            stay = first
        return first, stay

    s1_enter, s1_stay = conv(acc.s1_enter, acc.s1_last_out)
    sl_enter, sl_stay = conv(acc.slos_enter, acc.slos_last_out)
    m = int(min(acc.ring_n[i], acc.tail))
    tail = {key: acc.ring[key][i, :m].astype(float) for key in _TAIL}

    def tail_max(key: str) -> float | None:
        return float(np.max(np.abs(tail[key]))) if m else None

    duration = max(t_end, dt)
    fractions = {f[4:]: float(acc.flag_counts[f][i]) / n for f in FLAGS}
    peak_acc = {k: [float(x) for x in acc.peak_acc[k][i]] for k in ("U", "A", "B")}
    peak_speed = {k: float(acc.peak_speed[k][i]) for k in ("U", "A", "B")}
    a_max = c.limits.a_max
    exceeded = any(x > a_max + 1e-9 for k in ("A", "B") for x in peak_acc[k]) or any(
        peak_speed[k] > c.limits.v_max + 1e-9 for k in ("A", "B")
    )
    s_los_name = "S2" if c.kind == "stationary" else "S3"
    return {
        "scenario": c.scenario,
        "case": c.name,
        "kind": c.kind,
        "law": c.law,
        "outcome": str(outcome[i]),
        "landed": bool(landed),
        "soft": soft,
        "limits_exceeded": bool(exceeded),
        "t_land_s": t_end if landed else None,
        "t_end_s": t_end,
        "r_final_m": float(final["r"][i]),
        "v_rel_final_mps": v_rel,
        "touchdown_speed_mps": float(-final["r_dot"][i]) if landed else None,
        "landing_angle_error_deg": math.degrees(angle_err),
        "los_error_deg": los_err,
        "link_error_deg": math.degrees(float(final["e_xi"][i])),
        "peak_accel_mps2": peak_acc,
        "peak_speed_mps": peak_speed,
        "limit_active_fraction": fractions,
        "metrics": {
            "T_s1_s": s1_stay,
            "T_s1_enter_s": s1_enter,
            "T_s2_s": sl_stay,
            "T_s2_enter_s": sl_enter,
            "surface_los": s_los_name,
            "RMSE_r_m": math.sqrt(float(acc.sum_r2[i]) / n),
            "RMSE_rho_deg": math.degrees(math.sqrt(float(acc.sum_rho2[i]) / n))
            if c.kind == "stationary"
            else None,
            "IACE": float(acc.iace[i]),
            "ISCE": float(acc.isce[i]),
            "E_A": float(acc.e_a[i]),
            "E_B": float(acc.e_b[i]),
            "TV_aU_per_s": float(acc.tv_u[i]) / duration,
            "TV_alpha_per_s": float(acc.tv_alpha[i]) / duration,
        },
        "residual": {
            "window_s": TAIL_S,
            f"{s_los_name}_max": tail_max("S_los"),
            "S_xi_max": tail_max("S_xi"),
            "rho_max_deg": math.degrees(tail_max("rho") or 0.0) if c.kind == "stationary" else None,
            "e_xi_max_deg": math.degrees(tail_max("e_xi") or 0.0),
            "omega_max_dps": math.degrees(tail_max("omega") or 0.0),
        },
        "bounds_s": theorem_bounds(c),
        "params": c.params(),
        "steps": int(end_step[i]),
    }
