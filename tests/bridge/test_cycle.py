"""The mission's pure parts with plain arrays, no sockets: the guidance cycle (measured
states -> setpoints), the terminal gate and descent, the safety triggers, the state table."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from bridge_helpers import MANEUVERING, STATIONARY, case_of

from bridge import safety
from bridge import setpoints as sp
from bridge import states as st
from bridge.cycle import Formation, GuidanceCycle, Measured, engagement
from bridge.frames import CommonFrame, Geodetic
from bridge.mission_config import MissionConfig
from bridge.terminal import (
    ANGLE_TOL_DEG,
    DECK_MARGIN_M,
    FLARE_LEAD_M,
    FLARE_M,
    LAND_MPS,
    SOFT_VERTICAL_MPS,
    TOUCH_HEIGHT_M,
    TOUCHDOWN_TOL_M,
    deck_hold_target,
    descend,
    flare_refs,
    judge_delivery,
    judge_touchdown,
    landing_reason,
    terminal_step,
)
from bridge.terminal import contact as touchdown_at
from guidance.allocation import uav_positions, uav_velocities
from guidance.formation import link_angle, link_rate
from guidance.gate import ContactWatch
from guidance.platform import acceleration, rk4_step

O = Geodetic(47.397742, 8.545594, 488.0)
DOWN = -10.0
Z3 = np.zeros(3)


def start(case, down: float = DOWN) -> Measured:
    """The case's initial state as measured NED states (A, B, platform)."""
    ini, L, sigma = case.initial, case.link.L, case.link.sigma
    p_a, p_b = uav_positions(ini.p_u, ini.xi, L, sigma)
    v_a, v_b = uav_velocities(ini.v_u, ini.xi, ini.omega, L, sigma)

    def ned(v, d=0.0):
        return np.array([v[0], v[1], d])

    return Measured(
        ned(p_a, down), ned(v_a), ned(p_b, down), ned(v_b), ned(ini.p_p), ned(ini.v_p), Z3
    )


def bound(cfg: MissionConfig) -> GuidanceCycle:
    cycle = GuidanceCycle(cfg)
    cycle.bind(CommonFrame(O), O, O)  # both vehicles' origins at the common one: local = common
    return cycle


def tracked(m: Measured, setpoints, case=None, dt: float = 0.0) -> Measured:
    """Ideal tracking: each UAV is where its track setpoint put it, at its velocity; the
    platform (given `case`) moves `dt` on with the scenario's maneuver."""
    a, b = setpoints
    pp, vp, ap = m.pp, m.vp, m.ap
    if case is not None:
        px, py, vx, vy = rk4_step(pp[0], pp[1], vp[0], vp[1], case.maneuver, dt)
        ax, ay = acceleration(vx, vy, case.maneuver)
        pp, vp, ap = np.array([px, py, pp[2]]), np.array([vx, vy, 0.0]), np.array([ax, ay, 0.0])
    return replace(m, pa=a.pos.copy(), va=a.vel.copy(), pb=b.pos.copy(), vb=b.vel.copy(),
                   pp=pp, vp=vp, ap=ap)  # fmt: skip


def test_formation_is_the_equivalent_agent_and_the_link_rate_is_d_xi_dt() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        xa, xb, va, vb = rng.normal(size=(4, 2)) * (5.0, 5.0, 2.0, 2.0)[0]
        m = Measured(np.r_[xa, -5], np.r_[va, 0], np.r_[xb, -5], np.r_[vb, 0], Z3, Z3, Z3)
        f = Formation.measured(m, 0.3)
        np.testing.assert_allclose(f.p_u, 0.7 * xa + 0.3 * xb)
        h = 1e-6  # omega against the finite difference of xi along the velocities
        dxi = link_angle(xa + h * va, xb + h * vb) - link_angle(xa - h * va, xb - h * vb)
        assert f.omega == pytest.approx(
            math.remainder(dxi, 2 * math.pi) / (2 * h), rel=1e-5, abs=1e-7
        )
    # coincident UAVs: finite, no division by zero
    assert math.isfinite(link_rate(np.zeros(2), np.ones(2), np.zeros(2), -np.ones(2)))


