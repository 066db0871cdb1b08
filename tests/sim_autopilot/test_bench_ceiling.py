"""The lockstep ceiling of `make bench` (benchmarks.stack.ceiling) measures what it says:
the emulator's own process advances the world exactly one step per answered pair of
positions, so its mission time is the number of rounds times the step."""

from __future__ import annotations

from benchmarks.stack import ceiling


def test_the_ceiling_steps_the_world_once_per_answer() -> None:
    r = ceiling(steps=200)
    assert "error" not in r, r
    assert abs(r["sim_s"] - 200 * 0.01) < 1e-9, r  # 200 rounds of 10 ms, none skipped
    assert r["wall_s"] > 0.0, r
