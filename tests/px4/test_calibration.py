"""The emulator's `px4` response against real PX4 SIH: one flight of the four calibration
sequences (take-off, velocity step, acceleration ramp in accel mode, circle in track mode),
the same setpoints replayed through the emulator's vehicle model, compared on SIH's ground
truth. Figures and method: docs/px4-calibration.md."""

from __future__ import annotations

import math
import threading

from sim_autopilot.calibration import compare, emulator_params, fly_px4, replay

# RMS bound on the model (PX4's estimation error, attitude included, replayed): issue 11's
# 0.3 m on every sequence. Measured in two flights: take-off 0.04-0.05, velocity step
# 0.20-0.22, accel 0.07, circle 0.04-0.07 (docs/px4-calibration.md).
MODEL_RMS_M = 0.3
# The prediction without PX4's estimation error: 1.0-1.4 m measured, EKF2's tilt and
# velocity error integrated, at most 18 % of how far PX4 went; bounded at 30 % of that
# (at least 1 m) so that a broken model or harness fails (without drag: several times it).
LOOSE_FRACTION = 0.3


def test_emulator_predicts_px4(px4_factory) -> None:
    sitl = px4_factory([(0.0, 0.0)])
    traces, px4_params = fly_px4(sitl)
    params = emulator_params()
    # the px4 response's defaults are PX4's own values, read from the vehicle
    differ = {
        k: (v, params[k])
        for k, v in px4_params.items()
        if not math.isclose(v, params[k], rel_tol=1e-5, abs_tol=1e-6)
    }
    assert not differ, f"emulator px4 defaults differ from PX4 (PX4, emulator): {differ}"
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
    print(f"calibration against PX4 (threads in this process: {threading.active_count()}):")
    print(table)
    for name, (model, plain, _) in rows.items():
        loose = max(1.0, LOOSE_FRACTION * model.px4_travel_m)
        assert model.rms_m < MODEL_RMS_M, f"{name}\n{table}"
        assert plain.rms_m < loose, f"{name}\n{table}"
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
