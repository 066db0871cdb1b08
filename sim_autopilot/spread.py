"""Flight to flight: how closely PX4 repeats a sequence, and the emulator's spread beside it.

Two PX4 flights of the same calibration sequence (same setpoints relative to the start,
same parameters) do not fly the same path: EKF2's estimation error differs from flight to
flight (docs/px4-calibration.md). `px4_spread` measures it: the RMS 3-D difference of the
two true paths, each relative to its own start, over the sequence. It bounds every
prediction: for any one trajectory e and flights p1, p2, the triangle inequality of the
RMS gives max(RMS(e - p1), RMS(e - p2)) >= RMS(p1 - p2) / 2, so no deterministic emulator
can be closer than half PX4's spread to every flight. `emulator_spread` is the same figure
between the emulator's own seeds (its random parts: hover bias, and the estimation error of
sim_autopilot/estimator.py where SIM_EST_* are set): a calibrated emulator spreads as
PX4 does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from sim_autopilot.calibration import SEQ_S, Trace, replay

Samples = Sequence[tuple[float, Sequence[float]]]  # (t [s], NED position [m])


def path_rms(a: Samples, b: Samples, t_end: float = SEQ_S) -> float:
    """RMS distance of paths a and b, each relative to its first sample, at a's samples in
    [0, t_end] (b linearly interpolated)."""
    if len(a) < 2 or len(b) < 2:
        raise ValueError("path_rms: each path needs at least two samples")
    a0, b0 = a[0][1], b[0][1]
    j, sq, n = 0, 0.0, 0
    for t, p in a:
        if t < 0.0 or t > t_end:
            continue
        while j + 2 < len(b) and b[j + 1][0] <= t:
            j += 1
        (ta, pa), (tb, pb) = b[j], b[j + 1]
        f = min(1.0, max(0.0, (t - ta) / (tb - ta))) if tb > ta else 0.0
        q = [pa[k] + f * (pb[k] - pa[k]) for k in range(3)]
        sq += sum(((p[k] - a0[k]) - (q[k] - b0[k])) ** 2 for k in range(3))
        n += 1
    if n == 0:
        raise ValueError(f"path_rms: no sample of the first path inside [0, {t_end}] s")
    return math.sqrt(sq / n)


def truth_path(trace: Trace) -> list[tuple[float, Sequence[float]]]:
    return [(t, p) for t, p, _ in trace.truth]


def px4_spread(flights: Sequence[Sequence[Trace]]) -> dict[str, list[float]]:
    """Per sequence name, the RMS path difference of every pair of PX4 flights."""
    if len(flights) < 2:
        raise ValueError("px4_spread: needs at least two flights")
    names = [tr.name for tr in flights[0]]
    out: dict[str, list[float]] = {}
    for name in names:
        paths = []
        for k, flight in enumerate(flights):
            found = [tr for tr in flight if tr.name == name]
            if not found:
                raise ValueError(f"px4_spread: flight {k} has no sequence {name!r}")
            paths.append(truth_path(found[0]))
        out[name] = [path_rms(a, b) for a, b in itertools.combinations(paths, 2)]
    return out


def emulator_spread(trace: Trace, params: dict[str, float], seeds: Sequence[int]) -> list[float]:
    """The RMS path difference of every pair of the emulator's replays of `trace`, one per
    seed."""
    if len(seeds) < 2:
        raise ValueError("emulator_spread: needs at least two seeds")
    paths = [replay(trace, params, seed=s) for s in seeds]
    return [path_rms(a, b) for a, b in itertools.combinations(paths, 2)]
