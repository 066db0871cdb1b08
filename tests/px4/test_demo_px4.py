"""`tandem demo --px4`: two real PX4 SIH vehicles, the platform publisher and the bridge
start, the mission flies into guidance, and everything is stopped afterwards."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

from sim_autopilot.px4_sitl import Px4Ports
from tandem_cli import px4_demo
from tandem_cli.cli import build_parser


def _children() -> list[str]:
    """Command lines of this process's live children."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == me:
                out.append((d / "cmdline").read_bytes().replace(b"\0", b" ").decode())
        except (OSError, ValueError, IndexError):
            continue
    return out


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_demo_px4_flies_into_guidance_and_stops_everything(
    px4_install, px4_instances, tmp_path
) -> None:
    before = set(_children())  # a test run's own helpers (xdist, multiprocessing)
    base = px4_instances[0]
    # a short guidance phase (--t-max) ends the flight in a hold (a mission the preflight's
    # rehearsal would refuse: it is off); the looser link, telemetry and platform-age
    # bounds keep a loaded machine from ending it earlier (this tests the harness, not
    # formation keeping)
    args = build_parser().parse_args(
        ["demo", "--px4", str(px4_install.root), "--px4-instance-base", str(base),
         "--t-max", "3", "--rehearsal", "off", "--link-tolerance", "1.5",
         "--telemetry-timeout", "1.0",
         "--platform-timeout", "1.0",
         "--no-rrd", "--out", str(tmp_path)]
    )  # fmt: skip
    out = tmp_path / "thetaL-90"
    out.mkdir()
    outcome, truth = px4_demo.fly_px4(args, *px4_demo.STATIONARY, out, log=lambda *_: None)
    texts = [e["text"] for e in outcome.summary["events"]]
    assert any("-> GUIDANCE" in t for t in texts), texts
    assert not outcome.delivered and outcome.state == "ABORTED", outcome.reason
    # the time-out, or on a starved machine an earlier safety trigger, ended guidance in a
    # hold that both real vehicles confirmed with their own heartbeats
    safety = outcome.summary["safety"]
    assert safety["state"] == "GUIDANCE", safety
    assert safety["hold_confirmed"] == {"A": True, "B": True}, safety
    # the report is made on ground truth, from engagement on
    assert truth.window_from == "engagement" and truth.window_s > 0.5
    assert truth.samples > 200 and truth.link_rms_error_m is not None
    assert abs(truth.placed_link_m - 2.0) < 0.25
    assert json.loads((out / "truth.json").read_text())["samples"] == truth.samples
    assert (out / "summary.json").exists()
    # everything stopped: no child process left, every port free again
    assert [c for c in _children() if c not in before] == []
    for n in px4_instances:
        ports = Px4Ports(n)
        for port in (ports.offboard_bind, ports.offboard_target, ports.gcs_bind):
            assert _udp_free(port), f"UDP {port} still bound"
