"""The moving deck (sim_autopilot.deck): its motion, the ground it gives a vehicle standing
on it, the messages it refuses, and its feed from the platform's Zenoh messages."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mavwire.geodetic import Geodetic
from mavwire.platform_record import CLOCK_SIM, PlatformState
from mavwire.zenoh_session import open_session
from sim_autopilot.deck import ACCEL_HORIZON_S, MAX_SPEED_MPS, Deck, DeckFix
from sim_autopilot.deck_feed import subscribe_deck
from sim_autopilot.geo import DEFAULT_ORIGIN, reproject
from sim_autopilot.world import Start, World
from tandem_cli.procs import free_port

FIX = DeckFix(centre=(10.0, -4.0), vel=(3.0, 1.0), acc=(0.5, -2.0), t_s=2.0)


def _deck(fix: DeckFix = FIX) -> Deck:
    d = Deck()
    assert d.update(fix, fix.t_s) is None
    return d


def test_motion_is_the_fix_under_constant_acceleration_within_the_horizon() -> None:
    d = _deck()
    for tau in (0.0, 0.05, ACCEL_HORIZON_S):
        (cn, ce), (vn, ve) = d.motion(FIX.t_s + tau)
        for k, (c, v) in enumerate(((cn, vn), (ce, ve))):
            p0, v0, a = FIX.centre[k], FIX.vel[k], FIX.acc[k]
            assert c == pytest.approx(p0 + v0 * tau + 0.5 * a * tau * tau, abs=1e-12)
            assert v == pytest.approx(v0 + a * tau, abs=1e-12)


@pytest.mark.parametrize("t", [2.1, 2.19, 2.21, 2.5, 4.0, 1.7])
def test_the_velocity_is_the_derivative_of_the_centre(t: float) -> None:
    """Continuous through the acceleration horizon: the position's finite difference is
    the velocity stated, on both sides of it (and the velocity stops changing past it)."""
    d = _deck()
    h = 1e-5
    (p1, _), (p2, _), (_, v) = d.motion(t - h), d.motion(t + h), d.motion(t)
    for k in range(2):
        assert (p2[k] - p1[k]) / (2 * h) == pytest.approx(v[k], abs=1e-6)
    far = d.motion(FIX.t_s + 10.0)[1]
    edge = d.motion(FIX.t_s + ACCEL_HORIZON_S)[1]
    assert far == pytest.approx(edge, abs=1e-12)


def test_the_ground_moves_with_the_deck_only_within_its_footprint() -> None:
    d = _deck()
    assert Deck().ground_velocity(0.0, 0.0, 0.0) == (0.0, 0.0)  # no fix yet: still
    (cn, ce), v = d.motion(3.0)
    assert d.ground_velocity(cn, ce, 3.0) == v
    r = d.radius_m
    assert d.ground_velocity(cn + 0.99 * r, ce, 3.0) == v
    assert d.ground_velocity(cn, ce - 1.01 * r, 3.0) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("fix", "why"),
    [
        (DeckFix((math.nan, 0.0), (0.0, 0.0), (0.0, 0.0), 3.0), "non-finite"),
        (DeckFix((0.0, 0.0), (MAX_SPEED_MPS + 1, 0.0), (0.0, 0.0), 3.0), "beyond"),
        (DeckFix((0.0, 0.0), (1.0, 0.0), (0.0, 50.0), 3.0), "beyond"),
        (DeckFix((0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 4.5), "ahead"),
        (DeckFix((0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 1.0), "older"),
    ],
)
def test_a_broken_or_stale_message_leaves_the_deck_as_it_was(fix: DeckFix, why: str) -> None:
    d = _deck()
    assert why in d.update(fix, 3.0)
    assert d.fix == FIX


def test_the_radius_must_be_positive() -> None:
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="radius_m"):
            Deck(bad)


def test_a_vehicle_standing_on_the_deck_is_carried_and_one_off_it_stands_still() -> None:
    w = World([Start((0.0, 0.0, 0.0)), Start((5.0, 0.0, 0.0))], [1.0, 1.0])
    dt, g = 0.01, (3.0, -1.0)
    for _ in range(100):
        w.step(dt, [None, None], [0.2, 0.2], [[0.0] * 3] * 2, [g, (0.0, 0.0)])
    assert w.p[0][:2] == pytest.approx([3.0, -1.0], abs=1e-9)
    assert w.v[0] == pytest.approx([3.0, -1.0, 0.0])
    assert w.p[1] == pytest.approx([5.0, 0.0, 0.0]) and w.v[1] == [0.0, 0.0, 0.0]
    assert w.grounded == [True, True]


def test_the_rigid_pair_on_the_deck_goes_with_it_without_turning() -> None:
    w = World(
        [Start((0.0, 1.0, 0.0)), Start((0.0, -1.0, 0.0))], [1.0, 1.0], "rigid", link_length=2.0
    )
    phi0 = w.phi
    for _ in range(200):
        w.step(0.01, [None, None], [0.2, 0.2], [[0.0] * 3] * 2, [(2.0, 0.0), (2.0, 0.0)])
    assert w.p[0] == pytest.approx([4.0, 1.0, 0.0], abs=1e-9)
    assert w.p[1] == pytest.approx([4.0, -1.0, 0.0], abs=1e-9)
    assert w.phi == phi0 and w.v[0][:2] == pytest.approx([2.0, 0.0])


def test_the_feed_places_the_deck_in_the_world_frame_on_the_mission_clock() -> None:
    """A platform stating its own origin 100 m north and 50 m east of the world's: the
    deck's centre is its position plus that offset; on the mission clock its time of
    validity is the stamp."""
    lat, lon = reproject(DEFAULT_ORIGIN, 100.0, 50.0)
    st = PlatformState(
        seq=1, stamp_us=7_250_000, clock=CLOCK_SIM, origin=Geodetic(lat, lon, 488.0),
        pos_ned=np.array([-3.0, 4.0, 0.0]), vel_ned=np.array([2.0, 0.5, 0.0]),
        acc_ned=np.zeros(3), a_max=1.0,
    )  # fmt: skip
    ep = f"tcp/127.0.0.1:{free_port(__import__('socket').SOCK_STREAM)}"
    deck = Deck()
    sub_s, pub_s = open_session([ep], []), open_session([], [ep])
    try:
        _sub = subscribe_deck(sub_s, deck, DEFAULT_ORIGIN, lambda: 7.25)
        pub = pub_s.declare_publisher("tandem/platform/state")
        end = time.monotonic() + 10.0
        while deck.fix is None and time.monotonic() < end:
            pub.put(st.encode())
            time.sleep(0.05)
    finally:
        pub_s.close()
        sub_s.close()
    f = deck.fix
    assert f is not None, "no platform message reached the deck within 10 s"
    assert f.centre == pytest.approx((97.0, 54.0), abs=1e-3)
    assert f.vel == (2.0, 0.5) and f.t_s == pytest.approx(7.25)
