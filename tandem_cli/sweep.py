"""The tolerance sweep (`tandem netem --sweep`): missions through one relay per vehicle.

Each cell of the grid (loss x jitter x duplication+reordering) flies the stationary
(theta_L = -90 deg) and the maneuvering (M1) missions in lockstep: the emulator (px4
response, rigid payload) in this process, one `Relay` in front of each vehicle, the
simulated platform on the mission clock, the bridge's `Mission` flying the whole mission as
`tandem demo` does (take-off, guidance, descent onto the platform, disarm). Each run is classified:

    delivered  softly (relative speed the vehicles measured at contact under the
               scenario's soft speed) and landed on the platform, disarmed; `spec` says
               whether every tolerance of docs/simulation.md (landing angle, link angle,
               LOS, touchdown range) held too
    held       not delivered, but it ended in a commanded hold (reason given): a safety
               stop, or the terminal gate giving up after its attempts (go-arounds)
    failed     anything else: a hard touchdown (never "complete"), an exception, a hold
               not confirmed, or a vehicle that is neither in Hold nor landed nor braking
               on a zero-velocity setpoint

How the missions are flown (`Flight`): by default `RADIO`, the configuration for a radio
link whose delay varies (the smooth law, the position loop closed in the bridge on the
latency-predicted states, TIMESYNC 10 times a second over 16 s, terminal tracking from
0.5 m over a moving platform with integral action; why, with
the measurements, in docs/reliability.md); `PAPER` is the scenarios' own law, PX4's
position loop and the scenarios' landing radius, as the sweep flew before
(`tandem netem --sweep --flight paper`).

Seeds: every (cell, mission) is flown with several seeds (`run_sweep(seeds=...)`; the
relays' RNG is seeded seed * 1000 + i); `aggregate` reports per cell the delivery rate
with its Wilson 95 % interval, the worst touchdown speed, go-arounds and hard landings.

The last check is made on the emulator's truth after the run ("never a vehicle left
accelerating on a stale setpoint"): each vehicle is disarmed on the ground, or in
AUTO.LOITER (Hold), or in OFFBOARD whose last accepted setpoint is a zero-velocity hold.

Time in lockstep. The world steps only when both setpoints for the current step are in,
so a relay delaying on the wall clock would only slow the run down: the vehicle would
still act on a setpoint computed from the state of the same step (zero latency seen by
the control loop), until the delay exceeded the emulator's lockstep timeout. The sweep
therefore runs the relays on the emulator's sim clock (`Relay(clock=...)`): a datagram
delayed by d leaves once the world has advanced d. A setpoint then carries an old step
stamp and never releases a step, so the emulator runs in its stalled mode at real-time
pace (one step per dt of wall time) and the vehicle acts on setpoints computed from a
state d_down + d_up old in sim time: the latency a real radio link adds. A lost datagram
costs one lockstep timeout of wall time (the world then steps on the last setpoint: in
sim time exactly what a lost setpoint does at 100 Hz). Jitter is uniform in [0, J] per
datagram and FIFO (a serial radio never reorders by itself); reordering is the separate
option. The cost: a cell with jitter runs at real-time pace, a lossy cell pays one
`LOCKSTEP_TIMEOUT_S` per stall.
"""

from __future__ import annotations

import errno
import json
import math
import shutil
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bridge.links import HOLD, AutopilotLink
from sim_autopilot.netem import LOOPBACK, DirectionRules, Impairments, NetemConfig, Relay
from studies.cluster import Engine
from tandem_cli.procs import free_port

LOSSES = (0.0, 0.05, 0.10, 0.20, 0.30)
JITTERS_MS = (0.0, 20.0, 50.0, 100.0)
DUP_REORDER = (False, True)
DUP_P, REORDER_P = 0.05, 0.05  # per datagram when duplication+reordering is on
MISSIONS = (
    ("scenarios/paper-stationary.toml", "thetaL-90"),
    ("scenarios/paper-maneuvering.toml", "M1"),
)
FAST_CELLS = ((0.0, 0.0, False), (0.10, 50.0, True))
LOCKSTEP_TIMEOUT_S = 0.05
# the demo's capable vehicles (tandem_cli/cmd_demo.py): 25 m/s^2 + 0.2 x 25 m/s of drag
# needs the 75 deg tilt's 36.6 m/s^2, planned whole (envelope_margin 1)
VEHICLE_PARAMS = {
    "MPC_TILTMAX_AIR": 75.0,
    "MPC_XY_VEL_MAX": 25.0,
    "MPC_ACC_HOR_MAX": 25.0,
    "SIM_KDV": 0.2,
}
OUTCOMES = ("delivered", "held", "failed")


