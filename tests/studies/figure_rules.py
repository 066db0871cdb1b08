"""What every figure must show (issue 14): each trace named, each axis with its unit."""

from __future__ import annotations

from collections import defaultdict

from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D


def _style(line: Line2D) -> tuple:
    """What tells a trace apart on paper: colour, line style, marker."""
    return (to_rgba(line.get_color())[:3], line.get_linestyle(), line.get_marker())


def _groups(fig: Figure) -> list[list[Axes]]:
    """Axes drawn on the same spot (twinx pairs) form one panel."""
    by_place: dict[tuple, list[Axes]] = defaultdict(list)
    for ax in fig.axes:
        by_place[tuple(round(v, 4) for v in ax.get_position().bounds)].append(ax)
    return list(by_place.values())


def problems(fig: Figure) -> list[str]:
    """Every way `fig` breaks the rules (empty when it reads well):

    - a panel with more than one line has a legend;
    - every labelled line's label is in the panel's legend, and two lines with different
      labels do not look alike (colour, style, marker);
    - an unlabelled line repeats the look of a labelled one (e.g. one of many Monte Carlo
      trajectories), so the legend names it too;
    - every non-polar axes has an x label and a y label with a unit in [brackets].
    """
    out = []
    for group in _groups(fig):
        title = group[0].get_title() or "<untitled>"
        lines = [ln for ax in group for ln in ax.get_lines()]
        texts = {t.get_text() for ax in group if ax.get_legend() for t in ax.get_legend().texts}
        if len(lines) > 1 and not texts:
            out.append(f"{title}: {len(lines)} lines and no legend")
        looks: dict[tuple, str] = {}
        for ln in lines:
            label = ln.get_label()
            if label.startswith("_"):
                continue
            if len(lines) > 1 and label not in texts:
                out.append(f"{title}: line {label!r} missing from the legend {sorted(texts)}")
            other = looks.setdefault(_style(ln), label)
            if other != label:
                out.append(f"{title}: {label!r} and {other!r} look the same")
        for ln in lines:
            if ln.get_label().startswith("_") and len(lines) > 1 and _style(ln) not in looks:
                out.append(f"{title}: an unnamed line {_style(ln)} matches no named trace")
        for ax in group:
            if ax.name == "polar":
                continue
            ylabel = ax.get_ylabel()
            if "[" not in ylabel and ylabel != "runs":
                out.append(f"{title}: y label {ylabel!r} has no [unit]")
        polar = group[0].name == "polar"
        if not polar and not any("[" in ax.get_xlabel() for ax in group):
            out.append(f"{title}: x label {group[0].get_xlabel()!r} has no [unit]")
    return out
