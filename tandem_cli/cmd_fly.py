"""`tandem fly`: fly one scenario case with two autopilots, the platform feed and Rerun.

Defaults follow PX4 SITL: vehicle A on udpin:127.0.0.1:14540, B on udpin:127.0.0.1:14541
(any pymavlink URL is accepted); the platform on Zenoh key `tandem/platform/state`, this
process listening on tcp/127.0.0.1:7447 in peer mode (publishers connect to it; give
--zenoh-connect for a router or a listening publisher). Writes runs/<id>/ (summary.json,
telemetry.jsonl, series.npz, engagement.rrd) and prints the landing report.

One connection for both vehicles (a telemetry radio, a MAVLink router's UDP endpoint):
`--link URL --a-sysid 1 --b-sysid 2` (bridge/links.py `SharedLink`): frames are routed by
source system, everything sent is addressed to its vehicle's id, and the mission refuses to
start, naming what it heard, unless both ids are heard from one autopilot each.

`--signing-key FILE` signs everything sent (MAVLink 2); `--require-signed-telemetry` also
drops telemetry without a valid signature (counted in summary.json `signing`; the stale
telemetry then ends in the normal safety hold). `--a-signing-key`/`--b-signing-key` give a
vehicle its own key (also on one link). Keys are never logged or recorded.

`--zenoh-config FILE` (json5; e.g. docs/zenoh-security.md's TLS/ACL bridge block) replaces
the endpoint options; it is refused if it turns scouting on or leaves loopback without
`--allow-remote` (bridge/zenoh_file.py).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import zenoh

from bridge.links import AutopilotLink, SharedLink
from bridge.mission_config import POSITION_LOOPS
from bridge.outputs import OutputExistsError, run_dir
from bridge.platform import DEFAULT_KEY, PlatformFeed, SimClock
from bridge.recorder import Recorder
from bridge.service import Mission, MissionConfig, Outcome
from bridge.zenoh_file import add_zenoh_config_arguments, zenoh_config_from_args
from guidance.scenarios import Case, ScenarioError, load_scenario
from mavwire.zenoh_session import check_endpoints, open_session

DEFAULT_SCENARIO = "scenarios/paper-stationary.toml"
RADIO_RATE_HZ = 20.0  # setpoints and LOCAL_POSITION_NED per vehicle on a radio
DEFAULT_A, DEFAULT_B = "udpin:127.0.0.1:14540", "udpin:127.0.0.1:14541"


def _auto_on_off(p: argparse.ArgumentParser, flag: str, what: str) -> None:
    """A switch whose default "auto" means on unless the vehicles are the emulator."""
    p.add_argument(
        flag,
        choices=("auto", "on", "off"),
        default="auto",
        help=f"{what}; auto = on unless the vehicles are the emulator",
    )


def add_mission_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by fly, demo and pil."""
    p.add_argument("--law", choices=("paper", "smooth"), help="override the scenario's law")
    p.add_argument(
        "--mode",
        dest="setpoint_mode",
        choices=("accel", "track"),
        default="track",
        help="setpoints: accel (paper interface) or track (PX4 position control)",
    )
    p.add_argument(
        "--position-loop",
        choices=POSITION_LOOPS,
        default="autopilot",
        help="track mode: where each vehicle's horizontal position loop closes: autopilot "
        "(sent position + velocity + acceleration) or bridge (sent velocity + acceleration, "
        "the loop closed on the latency-predicted states: for a radio link whose delay "
        "varies; guidance/position_loop.py)",
    )
    p.add_argument(
        "--position-kp",
        type=float,
        default=0.95,
        help="--position-loop bridge: its gain [1/s] (PX4's MPC_XY_P default)",
    )
    p.add_argument(
        "--terminal-ki",
        type=float,
        default=0.0,
        help="over a moving platform: integral gain of the terminal tracking law [1/s^2] "
        "(0: PD alone; 0.3 removes the steady offset a jittery link leaves: "
        "docs/reliability.md)",
    )
    p.add_argument(
        "--timesync-period",
        type=float,
        default=0.5,
        help="a TIMESYNC request to each vehicle this often [s] (latency compensation)",
    )
    p.add_argument(
        "--timesync-window",
        type=int,
        default=16,
        help="answers the clock relation is fitted over (more: a finer clock over a "
        "jittery link; the sweep flies 0.1 s and 160)",
    )
    p.add_argument("--rate", type=float, default=100.0, help="guidance loop rate [Hz]")
    p.add_argument(
        "--streams",
        choices=("all", "minimal"),
        default=None,
        help="telemetry asked of the vehicles: all their default streams, or only what the "
        "mission uses (minimal: for a telemetry radio; the default in lockstep, where every "
        "frame decoded is wall time: tandem demo 1.45x faster measured; else all)",
    )
    p.add_argument(
        "--trigger",
        choices=("telemetry", "tick"),
        default="telemetry",
        help="real time: start each cycle when both vehicles' newest positions are in "
        "(telemetry; the tick as fallback) or on the clock's tick",
    )
    p.add_argument(
        "--setpoint-rate",
        type=float,
        default=None,
        help="setpoints (and LOCAL_POSITION_NED) per second per vehicle, below --rate: the "
        "guidance still runs every cycle (real time only; default: one per cycle)",
    )
    p.add_argument(
        "--radio",
        action="store_true",
        help=f"fit a 57,600 baud telemetry radio: --setpoint-rate {RADIO_RATE_HZ:g} "
        "--streams minimal (docs/one-link.md has the measured traffic and landing)",
    )
    p.add_argument("--altitude", type=float, default=10.0, help="mission height [m]")
    p.add_argument(
        "--end",
        choices=("land", "hold"),
        default="land",
        help="after delivery: land on the platform or hold",
    )
    p.add_argument("--telemetry-timeout", type=float, default=0.3, help="[s]")
    p.add_argument("--platform-timeout", type=float, default=0.3, help="[s]")
    p.add_argument(
        "--platform-max-speed",
        type=float,
        default=40.0,
        help="platform messages with |vel| above this are dropped [m/s]",
    )
    p.add_argument(
        "--platform-max-accel",
        type=float,
        default=20.0,
        help="platform messages with |acc| or a_max above this are dropped [m/s^2]",
    )
    p.add_argument(
        "--platform-future-tolerance",
        type=float,
        default=0.2,
        help="platform messages stamped further ahead of our clock are dropped [s]",
    )
    p.add_argument("--link-tolerance", type=float, default=0.5, help="|A-B| - L bound [m]")
    p.add_argument("--geofence", type=float, default=1000.0, help="radius about origin [m]")
    p.add_argument(
        "--terminal-radius",
        type=float,
        default=None,
        help="range at which the delivery is made [m] (default: scenario r_land)",
    )
    p.add_argument(
        "--prediction-bound",
        type=float,
        default=0.4,
        help="a state predicted further ahead than this is stale: hold [s]",
    )
    p.add_argument(
        "--gate-angle-tol",
        type=float,
        default=1.0,
        help="the gate's landing- and link-angle tolerance [deg] (2 for real vehicles)",
    )
    p.add_argument(
        "--los-tol",
        type=float,
        default=0.5,
        help="the gate's LOS tolerance on a stationary platform [deg]",
    )
    p.add_argument(
        "--approach-tol",
        type=float,
        default=None,
        help="a stationary approach judged over its last 3 m on GNSS estimates (real "
        "vehicles) or uncoupled ones: its landing-angle and LOS tolerance [deg] (default: "
        "--gate-angle-tol and --los-tol; 3 for PX4 SIH, whose estimates make the "
        "judgement +-3 deg)",
    )
    p.add_argument(
        "--max-attempts",
        type=int,
        default=3,
        help="terminal descents tried (a failed gate check -> go-around) before a hold",
    )
    p.add_argument(
        "--gate-budget",
        type=float,
        default=45.0,
        help="time from the delivery after which the gate gives up and holds [s]",
    )
    p.add_argument(
        "--no-latency-compensation",
        action="store_true",
        help="use states as received (no TIMESYNC ages, no prediction to the setpoint)",
    )
    p.add_argument("--t-max", type=float, default=None, help="guidance time-out [s]")
    for flag, what in (
        ("--keeper", "track mode: formation keeping (reference closed on the measured "
         "formation, link feedback, drag feed-forward)"),
        ("--gnss-correction", "correct each vehicle's estimate by its raw GNSS fix (GPS_RAW_INT)"),
        ("--baro-correction", "correct each vehicle's vertical estimate by its barometer "
         "(ALTITUDE), calibrated on the ground before the arming (docs/formation.md)"),
        ("--rehearsal", "fly the mission first in the reference simulator at the vehicles' "
         "limits and refuse it unless it delivers within 0.7 of its time-out "
         "(guidance.rehearsal)"),
    ):  # fmt: skip
        _auto_on_off(p, flag, what)
    p.add_argument(
        "--envelope-margin",
        type=float,
        default=0.7,
        help="share of the vehicles' lateral acceleration (tilt, drag) a mission may plan "
        "with; beyond it v_max and a_max are derated",
    )
    p.add_argument(
        "--set-failsafe-hold",
        action="store_true",
        help="set COM_OBL_RC_ACT = 5 (Hold) on both vehicles",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex chars, mode 0600): sign all we send",
    )
    p.add_argument(
        "--require-signed-telemetry",
        action="store_true",
        help="with --signing-key: drop (and count) telemetry without a valid signature",
    )
    p.add_argument(
        "--a-sysid",
        type=int,
        default=None,
        help="vehicle A's MAVLink system id (one link: default 1; else any heard)",
    )
    p.add_argument(
        "--b-sysid",
        type=int,
        default=None,
        help="vehicle B's MAVLink system id (one link: default 2; else any heard)",
    )
    p.add_argument("--out", help="output directory (default runs/<timestamp>)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--no-rrd", action="store_true", help="do not write engagement.rrd")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer")
    p.add_argument("--connect", metavar="URL", help="stream to a remote Rerun viewer")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly", help="fly a scenario with two MAVLink autopilots")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO)
    p.add_argument("--case", default="thetaL-90")
    p.add_argument("--a", default=None, help=f"vehicle A (pymavlink URL; default {DEFAULT_A})")
    p.add_argument("--b", default=None, help=f"vehicle B (pymavlink URL; default {DEFAULT_B})")
    p.add_argument(
        "--link",
        metavar="URL",
        help="both vehicles on one connection (radio, router endpoint), told apart by "
        "--a-sysid/--b-sysid; instead of --a/--b",
    )
    p.add_argument("--a-signing-key", metavar="FILE", help="vehicle A's own signing key")
    p.add_argument("--b-signing-key", metavar="FILE", help="vehicle B's own signing key")
    p.add_argument("--platform-key", default=DEFAULT_KEY)
    p.add_argument("--zenoh-listen", action="append", default=None, metavar="ENDPOINT")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT")
    add_zenoh_config_arguments(p)
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="the vehicles are an emulator in lockstep: pace by their telemetry",
    )
    add_mission_arguments(p)
    p.set_defaults(func=run)


