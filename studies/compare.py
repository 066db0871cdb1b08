"""The comparative study (paper, "Comparative performance analysis"; docs/metrics.md).

The paper's law against the baseline (`guidance.baseline`, docs/metrics.md) and our
`smooth` variant, on the stationary scenario's four landing angles: the eight metrics
(`studies.metrics.EIGHT`) per angle and law, and a plain statement of every metric and
angle where the paper's law does not beat the baseline. Lower is better on every metric;
a convergence time of "never" (None) is worse than any time, and two "never"s tie.

Baseline gains come from `tune_baseline`, a small reproducible coordinate grid search
(docs/metrics.md): minimise the mean landing time over the four angles, subject to every run
succeeding (landed, soft, no UAV limit exceeded, the tolerances of docs/simulation.md) on
the four angles **and** on a tuning set of `TUNING_RUNS` random initial conditions drawn
with `TUNING_SEED`, disjoint from the Monte Carlo seeds. Stage 1 grids the range channel
(c1, k1, q1) with a fixed LOS channel, stage 2 the LOS channel (c2, k2, q2) with the best
range gains, stage 3 the range channel again with the best LOS gains (skipped when stage 2
kept the starting LOS gains: it would repeat stage 1). Grids stay inside the ranges of
docs/metrics.md#baseline (`guidance.baseline.GAIN_RANGES`). Ties in the objective go to the
lower total ISCE. While tuning, runs are cut at `TUNING_T_MAX_S` (the paper's law lands
every Monte Carlo run within 40 s; gains that need longer cannot win). The result is shipped
in `scenarios/baseline-gains.toml`.
"""

from __future__ import annotations

import itertools
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from guidance.baseline import GAIN_RANGES, BaselineGains
from guidance.scenarios import Case, Scenario
from guidance.shipped import not_shipped_hint, resolve
from guidance.sim import SimResult, simulate_batch
from studies.cluster import Engine
from studies.metrics import EIGHT
from studies.montecarlo import draw, failure_reasons

COMPARED = ("paper", "baseline", "smooth")
TOLERANCES = {"landing_angle_error_deg": 1.0, "los_error_deg": 0.5, "link_error_deg": 1.0}

# tuning set: random initial conditions (the Monte Carlo case-2 ranges) and landing angles
TUNING_SEED = 7_001  # the Monte Carlo specs use 20260001 and 20260002; a test keeps them apart
TUNING_RUNS = 12
TUNING_SAMPLE = {
    "landing_angle_deg": (-180.0, 180.0),
    "range_m": (40.0, 160.0),
    "los_deg": (-180.0, 180.0),
    "heading_deg": (-180.0, 180.0),
    "speed_mps": (2.0, 15.0),
}
TUNING_T_MAX_S = 60.0  # runs are cut here while tuning: slower gains cannot win anyway
START_LOS = {"c2": 1.0, "k2": 0.2, "q2": 1.0}  # stage 1's fixed LOS channel
GRID_RANGE = {
    "c1": (0.3, 0.5, 0.8, 1.2, 2.0),
    "k1": (0.05, 0.2, 0.5, 1.0),
    "q1": (0.0, 1.0, 2.0, 4.0, 8.0),
}
GRID_LOS = {
    "c2": (0.2, 0.5, 1.0, 2.0, 4.0),
    "k2": (0.05, 0.2, 0.5, 1.0),
    "q2": (0.0, 0.5, 1.0, 2.0, 4.0),
}


# ---------------------------------------------------------------------------------------
# tuning


