"""The real-time cycle starts on telemetry: when both vehicles' newest positions are in, not
before the rate cap, at the latest on the tick; and the loop timers add up.

`Mission._wait_cycle` is driven with two stand-in links whose samples arrive at chosen
wall times (the links' sockets are replaced by a wait that sleeps to the next arrival).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
import pytest

from bridge import service
from bridge.links import Kinematics
from bridge.loop_timing import LoopClock, StageTimer
from bridge.service import RATE_CAP, Mission

DT = 0.01


class _Link:
    """A link whose next LOCAL_POSITION_NED (stamp ms) arrives at a wall time."""

    def __init__(self, name: str, stamp_ms: int) -> None:
        self.name = name
        self.kin = Kinematics(stamp_ms, np.zeros(3), np.zeros(3), time.monotonic())
        self.pending: list[tuple[float, int]] = []

    def arrive(self, at: float, stamp_ms: int) -> None:
        self.pending.append((at, stamp_ms))

    def poll(self, until: Callable[[], bool] | None = None) -> int:
        """As `AutopilotLink.poll`: every arrived sample, or up to the one after which
        `until` holds."""
        now, n = time.monotonic(), 0
        for at, stamp in list(self.pending):
            if at <= now:
                self.kin = Kinematics(stamp, np.zeros(3), np.zeros(3), now)
                self.pending.remove((at, stamp))
                n += 1
                if until is not None and until():
                    break
        return n


def _mission(monkeypatch, trigger: str = "telemetry") -> SimpleNamespace:
    links = [_Link("A", 100), _Link("B", 100)]

    def wait(ls: list[_Link], timeout: float) -> bool:  # sleep to the next arrival
        nxt = min((at for link in ls for at, _ in link.pending), default=float("inf"))
        time.sleep(max(0.0, min(timeout, nxt - time.monotonic())))
        return True

    monkeypatch.setattr(service, "wait_readable", wait)
    cfg = SimpleNamespace(trigger=trigger, lockstep=False, setpoint_rate_hz=None, dt=DT)
    m = SimpleNamespace(cfg=cfg, links=links, triggers={"telemetry": 0, "tick": 0},
                        _used_ms={"A": 100, "B": 100}, _last_cycle_wall=None)  # fmt: skip
    m._event_driven = lambda: Mission._event_driven(m)
    m._fresh_pair = lambda: Mission._fresh_pair(m)
    return m


def test_cycle_starts_when_both_positions_are_in(monkeypatch) -> None:
    m = _mission(monkeypatch)
    t0 = time.monotonic()
    m.links[0].arrive(t0 + 0.02, 110)
    m.links[1].arrive(t0 + 0.05, 110)  # B's sample is the later one: the trigger
    Mission._wait_cycle(m, t0 + 2.0)
    waited = time.monotonic() - t0
    assert m.triggers == {"telemetry": 1, "tick": 0}
    assert 0.05 <= waited < 1.5, waited  # after B's arrival, long before the tick
    # the start delay runs from B's sample (the one that completed the pair), not A's
    delay = Mission._start_delay(m, time.monotonic())
    assert delay is not None and 0.0 <= delay < waited - 0.03, (delay, waited)


def test_one_vehicle_silent_falls_back_to_the_tick(monkeypatch) -> None:
    m = _mission(monkeypatch)
    t0 = time.monotonic()
    m.links[0].arrive(t0 + 0.01, 110)  # B never sends: only the deadline ends the wait
    late = Mission._wait_cycle(m, t0 + 0.1)
    assert m.triggers == {"telemetry": 0, "tick": 1}
    assert time.monotonic() - t0 >= 0.1 and late >= 0.0


def test_rate_cap_holds_a_cycle_back(monkeypatch) -> None:
    m = _mission(monkeypatch)
    t0 = time.monotonic()
    m._last_cycle_wall = t0  # a cycle just ran; both fresh samples are already in
    for link in m.links:
        link.arrive(t0, 110)
    Mission._wait_cycle(m, t0 + 2.0)
    assert m.triggers["telemetry"] == 1
    assert time.monotonic() - t0 >= RATE_CAP * DT
    # held back by the cap: the start delay is the hold (the pair was in at t0)
    delay = Mission._start_delay(m, time.monotonic())
    assert delay is not None and delay >= RATE_CAP * DT - 0.002, delay


@pytest.mark.parametrize("lockstep, rate, mode", [(True, None, False), (False, 20.0, False),
                                                  (False, None, True)])  # fmt: skip
def test_event_driven_only_in_real_time_with_a_setpoint_per_cycle(
    monkeypatch, lockstep: bool, rate: float | None, mode: bool
) -> None:
    m = _mission(monkeypatch)
    m.cfg.lockstep, m.cfg.setpoint_rate_hz = lockstep, rate
    assert Mission._event_driven(m) is mode
    m.cfg.trigger = "tick"
    assert Mission._event_driven(m) is False


def test_stage_timer_and_loop_clock() -> None:
    timer, loop = StageTimer(), LoopClock()
    assert loop.as_dict(0.0) == {}
    t0 = time.perf_counter()
    for k in range(3):
        timer.start()
        loop.cycle(10.0 + k * DT)
        time.sleep(0.002)
        timer.lap("wait")
        timer.lap("compute")
    wall = time.perf_counter() - t0
    st = timer.stats()
    assert st["wait"]["n"] == st["compute"]["n"] == 3
    assert st["wait"]["p50"] >= 0.002 and st["wait"]["total"] + st["compute"]["total"] <= wall
    d = loop.as_dict(10.0 + 3 * DT)
    assert d["cycles"] == 3 and d["sim_s"] == pytest.approx(3 * DT)
    assert d["speed_x"] == pytest.approx(d["sim_s"] / d["wall_s"])
