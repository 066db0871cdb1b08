"""`tandem montecarlo` and `tandem compare`: the paper's studies, written to a run directory.

montecarlo STUDY.toml  ->  runs.csv (one row per run: the summary fields flattened),
    summary.json (success rate, worst/percentile errors, landing times, limit activity,
    bounds vs measured), failed.json + failed/run-NNNNN.toml (each rerunnable alone with
    `tandem sim`), trajectories.npz (decimated), panels.png (the paper's four panels) and
    histograms.png. Exit code 1 if any run failed.
compare  ->  metrics.md / metrics.csv (the eight metrics per angle and law, and where the
    paper's law does not beat the baseline), summary.json, bar charts, radar chart and
    trajectories; `--tune` first reruns the baseline's grid search and writes the gains.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path
from typing import Any

from bridge.outputs import OutputExistsError, run_dir, write_json
from guidance.laws import LAWS
from studies.cluster import SCHEDULER_HELP, ClusterError, describe

DEFAULT_GAINS = "baseline-gains"  # shipped files (guidance.shipped), found from anywhere
DEFAULT_STATIONARY = "paper-stationary"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("montecarlo", help="run a Monte Carlo study (scenarios/montecarlo-*.toml)")
    p.add_argument("spec", help="Monte Carlo spec TOML (schema: studies/montecarlo.py)")
    p.add_argument("--runs", type=int, help="number of runs (default: the spec's)")
    p.add_argument("--seed", type=int, help="base seed (default: the spec's)")
    p.add_argument("--law", choices=LAWS, help="override the spec's law")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: one per core)")  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP)
    p.add_argument("--out", help="output directory (default runs/<timestamp>/)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_montecarlo_cmd)

    c = sub.add_parser("compare", help="paper vs baseline vs smooth on the four landing angles")
    c.add_argument("--scenario", default=str(DEFAULT_STATIONARY), help="stationary scenario")
    c.add_argument("--gains", default=str(DEFAULT_GAINS), help="baseline gains TOML")
    c.add_argument("--tune", action="store_true", help="rerun the baseline grid search first")
    c.add_argument("--write-gains", help="with --tune: also write the tuned gains here")
    c.add_argument("--workers", type=int, default=2, help="worker processes for --tune")
    c.add_argument("--scheduler", metavar="ADDRESS", help="with --tune: " + SCHEDULER_HELP)
    c.add_argument("--out", help="output directory (default runs/<timestamp>/)")
    c.add_argument("--force", action="store_true", help="write into a non-empty --out")
    c.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    c.set_defaults(func=run_compare_cmd)


def _err(cmd: str, exc: Exception) -> int:
    print(f"tandem {cmd}: {exc}", file=sys.stderr)
    return 2


def write_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Rows of dicts as CSV; the header is the union of keys in first-seen order."""
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(keys), restval="")
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return path


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
# montecarlo


