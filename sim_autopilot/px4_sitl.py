"""Real PX4 SITL vehicles (PX4's built-in simulator SIH) as stand-ins, and their ground truth.

The emulator's big brother: N real PX4 flight stacks (commander, EKF2, position and attitude
controllers, failsafes), one process each, placed at a formation, plus a reader of SIH's
true state. Nothing here guides anything; `tandem` flies these vehicles exactly as it flies
the emulator (instance N is MAV_SYS_ID N+1; its offboard/API link listens on UDP
127.0.0.1:14580+N and sends to 127.0.0.1:14540+N, so a client binds
``udpin:127.0.0.1:14540+N``).

Where PX4 comes from (passed explicitly, never searched for):
  * a directory with a ``px4-sitl`` script (``px4-sitl start N --home LAT,LON,ALT --param
    NAME=VALUE --speed-factor F`` / ``px4-sitl stop N``) and ``bin/px4``, ``etc/``;
  * a PX4 build of your own: ``make px4_sitl`` in PX4-Autopilot gives
    ``build/px4_sitl_default`` (``bin/px4`` + ``etc/``); pass that directory or the
    PX4-Autopilot checkout. Such a build is started directly (airframe 10040 sihsim_quadx).

Use::

    from sim_autopilot.geo import DEFAULT_ORIGIN
    from sim_autopilot.px4_sitl import Px4Sitl, place_formation

    homes = place_formation(DEFAULT_ORIGIN, [(0.0, 0.0), (0.0, 2.0)])  # NED metres
    with Px4Sitl("/path/to/px4-sitl", homes, instances=(0, 1),
                 params={"COM_OBL_RC_ACT": 5}, speed_factor=1.0) as sitl:
        sitl.wait_ready(timeout_s=60)     # heartbeat, valid local position, pre-arm pass
        s = sitl.truth.latest(0)          # TruthSample of instance 0 (common NED frame)
        s.ned, s.vel_ned, s.t_s           # true position about DEFAULT_ORIGIN, velocity, sim s
        sitl.homes[1].ned                 # where vehicle 1 really started (float32-rounded)
    # leaving the block stops every instance it started, whatever happened

Placement: SIH takes its start position as float32 parameters (SIH_LOC_LAT0/LON0), so a
requested home moves to the nearest float32 latitude/longitude: steps of 2^-18 deg
(~0.42 m) in latitude and 2^-20 deg (~0.07 m) in longitude at 47 deg N. `place_formation`
rounds each home to those values and reports the real placement (`Home.ned`), measured in
the common frame (PX4's azimuthal equidistant projection about `origin`).

Ground truth (`TruthReader`): SIH's HIL_STATE_QUATERNION (id 115), requested with
MAV_CMD_SET_MESSAGE_INTERVAL on each vehicle's GCS link (PX4 listens on 18570+N), never on
the offboard link the bridge uses. Latitude/longitude come in 1e-7 deg (~1 cm), altitude in
mm, velocity in cm/s. PX4 (v1.16) sends the GCS link's traffic to 127.0.0.1:14550 until a
first datagram arrives from 127.0.0.1, then only to that sender's address for the rest of
its life; a second reader on another port gets nothing. So the reader binds an ephemeral
port (no fight over 14550) and must be the first to speak to that instance: `Px4Sitl` starts
it before PX4 boots and keeps it until the instance stops. The same link gives readiness
(HEARTBEAT, SYS_STATUS pre-arm bit, LOCAL_POSITION_NED). PX4 v1.16 sends
HIL_STATE_QUATERNION with time_usec = 0, so a sample is stamped with the newest
time_boot_ms seen on the same link (ATTITUDE and LOCAL_POSITION_NED stream there at 50 Hz):
boot (sim) time within about one stream period.

Speed factor: ``speed_factor=F`` runs SIH and PX4 F times faster than real time
(PX4_SIM_SPEED_FACTOR; PX4 scales its link-loss timeouts too); truth timestamps are sim
time. Whether a client's control loop keeps up at F is for the client to check.

Over 500 lines because one PX4 SITL instance's life (placement, start, readiness, ground
truth, stop) is one process contract with PX4's own scripts.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import shutil
import signal
import socket
import struct
import subprocess
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from sim_autopilot.geo import Origin, project, reproject

HOST = "127.0.0.1"
OFFBOARD_BIND_BASE = 14580  # PX4 listens here (+N)
OFFBOARD_TARGET_BASE = 14540  # and sends here (+N): the bridge binds it
GCS_BIND_BASE = 18570  # PX4's GCS link listens here (+N)
SIH_AIRFRAME = 10040  # sihsim_quadx
MSG_HIL_STATE_QUATERNION = 115
PREARM_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
READER_SYSID, READER_COMPID = 255, 191  # a GCS-like identity for the truth reader
# The GCS link streams ~400 messages/s by default (ATTITUDE, GLOBAL_POSITION_INT, ... at
# 50 Hz); the reader turns off what it does not use, so parsing costs little CPU.
KEEP_ON_GCS = {"HEARTBEAT", "SYS_STATUS", "LOCAL_POSITION_NED", "HIL_STATE_QUATERNION",
               "STATUSTEXT", "COMMAND_ACK"}  # fmt: skip


def float32(x: float) -> float:
    """The float32 value nearest to x, as a Python float (exact)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass(frozen=True)