@dataclass(frozen=True)
class Cell:
    loss: float
    jitter_ms: float
    dup_reorder: bool

    def impairments(self) -> Impairments:
        return Impairments(
            loss=self.loss,
            jitter_ms=self.jitter_ms,
            duplicate=DUP_P if self.dup_reorder else 0.0,
            reorder=REORDER_P if self.dup_reorder else 0.0,
        )

    @property
    def label(self) -> str:
        return f"loss {self.loss:.0%} jitter {self.jitter_ms:g} ms dup/reorder " + (
            "on" if self.dup_reorder else "off"
        )


def grid(
    fast: bool = False,
    losses: tuple[float, ...] = LOSSES,
    jitters_ms: tuple[float, ...] = JITTERS_MS,
    dup_reorder: tuple[bool, ...] = DUP_REORDER,
) -> list[Cell]:
    """The cells flown: the fast pair, or every combination of the given axes (default:
    the full grid), dup+reorder outermost, then loss, then jitter."""
    if fast:
        return [Cell(*c) for c in FAST_CELLS]
    return [Cell(lo, j, d) for d in dup_reorder for lo in losses for j in jitters_ms]


def vehicle_end(emu: Any, i: int) -> tuple[bool, str]:
    """Is vehicle i safe after the run (landed, in Hold, or braking on a zero-velocity
    setpoint)? And what it is doing, in words."""
    tr = emu.truth(i)
    if not tr.armed and tr.on_ground:
        return True, "landed, disarmed"
    if tuple(tr.mode) == HOLD:
        return True, "AUTO.LOITER (Hold)"
    sp = emu.last_setpoint(i)
    if tuple(tr.mode) == (6, 0) and sp is not None:
        zero = (
            sp.pos == (None, None, None)
            and all(v == 0.0 for v in sp.vel)
            and sp.acc == (None, None, None)
        )
        if zero:
            return True, "OFFBOARD on a zero-velocity setpoint"
        return False, f"OFFBOARD on a moving setpoint {sp}"
    return False, f"mode {tr.mode}, armed {tr.armed}, on ground {tr.on_ground}"


@dataclass(frozen=True)
class Flight:
    """How each mission of the sweep is flown: the law (None: the scenario's), where the
    position loop closes (MissionConfig.position_loop) and, over a moving platform, the
    range at which the terminal tracking takes over (None: the scenario's landing radius)."""

    law: str | None = None
    position_loop: str = "autopilot"
    position_kp: float = 0.95
    keeper: str = "auto"
    timesync_period_s: float = 0.5
    timesync_window: int = 16
    terminal_ki: float = 0.0
    r_terminal_moving_m: float | None = None


# what the sweep flies unless told otherwise: the configuration for a radio link whose delay
# varies (docs/reliability.md): the smooth law (the paper law's bang-bang commands, acted on
# 0-200 ms late, swing the pair by up to 0.8 m/s across the approach), the position loop in
# the bridge (a position setpoint acting late is v x delay off: 1 m at 20 m/s and 50 ms),
# TIMESYNC ten times a second fitted over 16 s (each vehicle's clock offset is off by half
# the difference of an exchange's two delays: with 16 answers 1-7 ms, which two vehicles
# at 20 m/s read as 2-14 cm of relative position), and terminal tracking from 0.5 m over a
# moving platform (the smooth law's closing speed inside its range layer is beta1 a r: it
# stalls at 0.1-0.4 m on predicted states) with integral action (at 100 ms each way U sat
# 0.14 m across the track for 45 s under the PD law alone)
RADIO = Flight(
    law="smooth",
    position_loop="bridge",
    timesync_period_s=0.1,
    timesync_window=160,
    terminal_ki=0.3,
    r_terminal_moving_m=0.5,
)
PAPER = Flight()  # the scenario's law, PX4's position loop, the scenario's landing radius
FLIGHTS = {"radio": RADIO, "paper": PAPER}


