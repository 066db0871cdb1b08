"""The mission's states and transitions: each transition has a named condition, and every
transition taken is logged with it.

    CONNECT -> PREFLIGHT -> ARM -> TAKEOFF -> GUIDANCE -> TERMINAL -> LAND -> DONE
                              `--(airborne start, PIL)--^
    (any state but DONE) --safety trigger / end hold--> HOLD --fault--> ABORTED

The machine only sequences: what a state does each cycle lives in `bridge.service` (I/O)
over the pure parts (`bridge.cycle`, `bridge.terminal`, `bridge.safety`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

CONNECT, PREFLIGHT, ARM, TAKEOFF = "CONNECT", "PREFLIGHT", "ARM", "TAKEOFF"
GUIDANCE, TERMINAL, LAND, DONE = "GUIDANCE", "TERMINAL", "LAND", "DONE"
HOLD, ABORTED = "HOLD", "ABORTED"
STATES = (CONNECT, PREFLIGHT, ARM, TAKEOFF, GUIDANCE, TERMINAL, LAND, DONE, HOLD, ABORTED)
FLYING = (ARM, TAKEOFF, GUIDANCE, TERMINAL)
GUIDED = (GUIDANCE, TERMINAL)  # the guidance runs; also TAKEOFF: the vehicles are in OFFBOARD
OFFBOARD_REQUIRED = (TAKEOFF, GUIDANCE, TERMINAL)


class Transition(NamedTuple):
    src: str
    dst: str
    condition: str  # the name logged with the transition
    meaning: str


TRANSITIONS: tuple[Transition, ...] = (
    Transition(CONNECT, PREFLIGHT, "connected", "both PX4 heartbeats and both origins"),
    Transition(PREFLIGHT, ARM, "preflight_passed", "states fresh, |A-B| = L, limits checked"),
    Transition(ARM, TAKEOFF, "armed", "both in OFFBOARD and armed"),
    Transition(ARM, GUIDANCE, "airborne_start", "PIL: both already airborne in OFFBOARD"),
    Transition(TAKEOFF, GUIDANCE, "at_altitude", "both at the mission altitude and still"),
    Transition(GUIDANCE, TERMINAL, "delivered", "range below the terminal radius: gate judged"),
    Transition(TERMINAL, LAND, "on_deck", "touchdown: landed state or height above deck"),
    Transition(LAND, DONE, "disarmed", "both disarmed on the deck"),
    *(
        Transition(s, HOLD, c, m)
        for s in (CONNECT, PREFLIGHT, ARM, TAKEOFF, GUIDANCE, TERMINAL, LAND)
        for c, m in (
            ("safety_trigger", "a safety trigger (bridge.safety) or an exception"),
            ("end_hold", "delivered and asked to end in Hold"),
        )
    ),
    Transition(HOLD, ABORTED, "fault", "the hold followed a fault"),
)
ALLOWED: dict[tuple[str, str], frozenset[str]] = {}
for _t in TRANSITIONS:
    ALLOWED[(_t.src, _t.dst)] = ALLOWED.get((_t.src, _t.dst), frozenset()) | {_t.condition}


class TransitionError(RuntimeError):
    """A transition the table does not have: a bug in the sequencing, never a flight event."""


class StateMachine:
    """The current state; `goto` takes one transition of `TRANSITIONS` and logs it."""

    def __init__(self, log: Callable[[str], None], state: str = CONNECT) -> None:
        self.state = state
        self._log = log
        self.history: list[tuple[str, str, str]] = []  # (src, dst, condition)

    def goto(self, dst: str, condition: str, detail: str) -> None:
        """Take the transition to `dst` because `condition` holds; `detail` says how."""
        src = self.state
        if condition not in ALLOWED.get((src, dst), ()):
            raise TransitionError(f"no transition {src} -> {dst} on {condition!r}")
        self.state = dst
        self.history.append((src, dst, condition))
        self._log(f"{src} -> {dst} [{condition}]: {detail}")
