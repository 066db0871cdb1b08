"""The terminal gate: each check fails alone when (and only when) its quantity crosses its
tolerance; the go-around/retry logic over scripted verdicts; the touchdown judgement."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from guidance.gate import (
    ALIGN,
    CLIMB,
    CONTACT,
    DESCEND,
    GIVE_UP,
    ApproachWindow,
    ContactWatch,
    GateLimits,
    GateSmoother,
    GateState,
    TerminalGate,
    Verdict,
    evaluate,
    judge_touchdown,
    on_deck_position,
)

LIM = GateLimits(soft_speed=0.2, r_gate=0.1, r_abort=0.3, fresh_s=0.2)
GOOD = GateState(
    r=0.05,
    v_rel=0.05,
    speed_u=20.0,
    landing_angle_err_deg=0.2,
    link_err_deg=0.3,
    los_err_deg=None,
    ages_s={"A": 0.02, "B": 0.03, "platform": 0.01},
    stationary=False,
)


def test_a_good_state_passes_entry_and_descent() -> None:
    assert evaluate(GOOD, LIM, descent=False).ok
    assert evaluate(GOOD, LIM, descent=True).ok


@pytest.mark.parametrize(
    ("change", "check", "entry_ok", "descent_ok"),
    [
        ({"v_rel": 0.17}, "soft", False, True),  # inside the soft limit, not the margin
        ({"v_rel": 0.2}, "soft", False, False),
        ({"r": 0.2}, "range", False, True),
        ({"r": 0.31}, "range", False, False),
        ({"landing_angle_err_deg": -1.2}, "landing_angle", False, True),  # hysteresis
        ({"landing_angle_err_deg": -2.1}, "landing_angle", False, False),
        ({"link_err_deg": 1.0}, "link", False, True),
        ({"link_err_deg": 4.9}, "link", False, True),
        ({"link_err_deg": 5.0}, "link", False, False),
        ({"ages_s": {"A": 0.02, "B": 0.25, "platform": 0.01}}, "fresh", False, False),
        ({"ages_s": {"A": 0.02, "B": 0.02, "platform": math.inf}}, "fresh", False, False),
        ({"v_rel": math.nan}, "soft", False, False),
    ],
)
def test_each_check_fails_alone(change, check, entry_ok, descent_ok) -> None:
    s = replace(GOOD, **change)
    for descent, expect in ((False, entry_ok), (True, descent_ok)):
        v = evaluate(s, LIM, descent)
        assert v.checks[check] is expect, (descent, v)
        assert [k for k in v.failed if k != check] == []
        if not expect:
            assert v.reason()  # a reason in words


def test_heading_is_judged_only_where_one_exists() -> None:
    slow = replace(GOOD, speed_u=0.1, landing_angle_err_deg=40.0)
    assert evaluate(slow, LIM, False).checks["landing_angle"]
    assert evaluate(replace(GOOD, landing_angle_err_deg=None), LIM, False).ok
    st = replace(GOOD, stationary=True, speed_u=0.08, los_err_deg=0.6, landing_angle_err_deg=3.0)
    entry = evaluate(st, LIM, False)
    assert not entry.checks["los"] and not entry.checks["landing_angle"]
    # over a stationary deck U is at rest: approach angles are judged at entry only
    assert evaluate(st, LIM, True).ok


def test_limits_are_checked() -> None:
    with pytest.raises(ValueError, match="r_abort"):
        GateLimits(r_gate=0.5, r_abort=0.3)
    with pytest.raises(ValueError, match="soft_speed"):
        GateLimits(soft_speed=0.0)
    with pytest.raises(ValueError, match="link_abort_deg"):
        GateLimits(link_abort_deg=0.5)
    with pytest.raises(ValueError, match="entry_margin"):
        GateLimits(entry_margin=1.5)


OK = Verdict(dict.fromkeys(("soft", "range"), True), {})
BAD = Verdict({"soft": False, "range": True}, {"soft": "v_rel 0.300 m/s >= 0.200 m/s"})


def test_descend_go_around_retry_then_contact() -> None:
    g = TerminalGate(max_attempts=3, budget_s=100.0)
    assert g.step(0.0, BAD, 5.0, True).phase == ALIGN  # not cleared: wait
    d = g.step(0.1, OK, 5.0, True)
    assert d.phase == DESCEND and "attempt 1/3" in (d.event or "")
    assert g.step(0.2, OK, 4.0, False).phase == DESCEND
    d = g.step(0.3, BAD, 0.8, False)  # fails 0.8 m above the deck
    assert d.phase == CLIMB and "abandoned" in (d.event or "") and "v_rel" in (d.event or "")
    assert g.attempts[0].result == "abandoned" and g.attempts[0].min_height_m == 0.8
    assert g.step(0.4, OK, 2.0, False).phase == CLIMB  # climbs first, whatever the verdict
    assert g.step(0.5, OK, 5.0, True).phase == ALIGN  # back at height: retry
    assert g.step(0.6, OK, 5.0, True).phase == DESCEND
    g.contact(1.0)
    assert g.phase == CONTACT and g.attempts[-1].result == "contact"
    s = g.summary()
    assert s["go_arounds"] == 1 and len(s["attempts"]) == 2


def test_gives_up_after_max_attempts_at_the_mission_height() -> None:
    g = TerminalGate(max_attempts=2, budget_s=100.0)
    t = 0.0
    for _ in range(2):
        assert g.step(t, OK, 5.0, True).phase == DESCEND
        assert g.step(t + 0.1, BAD, 1.0, False).phase == CLIMB
        d = g.step(t + 0.2, OK, 5.0, True)
        t += 1.0
    assert d.phase == GIVE_UP and "2 attempt(s)" in g.give_up_reason
    assert "v_rel" in g.give_up_reason and g.go_arounds == 2
    assert g.step(t, OK, 5.0, True).phase == GIVE_UP  # stays given up


def test_budget_ends_waiting_and_descending() -> None:
    g = TerminalGate(max_attempts=5, budget_s=10.0)
    g.step(0.0, BAD, 5.0, True)
    d = g.step(10.5, BAD, 5.0, True)
    assert d.phase == GIVE_UP and "budget" in g.give_up_reason and "v_rel" in g.give_up_reason
    g = TerminalGate(max_attempts=5, budget_s=10.0)
    g.step(0.0, OK, 5.0, True)
    d = g.step(10.5, OK, 3.0, False)  # budget spent mid-descent: go around, not down
    assert d.phase == CLIMB and "budget" in (d.event or "")
    assert g.step(11.0, OK, 5.0, True).phase == GIVE_UP


def test_a_final_check_gives_up_at_once() -> None:
    g = TerminalGate(max_attempts=3, budget_s=100.0)
    angle = Verdict({"landing_angle": False, "soft": True}, {"landing_angle": "angle 1.3"})
    assert g.step(0.0, BAD, 5.0, True, frozenset({"landing_angle"})).phase == ALIGN
    d = g.step(0.1, angle, 5.0, True, frozenset({"landing_angle"}))
    assert d.phase == GIVE_UP and "no retry" in g.give_up_reason and "1.3" in g.give_up_reason


def test_touchdown_above_the_soft_limit_is_hard() -> None:
    assert judge_touchdown(0.19, 0.05, 0.2, 0.1).soft
    hard = judge_touchdown(0.21, 0.05, 0.2, 0.1)
    assert not hard.soft and "hard touchdown" in hard.reason
    assert not judge_touchdown(math.nan, 0.0, 0.2, 0.1).soft


def test_touchdown_descending_too_fast_is_hard() -> None:
    assert judge_touchdown(0.05, 0.05, 0.2, 0.1, vz=0.3, soft_vertical=0.5).soft
    hard = judge_touchdown(0.05, 0.05, 0.2, 0.1, vz=1.3, soft_vertical=0.5)
    assert not hard.soft and "descending 1.300 m/s" in hard.reason
    assert not judge_touchdown(0.05, 0.05, 0.2, 0.1, vz=math.nan, soft_vertical=0.5).soft


def _approach(theta_d: float, track_deg: float, bias: tuple[float, float], noise: float):
    """U flies a straight line at `track_deg` off theta_d onto a platform at the origin,
    its measured position off by a constant bias plus white noise."""
    rng = __import__("numpy").random.default_rng(7)
    w = ApproachWindow()
    heading = theta_d + math.radians(track_deg)
    for k in range(400):  # from 4 m (beyond the window) to 0 m
        d = 4.0 * (1.0 - k / 400)
        ux = -d * math.cos(heading) + bias[0] + noise * rng.standard_normal()
        uy = -d * math.sin(heading) + bias[1] + noise * rng.standard_normal()
        w.add((ux, uy), (0.0, 0.0))
    return w.judged(theta_d)


@pytest.mark.parametrize("theta_d_deg", [-45.0, -90.0, -180.0, 179.5])
def test_approach_window_judges_the_track_not_the_last_instant(theta_d_deg: float) -> None:
    th = math.radians(theta_d_deg)
    ang, los = _approach(th, 0.0, (0.0, 0.0), 0.0)
    assert abs(ang) < 1e-9 and abs(los) < 1e-9  # on the line: no error, across the wrap
    ang, los = _approach(th, 3.0, (0.0, 0.0), 0.0)
    assert ang == pytest.approx(3.0, abs=1e-6)  # a track 3 deg off is 3 deg off
    # a common position bias (0.1 m across the track) does not turn the track; at
    # 5 cm, where the gate used to judge, it is a LOS error of ~60 deg
    perp = (-math.sin(th) * 0.1, math.cos(th) * 0.1)
    ang, los = _approach(th, 0.0, perp, 0.0)
    assert abs(ang) < 1e-6
    w = ApproachWindow()
    assert 0.1 / w.r_far < math.radians(abs(los)) < 0.1 / w.r_los  # b / r over the LOS part
    ang, _ = _approach(th, 0.0, (0.0, 0.0), 0.02)  # 2 cm of white noise per sample
    assert abs(ang) < 1.0


def test_approach_window_needs_a_stretch_of_approach() -> None:
    w = ApproachWindow()
    assert w.judged(0.0) is None
    for d in (1.1, 1.0, 0.9):  # 0.2 m of it
        w.add((-d, 0.0), (0.0, 0.0))
    assert w.judged(0.0) is None
    w.add((5.0, 5.0), (0.0, 0.0))  # beyond r_far: not kept
    w.add((math.nan, 0.0), (0.0, 0.0))
    for d in (0.7, 0.5, 0.3):
        w.add((-d, 0.0), (0.0, 0.0))
    assert w.judged(0.0) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_contact_found_where_the_vehicle_stops_not_where_the_deck_was_said_to_be() -> None:
    """The deck is 0.41 m below its altitude (PX4 SIH's EKF origin): descending at 0.3
    m/s the vehicle stops there; contact after hold_s of standing still while pushed
    (the watch of the landing after the contact at the deck's altitude: no height)."""
    w = ContactWatch(touch_height_m=0.0)
    dt, z, z_ref, deck_true, t = 0.02, -1.0, -1.0, 0.41, 0.0  # NED down, deck estimate 0
    t_stop = None
    for _ in range(1000):
        z_ref = min(0.6, z_ref + 0.3 * dt)
        vz = 0.3 if z < deck_true else 0.0
        z = min(deck_true, z + vz * dt)
        if vz == 0.0 and t_stop is None:
            t_stop = t
        t += dt
        if w.update(t, 0.0 - z, vz, z_ref - z, False):
            break
    assert w.in_contact and t_stop is not None
    assert "stopped" in w.how and 0.3 - 1e-9 <= w.t_contact_s - t_stop <= 0.3 + 3 * dt + 0.1 / 0.3
    assert w.vz_contact_mps == pytest.approx(0.3)


def test_contact_from_height_or_landed_and_none_while_flying_down() -> None:
    w = ContactWatch()
    for k in range(100):  # descending at 0.3 m/s, reference 0.15 m below: not contact
        assert not w.update(k * 0.02, 1.0 - 0.006 * k, 0.3, 0.15, False)
    assert w.update(2.0, 0.01, 0.3, 0.15, False) and "within" in w.how
    w2 = ContactWatch()
    assert w2.update(0.0, 0.5, 0.0, 0.0, True) and w2.how == "reported landed"
    w3 = ContactWatch()  # hovering at its reference (no push): not contact however long
    assert not any(w3.update(k * 0.02, 0.5, 0.0, 0.0, False) for k in range(200))


def test_contact_where_the_estimate_reads_a_climb_on_the_ground() -> None:
    """PX4 SIH, pressed onto its ground: the vertical estimate read 0.1-0.15 m/s down to
    the contact, then a climb of 0.25-0.33 m/s for 4 s, then a descent of up to 0.3 m/s
    (the reference following it 0.05 m below). Never still for 0.3 s, so a watch that
    asked for standing still missed it; the contact is found hold_s into the climb, and
    the descent at contact is the one before it."""
    w, dt, t = ContactWatch(touch_height_m=0.0), 0.02, 0.0
    for _ in range(100):  # in the air: descending, the reference just below
        t += dt
        assert not w.update(t, math.nan, 0.12, 0.05, False)
    t_ground = t
    trace = [(-0.28, 4.0), (0.3, 4.0)]  # (vz down, seconds): the wander
    for vz, secs in trace:
        for _ in range(int(secs / dt)):
            t += dt
            if w.update(t, math.nan, vz, 0.05, False):
                break
        if w.in_contact:
            break
    assert w.in_contact and "stopped descending" in w.how
    assert w.t_contact_s is not None and w.t_contact_s - t_ground <= w.hold_s + 2 * dt
    assert w.vz_contact_mps == pytest.approx(0.12)
    # the reference reaching below only 0.5 s into the climb (a deck higher than it
    # looks, as flown on SIH): the speed at contact is still the descent before the climb
    w, t = ContactWatch(), 0.0
    for _ in range(50):
        t += dt
        w.update(t, 0.5, 0.1, 0.05, False)
    for k in range(100):
        t += dt
        if w.update(t, 0.5, -0.25, 0.0 if k < 25 else 0.05, False):
            break
    assert w.in_contact and w.vz_contact_mps == pytest.approx(0.1)


def test_contact_where_the_estimate_creeps_on_the_ground_reading_a_descent() -> None:
    """PX4 SIH, standing on its ground: the estimate read a descent of 0.1-0.26 m/s for
    10 s while its altitude wandered within 0.2 m, so neither speed rule fired. Found
    once it has made less than creep_m down over creep_s, pushed all along; in the
    flare, making the least way PX4 SIH's estimate made in four descents (0.159 m per
    1.5 s), it is not contact however long, nor without its altitude."""
    dt = 0.02
    w, t, z = ContactWatch(), 0.0, -1.0  # flying down at 0.106 m/s (0.159 m / 1.5 s)
    for _ in range(500):
        t, z = t + dt, z + 0.106 * dt
        assert not w.update(t, 0.5, 0.08, 0.05, False, z)
    t_ground, z_ground = t, z
    rng = np.random.default_rng(3)
    for _ in range(500):  # on the ground: vz reads 0.1-0.26 down, altitude within 0.1 m
        t += dt
        if w.update(t, 0.4, float(rng.uniform(0.1, 0.26)), 0.05, False,
                    z_ground + float(rng.uniform(-0.02, 0.02))):  # fmt: skip
            break
    assert w.in_contact and "m down in 1.5 s while pushed" in w.how, w.how
    assert w.t_contact_s is not None and w.t_contact_s - t_ground <= w.creep_s + 3 * dt
    assert w.vz_contact_mps == pytest.approx(0.08)  # the descent before it stopped
    w2, t = ContactWatch(), 0.0  # the same, altitude not given: not contact
    assert not any(w2.update(t + k * dt, 0.4, 0.15, 0.05, False) for k in range(500))
    w3, t = ContactWatch(), 0.0  # not pushed (hovering at its reference): not contact
    assert not any(w3.update(t + k * dt, 0.4, 0.15, 0.0, False, -1.0) for k in range(500))


def test_no_contact_where_a_climbing_vehicle_is_sent_down_again() -> None:
    """After a go-around: climbing at 1.4 m/s 5 m above the deck, the reference turns
    down (attempt 2); the vehicle slows through zero vertical speed and descends. Not
    contact (the emulator once read it as contact 5.1 m up); a vehicle that stops in the
    flare while pushed still is."""
    w, dt, vz, t = ContactWatch(), 0.02, -1.4, 0.0  # down positive: climbing
    for _ in range(200):
        vz = min(1.0, vz + 2.0 * dt)  # decelerating the climb, then descending
        t += dt
        assert not w.update(t, 5.1, vz, 0.5, False)
    for _ in range(30):  # stopped 0.4 m above the deck's altitude, pushed down
        t += dt
        w.update(t, 0.4, 0.0, 0.05, False)
    assert w.in_contact and "stopped descending 0.40 m" in w.how


def test_smoother_keeps_estimate_noise_from_abandoning_a_descent() -> None:
    """v_rel from estimates: 0.12 m/s true plus noise that crosses the 0.2 m/s soft
    limit now and then; raw, the descent check fails; smoothed, it holds. A real rise
    still gets through within a few time constants."""
    import numpy as np

    rng = np.random.default_rng(11)
    sm, dt = GateSmoother(tau_s=0.5), 0.02
    base = replace(GOOD, speed_u=3.0)
    raw_fail = smooth_fail = 0
    for _ in range(500):
        s = replace(base, v_rel=0.12 + 0.05 * rng.standard_normal())
        raw_fail += not evaluate(s, LIM, descent=True).ok
        smooth_fail += not evaluate(sm.apply(s, dt), LIM, descent=True).ok
    assert raw_fail > 0 and smooth_fail == 0
    for _ in range(100):  # 2 s of a real 0.4 m/s: abandoned
        out = sm.apply(replace(base, v_rel=0.4), dt)
    assert out.v_rel == pytest.approx(0.4, abs=0.01)
    assert not evaluate(out, LIM, descent=True).ok
    st = replace(base, stationary=True, landing_angle_err_deg=None)
    assert sm.apply(st, dt).landing_angle_err_deg is None  # not judged: passed through


def test_a_vehicle_on_the_deck_is_carried_with_it_not_with_its_estimate() -> None:
    touched = np.array([1.0, 2.0, -0.5])
    # a stationary deck: the touched point, whatever the estimate does since
    assert np.allclose(on_deck_position(touched, [5.0, 5.0, 0.0], [5.0, 5.0, 0.0]), touched)
    # a deck that moved 3 m north and 1 m west since: the point moved with it, height kept
    moved = on_deck_position(touched, [5.0, 5.0, 0.0], [8.0, 4.0, -9.0])
    assert np.allclose(moved, [4.0, 1.0, -0.5])
    assert moved is not touched and np.allclose(touched, [1.0, 2.0, -0.5])