def run_one(
    scenario: str, case_name: str, cell: Cell, seed: int, out: Path, flight: Flight = RADIO
) -> dict[str, Any]:
    """One mission through two relays on the sim clock; the result row."""
    from bridge.platform import PlatformFeed, SimClock
    from bridge.service import Mission, MissionConfig
    from guidance.scenarios import load_scenario
    from mavwire.zenoh_session import open_session
    from sim_autopilot import Emulator, EmulatorConfig, VehicleConfig
    from sim_autopilot.deck import Deck
    from sim_autopilot.deck_feed import subscribe_deck
    from sim_autopilot.platform_sim import PlatformPublisher, Profile
    from sim_autopilot.scenario import config_from_case

    case = load_scenario(scenario).case(case_name)
    if flight.law is not None:
        case = case.with_law(flight.law)
    out.mkdir(parents=True, exist_ok=True)
    holder: dict[str, Any] = {}

    def sim_clock() -> float:
        emu = holder.get("emu")
        return 0.0 if emu is None else emu.t_us * 1e-6

    ground = [free_port(), free_port()]
    vehicle_ports = [free_port(), free_port()]
    rules = DirectionRules(cell.impairments())
    relays = [
        Relay(
            (LOOPBACK, 0),
            (LOOPBACK, vehicle_ports[i]),
            NetemConfig(up=rules, down=rules, seed=seed * 1000 + i),
            ground=(LOOPBACK, ground[i]),
            clock=sim_clock,
        )
        for i in range(2)
    ]
    links = (
        AutopilotLink(f"udpin:127.0.0.1:{ground[0]}", "A"),
        AutopilotLink(f"udpin:127.0.0.1:{ground[1]}", "B"),
    )
    base = EmulatorConfig(
        vehicles=tuple(
            VehicleConfig(
                response="px4",
                params=VEHICLE_PARAMS,
                bind_port=vehicle_ports[i],
                target_port=relays[i].upstream_bind_addr[1],
                start_ned=(0.0, case.link.L * i, 0.0),
            )
            for i in range(2)
        ),
        coupling="rigid",
        lockstep=True,
        lockstep_timeout_s=LOCKSTEP_TIMEOUT_S,
    )
    emu_cfg = config_from_case(case, base, altitude_m=10.0)
    deck = Deck()  # the platform's deck carries a vehicle standing on it
    emu = Emulator(emu_cfg, deck=deck)
    holder["emu"] = emu
    zp = free_port(socket.SOCK_STREAM)
    bridge_s = open_session([f"tcp/127.0.0.1:{zp}"], [])
    pub_s = open_session([], [f"tcp/127.0.0.1:{zp}"])
    _pub = PlatformPublisher(pub_s, Profile.from_case(case), "tandem/platform/state", 50.0,
                             "tandem/clock")  # fmt: skip
    _deck_sub = subscribe_deck(pub_s, deck, emu_cfg.origin, sim_clock)
    feed = PlatformFeed(bridge_s)
    cfg = MissionConfig(
        case=case, lockstep=True, end="land", altitude_m=5.0, envelope_margin=1.0,
        position_loop=flight.position_loop,
        position_kp=flight.position_kp,
        keeper=flight.keeper,
        timesync_period_s=flight.timesync_period_s,
        timesync_window=flight.timesync_window,
        terminal_ki=flight.terminal_ki,
        r_terminal_m=flight.r_terminal_moving_m if case.kind == "maneuvering" else None,
    )  # fmt: skip
    t0 = time.monotonic()
    try:
        for r in relays:
            r.start()
        emu.start()
        oc = Mission(cfg, *links, feed, out, None, SimClock(bridge_s), log=lambda s: None).run()
        wall = time.monotonic() - t0
        ends = [vehicle_end(emu, i) for i in range(2)]
        counters = [r.counters() for r in relays]
        stalls = emu.stats(0)["stalls"]
        sim_s = emu.time_ms / 1000.0
    finally:
        emu.stop()
        for r in relays:
            r.stop()
        feed.close()
        pub_s.close()
        bridge_s.close()
        for link in links:
            link.close()
    s = oc.summary
    safe = all(ok for ok, _ in ends)
    landed = oc.state == "DONE" and all(w == "landed, disarmed" for _, w in ends)
    if safe and landed and s.get("soft") and not s.get("hard_landing"):
        result = (
            "delivered"  # softly; `spec` says whether inside the tolerances of docs/simulation.md
        )
    elif safe and oc.state in ("HOLD", "ABORTED") and s.get("safety"):
        result = "held"
    else:
        result = "failed"
    return {
        **asdict(cell),
        "case": case_name,
        "seed": seed,
        "flight": asdict(flight),
        "result": result,
        "reason": oc.reason,
        "final_state": oc.state,
        "spec": bool(oc.delivered),
        "vehicles_after": [w for _, w in ends],
        "t_land_s": s.get("t_land_s"),
        "r_final_m": s.get("r_final_m"),
        "v_rel_final_mps": s.get("v_rel_final_mps"),
        "landing_angle_error_deg": s.get("landing_angle_error_deg"),
        "link_error_deg": s.get("link_error_deg"),
        "touchdown_range_m": (s.get("terminal") or {}).get("touchdown_range_m"),
        "touchdown_v_rel_mps": (s.get("touchdown") or {}).get("v_rel_mps"),
        "hard_landing": bool(s.get("hard_landing")),
        "go_arounds": s.get("go_arounds", 0),
        "attempts": len(((s.get("terminal") or {}).get("gate") or {}).get("attempts", [])),
        "one_way_latency_s": {
            k: (s.get("latency") or {}).get(k, {}).get("one_way_s") for k in ("A", "B")
        },
        "wall_s": round(wall, 2),
        "sim_s": sim_s,
        "emulator_stalls": stalls,
        "relay_lost": [c["up"]["lost_bernoulli"] + c["down"]["lost_bernoulli"] for c in counters],
        "relay_sent": [c["up"]["sent"] + c["down"]["sent"] for c in counters],
    }


