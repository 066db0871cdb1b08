"""`tandem demo` (what `make demo` runs): emulator + simulated platform + the bridge.

For each flight: the emulator (2 vehicles, rigid payload, the `px4` vehicle response,
lockstep) on free loopback ports, `tandem platform` on the mission clock, and the bridge
in this process flying the whole mission from the ground (take-off, guidance, descent onto
the platform, disarm). Flies the paper's stationary case theta_L = -90 deg, then with
--moving the maneuvering case M1. Prints the landing report and the .rrd path of each;
exits 1 unless every payload was delivered. Stops everything it started, also on Ctrl-C.
`--signing-key FILE` signs both ways: the emulator gets the key with `--require-signing`.
`--one-link` puts both emulated vehicles on one UDP port (as a MAVLink router shows them)
and the bridge on one connection, routing by system id (`tandem fly --link`).

The paper's mission asks up to 25 m/s and 25 m/s^2 of each vehicle: the emulated vehicles
are configured as a capable quadrotor for it (MPC_TILTMAX_AIR = 75 deg, drag SIM_KDV =
0.2 /s, MPC_XY_VEL_MAX and MPC_ACC_HOR_MAX = 25, the whole tilt budget planned:
--envelope-margin 1) and the demo says so in its output; the `px4` response's defaults are
a stock PX4 SIH quadrotor (45 deg, drag 1.0 /s, 12 m/s, 5 m/s^2), for which the preflight
derates or refuses the paper's mission with the numbers (guidance/envelope.py).

`--px4 DIR` flies the PX4 scenarios on real PX4 SITL (SIH) instead: `tandem_cli.px4_demo`.
`--predict` flies the same PX4 missions on the emulator, as its prediction of `--px4`:
stock `px4` response (unless --vehicle-param), no payload coupling, the gate settings of
`--px4`, lockstep.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from bridge.mission_config import MissionConfig
from bridge.outputs import OutputExistsError, run_dir
from bridge.service import Outcome
from tandem_cli import px4_demo
from tandem_cli.cmd_fly import (
    add_mission_arguments,
    fly,
    load_case,
    mission_config,
    open_links,
    report,
    signing_from_args,
    sysids_from_args,
)
from tandem_cli.procs import free_port, start_emulator, start_platform

STATIONARY = ("scenarios/paper-stationary.toml", "thetaL-90")
MOVING = ("scenarios/paper-maneuvering.toml", "M1")
VEHICLE_PARAMS = ("MPC_TILTMAX_AIR=75", "MPC_XY_VEL_MAX=25", "MPC_ACC_HOR_MAX=25", "SIM_KDV=0.2")
WHY_PARAMS = (
    "the paper's mission asks 25 m/s and 25 m/s^2, beyond a stock PX4 SIH quadrotor "
    "(45 deg tilt, drag 1.0 /s: 9.8 - v m/s^2 left at speed v, ~9.8 m/s top speed; it flies "
    "scenarios/px4-*.toml, ~5 m/s with 2 m/s^2 in formation); a=25 + drag 0.2 x 25 needs "
    "the 75 deg tilt's 36.6 m/s^2, planned whole (--envelope-margin 1); see "
    "`tandem demo --px4` for stock vehicles"
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="emulator + platform + bridge: fly the paper's missions")
    p.add_argument("--moving", action="store_true", help="also fly the maneuvering case M1")
    p.add_argument("--response", default="px4", choices=("ideal", "lag", "px4"))
    p.add_argument(
        "--coupling",
        default=None,
        choices=("none", "rigid"),
        help="payload coupling of the emulated vehicles (default rigid; none with --predict)",
    )
    p.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    add_one_link_argument(p)
    p.add_argument(
        "--vehicle-param",
        action="append",
        default=None,
        metavar="NAME=VALUE",
        help=f"emulated vehicle parameter (default {' '.join(VEHICLE_PARAMS)})",
    )
    add_mission_arguments(p)
    px4_demo.add_arguments(p)
    p.set_defaults(func=run, altitude=5.0, envelope_margin=1.0)


def add_one_link_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--one-link",
        action="store_true",
        help="both vehicles on one UDP port (router-like), the bridge on one connection",
    )


def fly_emulated(
    args: argparse.Namespace,
    scenario: str,
    case_name: str,
    out: Path,
    airborne: bool = False,
    engage_airborne: bool = False,
    emulator_extra: tuple[str, ...] = (),
    params: tuple[str, ...] | None = None,
    adjust: Callable[[MissionConfig], MissionConfig] | None = None,
) -> Outcome:
    """One flight against a fresh emulator and platform publisher; both stopped after.

    params: the emulated vehicles' parameters (default: --vehicle-param, else the capable
    quadrotor of the paper's missions); adjust: a last change to the mission settings."""
    case = load_case(scenario, case_name, args.law)
    lockstep = not getattr(args, "realtime", False)
    cfg = mission_config(args, case, lockstep=lockstep, engage_airborne=engage_airborne)
    if adjust is not None:
        cfg = adjust(cfg)
    key, require = signing_from_args(args)
    if key is not None:  # the emulator signs too and refuses what is not signed
        emulator_extra = (*emulator_extra, "--signing-key", args.signing_key, "--require-signing")
    one_link = bool(getattr(args, "one_link", False))
    sysids = sysids_from_args(args, one_link)
    tcp = __import__("socket").SOCK_STREAM
    pa, pb, zp, zd = free_port(), free_port(), free_port(tcp), free_port(tcp)
    deck = f"tcp/127.0.0.1:{zd}"  # the emulator's deck hears the platform here
    # bind our sockets first: the emulator's first heartbeat must find them
    links = open_links(
        f"udpin:127.0.0.1:{pa}",
        f"udpin:127.0.0.1:{pb}",
        f"udpin:127.0.0.1:{pa}" if one_link else None,
        sysids,
    )
    if args.vehicle_param is not None:
        params = tuple(args.vehicle_param)
    elif params is None:  # the drag figure belongs to the px4 response only
        params = VEHICLE_PARAMS if args.response == "px4" else VEHICLE_PARAMS[:-1]
    coupling = getattr(args, "coupling", None) or "rigid"
    helpers = []
    try:
        helpers.append(
            start_platform(zp, scenario, case_name, clock=lockstep, extra=("--connect", deck))
        )
        helpers.append(
            start_emulator(
                scenario,
                case_name,
                (pa, pb),
                args.response,
                coupling,
                lockstep=lockstep,
                airborne=airborne,
                altitude_m=args.altitude,
                params=params,
                extra=emulator_extra,
                one_link=one_link,
                deck_listen=deck,
            )
        )
        return fly(
            cfg,
            "",
            "",
            out,
            listen=[f"tcp/127.0.0.1:{zp}"],
            links=links,
            rrd=not args.no_rrd,
            spawn=args.spawn,
            viewer=args.connect,
            signing_key=key,
            require_signed=require,
        )
    finally:
        for h in reversed(helpers):
            h.stop()


