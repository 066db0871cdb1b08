"""`tandem emulate` (and `python -m sim_autopilot`): run the emulator from the command line.

Prints one line `READY {"ports": [...], "sysids": [...], ...}` on stdout once the sockets
are bound (a parent process can wait for it), then runs until interrupted or --duration.

MAVLink 2 signing: `--signing-key FILE` (32 raw bytes or 64 hex chars, mode 0600) signs
everything the vehicles send; `--require-signing` also refuses frames without a valid
signature except RADIO_STATUS, ADSB_VEHICLE and COLLISION (as PX4 with MAV_SIGN_CFG set).
READY says `"signing": "off"|"optional"|"required"`; DONE gives the per-vehicle counters.

`--one-link BIND[,TARGET]` puts every vehicle on one UDP port (as a MAVLink router or a
telemetry radio shows them): a client tells them apart by system id (READY's `sysids`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from typing import Any

from guidance.argv import lat_lon_alt
from mavwire.platform_record import DEFAULT_KEY as PLATFORM_KEY
from sim_autopilot.config import (
    BASE_BIND_PORT,
    BASE_TARGET_PORT,
    SIH_ESTIMATOR,
    EmulatorConfig,
    VehicleConfig,
)
from sim_autopilot.deck import DECK_RADIUS_M
from sim_autopilot.geo import DEFAULT_ORIGIN, Origin
from sim_autopilot.params import RESPONSES


def _origin(text: str) -> Origin:
    """LAT,LON,ALT (south/west negative; `guidance.argv` takes `--origin -33.8,...`)."""
    lat, lon, alt = lat_lon_alt(text)
    try:
        return Origin(lat, lon, alt)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",")]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated ports") from exc


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The emulator's options (shared by `tandem emulate` and `python -m sim_autopilot`)."""
    p.add_argument("--scenario", help="scenario TOML: start where the case's UAVs start")
    p.add_argument("--case", help="case name in the scenario (default: the first)")
    p.add_argument("--vehicles", type=int, default=2, help="number of vehicles (default 2)")
    p.add_argument(
        "--response",
        default="ideal",
        help=f"vehicle response, one of {'|'.join(RESPONSES)}, or one per vehicle: ideal,px4",
    )
    p.add_argument("--coupling", choices=("none", "rigid"), default="none")
    p.add_argument("--payload-mass", type=float, default=1.0, help="payload mass [kg]")
    p.add_argument("--link-length", type=float, default=None, help="L [m] without --scenario")
    p.add_argument("--sigma", type=float, default=None, help="sigma without --scenario")
    p.add_argument("--airborne", action="store_true", help="start flying (OFFBOARD)")
    p.add_argument("--altitude", type=float, default=10.0, help="airborne height [m]")
    p.add_argument("--lockstep", action="store_true", help="step with the clients' setpoints")
    p.add_argument("--lockstep-timeout", type=float, default=0.25, help="wall timeout [s]")
    p.add_argument("--dt", type=float, default=0.01, help="world step [s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--origin", type=_origin, default=DEFAULT_ORIGIN, help="LAT,LON,ALT")
    p.add_argument(
        "--vehicle-origin",
        action="append",
        default=[],
        metavar="I:LAT,LON,ALT",
        help="own origin of vehicle I (0-based); repeatable",
    )
    p.add_argument("--bind-base", type=int, default=BASE_BIND_PORT)
    p.add_argument("--target-base", type=int, default=BASE_TARGET_PORT)
    p.add_argument("--bind-ports", type=_ints, help="explicit bind ports (0 = any free)")
    p.add_argument("--target-ports", type=_ints, help="explicit target ports (-1 = none)")
    p.add_argument(
        "--one-link",
        type=_ints,
        metavar="BIND[,TARGET]",
        help="every vehicle on one UDP port, as behind a MAVLink router (BIND 0 = any free "
        "port; sends to 127.0.0.1:TARGET, and to whoever sent last; TARGET -1 = none)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="[I:]NAME=VALUE",
        help="parameter for every vehicle or vehicle I; repeatable",
    )
    p.add_argument(
        "--estimator",
        choices=("exact", "sih"),
        default="exact",
        help="the vehicles' position/velocity estimate: exact (default) or off the truth as "
        "PX4 SIH's EKF2 is (SIH_ESTIMATOR, docs/px4-calibration.md; --param wins)",
    )
    p.add_argument("--duration", type=float, default=None, help="exit after this many s")
    p.add_argument("--log", help="CSV world log (positions, link force) per step")
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key file (32 raw bytes or 64 hex chars, mode 0600): sign all",
    )
    p.add_argument(
        "--require-signing",
        action="store_true",
        help="refuse unsigned, wrongly signed and replayed frames (PX4's exceptions apart)",
    )
    p.add_argument(
        "--deck-listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="a moving deck: listen here (e.g. tcp/127.0.0.1:7448) for the platform's "
        "Zenoh messages; a vehicle standing on the deck is carried with it",
    )
    p.add_argument("--deck-key", default=PLATFORM_KEY, help="the platform's Zenoh key")
    p.add_argument(
        "--deck-radius", type=float, default=DECK_RADIUS_M, help="the deck's footprint [m]"
    )


