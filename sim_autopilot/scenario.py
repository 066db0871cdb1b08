"""Start the emulated vehicles where a paper scenario's UAVs start.

The scenario's case gives U's position and velocity, the link angle xi and rate omega in
the paper frame (X = North, Y = East); `guidance.allocation` turns them into A and B,
vehicle 0 is A (sysid 1), vehicle 1 is B (sysid 2). On the ground the vehicles stand at
those positions; with `airborne` they fly there at `altitude_m` with those velocities.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from guidance.allocation import uav_positions, uav_velocities
from guidance.scenarios import load_scenario
from sim_autopilot.config import EmulatorConfig, VehicleConfig


def case_starts(
    case: Any, altitude_m: float, airborne: bool
) -> tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]:
    """((pos_ned, vel_ned) of A, (pos_ned, vel_ned) of B) in the world frame."""
    ini = case.initial
    L, sigma = case.link.L, case.link.sigma
    p_a, p_b = uav_positions(ini.p_u, ini.xi, L, sigma)
    v_a, v_b = uav_velocities(ini.v_u, ini.xi, ini.omega, L, sigma)
    z = -altitude_m if airborne else 0.0
    out = []
    for p, v in ((p_a, v_a), (p_b, v_b)):
        vel = (float(v[0]), float(v[1]), 0.0) if airborne else (0.0, 0.0, 0.0)
        out.append(((float(p[0]), float(p[1]), z), vel))
    return tuple(out)


def config_from_case(
    case: Any,
    base: EmulatorConfig,
    altitude_m: float = 10.0,
) -> EmulatorConfig:
    """`base` with two vehicles placed (and, if base.airborne, moving) as in the case."""
    if not altitude_m > 0:
        raise ValueError("altitude_m: must be > 0")
    starts = case_starts(case, altitude_m, base.airborne)
    templates = list(base.vehicles) + [VehicleConfig()] * max(0, 2 - len(base.vehicles))
    vehicles = tuple(
        replace(templates[i], start_ned=starts[i][0], start_vel_ned=starts[i][1]) for i in range(2)
    )
    return replace(
        base,
        vehicles=vehicles,
        link_length_m=float(case.link.L),
        sigma=float(case.link.sigma),
    )


def load_case(path: str | Path, name: str | None) -> Any:
    """The named case of a scenario file (the first one when name is None)."""
    scenario = load_scenario(path)
    return scenario.case(name) if name else scenario.cases[0]
