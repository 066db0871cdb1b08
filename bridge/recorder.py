"""The engagement in Rerun: a .rrd file by default, a spawned or remote viewer on request.

Entities (3D in the common NED frame, view coordinates FRD = North, East, Down):
`/world/A`, `/world/B`, `/world/U`, `/world/P` (one point per cycle), `/world/link` (A-B
segment), `/world/trail/{U,A,B,P}` (paths, refreshed every second and at the end);
time series under `/series/...`: S1, S_los (S2 or S3), S_xi, r, theta_deg, rho_deg,
e_xi_deg, link_error_m, a_U, a_A, a_B (x, y), altitude, the terminal gate's height_m,
attempt, descending, v_rel_mps and the prediction horizon_s; `/events` the state machine's
transitions as text; `/provenance` the package version and git commit (static).
Timelines: `t` (engagement time, vehicle clock) and `cycle`.

Per-cycle rows are buffered and sent columnar (`send_columns`) once per `flush_every`
cycles: one call per entity instead of one per entity per cycle, which keeps the 100 Hz
loop's recording cost to microseconds. A batch's calls (22 entities, ~10 ms together) are
spread over the following cycles, `sends_per_cycle` at a time, so no real-time cycle
pays for a whole batch. The sinks (file, spawned viewer, remote viewer) are
set together before anything is logged, so `--connect` and `--spawn` stream live while the
file is still written.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from bridge.provenance import provenance

SCALARS = (
    "S1",
    "S_los",
    "S_xi",
    "r",
    "theta_deg",
    "rho_deg",
    "e_xi_deg",
    "link_error_m",
    "alt_m",
    # the terminal gate (NaN before it): height above the deck, attempt number, 1 while
    # descending, the relative speed it judges; the prediction horizon of the vehicles
    "height_m",
    "attempt",
    "descending",
    "v_rel_mps",
    "horizon_s",
)
VECTORS = ("a_U", "a_A", "a_B")
POINTS = ("A", "B", "U", "P")
SPAWN_PORT = 9876  # the port of a viewer started by --spawn (Rerun's default)


def blueprint() -> rrb.Blueprint:
    """A top-down spatial view beside the time series and the event log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="engagement (top-down, NED)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/series", name="surfaces, errors, commands"),
                rrb.TextLogView(origin="/events", name="state machine"),
                row_shares=[3, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


class Recorder:
    """Buffers one row per guidance cycle and writes it to Rerun in columns."""

    def __init__(
        self,
        path: str | Path | None,
        name: str = "tandem-lift",
        spawn: bool = False,
        connect: str | None = None,
        flush_every: int = 100,
        sends_per_cycle: int = 3,
    ) -> None:
        self.rec = rr.RecordingStream(name)
        self.path = Path(path) if path is not None else None
        # every destination at once: each of save / spawn / connect_grpc alone would replace
        # the one before (the file then stays empty while a viewer is connected)
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if self.path is not None:
            sinks.append(rr.FileSink(str(self.path)))
        if spawn:
            self.rec.spawn(port=SPAWN_PORT, connect=False)  # a local viewer (needs a display)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"))
        if connect:
            sinks.append(rr.GrpcSink(connect))
        if sinks:
            self.rec.set_sinks(*sinks, default_blueprint=blueprint())
        self.rec.log("/world", rr.ViewCoordinates.FRD, static=True)
        # which code made this recording (package version, git commit)
        self.rec.log(
            "/provenance",
            rr.TextDocument(json.dumps(provenance(), indent=2), media_type="text/plain"),
            static=True,
        )
        for key in VECTORS:
            self.rec.log(f"/series/{key}", rr.SeriesLines(names=["x", "y"]), static=True)
        colors = {"A": (230, 80, 60), "B": (60, 120, 230), "U": (240, 200, 40), "P": (40, 200, 90)}
        self.colors = colors
        self.flush_every = flush_every
        self.sends_per_cycle = sends_per_cycle
        self._pending: deque[Callable[[], None]] = deque()  # a batch's sends, not yet made
        self._rows: list[dict[str, np.ndarray | float]] = []
        self._trail: dict[str, list[np.ndarray]] = {k: [] for k in POINTS}
        self.cycles = 0

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        """A state-machine transition or a safety reason, at engagement time t."""
        self.rec.set_time("t", duration=float(t))
        self.rec.log("/events", rr.TextLog(text, level=level))

    def cycle(
        self,
        t: float,
        points: dict[str, np.ndarray],
        scalars: dict[str, float],
        vectors: dict[str, np.ndarray],
    ) -> None:
        """One guidance cycle: positions (common NED), scalars, 2-vectors."""
        row: dict[str, np.ndarray | float] = {"t": float(t), "cycle": self.cycles}
        for k in POINTS:
            row[f"p_{k}"] = np.asarray(points[k], dtype=float)
            self._trail[k].append(row[f"p_{k}"])
        for k in SCALARS:
            row[k] = float(scalars.get(k, np.nan))
        for k in VECTORS:
            row[k] = np.asarray(vectors.get(k, (np.nan, np.nan)), dtype=float)
        self._rows.append(row)
        self.cycles += 1
        if len(self._rows) >= self.flush_every:
            self._batch()
        for _ in range(min(self.sends_per_cycle, len(self._pending))):
            self._pending.popleft()()

    def flush(self, final: bool = False) -> None:
        """Send everything buffered now (the rows as columns; the trails refreshed)."""
        self._batch(final)
        while self._pending:
            self._pending.popleft()()
        if final:
            for k in POINTS:
                self.rec.log(
                    f"/world/{k}",
                    rr.Points3D.from_fields(colors=[self.colors[k]], radii=[0.3]),
                    static=True,
                )

    def _batch(self, final: bool = False) -> None:
        """The buffered rows as one send per entity, queued (`_pending`: each builds its
        columns when it runs); every tenth batch, and the last, also refreshes the trails."""
        if self._rows:
            rows, self._rows = self._rows, []
            idx = [
                rr.TimeColumn("t", duration=np.array([r["t"] for r in rows])),
                rr.TimeColumn("cycle", sequence=np.array([r["cycle"] for r in rows])),
            ]

            def points(k: str) -> object:
                return rr.Points3D.columns(positions=np.stack([r[f"p_{k}"] for r in rows]))

            def link() -> object:
                ab = np.stack([np.stack([r["p_A"], r["p_B"]]) for r in rows])
                return rr.LineStrips3D.columns(strips=list(ab))

            def scalars(k: str) -> object:
                return rr.Scalars.columns(scalars=np.array([r[k] for r in rows]))

            def vectors(k: str) -> object:
                return rr.Scalars.columns(scalars=np.stack([r[k] for r in rows]))

            for k in POINTS:
                self._send(f"/world/{k}", idx, lambda k=k: points(k))
            self._send("/world/link", idx, link)
            for k in SCALARS:
                self._send(f"/series/{k}", idx, lambda k=k: scalars(k))
            for k in VECTORS:
                self._send(f"/series/{k}", idx, lambda k=k: vectors(k))
        if self._trail["U"] and (final or self.cycles % (self.flush_every * 10) < self.flush_every):
            for k in POINTS:
                path = np.stack(self._trail[k])[:: max(1, len(self._trail[k]) // 2000)]
                strip = rr.LineStrips3D([path], colors=[self.colors[k]], radii=[0.05])
                self._pending.append(
                    lambda k=k, strip=strip: self.rec.log(f"/world/trail/{k}", strip, static=True)
                )

    def _send(self, entity: str, idx: list[rr.TimeColumn], columns: Callable[[], object]) -> None:
        """Queue one entity's columns (built by `columns` when sent)."""
        self._pending.append(lambda: self.rec.send_columns(entity, indexes=idx, columns=columns()))

    def close(self) -> None:
        self.flush(final=True)
        self.rec.flush()
        self.rec.disconnect()
