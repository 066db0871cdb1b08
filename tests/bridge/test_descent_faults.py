"""Faults during the descent, while the vehicles are within 1 m of the deck: telemetry
loss, platform feed loss, a platform that brakes or swerves. Each ends in a go-around or
a hold above the deck, never a hard touchdown (issue 12). M1: the platform at 20 m/s."""

from __future__ import annotations

import math

import pytest
from bridge_helpers import MANEUVERING, case_of, fly_in_process

NEAR_M = 1.0  # "within 1 m of the deck" (deck at NED down 0)
DRIFT_MPS = 20.0  # an estimate running off on the deck


def _near(emu) -> bool:
    return all(-emu.truth(i).pos_world[2] < NEAR_M for i in (0, 1))


def _when_near(action):
    def inject(emu, record, pub=None) -> bool:
        if not _near(emu):
            return False
        record["t_s"] = emu.time_ms / 1000.0
        record["height_m"] = min(-emu.truth(i).pos_world[2] for i in (0, 1))
        action(emu) if pub is None else action(pub)
        return True

    return inject


def _fly(tmp_path, stall_s: float = 0.25, **kw):
    """M1 from the air (ideal response); the world steps on after `stall_s` of wall time
    without both setpoints (a vehicle whose telemetry is lost must not freeze it)."""
    case = case_of(MANEUVERING, "M1")
    return fly_in_process(case, tmp_path, end="land", lockstep_timeout_s=stall_s, **kw)


def _never_hard(fl) -> dict:
    s = fl.outcome.summary
    assert "t_s" in fl.injected, "the fault was never injected (no descent below 1 m)"
    assert 0.0 < fl.injected["height_m"] < NEAR_M
    assert not s["hard_landing"], s["touchdown"]
    td = s["touchdown"]
    assert td is None or (td["soft"] and td["v_rel_mps"] < 0.2), td
    assert fl.outcome.reason != "mission complete" or (td is not None and td["soft"])
    return s


def _held_above_the_deck(fl) -> None:
    """Ended in a commanded hold with both vehicles airborne, none touched down."""
    s = fl.outcome.summary
    assert fl.outcome.state in ("HOLD", "ABORTED") and s["safety"]["reason"]
    assert s["touchdown"] is None
    for i in (0, 1):
        tr = fl.emu.truth(i)
        assert not tr.on_ground and tr.armed, (i, tr)
        assert tr.mode == (4, 3)  # AUTO.LOITER


def _events(s, part: str) -> list[str]:
    return [e["text"] for e in s["events"] if part in e["text"]]


@pytest.mark.slow
def test_telemetry_loss_near_the_deck_goes_around_then_holds(tmp_path) -> None:
    fl = _fly(tmp_path, 0.05, inject=_when_near(lambda e: e.set_telemetry(1, False)))
    s = _never_hard(fl)
    # the gate's freshness bound (0.2 s) abandons the descent if a cycle sees B's state
    # between 0.2 and 0.3 s old (a go-around), else the safety timeout (0.3 s) holds at
    # once (in lockstep the first cycle without B waits up to 0.5 s of wall time)
    for text in _events(s, "abandoned"):
        assert "B state" in text and "old" in text, text
    assert "B: telemetry" in fl.outcome.reason
    _held_above_the_deck(fl)