def tuning_cases(base: Case, seed: int = TUNING_SEED, runs: int = TUNING_RUNS) -> list[Case]:
    """The tuning set: `base` with random theta_L, r(0), theta(0), psi_U(0), v_U(0)."""
    out = []
    for i in range(runs):
        p = draw(seed, i, TUNING_SAMPLE)
        los = math.radians(p["los_deg"])
        hdg = math.radians(p["heading_deg"])
        p_p = base.initial.p_p
        p_u = p_p - p["range_m"] * np.array([math.cos(los), math.sin(los)])
        v_u = p["speed_mps"] * np.array([math.cos(hdg), math.sin(hdg)])
        ini = replace(base.initial, p_u=p_u, v_u=v_u)
        out.append(replace(base, name=f"tune-{i:02d}", initial=ini,
                           landing_angle=math.radians(p["landing_angle_deg"])))  # fmt: skip
    return out


def evaluate(cases: list[Case], gains: BaselineGains, n_angles: int) -> dict[str, Any]:
    """Run `cases` with the baseline at `gains`; score = mean landing time of the first
    `n_angles` cases if every case succeeds, else None."""
    res = simulate_batch([replace(c, law="baseline", baseline=gains) for c in cases])
    sums = [r.summary for r in res]
    failed = [s["case"] for s in sums if failure_reasons(s, TOLERANCES)]
    t = [s["t_end_s"] for s in sums[:n_angles]]
    return {
        "gains": gains.as_dict(),
        "succeeded": len(sums) - len(failed),
        "failed": failed,
        "mean_t_land_s": float(np.mean(t)) if not failed else None,
        "isce_sum": float(sum(s["metrics"]["ISCE"] for s in sums[:n_angles])),
    }


def _evaluate_task(shared: tuple[list[Case], int], gains: BaselineGains) -> dict[str, Any]:
    cases, n_angles = shared
    return evaluate(cases, gains, n_angles)


def _better(a: dict[str, Any], b: dict[str, Any] | None) -> bool:
    if a["mean_t_land_s"] is None:
        return False
    if b is None or b["mean_t_land_s"] is None:
        return True
    return (a["mean_t_land_s"], a["isce_sum"]) < (b["mean_t_land_s"], b["isce_sum"])


@dataclass
class TuneResult:
    gains: BaselineGains
    best: dict[str, Any]
    evaluated: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "gains": self.gains.as_dict(),
            "best": self.best,
            "objective": "mean landing time over the four angles, all runs succeeding",
            "tuning_seed": TUNING_SEED,
            "tuning_runs": TUNING_RUNS,
            "tuning_sample": {k: list(v) for k, v in TUNING_SAMPLE.items()},
            "grids": {"range": GRID_RANGE, "los": GRID_LOS, "start_los": START_LOS},
            "evaluated": self.evaluated,
            "wall_s": self.wall_s,
        }


def tune_baseline(
    scenario: Scenario,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
    scheduler: str | None = None,
) -> TuneResult:
    """The three-stage grid search of the module docstring (deterministic).

    Each stage's grid runs on `studies.cluster.Engine(workers, scheduler)`: the same
    result in-process, on local workers or on a Dask cluster.
    """
    for key, grid in (*GRID_RANGE.items(), *GRID_LOS.items()):
        lo, hi = GAIN_RANGES[key]
        if not all(lo <= v <= hi for v in grid):
            raise ValueError(
                f"{key}: grid {grid} leaves the documented range [{lo}, {hi}] "
                "(docs/metrics.md#baseline)"
            )
    angles = [c.with_law("baseline") for c in scenario.cases]
    cases = [replace(c, sim=replace(c.sim, t_max=TUNING_T_MAX_S))
             for c in angles + tuning_cases(angles[0], TUNING_SEED, TUNING_RUNS)]  # fmt: skip
    t0 = time.perf_counter()
    evaluated: list[dict[str, Any]] = []
    best: dict[str, Any] | None = None
    current = {**START_LOS, "c1": 0.5, "k1": 0.2, "q1": 2.0}
    stages = (("range", GRID_RANGE), ("los", GRID_LOS), ("range", GRID_RANGE))
    seen: list[tuple[str, dict[str, float]]] = []
    with Engine(workers, scheduler) as engine:
        for stage, (name, grid) in enumerate(stages, start=1):
            keys = list(grid)
            fixed = {k: v for k, v in current.items() if k not in grid}
            if (name, fixed) in seen:
                continue  # same grid with the same fixed gains: already evaluated
            seen.append((name, fixed))
            combos = [dict(zip(keys, vals, strict=True)) for vals in
                      itertools.product(*grid.values())]  # fmt: skip
            tasks = [BaselineGains(**{**current, **c}) for c in combos]
            scores = engine.map(_evaluate_task, tasks, shared=(cases, len(angles)))
            stage_best = None
            for s in scores:
                s["stage"] = stage
                evaluated.append(s)
                if _better(s, stage_best):
                    stage_best = s
            if stage_best is None:
                raise RuntimeError(f"stage {stage} ({name}): no gains in the grid succeed")
            current = dict(stage_best["gains"])
            if _better(stage_best, best):
                best = stage_best
            if progress:
                ok = sum(s["mean_t_land_s"] is not None for s in scores)
                progress(
                    f"stage {stage} ({name}): {ok}/{len(scores)} succeed; best "
                    f"{stage_best['gains']} mean t_land {stage_best['mean_t_land_s']:.2f} s"
                )
    assert best is not None
    return TuneResult(gains=BaselineGains(**best["gains"]), best=best, evaluated=evaluated,
                      wall_s=time.perf_counter() - t0)  # fmt: skip


