"""The terminal phase, pure: the delivery gate, tracking the platform while descending onto
it, and touchdown (beyond the paper, whose laws end at delivery).

- The gate (`judge_delivery`), once the guided range is below the terminal radius: soft
  (|v_P - v_U| below the soft speed), landing angle and link angle within `ANGLE_TOL_DEG`,
  LOS error (stationary platform) within `los_terminal_deg`. Judged on the measured UAVs,
  except the landing angle and LOS error, which are the guided formation's (in track mode
  the reference the vehicles track: at ~0.1 m/s a measured heading is tracking noise).
- The descent (`terminal_step`): `guidance.reference.terminal_command` keeps U on the
  platform and the link at xi_d while the altitude reference descends at `descent_mps` to
  `TOUCH_PRESS_M` below the deck (firm contact).
- Touchdown: both vehicles report landed, or the lower one is within 2 cm of the deck;
  the landing counts only if the range is then below `TOUCHDOWN_TOL_M`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from bridge.cycle import Drawn, Engagement, Formation, GuidanceCycle, Measured, drawn
from bridge.links import Setpoint
from guidance.engagement import relative_state, wrap
from guidance.reference import FormationReference, terminal_command
from guidance.scenarios import Case

ANGLE_TOL_DEG = 1.0  # landing-angle and link errors under 1 deg
TOUCHDOWN_TOL_M = 0.1  # horizontal range at touchdown, after terminal tracking
TOUCH_PRESS_M = 0.3  # the descent reference ends this far below the deck: firm contact
TOUCH_HEIGHT_M = 0.02  # the lower UAV this close to the deck is on it


def judge_delivery(
    case: Case, los_terminal_deg: float, t: float, f: Formation, guided: Formation,
    eng: Engagement, reference: FormationReference | None,
) -> dict[str, Any]:  # fmt: skip
    """The gate: every check and the numbers behind it (`f` measured, `guided` and `eng` the
    formation the guidance closed its loop on)."""
    r, theta, r_dot, _ = (float(x) for x in relative_state(*f.p_u, *f.v_u, *f.xp, *f.xvp))
    v_rel = float(np.hypot(*(f.xvp - f.v_u)))
    ref_dir = case.theta_d if case.kind == "stationary" else math.atan2(f.xvp[1], f.xvp[0])
    g_vu = guided.v_u
    angle_err = math.degrees(float(wrap(math.atan2(g_vu[1], g_vu[0]) - ref_dir)))
    heading_err = math.degrees(float(wrap(math.atan2(f.v_u[1], f.v_u[0]) - ref_dir)))
    link_err = math.degrees(float(wrap(f.xi - case.link.xi_d)))
    los_err = math.degrees(eng.rho) if case.kind == "stationary" else None
    checks = {
        "soft": v_rel < case.sim.soft_speed,
        "landing_angle": abs(angle_err) < ANGLE_TOL_DEG,
        "link": abs(link_err) < ANGLE_TOL_DEG,
        "los": los_err is None or abs(los_err) < los_terminal_deg,
    }
    return {
        "t_s": t,
        "r_m": r,
        "v_rel_mps": v_rel,
        "touchdown_speed_mps": -r_dot,
        "los_error_deg": los_err,
        "los_error_measured_deg": math.degrees(float(wrap(theta - case.theta_d)))
        if case.kind == "stationary"
        else None,
        "landing_angle_error_deg": angle_err,
        "heading_error_measured_deg": heading_err,
        "tracking_error_m": reference.tracking_error(f.xa, f.xb) if reference is not None else None,
        "link_error_deg": link_err,
        "guidance_r_m": eng.r,
        "checks": checks,
        "delivered": all(checks.values()),
    }


def delivery_text(gate: dict[str, Any]) -> str:
    """The gate in one line (the GUIDANCE -> TERMINAL transition's detail)."""
    bad = [k for k, ok in gate["checks"].items() if not ok]
    return (
        f"delivered at t = {gate['t_s']:.2f} s: r = {gate['r_m']:.4f} m, "
        f"v_rel = {gate['v_rel_mps']:.3f} m/s, angle error {gate['landing_angle_error_deg']:.2f} "
        f"deg, link error {gate['link_error_deg']:.2f} deg"
        + (f" (OUTSIDE tolerance: {', '.join(bad)})" if bad else "")
    )


def descend(
    down_ref: float, deck_down: float, descent_mps: float, dt: float
) -> tuple[float, float]:
    """The altitude reference one cycle on (NED down) and its rate: down at `descent_mps` to
    `TOUCH_PRESS_M` below the deck, then held."""
    floor = deck_down + TOUCH_PRESS_M
    down_ref = min(floor, down_ref + descent_mps * dt)
    return down_ref, (descent_mps if down_ref < floor else 0.0)


def press_target(p_ned: np.ndarray, deck_down: float) -> np.ndarray:
    """Where a UAV on the deck is held while its disarm is acknowledged (pressed onto it)."""
    return np.array([p_ned[0], p_ned[1], float(deck_down) + TOUCH_PRESS_M])


class TerminalOut(NamedTuple):
    setpoints: tuple[Setpoint, Setpoint]
    down_ref: float
    drawn: Drawn
    r: float  # guided range to the platform [m]
    touchdown: dict[str, float] | None  # set on the cycle of touchdown
    height_m: float  # the lower UAV's height above the deck


def terminal_step(
    cycle: GuidanceCycle, t: float, m: Measured, f: Formation, g: Formation, down_ref: float,
    dt: float, on_ground: bool,
) -> TerminalOut:  # fmt: skip
    """One terminal cycle: track the platform (guided formation `g`), descend, detect
    touchdown; the command is built about the measured formation `f`."""
    plan = cycle.guidance.plan
    xi, omega, length = g.xi, g.omega, g.length
    tc = terminal_command(plan, g.p_u, g.v_u, xi, omega, g.xp, g.xvp, g.axp)
    deck = float(m.pp[2])
    down_ref, v_down = descend(down_ref, deck, cycle.cfg.descent_mps, dt)
    setpoints = cycle.command(f, tc.a_u, tc.alpha, tc.a_a, tc.a_b, down_ref, v_down, dt)
    r = float(np.hypot(*(g.xp - g.p_u)))
    theta = math.atan2(g.xp[1] - g.p_u[1], g.xp[0] - g.p_u[0])
    frame = drawn(
        cycle.case.link.L, m, g.p_u, math.nan, math.nan, tc.S_xi, r, theta, math.nan, tc.e_xi,
        tc.a_u, tc.a_a, tc.a_b,
    )  # fmt: skip
    cycle.info["max_range_m"] = max(cycle.info.get("max_range_m", 0.0), r)
    height = min(deck - float(m.pa[2]), deck - float(m.pb[2]))
    touchdown = None
    if on_ground or height < TOUCH_HEIGHT_M:
        touchdown = {
            "touchdown_t_s": t,
            "touchdown_range_m": r,
            "touchdown_v_rel_mps": float(np.hypot(*(g.xvp - g.v_u))),
            "touchdown_link_error_deg": math.degrees(tc.e_xi),
            "touchdown_link_length_m": length,
        }
    return TerminalOut(setpoints, down_ref, frame, r, touchdown, height)


def judge_touchdown(gate: dict[str, Any], touchdown: dict[str, float]) -> bool:
    """Whether the touchdown is on the platform; the gate's verdict updated with it."""
    ok = touchdown["touchdown_range_m"] < TOUCHDOWN_TOL_M
    gate.setdefault("checks", {})["touchdown_range"] = ok
    gate["delivered"] = bool(gate.get("delivered")) and ok
    return ok
