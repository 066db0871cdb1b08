"""guidance.baro: a vertical estimate that wanders by a metre, corrected by a barometer.

The synthetic vehicle reproduces what PX4 SIH showed: standing on the ground, then a
climb to 10 m, a hover and a descent; its altitude estimate wanders +-0.9 m off the truth
with a ~30 s period and its down rate by up to 0.3 m/s, while the barometer's altitude
(its own offset at boot) scatters 0.08 m white about the truth at 50 Hz and the GNSS
fixes' altitude 0.5 m white at 10 Hz."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.baro import BaroCorrection, SlidingSlope, slope_of

BARO0 = 488.35  # the barometer's own reading on the ground (m): any offset
GROUND = 0.4  # the ground's down in the common frame (m)


def _flight(seed: int = 2, t_end: float = 90.0):
    rng = np.random.default_rng(seed)
    dt = 0.02
    ts = np.arange(0.0, t_end, dt)
    # truth (height up): on the ground 5 s, climb at 2 m/s to 10 m, hover, descend at 1 m/s
    h = np.clip(2.0 * (ts - 5.0), 0.0, 10.0)
    h = np.where(ts > 60.0, np.maximum(10.0 - (ts - 60.0), 0.0), h)
    vz = np.gradient(-h, dt)  # down rate
    w = 2 * math.pi / 30.0
    wander = 0.9 * np.sin(w * ts) * (ts > 5.0)  # the estimate's height error (m, down)
    est_down = GROUND - h + wander
    est_vz = vz + 0.9 * w * np.cos(w * ts) * (ts > 5.0) + 0.15 * np.sin(0.5 * ts)
    baro = BARO0 + h + rng.normal(0.0, 0.08, ts.shape)
    fix_down = GROUND - h + rng.normal(0.0, 0.5, ts.shape)
    return ts, h, vz, est_down, est_vz, baro, fix_down


def _fly(c: BaroCorrection, fixes: bool = True, est_rest_bias: float = 0.0):
    ts, h, vz, est_down, est_vz, baro, fix_down = _flight()
    err, raw, verr, vraw = [], [], [], []
    for k, t in enumerate(ts):
        if t < 4.0:  # standing on the ground, disarmed
            c.rest(baro[k], est_down[k] + est_rest_bias)
            continue
        c.update(t, baro[k], est_down[k], est_vz[k])
        if fixes and k % 5 == 0 and k > 0:  # 10 Hz, stamped one baro sample back
            c.fix(ts[k - 1], fix_down[k - 1])
        if t > 10.0:
            err.append(c.down(est_down[k]) - (GROUND - h[k]))
            raw.append(est_down[k] - (GROUND - h[k]))
            verr.append(c.down_rate(est_vz[k]) - vz[k])
            vraw.append(est_vz[k] - vz[k])
    return (np.abs(np.array(a)) for a in (err, raw, verr, vraw))


def test_the_barometer_removes_the_estimates_vertical_wander() -> None:
    c = BaroCorrection()
    err, raw, verr, vraw = _fly(c)
    assert c.calibrated and c.outliers == 0
    assert raw.max() > 0.85 and vraw.max() > 0.25  # what the correction has to remove
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 0.1 and err.max() < 0.3, (rms, err.max())
    vrms = float(np.sqrt(np.mean(verr**2)))
    assert vrms < 0.1 < float(np.sqrt(np.mean(vraw**2))), vrms
    assert c.ground_down == pytest.approx(GROUND, abs=0.05)


def test_the_gnss_fixes_remove_the_estimates_error_at_rest() -> None:
    """Standing, the estimate read 0.25 m low: the ground's down is off by as much without
    the fixes, within 5 cm with them (the fixes' 0.5 m noise averaged over the flight)."""
    alone = BaroCorrection()
    _fly(alone, fixes=False, est_rest_bias=0.25)
    assert alone.ground_down == pytest.approx(GROUND + 0.25, abs=0.03)
    with_fixes = BaroCorrection()
    err, *_ = _fly(with_fixes, fixes=True, est_rest_bias=0.25)
    assert with_fixes.ground_down == pytest.approx(GROUND, abs=0.05)
    assert float(np.sqrt(np.mean(err**2))) < 0.1


def test_no_correction_before_the_calibration() -> None:
    c = BaroCorrection(min_rest=10)
    for _ in range(9):
        c.rest(BARO0, GROUND)
    assert not c.calibrated and c.true_down(BARO0) is None
    assert not c.update(1.0, BARO0 + 1.0, GROUND - 0.5, 0.0)
    assert c.down(GROUND - 0.5) == GROUND - 0.5 and c.down_rate(0.3) == 0.3
    c.rest(BARO0, GROUND)
    assert c.calibrated and c.true_down(BARO0 + 1.0) == pytest.approx(GROUND - 1.0)


def test_bad_samples_are_refused_and_counted() -> None:
    c = BaroCorrection(min_rest=1)
    c.rest(math.nan, GROUND)
    assert not c.calibrated and c.outliers == 1
    c.rest(BARO0, GROUND)
    assert c.update(1.0, BARO0 + 2.0, GROUND - 2.0, 0.0)
    assert not c.update(1.0, BARO0 + 2.0, GROUND - 2.0, 0.0)  # the same instant again
    assert not c.update(1.1, math.inf, GROUND - 2.0, 0.0)
    assert not c.update(1.2, BARO0 + 2.0 + 20.0, GROUND - 2.0, 0.0)  # a 20 m baro jump
    assert c.outliers == 3 and c.offset == pytest.approx(0.0)
    assert not c.fix(5.0, GROUND)  # outside the barometer's samples
    assert not c.fix(1.0, math.nan)
    assert c.fix(1.0, GROUND - 2.1) and c.fix(1.0, GROUND - 1.9)


def test_parameters_are_checked_by_name() -> None:
    with pytest.raises(ValueError, match="tau_s: must be finite and > 0"):
        BaroCorrection(tau_s=0.0)
    with pytest.raises(ValueError, match="min_rest: must be >= 1"):
        BaroCorrection(min_rest=0)


def test_the_batch_slope_is_the_least_squares_line() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(100.0, 101.0, 40))
    y = 2.5 - 0.7 * t + rng.normal(0.0, 0.1, t.size)
    rows = list(zip(t.tolist(), y.tolist(), strict=True))
    assert slope_of(rows) == pytest.approx(np.polyfit(t, y, 1)[0], rel=1e-9)
    assert slope_of(rows[:4]) is None  # fewer than 5 samples
    assert slope_of([(5.0, float(k)) for k in range(6)]) is None  # no time span