def build_config(args: argparse.Namespace) -> EmulatorConfig:
    """EmulatorConfig from parsed arguments; ValueError names the bad option."""
    n = args.vehicles
    if args.scenario and n != 2:
        raise ValueError("--vehicles: a scenario has exactly 2 vehicles")
    if not 1 <= n <= 200:
        raise ValueError("--vehicles: must be in [1, 200]")
    responses = args.response.split(",")
    if len(responses) == 1:
        responses = responses * n
    if len(responses) != n:
        raise ValueError(f"--response: give 1 or {n} values")
    est = dict(SIH_ESTIMATOR) if getattr(args, "estimator", "exact") == "sih" else {}
    params: list[dict[str, float]] = [dict(est) for _ in range(n)]
    for item in args.param:
        who, _, assign = item.rpartition(":")
        name, eq, value = assign.partition("=")
        if not eq:
            raise ValueError(f"--param {item!r}: expected [I:]NAME=VALUE")
        targets = range(n) if not who else [int(who)]
        for i in targets:
            if not 0 <= i < n:
                raise ValueError(f"--param {item!r}: vehicle index out of range")
            params[i][name] = float(value)
    if args.seed < 0:
        raise ValueError(f"--seed: must be >= 0 (got {args.seed})")
    if not (math.isfinite(args.altitude) and args.altitude > 0.0):
        raise ValueError(f"--altitude: must be finite and > 0 (got {args.altitude})")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration: must be finite and > 0 (got {args.duration})")
    deck_radius = getattr(args, "deck_radius", DECK_RADIUS_M)
    if not (math.isfinite(deck_radius) and deck_radius > 0.0):
        raise ValueError(f"--deck-radius: must be finite and > 0 (got {deck_radius})")
    origins: dict[int, Origin] = {}
    for item in args.vehicle_origin:
        who, _, text = item.partition(":")
        if not who.isdigit() or not 0 <= int(who) < n:
            raise ValueError(f"--vehicle-origin {item!r}: vehicle index must be in [0, {n - 1}]")
        try:
            origins[int(who)] = _origin(text)
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"--vehicle-origin {item!r}: {exc}") from None
    L = args.link_length if args.link_length is not None else 2.0
    binds = args.bind_ports or [args.bind_base + i for i in range(n)]
    tgts = args.target_ports or [args.target_base + i for i in range(n)]
    if len(binds) != n or len(tgts) != n:
        raise ValueError(f"--bind-ports/--target-ports: give {n} values")
    alt = args.altitude if args.airborne else 0.0
    key = _signing_key(args)
    one = getattr(args, "one_link", None)
    if one is not None and len(one) not in (1, 2):
        raise ValueError("--one-link: expected BIND or BIND,TARGET")
    vehicles = tuple(
        VehicleConfig(
            response=responses[i],
            start_ned=(0.0, i * L, -alt),
            origin=origins.get(i),
            params=params[i],
            bind_port=binds[i],
            target_port=tgts[i],
        )
        for i in range(n)
    )
    cfg = EmulatorConfig(
        vehicles=vehicles,
        coupling=args.coupling,
        link_length_m=L,
        sigma=args.sigma if args.sigma is not None else 0.5,
        payload_mass_kg=args.payload_mass,
        dt_s=args.dt,
        lockstep=args.lockstep,
        lockstep_timeout_s=args.lockstep_timeout,
        airborne=args.airborne,
        seed=args.seed,
        origin=args.origin,
        signing_key=key,
        require_signing=bool(getattr(args, "require_signing", False)),
        one_link_bind_port=None if one is None else one[0],
        one_link_target_port=-1 if one is None or len(one) == 1 else one[1],
    )
    if args.scenario:
        from sim_autopilot.scenario import config_from_case, load_case

        cfg = config_from_case(load_case(args.scenario, args.case), cfg, args.altitude)
        if args.link_length is not None or args.sigma is not None:
            raise ValueError("--link-length/--sigma: taken from the scenario, do not give both")
    return replace(cfg)