def test_accel_mode_sends_the_allocated_accelerations_at_the_altitude() -> None:
    case = case_of(STATIONARY, "thetaL-90")
    cycle = bound(MissionConfig(case, setpoint_mode="accel"))
    m = start(case)
    f = Formation.measured(m, case.link.sigma)
    g = cycle.guided(f)
    assert g is f and cycle.reference is None  # accel: the loop closes on the measured UAVs
    eng = engagement(g, case.theta_d)
    out = cycle.step(0.0, m, f, g, eng, DOWN, 0.01)
    a, b = out.setpoints
    assert a.type_mask == b.type_mask == sp.MASK_ACCEL_ALT
    assert a.pos[2] == b.pos[2] == DOWN
    for s in (a, b):
        assert float(np.hypot(*s.acc[:2])) <= case.limits.a_max + 1e-12
    # the row is the measured formation and the decision that made the setpoints
    assert out.row["x_a"] == f.xa[0] and out.row["link_m"] == pytest.approx(case.link.L)
    np.testing.assert_allclose(a.acc[:2], [out.row["a_ax"], out.row["a_ay"]], atol=1e-12)
    assert out.row["r"] == pytest.approx(eng.r)


def test_track_mode_setpoints_are_one_rigid_motion_about_the_reference() -> None:
    case = case_of(MANEUVERING, "M1")
    cycle = bound(MissionConfig(case))
    m = start(case)
    for k in range(200):
        f = Formation.measured(m, case.link.sigma)
        g = cycle.guided(f)
        out = cycle.step(k * 0.01, m, f, g, engagement(g, case.theta_d), DOWN, 0.01)
        a, b = out.setpoints
        assert a.type_mask == sp.MASK_PVA
        assert float(np.hypot(*(a.pos[:2] - b.pos[:2]))) == pytest.approx(case.link.L, abs=1e-9)
        sigma = case.link.sigma
        np.testing.assert_allclose((1 - sigma) * a.pos[:2] + sigma * b.pos[:2], cycle.reference.p_u)
        m = tracked(m, out.setpoints, case, 0.01)
    assert cycle.drain() == [] and "reanchors" not in cycle.info


def test_the_bridge_position_loop_sends_velocity_closed_on_the_measured_uavs() -> None:
    """position_loop "bridge": the same reference as track mode, sent as velocity +
    acceleration with the altitude as position (x, y positions ignored); the velocity is
    the reference's plus kp times the measured UAV's position error
    (guidance.position_loop)."""
    case = case_of(MANEUVERING, "M1")
    kp = 0.8
    track = bound(MissionConfig(case))
    loop = bound(MissionConfig(case, position_loop="bridge", position_kp=kp))
    m = start(case)
    off = (np.array([0.3, -0.2, 0.0]), np.array([-0.1, 0.4, 0.0]))  # each UAV off its place
    m = replace(m, pa=m.pa + off[0], pb=m.pb + off[1])
    f = Formation.measured(m, case.link.sigma)
    outs = []
    for cycle in (track, loop):
        g = cycle.guided(f)
        outs.append(cycle.step(0.0, m, f, g, engagement(g, case.theta_d), DOWN, 0.01).setpoints)
    for t, v, p in zip(outs[0], outs[1], (m.pa, m.pb), strict=True):
        assert v.type_mask == sp.MASK_VA_ALT and t.type_mask == sp.MASK_PVA
        assert v.type_mask & 0b111 == 0b011  # x, y position ignored; z held
        assert v.pos[2] == t.pos[2] == DOWN and v.vel[2] == t.vel[2]
        np.testing.assert_allclose(v.acc, t.acc)
        np.testing.assert_allclose(v.vel[:2], t.vel[:2] + kp * (t.pos[:2] - p[:2]), atol=1e-12)
    with pytest.raises(ValueError, match="position_loop"):
        MissionConfig(case, position_loop="uav")
    with pytest.raises(ValueError, match="position_kp"):
        MissionConfig(case, position_kp=0.0)


def test_reference_is_anchored_again_only_when_the_uavs_are_off_it() -> None:
    case = case_of(STATIONARY, "thetaL-90")
    cycle = bound(MissionConfig(case, reanchor_m=3.0))
    m = start(case)
    f = Formation.measured(m, case.link.sigma)
    cycle.guided(f)
    ref = cycle.reference
    near = Formation.measured(
        replace(m, pa=m.pa + np.array([2.0, 0, 0]), pb=m.pb + np.array([2.0, 0, 0])),
        case.link.sigma,
    )
    cycle.guided(near)
    assert cycle.reference is ref and cycle.drain() == []
    far = Formation.measured(
        replace(m, pa=m.pa + np.array([4.0, 0, 0]), pb=m.pb + np.array([4.0, 0, 0])),
        case.link.sigma,
    )
    g = cycle.guided(far)
    assert cycle.reference is not ref and cycle.info["reanchors"] == 1
    ((text, level),) = cycle.drain()
    assert level == "WARN" and "4.00 m" in text
    np.testing.assert_allclose(g.p_u, far.p_u)


