"""Figures of a Monte Carlo study (paper Fig. mone_carlo_diff_landing_angle / _initial_condition).

`panels_figure` is the paper's four panels per case: all trajectories (decimated, from
`RunRecord.traj`), landing-angle error per run, final range per run and final link error
per run; `histograms_figure` adds the distributions. Failed runs are drawn in red and the
the tolerances of docs/simulation.md as dashed lines. Functions return Figures (no file I/O here).
Plots use the paper's drawing convention of `studies.figures`: Y = East across, X = North up.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from studies.montecarlo import MonteCarloResult, failure_reasons


def _x_axis(result: MonteCarloResult) -> tuple[np.ndarray, str]:
    """Per-run abscissa: theta_L when it is the only sampled field (case 1), else the index."""
    recs = result.records
    if list(result.spec.sample) == ["landing_angle_deg"]:
        return np.array(
            [r.sample["landing_angle_deg"] for r in recs]
        ), "landing angle theta_L [deg]"
    return np.array([r.index for r in recs], dtype=float), "run [index]"


def _failed(result: MonteCarloResult) -> np.ndarray:
    tol = result.spec.tolerances
    return np.array([bool(failure_reasons(r.summary, tol)) for r in result.records])


def _values(result: MonteCarloResult, key: str) -> np.ndarray:
    return np.array(
        [np.nan if r.summary[key] is None else r.summary[key] for r in result.records], dtype=float
    )


def panel_trajectories(ax: Axes, result: MonteCarloResult) -> None:
    """Every kept trajectory of U, start points marked, the platform as a square."""
    failed = _failed(result)
    shown = 0
    named: set[str] = set()

    def once(label: str) -> str:  # one legend entry per kind of trace
        first = label not in named
        named.add(label)
        return label if first else "_nolegend_"

    for r, bad in zip(result.records, failed, strict=True):
        if r.traj is None or len(r.traj) == 0:
            continue
        shown += 1
        color = "tab:red" if bad else "tab:blue"
        ax.plot(r.traj[:, 1], r.traj[:, 0], lw=0.4, alpha=0.35 if not bad else 0.9, color=color,
                label=once("U, failed run" if bad else "U, run within tolerance"))  # fmt: skip
        ax.plot(r.traj[0, 1], r.traj[0, 0], ".", ms=2, color="k", alpha=0.5, label=once("start"))
    p_p = result.records[0].summary["initial"]["p_p_m"] if result.records else [0.0, 0.0]
    ax.plot(p_p[1], p_p[0], "ks", ms=6, label="platform")
    ax.set_xlabel("Y = East [m]")
    ax.set_ylabel("X = North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Trajectories ({shown} of {len(result.records)} runs)")
    ax.legend(fontsize=7, loc="best")


def panel_per_run(
    ax: Axes,
    result: MonteCarloResult,
    key: str,
    title: str,
    ylabel: str,
    tol: float | None = None,
) -> None:
    """One terminal quantity per run; failed runs in red; +-tol dashed."""
    x, xlabel = _x_axis(result)
    y = _values(result, key)
    bad = _failed(result)
    ax.plot(x[~bad], y[~bad], ".", ms=3, color="tab:blue", label="run within tolerance")
    if bad.any():
        ax.plot(x[bad], y[bad], "x", ms=5, color="tab:red", label=f"failed run ({int(bad.sum())})")
    if tol is not None:
        for s, label in ((-tol, f"tolerance ±{tol:g}"), (tol, "_nolegend_")):
            ax.axhline(s, ls="--", lw=0.8, color="gray", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def panels_figure(result: MonteCarloResult, title: str = "") -> Figure:
    """The paper's four panels of one Monte Carlo case."""
    tol = result.spec.tolerances
    fig, axs = plt.subplots(2, 2, figsize=(11, 9), layout="constrained")
    panel_trajectories(axs[0, 0], result)
    panel_per_run(axs[0, 1], result, "landing_angle_error_deg", "Landing angle error",
                  "theta_L error [deg]", tol["landing_angle_error_deg"])  # fmt: skip
    panel_per_run(axs[1, 0], result, "r_final_m", "Final value of range", "r [m]")
    r_land = result.params.get("sim", {}).get("r_land")
    if r_land is not None:
        axs[1, 0].axhline(r_land, ls=":", lw=1.0, color="tab:green",
                          label=f"landing radius {r_land:g} m")  # fmt: skip
        axs[1, 0].legend(fontsize=7, loc="best")
    panel_per_run(axs[1, 1], result, "link_error_deg", "Final value of link orientation error",
                  "e_xi [deg]", tol["link_error_deg"])  # fmt: skip
    fig.suptitle(title or f"{result.spec.name} ({result.spec.law}, {len(result.records)} runs)")
    return fig


HISTOGRAMS = (
    ("t_land_s", "landing time", "s", False),
    ("touchdown_speed_mps", "touchdown speed", "m/s", False),
    ("landing_angle_error_deg", "|landing angle error|", "deg", True),
    ("los_error_deg", "|LOS error|", "deg", True),
    ("link_error_deg", "|link error|", "deg", True),
    ("r_final_m", "final range", "m", False),
)


def histograms_figure(result: MonteCarloResult, bins: int = 40) -> Figure:
    """Distributions of the landing time, touchdown speed and terminal errors."""
    fig, axs = plt.subplots(2, 3, figsize=(13, 7), layout="constrained")
    for ax, (key, label, unit, absolute) in zip(axs.flat, HISTOGRAMS, strict=True):
        y = _values(result, key)
        y = np.abs(y) if absolute else y
        y = y[np.isfinite(y)]
        if y.size:
            ax.hist(y, bins=bins, color="tab:blue", alpha=0.8)
            ax.axvline(float(np.max(y)), color="tab:red", lw=0.8, ls="--", label="worst run")
            ax.legend(fontsize=8)
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel("runs")
        ax.set_title(f"{label} (n = {y.size})")
    fig.suptitle(f"{result.spec.name} ({result.spec.law}): distributions")
    return fig
