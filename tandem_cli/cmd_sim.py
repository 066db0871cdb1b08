"""`tandem sim`: run a scenario file through the reference simulator and write the results.

Per case: `<case>/summary.json` (docs/summary-schema.md), `<case>/series.npz` (every signal),
`<case>/panels.png` (the paper's twelve panels); for the file: one PNG per panel with all
cases overlaid, `summary.json` and `table.md`. Exit code 1 if any case did not land softly.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib.pyplot as plt

from bridge.outputs import OutputExistsError, run_dir, write_json, write_series
from bridge.report import landing_rows, markdown_table, text_table
from guidance.laws import LAWS
from guidance.scenarios import ScenarioError, load_scenario
from guidance.sim import SimResult, simulate


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run a scenario through the reference simulator")
    p.add_argument("scenario", help="scenario TOML file (see scenarios/)")
    p.add_argument("--case", action="append", help="run only this case (repeatable)")
    p.add_argument("--law", choices=LAWS, help="override the file's law")
    p.add_argument("--out", help="output directory (default runs/<timestamp>/)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def _save(fig: plt.Figure, path: Path) -> None:
    fig.savefig(path)
    plt.close(fig)


def write_results(out: Path, results: list[SimResult], figures: bool = True) -> None:
    """Write every result; JSON and series first so a plotting failure loses nothing."""
    for res in results:
        d = out / res.case.name
        write_json(d / "summary.json", res.summary)
        write_series(d / "series.npz", res.series)
    head, rows = landing_rows([r.summary for r in results])
    (out / "table.md").write_text(markdown_table(head, rows) + "\n", encoding="utf-8")
    write_json(out / "summary.json", {"cases": [r.summary for r in results]})
    if not figures:
        return
    from studies.figures import PANELS, panel_figure, sheet_figure

    for res in results:
        _save(sheet_figure([res], f"{res.case.scenario} / {res.case.name} ({res.case.law})"),
              out / res.case.name / "panels.png")  # fmt: skip
    for name in PANELS:
        _save(panel_figure(name, results), out / f"{name}.png")


def run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
        cases = [scenario.case(n) for n in args.case] if args.case else list(scenario.cases)
        if args.law:
            cases = [c.with_law(args.law) for c in cases]
        out = run_dir(args.out, args.force)
    except (ScenarioError, OutputExistsError, ValueError) as exc:
        print(f"tandem sim: {exc}", file=sys.stderr)
        return 2
    results = []
    for c in cases:
        res = simulate(c)
        results.append(res)
        write_json(out / c.name / "summary.json", res.summary)  # written as soon as it exists
    write_results(out, results, figures=not args.no_figures)
    head, rows = landing_rows([r.summary for r in results])
    print(f"{scenario.name}: {scenario.description}")
    print(text_table(head, rows))
    print(f"bounds assume unlimited acceleration; see README 'Errata'. Results: {out}")
    return 0 if all(r.summary["soft"] for r in results) else 1
