"""Ground-truth samples put back on the local clock by PX4's stamps
(sim_autopilot/truth_time.py): a reader's stall no longer shifts a vehicle's truth in
time, and so no longer reads as a stretched link."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import pytest

from sim_autopilot.truth_time import dejitter

SPEED = 4.6  # m/s east, both vehicles, 2 m apart north


@dataclass(frozen=True)
class Sample:
    t_s: float  # PX4's stamp (its boot clock)
    wall_s: float  # arrival on the local clock
    east: float


def _flight(boot_offset: float, stall_at: float | None, seed: int) -> list[Sample]:
    """50 Hz for 20 s; PX4's clock 2.4 % slow; arrival 1-4 ms late, and for one 0.15 s
    stall of the reader every sample in it arrives at its end."""
    rng = random.Random(seed)
    out = []
    for k in range(1000):
        wall = 100.0 + 0.02 * k  # when the sample was taken, local clock
        t_px4 = boot_offset + 0.976 * (wall - 100.0)
        arrive = wall + rng.uniform(0.001, 0.004)
        if stall_at is not None and stall_at <= wall < stall_at + 0.15:
            arrive = stall_at + 0.15 + 0.001
        out.append(Sample(t_px4, arrive, SPEED * (wall - 100.0)))
    return out


def _worst_link_error(a: list[Sample], b: list[Sample]) -> float:
    worst = 0.0
    for s in a[50:-50]:
        j = next(i for i, x in enumerate(b) if x.wall_s >= s.wall_s)
        p, q = b[j - 1], b[j]
        f = (s.wall_s - p.wall_s) / (q.wall_s - p.wall_s) if q.wall_s > p.wall_s else 0.0
        east_b = p.east + f * (q.east - p.east)
        worst = max(worst, abs(math.hypot(2.0, s.east - east_b) - 2.0))
    return worst


def test_a_stalled_reader_no_longer_stretches_the_link() -> None:
    a = _flight(boot_offset=7.0, stall_at=None, seed=1)
    b = _flight(boot_offset=31.5, stall_at=108.0, seed=2)  # another instance, another boot
    by_arrival = _worst_link_error(a, b)
    fixed = _worst_link_error(dejitter(a), dejitter(b))
    assert by_arrival > 0.1  # 0.15 s at 4.6 m/s, seen through a 2 m link
    assert fixed < 0.01, fixed
    # every sample within a few ms of when it was taken
    for k, s in enumerate(dejitter(b)):
        assert abs(s.wall_s - (100.0 + 0.02 * k)) < 0.006, (k, s)


def test_order_and_bad_window() -> None:
    a = _flight(0.0, None, 3)
    shuffled = a[::-1]
    assert [s.t_s for s in dejitter(shuffled)] == sorted(s.t_s for s in a)
    assert dejitter([]) == []
    with pytest.raises(ValueError, match="window_s: must be > 0"):
        dejitter(a, window_s=0.0)
