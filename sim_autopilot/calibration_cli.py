"""`python -m sim_autopilot.calibration_cli`: fly the calibration sequences on PX4 and compare.

    python -m sim_autopilot.calibration_cli --px4 DIR [--instance N] [--vehicles K]
        [--speed-factor F] [--param NAME=VALUE ...] [--save FILE] [--json FILE]
    python -m sim_autopilot.calibration_cli --load FILE [--load FILE ...] [--param ...]

Per flight: the emulator's prediction and its model (PX4's estimation error replayed)
against SIH's ground truth (sim_autopilot/calibration.py). With two flights or more (K
vehicles flown at once, or several saved files): PX4's flight-to-flight spread, the bound
it puts on any prediction, and the emulator's seed-to-seed spread with its px4 response
as it is and with SIH's measured estimation error (sim_autopilot/spread.py).
docs/px4-calibration.md has the method and the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from sim_autopilot.calibration import (
    Trace,
    compare,
    emulator_params,
    fly_px4_all,
    load_traces,
    replay,
    save_traces,
)
from sim_autopilot.config import SIH_ESTIMATOR
from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.params import SPEC_BY_NAME
from sim_autopilot.px4_sitl import Px4Sitl, place_formation
from sim_autopilot.spread import emulator_spread, px4_spread

VEHICLE_SPACING_M = 10.0  # east, between vehicles flown at once


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m sim_autopilot.calibration_cli",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--px4", help="PX4 SITL directory (unless --load)")
    ap.add_argument("--instance", type=int, default=0, help="first PX4 instance (default 0)")
    ap.add_argument(
        "--vehicles", type=int, default=1, help="vehicles flown at once, one flight each"
    )
    ap.add_argument("--speed-factor", type=float, default=None)
    ap.add_argument("--param", action="append", default=[], help="emulator NAME=VALUE")
    ap.add_argument("--seeds", type=int, default=8, help="emulator seeds for its spread")
    ap.add_argument("--json", default=None, help="write the figures here")
    ap.add_argument(
        "--save", default=None, help="write PX4's traces here (JSON; FILE-2.json ... per vehicle)"
    )
    ap.add_argument("--load", action="append", default=[], help="replay saved traces (repeatable)")
    return ap


def _overrides(ap: argparse.ArgumentParser, items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in SPEC_BY_NAME or not value:
            ap.error(f"--param: {item!r} must be NAME=VALUE with an emulator parameter name")
        try:
            out[name] = float(value)
        except ValueError:
            ap.error(f"--param: {item!r}: the value must be a number")
    return out


def _save_path(base: str, k: int) -> str:
    if k == 0:
        return base
    p = Path(base)
    return str(p.with_name(f"{p.stem}-{k + 1}{p.suffix or '.json'}"))


def _flight_table(traces: list[Trace], params: dict[str, float]) -> list[dict[str, Any]]:
    rows = []
    print(f"{'sequence':10} {'RMS':>6} {'worst':>6} | {'RMS*':>6} {'worst*':>6} | {'PX4 went':>8}")
    for tr in traces:
        c = compare(tr, replay(tr, params))
        ce = compare(tr, replay(tr, params, estimate_error=True))
        print(
            f"{c.name:10} {c.rms_m:6.2f} {c.worst_m:6.2f} | {ce.rms_m:6.2f} {ce.worst_m:6.2f} | "
            f"{c.px4_travel_m:7.1f}m"
        )
        rows.append({"prediction": c.__dict__, "with_estimation_error": ce.__dict__})
    print("* with PX4's recorded estimation error (position, velocity, attitude) replayed")
    for tr in traces:
        print(
            f"  {tr.name}: {tr.answered} setpoints, {tr.skipped} telemetry samples skipped "
            f"(loop behind), {tr.gaps} stream gaps > 45 ms"
        )
    return rows


def _spread_table(
    flights: list[list[Trace]], params: dict[str, float], seeds: int
) -> dict[str, Any]:
    spread = px4_spread(flights)
    with_est = {**params, **SIH_ESTIMATOR}
    print(
        f"\nflight to flight, {len(flights)} PX4 flights: RMS path difference over 10 s [m], "
        f"median [range]"
    )
    print(
        f"{'sequence':10} {'PX4 vs PX4':>18} {'any model >=':>12} | {'prediction':>18} | "
        f"{'emulator seeds':>18} {'with SIH est.':>18}"
    )
    out: dict[str, Any] = {}
    seed_list = list(range(seeds))
    for i, tr0 in enumerate(flights[0]):
        name = tr0.name
        pairs = spread[name]
        preds = [compare(f[i], replay(f[i], params)).rms_m for f in flights]
        emu = emulator_spread(tr0, params, seed_list)
        est = emulator_spread(tr0, with_est, seed_list)
        row = {
            "px4_pairs_m": pairs,
            "bound_m": max(pairs) / 2.0,
            "prediction_m": preds,
            "emulator_seeds_m": emu,
            "emulator_sih_estimator_seeds_m": est,
        }
        out[name] = row
        print(
            f"{name:10} {_span(pairs):>18} {row['bound_m']:12.2f} | {_span(preds):>18} | "
            f"{_span(emu):>18} {_span(est):>18}"
        )
    print(
        "any model >=: half the largest PX4 pair: no one trajectory is closer to both flights "
        "of that pair\nwith SIH est.: the emulator with SIH's measured estimation error "
        "(sim_autopilot.config.SIH_ESTIMATOR)"
    )
    return out


def _span(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f} [{min(xs):.2f}-{max(xs):.2f}]"


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    overrides = _overrides(ap, args.param)
    if args.vehicles < 1:
        ap.error("--vehicles: must be at least 1")
    if args.seeds < 2:
        ap.error("--seeds: must be at least 2")
    t_wall = time.monotonic()
    if args.load:
        loaded = [load_traces(path) for path in args.load]
        flights, px4_params = [t for t, _ in loaded], loaded[0][1]
    elif args.px4:
        offsets = [(0.0, VEHICLE_SPACING_M * k) for k in range(args.vehicles)]
        homes = place_formation(DEFAULT_ORIGIN, offsets)
        instances = tuple(range(args.instance, args.instance + args.vehicles))
        with Px4Sitl(args.px4, homes, instances=instances, speed_factor=args.speed_factor) as s:
            s.wait_ready(60.0)
            flights, px4_params = fly_px4_all(s)
    else:
        ap.error("--px4 DIR or --load FILE is needed")
    wall = time.monotonic() - t_wall
    if args.save:
        for k, traces in enumerate(flights):
            save_traces(_save_path(args.save, k), traces, px4_params)
    params = emulator_params(overrides)
    print("emulator (px4 response) vs PX4 SIH ground truth, position difference over 10 s [m]")
    per_flight = []
    for k, traces in enumerate(flights):
        if len(flights) > 1:
            print(f"\nflight {k + 1}")
        per_flight.append(_flight_table(traces, params))
    spread = _spread_table(flights, params, args.seeds) if len(flights) > 1 else None
    print(f"\nwall {wall:.0f} s; PX4 parameters differing from the emulator's:")
    for k, v in sorted(px4_params.items()):
        if not math.isclose(v, params.get(k, math.nan), rel_tol=1e-5, abs_tol=1e-6):
            print(f"  {k}: PX4 {v:g}, emulator {params.get(k)}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            out = {
                "flights": per_flight,
                "spread": spread,
                "px4_params": px4_params,
                "wall_s": wall,
            }
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