def test_command_clamps_every_uav_to_a_max_and_counts_it() -> None:
    case = case_of(STATIONARY, "thetaL-90")
    cycle = bound(MissionConfig(case, setpoint_mode="accel"))
    f = Formation.measured(start(case), case.link.sigma)
    a_max = case.limits.a_max
    huge = np.array([1e3, -1e3])
    sa, sb = cycle.command(f, huge, 1e3, huge, -huge, DOWN, 0.0, 0.01)
    for s in (sa, sb):
        assert float(np.hypot(*s.acc[:2])) == pytest.approx(a_max)
    assert cycle.info["clamped_cycles"] == 1
    cycle.command(f, np.zeros(2), 0.0, np.zeros(2), np.zeros(2), DOWN, 0.0, 0.01)
    assert cycle.info["clamped_cycles"] == 1


@pytest.mark.parametrize(("path", "name"), [(STATIONARY, "thetaL-90"), (STATIONARY, "thetaL-180"),
                                            (MANEUVERING, "M1")])  # fmt: skip
def test_ideal_tracking_delivers_through_the_gate_and_lands_on_the_deck(path, name) -> None:
    """Closed loop over the pure parts only: vehicles that track their setpoints exactly
    are delivered inside every gate tolerance and touch down on the platform."""
    case = case_of(path, name)
    cfg = MissionConfig(case)
    cycle, dt = bound(cfg), cfg.dt
    m = start(case)
    gate = None
    for k in range(int(case.sim.t_max / dt)):
        f = Formation.measured(m, case.link.sigma)
        g = cycle.guided(f)
        eng = engagement(g, case.theta_d)
        if eng.r < cfg.r_terminal:
            gate = judge_delivery(case, cfg.los_terminal_deg, k * dt, f, g, eng, cycle.reference)
            break
        out = cycle.step(k * dt, m, f, g, eng, DOWN, dt)
        m = tracked(m, out.setpoints, case, dt)
    assert gate is not None, "never delivered"
    assert gate["delivered"], gate
    assert abs(gate["landing_angle_error_deg"]) < ANGLE_TOL_DEG
    assert gate["v_rel_mps"] < case.sim.soft_speed
    down = DOWN
    deck = float(m.pp[2])
    for k in range(int(30.0 / dt)):
        f = Formation.measured(m, case.link.sigma)
        g = cycle.guided(f)
        out_t = terminal_step(cycle, k * dt, m, f, g, down, dt, on_ground=False)
        down = out_t.down_ref
        if out_t.touchdown is not None:
            break
        m = tracked(m, out_t.setpoints, case, dt)
    assert out_t.touchdown is not None, "never touched down"
    assert judge_touchdown(gate, out_t.touchdown) and gate["delivered"]
    assert out_t.touchdown["touchdown_range_m"] < TOUCHDOWN_TOL_M
    assert out_t.height_m < TOUCH_HEIGHT_M and deck - 0.05 <= down <= deck + DECK_MARGIN_M


def test_descent_profile_flares_over_the_deck_and_ends_below_it() -> None:
    """Fast down to FLARE_M above the deck, then at the landing speed, on to DECK_MARGIN_M
    below the deck (a deck lower than its GNSS altitude says is still reached), held."""
    down, v, dt = -10.0, None, 0.01
    rates = []
    for _ in range(4000):
        down, v = descend(down, 0.0, 1.0, dt)
        rates.append((down, v))
    assert down == DECK_MARGIN_M and v == 0.0
    fast = [r for d, r in rates if d < -FLARE_M - 0.02]
    slow = [r for d, r in rates if -FLARE_M + 0.02 < d < DECK_MARGIN_M - 0.02]
    assert fast and all(r == 1.0 for r in fast)
    assert slow and all(r == LAND_MPS for r in slow)
    t_slow = sum(1 for d, _ in rates if -FLARE_M < d < DECK_MARGIN_M) * dt
    assert t_slow == pytest.approx((FLARE_M + DECK_MARGIN_M) / LAND_MPS, abs=10 * dt)
    d1, v1 = descend(-10.0, 0.0, 1.0, dt)
    assert d1 == pytest.approx(-9.99) and v1 == 1.0