def load_case(scenario: str, name: str, law: str | None) -> Case:
    case = load_scenario(scenario).case(name)
    return case.with_law(law) if law else case


def signing_from_args(args: argparse.Namespace) -> tuple[bytes | None, bool]:
    """(key or None, require signed telemetry); ValueError names the option."""
    from mavwire.signing import load_key

    path = getattr(args, "signing_key", None)
    require = bool(getattr(args, "require_signed_telemetry", False))
    own = [getattr(args, f"{v}_signing_key", None) for v in "ab"]
    if path is None:
        if require and None in own:
            raise ValueError(
                "--require-signed-telemetry: needs --signing-key FILE (or a key per vehicle)"
            )
        return None, False
    try:
        return load_key(path), require
    except ValueError as exc:
        raise ValueError(f"--signing-key: {exc}") from None


def sysids_from_args(args: argparse.Namespace, one_link: bool) -> tuple[int | None, int | None]:
    """(A's, B's) system id: on one link both (default 1, 2) and distinct; ValueError names
    the option."""
    ids = [getattr(args, "a_sysid", None), getattr(args, "b_sysid", None)]
    for name, v in zip(("--a-sysid", "--b-sysid"), ids, strict=True):
        if v is not None and not 1 <= v <= 255:
            raise ValueError(f"{name}: must be a MAVLink system id in [1, 255] (got {v})")
    if one_link:
        ids = [ids[0] if ids[0] is not None else 1, ids[1] if ids[1] is not None else 2]
    if ids[0] is not None and ids[0] == ids[1]:
        raise ValueError(
            f"--b-sysid: must differ from --a-sysid (both {ids[0]}): two vehicles on one "
            f"link are told apart by their system ids"
        )
    return ids[0], ids[1]