PORT_TRIES = 3  # a free port taken by a parallel job between `free_port` and the bind


def _job(args: tuple[str, str, Cell, int, str, Flight]) -> dict[str, Any]:
    scenario, case_name, cell, seed, out, flight = args
    for attempt in range(1, PORT_TRIES + 1):
        try:
            row = run_one(scenario, case_name, cell, seed, Path(out), flight)
            return {**row, "port_retries": attempt - 1} if attempt > 1 else row
        except OSError as exc:
            # the ports are bound before anything flies: the mission is flown again from
            # scratch, same seed (a sweep measured one such collision in 41 runs)
            if exc.errno != errno.EADDRINUSE or attempt == PORT_TRIES:
                return _failed(cell, case_name, seed, exc)
            shutil.rmtree(out, ignore_errors=True)
        except Exception as exc:  # one broken cell must not lose the others
            return _failed(cell, case_name, seed, exc)
    raise AssertionError("unreachable")


def _failed(cell: Cell, case_name: str, seed: int, exc: Exception) -> dict[str, Any]:
    return {**asdict(cell), "case": case_name, "seed": seed, "result": "failed",
            "reason": f"sweep: {type(exc).__name__}: {exc}"}  # fmt: skip


def run_sweep(
    cells: Iterable[Cell],
    out: Path,
    seed: int = 1,
    jobs: int = 2,
    missions: tuple[tuple[str, str], ...] = MISSIONS,
    progress: Callable[[dict[str, Any]], None] | None = None,
    scheduler: str | None = None,
    seeds: Iterable[int] | None = None,
    flight: Flight | None = None,
) -> list[dict[str, Any]]:
    """Every mission in every cell with every seed (`seeds`, default just `seed`), `jobs`
    at once (`studies.cluster.Engine`: local processes, a Dask LocalCluster, or the Dask
    cluster at `scheduler`); rows in grid order, seeds innermost. On a remote cluster each
    mission runs, and writes its run directory, on its worker.
    """
    seed_list = [seed] if seeds is None else list(seeds)
    flight = RADIO if flight is None else flight
    work = []
    for k, cell in enumerate(cells):
        for scenario, case_name in missions:
            for sd in seed_list:
                d = out / "runs" / f"{k:02d}_{case_name}_s{sd}"
                work.append((scenario, case_name, cell, sd, str(d), flight))
    if not work:
        return []
    workers = min(jobs, len(work))
    with Engine(workers, scheduler, spawn=True) as engine:
        return engine.map(_job, work, done=(lambda _i, row: progress(row)) if progress else None)


