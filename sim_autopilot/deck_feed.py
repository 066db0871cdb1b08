"""Feed a `sim_autopilot.deck.Deck` from the platform's Zenoh messages.

The platform's record (`mavwire.platform_record`) states its position about its own
origin; the fix is moved to the emulator's world origin. Its time of validity: on the
mission clock (lockstep) the stamp is the vehicles' own time, so it is the world's time
as it is; on UNIX time the message's age on the wall clock is taken off the world's time
at arrival. Messages that do not decode, or that `Deck.update` does not take, are dropped
(the bridge reports such messages; here they only leave the deck as it was).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import zenoh

from mavwire.platform_record import CLOCK_SIM, DEFAULT_KEY, PlatformMessageError, decode
from sim_autopilot.deck import Deck, DeckFix
from sim_autopilot.geo import Origin, project


def subscribe_deck(
    session: zenoh.Session,
    deck: Deck,
    world_origin: Origin,
    world_now_s: Callable[[], float],
    key: str = DEFAULT_KEY,
) -> Any:
    """Subscribe `deck` to the platform on `key`; returns the subscriber (keep it)."""

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            st = decode(sample.payload.to_bytes())
        except PlatformMessageError:
            return
        on, oe = project(world_origin, st.origin.lat_deg, st.origin.lon_deg)
        now_s = world_now_s()
        if st.clock == CLOCK_SIM:
            t_s = st.stamp_us * 1e-6
        else:
            t_s = now_s - (time.time() - st.stamp_us * 1e-6)
        deck.update(
            DeckFix(
                centre=(on + float(st.pos_ned[0]), oe + float(st.pos_ned[1])),
                vel=(float(st.vel_ned[0]), float(st.vel_ned[1])),
                acc=(float(st.acc_ned[0]), float(st.acc_ned[1])),
                t_s=t_s,
            ),
            now_s,
        )

    return session.declare_subscriber(key, on_sample)
