"""The recording: every cycle's row reaches the .rrd, and a batch's sends are spread over
the cycles after it (bridge.recorder)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from bridge.recorder import POINTS, SCALARS, VECTORS, Recorder


def test_every_row_is_recorded_and_no_cycle_sends_a_whole_batch(tmp_path: Path) -> None:
    path = tmp_path / "engagement.rrd"
    rec = Recorder(path, flush_every=10, sends_per_cycle=3)
    sends: list[int] = []
    real = rec.rec.send_columns

    def counted(*a: object, **k: object) -> None:
        sends[-1] += 1
        real(*a, **k)

    rec.rec.send_columns = counted
    n = 95
    for i in range(n):
        sends.append(0)
        p = {k: np.array([i, j, -5.0]) for j, k in enumerate(POINTS)}
        rec.cycle(0.01 * i, p, {"S1": float(i)}, {"a_U": np.array([i, -i])})
    entities = len(POINTS) + 1 + len(SCALARS) + len(VECTORS)
    assert max(sends) <= 3
    assert sum(sends) > 0  # the batches went out while flying, not only at the end
    sends.append(0)
    rec.close()
    assert sum(sends) == entities * 10  # 9 full batches and the last 5 rows: one send each
    s1: list[float] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/series/S1" and not chunk.is_static:
            for col in chunk.to_record_batch().column("Scalars:scalars").to_pylist():
                s1 += col
    assert sorted(s1) == [float(i) for i in range(n)]
