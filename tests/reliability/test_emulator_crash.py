"""The emulator *process* SIGKILLed while the bridge flies (real time, as `tandem demo
--realtime` starts it): the bridge holds within its telemetry timeout naming the lost
telemetry, its files are whole; a restarted emulator (on the ground, disarmed) lets a fresh
mission through preflight into take-off."""

from __future__ import annotations

import json
import re
import signal
import socket
import threading
import time
from pathlib import Path

from bridge_helpers import STATIONARY, case_of

from bridge.links import AutopilotLink
from bridge.platform import PlatformFeed
from bridge.service import Mission, MissionConfig, Outcome
from mavwire.zenoh_session import open_session
from tandem_cli.procs import Helper, free_port, start_emulator, start_platform

PARAMS = ("MPC_TILTMAX_AIR=70", "MPC_XY_VEL_MAX=25", "MPC_ACC_HOR_MAX=25")
TIMEOUT_S = 0.3


class Flight:
    """A Mission in a thread on fresh links to udpin ports `ports`."""

    def __init__(self, ports: tuple[int, int], zp: int, out: Path) -> None:
        self.links = tuple(
            AutopilotLink(f"udpin:127.0.0.1:{p}", n) for p, n in zip(ports, "AB", strict=True)
        )
        self.session = open_session([f"tcp/127.0.0.1:{zp}"], [])
        self.feed = PlatformFeed(self.session)
        cfg = MissionConfig(case=case_of(STATIONARY, "thetaL-90"), altitude_m=3.0, end="hold",
                            telemetry_timeout_s=TIMEOUT_S, connect_timeout_s=15.0)  # fmt: skip
        out.mkdir()
        self.out = out
        self.mission = Mission(cfg, *self.links, self.feed, out, None, None, log=lambda s: None)
        self.outcome: Outcome | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.outcome = self.mission.run()
        finally:
            self.feed.close()
            self.session.close()
            for link in self.links:
                link.close()

    def wait_state(self, states: tuple[str, ...], limit_s: float) -> float | None:
        """Wall time when the mission is first in one of `states` (None: not within)."""
        end = time.monotonic() + limit_s
        while time.monotonic() < end and self.thread.is_alive():
            if self.mission.state in states:
                return time.monotonic()
            time.sleep(0.002)
        return time.monotonic() if self.mission.state in states else None


def emulator(ports: tuple[int, int]) -> Helper:
    return start_emulator(STATIONARY, "thetaL-90", ports, "px4", "rigid", lockstep=False,
                          altitude_m=3.0, params=PARAMS)  # fmt: skip


def test_emulator_killed_in_flight_then_restarted(tmp_path: Path) -> None:
    ports = (free_port(), free_port())
    zp = free_port(socket.SOCK_STREAM)
    helpers: list[Helper] = []
    try:
        helpers.append(start_platform(zp, STATIONARY, "thetaL-90", clock=False))
        first = Flight(ports, zp, tmp_path / "run")
        helpers.append(emulator(ports))
        assert first.wait_state(("GUIDANCE", "TERMINAL"), 40.0), first.mission.state
        time.sleep(0.5)  # well into guidance
        helpers[-1].proc.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        t_stop = first.wait_state(("HOLD", "ABORTED", "DONE"), 5.0)
        assert t_stop is not None, first.mission.state
        # detected at the first cycle past the timeout (one 10 ms cycle of slack + load)
        assert t_stop - t_kill <= TIMEOUT_S + 0.15, t_stop - t_kill
        first.thread.join(30)
        assert first.outcome is not None and not first.outcome.delivered
        oc = first.outcome
        assert oc.state in ("HOLD", "ABORTED"), (oc.state, oc.reason)
        m = re.match(r"([AB]): telemetry (\d+\.\d+) s old \(timeout 0\.3 s\)", oc.reason)
        assert m, oc.reason
        # the reason rounds the age to 1 ms: 0.3004 s reads "0.300"
        assert TIMEOUT_S <= float(m.group(2)) <= TIMEOUT_S + 0.15, oc.reason
        # the files are whole: every line parses, the summary names the reason
        summary = json.loads((first.out / "summary.json").read_text())
        assert summary["safety"]["reason"] == oc.reason
        tel = (first.out / "telemetry.jsonl").read_text().splitlines()
        assert len(tel) > 100 and all(json.loads(x)["vehicle"] in "AB" for x in tel)
        events = [
            json.loads(x)["text"] for x in (first.out / "events.jsonl").read_text().splitlines()
        ]
        assert any("GUIDANCE" in e for e in events) and any("telemetry" in e for e in events), (
            events
        )

        # a restarted emulator starts on the ground, disarmed: a fresh mission preflights,
        # arms and takes off (stopped there: the take-over rule is about armed vehicles)
        helpers.pop().stop()
        second = Flight(ports, zp, tmp_path / "restart")
        helpers.append(emulator(ports))
        assert second.wait_state(("TAKEOFF",), 30.0), (second.mission.state, second.outcome)
        second.mission.stop.signal = "SIGINT"
        second.thread.join(30)
        assert second.outcome is not None and second.outcome.reason == "SIGINT received"
        events2 = [
            json.loads(x)["text"] for x in (second.out / "events.jsonl").read_text().splitlines()
        ]
        assert not any("already armed" in e for e in events2), events2
        assert any("TAKEOFF" in e for e in events2), events2
        print(f"held {t_stop - t_kill:.3f} s after the kill: {oc.state}, {oc.reason}")
    finally:
        for h in reversed(helpers):
            h.stop()
