"""Fly a scenario case against two real PX4 SIH vehicles and judge it on SIH's ground truth.

`place_case` puts the two vehicles where the case's UAVs start, on coordinates SIH can
represent (float32 latitude steps are ~0.42 m: B's latitude is chosen so that |A-B| is L
within a few centimetres). `fly_case` runs `tandem fly`'s mission in-process against them
with the platform publisher as a subprocess, records the truth of both vehicles and the
platform's published state, and `judge` computes, from ground truth only:

- link_rms_m / link_worst_m: | |A-B| - L | from engagement to touchdown,
- touchdown_range_m, touchdown_speed_mps: U against the platform at the touchdown event,
- true_contact_A_s / _B_s, range_at_first_contact_m: each vehicle's first true contact with
  the ground and U's range at the first of them; first_down_travel_m / _rise_m: how far
  the first vehicle down truly moved over the ground and rose off it until the touchdown;
  range_at_true_touchdown_m / speed_at_true_touchdown_mps: U against the platform when the
  second of them truly touched (the mission judges its touchdown at the deck's altitude
  as the GNSS altitudes put it),
- link_angle_err_deg at touchdown, approach_angle_err_deg (stationary: the direction of the
  true track of U while the range runs 3..0.15 m, guidance.gate.ApproachWindow, with
  approach_los_err_deg the true mean LOS while it passes 1.5..0.5 m; maneuvering: U's
  velocity relative to the platform's heading over the last second before the gate
  cleared the descent, and approach_rel_speed_mps |v_U - v_P| there; the same at the
  guidance's terminal radius as *_at_terminal_*).
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bridge.platform import DEFAULT_KEY, decode
from guidance import geodesy
from guidance.allocation import uav_positions
from guidance.gate import ApproachWindow
from guidance.scenarios import load_scenario
from mavwire.zenoh_session import open_session
from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.px4_sitl import Px4Sitl, float32, place_home
from sim_autopilot.truth_time import dejitter
from tandem_cli.procs import start_platform
from tandem_cli.px4_demo import PX4_APPROACH_DEG, PX4_GATE_DEG


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def place_case(case: Any) -> list[tuple[float, float]]:
    """(north, east) offsets of A and B about DEFAULT_ORIGIN that SIH represents exactly,
    |A-B| within ~2 cm of L."""
    ini = case.initial
    pa, pb = uav_positions(ini.p_u, ini.xi, case.link.L, case.link.sigma)
    ha = place_home(DEFAULT_ORIGIN, float(pa[0]), float(pa[1]))
    best: tuple[float, tuple[float, float]] | None = None
    L = case.link.L
    for dn in np.arange(-0.9, 0.91, 0.05):
        hb0 = place_home(DEFAULT_ORIGIN, float(pb[0] + dn), float(pb[1]))
        d_n = hb0.ned[0] - ha.ned[0]
        if abs(d_n) >= L:
            continue
        for sign in (1.0, -1.0):
            hb = place_home(
                DEFAULT_ORIGIN, hb0.ned[0], ha.ned[1] + sign * math.sqrt(L * L - d_n * d_n)
            )
            err = abs(math.hypot(hb.ned[0] - ha.ned[0], hb.ned[1] - ha.ned[1]) - L)
            score = 10.0 * err + math.hypot(hb.ned[0] - pb[0], hb.ned[1] - pb[1])
            if best is None or score < best[0]:
                best = (score, (hb.ned[0], hb.ned[1]))
    assert best is not None
    return [(ha.ned[0], ha.ned[1]), best[1]]


_ = float32  # the placement relies on px4_sitl's float32 rounding


class PlatformRecorder:
    """Every platform state the publisher sends, in the truth frame, on local monotonic time."""

    def __init__(self, port: int) -> None:
        self.rows: list[tuple[float, float, float, float, float]] = []
        self._lock = threading.Lock()
        self._off = time.time() - time.monotonic()
        self.session = open_session([f"tcp/127.0.0.1:{port}"], [])
        self.sub = self.session.declare_subscriber(DEFAULT_KEY, self._cb)

    def _cb(self, sample: Any) -> None:
        try:
            st = decode(sample.payload.to_bytes())
        except Exception:
            return
        n, e = geodesy.project(
            DEFAULT_ORIGIN.lat_deg, DEFAULT_ORIGIN.lon_deg, st.origin.lat_deg, st.origin.lon_deg
        )
        with self._lock:
            self.rows.append(
                (
                    st.stamp_us * 1e-6 - self._off,
                    n + float(st.pos_ned[0]),
                    e + float(st.pos_ned[1]),
                    float(st.vel_ned[0]),
                    float(st.vel_ned[1]),
                )
            )

    def close(self) -> None:
        self.session.close()


@dataclass
class Flight:
    outcome: Any
    truth: list[tuple[int, Any]]
    platform: np.ndarray
    case: Any
    wall_s: float


@dataclass
class Outcome:
    """What `tandem fly` left in its output directory."""

    state: str
    reason: str
    summary: dict[str, Any]
    returncode: int


# the gate's tolerances for real vehicles (issue 11's targets, docs/formation.md): landing and
# link angle within 2 deg; LOS within 2 deg (at the few centimetres of the delivery range
# GNSS noise alone moves the measured line of sight by tenths of a degree)
PX4_GATE = (
    *("--gate-angle-tol", f"{PX4_GATE_DEG:g}", "--los-tol", f"{PX4_GATE_DEG:g}"),
    *("--approach-tol", f"{PX4_APPROACH_DEG:g}"),  # the approach over its last 3 m
)
# a loaded test machine stalls the bridge for up to ~1.5 s (the telemetry timeout below):
# the prediction bound follows it, so a stall ends in the telemetry hold, not a stale guess
PX4_STALL = ("--prediction-bound", "1.5")


def fly_case(
    sitl: Px4Sitl,
    scenario: str,
    case_name: str,
    out: Path,
    extra: tuple[str, ...] = (),
    during: Any = None,
    link_args: tuple[str, ...] | None = None,
) -> Flight:
    """`tandem fly` (a subprocess: the truth reader here keeps its own timing) against the
    two started vehicles, the platform publisher beside it; `during(out)` runs meanwhile.
    `link_args` replace `--a`/`--b` (e.g. `--link URL --a-sysid N --b-sysid M`)."""
    case = load_scenario(scenario).case(case_name)
    pa, pb = sitl.ports(0), sitl.ports(1)
    zp, rp = free_tcp_port(), free_tcp_port()
    argv = [
        sys.executable, "-m", "tandem_cli.cli", "fly", "--scenario", scenario, "--case",
        case_name, *(link_args or ("--a", f"udpin:127.0.0.1:{pa.offboard_target}",
        "--b", f"udpin:127.0.0.1:{pb.offboard_target}")), "--mode", "track",
        "--zenoh-listen", f"tcp/127.0.0.1:{zp}", "--out", str(out), "--no-rrd",
        "--set-failsafe-hold", "--telemetry-timeout", "1.5", "--platform-timeout", "1.5",
        *PX4_GATE, *PX4_STALL, *extra,
    ]  # fmt: skip
    rec = PlatformRecorder(rp)
    t0 = time.monotonic()
    helper = None
    log = open(out.parent / f"{out.name}.log", "w")  # noqa: SIM115
    try:
        with sitl.truth.record() as truth:
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
            try:
                helper = start_platform(
                    zp, scenario, case_name, clock=False,
                    extra=("--connect", f"tcp/127.0.0.1:{rp}", "--start-on-engage"),
                )  # fmt: skip
                if during is not None:
                    during(out)
                proc.wait(timeout=400.0)
            finally:
                if proc.poll() is None:
                    proc.terminate()
                    proc.wait(10.0)
            samples = list(truth)
    finally:
        if helper is not None:
            helper.stop()
        rec.close()
        log.close()
    summary = json.loads((out / "summary.json").read_text())
    outcome = Outcome(summary["final_state"], summary["reason"], summary, proc.returncode)
    return Flight(outcome, samples, np.asarray(rec.rows), case, time.monotonic() - t0)


def _wrap_deg(x: float) -> float:
    return (x + 180.0) % 360.0 - 180.0


def _off(U: np.ndarray, P: np.ndarray, k: int) -> tuple[float, float]:
    """U against the platform at sample k: horizontal range and relative speed."""
    return float(np.hypot(*(U[k, :2] - P[k, :2]))), float(np.hypot(*(U[k, 2:4] - P[k, 2:4])))


def judge(f: Flight) -> dict[str, float]:
    """The flight's figures on ground truth (module docstring)."""
    case, ev = f.case, f.outcome.summary["events"]

    def t_of(text: str) -> float | None:
        return next((e["t_s"] for e in ev if text in e["text"]), None)

    t_eng, t_del, t_td = t_of("-> GUIDANCE"), t_of("-> TERMINAL"), t_of("-> LAND")
    # each vehicle's samples on the local clock by PX4's stamps, not by their arrival
    # (sim_autopilot/truth_time.py: a reader stalled 0.1 s pairs A and B 0.1 s apart)
    sa, sb = (dejitter([s for i, s in f.truth if i == k]) for k in (0, 1))
    a = np.array([(s.wall_s, *s.ned[:2], *s.vel_ned[:2]) for s in sa])
    b = np.array([(s.wall_s, *s.ned[:2], *s.vel_ned[:2]) for s in sb])
    t = a[:, 0]
    bi = np.column_stack([np.interp(t, b[:, 0], b[:, k]) for k in range(1, 5)])
    A = a[:, 1:5]
    sig, L = case.link.sigma, case.link.L
    U = (1.0 - sig) * A + sig * bi
    d = A[:, :2] - bi[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    p = f.platform
    P = np.column_stack([np.interp(t, p[:, 0], p[:, k]) for k in range(1, 5)])
    out: dict[str, float] = {"wall_s": f.wall_s}
    if t_eng is None:
        return out
    t_end = t_td if t_td is not None else ev[-1]["t_s"]
    m = (t >= t_eng) & (t <= t_end)
    err = length[m] - L
    out["link_rms_m"] = float(np.sqrt(np.mean(err**2)))
    out["link_worst_m"] = float(np.max(np.abs(err)))
    out["link_worst_at_s"] = float(t[m][int(np.argmax(np.abs(err)))] - t_eng)
    if t_del is not None:
        out["t_deliver_s"] = t_del - t_eng
        r = np.hypot(*(U[:, :2] - P[:, :2]).T)
        if case.kind == "stationary":
            mm = (r > 0.5) & (r < 1.5) & (t > t_eng) & (t <= t_del)
            th = np.arctan2(P[mm, 1] - U[mm, 1], P[mm, 0] - U[mm, 0])
            ang = math.atan2(float(np.mean(np.sin(th))), float(np.mean(np.cos(th))))
            out["approach_los_err_deg"] = _wrap_deg(math.degrees(ang - case.theta_d))
            w = ApproachWindow()  # the landing angle as the bridge defines it, on the truth
            for k in np.nonzero((t > t_eng) & (t <= t_del))[0]:
                w.add(U[k, :2], P[k, :2])
            judged = w.judged(case.theta_d)
            if judged is not None:
                out["approach_angle_err_deg"] = judged[0]
        else:
            # the delivery over a moving platform is the gate's clearance (the first attempt
            # cleared to descend; with `--end hold` the mission holds there), which comes
            # after the guidance's range reached the terminal radius (t_del); both reported
            for key, t_at in (("", t_of(": descending") or t_del), ("_at_terminal", t_del)):
                mm = (t > t_at - 1.0) & (t <= t_at)
                vp = np.mean(P[mm, 2:4], axis=0)
                vu = np.mean(U[mm, 2:4], axis=0)
                out[f"approach_angle_err{key}_deg"] = _wrap_deg(
                    math.degrees(math.atan2(vu[1], vu[0]) - math.atan2(vp[1], vp[0]))
                )
                out[f"approach_rel_speed{key}_mps"] = float(np.hypot(*(vu - vp)))
    # each vehicle's true descent onto the ground (SIH's deck): the fastest over the 0.5 s
    # before its first true contact after engagement; when that was, and U's range at the
    # first of the two (U drifting while one vehicle stands on the deck: docs/formation.md)
    contacts = []
    for name, i in (("A", 0), ("B", 1)):
        ss = [smp for j, smp in f.truth if j == i]
        ground = ss[0].ned[2]  # at rest on the ground before take-off
        for k, smp in enumerate(ss):
            if smp.wall_s > t_eng and ground - smp.ned[2] < 0.03:
                before = [q.vel_ned[2] for q in ss[: k + 1] if q.wall_s >= smp.wall_s - 0.5]
                out[f"true_descent_{name}_mps"] = float(max(before))
                out[f"true_contact_{name}_s"] = smp.wall_s - t_eng
                contacts.append((smp.wall_s, i))
                break
    if contacts:
        t_first, i_first = min(contacts)
        k = int(np.argmin(np.abs(t - t_first)))
        out["range_at_first_contact_m"] = _off(U, P, k)[0]
        if len(contacts) == 2:  # both truly on the ground (the mission's touchdown is
            # judged at the deck's altitude as GNSS puts it, which can be decimetres up)
            k = int(np.argmin(np.abs(t - max(contacts)[0])))
            r, v = _off(U, P, k)
            out["range_at_true_touchdown_m"], out["speed_at_true_touchdown_mps"] = r, v
        # the first vehicle down while the other comes down (to the touchdown event): how
        # far it truly moved over the ground and rose off it (bridge.terminal.flare_refs)
        ss = [smp for j, smp in f.truth if j == i_first]
        stood = [q for q in ss if t_first <= q.wall_s <= (t_td or t_first)]
        if stood:
            xy = np.array([q.ned[:2] for q in stood])
            out["first_down_travel_m"] = float(np.max(np.hypot(*(xy - xy[0]).T)))
            out["first_down_rise_m"] = float(ss[0].ned[2] - min(q.ned[2] for q in stood))
    if t_td is not None:
        k = int(np.argmin(np.abs(t - t_td)))
        out["t_touchdown_s"] = t_td - t_eng
        out["touchdown_range_m"], out["touchdown_speed_mps"] = _off(U, P, k)
        xi = math.degrees(math.atan2(d[k, 1], d[k, 0]))
        out["link_angle_err_deg"] = _wrap_deg(xi - math.degrees(case.link.xi_d))
    return out