def gains_toml(t: TuneResult) -> str:
    """The shipped gains file: the gains and how they were found."""
    g = t.gains.as_dict()
    b = t.best
    lines = [
        "# Baseline gains for the comparative study (docs/metrics.md), written by",
        "# `tandem compare --tune` (studies.compare.tune_baseline, see its docstring):",
        "# a three-stage coordinate grid search (range (c1, k1, q1) -> LOS (c2, k2, q2) ->",
        "# range again) minimising the mean landing time over the four landing angles,",
        f"# subject to every run succeeding on them and on {TUNING_RUNS} random initial",
        f"# conditions (seed {TUNING_SEED}, disjoint from the Monte Carlo seeds); runs cut at",
        f"# {TUNING_T_MAX_S:g} s; ties to the lower total ISCE. Stage 3 is skipped when stage 2",
        "# keeps the starting LOS gains. Grids (inside the ranges of docs/metrics.md#baseline):",
        *(f"#   {k} in {list(v)}" for k, v in (*GRID_RANGE.items(), *GRID_LOS.items())),
        f"#   stage 1 fixes {START_LOS}",
        f"# Stages run: {sorted({e['stage'] for e in t.evaluated})}.",
        "",
        "[baseline]",
        *(f"{k} = {float(v)!r}" for k, v in g.items()),
        "",
        "[tuning]",
        'objective = "mean landing time over the four angles, all runs succeeding"',
        f"tuning_seed = {TUNING_SEED}",
        f"tuning_runs = {TUNING_RUNS}",
        f"evaluated = {len(t.evaluated)}",
        f"mean_t_land_s = {b['mean_t_land_s']!r}",
        f"isce_sum = {b['isce_sum']!r}",
    ]
    return "\n".join(lines) + "\n"


