"""Emulator configuration: validated frozen dataclasses (bad values raise ValueError)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sim_autopilot.geo import DEFAULT_ORIGIN, Origin
from sim_autopilot.params import RESPONSES, SPEC_BY_NAME

BASE_BIND_PORT = 14580
BASE_TARGET_PORT = 14540

# Response-dependent parameter defaults (user overrides win).
RESPONSE_DEFAULTS: dict[str, dict[str, float]] = {
    "ideal": {"SIM_RESPONSE": 0, "SIM_KDV": 0.0, "SIM_BIAS_STD": 0.0},
    "lag": {"SIM_RESPONSE": 1, "SIM_KDV": 0.0, "SIM_BIAS_STD": 0.0},
    # PX4 v1.16 SIH at stock parameters (docs/px4-calibration.md): drag SIH_KDV = 1 N/(m/s)
    # on 1 kg, tilt 45 deg, PX4's limits; hover drift 0.05-0.3 m/s^2.
    "px4": {
        "SIM_RESPONSE": 2,
        "SIM_KDV": 1.0,
        "SIM_BIAS_STD": 0.1,
        "MPC_TILTMAX_AIR": 45.0,
        "MPC_XY_VEL_MAX": 12.0,
        "MPC_ACC_HOR_MAX": 5.0,
    },
}

# PX4 v1.16 SIH's estimation error (EKF2 against SIH's truth), measured in three flights of
# the calibration sequences (docs/px4-calibration.md, "Flight to flight"): position error
# RMS 0.14-0.18 m horizontally and 0.30 m vertically, velocity 0.15-0.25 / 0.14 m/s, each
# losing its correlation (1/e) in 1.5-2.3 s; the attitude error's thrust (0.5-2 deg of tilt)
# as a hover bias of 0.25 m/s^2. Not in the px4 response's defaults: with it the emulator
# spreads from seed to seed as PX4 does from flight to flight, but the bridge's GNSS and
# barometer corrections, which take these errors out on PX4, are off on the emulator (its
# receiver and barometer would be noise-free). Set on a vehicle with these params.
SIH_ESTIMATOR: dict[str, float] = {
    "SIM_EST_P_STD": 0.16,
    "SIM_EST_PZ_STD": 0.30,
    "SIM_EST_V_STD": 0.20,
    "SIM_EST_VZ_STD": 0.14,
    "SIM_EST_TAU": 1.7,
    "SIM_BIAS_STD": 0.25,
}


def _check_key(name: str, key: object) -> None:
    if not isinstance(key, bytes) or len(key) != 32 or not any(key):
        raise ValueError(f"{name}: must be 32 bytes, not all zero (see signing.load_key)")


def _finite(name: str, x: float) -> None:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ValueError(f"{name}: {x!r} must be a finite number")


@dataclass(frozen=True)
class VehicleConfig:
    """One vehicle. start_ned / start_vel_ned are in the world frame (NED about the world
    origin, z = 0 on the ground); origin None means the world origin (PX4 SITL default)."""

    response: str = "ideal"
    start_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_vel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    mass_kg: float = 1.5
    origin: Origin | None = None
    params: dict[str, float] = field(default_factory=dict)
    bind_port: int | None = None  # None: 14580 + i; 0: any free port
    target_port: int | None = None  # None: 14540 + i; -1: no fixed target (answer peers only)
    sysid: int | None = None  # None: i + 1
    # this vehicle's own signing key (None: the emulator's signing_key, if any)
    signing_key: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.response not in RESPONSES:
            raise ValueError(f"response: {self.response!r} must be one of {RESPONSES}")
        for k in range(3):
            _finite(f"start_ned[{k}]", self.start_ned[k])
            _finite(f"start_vel_ned[{k}]", self.start_vel_ned[k])
        if len(self.start_ned) != 3 or len(self.start_vel_ned) != 3:
            raise ValueError("start_ned, start_vel_ned: must have 3 components (N, E, D)")
        if self.start_ned[2] > 0:
            raise ValueError("start_ned[2]: must be <= 0 (NED down; 0 is the ground)")
        _finite("yaw_rad", self.yaw_rad)
        _finite("mass_kg", self.mass_kg)
        if self.mass_kg <= 0:
            raise ValueError("mass_kg: must be > 0")
        for name in self.params:
            if name not in SPEC_BY_NAME:
                raise ValueError(f"params: unknown parameter {name!r}")
        if self.bind_port is not None and not 0 <= self.bind_port <= 65535:
            raise ValueError("bind_port: must be in [0, 65535]")
        if self.target_port is not None and not (
            self.target_port == -1 or 1 <= self.target_port <= 65535
        ):
            raise ValueError("target_port: must be -1 or in [1, 65535]")
        if self.sysid is not None and not 1 <= self.sysid <= 254:
            raise ValueError("sysid: must be in [1, 254]")
        if self.signing_key is not None:
            _check_key("signing_key", self.signing_key)

    def merged_params(self) -> dict[str, float]:
        out = dict(RESPONSE_DEFAULTS[self.response])
        out.update(self.params)
        return out


@dataclass(frozen=True)
class EmulatorConfig:
    """The whole emulator: vehicles, coupling, clock, network."""

    vehicles: tuple[VehicleConfig, ...] = (VehicleConfig(), VehicleConfig(start_ned=(0, 2, 0)))
    coupling: str = "none"
    link_length_m: float = 2.0
    sigma: float = 0.5
    payload_mass_kg: float = 1.0
    dt_s: float = 0.01
    lockstep: bool = False
    lockstep_timeout_s: float = 0.25
    airborne: bool = False
    seed: int = 0
    origin: Origin = DEFAULT_ORIGIN
    host: str = "127.0.0.1"
    link_tolerance_m: float = 1e-3
    # MAVLink 2 signing (mavwire.signing): with a key every vehicle signs all it sends;
    # require_signing refuses frames without a valid signature except PX4's unsigned ids.
    signing_key: bytes | None = field(default=None, repr=False)
    require_signing: bool = False
    # one link (a router's single endpoint): every vehicle on one socket bound to
    # one_link_bind_port (0: any free port), sending to one_link_target_port (-1: peers only);
    # None: each vehicle its own port (PX4 SITL's way)
    one_link_bind_port: int | None = None
    one_link_target_port: int = -1

    def __post_init__(self) -> None:
        if not self.vehicles:
            raise ValueError("vehicles: need at least one vehicle")
        if len(self.vehicles) > 200:
            raise ValueError("vehicles: at most 200")
        if self.coupling not in ("none", "rigid"):
            raise ValueError(f"coupling: {self.coupling!r} must be 'none' or 'rigid'")
        if self.coupling == "rigid" and len(self.vehicles) != 2:
            raise ValueError("coupling: 'rigid' needs exactly 2 vehicles")
        _finite("link_length_m", self.link_length_m)
        if self.link_length_m <= 0:
            raise ValueError("link_length_m: must be > 0")
        _finite("sigma", self.sigma)
        if not 0.0 < self.sigma < 1.0:
            raise ValueError("sigma: must be in (0, 1)")
        _finite("payload_mass_kg", self.payload_mass_kg)
        if self.payload_mass_kg < 0:
            raise ValueError("payload_mass_kg: must be >= 0")
        _finite("dt_s", self.dt_s)
        if not 0.001 <= self.dt_s <= 0.1 or round(self.dt_s * 1e6) % 1000:
            raise ValueError("dt_s: must be a whole number of ms in [0.001, 0.1] s")
        _finite("lockstep_timeout_s", self.lockstep_timeout_s)
        if self.lockstep_timeout_s <= 0:
            raise ValueError("lockstep_timeout_s: must be > 0")
        if self.host not in ("127.0.0.1", "localhost"):
            raise ValueError("host: the emulator binds loopback only (127.0.0.1)")
        if self.coupling == "rigid":
            a, b = self.vehicles[0].start_ned, self.vehicles[1].start_ned
            d = math.hypot(a[0] - b[0], a[1] - b[1])
            if abs(d - self.link_length_m) > self.link_tolerance_m:
                raise ValueError(
                    f"vehicles: rigid coupling needs the start positions {d:.6f} m apart "
                    f"to equal link_length_m = {self.link_length_m} "
                    f"(within {self.link_tolerance_m})"
                )
            if a[2] != b[2]:
                raise ValueError("vehicles: rigid coupling needs a common start altitude")
        if self.signing_key is not None:
            _check_key("signing_key", self.signing_key)
        if (
            self.require_signing
            and self.signing_key is None
            and any(v.signing_key is None for v in self.vehicles)
        ):
            raise ValueError("require_signing: needs a signing_key (or one per vehicle)")
        p = self.one_link_bind_port
        if p is not None and not 0 <= p <= 65535:
            raise ValueError("one_link_bind_port: must be in [0, 65535]")
        t = self.one_link_target_port
        if not (t == -1 or 1 <= t <= 65535):
            raise ValueError("one_link_target_port: must be -1 or in [1, 65535]")
        sysids = [v.sysid or i + 1 for i, v in enumerate(self.vehicles)]
        if len(set(sysids)) != len(sysids):
            raise ValueError("vehicles: system ids must be distinct")

    def key_of(self, i: int) -> bytes | None:
        """The signing key vehicle i uses (its own, else the emulator's; None: no signing)."""
        own = self.vehicles[i].signing_key
        return own if own is not None else self.signing_key

    @property
    def dt_us(self) -> int:
        return round(self.dt_s * 1e6)
