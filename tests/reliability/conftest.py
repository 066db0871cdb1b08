"""The fuzz harness lives in benchmarks/ (shared with `python -m benchmarks.fuzz`): make the
repository root importable however pytest was started."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = str(Path(__file__).resolve().parents[2])
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
