"""Figures of the comparative study (paper Fig. stat_comp): bar charts, radar, trajectories.

`bar_charts` gives the paper's four pairs: convergence times T(s_r0), T(s_rho0); RMSE_r,
RMSE_rho; IACE, ISCE; E_A, E_B, grouped by landing angle with one bar per law. A
convergence time of "never" is drawn as a hatched bar up to the run's landing time and
labelled "never". `radar_figure` is the normalised radar chart: the mean of each metric
over the four angles ("never" counted as the landing time), each axis divided by its worst
(largest) value so the worst law sits at 1; a smaller polygon is better.
Functions return Figures (no file I/O here).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from studies.compare import COMPARED, Comparison, means, value
from studies.metrics import EIGHT

COLORS = {"paper": "tab:blue", "baseline": "tab:orange", "smooth": "tab:green"}
PAIRS = {
    "convergence": ("T_s1_s", "T_s2_s"),
    "rmse": ("RMSE_r_m", "RMSE_rho_deg"),
    "effort": ("IACE", "ISCE"),
    "energy": ("E_A", "E_B"),
}
_LABEL = {k: (label, unit) for k, label, unit in EIGHT}


def _bars(ax: plt.Axes, cmp: Comparison, key: str) -> None:
    n = len(cmp.angles)
    width = 0.8 / len(COMPARED)
    x = np.arange(n)
    for i, law in enumerate(COMPARED):
        for j in range(n):
            s = cmp.results[law][j].summary
            v = value(s, key)
            pos = x[j] + (i - (len(COMPARED) - 1) / 2) * width
            if v is None:
                h = float(s["t_end_s"])
                ax.bar(pos, h, width, color="none", edgecolor=COLORS[law], hatch="//")
                ax.text(pos, h, "never", rotation=90, ha="center", va="bottom", fontsize=7)
            else:
                ax.bar(pos, v, width, color=COLORS[law])
    label, unit = _LABEL[key]
    ax.set_xticks(x, [f"{a:g}" for a in cmp.angles_deg])
    ax.set_xlabel("landing angle theta_L [deg]")
    ax.set_ylabel(f"{label} [{unit}]")
    ax.set_title(label)
    ax.grid(axis="y", alpha=0.3)


def bar_charts(cmp: Comparison) -> dict[str, Figure]:
    """The paper's bar charts, two metrics per figure."""
    out = {}
    for name, keys in PAIRS.items():
        fig, axs = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
        for ax, key in zip(axs, keys, strict=True):
            _bars(ax, cmp, key)
        handles = [Patch(color=COLORS[law], label=law) for law in COMPARED]
        handles.append(Patch(facecolor="none", edgecolor="gray", hatch="//",
                             label="never (drawn to the landing time)"))  # fmt: skip
        for ax in axs:  # headroom above the bars for the legend
            ax.set_ylim(top=ax.get_ylim()[1] * 1.3)
            ax.legend(handles=handles, fontsize=7, ncol=2, loc="upper center")
        if name == "convergence":
            fig.suptitle("Convergence times (stay below eps = 0.001 until landing; hatched = "
                         "never, drawn to the landing time)", fontsize=10)  # fmt: skip
        out[name] = fig
    return out


def radar_figure(cmp: Comparison) -> Figure:
    """Normalised radar chart of the mean of the eight metrics (worst = 1 per axis)."""
    m = means(cmp)
    keys = [k for k, _, _ in EIGHT]
    worst = {k: max(m[law][k] for law in COMPARED) for k in keys}
    angles = np.linspace(0.0, 2.0 * math.pi, len(keys), endpoint=False)
    fig = plt.figure(figsize=(7, 7), layout="constrained")
    ax = fig.add_subplot(projection="polar")
    for law in COMPARED:
        vals = np.array([m[law][k] / worst[k] if worst[k] > 0 else 0.0 for k in keys])
        ax.plot(np.r_[angles, angles[0]], np.r_[vals, vals[0]], color=COLORS[law], label=law)
        ax.fill(np.r_[angles, angles[0]], np.r_[vals, vals[0]], color=COLORS[law], alpha=0.12)
    ax.set_xticks(angles, [_LABEL[k][0] for k in keys])
    ax.set_ylim(0.0, 1.05)
    ax.set_title("Normalised radar chart (mean over the four angles; worst = 1; "
                 "never -> landing time)", fontsize=10)  # fmt: skip
    ax.legend(loc="lower right", bbox_to_anchor=(1.15, -0.05))
    return fig


_STYLES = ("-", "--", "-.", ":")


def trajectories_figure(cmp: Comparison) -> Figure:
    """U's trajectories of all three laws at every angle (Y = East across, X = North up)."""
    fig, ax = plt.subplots(figsize=(8, 7), layout="constrained")
    for law in COMPARED:
        for j, res in enumerate(cmp.results[law]):
            s = res.series
            lw = 2.4 if law == "paper" else 1.1  # paper under smooth: they overlap far out
            ax.plot(s["y_u"], s["x_u"], color=COLORS[law], ls=_STYLES[j % len(_STYLES)], lw=lw,
                    label=f"{law} {cmp.angles_deg[j]:g} deg")  # fmt: skip
    ax.plot(0.0, 0.0, "ks", ms=6, label="platform")
    ax.set_xlabel("Y = East [m]")
    ax.set_ylabel("X = North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("Trajectories: paper vs baseline vs smooth")
    return fig


def surfaces_figure(cmp: Comparison) -> Figure:
    """S1 and S2 against time for each law (all angles), symlog scale."""
    fig, axs = plt.subplots(2, len(COMPARED), figsize=(14, 7), layout="constrained",
                            sharex=True)  # fmt: skip
    for i, law in enumerate(COMPARED):
        for j, res in enumerate(cmp.results[law]):
            s = res.series
            for row, key in enumerate(("S1", "S_los")):
                axs[row, i].plot(s["t"], s[key], lw=0.8, ls=_STYLES[j % len(_STYLES)],
                                 label=f"{cmp.angles_deg[j]:g} deg")  # fmt: skip
        for row, (name, unit) in enumerate((("S1", "m/s"), ("S2", "rad/s"))):
            ax = axs[row, i]
            ax.set_yscale("symlog", linthresh=1e-3)
            ax.axhspan(-1e-3, 1e-3, color="gray", alpha=0.2, label="|S| < eps = 0.001")
            ax.set_title(f"{name} ({law})")
            ax.set_ylabel(f"{name} [{unit}]")
            ax.set_xlabel("t [s]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, title="landing angle", title_fontsize=7)
    return fig