def vehicle_keys(
    args: argparse.Namespace, key: bytes | None
) -> tuple[bytes | None, bytes | None] | None:
    """Each vehicle's signing key (its own --a/--b-signing-key, else `key`); None: none."""
    from mavwire.signing import load_key

    keys = []
    for opt in ("a_signing_key", "b_signing_key"):
        path = getattr(args, opt, None)
        if path is None:
            keys.append(key)
            continue
        try:
            keys.append(load_key(path))
        except ValueError as exc:
            raise ValueError(f"--{opt.replace('_', '-')}: {exc}") from None
    return None if keys == [None, None] else (keys[0], keys[1])


def open_links(
    url_a: str | None,
    url_b: str | None,
    link: str | None = None,
    sysids: tuple[int | None, int | None] = (None, None),
) -> tuple[AutopilotLink, AutopilotLink]:
    """A's and B's links: on one connection (`link`, routed by system id) or one each."""
    if link is not None:
        shared = SharedLink(link)
        a, b = sysids[0] or 1, sysids[1] or 2
        return shared.vehicle("A", a), shared.vehicle("B", b)
    return (
        AutopilotLink(url_a or DEFAULT_A, "A", sysid=sysids[0]),
        AutopilotLink(url_b or DEFAULT_B, "B", sysid=sysids[1]),
    )