def run(args: argparse.Namespace) -> int:
    try:
        signing_from_args(args)
        sysids_from_args(args, args.one_link)
        root = run_dir(args.out, args.force)
    except (OutputExistsError, ValueError) as exc:
        print(f"tandem demo: {exc}", file=sys.stderr)
        return 2
    if args.px4 and args.predict:
        print("tandem demo: --predict: the emulator's prediction, not with --px4", file=sys.stderr)
        return 2
    if args.px4:
        return px4_demo.run(args, root)
    if (args.scenario or args.case) and not args.predict:
        print("tandem demo: --scenario/--case: only with --px4 or --predict", file=sys.stderr)
        return 2
    params: tuple[str, ...] | None = None
    adjust = None
    if args.predict:  # what `--px4` flies, on stock emulated vehicles
        flights = px4_demo.flights(args)
        params, adjust = (), px4_demo.predicted_mission
        args.coupling = args.coupling or "none"
        if args.vehicle_param is None:
            print("emulated vehicles: the px4 response's stock PX4 SIH values (--predict)")
    else:
        flights = [STATIONARY] + ([MOVING] if args.moving else [])
        if args.vehicle_param is None:
            print(f"emulated vehicles: {' '.join(VEHICLE_PARAMS)} ({WHY_PARAMS})")
    args.coupling = args.coupling or "rigid"
    ok = True
    t0 = time.monotonic()
    for scenario, case_name in flights:
        out = root / case_name
        out.mkdir(parents=True, exist_ok=True)
        print(
            f"\n### {case_name}: {args.response} vehicles, {args.coupling} payload, "
            f"{'real time' if args.realtime else 'lockstep'}, {args.setpoint_mode} setpoints"
            + (", one link" if args.one_link else "")
        )
        try:
            outcome = fly_emulated(args, scenario, case_name, out, params=params, adjust=adjust)
        except (RuntimeError, ValueError) as exc:
            print(f"tandem demo: {case_name}: {exc}", file=sys.stderr)
            return 2
        print(report(outcome, out))
        ok = ok and outcome.delivered
        if outcome.reason.startswith("SIGINT") or outcome.reason.startswith("SIGTERM"):
            break
    print(
        f"\n{'ALL DELIVERED' if ok else 'NOT ALL DELIVERED'} in {time.monotonic() - t0:.1f} s; "
        f"runs in {root}"
    )
    return 0 if ok else 1
