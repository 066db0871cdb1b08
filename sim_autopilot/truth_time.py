"""When a ground-truth sample was taken, on the local clock, without the reader's delays.

`TruthReader` stamps each HIL_STATE_QUATERNION with its arrival (`wall_s`). The arrival
is late by however long the reader's thread was kept from reading: a thread stalled for
0.1 s reads several samples at once, all stamped with the same instant. Two vehicles'
truths paired by arrival are then up to the stall apart in time, and at 4.6 m/s a 0.12 s
stall reads as a 0.55 m error of the link between them. PX4's own stamp (`t_s`, its boot
clock) is not delayed, but each instance has its own boot, and PX4's clock can run a few
per cent off the host's.

`dejitter` maps PX4's clock onto the local one: a line fitted through all (t_s, wall_s)
for the rate, then the smallest arrival delay about that line within `window_s` of each
sample for the offset (the least-delayed samples of any half second mark it; it drifts
slowly), and puts every sample on the mapped line instead of at its arrival.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Sequence
from typing import TypeVar

WINDOW_S = 0.5

S = TypeVar("S")  # a sample with float fields t_s and wall_s (px4_sitl.TruthSample)


def dejitter(samples: Sequence[S], window_s: float = WINDOW_S) -> list[S]:
    """The samples (one vehicle's, any order) sorted by t_s, each with wall_s replaced by
    rate t_s + min(wall_s - rate t_s) over the samples within window_s of it in t_s."""
    if not window_s > 0.0:
        raise ValueError(f"window_s: must be > 0 (got {window_s})")
    ordered = sorted(samples, key=lambda s: s.t_s)  # type: ignore[attr-defined]
    t = [s.t_s for s in ordered]  # type: ignore[attr-defined]
    n = len(ordered)
    rate = _rate(t, [s.wall_s for s in ordered])  # type: ignore[attr-defined]
    lag = [s.wall_s - rate * s.t_s for s in ordered]  # type: ignore[attr-defined]
    low: list[float] = [0.0] * n
    q: deque[int] = deque()  # indices of increasing lag: the window's minimum first
    hi = 0
    for k in range(n):
        while hi < n and t[hi] <= t[k] + window_s:
            while q and lag[q[-1]] >= lag[hi]:
                q.pop()
            q.append(hi)
            hi += 1
        while t[q[0]] < t[k] - window_s:
            q.popleft()
        low[k] = lag[q[0]]
    return [
        dataclasses.replace(s, wall_s=rate * t[k] + low[k])  # type: ignore[type-var]
        for k, s in enumerate(ordered)
    ]


def _rate(t: list[float], wall: list[float]) -> float:
    """Local seconds per PX4 second: the least-squares slope (1 with fewer than 2 stamps)."""
    n = len(t)
    if n < 2:
        return 1.0
    mt, mw = sum(t) / n, sum(wall) / n
    var = sum((x - mt) ** 2 for x in t)
    if var <= 0.0:
        return 1.0
    return sum((x - mt) * (y - mw) for x, y in zip(t, wall, strict=True)) / var
