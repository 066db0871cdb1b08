"""Studies of the guidance laws: Monte Carlo, the comparison with the baseline, the metrics
and the figures. Pure computation over `guidance` (figures render with matplotlib; the
command line writes the files)."""