def parse_gains(text: str, source: str) -> BaselineGains:
    """The [baseline] table of a gains file; errors name the file, field and rule."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    extra = sorted(set(data) - {"baseline", "tuning"})
    if extra:
        raise ValueError(f"{source}: {extra[0]}: unknown table")
    table = data.get("baseline")
    if not isinstance(table, dict):
        raise ValueError(f"{source}: baseline: a [baseline] table is required")
    names = set(BaselineGains.__dataclass_fields__)
    unknown = sorted(set(table) - names)
    if unknown:
        raise ValueError(f"{source}: baseline.{unknown[0]}: unknown field")
    missing = sorted(names - set(table))
    if missing:
        raise ValueError(f"{source}: baseline.{missing[0]}: is required")
    try:
        return BaselineGains(**{k: table[k] for k in names})
    except ValueError as exc:
        raise ValueError(f"{source}: baseline.{exc}") from None


def load_gains(path: str | Path) -> BaselineGains:
    """Read a baseline-gains file: a path, or a shipped name (`baseline-gains`)."""
    p = resolve(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{p}: cannot read: {exc.strerror}{not_shipped_hint(p)}") from None
    return parse_gains(text, str(p))


# ---------------------------------------------------------------------------------------
# the comparison


@dataclass
class Comparison:
    angles: list[str]  # case names
    angles_deg: list[float]
    results: dict[str, list[SimResult]]  # law -> one result per angle
    gains: BaselineGains


def run_comparison(scenario: Scenario, gains: BaselineGains) -> Comparison:
    """Every compared law on every case of the (stationary) scenario, full time series."""
    cases = list(scenario.cases)
    if any(c.kind != "stationary" for c in cases):
        raise ValueError(f"{scenario.name}: kind: the comparison is on a stationary platform")
    results = {
        law: simulate_batch([replace(c, law=law, baseline=gains) for c in cases], record=True)
        for law in COMPARED
    }
    return Comparison(
        angles=[c.name for c in cases],
        angles_deg=[math.degrees(c.landing_angle) for c in cases],
        results=results,
        gains=gains,
    )


def value(summary: dict[str, Any], key: str) -> float | None:
    """A metric of the eight (or t_land etc.) from a summary; None = never / not landed."""
    if key in summary["metrics"]:
        return summary["metrics"][key]
    return summary.get(key)


def radar_value(summary: dict[str, Any], key: str) -> float:
    """For averaging: a convergence time of "never" counts as the run's end time."""
    v = value(summary, key)
    return float(summary["t_end_s"]) if v is None else float(v)


def beats(a: float | None, b: float | None) -> bool:
    """Whether a is strictly better (lower) than b; None = never (worst, ties with None)."""
    if a is None:
        return False
    return b is None or a < b


EXTRA = (
    ("T_s1_enter_s", "T(s_r0) enter", "s"),
    ("T_s2_enter_s", "T(s_rho0) enter", "s"),
    ("t_land_s", "t_land", "s"),
    ("touchdown_speed_mps", "touchdown speed", "m/s"),
    ("TV_aU_per_s", "TV(a_U)/s", "m/s^3"),
)


def metric_rows(cmp: Comparison) -> list[dict[str, Any]]:
    """CSV rows: one per (angle, law) with the eight metrics and the extra columns."""
    rows = []
    for j, name in enumerate(cmp.angles):
        for law in COMPARED:
            s = cmp.results[law][j].summary
            row: dict[str, Any] = {"case": name, "landing_angle_deg": cmp.angles_deg[j],
                                   "law": law}  # fmt: skip
            for key, _, _ in (*EIGHT, *EXTRA):
                v = value(s, key)
                row[key] = "never" if v is None else v
            row["landed"], row["soft"] = s["landed"], s["soft"]
            rows.append(row)
    return rows


def _fmt(v: float | None, key: str) -> str:
    if v is None:
        return "never" if key.startswith("T_") else "-"
    return f"{v:.4g}"


def losses(cmp: Comparison) -> list[dict[str, Any]]:
    """Every (metric, angle) where the paper's law does not beat the baseline."""
    out = []
    for key, label, unit in EIGHT:
        for j, name in enumerate(cmp.angles):
            p = value(cmp.results["paper"][j].summary, key)
            b = value(cmp.results["baseline"][j].summary, key)
            if not beats(p, b):
                out.append({"metric": key, "label": label, "unit": unit, "case": name,
                            "paper": p, "baseline": b})  # fmt: skip
    return out


def means(cmp: Comparison) -> dict[str, dict[str, float]]:
    """Mean over the angles of each of the eight (never -> the run's end time)."""
    return {
        law: {
            key: float(np.mean([radar_value(r.summary, key) for r in cmp.results[law]]))
            for key, _, _ in EIGHT
        }
        for law in COMPARED
    }


