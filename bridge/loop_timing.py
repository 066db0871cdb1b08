"""Where each cycle's wall time goes, and how fast the mission clock ran (summary.json).

`StageTimer` laps the stages of the loop (`perf_counter`): waiting for both vehicles'
telemetry, waiting for the platform state, reading and checking the state, the guidance,
building and sending the setpoints, recording the series and the Rerun frame. `LoopClock`
gives the flight loop's mission (sim) time over its wall time: in lockstep, how many times
real time the whole stack ran.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np


class StageTimer:
    """Per-cycle seconds of each named stage, lap after lap."""

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = {}
        self._t = time.perf_counter()

    def start(self) -> None:
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        """The time since the previous lap (or `start`) goes to `stage`."""
        now = time.perf_counter()
        self.samples.setdefault(stage, []).append(now - self._t)
        self._t = now

    def stats(self) -> dict[str, dict[str, float]]:
        """mean / p50 / p99 / max seconds and the number of laps, per stage."""
        out = {}
        for k, v in self.samples.items():
            a = np.asarray(v)
            out[k] = {
                "mean": float(a.mean()),
                "p50": float(np.percentile(a, 50)),
                "p99": float(np.percentile(a, 99)),
                "max": float(a.max()),
                "total": float(a.sum()),
                "n": int(a.size),
            }
        return out


class LoopClock:
    """Mission time and wall time of the flight loop, from its first cycle."""

    def __init__(self) -> None:
        self.wall0: float | None = None
        self.sim0 = 0.0
        self.cycles = 0

    def cycle(self, sim_s: float) -> None:
        if self.wall0 is None:
            self.wall0, self.sim0 = time.monotonic(), sim_s
        self.cycles += 1

    def as_dict(self, sim_s: float) -> dict[str, Any]:
        if self.wall0 is None:
            return {}
        wall = time.monotonic() - self.wall0
        sim = sim_s - self.sim0
        return {"sim_s": sim, "wall_s": wall, "speed_x": sim / wall if wall > 0 else None,
                "cycles": self.cycles}  # fmt: skip
