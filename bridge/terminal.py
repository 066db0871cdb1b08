"""The terminal phase, pure: the delivery gate, tracking the platform while descending onto
it, and touchdown (beyond the paper, whose laws end at delivery).

- The gate (`judge_delivery`), once the guided range is below the terminal radius: soft
  (|v_P - v_U| below the soft speed), landing angle and link angle within `ANGLE_TOL_DEG`,
  LOS error (stationary platform) within `los_terminal_deg`. Judged on the measured UAVs,
  except the landing angle and LOS error, which are the guided formation's (in track mode
  the reference the vehicles track: at ~0.1 m/s a measured heading is tracking noise).
- The descent (`terminal_step`, `descend`): `guidance.reference.terminal_command` keeps U
  on the platform and the link at xi_d while the altitude reference descends at
  `descent_mps`, the last `FLARE_M` at `LAND_MPS`, on to `DECK_MARGIN_M` below the deck.
- Touchdown: each vehicle's contact (guidance.gate.ContactWatch: reported landed, within
  2 cm of the deck, or stopped while pushed down); the landing counts only if the range
  is then below `TOUCHDOWN_TOL_M` and the descent onto the deck under
  `SOFT_VERTICAL_MPS`.
- The gate that gates (`gated_step`, what the mission flies; guidance.gate): descent
  only while every check holds on the measured states predicted to the moment the
  setpoint acts, re-checked every cycle; a failed check -> go around (climb back to the
  mission height, tracking the platform) and retry; after the last attempt or the time
  budget a hold away from the deck. The touchdown is judged on what the vehicles
  measured at contact (`contact`): above the soft limit it is a hard landing, a failure.
  Over a moving platform the tracking law may integrate its position error
  (`cfg.terminal_ki`, guidance.reference.TerminalIntegral).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from bridge.cycle import Drawn, Engagement, Formation, GuidanceCycle, Measured, drawn
from bridge.links import Setpoint
from guidance.engagement import relative_state, wrap
from guidance.gate import (
    DESCEND,
    Decision,
    GateLimits,
    GateSmoother,
    GateState,
    TerminalGate,
    evaluate,
    on_deck_position,
)
from guidance.gate import judge_touchdown as judge_contact
from guidance.reference import FormationReference, terminal_command
from guidance.scenarios import Case

ANGLE_TOL_DEG = 1.0  # landing-angle and link errors under 1 deg
TOUCHDOWN_TOL_M = 0.1  # horizontal range at touchdown, after terminal tracking
TOUCH_PRESS_M = 0.3  # a UAV on the deck is held this far below where it touched: firm contact
TOUCH_HEIGHT_M = 0.02  # a UAV this close to the deck is on it
# The deck's height in each vehicle's frame comes through GNSS altitudes (the platform's,
# the vehicle's EKF origin): on PX4 SIH the origin alone was 0.41 m off. So the last
# FLARE_M above the deck are flown at the landing speed LAND_MPS, and the descent goes on
# to DECK_MARGIN_M below the deck until each vehicle's contact is found by its own motion
# (guidance.gate.ContactWatch). LAND_MPS is under PX4's own landing speed (MPC_LAND_SPEED
# 0.7 m/s) and SOFT_VERTICAL_MPS is the descent at contact that still counts as soft.
# PX4 SIH's vertical estimate reads slow near the ground: over the last 3 s before contact
# it said 0.1-0.15 m/s while SIH's truth descended 0.33-0.40 m/s (0.2 m/s asked), so the
# landing speed leaves room for that under SOFT_VERTICAL_MPS on the truth (0.2 m/s gave
# 0.37-0.51 m/s true descents over five flights). That was EKF2's GNSS-referenced height
# wandering (+-1 m, its rate +-0.5 m/s); with the barometer's correction (guidance.baro)
# the true descents at contact were 0.12-0.23 m/s
FLARE_M = 1.0
DECK_MARGIN_M = 0.6
LAND_MPS = 0.15
SOFT_VERTICAL_MPS = 0.5
# In the flare the altitude reference leads the higher vehicle by at most this: PX4
# flies vz = feed-forward + MPC_Z_P x lead, and without the bound the lag built up at
# descent_mps was flown off onto the deck (SIH's truth: 0.54 m/s at contact for 0.3 asked;
# with 0.3 m/s and a 0.1 m lead still 0.33-0.56 m/s over seven flights)
FLARE_LEAD_M = 0.05
# After the touchdown a vehicle pushed down this long counts as settled whatever its
# vertical estimate says: standing on SIH's ground PX4's estimate can read a steady
# descent (0.1-0.26 m/s) for 10 s or more while the truth stands, so neither "stopped" nor
# "crept" fired and A settled 28 s after its contact (a CI flight; the landing's 30 s ran
# out). Found in contact and pushed at LAND_MPS for this long, it cannot be hovering.
SETTLE_MAX_S = 6.0


def judge_delivery(
    case: Case, los_terminal_deg: float, t: float, f: Formation, guided: Formation,
    eng: Engagement, reference: FormationReference | None, angle_tol_deg: float = ANGLE_TOL_DEG,
    approach: tuple[float, float] | None = None, approach_tol_deg: float | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The gate: every check and the numbers behind it (`f` measured, `guided` and `eng` the
    formation the guidance closed its loop on). A stationary platform's landing angle and
    LOS error are `approach`'s where given (guidance.gate.ApproachWindow: judged over the
    final approach, not at delivery range, where they are noise), else the guided ones;
    judged against `approach_tol_deg` where given."""
    r, theta, r_dot, _ = (float(x) for x in relative_state(*f.p_u, *f.v_u, *f.xp, *f.xvp))
    v_rel = float(np.hypot(*(f.xvp - f.v_u)))
    ref_dir = case.theta_d if case.kind == "stationary" else math.atan2(f.xvp[1], f.xvp[0])
    g_vu = guided.v_u
    angle_err = math.degrees(float(wrap(math.atan2(g_vu[1], g_vu[0]) - ref_dir)))
    heading_err = math.degrees(float(wrap(math.atan2(f.v_u[1], f.v_u[0]) - ref_dir)))
    link_err = math.degrees(float(wrap(f.xi - case.link.xi_d)))
    los_err = math.degrees(eng.rho) if case.kind == "stationary" else None
    window = case.kind == "stationary" and approach is not None
    if window:
        assert approach is not None
        angle_err, los_err = approach
    a_tol, l_tol = angle_tol_deg, los_terminal_deg
    if window and approach_tol_deg is not None:
        a_tol = l_tol = approach_tol_deg
    checks = {
        "soft": v_rel < case.sim.soft_speed,
        "landing_angle": abs(angle_err) < a_tol,
        "link": abs(link_err) < angle_tol_deg,
        "los": los_err is None or abs(los_err) < l_tol,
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
        "approach_judged": "final approach" if window else "at delivery",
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
    down_ref: float, deck_down: float, descent_mps: float, dt: float, land_mps: float = LAND_MPS
) -> tuple[float, float]:
    """The altitude reference one cycle on (NED down) and its rate: down at `descent_mps`
    to `FLARE_M` above the deck, at `land_mps` below that, to `DECK_MARGIN_M` below the
    deck, then held (contact is found on the way: guidance.gate.ContactWatch)."""
    floor = deck_down + DECK_MARGIN_M
    rate = descent_mps if deck_down - down_ref > FLARE_M else min(land_mps, descent_mps)
    down_ref = min(floor, down_ref + rate * dt)
    return down_ref, (rate if down_ref < floor else 0.0)