@pytest.mark.parametrize("gaps", [False, True])
def test_the_sliding_slope_equals_the_batch_fit_row_by_row(gaps: bool) -> None:
    """SlidingSlope's running sums against `slope_of` on the same rows after every push:
    20,000 irregular steps ten hours into a flight, at heights far from zero; with gaps
    longer than the window (it empties and starts afresh) or without (only the rebuild
    keeps the sums' rounding from growing: 40,000 updates)."""
    rng = np.random.default_rng(7 + gaps)
    fit, pushed = SlidingSlope(1.0), []
    t, worst, undefined = 36000.0, 0.0, 0
    for _ in range(20000):
        t += 1.5 if gaps and rng.random() < 0.003 else float(rng.choice([0.005, 0.02, 0.05]))
        y = -300.0 + 8.0 * math.sin(0.3 * t) + float(rng.normal(0.0, 0.08))
        fit.push((t, y, 0.0))
        pushed.append((t, y))
        assert list(fit.rows) == [(a, b, 0.0) for a, b in pushed[-300:] if a >= t - 1.0]
        ref, got = slope_of(fit.rows), fit.slope()
        if ref is None:
            assert got is None
            undefined += 1
            continue
        assert got is not None
        worst = max(worst, abs(got - ref))
    assert worst < 1e-9, worst
    assert (undefined > 4) == gaps  # beyond the first four rows: the emptied window
