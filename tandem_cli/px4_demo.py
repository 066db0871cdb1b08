"""`tandem demo --px4 DIR`: the main job against real PX4 SITL (SIH) instead of the emulator.

For each flight: two PX4 SIH instances placed where the scenario's case starts A and B (on
coordinates SIH can represent; the real placement is printed), SIH's ground truth read on
their GCS links, `tandem platform` in real time, and the bridge in this process flying the
whole mission (take-off, guidance, descent onto the platform). The report adds what only
the truth shows: the true link length |A-B| against L from engagement to touchdown (RMS,
worst) and each vehicle's true speed at touchdown. Everything started is stopped, also on
an error or Ctrl-C. Writes <out>/<case>/truth.json beside the usual summary.json.

    tandem demo --px4 DIR [--px4-instance-base N] [--px4-param NAME=VALUE ...]
                [--scenario FILE --case NAME] [--moving] [--t-max S] ...

DIR: a px4-sitl directory, a `make px4_sitl` build (PX4-Autopilot/build/px4_sitl_default)
or a PX4-Autopilot checkout (`sim_autopilot.px4_sitl.locate_install`). Instances N and N+1
(default 0, 1): the bridge binds udpin:127.0.0.1:14540+N for A and 14541+N for B.
Default mission: scenarios/px4-stationary.toml thetaL-90; --moving adds
px4-maneuvering.toml M1. PX4 runs at real time: the bridge's real-time loop paces itself
by the wall clock, as does the platform publisher, so a faster PX4 (`--speed-factor`)
would fly a platform moving at the wrong speed; the option is not offered here.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from bridge.links import AutopilotLink
from bridge.mission_config import MissionConfig
from bridge.service import Outcome
from sim_autopilot.geo import DEFAULT_ORIGIN, Origin
from sim_autopilot.px4_sitl import Home, Px4Ports, Px4Sitl, TruthSample, place_formation
from sim_autopilot.scenario import case_starts
from sim_autopilot.truth_time import dejitter
from tandem_cli.cmd_fly import fly, load_case, mission_config, report
from tandem_cli.procs import free_port, start_platform

STATIONARY = ("scenarios/px4-stationary.toml", "thetaL-90")
MOVING = ("scenarios/px4-maneuvering.toml", "M1")
READY_TIMEOUT_S = 90.0
ON_GROUND_M = 0.15  # a vehicle this close to its start altitude has touched down


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("real PX4 (--px4)")
    g.add_argument("--px4", metavar="DIR", help="fly real PX4 SITL (SIH) from DIR")
    g.add_argument("--px4-instance-base", type=int, default=0, metavar="N")
    g.add_argument("--px4-param", action="append", default=[], metavar="NAME=VALUE")
    g.add_argument(
        "--predict",
        action="store_true",
        help="the emulator's prediction of --px4: the same missions and gate settings, "
        "stock px4-response vehicles, no payload coupling, lockstep",
    )
    g.add_argument(
        "--scenario", help="with --px4 or --predict: the scenario (default px4-stationary)"
    )
    g.add_argument("--case", help="with --px4 or --predict: the case (default thetaL-90)")


@dataclass(frozen=True)
class TruthReport:
    """What SIH's ground truth says about one flight."""

    placed_ned: list[list[float]]  # real start of A and B (common frame about the origin)
    requested_ned: list[list[float]]
    placed_link_m: float
    link_rms_error_m: float | None  # | |A-B| - L |, engagement to touchdown (or the end)
    link_worst_error_m: float | None
    window_s: float
    window_from: str  # "engagement", or "take-off" when the mission never engaged
    touchdown_speed_mps: list[float | None]  # true 3-D speed of A and B at touchdown
    samples: int