def run_montecarlo_cmd(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from studies.montecarlo import (
        MonteCarloError,
        load_montecarlo_spec,
        run_document,
        run_montecarlo,
        scenario_toml,
        summarise,
        table_rows,
    )

    try:
        spec = load_montecarlo_spec(args.spec)
        spec = spec.with_(runs=args.runs, seed=args.seed, law=args.law)
        if args.workers < 1:
            raise ValueError(f"--workers: must be >= 1 (got {args.workers})")
        out = run_dir(args.out, args.force)
    except (MonteCarloError, OutputExistsError, ValueError) as exc:
        return _err("montecarlo", exc)
    print(f"{spec.name}: {spec.description}")
    where = describe(args.workers, args.scheduler)
    print(f"law {spec.law}, {spec.runs} runs, seed {spec.seed}, on {where} -> {out}")
    t0 = time.perf_counter()
    try:
        with tqdm(total=spec.runs, unit="run", disable=args.no_progress, smoothing=0.0) as bar:
            result = run_montecarlo(spec, args.workers, bar.update, args.scheduler)
    except ClusterError as exc:
        return _err("montecarlo", exc)
    wall = time.perf_counter() - t0
    summary = summarise(result, wall)
    # tables and JSON first, so a plotting failure loses nothing
    write_csv(out / "runs.csv", table_rows(result))
    for f in summary["failed"]:
        name = f"run-{f['index']:05d}.toml"
        path = out / "failed" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        header = (
            f"Failed run {f['index']} of {spec.name} (seed {spec.seed}, law {spec.law}).\n"
            f"Reasons: {'; '.join(f['reasons'])}\nRerun alone: tandem sim {path}"
        )
        path.write_text(scenario_toml(run_document(spec, f["index"]), header), encoding="utf-8")
        f["rerun"] = f"tandem sim {path}"
    write_json(out / "summary.json", summary)
    write_json(out / "failed.json", summary["failed"])
    kept = [r for r in result.records if r.traj is not None]
    if kept:
        np.savez_compressed(
            out / "trajectories.npz",
            index=np.array([r.index for r in kept]),
            **{f"run_{r.index:05d}": r.traj for r in kept},
        )
    if not args.no_figures:
        from studies.mc_figures import histograms_figure, panels_figure

        _save(panels_figure(result), out / "panels.png")
        _save(histograms_figure(result), out / "histograms.png")
    _print_mc(summary)
    print(f"results: {out}")
    return 0 if not summary["failed"] else 1


def _print_mc(s: dict[str, Any]) -> None:
    ok = s["success"]
    e = s["errors_abs"]
    print(
        f"success {ok['succeeded']}/{s['runs']} ({100 * ok['rate']:.1f} %), landed "
        f"{ok['landed']}, soft {ok['soft']}, limits exceeded {ok['limits_exceeded']}; "
        f"wall {s['wall_s']:.1f} s ({s['runs'] / max(s['wall_s'], 1e-9):.1f} runs/s)"
    )
    for key in ("landing_angle_error_deg", "los_error_deg", "link_error_deg", "r_final_m",
                "touchdown_speed_mps"):  # fmt: skip
        d = e[key]
        if d.get("n"):
            print(f"  {key:26s} worst {d['max']:.4g}  p95 {d['p95']:.4g}  p50 {d['p50']:.4g}")
    t = s["landing_time_s"]
    if t.get("n"):
        print(f"  landing time [s]           min {t['min']:.2f}  p50 {t['p50']:.2f}  "
              f"max {t['max']:.2f}")  # fmt: skip
    for b in s["bounds_vs_measured"]:
        print(f"  bound {b['bound']} = {b['bound_s']} s vs {b['measured']} max "
              f"{b['measured_max_s']} s (holds: {b['holds']})")  # fmt: skip
    for f in s["failed"][:10]:
        print(f"  FAILED run {f['index']}: {'; '.join(f['reasons'])}  ({f.get('rerun', '')})")


# ---------------------------------------------------------------------------------------
# compare


def run_compare_cmd(args: argparse.Namespace) -> int:
    from guidance.scenarios import ScenarioError, load_scenario
    from studies import compare

    try:
        scenario = load_scenario(args.scenario)
        if any(c.kind != "stationary" for c in scenario.cases):
            raise ValueError(f"{args.scenario}: kind: the comparison is on a stationary platform")
        if args.workers < 1:
            raise ValueError(f"--workers: must be >= 1 (got {args.workers})")
        out = run_dir(args.out, args.force)
        if args.tune:
            print("tuning the baseline (grid search, docs/metrics.md) ...")
            tuned = compare.tune_baseline(
                scenario,
                workers=args.workers,
                progress=lambda msg: print("  " + msg),
                scheduler=args.scheduler,
            )
            text = compare.gains_toml(tuned)
            (out / "baseline-gains.toml").write_text(text, encoding="utf-8")
            write_json(out / "tuning.json", tuned.as_dict())
            if args.write_gains:
                Path(args.write_gains).write_text(text, encoding="utf-8")
            gains = tuned.gains
            print(f"tuned: {gains}")
        else:
            gains = compare.load_gains(args.gains)
    except (ScenarioError, OutputExistsError, ValueError, ClusterError) as exc:
        return _err("compare", exc)
    result = compare.run_comparison(scenario, gains)
    rows = compare.metric_rows(result)
    write_csv(out / "metrics.csv", rows)
    md = compare.markdown_report(result)
    (out / "metrics.md").write_text(md, encoding="utf-8")
    write_json(out / "summary.json", compare.summary(result))
    if not args.no_figures:
        from studies import compare_figures as cf

        for name, fig in cf.bar_charts(result).items():
            _save(fig, out / f"bars_{name}.png")
        _save(cf.radar_figure(result), out / "radar.png")
        _save(cf.trajectories_figure(result), out / "trajectories.png")
        _save(cf.surfaces_figure(result), out / "surfaces.png")
    print(md)
    print(f"results: {out}")
    return 0