def markdown_report(cmp: Comparison) -> str:
    """The metric tables (per angle, and means) and where the paper's law loses."""
    g = cmp.gains.as_dict()
    lines = [
        "# Comparative study: paper vs baseline vs smooth",
        "",
        "Stationary scenario, four landing angles (paper, 'Comparative performance analysis').",
        "Baseline (docs/metrics.md): S1 = r_dot + c1 r, S2 = rho_dot + c2 rho, "
        "S_dot = -k sign(S) - q S, same link controller and limits; gains "
        + ", ".join(f"{k} = {v:g}" for k, v in g.items())
        + " (grid search, `tandem compare --tune`).",
        "Lower is better everywhere. Convergence times T(S) = first time after which |S| "
        "stays below eps = 0.001 until landing; 'never' = it does not stay (the paper law's "
        "S2 limit cycle, docs/errata.md); 'enter' = first time below eps.",
        "RMSE is the mean over the samples until landing (docs/metrics.md), so it does not "
        "reward landing sooner: a law that closes fast spends a larger share of its samples "
        "at long range. Efforts and energies are sums over the run on the applied "
        "accelerations, so they do reward landing sooner.",
        "",
    ]
    for j, name in enumerate(cmp.angles):
        lines += [f"## {name} (theta_L = {cmp.angles_deg[j]:g} deg)", "",
                  "| metric | unit | " + " | ".join(COMPARED) + " |",
                  "|---|---|" + "---|" * len(COMPARED)]  # fmt: skip
        for key, label, unit in (*EIGHT, *EXTRA):
            vals = [_fmt(value(cmp.results[law][j].summary, key), key) for law in COMPARED]
            lines.append(f"| {label} | {unit} | " + " | ".join(vals) + " |")
        lines.append("")
    m = means(cmp)
    lines += ["## Mean over the four angles (never -> the run's landing time)", "",
              "| metric | unit | " + " | ".join(COMPARED) + " |",
              "|---|---|" + "---|" * len(COMPARED)]  # fmt: skip
    for key, label, unit in EIGHT:
        lines.append(f"| {label} | {unit} | " + " | ".join(f"{m[law][key]:.4g}" for law in
                                                           COMPARED) + " |")  # fmt: skip
    lost = losses(cmp)
    lines += ["", "## Where the paper's law does not beat the baseline", ""]
    if not lost:
        lines.append("Nowhere: the paper's law is strictly better on all eight metrics at all "
                     "four angles.")  # fmt: skip
    else:
        by_metric: dict[str, list[dict[str, Any]]] = {}
        for x in lost:
            by_metric.setdefault(x["label"], []).append(x)
        n_total = len(EIGHT) * len(cmp.angles)
        lines.append(f"The paper's law does not beat the baseline in {len(lost)} of {n_total} "
                     "(metric, angle) pairs:")  # fmt: skip
        lines.append("")
        for label, xs in by_metric.items():
            detail = "; ".join(
                f"{x['case']}: both never (tie)"
                if x["paper"] is None and x["baseline"] is None
                else f"{x['case']}: paper {_fmt(x['paper'], x['metric'])} vs baseline "
                f"{_fmt(x['baseline'], x['metric'])} {x['unit']}"
                for x in xs
            )
            lines.append(f"- **{label}** ({len(xs)}/{len(cmp.angles)} angles): {detail}")
    lines.append("")
    return "\n".join(lines)


def summary(cmp: Comparison) -> dict[str, Any]:
    """summary.json of `tandem compare`."""
    return {
        "angles": cmp.angles,
        "landing_angles_deg": cmp.angles_deg,
        "laws": list(COMPARED),
        "baseline_gains": cmp.gains.as_dict(),
        "runs": {law: [r.summary for r in cmp.results[law]] for law in COMPARED},
        "means": means(cmp),
        "paper_does_not_beat_baseline": losses(cmp),
    }