def _px4_params(items: Sequence[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"--px4-param: {item!r} must be NAME=VALUE with a number")
    return out


def _interp(series: list[TruthSample], t: float) -> tuple[float, float, float] | None:
    times = [s.wall_s for s in series]
    j = bisect.bisect_left(times, t)
    if j == 0 or j >= len(series):
        return None
    a, b = series[j - 1], series[j]
    f = (t - a.wall_s) / (b.wall_s - a.wall_s) if b.wall_s > a.wall_s else 0.0
    return tuple(a.ned[k] + f * (b.ned[k] - a.ned[k]) for k in range(3))  # type: ignore[return-value]


def truth_report(
    samples: list[tuple[int, TruthSample]],
    homes: list[Home],
    L: float,
    t_engage: float | None,
    t_takeoff: float | None = None,
) -> TruthReport:
    """True link length and touchdown speeds from the recorded ground truth.

    The window runs from engagement (else take-off) to the first touchdown (else the end)."""
    window_from = "engagement" if t_engage is not None else "take-off"
    t_engage = t_engage if t_engage is not None else t_takeoff
    # on the local clock by PX4's stamps, not by arrival (sim_autopilot/truth_time.py)
    a = dejitter([s for i, s in samples if i == 0])
    b = dejitter([s for i, s in samples if i == 1])
    placed = [list(h.ned) for h in homes]
    placed_link = math.dist(placed[0][:2], placed[1][:2])
    touch: list[float | None] = [None, None]
    t_touch: list[float | None] = [None, None]
    for k, series in enumerate((a, b)):
        ground = homes[k].ned[2]
        if t_engage is None:
            continue
        flown = False  # touchdown is the first ground contact after having flown
        for j, s in enumerate(series):
            if s.wall_s <= t_engage:
                continue
            height = ground - s.ned[2]
            flown = flown or height > 2.0 * ON_GROUND_M
            if flown and height < ON_GROUND_M:
                prev = series[max(0, j - 5)]  # ~0.1 s before contact
                touch[k] = math.hypot(*prev.vel_ned)
                t_touch[k] = s.wall_s
                break
    errs: list[float] = []
    t_end = min((t for t in t_touch if t is not None), default=math.inf)
    if t_engage is not None:
        for s in a:
            if not t_engage <= s.wall_s <= t_end:
                continue
            pb = _interp(b, s.wall_s)
            if pb is not None:
                errs.append(math.dist(s.ned[:2], pb[:2]) - L)
    window = (min(t_end, a[-1].wall_s) - t_engage) if (errs and t_engage is not None) else 0.0
    return TruthReport(
        placed_ned=placed,
        requested_ned=[list(h.requested) for h in homes],
        placed_link_m=placed_link,
        link_rms_error_m=math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None,
        link_worst_error_m=max((abs(e) for e in errs), default=None) if errs else None,
        window_s=window,
        window_from=window_from,
        touchdown_speed_mps=touch,
        samples=len(samples),
    )


def _entered(outcome: Outcome, state: str) -> float | None:
    """Mission time (monotonic in real time) at which the mission entered `state`."""
    for ev in outcome.summary.get("events", []):
        text = ev.get("text", "")  # "A -> B [condition]: why" (bridge.states)
        if f"-> {state} [" in text or f"-> {state}:" in text:
            return float(ev["t_s"])
    return None


PX4_GATE_DEG = 2.0  # the gate's angle tolerances on real vehicles (issue 11's targets)
# a stationary approach judged on SIH's GNSS-corrected estimates over its last 3 m: the
# estimate's track was 0 to 2.9 deg off the truth's in seven flights (docs/formation.md);
# 3 deg refuses a gross miss (the estimates read -1.0 to 0.4 deg in those flights, 1.1-1.6
# in four earlier thetaL-90 flights re-judged over 3 m)
PX4_APPROACH_DEG = 3.0
# over a moving platform two PX4 wander 0.3-0.5 m about their references: the guidance's
# own range never got under 0.3 m in 90 s of M1 (measured); the terminal tracking law takes
# over at 0.5 m and the gate's 0.1 m entry radius still decides the descent
PX4_TERMINAL_RADIUS_M = 0.5


def real_vehicle_mission(cfg: MissionConfig) -> MissionConfig:
    """The gate settings `tandem demo --px4` flies (and `--predict` predicts) with.

    Real vehicles are judged at 2 deg (landing, link and LOS angle; docs/formation.md):
    GNSS noise alone moves the measured angles by tenths of a degree at delivery range."""
    return replace(
        cfg,
        gate_angle_deg=max(cfg.gate_angle_deg, PX4_GATE_DEG),
        los_terminal_deg=max(cfg.los_terminal_deg, PX4_GATE_DEG),
        approach_tol_deg=cfg.approach_tol_deg or PX4_APPROACH_DEG,
        r_terminal_m=cfg.r_terminal_m
        or (PX4_TERMINAL_RADIUS_M if cfg.case.kind == "maneuvering" else None),
    )


def predicted_mission(cfg: MissionConfig) -> MissionConfig:
    """What `--predict` flies on the emulator: `real_vehicle_mission` with the formation
    keeper on, as PX4 gets it ("auto" turns it off for the emulator). The GNSS correction
    stays off: the emulator's estimates are exact."""
    return replace(real_vehicle_mission(cfg), keeper="on")


def flights(args: argparse.Namespace) -> list[tuple[str, str]]:
    """The (scenario, case) pairs of `tandem demo --px4` / `--predict`."""
    if args.scenario or args.case:
        return [(args.scenario or STATIONARY[0], args.case or STATIONARY[1])]
    return [STATIONARY] + ([MOVING] if args.moving else [])


def fly_px4(
    args: argparse.Namespace, scenario: str, case_name: str, out: Path, log: Any = print
) -> tuple[Outcome, TruthReport]:
    """One mission on two fresh PX4 SIH instances; everything stopped after."""
    case = load_case(scenario, case_name, args.law)
    cfg = real_vehicle_mission(mission_config(args, case, lockstep=False))
    log(f"gate tolerances for real vehicles: {cfg.gate_angle_deg:g} deg (angles), "
        f"{cfg.los_terminal_deg:g} deg (LOS), {cfg.approach_tol_deg:g} deg (a stationary "
        "approach judged on GNSS estimates over its last 3 m)")  # fmt: skip
    origin: Origin = DEFAULT_ORIGIN
    starts = case_starts(case, args.altitude, airborne=False)
    homes = place_formation(origin, [s[0][:2] for s in starts])
    base = args.px4_instance_base
    if not 0 <= base <= 8:
        raise ValueError(f"--px4-instance-base: {base} must be in 0..8")
    instances = (base, base + 1)
    for name, h in zip("AB", homes, strict=True):
        log(
            f"PX4 {name}: instance {instances['AB'.index(name)]}, home {h.lat_deg!r}, "
            f"{h.lon_deg!r}: N {h.ned[0]:.3f} E {h.ned[1]:.3f} "
            f"(asked N {h.requested[0]:.3f} E {h.requested[1]:.3f}; SIH's float32 start)"
        )
    log(
        f"PX4 placed |A-B| = {math.dist(homes[0].ned[:2], homes[1].ned[:2]):.3f} m "
        f"(L = {case.link.L} m)"
    )
    params = _px4_params(args.px4_param)
    with Px4Sitl(args.px4, homes, instances=instances, params=params, run_root=out / "px4") as sitl:
        t_boot = time.monotonic()
        sitl.wait_ready(READY_TIMEOUT_S)
        log(f"PX4 ready after {time.monotonic() - t_boot:.1f} s (logs in {out / 'px4'})")
        links = tuple(
            AutopilotLink(f"udpin:127.0.0.1:{Px4Ports(n).offboard_target}", name)
            for n, name in zip(instances, "AB", strict=True)
        )
        zp = free_port(socket.SOCK_STREAM)
        origin_arg = f"{origin.lat_deg},{origin.lon_deg},{origin.alt_m}"
        platform = start_platform(  # moving from its start when the guidance starts
            zp, scenario, case_name, clock=False,
            extra=("--origin", origin_arg, "--start-on-engage"),
        )  # fmt: skip
        try:
            with sitl.truth.record() as rec:
                outcome = fly(
                    cfg,
                    "",
                    "",
                    out,
                    listen=[f"tcp/127.0.0.1:{zp}"],
                    links=links,  # type: ignore[arg-type]
                    rrd=not args.no_rrd,
                    spawn=args.spawn,
                    viewer=args.connect,
                    log=log,
                )
                samples = list(rec)
        finally:
            platform.stop()
    truth = truth_report(
        samples, homes, case.link.L, _entered(outcome, "GUIDANCE"), _entered(outcome, "TAKEOFF")
    )
    (out / "truth.json").write_text(json.dumps(asdict(truth), indent=1))
    return outcome, truth


def truth_lines(t: TruthReport) -> str:
    def f(x: float | None, fmt: str = ".3f") -> str:
        return "n/a" if x is None else format(x, fmt)

    return "\n".join(
        [
            f"  true link length   RMS | |A-B| - L | {f(t.link_rms_error_m)} m, worst "
            f"{f(t.link_worst_error_m)} m over {t.window_s:.1f} s from {t.window_from} "
            "(SIH ground truth)",
            f"  true touchdown     A {f(t.touchdown_speed_mps[0])} m/s, "
            f"B {f(t.touchdown_speed_mps[1])} m/s",
        ]
    )


def run(args: argparse.Namespace, root: Path) -> int:
    """The --px4 branch of `tandem demo` (root: the run directory)."""
    ok = True
    t0 = time.monotonic()
    for scenario, case_name in flights(args):
        out = root / case_name
        out.mkdir(parents=True, exist_ok=True)
        print(
            f"\n### {case_name}: real PX4 SITL (SIH) from {args.px4}, "
            f"{args.setpoint_mode} setpoints"
        )
        try:
            outcome, truth = fly_px4(args, scenario, case_name, out)
        except (RuntimeError, ValueError, TimeoutError, FileNotFoundError) as exc:
            print(f"tandem demo: {case_name}: {exc}", file=sys.stderr)
            return 2
        print(report(outcome, out))
        print(truth_lines(truth))
        ok = ok and outcome.delivered
        if outcome.reason.startswith(("SIGINT", "SIGTERM")):
            break
    print(
        f"\n{'ALL DELIVERED' if ok else 'NOT ALL DELIVERED'} in {time.monotonic() - t0:.1f} s; "
        f"runs in {root}"
    )
    return 0 if ok else 1
