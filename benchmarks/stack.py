"""Whole-stack figures: lockstep speed, real-time latency, PX4 SIH's own speed.

* lockstep: `tandem demo` (emulator + platform + bridge, two vehicles, 100 Hz, recording
  on), each mission: mission (sim) time over the wall time of the flight loop (from
  summary.json `timing.loop`) and over the whole command's wall time (process start-ups
  included), with the per-stage cycle timers;
* real time: `tandem pil --realtime --law smooth`: telemetry-to-setpoint latency and cycle
  jitter percentiles (summary.json `timing`);
* ceiling: the emulator in its own process, in lockstep, answered by the thinnest client
  (both positions of a step parsed, two fixed setpoints sent): no bridge can make the
  whole stack faster than this round trip over MAVLink;
* PX4 SIH: two PX4 SITL instances (6 and 7: other work on this machine uses the low ones)
  at rest at increasing `--speed-factor`: sim seconds per wall second from their ground
  truth; the best stable factor is the highest whose measured speed is within 10 % of it.
  Skipped, saying so, where no PX4 build is named (TANDEM_PX4_SITL; `make bench` sets it
  to the shared build beside the repository where there is one).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]
TANDEM = [sys.executable, "-m", "tandem_cli.cli"]
CEILING_STEPS = 3000  # 30 s of mission time
PX4_INSTANCES = (6, 7)
PX4_FACTORS = (4.0, 8.0, 12.0, 16.0)
PX4_MEASURE_S = 4.0  # wall seconds per factor, after ready
STABLE = 0.9  # measured / requested speed to call a factor stable


def _run(
    argv: list[str], timeout: float, cwd: Path = ROOT, env: dict[str, str] | None = None
) -> tuple[int, float, str]:
    t0 = time.monotonic()
    p = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    return p.returncode, time.monotonic() - t0, p.stdout[-2000:] + p.stderr[-2000:]


def _summary(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def _ms(stats: dict[str, Any] | None) -> dict[str, float] | None:
    if not stats:
        return None
    return {k: v * 1e3 for k, v in stats.items() if k in ("mean", "p50", "p99", "max")}


def lockstep(
    moving: bool = True,
    tandem: list[str] = TANDEM,
    cwd: Path = ROOT,
    env: dict[str, str] | None = None,
) -> dict[str, Any]:
    """`tandem demo [--moving]` in lockstep (recording on): speed of each mission's flight
    loop, and of the whole command (mission clock at the end over the command's wall)."""
    with tempfile.TemporaryDirectory(prefix="tandem-bench-") as tmp:
        argv = [*tandem, "demo", "--out", str(Path(tmp) / "demo")]
        argv += ["--moving"] if moving else []
        code, wall, tail = _run(argv, 900, cwd, env)
        out: dict[str, Any] = {"command_wall_s": wall, "delivered": code == 0}
        if code != 0:
            out["tail"] = tail
        missions = {}
        for case in ("thetaL-90", "M1"):
            s = _summary(Path(tmp) / "demo" / case / "summary.json")
            if not s:
                continue
            t = s.get("timing", {})
            loop = t.get("loop", {})
            events = s.get("events") or [{}]
            missions[case] = {
                "mission_clock_s": events[-1].get("t_s"),
                "delivered": s.get("delivered"),
                "loop": loop,
                "stages_ms": {k: _ms(v) for k, v in t.get("stages", {}).items()},
                "compute_ms": _ms(t.get("compute_s")),
            }
        out["missions"] = missions
        sim = sum(m["loop"].get("sim_s", 0.0) for m in missions.values())
        loop_wall = sum(m["loop"].get("wall_s", 0.0) for m in missions.values())
        clock = sum(m["mission_clock_s"] or 0.0 for m in missions.values())
        out["sim_s"] = sim
        out["loop_speed_x"] = sim / loop_wall if loop_wall > 0 else None
        out["mission_clock_s"] = clock
        out["command_speed_x"] = clock / wall if clock > 0 else None
        return out


def realtime(
    tandem: list[str] = TANDEM,
    cwd: Path = ROOT,
    env: dict[str, str] | None = None,
    extra: tuple[str, ...] = (),
) -> dict[str, Any]:
    """`tandem pil --realtime --law smooth`: latency and jitter percentiles (ms)."""
    with tempfile.TemporaryDirectory(prefix="tandem-bench-") as tmp:
        argv = [*tandem, "pil", *extra, "--realtime", "--law", "smooth", "--no-figure", "--no-rrd",
                "--out", str(Path(tmp) / "pil"),
                "--vehicle-param", "MPC_TILTMAX_AIR=70",
                "--vehicle-param", "COM_OF_LOSS_T=5"]  # fmt: skip
        _code, wall, tail = _run(argv, 600, cwd, env)
        s = _summary(Path(tmp) / "pil" / "summary.json")
        t = s.get("timing", {})
        out = {
            "wall_s": wall,
            "delivered": s.get("delivered"),
            "reason": s.get("reason"),
            "telemetry_to_setpoint_ms": _ms(t.get("latency_s")),
            "cycle_jitter_ms": _ms(t.get("jitter_s")),
            "start_delay_ms": _ms(t.get("start_delay_s")),
            "compute_ms": _ms(t.get("compute_s")),
            "trigger": t.get("trigger"),
        }
        if not t:
            out["tail"] = tail
        return out


def ceiling(steps: int = CEILING_STEPS) -> dict[str, Any]:
    """Mission time over wall time of the emulator's own process (lockstep, two airborne
    vehicles, the stationary scenario's) answered by `sim_autopilot.bench.Peer`: every
    step's two LOCAL_POSITION_NED parsed, a hover setpoint sent to each vehicle. The streams
    the bridge turns off in lockstep (`--streams minimal`) are turned off here too."""
    from bridge.links import UNUSED_STREAMS
    from sim_autopilot.bench import Peer
    from tandem_cli.procs import start_emulator

    peer = Peer()
    peer.sock.settimeout(2.0)
    emu = start_emulator(
        "scenarios/paper-stationary.toml", "thetaL-90", (peer.port, peer.port), airborne=True
    )
    vel_only = 0b0000110111000111  # velocity (zero: hover) only
    try:
        ports: dict[int, int] = {}  # sysid -> the vehicle's port, from its first position
        last: dict[int, int] = {}
        t0 = tb0 = None
        for k in range(steps + 2):
            got: dict[int, int] = {}
            while len(got) < 2:
                data, addr = peer.sock.recvfrom(65535)
                for m in peer.parser.parse_buffer(data) or []:
                    sysid = m.get_srcSystem()
                    if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms > last.get(
                        sysid, -1
                    ):
                        got[sysid], ports[sysid] = m.time_boot_ms, addr[1]
            last.update(got)
            if k == 1:  # the streams are off from here: the measurement starts
                t0, tb0 = time.monotonic(), max(got.values())
            for sysid, t_ms in got.items():
                peer.dest = ("127.0.0.1", ports[sysid])
                if k == 0:
                    for mid in UNUSED_STREAMS:
                        peer.mav.command_long_send(
                            sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, -1,
                            0, 0, 0, 0, 0,
                        )  # fmt: skip
                peer.mav.set_position_target_local_ned_send(
                    t_ms, sysid, 1, 1, vel_only, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
                )
        assert t0 is not None and tb0 is not None
        wall = time.monotonic() - t0
        sim_s = (max(last.values()) - tb0) * 1e-3
        return {"steps": steps, "sim_s": sim_s, "wall_s": wall, "speed_x": sim_s / wall}
    except OSError as e:  # a timeout: the emulator stopped answering
        return {"error": f"no position within 2 s ({e})"}
    finally:
        emu.stop()
        peer.sock.close()


def px4_root() -> Path | None:
    env = os.environ.get("TANDEM_PX4_SITL")
    if not env:
        return None
    p = Path(env)
    return p if (p / "px4-sitl").exists() else None


def px4_sih_speed() -> dict[str, Any]:
    """Sim seconds per wall second of two PX4 SIH instances at rest, per speed factor."""
    root = px4_root()
    if root is None:
        return {"skipped": "no PX4 SITL build (set TANDEM_PX4_SITL to one)"}
    from sim_autopilot.geo import DEFAULT_ORIGIN
    from sim_autopilot.px4_sitl import Px4Sitl, place_formation

    homes = place_formation(DEFAULT_ORIGIN, [(0.0, 0.0), (0.0, 2.0)])
    rows: dict[str, Any] = {}
    best = None
    for f in PX4_FACTORS:
        with tempfile.TemporaryDirectory(prefix="tandem-px4-") as tmp:
            try:
                with Px4Sitl(root, homes, instances=PX4_INSTANCES, speed_factor=f,
                             run_root=tmp) as sitl:  # fmt: skip
                    sitl.wait_ready(timeout_s=90.0)
                    a0 = [sitl.truth.latest(i) for i in range(2)]
                    w0 = time.monotonic()
                    time.sleep(PX4_MEASURE_S)
                    a1 = [sitl.truth.latest(i) for i in range(2)]
                    w1 = time.monotonic()
            except (TimeoutError, RuntimeError, OSError) as exc:
                rows[str(f)] = {"error": str(exc)[:300]}
                break
        speeds = [(b.t_s - a.t_s) / (w1 - w0) for a, b in zip(a0, a1, strict=True)]
        speed = min(speeds)
        stable = speed >= STABLE * f
        rows[str(f)] = {"speed_x": speed, "per_instance": speeds, "stable": stable}
        if stable:
            best = {"factor": f, "speed_x": speed}
        else:
            break  # a higher factor will not keep up either
    return {"instances": list(PX4_INSTANCES), "factors": rows, "best_stable": best}


def bench(px4: bool = True, moving: bool = True) -> dict[str, Any]:
    """Every section, one after another in this run."""
    out: dict[str, Any] = {"lockstep": lockstep(moving), "ceiling": ceiling()}
    out["realtime"] = realtime()
    out["px4_sih"] = px4_sih_speed() if px4 else {"skipped": "--no-px4"}
    return out


def table(r: dict[str, Any]) -> list[str]:
    lines = []
    ls = r["lockstep"]
    for case, m in ls["missions"].items():
        loop = m["loop"]
        lines.append(
            f"lockstep {case:9s}: {loop.get('sim_s', 0):5.1f} s mission in "
            f"{loop.get('wall_s', 0):5.1f} s of flight loop = {loop.get('speed_x', 0):5.1f}x "
            f"real time ({'delivered' if m['delivered'] else 'NOT delivered'})"
        )
        stages = " ".join(
            f"{k} {v['mean']:.3f}" for k, v in (m.get("stages_ms") or {}).items() if v
        )
        if stages:
            lines.append(f"  per-cycle stages, mean ms: {stages}")
    if ls.get("loop_speed_x"):
        lines.append(
            f"lockstep, all missions: flight loops {ls['loop_speed_x']:.1f}x real time; whole "
            f"command {ls['mission_clock_s']:.1f} s of mission clock in "
            f"{ls['command_wall_s']:.1f} s wall = {ls['command_speed_x']:.1f}x"
        )
    cl = r.get("ceiling") or {}
    if "speed_x" in cl:
        share = f" (the stack's flight loops: {ls['loop_speed_x'] / cl['speed_x']:.0%} of it)"
        lines.append(
            f"lockstep ceiling, the emulator's own process and a client that only answers: "
            f"{cl['speed_x']:.1f}x real time" + (share if ls.get("loop_speed_x") else "")
        )
    elif cl:
        lines.append(f"lockstep ceiling: {cl.get('error')}")
    rt = r["realtime"]
    lat, jit = rt.get("telemetry_to_setpoint_ms"), rt.get("cycle_jitter_ms")
    if lat and jit:
        lines.append(
            f"real time (pil --realtime --law smooth): telemetry->setpoint p50 {lat['p50']:.2f}"
            f" p99 {lat['p99']:.2f} max {lat['max']:.2f} ms; jitter p50 {jit['p50']:.2f} p99 "
            f"{jit['p99']:.2f} ms ({rt.get('trigger') or 'tick'})"
        )
        sd = rt.get("start_delay_ms")
        if sd:  # event-driven: the jitter is the samples' arrival's, this the bridge's part
            lines.append(
                f"  cycle start after the sample completing the pair: p50 {sd['p50']:.3f} p99 "
                f"{sd['p99']:.3f} ms (the rest of the jitter is the vehicles' timing)"
            )
    else:
        lines.append(f"real time: no timing ({rt.get('reason')})")
    px = r["px4_sih"]
    if "skipped" in px:
        lines.append(f"PX4 SIH: skipped: {px['skipped']}")
    else:
        for f, row in px["factors"].items():
            if "error" in row:
                lines.append(f"PX4 SIH --speed-factor {f}: {row['error']}")
            else:
                lines.append(
                    f"PX4 SIH --speed-factor {f}: {row['speed_x']:.1f}x "
                    f"({'stable' if row['stable'] else 'NOT stable'})"
                )
        b = px.get("best_stable")
        if b and ls.get("loop_speed_x"):
            lines.append(
                f"target lockstep >= 30x and >= 3x PX4's best stable ({b['speed_x']:.1f}x at "
                f"factor {b['factor']:g}): {ls['loop_speed_x']:.1f}x = "
                f"{ls['loop_speed_x'] / b['speed_x']:.2f}x PX4"
            )
    return lines


if __name__ == "__main__":
    res = bench(px4="--no-px4" not in sys.argv, moving="--stationary" not in sys.argv)
    print("\n".join(table(res)))
    print(json.dumps(res, indent=1, default=str)[:4000])