class Px4Ports:
    """UDP ports of PX4 SITL instance N (all on 127.0.0.1)."""

    instance: int

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def offboard_bind(self) -> int:
        return OFFBOARD_BIND_BASE + self.instance

    @property
    def offboard_target(self) -> int:
        return OFFBOARD_TARGET_BASE + self.instance

    @property
    def gcs_bind(self) -> int:
        return GCS_BIND_BASE + self.instance


@dataclass(frozen=True)
class Home:
    """A start position SIH can represent, and where it lies in the common frame.

    lat_deg/lon_deg are float32 values (what SIH_LOC_LAT0/LON0 hold); `requested` is the
    NED offset asked for, `ned` the real one about the origin (north, east, down)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    requested: tuple[float, float, float]
    ned: tuple[float, float, float]
    origin: Origin

    def arg(self) -> str:
        """`px4-sitl --home` value: repr round-trips the float32 exactly through strtod."""
        return f"{self.lat_deg!r},{self.lon_deg!r},{self.alt_m!r}"


def place_home(origin: Origin, north: float, east: float, down: float = 0.0) -> Home:
    """The representable home nearest to (north, east, down) metres from `origin`."""
    for name, x in (("north", north), ("east", east), ("down", down)):
        if not math.isfinite(x):
            raise ValueError(f"home.{name}: {x!r} must be finite")
    lat, lon = reproject(origin, north, east)
    lat32, lon32, alt32 = float32(lat), float32(lon), float32(origin.alt_m - down)
    n, e = project(origin, lat32, lon32)
    return Home(lat32, lon32, alt32, (north, east, down), (n, e, origin.alt_m - alt32), origin)


def place_formation(origin: Origin, offsets: Sequence[Sequence[float]]) -> list[Home]:
    """One representable home per NED offset ((n, e) or (n, e, d) metres about `origin`).

    The formation is kept rather than each point: the first home is the representable
    point nearest its request, every other one the representable point nearest to the
    first home's real position plus its requested offset from the first. So each
    vehicle's position relative to the first is within half a float32 step (0.21 m north,
    0.036 m east at 47 deg N) of the requested one, while the whole formation may sit up
    to half a step away from where it was asked."""
    if not offsets:
        raise ValueError("offsets: need at least one vehicle")
    req = []
    for i, o in enumerate(offsets):
        if len(o) not in (2, 3):
            raise ValueError(f"offsets[{i}]: must be (north, east) or (north, east, down)")
        req.append([float(x) for x in o] + [0.0] * (3 - len(o)))
    first = place_home(origin, *req[0])
    out = [first]
    for r in req[1:]:
        target = [first.ned[k] + r[k] - req[0][k] for k in range(3)]
        h = place_home(origin, *target)
        out.append(Home(h.lat_deg, h.lon_deg, h.alt_m, (r[0], r[1], r[2]), h.ned, origin))
    return out


# -- where PX4 is ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Px4Install:
    """A PX4 SITL installation: `script` (px4-sitl layout) or `build` (make px4_sitl)."""

    root: Path
    kind: str

    @property
    def binary(self) -> Path:
        return self.root / "bin" / "px4"


def locate_install(path: str | os.PathLike[str]) -> Px4Install:
    """The PX4 SITL at `path` (a px4-sitl directory, a build dir or a PX4-Autopilot checkout).

    Raises FileNotFoundError naming what is missing."""
    root = Path(path).expanduser().resolve()
    if (root / "px4-sitl").is_file() and (root / "bin" / "px4").exists():
        return Px4Install(root, "script")
    for cand in (root, root / "build" / "px4_sitl_default"):
        if (cand / "bin" / "px4").exists() and (cand / "etc" / "init.d-posix").is_dir():
            return Px4Install(cand, "build")
    raise FileNotFoundError(
        f"PX4 SITL: {root} has neither a px4-sitl script with bin/px4 nor a PX4 build "
        "(bin/px4 and etc/init.d-posix; `make px4_sitl` in PX4-Autopilot makes "
        "build/px4_sitl_default)"
    )


# -- ground truth ---------------------------------------------------------------------------
@dataclass(frozen=True)
class TruthSample:
    """SIH's true state of one vehicle: NED about the common origin [m], velocity [m/s]."""

    t_s: float  # PX4 boot (sim) time [s]: the link's latest time_boot_ms (see TruthReader)
    wall_s: float  # local monotonic arrival time
    ned: tuple[float, float, float]
    vel_ned: tuple[float, float, float]
    quat: tuple[float, float, float, float]