def _flare_landing(decks: tuple[float, float]) -> tuple[list[float | None], list[float]]:
    """Two vehicles flying the flare on PX4's vertical law (vz = feed-forward + MPC_Z_P 1.0
    x error, the ground a floor at each one's deck, in the common frame) from FLARE_M above
    the higher deck; ContactWatch finds each contact. (contact times, speeds at contact)."""
    dt, kp = 0.01, 1.0
    z = [min(decks) - FLARE_M + 0.01] * 2
    down = z[0]
    watches = [ContactWatch(), ContactWatch()]
    t_contact: list[float | None] = [None, None]
    for k in range(3000):
        t = k * dt
        down, v_ff = descend(down, min(decks), 1.0, dt)
        in_contact = (watches[0].in_contact, watches[1].in_contact)
        down, refs = flare_refs(down, (z[0], z[1]), in_contact)
        for i in range(2):
            vz = v_ff + kp * (refs[i] - z[i])
            z_new = min(decks[i], z[i] + vz * dt)
            vz = (z_new - z[i]) / dt
            assert vz > -1e-9, "a vehicle on the flare is never sent up"
            z[i] = z_new
            if watches[i].update(t, decks[i] - z[i], vz, refs[i] - z[i], False) and (
                t_contact[i] is None
            ):
                t_contact[i] = t
        if all(tc is not None for tc in t_contact):
            break
    return t_contact, [w.vz_contact_mps for w in watches]


@pytest.mark.parametrize("decks", [(0.0, 0.3), (0.0, -0.3), (0.0, 0.0)])
def test_the_flare_brings_each_vehicle_onto_its_own_deck(decks: tuple[float, float]) -> None:
    """The deck's height differs by decimetres between the vehicles' frames: the second
    vehicle down follows the first within the time its extra height takes at the landing
    speed (one reference led by the higher vehicle held it hovering: PX4 SIH, 3.7 s), and
    both touch softly."""
    t_contact, vz = _flare_landing(decks)
    assert all(tc is not None for tc in t_contact), f"never on the deck: {t_contact}"
    gap = abs(t_contact[0] - t_contact[1])  # type: ignore[operator]
    extra = abs(decks[0] - decks[1])
    assert gap <= extra / LAND_MPS + 0.5, (gap, extra)
    assert max(vz) < SOFT_VERTICAL_MPS


