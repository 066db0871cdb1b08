"""The paper's figure panels (Fig. stat, Fig. man) from `SimResult` time series.

Each panel function draws every given run on one matplotlib Axes, so the same code makes
the paper's overlays (all cases of a scenario) and a per-case sheet. Functions return
Figures; saving them is the caller's business (no file I/O here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from guidance.sim import SimResult

LINK_EVERY_S = 2.0  # draw the link (A-B segment) every this many seconds


def _label(res: SimResult) -> str:
    return f"{res.case.name} ({res.case.law})"


def _t(res: SimResult) -> np.ndarray:
    return res.series["t"]


def panel_trajectory(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Trajectory of U, A, B and P in the paper frame, the link drawn at intervals."""
    for res in runs:
        s = res.series
        (line,) = ax.plot(s["y_u"], s["x_u"], lw=1.2, label=_label(res))
        ax.plot(s["y_p"], s["x_p"], "k--", lw=0.8)
        step = max(1, round(LINK_EVERY_S / res.case.sim.dt))
        for k in range(0, len(s["t"]), step):
            if np.isfinite(s["x_a"][k]):
                ax.plot([s["y_a"][k], s["y_b"][k]], [s["x_a"][k], s["x_b"][k]],
                        color=line.get_color(), lw=1.5, alpha=0.8)  # fmt: skip
        ax.plot(s["y_p"][-1], s["x_p"][-1], "ks", ms=5)
    ax.set_xlabel("Y = East [m]")
    ax.set_ylabel("X = North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Trajectory (link every {LINK_EVERY_S:.0f} s)")


def panel_surfaces(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Sliding surfaces S1 and S2 (or S3 = theta_dot)."""
    for res in runs:
        name = "S2" if res.case.kind == "stationary" else "S3"
        ax.plot(_t(res), res.series["S1"], lw=1.0, label=f"S1 {res.case.name}")
        ax.plot(_t(res), res.series["S_los"], lw=1.0, ls="--", label=f"{name} {res.case.name}")
    ax.set_xlabel("t [s]")
    ax.set_title("Sliding surfaces")
    ax.set_yscale("symlog", linthresh=1e-2)


def panel_range_heading(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Relative range r and heading angle psi_U."""
    ax2 = ax.twinx()
    for res in runs:
        ax.plot(_t(res), res.series["r"], lw=1.0, label=res.case.name)
        ax2.plot(_t(res), np.degrees(res.series["psi_u"]), lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("r [m]")
    ax2.set_ylabel("psi_U [deg] (dotted)")
    ax.set_title("Range and heading")


def _accel_panel(who: str) -> Callable[[Axes, Sequence[SimResult]], None]:
    def panel(ax: Axes, runs: Sequence[SimResult]) -> None:
        key = {"U": "a_u", "A": "a_a", "B": "a_b"}[who]
        for res in runs:
            ax.plot(_t(res), res.series[f"{key}x"], lw=0.7, label=f"X {res.case.name}")
            ax.plot(_t(res), res.series[f"{key}y"], lw=0.7, ls="--", label=f"Y {res.case.name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("m/s^2")
        ax.set_title(f"Control input to {who} (applied)")

    panel.__doc__ = f"Applied acceleration components of {who}."
    return panel


def panel_speed_u(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Speed of the equivalent agent U."""
    for res in runs:
        ax.plot(_t(res), np.hypot(res.series["vx_u"], res.series["vy_u"]), lw=1.0,
                label=res.case.name)  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("v_U [m/s]")
    ax.set_title("Speed of U")


def _velocity_panel(who: str) -> Callable[[Axes, Sequence[SimResult]], None]:
    def panel(ax: Axes, runs: Sequence[SimResult]) -> None:
        w = who.lower()
        for res in runs:
            ax.plot(_t(res), res.series[f"vx_{w}"], lw=0.8, label=f"X {res.case.name}")
            ax.plot(_t(res), res.series[f"vy_{w}"], lw=0.8, ls="--", label=f"Y {res.case.name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("m/s")
        ax.set_title(f"Velocity components of {who}")

    panel.__doc__ = f"Velocity components of UAV {who}."
    return panel


def panel_link_sliding(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link error e_xi and its sliding surface S_xi."""
    for res in runs:
        ax.plot(_t(res), np.degrees(res.series["e_xi"]), lw=1.0, label=f"e_xi {res.case.name}")
        ax.plot(_t(res), res.series["S_xi"], lw=0.8, ls="--", label=f"S_xi {res.case.name}")
    ax.set_xlabel("t [s]")
    ax.set_title("Link error [deg] and S_xi [rad/s]")


def panel_link_input(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link angular acceleration alpha (applied)."""
    for res in runs:
        ax.plot(_t(res), res.series["alpha"], lw=0.8, label=res.case.name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("alpha [rad/s^2]")
    ax.set_title("Control input to the link")


def panel_link_states(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link angle xi and rate omega."""
    ax2 = ax.twinx()
    for res in runs:
        ax.plot(_t(res), np.degrees(res.series["xi"]), lw=1.0, label=res.case.name)
        ax2.plot(_t(res), res.series["omega"], lw=0.7, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("xi [deg]")
    ax2.set_ylabel("omega [rad/s] (dotted)")
    ax.set_title("Link states")


PANELS: dict[str, Callable[[Axes, Sequence[SimResult]], None]] = {
    "trajectory": panel_trajectory,
    "sliding_surfaces": panel_surfaces,
    "range_heading": panel_range_heading,
    "accel_U": _accel_panel("U"),
    "accel_A": _accel_panel("A"),
    "accel_B": _accel_panel("B"),
    "speed_U": panel_speed_u,
    "velocity_A": _velocity_panel("A"),
    "velocity_B": _velocity_panel("B"),
    "link_sliding": panel_link_sliding,
    "link_input": panel_link_input,
    "link_states": panel_link_states,
}


def panel_figure(name: str, runs: Sequence[SimResult]) -> Figure:
    """One paper panel with every run overlaid."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    PANELS[name](ax, runs)
    if len(runs) <= 6:
        ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def sheet_figure(runs: Sequence[SimResult], title: str = "") -> Figure:
    """All twelve panels on one sheet (4 x 3), as the paper's Fig. stat / Fig. man."""
    cols = 3
    rows = math.ceil(len(PANELS) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(16, 4.0 * rows), dpi=90)
    for ax, (_name, fn) in zip(axes.flat, PANELS.items(), strict=False):
        fn(ax, runs)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