def flare_refs(
    down_ref: float, downs: tuple[float, float], in_contact: tuple[bool, bool]
) -> tuple[float, tuple[float, float]]:
    """The flare's altitude references (NED down): the common one, kept at most
    `FLARE_LEAD_M` below the lower of the vehicles still in the air, and each vehicle's,
    at most `FLARE_LEAD_M` below itself (else the lag built up at the descent speed is
    flown off onto the deck). Each vehicle leads only itself because the deck's height
    differs by decimetres between the vehicles' frames (their GNSS origins): one common
    reference led by the higher vehicle held the other above its own deck (PX4 SIH: B met
    the ground 3.7 s after A, creeping at 0.04 m/s) or lifted the first one down off it.
    A vehicle already on the deck is pressed `FLARE_LEAD_M` below itself whatever the
    common reference: held back for the other, still higher in the common frame, it sent
    the first one down up again (PX4 SIH: B's target 2-10 cm above its estimate for 1.5 s,
    PX4 asking a climb, and U 0.22 m off the centre at touchdown: docs/formation.md). With
    both on the deck the common reference is no longer held back."""
    free = [d for d, c in zip(downs, in_contact, strict=True) if not c]
    if free:
        down_ref = min(down_ref, max(free) + FLARE_LEAD_M)
    ref_a, ref_b = (
        d + FLARE_LEAD_M if c else min(down_ref, d + FLARE_LEAD_M)
        for d, c in zip(downs, in_contact, strict=True)
    )
    return down_ref, (ref_a, ref_b)