# -- reports ---------------------------------------------------------------------------


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a proportion k / n; (0, 1) if n = 0.
    Unlike the normal approximation it stays inside [0, 1] and is honest at k = 0 or n."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"k: must be in [0, n = {n}] (got {k})")
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (cell, mission) over its seeds: runs, delivered (rate and Wilson 95 %), held,
    failed, hard landings, the worst touchdown speed, go-arounds. Grid order kept."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        key = (r["loss"], r["jitter_ms"], r["dup_reorder"], r["case"])
        groups.setdefault(key, []).append(r)
    out = []
    for (loss, jitter, dr, case), rs in groups.items():
        n = len(rs)
        k = sum(r["result"] == "delivered" for r in rs)
        lo, hi = wilson(k, n)
        tds = [r["touchdown_v_rel_mps"] for r in rs if r.get("touchdown_v_rel_mps") is not None]
        out.append(
            {
                "loss": loss,
                "jitter_ms": jitter,
                "dup_reorder": dr,
                "case": case,
                "runs": n,
                "seeds": sorted(r["seed"] for r in rs),
                "delivered": k,
                "spec": sum(bool(r.get("spec")) for r in rs),
                "held": sum(r["result"] == "held" for r in rs),
                "failed": sum(r["result"] == "failed" for r in rs),
                "hard_landings": sum(bool(r.get("hard_landing")) for r in rs),
                "rate": k / n,
                "ci95": (lo, hi),
                "worst_touchdown_mps": max(tds) if tds else None,
                "go_arounds": sum(int(r.get("go_arounds") or 0) for r in rs),
                "reasons": sorted(
                    {str(r.get("reason", ""))[:60] for r in rs if r["result"] != "delivered"}
                ),
            }
        )
    return out


def markdown_cells(agg: list[dict[str, Any]]) -> str:
    """The multi-seed table: one line per cell and mission."""
    head = (
        "| loss | jitter [ms] | dup+reorder | case | runs | delivered | rate [95 % CI] | "
        "in tolerance | held | hard | worst touchdown [m/s] | go-arounds | not delivered: why |\n"
        "|---:|---:|:---:|:---|---:|---:|:---|---:|---:|---:|---:|---:|:---|\n"
    )
    lines = []
    for a in agg:
        lo, hi = a["ci95"]
        why = "; ".join(a["reasons"])[:90].replace("|", "/")
        lines.append(
            f"| {a['loss']:.0%} | {a['jitter_ms']:g} | {'on' if a['dup_reorder'] else 'off'} "
            f"| {a['case']} | {a['runs']} | {a['delivered']} "
            f"| {a['rate']:.0%} [{lo:.0%}, {hi:.0%}] | {a['spec']} | {a['held']} "
            f"| {a['hard_landings']} | {_f(a['worst_touchdown_mps'], '.3f')} "
            f"| {a['go_arounds']} | {why} |"
        )
    runs = sum(a["runs"] for a in agg)
    hard = sum(a["hard_landings"] for a in agg)
    dlv = sum(a["delivered"] for a in agg)
    foot = f"\n\n{len(agg)} cells x missions, {runs} runs: delivered {dlv}, hard landings {hard}\n"
    return head + "\n".join(lines) + foot