def _streams(args: argparse.Namespace, radio: bool, lockstep: bool) -> str:
    """--streams, else minimal for a radio or in lockstep, else all."""
    given = getattr(args, "streams", None)
    if given is not None:
        return str(given)
    return "minimal" if radio or lockstep else "all"


def mission_config(args: argparse.Namespace, case: Case, **over: Any) -> MissionConfig:
    if args.t_max is not None:
        case = replace(case, sim=replace(case.sim, t_max=args.t_max))
    radio = bool(getattr(args, "radio", False))
    kw: dict[str, Any] = {
        "case": case,
        "setpoint_mode": args.setpoint_mode,
        "position_loop": getattr(args, "position_loop", "autopilot"),
        "position_kp": getattr(args, "position_kp", 0.95),
        "terminal_ki": getattr(args, "terminal_ki", 0.0),
        "timesync_period_s": getattr(args, "timesync_period", 0.5),
        "timesync_window": getattr(args, "timesync_window", 16),
        "rate_hz": args.rate,
        "setpoint_rate_hz": RADIO_RATE_HZ if radio else getattr(args, "setpoint_rate", None),
        "streams": _streams(args, radio, over.get("lockstep", getattr(args, "lockstep", False))),
        "trigger": getattr(args, "trigger", "telemetry"),
        "altitude_m": args.altitude,
        "end": args.end,
        "lockstep": getattr(args, "lockstep", False),
        "telemetry_timeout_s": args.telemetry_timeout,
        "platform_timeout_s": args.platform_timeout,
        "platform_max_speed_mps": args.platform_max_speed,
        "platform_max_accel_mps2": args.platform_max_accel,
        "platform_future_tolerance_s": args.platform_future_tolerance,
        "link_tolerance_m": args.link_tolerance,
        "geofence_m": args.geofence,
        "r_terminal_m": args.terminal_radius,
        "gate_angle_deg": args.gate_angle_tol,
        "max_horizon_s": args.prediction_bound,
        "los_terminal_deg": args.los_tol,
        "approach_tol_deg": getattr(args, "approach_tol", None),
        "max_attempts": args.max_attempts,
        "gate_budget_s": args.gate_budget,
        "latency_compensation": not args.no_latency_compensation,
        "set_failsafe_hold": args.set_failsafe_hold,
        "keeper": getattr(args, "keeper", "auto"),
        "gnss_correction": getattr(args, "gnss_correction", "auto"),
        "baro_correction": getattr(args, "baro_correction", "auto"),
        "rehearsal": getattr(args, "rehearsal", "auto"),
        "envelope_margin": getattr(args, "envelope_margin", 0.7),
    }
    kw.update(over)
    return MissionConfig(**kw)


def fly(
    cfg: MissionConfig,
    url_a: str,
    url_b: str,
    out: Path,
    key: str = DEFAULT_KEY,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    rrd: bool = True,
    spawn: bool = False,
    viewer: str | None = None,
    links: tuple[AutopilotLink, AutopilotLink] | None = None,
    log: Any = print,
    signing_key: bytes | tuple[bytes | None, bytes | None] | None = None,
    require_signed: bool = False,
    zenoh_conf: zenoh.Config | None = None,
) -> Outcome:
    """Open the links, the Zenoh session and the recorder; run one mission; close all.

    With `signing_key` (one for both, or (A's, B's)) the links sign all they send (link
    ids 0 and 1) and, with `require_signed`, drop telemetry that is not validly signed."""
    link_a, link_b = links or open_links(url_a, url_b)
    keys = signing_key if isinstance(signing_key, tuple) else (signing_key, signing_key)
    for i, (link, k) in enumerate(zip((link_a, link_b), keys, strict=True)):
        if k is not None:
            link.enable_signing(k, require_signed, link_id=i)
    session = open_session(listen, connect, zenoh_conf)
    feed = PlatformFeed(session, key)
    # the mission clock in lockstep; in real time the engagement, for a simulated
    # platform that starts its motion with the guidance (`tandem platform --start-on-engage`)
    clock = SimClock(session)
    rec = Recorder(out / "engagement.rrd" if rrd else None, spawn=spawn, connect=viewer)
    try:
        mission = Mission(cfg, link_a, link_b, feed, out, rec, clock, log=log)
        return mission.run()
    finally:
        feed.close()
        session.close()
        link_a.close()
        link_b.close()


