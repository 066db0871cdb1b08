"""The emulator process: N vehicle nodes, one world, one clock, one I/O thread."""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import select
import socket
import threading
import time
import traceback
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from mavwire.signing import LinkSigning, SigningPolicy
from sim_autopilot.clock import StepClock
from sim_autopilot.commander import OFFBOARD
from sim_autopilot.config import BASE_BIND_PORT, BASE_TARGET_PORT, EmulatorConfig
from sim_autopilot.deck import Deck
from sim_autopilot.endpoint import Endpoint
from sim_autopilot.node import Node
from sim_autopilot.setpoint import Setpoint
from sim_autopilot.world import Start, World

log = logging.getLogger(__name__)
REPUBLISH_S = 0.1  # lockstep: repeat the last LOCAL_POSITION_NED while waiting this long
# Airborne start: hold the start velocity horizontally and the start altitude (x, y, vz,
# accelerations and yaw rate ignored).
AIRBORNE_MASK = 0b1001_1110_0011


@dataclass(frozen=True)
class VehicleTruth:
    """Ground truth of one vehicle (world NED about the world origin) and its status."""

    pos_world: tuple[float, float, float]
    vel: tuple[float, float, float]
    acc: tuple[float, float, float]
    pos_local: tuple[float, float, float]
    pos_estimate: tuple[float, float, float]
    yaw: float
    armed: bool
    mode: tuple[int, int]
    landed_state: int
    system_status: int
    on_ground: bool
    force: tuple[float, float, float]