def _f(x: Any, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def markdown(rows: list[dict[str, Any]]) -> str:
    """One line per cell and mission: outcome, landing errors, time to land."""
    head = (
        "| loss | jitter [ms] | dup+reorder | case | seed | result | in tolerance | t_land [s] | "
        "r [m] | v_rel [m/s] | angle err [deg] | link err [deg] | touchdown [m] | go-arounds | "
        "wall [s] | reason |\n"
        "|---:|---:|:---:|:---|---:|:---|:---:|---:|---:|---:|---:|---:|---:|---:|---:|:---|\n"
    )
    lines = []
    for r in rows:
        reason = "" if r["result"] == "delivered" else str(r.get("reason", ""))[:70]
        lines.append(
            f"| {r['loss']:.0%} | {r['jitter_ms']:g} | {'on' if r['dup_reorder'] else 'off'} "
            f"| {r['case']} | {r.get('seed', '-')} | {r['result']} "
            f"| {'yes' if r.get('spec') else 'no'} "
            f"| {_f(r.get('t_land_s'), '.2f')} "
            f"| {_f(r.get('r_final_m'), '.3f')} | {_f(r.get('v_rel_final_mps'), '.3f')} "
            f"| {_f(r.get('landing_angle_error_deg'), '.2f')} "
            f"| {_f(r.get('link_error_deg'), '.2f')} | {_f(r.get('touchdown_range_m'), '.3f')} "
            f"| {r.get('go_arounds', '-')} "
            f"| {_f(r.get('wall_s'), '.1f')} | {reason.replace('|', '/')} |"
        )
    counts = {o: sum(r["result"] == o for r in rows) for o in OUTCOMES}
    foot = "\n\n" + ", ".join(f"{k}: {v}" for k, v in counts.items()) + f" of {len(rows)} runs\n"
    return head + "\n".join(lines) + foot


def heatmap(rows: list[dict[str, Any]], path: Path) -> Path:
    """A panel per (mission, dup/reorder): loss x jitter, colour = delivery rate over the
    seeds, text = delivered/runs, go-arounds (G) and hard landings (H, red frame)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    agg = aggregate(rows)
    cases = sorted({a["case"] for a in agg}, key=lambda c: (c != "thetaL-90", c))
    drs = sorted({a["dup_reorder"] for a in agg})
    losses = sorted({a["loss"] for a in agg})
    jitters = sorted({a["jitter_ms"] for a in agg})
    fig, axes = plt.subplots(len(cases), len(drs), figsize=(4.2 * len(drs), 3.4 * len(cases)),
                             squeeze=False)  # fmt: skip
    for ci, case in enumerate(cases):
        for di, dr in enumerate(drs):
            ax = axes[ci][di]
            z = np.full((len(losses), len(jitters)), np.nan)
            for a in agg:
                if a["case"] != case or a["dup_reorder"] != dr:
                    continue
                i, j = losses.index(a["loss"]), jitters.index(a["jitter_ms"])
                z[i, j] = a["rate"]
                text = f"{a['delivered']}/{a['runs']}"
                if a["go_arounds"]:
                    text += f"\nG{a['go_arounds']}"
                if a["hard_landings"]:
                    text += f" H{a['hard_landings']}"
                    ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                               edgecolor="red", linewidth=2))  # fmt: skip
                ax.text(j, i, text, ha="center", va="center", fontsize=8)
            ax.imshow(z, cmap="RdYlGn", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
            ax.set_xticks(range(len(jitters)), [f"{j:g}" for j in jitters])
            ax.set_yticks(range(len(losses)), [f"{lo:.0%}" for lo in losses])
            ax.set_xlabel("jitter [ms] (each way, sim time)")
            ax.set_ylabel("loss (each way)")
            ax.set_title(f"{case}, dup+reorder {'on' if dr else 'off'}", fontsize=10)
    fig.suptitle("delivered softly / runs (colour: rate); G go-arounds, H hard landings")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_reports(rows: list[dict[str, Any]], out: Path, meta: dict[str, Any]) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out / "sweep.json",
        "md": out / "sweep.md",
        "cells": out / "cells.md",
        "png": out / "sweep.png",
    }
    agg = aggregate(rows)
    paths["json"].write_text(
        json.dumps({"meta": meta, "cells": agg, "rows": rows}, indent=1, default=str)
    )
    paths["md"].write_text(markdown(rows))
    paths["cells"].write_text(markdown_cells(agg))
    heatmap(rows, paths["png"])
    return paths