@dataclass
class LinkStatus:
    """What the GCS link says about readiness."""

    heartbeat_wall_s: float | None = None
    armed: bool = False
    custom_mode: int = 0
    prearm_ok: bool = False
    local_position: tuple[float, float, float] | None = None
    statustext: list[str] = field(default_factory=list)


class TruthReader:
    """Ground truth and readiness of PX4 instances over their GCS links (one socket each).

    Start it before (or right after) the instances boot: PX4 answers only the first
    address that talks to it on that link. `latest(i)` is the newest sample of instance
    index i (position in `instances`); `record()` returns a context whose list collects
    every sample as (index, TruthSample)."""

    def __init__(self, origin: Origin, instances: Iterable[int], rate_hz: float = 50.0) -> None:
        if not 1.0 <= rate_hz <= 500.0:
            raise ValueError(f"rate_hz: {rate_hz!r} must be in [1, 500]")
        self.origin = origin
        self.ports = [Px4Ports(n) for n in instances]
        self.rate_hz = rate_hz
        self._mav = mavlink.MAVLink(None, srcSystem=READER_SYSID, srcComponent=READER_COMPID)
        self._mav.robust_parsing = True
        self._socks: list[socket.socket] = []
        self._parsers = [
            mavlink.MAVLink(None, srcSystem=READER_SYSID, srcComponent=READER_COMPID)
            for _ in self.ports
        ]
        for p in self._parsers:
            p.robust_parsing = True
        self._latest: list[TruthSample | None] = [None] * len(self.ports)
        self.status = [LinkStatus() for _ in self.ports]
        self.counts = [0] * len(self.ports)
        self._boot_ms = [0] * len(self.ports)
        self._unwanted: list[set[int]] = [set() for _ in self.ports]  # ids seen since poke
        self._recorders: list[list[tuple[int, TruthSample]]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> TruthReader:
        for _ in self.ports:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((HOST, 0))
            s.setblocking(False)
            self._socks.append(s)
        self._thread = threading.Thread(target=self._run, name="px4-truth", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for s in self._socks:
            s.close()
        self._socks = []

    def __enter__(self) -> TruthReader:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def local_ports(self) -> list[int]:
        """The ephemeral ports this reader listens on (one per instance)."""
        return [s.getsockname()[1] for s in self._socks]

    def latest(self, i: int) -> TruthSample | None:
        with self._lock:
            return self._latest[i]

    @contextlib.contextmanager
    def record(self):
        """Collect every sample from now on as (index, TruthSample) while inside the block."""
        buf: list[tuple[int, TruthSample]] = []
        with self._lock:
            self._recorders.append(buf)
        try:
            yield buf
        finally:
            with self._lock:
                self._recorders.remove(buf)

    def wait_truth(self, timeout_s: float) -> None:
        """Block until every instance has sent ground truth; TimeoutError naming the others."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(s is not None for s in self._latest):
                return
            time.sleep(0.05)
        missing = [p.instance for p, s in zip(self.ports, self._latest, strict=True) if s is None]
        raise TimeoutError(f"no HIL_STATE_QUATERNION from PX4 instance(s) {missing}")

    # -- internals ---------------------------------------------------------------------
    def _send(self, i: int, msg: mavlink.MAVLink_message) -> None:
        with contextlib.suppress(OSError):
            self._socks[i].sendto(msg.pack(self._mav), (HOST, self.ports[i].gcs_bind))

    def _poke(self, i: int) -> None:
        """Heartbeat (so PX4 latches onto us) and, until truth flows, the stream request."""
        self._send(i, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        for msg_id in sorted(self._unwanted[i]):  # stop streams nobody here reads
            self._send(
                i,
                mavlink.MAVLink_command_long_message(
                    self.ports[i].sysid, 1, 511, 0, msg_id, -1, 0, 0, 0, 0, 0
                ),
            )
        self._unwanted[i] = set()
        stale = self._latest[i] is None or time.monotonic() - self._latest[i].wall_s > 1.0
        if stale:
            interval_us = round(1e6 / self.rate_hz)
            self._send(
                i,
                mavlink.MAVLink_command_long_message(
                    self.ports[i].sysid,
                    1,
                    511,
                    0,
                    MSG_HIL_STATE_QUATERNION,
                    interval_us,
                    0,
                    0,
                    0,
                    0,
                    0,
                ),
            )

    def _run(self) -> None:
        next_poke = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_poke:
                for i in range(len(self.ports)):
                    self._poke(i)
                next_poke = now + 0.5
            try:
                ready, _, _ = select.select(self._socks, [], [], 0.05)
            except (OSError, ValueError):
                return
            for s in ready:
                i = self._socks.index(s)
                while True:
                    try:
                        data = s.recv(65535)
                    except (BlockingIOError, OSError):
                        break
                    try:
                        msgs = self._parsers[i].parse_buffer(data) or []
                    except Exception:  # a corrupt datagram is skipped, never fatal
                        continue
                    for m in msgs:
                        self._handle(i, m)

    def _handle(self, i: int, m: mavlink.MAVLink_message) -> None:
        if m.get_srcSystem() != self.ports[i].sysid:
            return
        t = m.get_type()
        st = self.status[i]
        if t not in KEEP_ON_GCS and t != "BAD_DATA":
            self._unwanted[i].add(m.get_msgId())
        boot_ms = getattr(m, "time_boot_ms", None)
        if boot_ms is not None:
            self._boot_ms[i] = boot_ms
        if t == "HIL_STATE_QUATERNION":
            n, e = project(self.origin, m.lat * 1e-7, m.lon * 1e-7)
            d = self.origin.alt_m - m.alt * 1e-3
            s = TruthSample(
                t_s=m.time_usec * 1e-6 if m.time_usec else self._boot_ms[i] * 1e-3,
                wall_s=time.monotonic(),
                ned=(n, e, d),
                vel_ned=(m.vx * 0.01, m.vy * 0.01, m.vz * 0.01),
                quat=tuple(m.attitude_quaternion),
            )
            with self._lock:
                self._latest[i] = s
                self.counts[i] += 1
                for buf in self._recorders:
                    buf.append((i, s))
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
            st.heartbeat_wall_s = time.monotonic()
            st.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            st.custom_mode = m.custom_mode
        elif t == "SYS_STATUS":
            # PX4 v1.16 sets the pre-arm bit in health only (not in present/enabled)
            st.prearm_ok = bool(m.onboard_control_sensors_health & PREARM_BIT)
        elif t == "LOCAL_POSITION_NED":
            st.local_position = (m.x, m.y, m.z)
        elif t == "STATUSTEXT":
            st.statustext = [*st.statustext[-19:], m.text]


# -- the instances --------------------------------------------------------------------------
class Px4Sitl:
    """Start, wait for and always stop PX4 SITL (SIH) instances at the given homes.

    install: a `Px4Install` or a path (see `locate_install`); homes: one per instance;
    params: PX4 parameters set at boot on every instance; speed_factor: None or F >= 1;
    run_root: where each instance's run directory iN (console.log) goes. Ground truth is
    given about the homes' common origin (`origin`)."""

    def __init__(
        self,
        install: Px4Install | str | os.PathLike[str],
        homes: Sequence[Home],
        instances: Sequence[int] = (0, 1),
        params: dict[str, float] | None = None,
        speed_factor: float | None = None,
        run_root: str | os.PathLike[str] | None = None,
        truth_rate_hz: float = 50.0,
    ) -> None:
        self.install = install if isinstance(install, Px4Install) else locate_install(install)
        if len(homes) != len(instances):
            raise ValueError(f"homes: {len(homes)} given for {len(instances)} instances")
        if len(set(instances)) != len(instances) or any(not 0 <= n <= 9 for n in instances):
            raise ValueError(f"instances: {list(instances)} must be distinct, each in 0..9")
        if speed_factor is not None and not (math.isfinite(speed_factor) and speed_factor >= 1):
            raise ValueError(f"speed_factor: {speed_factor!r} must be a number >= 1")
        for k, v in (params or {}).items():
            if not k.replace("_", "").isalnum() or not math.isfinite(float(v)):
                raise ValueError(f"params.{k}: {v!r} must be a PX4 name with a finite value")
        self.homes = list(homes)
        self.instances = list(instances)
        self.params = dict(params or {})
        self.speed_factor = speed_factor
        default_root = Path(os.environ.get("TMPDIR", "/tmp")) / "px4-sitl-run"
        self.run_root = Path(run_root) if run_root is not None else default_root
        if len({h.origin for h in self.homes}) != 1:
            raise ValueError("homes: must all be placed about one origin (place_formation)")
        self.origin = self.homes[0].origin
        self.truth = TruthReader(self.origin, self.instances, rate_hz=truth_rate_hz)
        self._procs: dict[int, subprocess.Popen[bytes]] = {}
        self._started: list[int] = []

    def ports(self, i: int) -> Px4Ports:
        """Ports of the i-th vehicle (index into `instances`)."""
        return Px4Ports(self.instances[i])

    def console_log(self, i: int) -> Path:
        return self.run_root / f"i{self.instances[i]}" / "console.log"

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> Px4Sitl:
        """Boot every instance (returns once the processes run, not when they are ready)."""
        self.truth.start()
        try:
            for n, home in zip(self.instances, self.homes, strict=True):
                self._start_one(n, home)
                self._started.append(n)
        except BaseException:
            self.stop()
            raise
        return self

    def __enter__(self) -> Px4Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
        env["PX4_SITL_RUN"] = str(self.run_root)
        return env

    def _start_one(self, n: int, home: Home) -> None:
        for port in (Px4Ports(n).offboard_bind, Px4Ports(n).gcs_bind):
            if not _udp_free(port):
                raise RuntimeError(
                    f"PX4 instance {n} seems to run already (UDP {port} in use): pick other "
                    "instances (tests: TANDEM_PX4_INSTANCE_BASE)"
                )
        if self.install.kind == "script":
            cmd = [str(self.install.root / "px4-sitl"), "start", str(n), "--home", home.arg()]
            for k, v in self.params.items():
                cmd += ["--param", f"{k}={_fmt(v)}"]
            if self.speed_factor is not None:
                cmd += ["--speed-factor", _fmt(self.speed_factor)]
            r = subprocess.run(cmd, env=self._env(), capture_output=True, text=True, timeout=30)
            if r.returncode != 0:
                raise RuntimeError(f"PX4 instance {n} did not start: {r.stderr.strip()}")
            return
        rundir = self.run_root / f"i{n}"
        shutil.rmtree(rundir, ignore_errors=True)
        rundir.mkdir(parents=True)
        env = self._env()
        env.update(
            PX4_SYS_AUTOSTART=str(SIH_AIRFRAME),
            PX4_SIM_MODEL="sihsim_quadx",
            PX4_SIMULATOR="sihsim",
            PX4_HOME_LAT=repr(home.lat_deg),
            PX4_HOME_LON=repr(home.lon_deg),
            PX4_HOME_ALT=repr(home.alt_m),
            PX4_PARAM_SDLOG_MODE="-1",
        )
        if self.speed_factor is not None:
            env["PX4_SIM_SPEED_FACTOR"] = _fmt(self.speed_factor)
        for k, v in self.params.items():
            env[f"PX4_PARAM_{k}"] = _fmt(v)
        log = open(rundir / "console.log", "wb")  # noqa: SIM115 - handed to the child
        with log:
            self._procs[n] = subprocess.Popen(
                [
                    str(self.install.binary),
                    "-i",
                    str(n),
                    "-d",
                    str(self.install.root / "etc"),
                    "-w",
                    str(rundir),
                ],
                cwd=rundir,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

    def alive(self, i: int) -> bool:
        """Whether the i-th instance's process still runs."""
        n = self.instances[i]
        if n in self._procs:
            return self._procs[n].poll() is None
        pid = self._pid(n)
        return pid is not None

    def _pid(self, n: int) -> int | None:
        try:
            pid = int((self.run_root / f"i{n}" / "pid").read_text().strip())
            os.kill(pid, 0)
        except (OSError, ValueError):
            return None
        return pid

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Until every instance has a heartbeat, a valid local position, pre-arm checks
        passed and ground truth flowing; TimeoutError (with the console tail) otherwise."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for i in range(len(self.instances)):
                if not self.alive(i):
                    raise RuntimeError(f"PX4 instance {self.instances[i]} exited: {self._tail(i)}")
            if all(self._ready(i) for i in range(len(self.instances))):
                return
            time.sleep(0.1)
        waiting = {
            self.instances[i]: self._why_not(i)
            for i in range(len(self.instances))
            if not self._ready(i)
        }
        raise TimeoutError(f"PX4 not ready after {timeout_s} s: {waiting}")

    def _ready(self, i: int) -> bool:
        return not self._why_not(i)

    def _why_not(self, i: int) -> str:
        st = self.truth.status[i]
        if st.heartbeat_wall_s is None:
            return "no heartbeat"
        if st.local_position is None:
            return "no LOCAL_POSITION_NED"
        if not st.prearm_ok:
            return "pre-arm checks not passed"
        if self.truth.latest(i) is None:
            return "no ground truth"
        return ""

    def _tail(self, i: int, lines: int = 8) -> str:
        try:
            text = self.console_log(i).read_text(errors="replace").splitlines()
        except OSError:
            return "(no console.log)"
        return " | ".join(text[-lines:])

    def stop(self) -> None:
        """Stop every instance this object started (idempotent), then the truth reader."""
        errors = []
        for n in reversed(self._started):
            try:
                self._stop_one(n)
            except Exception as exc:  # keep stopping the others
                errors.append(f"instance {n}: {exc}")
        self._started = []
        self.truth.close()
        if errors:
            raise RuntimeError("; ".join(errors))

    def _stop_one(self, n: int) -> None:
        proc = self._procs.pop(n, None)
        if proc is None:
            subprocess.run(
                [str(self.install.root / "px4-sitl"), "stop", str(n)],
                env=self._env(),
                capture_output=True,
                timeout=30,
                check=False,
            )
            return
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5.0)


def _udp_free(port: int) -> bool:
    """Whether UDP `port` can be bound on 127.0.0.1 (PX4 binds its ports on all addresses)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((HOST, port))
        except OSError:
            return False
    return True


def _fmt(v: float) -> str:
    """A parameter value as PX4's `param set` reads it (ints without a decimal point)."""
    f = float(v)
    return str(int(f)) if f.is_integer() else repr(f)
