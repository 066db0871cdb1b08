"""The emulator's model of PX4's estimation error (sim_autopilot/estimator.py): an
Ornstein-Uhlenbeck process per axis whose standard deviation and correlation time are the
parameters', started stationary, and nothing at all (no random draw) while they are zero."""

from __future__ import annotations

import math
import time

import numpy as np

from sim_autopilot.config import SIH_ESTIMATOR, EmulatorConfig, VehicleConfig
from sim_autopilot.estimator import EstimatorNoise
from sim_autopilot.params import ParamStore

DT = 0.02


def _series(params: dict[str, float], steps: int, seed: int = 1) -> tuple[np.ndarray, ...]:
    noise = EstimatorNoise(ParamStore(params), seed)
    p, v = np.empty((steps, 3)), np.empty((steps, 3))
    for k in range(steps):
        noise.step(DT)
        p[k], v[k] = noise.p, noise.v
    return p, v


def test_zero_sigmas_are_no_error_and_draw_nothing() -> None:
    noise = EstimatorNoise(ParamStore({}), seed=3)
    before = noise.rng.getstate()
    for _ in range(100):
        noise.step(DT)
    assert noise.p == [0.0, 0.0, 0.0] and noise.v == [0.0, 0.0, 0.0]
    assert noise.rng.getstate() == before


def test_the_standard_deviations_and_correlation_time_are_the_parameters() -> None:
    tau = SIH_ESTIMATOR["SIM_EST_TAU"]
    p, v = _series(SIH_ESTIMATOR, 100_000)  # 2,000 s: about 1,200 correlation times
    sp, spz = SIH_ESTIMATOR["SIM_EST_P_STD"], SIH_ESTIMATOR["SIM_EST_PZ_STD"]
    sv, svz = SIH_ESTIMATOR["SIM_EST_V_STD"], SIH_ESTIMATOR["SIM_EST_VZ_STD"]
    for got, want in zip((*p.std(axis=0), *v.std(axis=0)), (sp, sp, spz, sv, sv, svz), strict=True):
        assert math.isclose(got, want, rel_tol=0.1), (got, want)
    lag = round(tau / DT)
    x = v[:, 0] - v[:, 0].mean()
    rho = float(np.mean(x[:-lag] * x[lag:]) / np.mean(x * x))
    assert abs(rho - math.exp(-1.0)) < 0.08, rho


def test_the_first_step_draws_from_the_stationary_distribution() -> None:
    firsts = []
    for seed in range(3000):
        noise = EstimatorNoise(ParamStore(SIH_ESTIMATOR), seed)
        noise.step(DT)
        firsts.append(noise.v[0])
    assert math.isclose(float(np.std(firsts)), SIH_ESTIMATOR["SIM_EST_V_STD"], rel_tol=0.08)


def test_a_vehicle_reports_its_erroneous_estimate(emu_factory) -> None:
    vcs = (
        VehicleConfig(response="px4", params=dict(SIH_ESTIMATOR)),
        VehicleConfig(response="px4", start_ned=(0.0, 5.0, 0.0)),
    )
    emu, client = emu_factory(EmulatorConfig(vehicles=vcs, seed=7))
    time.sleep(0.5)
    for i, off in ((0, True), (1, False)):
        truth = emu.truth(i)
        gap = math.dist(truth.pos_estimate, truth.pos_local)
        assert (gap > 0.01) if off else (gap == 0.0), (i, gap)
    # what LOCAL_POSITION_NED carries is the estimate (A: 0.16 m x/y, 0.3 m z)
    client.clear("LOCAL_POSITION_NED")
    m = client.wait("LOCAL_POSITION_NED", lambda m: m.get_srcSystem() == 1)
    truth = emu.truth(0)
    to_estimate = math.dist((m.x, m.y, m.z), truth.pos_estimate)
    assert to_estimate < 0.1 < math.dist((m.x, m.y, m.z), truth.pos_local), truth