@pytest.mark.slow
def test_platform_feed_loss_near_the_deck_goes_around_then_holds(tmp_path) -> None:
    def stop(pub) -> None:
        pub.fault, pub.fault_at_s = "stop", -math.inf

    fl = _fly(tmp_path, platform_inject=_when_near(stop))
    s = _never_hard(fl)
    # the last state is predicted on (maneuver model) until the gate's freshness bound
    # or a check on the prediction abandons the descent, or the timeout holds at once
    for text in _events(s, "abandoned"):
        assert "going around" in text, text
    assert fl.outcome.reason.startswith("platform: state"), fl.outcome.reason
    _held_above_the_deck(fl)


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["brake", "swerve"])
def test_platform_maneuver_near_the_deck_goes_around(tmp_path, fault: str) -> None:
    fl = _fly(tmp_path, platform_inject=_when_near(lambda pub: pub.trigger(fault)))
    s = _never_hard(fl)
    gate = s["terminal"]["gate"]
    td = s["touchdown"]
    if gate["go_arounds"] == 0:
        # the tracking absorbed it: a soft contact, as the vehicles measured it, on the
        # attempt that was flying when the platform braked/swerved
        assert td is not None and td["soft"] and td["attempt"] == 1, (gate, td)
        assert fl.outcome.reason == "mission complete"
        return
    first = gate["attempts"][0]
    assert first["result"] == "abandoned" and first["min_height_m"] < NEAR_M, first
    # then: delivered softly on a retry, or a commanded hold away from the deck
    if td is None:
        assert fl.outcome.state == "HOLD" and "gate:" in fl.outcome.reason
        _held_above_the_deck(fl)
    else:
        assert td["attempt"] >= 2 and td["soft"]


def test_an_estimate_drifting_on_the_deck_does_not_hold_a_delivered_payload(tmp_path):
    """On the ground PX4's estimate drifts while the vehicle stands still (SIH: two
    vehicles on the deck read 2.06 -> 2.50 m apart within 4 s, the link-stretch trigger
    held a delivered payload). A vehicle in contact counts where it touched the deck,
    carried with the deck: A's estimate running off once it stands on the moving deck
    (fast: the emulator's vehicles settle within a tenth of a second) is not a stretched
    link, and the landing completes."""

    def drift_when_down(emu, record) -> bool:
        if not emu.truth(0).on_ground:
            return False
        record["t_s"] = emu.time_ms / 1000.0
        emu.set_position_drift(0, (0.0, DRIFT_MPS, 0.0))
        return True

    fl = _fly(tmp_path, inject=drift_when_down)
    s = fl.outcome.summary
    assert "t_s" in fl.injected, "A never stood on the deck"
    assert fl.outcome.state == "DONE" and fl.outcome.delivered, fl.outcome.reason
    assert not s["hard_landing"]
    # the drift ran long enough to have stretched the link's estimate past its tolerance
    drifted_m = DRIFT_MPS * (fl.emu.time_ms / 1000.0 - fl.injected["t_s"])
    assert drifted_m > 0.5, drifted_m


def test_the_payload_rides_the_moving_deck_after_touchdown(tmp_path) -> None:
    """The emulator's deck carries what stands on it (`sim_autopilot.deck`): M1's vehicles,
    landed and disarmed on the platform moving at 20 m/s, are still on the deck at the
    end, each within its link half-length (1 m) and the touchdown tolerance of its centre
    (a static ground would have left them behind at 0.2 m per cycle)."""
    fl = _fly(tmp_path)
    s = fl.outcome.summary
    assert fl.outcome.state == "DONE" and fl.outcome.delivered, fl.outcome.reason
    assert not s["hard_landing"]
    t_s = fl.emu.time_ms / 1000.0
    (cn, ce), vel = fl.emu.deck.motion(t_s)
    assert math.hypot(*vel) > 15.0  # the deck is moving
    for i in (0, 1):
        tr = fl.emu.truth(i)
        assert tr.on_ground and not tr.armed, (i, tr)
        off = math.hypot(tr.pos_world[0] - cn, tr.pos_world[1] - ce)
        assert off < 1.0 + 0.25, (i, off)
        # at the deck's velocity of the last step (it accelerates: M1 turns)
        assert math.hypot(tr.vel[0] - vel[0], tr.vel[1] - vel[1]) < 0.05


