"""Plain-text tables of run summaries (docs/summary-schema.md) for the terminal and Markdown."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def _f(x: Any, fmt: str = ".3f") -> str:
    if x is None:
        return "never" if fmt == "t" else "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if fmt == "t":
        return f"{x:.2f}"
    return format(x, fmt)


def _peak(summary: dict[str, Any], who: str) -> float:
    return max(summary["peak_accel_mps2"][who])


def landing_rows(summaries: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the landing table (one row per run)."""
    head = [
        "case", "law", "outcome", "t_land s", "soft", "r_final m", "touchdown m/s",
        "v_rel m/s", "angle err deg", "LOS err deg", "link err deg", "peak a U/A/B m/s^2",
        "T_S1 in/stay s", "T_S2|S3 in/stay s", "bound T_r reach/all s",
        "bound T_theta reach/all s",
    ]  # fmt: skip
    rows = []
    for s in summaries:
        m, b = s["metrics"], s["bounds_s"]
        if s["kind"] == "stationary":
            t_r = f"{_f(b.get('T_r_reach'), '.1f')}/{_f(b.get('T_r'), '.1f')}"
            t_th = f"{_f(b.get('T_theta_reach'), '.1f')}/{_f(b.get('T_theta'), '.1f')}"
        else:
            t_r = f"{_f(b.get('T_r_prime_reach'), '.1f')}/{_f(b.get('T_r_prime'), '.1f')}"
            t_th = f"{_f(b.get('T_theta_prime'), '.1f')}/-"
        rows.append(
            [
                s["case"], s["law"], s["outcome"], _f(s["t_land_s"], ".2f"), _f(s["soft"]),
                _f(s["r_final_m"], ".4f"), _f(s["touchdown_speed_mps"], ".4f"),
                _f(s["v_rel_final_mps"], ".4f"), _f(s["landing_angle_error_deg"], "+.3f"),
                _f(s["los_error_deg"], "+.3f"), _f(s["link_error_deg"], "+.3f"),
                "/".join(f"{_peak(s, w):.1f}" for w in ("U", "A", "B")),
                f"{_f(m['T_s1_enter_s'], 't')}/{_f(m['T_s1_s'], 't')}",
                f"{_f(m['T_s2_enter_s'], 't')}/{_f(m['T_s2_s'], 't')}", t_r, t_th,
            ]
        )  # fmt: skip
    return head, rows


def text_table(head: list[str], rows: list[list[str]]) -> str:
    """Aligned columns for a terminal."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
