"""Crash and restart: the bridge SIGKILLed mid-flight leaves the vehicles to their
offboard-loss failsafe within COM_OF_LOSS_T, what it wrote before is on disk, and a
restarted bridge refuses to take over vehicles in flight."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

from bridge_helpers import STATIONARY, case_of

from bridge.links import AutopilotLink
from bridge.platform import PlatformFeed
from bridge.service import Mission, MissionConfig
from mavwire.zenoh_session import open_session
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from sim_autopilot.scenario import config_from_case
from tandem_cli.procs import ROOT, free_port, start_platform

OFFBOARD = (6, 0)
FAILSAFE_MODE = {0: (3, 0), 3: (4, 5), 4: (4, 6), 5: (4, 3)}
# capable of the paper's 25 m/s, 25 m/s^2 mission (the px4 response's defaults are stock PX4)
PAPER_VEHICLE = {"MPC_TILTMAX_AIR": 70.0, "MPC_XY_VEL_MAX": 25.0, "MPC_ACC_HOR_MAX": 25.0}


def test_bridge_killed_in_flight_failsafe_files_and_no_takeover(tmp_path) -> None:
    case = case_of(STATIONARY, "thetaL-90")
    pa, pb, zp = free_port(), free_port(), free_port(socket.SOCK_STREAM)
    base = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(response="px4", params=PAPER_VEHICLE, bind_port=0,
                          target_port=t, start_ned=(0.0, case.link.L * i, 0.0))
            for i, t in enumerate((pa, pb))
        ),
        coupling="rigid",
        lockstep=True,
    )  # fmt: skip
    emu = Emulator(config_from_case(case, base, altitude_m=10.0))
    out = tmp_path / "run"
    bridge = subprocess.Popen(
        [sys.executable, "-m", "tandem_cli.cli", "fly", "--lockstep", "--no-rrd", "--altitude", "5",
         "--a", f"udpin:127.0.0.1:{pa}", "--b", f"udpin:127.0.0.1:{pb}",
         "--zenoh-listen", f"tcp/127.0.0.1:{zp}", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    platform = None
    try:
        time.sleep(1.0)  # the bridge binds its sockets before the vehicles talk
        platform = start_platform(zp, STATIONARY, "thetaL-90", clock=True)
        emu.start()
        flying = emu.wait_until(lambda e: e.truth(0).armed and -e.truth(0).pos_world[2] > 2.0, 60.0)
        assert flying, "the bridge never got the vehicles airborne"
        bridge.send_signal(signal.SIGKILL)
        bridge.wait(5)
        t_kill = emu.time_ms / 1000.0
        loss_t = emu.param(0, "COM_OF_LOSS_T")
        left = emu.wait_until(lambda e: all(e.truth(i).mode != OFFBOARD for i in range(2)), 10.0)
        assert left, [emu.truth(i).mode for i in range(2)]
        t_left = emu.time_ms / 1000.0
        assert t_left - t_kill <= loss_t + 0.3, (t_kill, t_left, loss_t)
        act = int(emu.param(0, "COM_OBL_RC_ACT"))
        modes = {emu.truth(i).mode for i in range(2)}
        # the mode COM_OBL_RC_ACT names (PX4: 0 Position, 3 RTL, 4 Land, 5 Hold)
        assert modes == {FAILSAFE_MODE[act]}, (act, modes)
        # nothing written before the crash is lost: every line is whole and parses
        lines = (out / "telemetry.jsonl").read_text().splitlines()
        assert len(lines) > 500 and all(json.loads(x)["vehicle"] in "AB" for x in lines)
        events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
        assert any("TAKEOFF" in e["text"] for e in events), events
        # a restarted bridge sees armed vehicles in the air and refuses to take over
        links = (AutopilotLink(f"udpin:127.0.0.1:{pa}", "A"),
                 AutopilotLink(f"udpin:127.0.0.1:{pb}", "B"))  # fmt: skip
        session = open_session([f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"], [])
        feed = PlatformFeed(session)
        try:
            out2 = tmp_path / "restart"
            out2.mkdir()
            cfg = MissionConfig(case=case, connect_timeout_s=3.0)
            oc = Mission(cfg, *links, feed, out2, None, None, log=lambda s: None).run()
        finally:
            feed.close()
            session.close()
            for link in links:
                link.close()
        assert oc.state in ("HOLD", "ABORTED") and "already armed" in oc.reason, oc.reason
        assert all(emu.truth(i).mode != OFFBOARD for i in range(2))
        print("failsafe after", round(t_left - t_kill, 2), "s; action", act, modes)
    finally:
        if bridge.poll() is None:
            bridge.kill()
        if platform is not None:
            platform.stop()
        emu.stop()
