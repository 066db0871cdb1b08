"""`tandem pil`: the paper's processor-in-the-loop study over MAVLink/UDP.

The emulator starts both vehicles airborne in the scenario's initial state (OFFBOARD,
lockstep); the guidance runs in this process and closes the loop over UDP exactly as
`tandem fly` does (default: `ideal` response, `accel` setpoints, the paper's interface).
Reports the per-cycle guidance compute time (mean, p99, max), the telemetry-to-setpoint
latency, and the discrepancies z1 (range), z2 (LOS-angle error), z3 (link error) against
the pure simulation of the same case from the same engagement state, as numbers
(pil.json) and a figure (pil.png).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bridge.outputs import OutputExistsError, run_dir, write_json
from guidance.flight_summary import flight_discrepancy
from tandem_cli.cmd_demo import add_one_link_argument, fly_emulated
from tandem_cli.cmd_fly import add_mission_arguments, load_case, report


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pil", help="processor-in-the-loop: guidance over MAVLink vs simulation")
    p.add_argument("--scenario", default="scenarios/paper-stationary.toml")
    p.add_argument("--case", default="thetaL-90")
    p.add_argument("--response", default="ideal", choices=("ideal", "lag", "px4"))
    p.add_argument("--coupling", default="rigid", choices=("none", "rigid"))
    p.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    add_one_link_argument(p)
    p.add_argument("--vehicle-param", action="append", default=None, metavar="NAME=VALUE")
    p.add_argument("--no-figure", action="store_true")
    add_mission_arguments(p)
    p.set_defaults(func=run, setpoint_mode="accel", end="hold", altitude=10.0, envelope_margin=1.0)


def pil(args: argparse.Namespace, out: Path) -> tuple[Any, dict[str, Any]]:
    """One PIL run: (Outcome, the PIL report dict)."""
    extra = ("--lockstep-timeout", "30") if not args.realtime else ()
    outcome = fly_emulated(
        args,
        args.scenario,
        args.case,
        out,
        airborne=True,
        engage_airborne=True,
        emulator_extra=extra,
    )
    series = dict(np.load(out / "series.npz")) if (out / "series.npz").exists() else {}
    case = load_case(args.scenario, args.case, args.law)
    timing = outcome.summary.get("timing", {})
    result: dict[str, Any] = {
        "scenario": case.scenario,
        "case": case.name,
        "delivered": outcome.delivered,
        "reason": outcome.reason,
        "lockstep": not args.realtime,
        "response": args.response,
        "setpoint_mode": args.setpoint_mode,
        "compute_ms": _ms(timing.get("compute_s")),
        "telemetry_to_setpoint_ms": _ms(timing.get("latency_s")),
        "cycle_jitter_ms": _ms(timing.get("jitter_s")) if args.realtime else None,
    }
    if series:
        z = flight_discrepancy(case, series)
        result["discrepancy"] = {
            k: z[k] for k in ("max_abs", "max_abs_all", "r_los_min_m", "samples", "t_land_sim_s")
        }
        if not args.no_figure:
            result["figure"] = str(_figure(z, out / "pil.png"))
        np.savez_compressed(
            out / "pil_z.npz", t=z["t"], z1_m=z["z1_m"], z2_deg=z["z2_deg"], z3_deg=z["z3_deg"]
        )
    write_json(out / "pil.json", result)
    return outcome, result


def _ms(stats: dict[str, float] | None) -> dict[str, float] | None:
    if not stats:
        return None
    return {k: (v * 1e3 if k != "n" else v) for k, v in stats.items()}


def _figure(z: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for ax, key, label in zip(
        axes,
        ("z1_m", "z2_deg", "z3_deg"),
        ("z1 range [m]", "z2 LOS error [deg]", "z3 link error [deg]"),
        strict=True,
    ):
        ax.plot(z["t"], z[key], lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("engagement time [s]")
    fig.suptitle("PIL (MAVLink/UDP closed loop) minus reference simulation")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    try:
        out = run_dir(args.out, args.force)
    except OutputExistsError as exc:
        print(f"tandem pil: {exc}", file=sys.stderr)
        return 2
    try:
        outcome, res = pil(args, out)
    except (OSError, RuntimeError, ValueError) as exc:
        print(f"tandem pil: {exc}", file=sys.stderr)
        return 2
    print(report(outcome, out))
    c, lat = res["compute_ms"] or {}, res["telemetry_to_setpoint_ms"] or {}
    print(
        f"  guidance compute   mean {c.get('mean', float('nan')):.3f} ms, p99 "
        f"{c.get('p99', float('nan')):.3f} ms, max {c.get('max', float('nan')):.3f} ms"
    )
    print(
        f"  telemetry->setpoint mean {lat.get('mean', float('nan')):.3f} ms, p99 "
        f"{lat.get('p99', float('nan')):.3f} ms, max {lat.get('max', float('nan')):.3f} ms"
    )
    if res.get("cycle_jitter_ms"):
        j = res["cycle_jitter_ms"]
        print(
            f"  cycle jitter       p50 {j['p50']:.3f} ms, p99 {j['p99']:.3f} ms, "
            f"max {j['max']:.3f} ms"
        )
    if "discrepancy" in res:
        m = res["discrepancy"]["max_abs"]
        print(
            f"  vs simulation      max |z1| {m['z1_m']:.4f} m, |z2| {m['z2_deg']:.4f} deg, "
            f"|z3| {m['z3_deg']:.4f} deg over {res['discrepancy']['samples']} samples"
        )
    print(f"  PIL report         {out / 'pil.json'}")
    return 0 if outcome.delivered else 1