def deck_hold_target(
    touched: np.ndarray, deck_at_touch: np.ndarray, deck_now: np.ndarray, down: float
) -> np.ndarray:
    """Where a vehicle already on the deck is held while the other comes down (NED): where
    it touched, carried with the deck (guidance.gate.on_deck_position), at its own flare
    reference `down`."""
    target = on_deck_position(touched, deck_at_touch, deck_now)
    target[2] = down
    return target


def press_target(p_contact_ned: np.ndarray) -> np.ndarray:
    """Where a UAV on the deck is held while its disarm is acknowledged: `TOUCH_PRESS_M`
    below where it touched (pressed onto the deck, wherever the deck really is)."""
    p = np.asarray(p_contact_ned, dtype=float)
    return np.array([p[0], p[1], p[2] + TOUCH_PRESS_M])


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


# -- the gate that gates (guidance.gate): descent only while every check holds -----------


class GatedOut(NamedTuple):
    setpoints: tuple[Setpoint, Setpoint]
    down_ref: float
    drawn: Drawn
    decision: Decision
    state: GateState
    height_m: float  # the lower UAV's height above the deck (predicted states)
    downs: tuple[float, float]  # A's and B's altitude references (the flare: `flare_refs`)


def gate_state(
    case: Case, f: Formation, g: Formation, ages: dict[str, float],
    approach: tuple[float | None, float | None],
) -> GateState:  # fmt: skip
    """What the gate judges: the measured formation `f` (predicted to the moment the
    setpoint acts) against the platform; the landing angle of the guided formation `g` (a
    moving platform: U's heading against the platform's; a stationary one: `approach`,
    the guidance's at delivery, judged at the first entry only) and its LOS error."""
    stationary = case.kind == "stationary"
    if stationary:
        angle = approach[0]
    else:
        ref_dir = math.atan2(f.xvp[1], f.xvp[0])
        angle = math.degrees(float(wrap(math.atan2(g.v_u[1], g.v_u[0]) - ref_dir)))
    return GateState(
        r=float(np.hypot(*(f.xp - f.p_u))),
        v_rel=float(np.hypot(*(f.xvp - f.v_u))),
        speed_u=float(np.hypot(*g.v_u)),
        landing_angle_err_deg=angle,
        link_err_deg=math.degrees(float(wrap(f.xi - case.link.xi_d))),
        los_err_deg=approach[1] if stationary else None,
        ages_s=dict(ages),
        stationary=stationary,
    )