def _signing_key(args: argparse.Namespace) -> bytes | None:
    path = getattr(args, "signing_key", None)
    if getattr(args, "require_signing", False) and path is None:
        raise ValueError("--require-signing: needs --signing-key FILE")
    if path is None:
        return None
    from mavwire.signing import load_key

    try:
        return load_key(path)
    except ValueError as exc:
        raise ValueError(f"--signing-key: {exc}") from None


def _signing_mode(cfg: EmulatorConfig) -> str:
    if cfg.signing_key is None:
        return "off"
    return "required" if cfg.require_signing else "optional"


def run(args: argparse.Namespace) -> int:
    """Start the emulator and serve until SIGINT/SIGTERM or --duration."""
    import zenoh

    from mavwire.zenoh_session import open_session
    from sim_autopilot.deck import Deck
    from sim_autopilot.deck_feed import subscribe_deck
    from sim_autopilot.emulator import Emulator

    try:
        cfg = build_config(args)
    except ValueError as exc:
        print(f"tandem emulate: {exc}", file=sys.stderr)
        return 2
    deck = Deck(args.deck_radius) if args.deck_listen else None
    emu = Emulator(cfg, log_path=args.log, deck=deck)
    session, deck_sub = None, None
    try:
        if deck is not None:
            session = open_session(args.deck_listen, [])
            deck_sub = subscribe_deck(
                session, deck, cfg.origin, lambda: emu.t_us * 1e-6, args.deck_key
            )
        emu.start()
    except (OSError, ValueError, zenoh.ZError) as exc:
        print(f"tandem emulate: cannot start: {exc}", file=sys.stderr)
        if session is not None:
            session.close()
        return 1
    ready: dict[str, Any] = {
        "ports": emu.ports,
        "sysids": [node.sysid for node in emu.nodes],
        "targets": [ep.target[1] if ep.target else None for ep in emu.endpoints],
        "lockstep": cfg.lockstep,
        "coupling": cfg.coupling,
        "signing": _signing_mode(cfg),
        "one_link": emu.one_link,
        "pid": os.getpid(),
    }
    print("READY " + json.dumps(ready), flush=True)
    done = threading.Event()

    def _stop(*_: object) -> None:
        done.set()

    signal.signal(signal.SIGTERM, _stop)
    t0 = time.monotonic()
    cpu0 = time.process_time()
    try:
        while not done.wait(0.2):
            if args.duration is not None and time.monotonic() - t0 >= args.duration:
                break
    except KeyboardInterrupt:
        pass
    wall = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    emu.stop()
    if session is not None:
        del deck_sub
        session.close()
    sent = [sum(emu.stats(i)["sent"].values()) for i in range(len(emu.nodes))]
    summary = {
        "wall_s": round(wall, 3),
        "sim_s": emu.time_ms / 1000.0,
        "steps": emu.steps,
        "steps_per_s": round(emu.steps / wall, 1) if wall > 0 else None,
        "cpu_percent": round(100.0 * cpu / wall, 1) if wall > 0 else None,
        "messages_sent": sent,
        "errors": len(emu.errors),
        "signing": (
            None
            if cfg.signing_key is None
            else [emu.stats(i)["signing"] for i in range(len(emu.nodes))]
        ),
    }
    print("DONE " + json.dumps(summary), flush=True)
    return 0 if not emu.errors else 1


def register(sub: Any) -> None:
    """Add `tandem emulate` to the `tandem` CLI."""
    p = sub.add_parser(
        "emulate",
        help="run PX4-compatible MAVLink autopilot emulators (two vehicles, one payload)",
        description=__doc__,
    )
    add_arguments(p)
    p.set_defaults(func=run)