class Emulator:
    """N emulated PX4 vehicles in one world. Thread-safe public methods; see the package
    docstring for the API, fault injection and the lockstep handshake."""

    def __init__(
        self, config: EmulatorConfig, log_path: str | None = None, deck: Deck | None = None
    ) -> None:
        """deck: the moving landing deck that carries a vehicle standing on it
        (`sim_autopilot.deck`); None: the ground stands still everywhere, as SIH's."""
        self.config = config
        self.deck = deck
        cfg = config
        starts = [Start(tuple(v.start_ned), tuple(v.start_vel_ned)) for v in cfg.vehicles]
        self.world = World(
            starts,
            [v.mass_kg for v in cfg.vehicles],
            cfg.coupling,
            cfg.link_length_m,
            cfg.sigma,
            cfg.payload_mass_kg,
        )
        self.nodes = [Node(i, vc, cfg, self.world) for i, vc in enumerate(cfg.vehicles)]
        self.t_us = 0
        self.steps = 0
        self.errors: list[str] = []
        self.link_log: deque[tuple[int, float]] = deque(maxlen=200_000)
        self._log_path = log_path
        self._log_file: Any = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._clock = StepClock(cfg.dt_s, cfg.lockstep, cfg.lockstep_timeout_s)
        self._awaiting_first = cfg.lockstep
        self._last_publish_wall = 0.0
        self.endpoints: list[Endpoint] = []
        if cfg.airborne:
            for node in self.nodes:
                self._start_airborne(node)

    # -- lifecycle -------------------------------------------------------------------
    def start(self) -> Emulator:
        """Bind the sockets and start the I/O and stepping thread."""
        cfg = self.config
        shared: socket.socket | None = None
        try:
            if cfg.one_link_bind_port is not None:
                shared = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                shared.bind(("127.0.0.1", cfg.one_link_bind_port))
                shared.setblocking(False)
            for i, (node, vc) in enumerate(zip(self.nodes, cfg.vehicles, strict=True)):
                port = BASE_BIND_PORT + i if vc.bind_port is None else vc.bind_port
                tport = BASE_TARGET_PORT + i if vc.target_port is None else vc.target_port
                if shared is not None:
                    tport = cfg.one_link_target_port
                target = None if tport == -1 else ("127.0.0.1", tport)
                key = cfg.key_of(i)
                signing = (
                    None
                    if key is None
                    else LinkSigning(key, SigningPolicy(require=cfg.require_signing))
                )
                self.endpoints.append(
                    Endpoint(node, "127.0.0.1", port, target, cfg.lockstep, signing, shared)
                )
        except OSError:
            for ep in self.endpoints:
                ep.close()
            if shared is not None:
                shared.close()
            self.endpoints = []
            raise
        if self._log_path:
            self._log_file = open(self._log_path, "w", encoding="utf-8")  # noqa: SIM115
            cols = ["t_ms"] + [f"{a}{i + 1}" for i in range(len(self.nodes)) for a in "NED"]
            self._log_file.write(",".join([*cols, "link_N"]) + "\n")
        now = time.monotonic()
        self._clock.start(now)
        with self._lock:
            for ep in self.endpoints:
                ep.after_step(0)
        self._last_publish_wall = now
        self._thread = threading.Thread(target=self._run, name="sim_autopilot", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the sockets (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for ep in self.endpoints:
            ep.close()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def one_link(self) -> bool:
        """All vehicles on one socket (`EmulatorConfig.one_link_bind_port`)."""
        return self.config.one_link_bind_port is not None

    @property
    def ports(self) -> list[int]:
        """The UDP port each vehicle is bound to."""
        return [ep.port for ep in self.endpoints]

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- the loop --------------------------------------------------------------------
    def _run(self) -> None:
        by_sock: dict[socket.socket, list[Endpoint]] = {}
        for ep in self.endpoints:
            by_sock.setdefault(ep.sock, []).append(ep)
        socks = list(by_sock)
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                with self._lock:
                    participants, _ = self._gate()
                timeout = min(self._clock.wait(now, participants), 0.05)
                if self.config.lockstep:  # the step waits for setpoints: read on arrival
                    readable, _, _ = select.select(socks, [], [], timeout)
                    t_read = self.t_us
                else:  # real time: read just before the step, at its instant
                    readable = self._read_at_step(socks, timeout)
                    t_read = self.t_us + self.config.dt_us
                with self._lock:
                    for s in readable:
                        eps = by_sock[s]
                        if len(eps) == 1:
                            eps[0].drain(t_read)
                        else:
                            drain_shared(s, eps, t_read)
                    self._advance()
            except Exception:  # keep flying whatever a handler did; record it
                msg = traceback.format_exc()
                if len(self.errors) < 100:
                    self.errors.append(msg)
                log.error("emulator loop error: %s", msg)

    @staticmethod
    def _read_at_step(socks: list[socket.socket], timeout: float) -> list[socket.socket]:
        """Real time: sleep to the step, then what arrived meanwhile, like a flight
        controller's fixed-rate loop. A datagram does not wake the emulator between steps,
        so a client on this host is not preempted in its `sendto` by our parsing (measured
        in docs/performance.md); the physics is the same, as a setpoint acts at the next
        step either way; what is read is stamped with that step's time."""
        if timeout > 0.0:
            time.sleep(timeout)
        return select.select(socks, [], [], 0.0)[0]

    def _advance(self) -> None:
        now = time.monotonic()
        participants, released = self._gate()
        n = self._clock.due(now, participants, released)
        if self._clock.stalled:
            self._awaiting_first = False
        for _ in range(n):
            self._step()
            self._clock.stepped(now)
            self._last_publish_wall = now
        if n == 0 and self.config.lockstep and now - self._last_publish_wall > REPUBLISH_S:
            for ep in self.endpoints:
                ep.publish(32, self.t_us)  # repeat LOCAL_POSITION_NED with the same stamp
            self._last_publish_wall = now

    def _gate(self) -> tuple[bool, bool]:
        """(any lockstep participant, all participants released)."""
        any_part = False
        for node, ep in zip(self.nodes, self.endpoints, strict=True):
            c = node.commander
            part = (self._awaiting_first and not node.got_setpoint) or (
                c.mode == OFFBOARD or (node.got_setpoint and c.offboard_available(self.t_us))
            )
            if part:
                any_part = True
                if not ep.released:
                    return True, False
        return any_part, True

    def _step(self) -> None:
        cfg = self.config
        dt = cfg.dt_s
        thrust: list[list[float] | None] = []
        for i, node in enumerate(self.nodes):
            p, v = node.estimate()
            targets = node.commander.update(self.t_us, dt, p, v, self.world.grounded[i])
            node.targets = targets
            if targets is None:
                node.vehicle.reset()
                thrust.append(None)
            else:
                thrust.append(node.vehicle.actuate(p, v, targets, dt, self.world.grounded[i]))
        ground_vel = None
        if self.deck is not None:
            t_s = self.t_us * 1e-6
            ground_vel = [self.deck.ground_velocity(p[0], p[1], t_s) for p in self.world.p]
        self.world.step(
            dt,
            thrust,
            [node.params["SIM_KDV"] for node in self.nodes],
            [node.disturbance for node in self.nodes],
            ground_vel,
        )
        self.t_us += cfg.dt_us
        self.steps += 1
        for node in self.nodes:
            node.drift = [node.drift[k] + node.drift_rate[k] * dt for k in range(3)]
            node.est_noise.step(dt)
        if cfg.coupling == "rigid":
            self.link_log.append((self.t_us // 1000, self.world.link_force))
        if self._log_file is not None:
            row = [str(self.t_us // 1000)]
            row += [repr(x) for p in self.world.p for x in p]
            row.append(repr(self.world.link_force))
            self._log_file.write(",".join(row) + "\n")
        for ep in self.endpoints:
            ep.after_step(self.t_us)

    def _start_airborne(self, node: Node) -> None:
        """Armed, in OFFBOARD, holding the start velocity and altitude, as if a client had
        been streaming; without a client the offboard-loss failsafe follows."""
        i = node.index
        vc = self.config.vehicles[i]
        c = node.commander
        c.armed = True
        c.mode = OFFBOARD
        c.has_flown = not self.world.grounded[i]
        p = node.pos_local()
        v = vc.start_vel_ned
        sp = Setpoint(
            pos=(None, None, p[2]),
            vel=(v[0], v[1], None),
            acc=(None, None, None),
            yaw=None,
            yaw_rate=None,
            type_mask=AIRBORNE_MASK,
            frame=1,
            stamp_ms=0,
        )
        c.on_setpoint(sp, 0)

    # -- public API ------------------------------------------------------------------
    @property
    def time_ms(self) -> int:
        return self.t_us // 1000

    def truth(self, i: int) -> VehicleTruth:
        """Ground truth and status of vehicle i."""
        with self._lock:
            node = self.nodes[i]
            w = self.world
            c = node.commander
            est, _ = node.estimate()
            return VehicleTruth(
                pos_world=tuple(w.p[i]),
                vel=tuple(w.v[i]),
                acc=tuple(w.acc[i]),
                pos_local=tuple(node.pos_local()),
                pos_estimate=tuple(est),
                yaw=node.vehicle.yaw,
                armed=c.armed,
                mode=c.mode,
                landed_state=c.landed_state(),
                system_status=c.system_status(),
                on_ground=w.grounded[i],
                force=tuple(w.forces[i]),
            )  # type: ignore[arg-type]

    def last_setpoint(self, i: int) -> Setpoint | None:
        """The last setpoint vehicle i accepted (None before the first)."""
        with self._lock:
            return self.nodes[i].commander.setpoint

    def link_force(self) -> float:
        """Axial link force [N], tension positive (0 without rigid coupling)."""
        with self._lock:
            return self.world.link_force if self.config.coupling == "rigid" else 0.0

    def param(self, i: int, name: str) -> float:
        with self._lock:
            return self.nodes[i].params[name]

    def set_param(self, i: int, name: str, value: float) -> None:
        """Set a parameter of vehicle i; ValueError when unknown or out of bounds."""
        with self._lock:
            if not self.nodes[i].set_param(name, value):
                raise ValueError(f"params.{name}: {value!r} rejected (unknown or out of bounds)")

    def set_telemetry(self, i: int, enabled: bool) -> None:
        """Fault: vehicle i stops (or resumes) sending anything at all."""
        with self._lock:
            self.endpoints[i].muted = not enabled

    def set_commands(self, i: int, enabled: bool) -> None:
        """Fault: vehicle i ignores (or again handles) everything it receives."""
        with self._lock:
            self.endpoints[i].deaf = not enabled

    def set_position_drift(self, i: int, rate_ned: tuple[float, float, float]) -> None:
        """Fault: vehicle i's position estimate drifts from the truth at rate_ned [m/s];
        its own position control acts on the drifted estimate, as PX4's would."""
        if len(rate_ned) != 3 or not all(math.isfinite(x) for x in rate_ned):
            raise ValueError("rate_ned: must be 3 finite numbers")
        with self._lock:
            self.nodes[i].drift_rate = tuple(float(x) for x in rate_ned)  # type: ignore[assignment]

    def set_velocity_bias(self, i: int, bias_ned: tuple[float, float, float]) -> None:
        """Fault: vehicle i's velocity estimate reads the truth plus bias_ned [m/s] (PX4
        SIH's EKF2 read a descent of 0.1-0.26 m/s for 10 s on the ground, its altitude
        standing within 0.2 m); its own velocity control acts on it, as PX4's would."""
        if len(bias_ned) != 3 or not all(math.isfinite(x) for x in bias_ned):
            raise ValueError("bias_ned: must be 3 finite numbers")
        with self._lock:
            self.nodes[i].vel_bias = tuple(float(x) for x in bias_ned)  # type: ignore[assignment]

    def set_px4_land_detector(self, i: int, on: bool = True) -> None:
        """Fault: vehicle i's land detector as PX4's: armed on the ground it reports
        contact (and accepts a disarm) only while the setpoint asks a descent of at least
        0.9 MPC_LAND_SPEED (`Commander._detector_blind`)."""
        with self._lock:
            self.nodes[i].commander.px4_land_detector = bool(on)

    def set_disturbance(self, i: int, accel_ned: tuple[float, float, float]) -> None:
        """Fault: a constant external acceleration on vehicle i (wind gust) [m/s^2]."""
        if len(accel_ned) != 3 or not all(math.isfinite(x) for x in accel_ned):
            raise ValueError("accel_ned: must be 3 finite numbers")
        with self._lock:
            self.nodes[i].disturbance = [float(x) for x in accel_ned]

    def set_ready(self, i: int, ready: bool) -> None:
        """Pre-arm state of vehicle i: not ready -> ARM is TEMPORARILY_REJECTED (unless forced)."""
        with self._lock:
            self.nodes[i].commander.ready = ready

    def stats(self, i: int) -> dict[str, Any]:
        """Counters of vehicle i's endpoint (messages sent by id, received, rejected, and
        ``signing``: `SigningCounters.as_dict()` or None without a key)."""
        with self._lock:
            ep = self.endpoints[i]
            return {
                "sent": dict(ep.sent),
                "received": ep.received,
                "rejected": ep.rejected,
                "setpoints_rejected": dict(ep.sp_reject_reasons),
                "stalls": self._clock.stalls,
                "signing": None if ep.signing is None else ep.signing.counters.as_dict(),
            }

    @contextlib.contextmanager
    def paused(self) -> Iterator[Emulator]:
        """No step runs and nothing is received inside the block (the lock is re-entrant:
        `inject`, `state_digest`, `truth` work inside)."""
        with self._lock:
            yield self

    def inject(self, i: int, data: bytes, addr: tuple[str, int] = ("127.0.0.1", 45454)) -> None:
        """Hand one datagram to vehicle i's receive path now, as if it had arrived from
        `addr` (fuzzing, tests); no step runs while it is handled. Exceptions propagate."""
        with self._lock:
            self.endpoints[i].datagram(data, addr, self.t_us)

    def state_digest(self, i: int, schedule: bool = True) -> str:
        """Everything a received frame could change on vehicle i (commander, parameters,
        home, stream intervals and due times, proof of life, lockstep release, faults,
        pending acks) as a NaN-safe comparable string; `schedule=False` leaves out the
        stream due times (they move as time passes)."""
        with self._lock:
            node, ep = self.nodes[i], self.endpoints[i]
            cmd = {k: v for k, v in vars(node.commander).items() if k != "params"}
            return repr(
                (
                    sorted(copy.deepcopy(cmd).items()),
                    sorted(node.params.snapshot().items()),
                    node.got_setpoint,
                    node.home_global,
                    sorted(ep.interval_us.items()),
                    sorted(ep.next_due_us.items()) if schedule else None,
                    ep.released,
                    ep.muted,
                    ep.deaf,
                    ep.pending_acks,
                )
            )

    def wait_until(self, predicate: Any, timeout_s: float, poll_s: float = 0.01) -> bool:
        """Poll predicate(self) until true or timeout (wall clock)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate(self):
                return True
            time.sleep(poll_s)
        return bool(predicate(self))


def drain_shared(sock: socket.socket, endpoints: list[Endpoint], t_us: int) -> None:
    """One socket, several vehicles (one-link mode): every datagram to every vehicle that
    is not deaf; each takes what is addressed to it, as behind a router or on a radio."""
    while True:
        try:
            data, addr = sock.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        for ep in endpoints:
            if not ep.deaf:
                ep.datagram(data, addr, t_us)