def report(outcome: Outcome, out: Path) -> str:
    """The landing report (text)."""
    s = outcome.summary

    def f(x: Any, fmt: str = ".3f") -> str:
        return (
            "n/a"
            if x is None or (isinstance(x, float) and not math.isfinite(x))
            else format(x, fmt)
        )

    lines = [
        f"== {s.get('scenario')} / {s.get('case')} ({s.get('law')} law, {s.get('setpoint_mode')} "
        f"setpoints) ==",
        f"  outcome            {'DELIVERED' if outcome.delivered else 'NOT DELIVERED'}"
        f" - {outcome.reason} (final state {outcome.state})",
        f"  landing time       {f(s.get('t_land_s'), '.2f')} s after engagement",
        f"  final range        {f(s.get('r_final_m'), '.4f')} m",
        f"  relative speed     {f(s.get('v_rel_final_mps'))} m/s",
        f"  landing-angle err  {f(s.get('landing_angle_error_deg'))} deg",
    ]
    if s.get("los_error_deg") is not None:
        lines.append(f"  LOS error          {f(s.get('los_error_deg'))} deg")
    lines.append(
        f"  link error         {f(s.get('link_error_deg'))} deg; "
        f"max | |A-B| - L | {f(s.get('link_length_max_error_m'), '.4f')} m"
    )
    pk = s.get("peak_accel_mps2") or {}
    if pk:
        lines.append(
            "  peak accel [m/s^2] "
            + ", ".join(f"{k} ({f(v[0], '.1f')}, {f(v[1], '.1f')})" for k, v in pk.items())
        )
    term = s.get("terminal") or {}
    if "touchdown_range_m" in term:
        lines.append(
            f"  touchdown          range {f(term['touchdown_range_m'])} m, link error "
            f"{f(term['touchdown_link_error_deg'])} deg, {f(term['touchdown_t_s'], '.2f')} s"
        )
    b = s.get("bounds_s") or {}
    if b:
        lines.append(
            "  theorem bounds [s] "
            + ", ".join(
                f"{k} {f(v, '.2f') if isinstance(v, float) else v}"
                for k, v in b.items()
                if isinstance(v, float | int | type(None))
            )
        )
    if s.get("safety"):
        lines.append(f"  safety             {s['safety'].get('reason')}")
    rrd = out / "engagement.rrd"
    lines.append(f"  recording          {rrd if rrd.exists() else 'none written'}")
    lines.append(f"  summary            {out / 'summary.json'}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        case = load_case(args.scenario, args.case, args.law)
        cfg = mission_config(args, case)
        key, require = signing_from_args(args)
        keys = vehicle_keys(args, key)
        if args.link is not None and (args.a is not None or args.b is not None):
            raise ValueError("--link: both vehicles are on it; give --link or --a/--b, not both")
        sysids = sysids_from_args(args, args.link is not None)
        zconf = zenoh_config_from_args(
            args,
            {"--zenoh-listen": args.zenoh_listen, "--zenoh-connect": args.zenoh_connect},
        )
        check_endpoints(args.zenoh_listen, args.zenoh_connect)
        out = run_dir(args.out, args.force)
    except (ScenarioError, ValueError, OutputExistsError) as exc:
        print(f"tandem fly: {exc}", file=sys.stderr)
        return 2
    listen = args.zenoh_listen if args.zenoh_listen is not None else ["tcp/127.0.0.1:7447"]
    try:
        links = open_links(args.a, args.b, args.link, sysids)
    except (OSError, ValueError) as exc:
        print(f"tandem fly: {'--link' if args.link else '--a/--b'}: {exc}", file=sys.stderr)
        return 2
    outcome = fly(
        cfg,
        args.a or DEFAULT_A,
        args.b or DEFAULT_B,
        out,
        args.platform_key,
        listen,
        args.zenoh_connect,
        rrd=not args.no_rrd,
        spawn=args.spawn,
        viewer=args.connect,
        links=links,
        signing_key=keys,
        require_signed=require,
        zenoh_conf=zconf,
    )
    print(report(outcome, out))
    return 0 if outcome.delivered else 1
