"""Helpers for the bridge tests: in-process emulator + platform + mission on free ports."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

from bridge.links import AutopilotLink, SharedLink
from bridge.platform import PlatformFeed, SimClock
from bridge.service import Mission, MissionConfig, Outcome
from guidance.scenarios import Case, load_scenario
from mavwire.zenoh_session import open_session
from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
from sim_autopilot.deck import Deck
from sim_autopilot.deck_feed import subscribe_deck
from sim_autopilot.netem import Relay
from sim_autopilot.platform_sim import PlatformPublisher, Profile
from sim_autopilot.scenario import config_from_case
from tandem_cli.cli import build_parser
from tandem_cli.procs import free_port

STATIONARY = "scenarios/paper-stationary.toml"
MANEUVERING = "scenarios/paper-maneuvering.toml"


def case_of(path: str, name: str, law: str | None = None) -> Case:
    case = load_scenario(path).case(name)
    return case.with_law(law) if law else case


def cli_args(*argv: str) -> Any:
    return build_parser().parse_args(list(argv))


@dataclass
class Flight:
    outcome: Outcome
    emu: Emulator
    injected: dict[str, float] = field(default_factory=dict)
    relay: Relay | None = None


def fly_in_process(
    case: Case,
    out: Path,
    *,
    response: str = "ideal",
    coupling: str = "rigid",
    airborne: bool = True,
    vehicle_params: dict[str, float] | None = None,
    origins: tuple[Any, Any] = (None, None),
    platform_fault: str | None = None,
    platform_fault_at_s: float = math.inf,
    platform_origin: Any = None,
    inject: Callable[[Emulator, dict[str, float]], bool] | None = None,
    platform_inject: Callable[[Emulator, PlatformPublisher, dict[str, float]], bool] | None = None,
    lockstep_timeout_s: float | None = None,
    one_link: bool = False,
    sysids: tuple[int, int] = (1, 2),
    vehicle_keys: tuple[bytes | None, bytes | None] = (None, None),
    bridge_keys: tuple[bytes | None, bytes | None] = (None, None),
    require_signing: bool = False,
    netem: Any = None,
    on_event: Callable[[Emulator, str], None] | None = None,
    **mission: Any,
) -> Flight:
    """One lockstep mission against an in-process emulator and platform publisher.

    `inject(emu, record)` is polled from a thread until it returns True (fault injection);
    `platform_inject(emu, publisher, record)` likewise, with the platform publisher.
    `one_link`: both vehicles on one emulator port, the bridge on one `SharedLink` asking
    for `sysids`. `vehicle_keys`/`bridge_keys`: each side's signing key per vehicle.
    `on_event(emu, line)` is called with every line the mission prints, in the mission's
    own thread before its next cycle (a fault injected at a state transition, exactly).
    """
    pa, pb = free_port(), free_port()
    zp = free_port(__import__("socket").SOCK_STREAM)
    # a vehicle capable of the paper's 25 m/s, 25 m/s^2 mission (px4 defaults are stock PX4)
    params = {
        "MPC_TILTMAX_AIR": 70.0,
        "MPC_XY_VEL_MAX": 25.0,
        "MPC_ACC_HOR_MAX": 25.0,
        **(vehicle_params or {}),
    }
    base = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(
                response=response,
                params=params,
                bind_port=0,
                target_port=t,
                start_ned=(0.0, case.link.L * i, 0.0),
                origin=origins[i],
                signing_key=vehicle_keys[i],
            )
            for i, t in enumerate((pa, pb))
        ),
        coupling=coupling,
        lockstep=True,
        lockstep_timeout_s=lockstep_timeout_s or (5.0 if airborne else 0.25),
        airborne=airborne,
        require_signing=require_signing,
        one_link_bind_port=0 if one_link else None,
        one_link_target_port=pa,
    )
    relay = None
    emu_ref: list[Emulator] = []  # the relay's blackouts follow the emulator's clock
    if netem is not None:
        assert one_link, "netem: in front of the one link only"
        emu_port, relay_up = free_port(), free_port()
        relay = Relay(
            ("127.0.0.1", 0), ("127.0.0.1", emu_port), netem,
            ground=("127.0.0.1", pa), upstream_bind=("127.0.0.1", relay_up),
            blackout_clock=lambda: emu_ref[0].time_ms / 1000.0 if emu_ref else 0.0,
        )  # fmt: skip
        base = replace(base, one_link_bind_port=emu_port, one_link_target_port=relay_up)
    emu_cfg = config_from_case(case, base, altitude_m=10.0)
    if one_link:
        shared = SharedLink(f"udpin:127.0.0.1:{pa}")
        links = (shared.vehicle("A", sysids[0]), shared.vehicle("B", sysids[1]))
    else:
        links = (
            AutopilotLink(f"udpin:127.0.0.1:{pa}", "A"),
            AutopilotLink(f"udpin:127.0.0.1:{pb}", "B"),
        )
    for i, (link, k) in enumerate(zip(links, bridge_keys, strict=True)):
        if k is not None:
            link.enable_signing(k, require_signing, link_id=i)
    bridge_session = open_session([f"tcp/127.0.0.1:{zp}"], [])
    pub_session = open_session([], [f"tcp/127.0.0.1:{zp}"])
    profile = (
        Profile.from_case(case)
        if platform_origin is None
        else Profile.from_case(case, origin=platform_origin)
    )
    _pub = PlatformPublisher(
        pub_session,
        profile,
        "tandem/platform/state",
        50.0,
        "tandem/clock",
        platform_fault,
        platform_fault_at_s,
    )
    feed = PlatformFeed(bridge_session)
    deck = Deck()  # the platform's deck carries a vehicle standing on it
    emu = Emulator(emu_cfg, deck=deck)
    _deck_sub = subscribe_deck(pub_session, deck, emu_cfg.origin, lambda: emu.t_us * 1e-6)
    emu.start()
    emu_ref.append(emu)
    if relay is not None:
        relay.start()
    record: dict[str, float] = {}
    stop = threading.Event()
    for fn in (inject, None if platform_inject is None else partial(platform_inject, pub=_pub)):
        if fn is None:
            continue

        def poll(fn: Callable[..., bool] = fn) -> None:
            while not stop.is_set():
                if fn(emu, record=record):
                    return
                time.sleep(0.002)

        threading.Thread(target=poll, daemon=True).start()
    cfg = MissionConfig(
        case=case,
        lockstep=True,
        engage_airborne=airborne,
        **{"end": "hold", "altitude_m": 5.0, **mission},
    )
    try:
        log = (lambda s: None) if on_event is None else partial(on_event, emu)
        m = Mission(cfg, *links, feed, out, None, SimClock(bridge_session), log=log)
        outcome = m.run()
    finally:
        stop.set()
        if relay is not None:
            relay.stop()
        emu.stop()
        feed.close()
        pub_session.close()
        bridge_session.close()
        for link in links:
            link.close()
    return Flight(outcome, emu, record, relay)


def at_time(t_s: float, action: Callable[[Emulator], None]) -> Callable[[Emulator, dict], bool]:
    """An injector: run `action` once the emulator's clock passes t_s; record when."""

    def inject(emu: Emulator, record: dict[str, float]) -> bool:
        if emu.time_ms / 1000.0 < t_s:
            return False
        record["t_s"] = emu.time_ms / 1000.0
        action(emu)
        return True

    return inject


def with_sim(case: Case, **kw: Any) -> Case:
    return replace(case, sim=replace(case.sim, **kw))
