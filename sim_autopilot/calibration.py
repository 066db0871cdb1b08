"""Calibrate the emulator's `px4` response against real PX4 SIH: same setpoints, both flown.

Four 10 s offboard sequences, as the bridge sends them (SET_POSITION_TARGET_LOCAL_NED,
local NED, relative to where the sequence starts):

  takeoff   position + vertical velocity (type_mask 3520), climbing at 1 m/s to 5 m from
            the ground (the bridge's take-off profile)
  vel_step  velocity 3 m/s north, altitude held (type_mask 3555)
  accel     acceleration only, `accel` mode (type_mask 3387): north ramp 0 -> 2 -> 0 m/s^2
  circle    `track` mode (type_mask 3072): position + velocity + acceleration of a 4 m
            circle whose speed ramps to 3 m/s over 2 s

`fly_px4` flies them in that order on one PX4 instance (between sequences it brakes and
holds), paced by the vehicle's LOCAL_POSITION_NED (50 Hz, sim time, so any speed factor
works while the loop keeps up), and records SIH's ground truth and every setpoint sent.
`replay` flies the same setpoints, at the times PX4 got them, through the emulator's own
vehicle model (`Vehicle` + `World`, exactly what the emulator runs in OFFBOARD) from PX4's
true state at the start of the sequence; `compare` gives the RMS (and worst) horizontal
and 3-D position difference over the sequence.

With ``estimate_error=True`` the emulator also gets PX4's recorded estimation error (its
LOCAL_POSITION_NED and heading minus SIH's truth): PX4's EKF2 on SIH wanders by tenths of a
metre, up to ~0.3 m/s and several degrees of heading in these manoeuvres, which no
estimator-free model can predict; with it replayed, what is left is the controller and
dynamics model alone. docs/px4-calibration.md has the figures.

`fly_px4_all` flies every vehicle of a `Px4Sitl` at once: one flight each of the same
sequences, for PX4's flight-to-flight spread (sim_autopilot/spread.py).

Command line: `python -m sim_autopilot.calibration_cli` (sim_autopilot/calibration_cli.py).

Over 500 lines because flying the sequences on PX4, replaying them through the emulator's
model and comparing the two are one experiment read together.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from sim_autopilot.config import RESPONSE_DEFAULTS
from sim_autopilot.estimator import EstimatorNoise
from sim_autopilot.params import SPEC_BY_NAME, ParamStore
from sim_autopilot.px4_sitl import HOST, Px4Ports, Px4Sitl
from sim_autopilot.setpoint import Setpoint, parse_setpoint
from sim_autopilot.vehicle import G, Targets, Vehicle
from sim_autopilot.world import Start, World

mavlink = mavutil.mavlink
SEQ_S = 10.0
HOVER_DOWN = -5.0  # take-off target, m above the start
MASK_POS_VZ = 3520
MASK_VEL_XY_ALT = 0b1101_1110_0011  # 3555: vx, vy, z
MASK_ACCEL_ALT = 3387
MASK_PVA = 3072
MASK_VEL = 3527
MASK_POS = 3576
# what the client reads on the offboard link; PX4's other default streams are turned off
KEEP = {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "PARAM_VALUE", "COMMAND_ACK"}

Vec3 = tuple[float, float, float]
# (type_mask, pos, vel, acc) relative to the start position p0 (pos) in the local frame
Command = tuple[int, Vec3, Vec3, Vec3]
ZERO: Vec3 = (0.0, 0.0, 0.0)


# -- the sequences ------------------------------------------------------------------------
def seq_takeoff(t: float) -> Command:
    climb = 1.0
    z = max(HOVER_DOWN, -climb * t)
    vz = -climb if z > HOVER_DOWN else 0.0
    return MASK_POS_VZ, (0.0, 0.0, z), (0.0, 0.0, vz), ZERO


def seq_vel_step(t: float) -> Command:
    return MASK_VEL_XY_ALT, ZERO, (3.0, 0.0, 0.0), ZERO


def seq_accel(t: float) -> Command:
    a = 0.4 * t if t < 5.0 else max(0.0, 2.0 - 0.4 * (t - 5.0))
    return MASK_ACCEL_ALT, ZERO, ZERO, (a, 0.0, 0.0)


def seq_circle(t: float) -> Command:
    """Start at rest on a circle of radius R about (0, R); angular speed ramps to w."""
    R, w, ramp = 4.0, 0.75, 2.0
    if t < ramp:
        th, om, al = 0.5 * w / ramp * t * t, w * t / ramp, w / ramp
    else:
        th, om, al = 0.5 * w * ramp + w * (t - ramp), w, 0.0
    # clockwise seen from above in NED: north first, turning east... position about centre
    s, c = math.sin(th), math.cos(th)
    pos = (R * s, R * (1.0 - c), 0.0)
    vel = (R * om * c, R * om * s, 0.0)
    acc = (R * (al * c - om * om * s), R * (al * s + om * om * c), 0.0)
    return MASK_PVA, pos, vel, acc


SEQUENCES: dict[str, Callable[[float], Command]] = {
    "takeoff": seq_takeoff,
    "vel_step": seq_vel_step,
    "accel": seq_accel,
    "circle": seq_circle,
}


# -- a recorded flight --------------------------------------------------------------------
@dataclass
class Trace:
    """One sequence as flown by PX4: setpoints sent (absolute local frame) and truth."""

    name: str
    t0_s: float  # PX4 boot time at the sequence start
    p0_local: Vec3  # PX4's estimate at the start (the setpoints' reference)
    sent: list[tuple[float, Command]] = field(default_factory=list)  # (t rel, absolute cmd)
    truth: list[tuple[float, Vec3, Vec3]] = field(default_factory=list)  # (t rel, ned, vel)
    est: list[tuple[float, Vec3, Vec3]] = field(default_factory=list)  # PX4's own estimate
    yaw: list[tuple[float, float, float]] = field(default_factory=list)  # (t, true, estimated)
    # (t, true (roll, pitch, yaw), estimated (roll, pitch, yaw)) [rad]: the attitude error
    att: list[tuple[float, Vec3, Vec3]] = field(default_factory=list)
    on_ground: bool = False
    gaps: int = 0  # LOCAL_POSITION_NED intervals > 45 ms of PX4 time (the stream's gaps)
    skipped: int = 0  # LOCAL_POSITION_NED superseded before we answered (our loop behind)
    answered: int = 0


class Px4Offboard:
    """A minimal offboard client for one PX4 instance (binds 127.0.0.1:14540+N)."""

    def __init__(self, ports: Px4Ports) -> None:
        self.ports = ports
        self.conn = mavutil.mavlink_connection(
            f"udpin:{HOST}:{ports.offboard_target}", source_system=246, source_component=191
        )
        self.conn.target_system = ports.sysid
        self.conn.target_component = 1
        self.lpn: tuple[int, Vec3, Vec3] | None = None  # (t_boot_ms, pos, vel)
        self.lpn_wall = 0.0
        self.skipped = 0  # LOCAL_POSITION_NED superseded before we answered it
        self._unwanted: set[int] = set()  # stream ids seen that we turn off (CPU)
        self.armed = False
        self.custom_mode = 0
        self.params: dict[str, float] = {}
        self.yaw: float | None = None
        self.rpy: Vec3 | None = None  # ATTITUDE (roll, pitch, yaw), PX4's estimate
        self.yaw_hold: float | None = None  # send this yaw instead of ignoring yaw
        self.acks: list[tuple[int, int]] = []
        self.gaps = 0  # LOCAL_POSITION_NED arriving > 2 periods after the previous one
        self._last_hb = 0.0

    def close(self) -> None:
        self.conn.close()

    def poll(self, timeout: float = 0.0) -> bool:
        """Drain the socket; True when a new LOCAL_POSITION_NED arrived."""
        fresh = False
        deadline = time.monotonic() + timeout
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                if fresh or time.monotonic() >= deadline:
                    break
                time.sleep(0.001)
                continue
            if m.get_srcSystem() != self.ports.sysid:
                continue
            t = m.get_type()
            if t not in KEEP and t != "BAD_DATA":
                self._unwanted.add(m.get_msgId())
            if t == "LOCAL_POSITION_NED":
                if self.lpn is not None and m.time_boot_ms - self.lpn[0] > 45:
                    self.gaps += 1
                self.lpn = (m.time_boot_ms, (m.x, m.y, m.z), (m.vx, m.vy, m.vz))
                self.lpn_wall = time.monotonic()
                if fresh:
                    self.skipped += 1  # an older one we never answered
                fresh = True
            elif t == "COMMAND_ACK":
                self.acks.append((m.command, m.result))
            elif t == "ATTITUDE":
                self.yaw = m.yaw
                self.rpy = (m.roll, m.pitch, m.yaw)
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.custom_mode = m.custom_mode
            elif t == "PARAM_VALUE":
                name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
                value = m.param_value
                if m.param_type == mavlink.MAV_PARAM_TYPE_INT32:
                    value = struct.unpack("<i", struct.pack("<f", value))[0]
                self.params[name] = float(value)
        now = time.monotonic()
        if now - self._last_hb > 0.5:
            self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            self._last_hb = now
            for msg_id in sorted(self._unwanted):
                self.command(511, msg_id, -1)
            self._unwanted.clear()
        return fresh

    def wait_lpn(self, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.lpn is None:
                self.command(511, 32, 20000)  # LOCAL_POSITION_NED at 50 Hz
            if self.poll(0.2) and self.lpn is not None:
                self.command(511, 32, 20000)
                self.command(511, 30, 20000)  # ATTITUDE at 50 Hz (the attitude error)
                return
        raise TimeoutError(f"PX4 instance {self.ports.instance}: no LOCAL_POSITION_NED")

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.conn.mav.command_long_send(self.ports.sysid, 1, cmd, 0, *p)

    def read_params(self, names: Sequence[str], timeout: float = 10.0) -> dict[str, float]:
        deadline = time.monotonic() + timeout
        pending = [n for n in names if n not in self.params]
        while pending and time.monotonic() < deadline:
            for n in pending:
                self.conn.mav.param_request_read_send(self.ports.sysid, 1, n.encode(), -1)
            self.poll(0.3)
            pending = [n for n in names if n not in self.params]
        if pending:
            raise TimeoutError(f"PX4 did not answer parameters {pending}")
        return {n: self.params[n] for n in names}

    def send(self, t_boot_ms: int, cmd: Command) -> None:
        mask, p, v, a = cmd
        if self.yaw_hold is not None:
            mask &= ~(1 << 10)
        yaw = self.yaw_hold or 0.0
        self.conn.mav.set_position_target_local_ned_send(
            t_boot_ms, self.ports.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, yaw, 0
        )


def quat_yaw(q: Sequence[float]) -> float:
    """Yaw [rad] of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_rpy(q: Sequence[float]) -> Vec3:
    """(roll, pitch, yaw) [rad], ZYX Euler angles of a (w, x, y, z) body-to-NED quaternion."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, quat_yaw(q)


Mat3 = tuple[Vec3, Vec3, Vec3]


def rpy_matrix(rpy: Sequence[float]) -> Mat3:
    """Body-to-NED rotation of ZYX Euler angles (roll, pitch, yaw)."""
    cr, sr = math.cos(rpy[0]), math.sin(rpy[0])
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def attitude_error(true_rpy: Sequence[float], est_rpy: Sequence[float]) -> Mat3:
    """R_true R_est^T: where a thrust PX4 aims in its estimated frame really points."""
    a, b = rpy_matrix(true_rpy), rpy_matrix(est_rpy)
    return tuple(  # type: ignore[return-value]
        tuple(sum(a[i][k] * b[j][k] for k in range(3)) for j in range(3)) for i in range(3)
    )


def _absolute(cmd: Command, p0: Vec3) -> Command:
    mask, p, v, a = cmd
    return mask, (p0[0] + p[0], p0[1] + p[1], p0[2] + p[2]), v, a


def fly_px4(
    sitl: Px4Sitl, i: int = 0, names: Sequence[str] = tuple(SEQUENCES), hold_yaw: bool = True
) -> tuple[list[Trace], dict[str, float]]:
    """Fly the sequences on the i-th vehicle of a ready `sitl` (on the ground, disarmed).

    hold_yaw: send the heading PX4 had at arming as the yaw setpoint (type_mask bit 10
    cleared) instead of ignoring yaw; with yaw ignored PX4's heading estimate wanders by up
    to ~12 deg in these sequences and its tracking with it (docs/px4-calibration.md).
    The take-off sequence starts at the arming ACK (PX4's spool-up starts there).
    Returns the traces and PX4's values of the emulator parameters it has."""
    if "takeoff" not in names or names[0] != "takeoff":
        raise ValueError("names: the first sequence must be 'takeoff' (the vehicle starts down)")
    link = Px4Offboard(sitl.ports(i))
    traces: list[Trace] = []
    try:
        link.wait_lpn()
        px4_names = [n for n in SPEC_BY_NAME if not n.startswith("SIM_") and n != "RTL_SPEED"]
        params = link.read_params(px4_names)
        assert link.lpn is not None
        ground = link.lpn[1]
        hold: Command = (MASK_POS, ground, ZERO, ZERO)
        _stream(link, hold, 1.0)
        link.command(176, 1, 6, 0)  # DO_SET_MODE: custom, OFFBOARD
        _stream(link, hold, 0.5)
        if hold_yaw:
            assert link.yaw is not None
            link.yaw_hold = link.yaw
        link.acks.clear()
        link.command(400, 1)  # arm
        deadline = time.monotonic() + 5.0
        while (400, 0) not in link.acks:
            _stream(link, hold, 0.0)
            if time.monotonic() > deadline:
                raise RuntimeError(f"PX4 instance {sitl.instances[i]} did not arm in offboard")
        for name in names:
            traces.append(_fly_one(sitl, i, link, name))
            if name != names[-1]:
                _brake(link)
        _brake(link)
        link.command(21)  # NAV_LAND
        _stream(link, None, 0.5)
    finally:
        link.close()
    return traces, params


def fly_px4_all(
    sitl: Px4Sitl, names: Sequence[str] = tuple(SEQUENCES)
) -> tuple[list[list[Trace]], dict[str, float]]:
    """`fly_px4` on every vehicle of `sitl` at once (one thread each): one flight per
    vehicle of the same sequences, for PX4's flight-to-flight spread (sim_autopilot/spread.py).
    Returns the flights in vehicle order and the first vehicle's parameter values."""
    n = len(sitl.instances)
    results: list[tuple[list[Trace], dict[str, float]] | None] = [None] * n
    errors: list[BaseException] = []

    def fly(i: int) -> None:
        try:
            results[i] = fly_px4(sitl, i, names)
        except BaseException as exc:  # re-raised below, in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=fly, args=(i,), name=f"px4-cal-{i}") for i in range(n)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    if errors:
        raise errors[0]
    done = [r for r in results if r is not None]
    return [traces for traces, _ in done], done[0][1]


def _stream(link: Px4Offboard, cmd: Command | None, secs: float) -> None:
    """Keep sending `cmd` on every LOCAL_POSITION_NED for `secs` of sim time."""
    t_end: float | None = None
    while True:  # secs = 0: one cycle
        if not link.poll(1.0):
            raise TimeoutError("PX4 stopped sending LOCAL_POSITION_NED")
        assert link.lpn is not None
        t_ms = link.lpn[0]
        t_end = t_ms + secs * 1000.0 if t_end is None else t_end
        if cmd is not None:
            link.send(t_ms, cmd)
        if t_ms >= t_end:
            return


def _brake(link: Px4Offboard) -> None:
    """Zero velocity until slow, then hold the position reached for 2 s."""
    for _ in range(400):
        _stream(link, (MASK_VEL, ZERO, ZERO, ZERO), 0.02)
        assert link.lpn is not None
        if math.hypot(*link.lpn[2]) < 0.15:
            break
    assert link.lpn is not None
    _stream(link, (MASK_POS, link.lpn[1], ZERO, ZERO), 2.0)


def _fly_one(sitl: Px4Sitl, i: int, link: Px4Offboard, name: str) -> Trace:
    fn = SEQUENCES[name]
    assert link.lpn is not None
    t0_ms, p0, _ = link.lpn
    trace = Trace(name, t0_ms * 1e-3, p0, on_ground=name == "takeoff")
    gaps0, skipped0 = link.gaps, link.skipped
    with sitl.truth.record() as rec:
        while True:
            if not link.poll(1.0):
                raise TimeoutError("PX4 stopped sending LOCAL_POSITION_NED")
            assert link.lpn is not None
            t_ms = link.lpn[0]
            t = (t_ms - t0_ms) * 1e-3
            if t > SEQ_S:
                break
            cmd = _absolute(fn(t), p0)
            link.send(t_ms, cmd)
            trace.sent.append((t, cmd))
            trace.est.append((t, link.lpn[1], link.lpn[2]))
            truth = sitl.truth.latest(i)
            if truth is not None and link.yaw is not None:
                trace.yaw.append((t, quat_yaw(truth.quat), link.yaw))
            if truth is not None and link.rpy is not None:
                trace.att.append((t, quat_rpy(truth.quat), link.rpy))
        samples = [s for j, s in rec if j == i]
    trace.truth = [(s.t_s - trace.t0_s, s.ned, s.vel_ned) for s in samples]
    trace.gaps, trace.skipped = link.gaps - gaps0, link.skipped - skipped0
    trace.answered = len(trace.sent)
    return trace


# -- the emulator's prediction ------------------------------------------------------------
def emulator_params(overrides: dict[str, float] | None = None) -> dict[str, float]:
    """The `px4` response's parameters (its defaults, then `overrides`)."""
    out = ParamStore(RESPONSE_DEFAULTS["px4"]).snapshot()
    out.update(overrides or {})
    return out


def _interp(series: list[tuple[float, Vec3, Vec3]], t: float, j: int) -> tuple[int, Vec3, Vec3]:
    """Linear interpolation of (t, pos, vel) samples at t, searching forward from j."""
    while j + 1 < len(series) and series[j + 1][0] <= t:
        j += 1
    if j + 1 >= len(series) or t <= series[j][0]:
        return j, series[j][1], series[j][2]
    (ta, pa, va), (tb, pb, vb) = series[j], series[j + 1]
    f = (t - ta) / (tb - ta) if tb > ta else 0.0
    p = tuple(pa[k] + f * (pb[k] - pa[k]) for k in range(3))
    v = tuple(va[k] + f * (vb[k] - va[k]) for k in range(3))
    return j, p, v  # type: ignore[return-value]


def _index(series: Sequence[tuple[float, ...]], t: float, j: int) -> int:
    """The last sample at or before t, searching forward from j."""
    while j + 1 < len(series) and series[j + 1][0] <= t:
        j += 1
    return j


def replay(
    trace: Trace,
    params: dict[str, float],
    dt: float = 0.01,
    estimate_error: bool = False,
    seed: int = 0,
) -> list[tuple[float, Vec3]]:
    """The emulator's trajectory for the setpoints of `trace`, from PX4's true start.

    The setpoints are shifted from PX4's estimated frame into the truth frame at the start
    (so the emulator, which knows its state exactly, aims where PX4 aimed). With
    `estimate_error` the emulator's controller sees its true state plus PX4's recorded
    estimation error (PX4's LOCAL_POSITION_NED minus SIH's truth, both relative to the
    start) and its attitude error (the thrust PX4 aims in its estimated attitude lands
    rotated by R_true R_est^T; only the heading where the trace has no roll and pitch): the part
    of PX4's motion that comes from its EKF, replayed as an input, so what is left is the
    difference of controller and dynamics alone. Without it, the emulator's own random
    parts (hover bias, and the estimation error of sim_autopilot/estimator.py where its
    SIM_EST_* parameters are set) are drawn with `seed`."""
    if not trace.truth or not trace.sent:
        raise ValueError(f"trace {trace.name}: empty")
    _, ned0, vel0 = trace.truth[0]
    shift = tuple(ned0[k] - trace.p0_local[k] for k in range(3))
    ground = ned0[2] if trace.on_ground else ned0[2] + 100.0
    world = World([Start(tuple(ned0), tuple(vel0))], [params.get("SIM_MASS", 1.0)], ground_z=ground)
    use_err = estimate_error and len(trace.est) > 1 and len(trace.truth) > 1
    values = {k: v for k, v in params.items() if k in SPEC_BY_NAME}
    if use_err:
        # the emulator's random hover bias stands for what the recorded estimation error
        # now replays (EKF2's tilt error is most of it): not both
        values["SIM_BIAS_STD"] = 0.0
    store = ParamStore(values)
    vehicle = Vehicle(store, seed=seed)
    noise = EstimatorNoise(store, seed=seed * 1000 + 999)
    je = jt = jy = 0
    out: list[tuple[float, Vec3]] = []
    k_sent = 0
    sp: Setpoint | None = None
    n = round(trace.sent[-1][0] / dt)
    for step in range(n + 1):
        t = step * dt
        while k_sent < len(trace.sent) and trace.sent[k_sent][0] <= t + 1e-9:
            mask, p, v, a = trace.sent[k_sent][1]
            ps = (p[0] + shift[0], p[1] + shift[1], p[2] + shift[2])
            parsed = parse_setpoint(
                time_boot_ms=0,
                frame=1,
                type_mask=mask,
                pos=ps,
                vel=v,
                acc=a,
                yaw=0.0,
                yaw_rate=0.0,
                vehicle_yaw=0.0,
            )
            if isinstance(parsed, str):
                raise ValueError(f"trace {trace.name}: setpoint rejected: {parsed}")
            sp = parsed
            k_sent += 1
        out.append((t, tuple(world.p[0])))
        if sp is None:
            continue
        p_est, v_est = list(world.p[0]), list(world.v[0])
        if not use_err:
            noise.step(dt)
            p_est = [p_est[k] + noise.p[k] for k in range(3)]
            v_est = [v_est[k] + noise.v[k] for k in range(3)]
        elif not world.grounded[0]:
            je, pe, ve = _interp(trace.est, t, je)
            jt, pt, vt = _interp(trace.truth, t, jt)
            for k in range(3):
                p_est[k] += (pe[k] + shift[k]) - pt[k]
                v_est[k] += ve[k] - vt[k]
        targets = Targets(sp.pos, sp.vel, sp.acc, None, None)
        thrust = vehicle.actuate(p_est, v_est, targets, dt, world.grounded[0])
        if use_err and trace.att:
            # PX4 tilts in its estimated frame: its thrust lands rotated by the attitude error
            jy = _index(trace.att, t, jy)
            m = attitude_error(trace.att[jy][1], trace.att[jy][2])
            f = (thrust[0], thrust[1], thrust[2] - G)  # the rotor thrust, gravity apart
            thrust = [sum(m[i][k] * f[k] for k in range(3)) for i in range(3)]
            thrust[2] += G
        elif use_err and trace.yaw:
            # heading error only: the thrust lands rotated by -(yaw error)
            jy = _index(trace.yaw, t, jy)
            d = trace.yaw[jy][2] - trace.yaw[jy][1]
            c, s_ = math.cos(d), math.sin(d)
            thrust = [c * thrust[0] + s_ * thrust[1], -s_ * thrust[0] + c * thrust[1], thrust[2]]
        world.step(dt, [thrust], [store["SIM_KDV"]], [[0.0, 0.0, 0.0]])
    return out


@dataclass(frozen=True)
class Comparison:
    name: str
    rms_m: float  # 3-D position difference, RMS over the sequence
    worst_m: float
    rms_xy_m: float
    px4_travel_m: float  # length of PX4's true path (the scale of the sequence)
    samples: int


def compare(trace: Trace, emu: list[tuple[float, Vec3]]) -> Comparison:
    """RMS / worst position difference PX4 truth vs emulator at PX4's truth samples."""
    dt = emu[1][0] - emu[0][0]
    sq, sq_xy, worst, count = 0.0, 0.0, 0.0, 0
    t_end = trace.sent[-1][0]
    for t, ned, _ in trace.truth:
        if t < 0.0 or t > t_end:
            continue
        j = min(len(emu) - 2, max(0, int(t / dt)))
        f = (t - emu[j][0]) / dt
        e = [emu[j][1][k] + f * (emu[j + 1][1][k] - emu[j][1][k]) for k in range(3)]
        d = [ned[k] - e[k] for k in range(3)]
        d2 = d[0] ** 2 + d[1] ** 2 + d[2] ** 2
        sq += d2
        sq_xy += d[0] ** 2 + d[1] ** 2
        worst = max(worst, math.sqrt(d2))
        count += 1
    if count == 0:
        raise ValueError(f"trace {trace.name}: no truth samples inside the sequence")
    path = sum(math.dist(a[1], b[1]) for a, b in itertools.pairwise(trace.truth))
    return Comparison(
        trace.name, math.sqrt(sq / count), worst, math.sqrt(sq_xy / count), path, count
    )


def save_traces(path: str, traces: list[Trace], params: dict[str, float]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"params": params, "traces": [tr.__dict__ for tr in traces]}, f)


def load_traces(path: str) -> tuple[list[Trace], dict[str, float]]:
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    traces = []
    for d in data["traces"]:
        tr = Trace(d["name"], d["t0_s"], tuple(d["p0_local"]), on_ground=d["on_ground"])
        tr.sent = [(t, (c[0], tuple(c[1]), tuple(c[2]), tuple(c[3]))) for t, c in d["sent"]]
        tr.truth = [(t, tuple(p), tuple(v)) for t, p, v in d["truth"]]
        tr.est = [(t, tuple(p), tuple(v)) for t, p, v in d.get("est", [])]
        tr.yaw = [tuple(y) for y in d.get("yaw", [])]
        tr.att = [(t, tuple(a), tuple(b)) for t, a, b in d.get("att", [])]
        tr.gaps, tr.skipped = d.get("gaps", 0), d.get("skipped", 0)
        tr.answered = d.get("answered", len(tr.sent))
        traces.append(tr)
    return traces, data["params"]
