"""PX4's flight-to-flight spread and the emulator's seed-to-seed spread
(sim_autopilot/spread.py): the path metric, the bound it puts on any prediction, and
the emulator's spread growing with its estimation error."""

from __future__ import annotations

import math
import random
from statistics import median

import pytest

from sim_autopilot.calibration import SEQ_S, Trace, _absolute, emulator_params, seq_vel_step
from sim_autopilot.config import SIH_ESTIMATOR
from sim_autopilot.spread import emulator_spread, path_rms, px4_spread


def _path(fn, dt: float = 0.02, t0: float = 0.0) -> list[tuple[float, tuple[float, ...]]]:
    n = round(SEQ_S / dt)
    return [(t0 + k * dt, fn(t0 + k * dt)) for k in range(n + 1)]


def test_the_path_metric_is_relative_to_each_start() -> None:
    a = _path(lambda t: (3.0 * t, 0.0, -5.0))
    assert path_rms(a, a) == 0.0
    moved = _path(lambda t: (3.0 * t + 40.0, -7.0, -2.0))  # the same path elsewhere
    assert path_rms(a, moved) == pytest.approx(0.0, abs=1e-12)
    # b drifts east at 0.1 m/s: RMS of 0.1 t over [0, 10] s is 0.1 * 10 / sqrt(3)
    b = _path(lambda t: (3.0 * t, 0.1 * t, -5.0), dt=0.013)  # other sample times
    assert path_rms(a, b) == pytest.approx(1.0 / math.sqrt(3.0), rel=1e-3)


def test_no_one_trajectory_is_closer_than_half_the_spread_to_both_flights() -> None:
    rng = random.Random(4)
    for _ in range(200):
        c = [[rng.gauss(0.0, 1.0) for _ in range(3)] for _ in range(3)]

        def make(w: list[float]):
            return _path(lambda t: tuple(w[i] * t + math.sin(w[i] * t) for i in range(3)))

        p1, p2, e = make(c[0]), make(c[1]), make(c[2])
        assert max(path_rms(e, p1), path_rms(e, p2)) >= path_rms(p1, p2) / 2.0 - 1e-9


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="path_rms: each path"):
        path_rms([(0.0, (0.0, 0.0, 0.0))], _path(lambda t: (t, 0.0, 0.0)))
    with pytest.raises(ValueError, match="px4_spread: needs at least two"):
        px4_spread([[]])
    with pytest.raises(ValueError, match="emulator_spread: needs at least two seeds"):
        emulator_spread(_trace(), emulator_params(), [0])


def _trace() -> Trace:
    """The velocity-step sequence as sent, from a hover 5 m up (no PX4 needed)."""
    start = (0.0, 0.0, -5.0)
    tr = Trace("vel_step", 0.0, start)
    tr.sent = [(k * 0.02, _absolute(seq_vel_step(k * 0.02), start)) for k in range(501)]
    tr.truth = [(0.0, start, (0.0, 0.0, 0.0))]
    return tr


def test_the_emulator_spreads_with_its_estimation_error() -> None:
    tr = _trace()
    exact = {**emulator_params(), "SIM_BIAS_STD": 0.0}
    assert emulator_spread(tr, exact, [0, 1, 2]) == [0.0, 0.0, 0.0]  # nothing random left
    stock = median(emulator_spread(tr, emulator_params(), range(6)))
    sih = median(emulator_spread(tr, {**emulator_params(), **SIH_ESTIMATOR}, range(6)))
    # a velocity error of 0.2 m/s, correlated over 1.7 s, moves the path by metres in 10 s;
    # the hover bias alone, taken out by the velocity loop's integrator, by tenths
    assert stock < 0.3 and sih > 0.5 and sih > 3.0 * stock, (stock, sih)


def _flight_file(path, drift_east: float) -> str:
    """A saved 'PX4 flight' of the velocity step: 3 m/s north, drifting east."""
    from sim_autopilot.calibration import save_traces

    tr = _trace()
    tr.truth = [
        (k * 0.02, (3.0 * k * 0.02, drift_east * k * 0.02, -5.0), (3.0, drift_east, 0.0))
        for k in range(501)
    ]
    save_traces(str(path), [tr], {})
    return str(path)


def test_the_command_line_reports_the_spread_of_saved_flights(tmp_path) -> None:
    import json

    from sim_autopilot.calibration_cli import main

    files = [_flight_file(tmp_path / f"f{k}.json", d) for k, d in enumerate((0.0, 0.1, 0.3))]
    out = tmp_path / "figures.json"
    assert (
        main([*(a for f in files for a in ("--load", f)), "--seeds", "3", "--json", str(out)]) == 0
    )
    row = json.loads(out.read_text())["spread"]["vel_step"]
    # three flights, three pairs; the east drifts differ by 0.1, 0.3 and 0.2 m/s
    want = sorted(d * 10.0 / math.sqrt(3.0) for d in (0.1, 0.3, 0.2))
    assert sorted(row["px4_pairs_m"]) == pytest.approx(want, rel=1e-3)
    assert row["bound_m"] == pytest.approx(max(want) / 2.0, rel=1e-3)
    assert len(row["prediction_m"]) == 3 and len(row["emulator_seeds_m"]) == 3
    assert median(row["emulator_sih_estimator_seeds_m"]) > median(row["emulator_seeds_m"])
