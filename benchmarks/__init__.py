"""`make bench` (`python -m benchmarks`): timing of the guidance step, the batched simulator
and the Monte Carlo studies against the single-run simulator (issue 3's targets)."""
