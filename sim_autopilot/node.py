"""One emulated vehicle's state: parameters, commander, controller, frame, faults.

The endpoint (`endpoint.py`) speaks MAVLink for a node; the emulator (`emulator.py`) owns
the nodes, the world and the clock. Both import this module, never each other's way back.
"""

from __future__ import annotations

from sim_autopilot import geo
from sim_autopilot.commander import Commander
from sim_autopilot.config import EmulatorConfig, VehicleConfig
from sim_autopilot.estimator import EstimatorNoise
from sim_autopilot.params import ParamStore
from sim_autopilot.vehicle import Targets, Vehicle
from sim_autopilot.world import World


class Node:
    """Everything one vehicle is: parameters, commander, controller, frame, faults."""

    def __init__(self, index: int, vc: VehicleConfig, cfg: EmulatorConfig, world: World) -> None:
        self.index = index
        self.sysid = vc.sysid or index + 1
        self.compid = 1
        self.world = world
        self.coupled = cfg.coupling == "rigid"
        self.params = ParamStore(vc.merged_params())
        self.origin = vc.origin or cfg.origin
        n, e = geo.project(cfg.origin, self.origin.lat_deg, self.origin.lon_deg)
        self.offset = (n, e, cfg.origin.alt_m - self.origin.alt_m)
        p = self.pos_local()
        self.commander = Commander(self.params, (p[0], p[1], self.ground_local()))
        self.commander.on_ground = world.grounded[index]
        self.home_global = self._global(self.commander.home)
        self.vehicle = Vehicle(self.params, seed=cfg.seed * 1000 + index, yaw=vc.yaw_rad)
        self.targets: Targets | None = None
        self.drift_rate = (0.0, 0.0, 0.0)
        self.drift = [0.0, 0.0, 0.0]
        self.vel_bias = (0.0, 0.0, 0.0)  # fault: the velocity estimate's error [m/s]
        self.est_noise = EstimatorNoise(self.params, seed=cfg.seed * 1000 + 500 + index)
        self.disturbance = [0.0, 0.0, 0.0]
        self.got_setpoint = False

    # -- frames ----------------------------------------------------------------------
    def pos_local(self) -> list[float]:
        p = self.world.p[self.index]
        return [p[k] - self.offset[k] for k in range(3)]

    def ground_local(self) -> float:
        return self.world.ground_z - self.offset[2]

    def estimate(self) -> tuple[list[float], list[float]]:
        """The autopilot's position / velocity estimate in its local frame."""
        p = self.pos_local()
        v = self.world.v[self.index]
        ep, ev = self.est_noise.p, self.est_noise.v
        return (
            [p[k] + self.drift[k] + ep[k] for k in range(3)],
            [v[k] + self.vel_bias[k] + ev[k] for k in range(3)],
        )

    def height_above_ground(self) -> float:
        return self.world.ground_z - self.world.p[self.index][2]

    def link_force(self) -> float:
        return self.world.link_force if self.coupled else 0.0

    def _global(self, local: list[float] | tuple[float, ...]) -> tuple[float, float, float]:
        lat, lon = geo.reproject(self.origin, local[0], local[1])
        return lat, lon, self.origin.alt_m - local[2]

    # -- commands that touch more than the commander --------------------------------
    def set_param(self, name: str, value: float) -> bool:
        return self.params.set(name, value)

    def set_home_here(self) -> None:
        p, _ = self.estimate()
        self.commander.home = list(p)
        self.home_global = self._global(p)

    def set_home_global(self, lat: float, lon: float, alt: float) -> None:
        n, e = geo.project(self.origin, lat, lon)
        self.commander.home = [n, e, self.origin.alt_m - alt]
        self.home_global = (lat, lon, alt)

    def on_armed(self) -> None:
        """PX4 sets home where the vehicle arms on the ground."""
        if self.world.grounded[self.index]:
            self.set_home_here()
