"""`python -m sim_autopilot` / `tandem emulate` as a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from sim_helpers import MavClient, free_ports

from tandem_cli.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]


def test_tandem_cli_registers_emulate():
    args = build_parser().parse_args(["emulate", "--coupling", "rigid", "--lockstep"])
    assert args.coupling == "rigid" and args.lockstep and callable(args.func)


def test_subprocess_scenario_start_serves_and_reports():
    client = MavClient()
    try:
        proc = subprocess.Popen(
            [
                sys.executable, "-m", "sim_autopilot",
                "--scenario", str(ROOT / "scenarios" / "paper-stationary.toml"),
                "--case", "thetaL-90",
                "--airborne", "--coupling", "rigid",
                "--bind-ports", "0,0", f"--target-ports={client.port},{client.port}",
                "--duration", "1.5",
            ],
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )  # fmt: skip
        assert proc.stdout is not None
        ready = json.loads(proc.stdout.readline().removeprefix("READY "))
        assert ready["sysids"] == [1, 2] and len(ready["ports"]) == 2
        lpn = client.wait("LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == 2, timeout=3)
        # B starts at U - (1 - sigma) L e: U = (50, -86.6), xi = 145 deg, L = 2.
        assert abs(lpn.x - (50.0 + 0.8192)) < 0.5 and abs(lpn.y - (-86.6025 - 0.5736)) < 0.5
        link = client.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "LINK_N", timeout=3)
        assert abs(link.value) < 1e-3  # holding the scenario's velocity: consistent commands
        out, _ = proc.communicate(timeout=10)
        done = json.loads(out.strip().splitlines()[-1].removeprefix("DONE "))
        assert proc.returncode == 0 and done["errors"] == 0 and done["steps"] > 100
    finally:
        client.close()


def test_subprocess_bad_option_names_it():
    (port,) = free_ports(1)
    res = subprocess.run(
        [sys.executable, "-m", "sim_autopilot", "--coupling", "rigid", "--vehicles", "3",
         "--bind-ports", f"{port},0,0", "--duration", "0.1"],
        capture_output=True,
        text=True,
        timeout=30,
    )  # fmt: skip
    assert res.returncode == 2
    assert "coupling" in res.stderr and "exactly 2" in res.stderr


def test_subprocess_deck_carries_a_vehicle_standing_on_it():
    """`--deck-listen`: a vehicle on the ground inside the deck's footprint reads the
    platform's velocity and moves with it; before the platform is heard it stands still."""
    import socket
    import time

    import numpy as np

    from mavwire.platform_record import CLOCK_UNIX, PlatformState
    from mavwire.zenoh_session import open_session
    from sim_autopilot.geo import DEFAULT_ORIGIN

    client = MavClient()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_autopilot", "--vehicles", "1", "--bind-ports", "0",
         f"--target-ports={client.port}", "--deck-listen", ep, "--duration", "8"],
        stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    session = None
    try:
        assert proc.stdout is not None
        json.loads(proc.stdout.readline().removeprefix("READY "))
        first = client.wait("LOCAL_POSITION_NED", lambda m: True, timeout=3)
        assert (first.vx, first.vy) == (0.0, 0.0)
        session = open_session([], [ep])
        pub = session.declare_publisher("tandem/platform/state")
        v = np.array([2.0, -1.0, 0.0])
        t0 = time.time()
        seq = 0
        moved = None
        while time.time() - t0 < 5.0:
            t = time.time() - t0
            seq += 1
            st = PlatformState(
                seq=seq, stamp_us=int(time.time() * 1e6), clock=CLOCK_UNIX,
                origin=DEFAULT_ORIGIN, pos_ned=v * t, vel_ned=v, acc_ned=np.zeros(3),
                a_max=0.0,
            )  # fmt: skip
            pub.put(st.encode())
            last = client.msgs["LOCAL_POSITION_NED"][-1]
            if t > 2.0 and moved is None:
                moved = (t, last)
            time.sleep(0.02)
        assert moved is not None
        t, lpn = moved
        assert (lpn.vx, lpn.vy) == (2.0, -1.0), "not carried at the deck's velocity"
        assert abs(lpn.x - 2.0 * t) < 1.0 and abs(lpn.y + 1.0 * t) < 0.5, (t, lpn)
    finally:
        if session is not None:
            session.close()
        proc.terminate()
        proc.communicate(timeout=10)
        client.close()


def test_estimator_sih_sets_sih_estimation_error_and_param_wins():
    from sim_autopilot.cli import build_config
    from sim_autopilot.config import SIH_ESTIMATOR

    args = build_parser().parse_args(
        ["emulate", "--estimator", "sih", "--param", "1:SIM_EST_V_STD=0.5"]
    )
    cfg = build_config(args)
    a, b = (v.params for v in cfg.vehicles)
    assert a == SIH_ESTIMATOR
    assert b == {**SIH_ESTIMATOR, "SIM_EST_V_STD": 0.5}
    plain = build_config(build_parser().parse_args(["emulate"]))
    assert all("SIM_EST_V_STD" not in v.params for v in plain.vehicles)
