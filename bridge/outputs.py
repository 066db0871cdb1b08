"""Where runs are written: `runs/<timestamp>/`, never overwritten without `force`.

Shared by every command that writes results (sim, montecarlo, compare, fly, demo, pil).
JSON is written atomically (temp file + rename) so an aborted run never leaves a torn file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from bridge.provenance import provenance


class OutputExistsError(FileExistsError):
    """The output directory is not empty and `force` was not given."""


def run_dir(out: str | Path | None, force: bool = False, base: str | Path = "runs") -> Path:
    """The directory for this run: `out`, or `base/<UTC timestamp>`; created, checked empty."""
    if out is None:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S_%fZ")
        path = Path(base) / stamp
    else:
        path = Path(out)
    if path.exists() and any(path.iterdir()) and not force:
        raise OutputExistsError(f"--out {path}: directory exists and is not empty (use --force)")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None  # JSON has no inf/NaN; "never" / "does not exist" reads as null
    return x


STAMPED = ("summary.json", "pil.json")  # run summaries: they carry `provenance`


def write_json(path: str | Path, obj: Any) -> Path:
    """Write `obj` as indented JSON (inf/NaN -> null), atomically.

    A run summary (a dict written to one of `STAMPED`) gets a `provenance` field (package,
    version, git commit) unless it has one, so every result names the code that made it.
    """
    path = Path(path)
    if path.name in STAMPED and isinstance(obj, dict) and "provenance" not in obj:
        obj = {**obj, "provenance": provenance()}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(_jsonable(obj), f, indent=2, allow_nan=False)
        f.write("\n")
    os.replace(tmp, path)
    return path


def write_series(path: str | Path, series: dict[str, np.ndarray]) -> Path:
    """Write a run's time series as a compressed .npz (one array per signal)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in series.items()})
    return path