def gated_step(
    cycle: GuidanceCycle, gate: TerminalGate, lim: GateLimits, t: float, m: Measured,
    f: Formation, g: Formation, down_ref: float, target_down: float, dt: float,
    ages: dict[str, float], approach: tuple[float | None, float | None],
    smoother: GateSmoother | None = None, in_contact: tuple[bool, bool] = (False, False),
) -> GatedOut:  # fmt: skip
    """One terminal cycle with the gate: judge (entry in ALIGN, descent in DESCEND), step
    the go-around logic, then track the platform and move the altitude reference: down
    at `descent_mps` while descending, else back up to the mission height (`target_down`)
    at `climb_mps`. The tracking law closes U's loop on the measured U (over a 20 m/s
    platform the vehicles lag their reference by ~0.3 m: tracking the reference would
    never bring the measured range under the gate's) and the link's on the guided link
    (the measured angle in that loop amplifies its limit cycle beyond 5 deg).
    `in_contact`: A and B already found on the deck in this descent (`flare_refs`)."""
    cfg = cycle.cfg
    first = not gate.attempts
    if not first:  # the approach is judged at the first entry only
        approach = (None, None)
    gs = gate_state(cycle.case, f, g, ages, approach)
    if smoother is not None:
        gs = smoother.apply(gs, dt)
    verdict = evaluate(gs, lim, descent=gate.phase == DESCEND)
    deck = float(m.pp[2])
    height = min(deck - float(m.pa[2]), deck - float(m.pb[2]))
    at_height = down_ref <= target_down + 1e-9 and all(
        abs(float(p[2]) - target_down) < 0.3 for p in (m.pa, m.pb)
    )
    final = frozenset({"landing_angle", "los"}) if first and gs.stationary else frozenset()
    dec = gate.step(t, verdict, height, at_height, final)
    if dec.phase == DESCEND:
        down_ref, v_down = descend(down_ref, deck, cfg.descent_mps, dt)
        downs = (down_ref, down_ref)
        if deck - down_ref < FLARE_M:
            down_ref, downs = flare_refs(down_ref, (float(m.pa[2]), float(m.pb[2])), in_contact)
    else:  # waiting at, or climbing back to, the mission height
        down_ref = max(target_down, down_ref - cfg.climb_mps * dt)
        v_down = -cfg.climb_mps if down_ref > target_down else 0.0
        downs = (down_ref, down_ref)
    plan, ti = cycle.guidance.plan, cycle.terminal_integral
    bias = ti.b.copy() if ti.ki > 0.0 and not gs.stationary else None
    tc = terminal_command(plan, f.p_u, f.v_u, g.xi, g.omega, g.xp, g.xvp, g.axp, bias=bias)
    if bias is not None:  # frozen while the command is limited (anti-windup)
        ti.update(f.xp - f.p_u, dt, float(np.hypot(*tc.a_u)) >= plan.envelope.a_u_max - 1e-9)
    setpoints = cycle.command(
        f, tc.a_u, tc.alpha, tc.a_a, tc.a_b, downs[0], v_down, dt, down_b=downs[1]
    )
    theta = math.atan2(f.xp[1] - f.p_u[1], f.xp[0] - f.p_u[0])
    frame = drawn(
        cycle.case.link.L, m, f.p_u, math.nan, math.nan, tc.S_xi, gs.r, theta, math.nan,
        tc.e_xi, tc.a_u, tc.a_a, tc.a_b,
    )  # fmt: skip
    frame.scalars.update(
        height_m=height,
        attempt=float(len(gate.attempts)),
        descending=float(dec.phase == DESCEND),
        v_rel_mps=gs.v_rel,
    )
    cycle.info["max_range_m"] = max(cycle.info.get("max_range_m", 0.0), gs.r)
    return GatedOut(setpoints, down_ref, frame, dec, gs, height, downs)


def contact(
    case: Case, first: Formation, now: Formation, deck_down: float,
    down: tuple[float, float], v_down: float, attempt: int, t: float,
) -> dict[str, Any]:  # fmt: skip
    """The touchdown, both vehicles on the deck, judged on what they measured: `first`
    their raw samples (not predictions) at the first contact, with the platform at the
    samples' instant (the horizontal relative speed), `now` the same at the second (the
    range, the link), `v_down` the faster of their descents onto the deck."""
    height = min(deck_down - down[0], deck_down - down[1])
    r = float(np.hypot(*(now.xp - now.p_u)))
    v_rel = float(np.hypot(*(first.xvp - first.v_u)))
    td = judge_contact(v_rel, r, case.sim.soft_speed, TOUCHDOWN_TOL_M, v_down, SOFT_VERTICAL_MPS)
    return {
        "t_s": t,
        "v_rel_mps": v_rel,
        "v_down_mps": v_down,
        "range_m": r,
        "height_m": height,
        "link_error_deg": math.degrees(float(wrap(now.xi - case.link.xi_d))),
        "link_length_m": now.length,
        "soft": td.soft,
        "on_deck": r < TOUCHDOWN_TOL_M,
        "reason": td.reason,
        "attempt": attempt,
    }


def landing_reason(td: dict[str, Any] | None) -> str:
    """The mission's reason once landed (`contact`'s touchdown): complete only for a soft
    touchdown within the range tolerance; a hard one, or one off the deck's centre, says
    what it was."""
    if td is None or (td["soft"] and td["on_deck"]):
        return "mission complete"
    if not td["soft"]:
        return str(td["reason"])
    return (
        f"landed off the deck's centre: range {td['range_m']:.3f} m at touchdown "
        f"(tolerance {TOUCHDOWN_TOL_M:g} m)"
    )