def test_a_vehicle_on_the_deck_is_pressed_below_itself() -> None:
    """flare_refs: a vehicle found on the deck is asked FLARE_LEAD_M below itself whatever
    the common reference (held back for the other, still higher in the common frame, it
    asked the first one down 2-10 cm above itself on PX4 SIH: bridge.terminal.flare_refs);
    one in the air at most that far below itself and never below the common reference,
    which is kept at most that far below the lowest vehicle in the air."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        downs = (float(rng.uniform(-1.0, 0.5)), float(rng.uniform(-1.0, 0.5)))
        contact = (bool(rng.integers(2)), bool(rng.integers(2)))
        common, refs = flare_refs(float(rng.uniform(-1.5, 0.6)), downs, contact)
        free = [d for d, c in zip(downs, contact, strict=True) if not c]
        if free:
            assert common <= max(free) + FLARE_LEAD_M
        for d, c, ref in zip(downs, contact, refs, strict=True):
            if c:
                assert ref == d + FLARE_LEAD_M
            else:
                assert ref <= min(common, d + FLARE_LEAD_M)


def test_touchdown_off_the_deck_is_not_a_delivery() -> None:
    gate = {"delivered": True, "checks": {"soft": True}}
    assert not judge_touchdown(gate, {"touchdown_range_m": 2 * TOUCHDOWN_TOL_M})
    assert gate["delivered"] is False and gate["checks"]["touchdown_range"] is False


def test_safety_triggers_name_their_reason() -> None:
    assert safety.stale_telemetry("A", 0.2, 0.3) is None
    assert "telemetry 0.400 s old" in safety.stale_telemetry("A", 0.4, 0.3)
    assert safety.stale_telemetry("A", math.inf, 0.3) is not None  # never heard: stale
    assert (
        safety.non_finite_telemetry("B", np.array([0, math.nan, 0]), Z3)
        == "B: non-finite telemetry"
    )
    assert safety.stretched_link(5.0, 5.0, 0.5, "link stretched") is None
    assert safety.stretched_link(5.6, 5.0, 0.5, "link stretched").startswith(
        "link stretched: |A-B|"
    )
    assert safety.geofence("A", np.array([999.0, 0, -119]), 1000.0, 120.0) is None
    assert "geofence: A" in safety.geofence("A", np.array([0, 0, -121.0]), 1000.0, 120.0)
    assert safety.timed_out(10.0, 10.0) is None and safety.timed_out(10.1, 10.0)
    assert safety.left_offboard("A", False, "AUTO.LOITER") == "A: left OFFBOARD (now AUTO.LOITER)"
    # 45 deg tilt allows g m/s^2: a 10 m/s^2 mission is refused, 9 is not
    assert "MPC_TILTMAX_AIR" in safety.vehicle_limits("A", 5.0, 10.0, 25.0, 25.0, 45.0)
    assert safety.vehicle_limits("A", 5.0, 9.0, 25.0, 25.0, 45.0) is None
    assert "MPC_XY_VEL_MAX" in safety.vehicle_limits("A", 30.0, 9.0, 25.0, 25.0, 45.0)


def test_state_machine_takes_only_table_transitions_and_logs_the_condition() -> None:
    logged: list[str] = []
    sm = st.StateMachine(logged.append)
    sm.goto(st.PREFLIGHT, "connected", "both autopilots connected")
    assert logged == ["CONNECT -> PREFLIGHT [connected]: both autopilots connected"]
    with pytest.raises(st.TransitionError):
        sm.goto(st.LAND, "on_deck", "skipping the flight")
    with pytest.raises(st.TransitionError):
        sm.goto(st.ARM, "delivered", "wrong condition")
    assert sm.state == st.PREFLIGHT
    for s in (st.CONNECT, st.PREFLIGHT, st.ARM, st.TAKEOFF, st.GUIDANCE, st.TERMINAL, st.LAND):
        assert "safety_trigger" in st.ALLOWED[(s, st.HOLD)]  # every state can be held
    assert (st.DONE, st.HOLD) not in st.ALLOWED


def test_a_landing_is_complete_only_soft_and_on_the_deck() -> None:
    """The mission's reason from the touchdown judged at contact: soft within the range
    tolerance -> complete; soft but 0.7 m off the deck's centre (a CI flight on PX4 SIH
    was reported complete so) -> says so; a fast descent -> the hard-landing reason."""
    case = case_of(STATIONARY, "thetaL-90")
    sig, L = case.link.sigma, case.link.L
    deck = np.array([5.0, 3.0, 0.0])

    def at(range_m: float) -> Formation:
        pu = deck + np.array([range_m, 0.0, 0.0])
        pa, pb = uav_positions(pu[:2], case.link.xi_d, L, sig)
        z = np.zeros(3)
        return Formation.measured(Measured(np.r_[pa, 0.0], z, np.r_[pb, 0.0], z, deck, z, z), sig)

    def reason(range_m: float, v_down: float) -> str:
        f = at(range_m)
        return landing_reason(touchdown_at(case, f, f, 0.0, (0.0, 0.0), v_down, 1, 10.0))

    assert reason(0.5 * TOUCHDOWN_TOL_M, 0.2) == "mission complete"
    off = reason(0.7, 0.2)
    assert off.startswith("landed off the deck's centre") and "0.700 m" in off, off
    assert reason(0.5 * TOUCHDOWN_TOL_M, 2 * SOFT_VERTICAL_MPS).startswith("hard touchdown")


def test_a_vehicle_on_the_deck_is_held_where_it_touched() -> None:
    """Held at its touch point, carried horizontally with the deck, at its own flare
    reference: on a deck that has not moved, exactly where it touched."""
    touched, deck0 = np.array([1.0, 2.0, -0.4]), np.array([0.0, 0.0, -0.4])
    still = deck_hold_target(touched, deck0, deck0, -0.35)
    assert still == pytest.approx([1.0, 2.0, -0.35])
    moved = deck_hold_target(touched, deck0, deck0 + np.array([3.0, -1.0, 0.2]), -0.3)
    assert moved == pytest.approx([4.0, 1.0, -0.3])
    assert touched == pytest.approx([1.0, 2.0, -0.4])  # the touch point is not changed