def _vertical_drift_from_takeoff(emu, record) -> bool:
    """A's altitude estimate reads high, drifting 0.04 m/s from the take-off on (PX4 SIH's
    EKF2 read up to 1.3 m high); its barometer (ALTITUDE) does not."""
    if emu.truth(0).on_ground:
        return False
    record["t_s"] = emu.time_ms / 1000.0
    emu.set_position_drift(0, (0.0, 0.0, -0.04))
    return True


@pytest.mark.parametrize("baro", ["on", "off"])
def test_a_drifting_altitude_estimate_lands_softly_on_the_barometer(tmp_path, baro) -> None:
    """From the ground (the barometer calibrated at rest): with the correction the flare
    starts where the truth is 1 m above the deck and both vehicles land softly on the
    emulator's truth; without it A believes itself metres higher than it is and meets the
    deck at the descent speed, a hard landing."""
    case = case_of("scenarios/paper-stationary.toml", "thetaL-90")
    fl = fly_in_process(
        case, tmp_path, airborne=False, end="land", inject=_vertical_drift_from_takeoff,
        baro_correction=baro,
    )  # fmt: skip
    s = fl.outcome.summary
    assert "t_s" in fl.injected
    drift_m = 0.04 * (fl.emu.time_ms / 1000.0 - fl.injected["t_s"])
    assert drift_m > 1.6, drift_m  # beyond the flare's 1 m and the deck margin's 0.6 m
    if baro == "off":
        assert s["hard_landing"] or not fl.outcome.delivered, s["touchdown"]
        return
    b = s["baro_correction"]["A"]
    assert b["on"] and b["calibrated"], b
    assert b["offset_m"] == pytest.approx(-drift_m, abs=0.15), b
    assert fl.outcome.state == "DONE" and fl.outcome.delivered, fl.outcome.reason
    td = s["touchdown"]
    assert not s["hard_landing"] and td["soft"], td
    for i in (0, 1):
        tr = fl.emu.truth(i)
        assert tr.on_ground and not tr.armed, (i, tr)


def test_a_vehicle_whose_estimate_reads_a_descent_on_the_deck_settles_after_six_seconds(
    tmp_path,
) -> None:
    """On PX4 SIH a vehicle standing on the ground read a descent of 0.1-0.26 m/s for 10 s,
    its altitude creeping, while PX4's land detector said "in air" (it sees contact only
    under a descent setpoint of 0.9 MPC_LAND_SPEED): neither "stopped descending" nor
    "crept" fired and the landing's 30 s ran out. From the moment the mission lands, A's
    estimate does the same here (0.15 m/s of descent read, 0.04 m/s of creep: 0.06 m per
    1.5 s, over the crept rule's 0.05 m). SETTLE_MAX_S settles it, and the press that
    follows makes the land detector see the ground: both disarm on the deck."""
    from bridge.terminal import SETTLE_MAX_S

    def on_event(emu, line: str) -> None:
        if "-> LAND" in line and "t_s" not in injected:
            injected["t_s"] = emu.time_ms / 1000.0
            emu.set_velocity_bias(0, (0.0, 0.0, 0.15))
            emu.set_position_drift(0, (0.0, 0.0, 0.04))
            emu.set_px4_land_detector(0)

    injected: dict[str, float] = {}
    case = case_of("scenarios/paper-stationary.toml", "thetaL-90")
    fl = fly_in_process(case, tmp_path, end="land", on_event=on_event)
    assert "t_s" in injected, "never reached LAND"
    assert fl.outcome.state == "DONE" and fl.outcome.delivered, fl.outcome.reason
    settled = [e for e in fl.outcome.summary["events"] if "A: settled on the deck" in e["text"]]
    assert len(settled) == 1 and "pushed" in settled[0]["text"], settled
    waited = settled[0]["t_s"] - injected["t_s"]
    assert SETTLE_MAX_S - 0.05 <= waited < SETTLE_MAX_S + 1.0, waited
    for i in (0, 1):
        tr = fl.emu.truth(i)
        assert tr.on_ground and not tr.armed, (i, tr)
