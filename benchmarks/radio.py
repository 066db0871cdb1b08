"""What the bridge's traffic for two vehicles on one link costs a telemetry radio, and what
the radio setting does to the landing.

`python -m benchmarks.radio [--case thetaL-90|M1 ...] [--setting NAME ...] [--out FILE]`

Per case and setting, two flights of the emulator's two vehicles (px4 response with the
demo's capable-vehicle parameters, rigid payload) on one UDP link:

1. traffic, real time (the rates are the ones asked of the vehicles, not lockstep's one
   sample per step), take-off and `--traffic-s` seconds of guidance: bytes/s and frames/s
   per message type received and sent on the bridge's one connection, from both armed to
   the end (whole MAVLink frames, no UDP/IP headers), against a 57,600 baud radio (5,760
   bytes/s of 8N1 serial, both directions together: SiK radios share the air time);
2. landing, lockstep, in this process (as the tests fly; deterministic up to wall-clock
   timeouts, so a starved helper process does not decide it): the whole mission; a
   lower setpoint rate is emulated there (the held pair re-sent each world step, a new
   one and a new measured state every 1/rate s). Delivered, time, final range, relative
   speed, landing-angle, LOS and link errors, touchdown range.

Settings: "100hz" (the default: 100 Hz setpoints, every default stream), "100hz-minimal"
(only the streams the mission uses), "50hz" / "radio" (`--radio`: 20 Hz) / "10hz"
(guidance at 100 Hz, setpoints and LOCAL_POSITION_NED at that rate, minimal streams).
Prints a table; `--out` writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
from pathlib import Path
from typing import Any

from bridge.links import SharedLink, TrafficSnapshot
from bridge.platform import PlatformFeed, SimClock
from bridge.service import Mission
from mavwire.zenoh_session import open_session
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from sim_autopilot.platform_sim import PlatformPublisher, Profile
from sim_autopilot.scenario import config_from_case
from tandem_cli.cli import build_parser
from tandem_cli.cmd_demo import VEHICLE_PARAMS
from tandem_cli.cmd_fly import fly, load_case, mission_config, open_links
from tandem_cli.procs import free_port, start_emulator, start_platform

RADIO_BYTES_PER_S = 57_600 / 10  # 8N1: 10 bits on the wire per byte
SCENARIOS = {
    "thetaL-90": "scenarios/paper-stationary.toml",
    "M1": "scenarios/paper-maneuvering.toml",
}
SETTINGS: dict[str, list[str]] = {
    "100hz": [],
    "100hz-minimal": ["--streams", "minimal"],
    "50hz": ["--setpoint-rate", "50", "--streams", "minimal"],
    "radio": ["--radio"],
    "10hz": ["--setpoint-rate", "10", "--streams", "minimal"],
}


def _flight(
    case_name: str, setting: str, out: Path, lockstep: bool, extra: list[str]
) -> tuple[Any, Any, dict[str, TrafficSnapshot]]:
    scenario = SCENARIOS[case_name]
    argv = ["demo", "--one-link", *SETTINGS[setting], *extra]
    args = build_parser().parse_args(argv + ([] if lockstep else ["--realtime"]))
    case = load_case(scenario, case_name, args.law)
    cfg = mission_config(args, case, lockstep=lockstep)
    out.mkdir(parents=True, exist_ok=True)
    port, zp = free_port(), free_port(socket.SOCK_STREAM)
    link_a, link_b = open_links(None, None, f"udpin:127.0.0.1:{port}", (1, 2))
    marks: dict[str, TrafficSnapshot] = {}

    def log(line: str) -> None:
        if "-> TAKEOFF" in line:  # streams set, setpoints flowing at the mission's rate
            marks["start"] = link_a.traffic.snapshot()
        elif "-> TERMINAL" in line or "-> HOLD" in line:
            marks.setdefault("end", link_a.traffic.snapshot())

    helpers = []
    try:
        helpers.append(start_platform(zp, scenario, case_name, clock=lockstep))
        helpers.append(
            start_emulator(
                scenario, case_name, (port, port), "px4", "rigid", lockstep=lockstep,
                altitude_m=args.altitude, params=VEHICLE_PARAMS, one_link=True,
            )
        )  # fmt: skip
        oc = fly(
            cfg, "", "", out, listen=[f"tcp/127.0.0.1:{zp}"], links=(link_a, link_b),
            rrd=False, log=log,
        )  # fmt: skip
    finally:
        for h in reversed(helpers):
            h.stop()
    return oc, cfg, marks


def _landing(case_name: str, setting: str, out: Path, extra: list[str]) -> tuple[Any, Any]:
    """The lockstep flight in this process (emulator and platform publisher as threads, as
    the tests fly): on a loaded machine a starved helper process must not decide it."""
    scenario = SCENARIOS[case_name]
    args = build_parser().parse_args(["demo", "--one-link", *SETTINGS[setting], *extra])
    case = load_case(scenario, case_name, args.law)
    cfg = mission_config(args, case, lockstep=True)
    out.mkdir(parents=True, exist_ok=True)
    port, zp = free_port(), free_port(socket.SOCK_STREAM)
    params = {k: float(v) for k, v in (p.split("=") for p in VEHICLE_PARAMS)}
    base = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(response="px4", params=params, bind_port=0,
                          start_ned=(0.0, case.link.L * i, 0.0))
            for i in range(2)
        ),
        coupling="rigid", lockstep=True, lockstep_timeout_s=5.0,
        one_link_bind_port=0, one_link_target_port=port,
    )  # fmt: skip
    emu_cfg = config_from_case(case, base, altitude_m=args.altitude)
    shared = SharedLink(f"udpin:127.0.0.1:{port}")
    links = (shared.vehicle("A", 1), shared.vehicle("B", 2))
    bridge_session = open_session([f"tcp/127.0.0.1:{zp}"], [])
    pub_session = open_session([], [f"tcp/127.0.0.1:{zp}"])
    _pub = PlatformPublisher(
        pub_session, Profile.from_case(case), "tandem/platform/state", 50.0, "tandem/clock"
    )
    feed = PlatformFeed(bridge_session)
    emu = Emulator(emu_cfg).start()
    try:
        oc = Mission(cfg, *links, feed, out, None, SimClock(bridge_session), log=lambda s: None)
        outcome = oc.run()
    finally:
        emu.stop()
        feed.close()
        pub_session.close()
        bridge_session.close()
        shared.close()
    return outcome, cfg


def fly_one(
    case_name: str, setting: str, root: Path, traffic_s: float, law: str | None
) -> dict[str, Any]:
    """One setting: the real-time traffic flight and the lockstep landing flight."""
    extra = ["--law", law] if law else []
    _, _, marks = _flight(
        case_name, setting, root / f"{case_name}-{setting}-traffic", False,
        [*extra, "--t-max", str(traffic_s)],
    )  # fmt: skip
    traffic = marks["start"].rates_to(marks["end"]) if len(marks) == 2 else None
    if traffic is not None:
        traffic["radio_fraction"] = traffic["total_bytes_per_s"] / RADIO_BYTES_PER_S
    oc, cfg = _landing(case_name, setting, root / f"{case_name}-{setting}", extra)
    s = oc.summary
    return {
        "case": case_name,
        "setting": setting,
        "law": s.get("law"),
        "rate_hz": cfg.rate_hz,
        "setpoint_rate_hz": cfg.setpoint_rate_hz,
        "streams": cfg.streams,
        "delivered": oc.delivered,
        "reason": oc.reason,
        "t_land_s": s.get("t_land_s"),
        "r_final_m": s.get("r_final_m"),
        "v_rel_final_mps": s.get("v_rel_final_mps"),
        "landing_angle_error_deg": s.get("landing_angle_error_deg"),
        "link_error_deg": s.get("link_error_deg"),
        "los_error_deg": s.get("los_error_deg"),
        "touchdown_range_m": (s.get("terminal") or {}).get("touchdown_range_m"),
        "link_length_max_error_m": s.get("link_length_max_error_m"),
        "traffic": traffic,
    }


def _fmt(x: Any, f: str = ".3f") -> str:
    return "n/a" if x is None else format(x, f)


def report(rows: list[dict[str, Any]]) -> str:
    lines = [
        f"{'case':<10} {'setting':<14} {'rx B/s':>8} {'tx B/s':>8} {'radio':>6}  "
        f"{'delivered':<9} {'t_land':>7} {'r':>7} {'v_rel':>6} {'angle':>6} {'los':>6} "
        f"{'link':>6} {'touch':>6}"
    ]
    for r in rows:
        t = r["traffic"] or {}
        rx = (t.get("received") or {}).get("bytes_per_s")
        tx = (t.get("sent") or {}).get("bytes_per_s")
        frac = t.get("radio_fraction")
        lines.append(
            f"{r['case']:<10} {r['setting']:<14} {_fmt(rx, '.0f'):>8} {_fmt(tx, '.0f'):>8} "
            f"{_fmt(None if frac is None else 100 * frac, '.0f'):>5}%  "
            f"{r['delivered']!s:<9} {_fmt(r['t_land_s'], '.2f'):>7} "
            f"{_fmt(r['r_final_m'], '.3f'):>7} {_fmt(r['v_rel_final_mps']):>6} "
            f"{_fmt(r['landing_angle_error_deg'], '.2f'):>6} {_fmt(r['los_error_deg'], '.2f'):>6} "
            f"{_fmt(r['link_error_deg'], '.2f'):>6} "
            f"{_fmt(r['touchdown_range_m']):>6}"
        )
    lines.append("per message type (bytes/s, both vehicles; received | sent):")
    for r in rows:
        t = r["traffic"]
        if not t:
            continue
        rx = ", ".join(
            f"{k} {v['bytes_per_s']:.0f} ({v['frames_per_s']:.0f}/s)"
            for k, v in t["received"]["by_type"].items()
        )
        tx = ", ".join(
            f"{k} {v['bytes_per_s']:.0f} ({v['frames_per_s']:.0f}/s)"
            for k, v in t["sent"]["by_type"].items()
        )
        lines.append(f"  {r['case']} {r['setting']}: {rx} | {tx}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.radio", description=__doc__)
    ap.add_argument("--case", action="append", choices=sorted(SCENARIOS), default=None)
    ap.add_argument("--setting", action="append", choices=sorted(SETTINGS), default=None)
    ap.add_argument("--runs", default="runs/radio", help="flight outputs go here")
    ap.add_argument("--traffic-s", type=float, default=6.0, help="guidance s of traffic")
    ap.add_argument("--law", choices=("paper", "smooth"), default=None)
    ap.add_argument("--out", help="write the results as JSON")
    args = ap.parse_args(argv)
    rows = []
    for case_name in args.case or ["thetaL-90"]:
        for setting in args.setting or list(SETTINGS):
            rows.append(fly_one(case_name, setting, Path(args.runs), args.traffic_s, args.law))
            print(report(rows[-1:]).splitlines()[1], flush=True)
    print(report(rows))
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
