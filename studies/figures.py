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


def _t(res: SimResult) -> np.ndarray:
    return res.series["t"]


def _runs(runs: Sequence[SimResult]) -> list[tuple[tuple[str, str], str, SimResult]]:
    """((colour of trace 1, of trace 2), case suffix for labels, run) for each run.

    One run: its two traces in two colours (solid/dashed too), no suffix. Several runs: one
    colour per run, the traces told apart by line style, the case named in each label.
    """
    if len(runs) == 1:
        return [(("C0", "C1"), "", runs[0])]
    return [((f"C{i % 10}",) * 2, f" {r.case.name}", r) for i, r in enumerate(runs)]


def legend(ax: Axes, *twins: Axes, fontsize: float = 7) -> None:
    """One legend naming every labelled line of `ax` and its twin axes (labels deduplicated).

    Drawn on the top-most axes so no twin's lines cover it.
    """
    seen: dict[str, object] = {}
    for a in (ax, *twins):
        for h, label in zip(*a.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    if seen:
        (twins[-1] if twins else ax).legend(
            list(seen.values()), list(seen), fontsize=fontsize, ncol=1 if len(seen) <= 6 else 2,
            loc="best", framealpha=0.8,
        )  # fmt: skip


def panel_trajectory(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Trajectory of U, A, B and P in the paper frame, the link drawn at intervals."""
    for (color, color2), who, res in _runs(runs):
        s = res.series
        ax.plot(s["y_u"], s["x_u"], lw=1.2, color=color, label=f"U{who}")
        ax.plot(s["y_p"], s["x_p"], "k--", lw=0.8, label="P (platform)")
        step = max(1, round(LINK_EVERY_S / res.case.sim.dt))
        k = [i for i in range(0, len(s["t"]), step) if np.isfinite(s["x_a"][i])]
        nan = np.full(len(k), np.nan)  # one line of segments A-B, NaN-separated
        ys = np.column_stack([s["y_a"][k], s["y_b"][k], nan]).ravel()
        xs = np.column_stack([s["x_a"][k], s["x_b"][k], nan]).ravel()
        ax.plot(ys, xs, ".-", color=color2, lw=1.5, ms=3, alpha=0.6, label="link A-B")
        ax.plot(s["y_p"][-1], s["x_p"][-1], "ks", ms=5, label="P at the end")
    ax.set_xlabel("Y = East [m]")
    ax.set_ylabel("X = North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Trajectory (link every {LINK_EVERY_S:.0f} s)")
    legend(ax)


def panel_surfaces(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Sliding surfaces S1 (eq:sr) and S2 (ch8_eq:s_theta) or S3 = theta_dot."""
    names = set()
    for (color, color2), who, res in _runs(runs):
        name = "S2" if res.case.kind == "stationary" else "S3"
        names.add(name)
        ax.plot(_t(res), res.series["S1"], lw=1.0, color=color, label=f"S1{who}")
        ax.plot(_t(res), res.series["S_los"], lw=1.0, ls="--", color=color2, label=f"{name}{who}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"S1 [m/s], {'/'.join(sorted(names)) or 'S2'} [rad/s]")
    ax.set_title("Sliding surfaces (S1 solid, S2/S3 dashed)")
    ax.set_yscale("symlog", linthresh=1e-2)
    legend(ax)


def panel_range_heading(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Relative range r and heading angle psi_U."""
    ax2 = ax.twinx()
    for (color, color2), who, res in _runs(runs):
        ax.plot(_t(res), res.series["r"], lw=1.0, color=color, label=f"r{who}")
        ax2.plot(_t(res), np.degrees(res.series["psi_u"]), lw=0.8, ls=":", color=color2,
                 label=f"psi_U{who}")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("r [m] (solid)")
    ax2.set_ylabel("psi_U [deg] (dotted)")
    ax.set_title("Range and heading")
    legend(ax, ax2)


def _accel_panel(who: str) -> Callable[[Axes, Sequence[SimResult]], None]:
    def panel(ax: Axes, runs: Sequence[SimResult]) -> None:
        key = {"U": "a_u", "A": "a_a", "B": "a_b"}[who]
        for (color, color2), case, res in _runs(runs):
            ax.plot(_t(res), res.series[f"{key}x"], lw=0.7, color=color,
                    label=f"a_X north{case}")  # fmt: skip
            ax.plot(_t(res), res.series[f"{key}y"], lw=0.7, ls="--", color=color2,
                    label=f"a_Y east{case}")  # fmt: skip
        ax.set_xlabel("t [s]")
        ax.set_ylabel("acceleration [m/s^2]")
        ax.set_title(f"Control input to {who} (applied)")
        legend(ax)

    panel.__doc__ = f"Applied acceleration components of {who} (a_X north, a_Y east)."
    return panel


def panel_speed_u(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Speed of the equivalent agent U."""
    for (color, _), who, res in _runs(runs):
        ax.plot(_t(res), np.hypot(res.series["vx_u"], res.series["vy_u"]), lw=1.0, color=color,
                label=f"v_U{who}")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("v_U [m/s]")
    ax.set_title("Speed of U")
    if len(runs) > 1:
        legend(ax)


def _velocity_panel(who: str) -> Callable[[Axes, Sequence[SimResult]], None]:
    def panel(ax: Axes, runs: Sequence[SimResult]) -> None:
        w = who.lower()
        for (color, color2), case, res in _runs(runs):
            ax.plot(_t(res), res.series[f"vx_{w}"], lw=0.8, color=color,
                    label=f"v_X north{case}")  # fmt: skip
            ax.plot(_t(res), res.series[f"vy_{w}"], lw=0.8, ls="--", color=color2,
                    label=f"v_Y east{case}")  # fmt: skip
        ax.set_xlabel("t [s]")
        ax.set_ylabel("velocity [m/s]")
        ax.set_title(f"Velocity components of {who}")
        legend(ax)

    panel.__doc__ = f"Velocity components of UAV {who} (v_X north, v_Y east)."
    return panel


def panel_link_sliding(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link error e_xi and its sliding surface S_xi."""
    for (color, color2), who, res in _runs(runs):
        ax.plot(_t(res), np.degrees(res.series["e_xi"]), lw=1.0, color=color,
                label=f"e_xi [deg]{who}")  # fmt: skip
        ax.plot(_t(res), res.series["S_xi"], lw=0.8, ls="--", color=color2,
                label=f"S_xi [rad/s]{who}")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("e_xi [deg], S_xi [rad/s]")
    ax.set_title("Link error and sliding surface")
    legend(ax)


def panel_link_input(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link angular acceleration alpha (applied)."""
    for (color, _), who, res in _runs(runs):
        ax.plot(_t(res), res.series["alpha"], lw=0.8, color=color, label=f"alpha{who}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("alpha [rad/s^2]")
    ax.set_title("Control input to the link")
    if len(runs) > 1:
        legend(ax)


def panel_link_states(ax: Axes, runs: Sequence[SimResult]) -> None:
    """Link angle xi and rate omega."""
    ax2 = ax.twinx()
    for (color, color2), who, res in _runs(runs):
        ax.plot(_t(res), np.degrees(res.series["xi"]), lw=1.0, color=color, label=f"xi{who}")
        ax2.plot(_t(res), res.series["omega"], lw=0.7, ls=":", color=color2,
                 label=f"omega{who}")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("xi [deg] (solid)")
    ax2.set_ylabel("omega [rad/s] (dotted)")
    ax.set_title("Link states")
    legend(ax, ax2)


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
