"""The fuzz harness lives in benchmarks/ (shared with `python -m benchmarks.fuzz`): make the
repository root importable however pytest was started."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = str(Path(__file__).resolve().parents[2])
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
# the end-to-end reliability tests reuse the bridge tests' in-process mission helpers
BRIDGE_TESTS = str(Path(__file__).resolve().parents[1] / "bridge")
if BRIDGE_TESTS not in sys.path:
    sys.path.insert(0, BRIDGE_TESTS)
