"""The emulator's `px4` response against real PX4 SIH: two vehicles fly the four calibration
sequences at once (take-off, velocity step, acceleration ramp in accel mode, circle in
track mode), the same setpoints are replayed through the emulator's vehicle model and
compared on SIH's ground truth, and the two PX4 flights are compared with each other
(PX4's flight-to-flight spread against the emulator's seed-to-seed spread). Figures and
method: docs/px4-calibration.md."""

from __future__ import annotations

import math
import threading
from statistics import median

from sim_autopilot.calibration import compare, emulator_params, fly_px4_all, replay
from sim_autopilot.config import SIH_ESTIMATOR
from sim_autopilot.spread import emulator_spread, px4_spread

# RMS bound on the model (PX4's estimation error, attitude included, replayed): issue 11's
# 0.3 m on every sequence. Measured in two flights: take-off 0.04-0.05, velocity step
# 0.20-0.22, accel 0.07, circle 0.04-0.07 (docs/px4-calibration.md).
MODEL_RMS_M = 0.3
# The prediction without PX4's estimation error is bounded by PX4's own spread instead: no
# one trajectory is closer than half of it to both flights (sim_autopilot/spread.py), and
# PX4's spread itself ranges 0.1-2.8 m per sequence. What one flight can check is a sanity
# bound that catches a broken model or harness: under half of how far PX4 went (at least
# 1 m). Measured: up to 37 % (the open-loop accel sequence, 3.3 m of 8.9 m, under load).
LOOSE_FRACTION = 0.5
# PX4's flight-to-flight spread (the RMS path difference of the two flights, summed over
# the four sequences) over the emulator's median seed-to-seed spread with SIH's estimation
# error: 0.32-1.68 in seven pairs of flights (docs/px4-calibration.md). One pair ranges that
# widely, so one flight checks one side only: PX4 must not scatter far beyond the model.
SPREAD_RATIO_MAX = 3.0


def test_emulator_predicts_px4(px4_factory) -> None:
    sitl = px4_factory([(0.0, 0.0), (0.0, 10.0)])
    flights, px4_params = fly_px4_all(sitl)
    params = emulator_params()
    # the px4 response's defaults are PX4's own values, read from the vehicle
    differ = {
        k: (v, params[k])
        for k, v in px4_params.items()
        if not math.isclose(v, params[k], rel_tol=1e-5, abs_tol=1e-6)
    }
    assert not differ, f"emulator px4 defaults differ from PX4 (PX4, emulator): {differ}"
    for k, traces in enumerate(flights):
        _check_flight(k, traces, params)
    # PX4 scatters from flight to flight no more than the emulator with SIH's estimation
    # error does from seed to seed, within SPREAD_RATIO_MAX
    pairs = px4_spread(flights)
    px4_total = sum(pairs[name][0] for name in pairs)
    with_est = {**params, **SIH_ESTIMATOR}
    emu = {tr.name: median(emulator_spread(tr, with_est, range(8))) for tr in flights[0]}
    ratio = px4_total / sum(emu.values())
    detail = ", ".join(f"{n}: PX4 {pairs[n][0]:.2f} m, emulator {emu[n]:.2f} m" for n in pairs)
    print(f"flight-to-flight spread: PX4 / emulator = {ratio:.2f} ({detail})")
    assert ratio < SPREAD_RATIO_MAX, detail


def _check_flight(k: int, traces: list, params: dict[str, float]) -> None:
    by_name = {tr.name: tr for tr in traces}
    assert set(by_name) == {"takeoff", "vel_step", "accel", "circle"}
    rows = {}
    for name, tr in by_name.items():
        assert tr.truth and tr.sent, name
        rows[name] = (
            compare(tr, replay(tr, params, estimate_error=True)),
            compare(tr, replay(tr, params)),
            f"{tr.skipped} of {tr.answered + tr.skipped} telemetry samples skipped",
        )
    table = "\n".join(
        f"{n}: model {m.rms_m:.2f} m, prediction {p.rms_m:.2f} m ({why})"
        for n, (m, p, why) in rows.items()
    )
    threads = threading.active_count()
    print(f"calibration against PX4, flight {k + 1} (threads in this process: {threads}):")
    print(table)
    for name, (model, plain, _) in rows.items():
        assert model.rms_m < MODEL_RMS_M, f"{name}\n{table}"
        assert plain.rms_m < max(1.0, LOOSE_FRACTION * model.px4_travel_m), f"{name}\n{table}"
    # PX4 really flew them (~23 m in the velocity step, 5 m up in the take-off)
    up = by_name["takeoff"].truth[0][1][2] - by_name["takeoff"].truth[-1][1][2]
    assert 4.0 < up < 6.0
    vs = compare(by_name["vel_step"], replay(by_name["vel_step"], params))
    assert vs.px4_travel_m > 15.0
    # ... and the comparison discriminates: without drag the emulator is metres off
    no_drag = compare(
        by_name["vel_step"],
        replay(by_name["vel_step"], {**params, "SIM_KDV": 0.0}, estimate_error=True),
    )
    assert no_drag.rms_m > 1.0
