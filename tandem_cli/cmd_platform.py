"""`tandem platform`: publish a simulated landing platform on Zenoh at 50 Hz.

Stationary, one of the paper's maneuvers M1-M5, any scenario case, or a TOML profile
(`sim_autopilot.platform_sim`). By default it connects to the bridge's endpoint
tcp/127.0.0.1:7447 (peer mode, scouting off); --listen makes it the listening side.
--clock follows a lockstep mission's clock instead of the wall clock. Prints `READY` once
the session is open; runs until SIGINT/SIGTERM or --duration. `--zenoh-config FILE`
(json5, e.g. docs/zenoh-security.md's TLS/ACL platform block) replaces --connect/--listen,
checked as for `tandem fly` (bridge/zenoh_file.py; `--allow-remote` to leave loopback).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
from typing import Any

from bridge.frames import Geodetic
from bridge.platform import CLOCK_KEY, DEFAULT_KEY
from bridge.zenoh_file import add_zenoh_config_arguments, zenoh_config_from_args
from guidance.argv import lat_lon_alt
from guidance.scenarios import ScenarioError, load_scenario
from mavwire.zenoh_session import open_session
from sim_autopilot.platform_sim import (
    DEFAULT_ORIGIN,
    FAULTS,
    PlatformPublisher,
    Profile,
    load_profile,
)

MANEUVERING = "scenarios/paper-maneuvering.toml"
STATIONARY = "scenarios/paper-stationary.toml"


def _origin(text: str) -> Geodetic:
    """--origin LAT,LON,ALT (south/west negative; `guidance.argv` takes `--origin -33.8,...`)."""
    return Geodetic(*lat_lon_alt(text))


def check_args(args: argparse.Namespace) -> None:
    """ValueError naming the first out-of-range option."""
    if not (math.isfinite(args.rate) and 0.0 < args.rate <= 1000.0):
        raise ValueError(f"--rate: must be in (0, 1000] Hz (got {args.rate})")
    if not math.isfinite(args.deck):
        raise ValueError(f"--deck: must be finite (got {args.deck})")
    if not args.duration > 0.0:
        raise ValueError(f"--duration: must be > 0 s (got {args.duration})")
    if math.isnan(args.fault_at):
        raise ValueError("--fault-at: must be a number of seconds (got nan)")
    if args.clock is not None and args.start_on_engage is not None:
        raise ValueError("--start-on-engage: real time only, not with --clock (lockstep)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("platform", help="publish a simulated landing platform on Zenoh")
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--maneuver",
        choices=("M1", "M2", "M3", "M4", "M5"),
        help="the paper's maneuvering platform with this maneuver",
    )
    src.add_argument("--stationary", action="store_true", help="the paper's stationary platform")
    src.add_argument("--profile", help="TOML profile (see sim_autopilot/platform_sim.py)")
    src.add_argument("--scenario", help="scenario TOML (with --case)")
    p.add_argument("--case", help="case of --scenario")
    p.add_argument("--origin", type=_origin, default=DEFAULT_ORIGIN, help="LAT,LON,ALT")
    p.add_argument("--deck", type=float, default=0.0, help="deck height: NED down [m]")
    p.add_argument("--key", default=DEFAULT_KEY)
    p.add_argument("--rate", type=float, default=50.0, help="[Hz]")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to (default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    add_zenoh_config_arguments(p)
    p.add_argument(
        "--clock",
        nargs="?",
        const=CLOCK_KEY,
        default=None,
        metavar="KEY",
        help=f"follow the lockstep mission clock on KEY (default {CLOCK_KEY})",
    )
    p.add_argument(
        "--start-on-engage",
        nargs="?",
        const=CLOCK_KEY,
        default=None,
        metavar="KEY",
        help="real time: stand at the start until the bridge's engagement on KEY (default "
        f"{CLOCK_KEY}), then move from the start state",
    )
    p.add_argument("--duration", type=float, default=math.inf, help="stop after [s]")
    p.add_argument("--fault", choices=FAULTS, help="inject a fault (tests)")
    p.add_argument(
        "--fault-at", type=float, default=math.inf, help="engagement time of the fault [s]"
    )
    p.set_defaults(func=run)


def build_profile(args: argparse.Namespace) -> Profile:
    if args.profile:
        return load_profile(args.profile)
    if args.maneuver:
        case = load_scenario(MANEUVERING).case(args.maneuver)
    elif args.scenario:
        sc = load_scenario(args.scenario)
        case = sc.case(args.case) if args.case else sc.cases[0]
    else:
        case = load_scenario(STATIONARY).cases[0]
    return Profile.from_case(case, origin=args.origin, down_m=args.deck)


def run(args: argparse.Namespace) -> int:
    try:
        check_args(args)
        profile = build_profile(args)
        zconf = zenoh_config_from_args(args, {"--connect": args.connect, "--listen": args.listen})
        connect = args.connect if args.connect is not None else ["tcp/127.0.0.1:7447"]
        session = open_session(args.listen, connect, zconf)
    except (ScenarioError, ValueError) as exc:
        print(f"tandem platform: {exc}", file=sys.stderr)
        return 2
    pub = PlatformPublisher(
        session, profile, args.key, args.rate, args.clock, args.fault, args.fault_at,
        args.start_on_engage,
    )  # fmt: skip
    done = threading.Event()

    def _stop(*_: Any) -> None:
        done.set()
        pub.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(
        f"READY platform on {args.key} ({'mission clock' if args.clock else 'wall clock'}"
        f"{', starting on the engagement' if args.start_on_engage else ''})",
        flush=True,
    )
    try:
        if args.clock:
            done.wait(None if math.isinf(args.duration) else args.duration)
        else:
            pub.run_realtime(args.duration)
    finally:
        session.close()
    return 0
