"""Monte Carlo studies (paper, Monte Carlo paragraph; docs/parameters.md), seeded and batched.

A study is a TOML file (`scenarios/montecarlo-case1.toml`, `...-case2.toml`):

    name = "montecarlo-case1"
    description = "..."
    scenario = "paper-stationary.toml"  # base scenario, relative to this file
    case = "thetaL-90"                  # its case every run starts from
    law = "paper"                       # "paper" | "smooth" | "baseline"
    runs = 500
    seed = 20260101                     # base seed (an integer >= 0)
    chunk = 125                         # runs per batch (results depend on it, not on workers)
    trajectory_every = 10               # keep U's position every k steps for the figures
    max_trajectories = 1000             # at most this many runs keep a trajectory

    [sample]                            # uniform [lo, hi] per sampled field
    landing_angle_deg = [-180.0, 180.0]

    [tolerances]                        # docs/simulation.md
    landing_angle_error_deg = 1.0
    los_error_deg = 0.5
    link_error_deg = 1.0

Sampled fields (`SAMPLE_KEYS`): ``landing_angle_deg`` (theta_L), ``range_m`` (r(0)),
``los_deg`` (theta(0)), ``heading_deg`` (psi_U(0)), ``speed_mps`` (v_U(0)), ``xi0_deg``.

Reproducibility: run i draws its parameters from ``SeedSequence(seed, spawn_key=(i,))``,
all of `SAMPLE_KEYS` in that order (unused ones discarded), so a run's parameters depend
only on (seed, i): not on the number of runs, the chunking or the worker count. Batches
are the fixed chunks ``[0, chunk), [chunk, 2 chunk), ...`` whatever the worker count, so
the results are bit-identical for any ``workers``.

Each run is built as a one-case scenario document and parsed by
`guidance.scenarios.scenario_from_dict`, so `scenario_toml` of that document is a file
`tandem sim` reruns exactly (failed runs are written that way).

Over 500 lines because the spec schema, the seeded draws, the run loop and the summary of
a study all follow one spec; the figures are in `studies.mc_figures`.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from guidance.laws import LAWS
from guidance.scenarios import TABLES, Case, ScenarioError, scenario_from_dict
from guidance.shipped import not_shipped_hint, resolve
from guidance.sim import FLAGS, simulate_batch
from studies.cluster import run_ordered

SAMPLE_KEYS = ("landing_angle_deg", "range_m", "los_deg", "heading_deg", "speed_mps", "xi0_deg")
_SAMPLE_TABLE = {
    "landing_angle_deg": None,
    "range_m": "agent",
    "los_deg": "agent",
    "heading_deg": "agent",
    "speed_mps": "agent",
    "xi0_deg": "link",
}
TOLERANCE_KEYS = ("landing_angle_error_deg", "los_error_deg", "link_error_deg")
SPEC_KEYS = {
    "name", "description", "scenario", "case", "law", "runs", "seed", "chunk",
    "trajectory_every", "max_trajectories", "sample", "tolerances",
}  # fmt: skip
PERCENTILES = (50.0, 90.0, 95.0, 99.0)


class MonteCarloError(ValueError):
    """A Monte Carlo spec broke a rule; the message names file, field and rule."""


@dataclass(frozen=True)
class MonteCarloSpec:
    """A validated study: the base scenario document and what to sample."""

    name: str
    description: str
    source: str
    base_doc: dict[str, Any]  # the base scenario reduced to one case (raw TOML tables)
    base_case: str
    law: str
    runs: int
    seed: int
    chunk: int
    trajectory_every: int
    max_trajectories: int
    sample: dict[str, tuple[float, float]]
    tolerances: dict[str, float]

    def with_(self, **kw: Any) -> MonteCarloSpec:
        """A copy with fields replaced (validated like the file)."""
        d = {f: getattr(self, f) for f in self.__dataclass_fields__}
        d.update({k: v for k, v in kw.items() if v is not None})
        _check_numbers(d, self.source)
        return MonteCarloSpec(**d)


def _check_numbers(d: dict[str, Any], src: str) -> None:
    for key, lo in (("runs", 1), ("seed", 0), ("chunk", 1), ("trajectory_every", 0)):
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise MonteCarloError(f"{src}: {key}: must be an integer >= {lo} (got {v!r})")
    v = d["max_trajectories"]
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise MonteCarloError(f"{src}: max_trajectories: must be an integer >= 0 (got {v!r})")
    if d["law"] not in LAWS:
        raise MonteCarloError(f"{src}: law: must be one of {LAWS} (got {d['law']!r})")


def _base_document(scenario: dict[str, Any], case_name: str, src: str) -> dict[str, Any]:
    """The base scenario's top-level tables merged with one case's table (raw TOML)."""
    cases = scenario.get("cases")
    if not isinstance(cases, list):
        raise MonteCarloError(f"{src}: scenario: has no [[cases]]")
    raw = next((c for c in cases if isinstance(c, dict) and c.get("name") == case_name), None)
    if raw is None:
        names = ", ".join(str(c.get("name")) for c in cases if isinstance(c, dict))
        raise MonteCarloError(f"{src}: case: no case {case_name!r} in the scenario ({names})")
    doc = {k: copy.deepcopy(v) for k, v in scenario.items() if k != "cases"}
    merged = copy.deepcopy(raw)
    for t in TABLES:
        if t in doc and isinstance(doc[t], dict):
            merged[t] = {**doc.pop(t), **merged.get(t, {})}
    doc.pop("law", None)
    doc["cases"] = [merged]
    return doc


def parse_montecarlo_spec(
    data: dict[str, Any], source: str, load_base: Callable[[str], dict[str, Any]]
) -> MonteCarloSpec:
    """Validate a parsed spec; `load_base(path)` returns the base scenario's TOML document."""
    src = source
    unknown = sorted(set(data) - SPEC_KEYS)
    if unknown:
        raise MonteCarloError(f"{src}: {unknown[0]}: unknown field")
    for key in ("name", "scenario", "case"):
        if not isinstance(data.get(key), str) or not data[key]:
            raise MonteCarloError(f"{src}: {key}: is required (a non-empty string)")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise MonteCarloError(f"{src}: description: must be a string")
    sample_raw = data.get("sample", {})
    if not isinstance(sample_raw, dict) or not sample_raw:
        raise MonteCarloError(f"{src}: sample: at least one sampled field is required")
    sample: dict[str, tuple[float, float]] = {}
    for key, v in sample_raw.items():
        if key not in SAMPLE_KEYS:
            raise MonteCarloError(f"{src}: sample.{key}: unknown field (one of {SAMPLE_KEYS})")
        ok = isinstance(v, list) and len(v) == 2
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        if not ok or not all(math.isfinite(float(x)) for x in v):
            raise MonteCarloError(f"{src}: sample.{key}: must be [lo, hi], two finite numbers")
        lo, hi = float(v[0]), float(v[1])
        if lo > hi:
            raise MonteCarloError(f"{src}: sample.{key}: must have lo <= hi (got [{lo}, {hi}])")
        sample[key] = (lo, hi)
    tol_raw = data.get("tolerances", {})
    if not isinstance(tol_raw, dict):
        raise MonteCarloError(f"{src}: tolerances: must be a table")
    tolerances = {"landing_angle_error_deg": 1.0, "los_error_deg": 0.5, "link_error_deg": 1.0}
    for key, v in tol_raw.items():
        if key not in TOLERANCE_KEYS:
            raise MonteCarloError(f"{src}: tolerances.{key}: unknown field")
        if isinstance(v, bool) or not isinstance(v, int | float) or not float(v) > 0.0:
            raise MonteCarloError(f"{src}: tolerances.{key}: must be a number > 0 (got {v!r})")
        tolerances[key] = float(v)
    d: dict[str, Any] = {
        "name": data["name"],
        "description": desc,
        "source": src,
        "base_case": data["case"],
        "law": data.get("law", "paper"),
        "runs": data.get("runs", 500),
        "seed": data.get("seed", 0),
        "chunk": data.get("chunk", 125),
        "trajectory_every": data.get("trajectory_every", 10),
        "max_trajectories": data.get("max_trajectories", 1000),
        "sample": sample,
        "tolerances": tolerances,
    }
    _check_numbers(d, src)
    try:
        base_scenario = load_base(data["scenario"])
    except ScenarioError as exc:
        raise MonteCarloError(f"{src}: scenario: {exc}") from None
    d["base_doc"] = _base_document(base_scenario, data["case"], src)
    spec = MonteCarloSpec(**d)
    build_case(spec, 0)  # every rule of the scenario parser, checked once up front
    return spec


def load_montecarlo_spec(path: str | Path) -> MonteCarloSpec:
    """Read a spec file (a path or a shipped name) and its base scenario (relative to it)."""
    p = resolve(path)

    def read(q: Path) -> dict[str, Any]:
        try:
            return tomllib.loads(q.read_text(encoding="utf-8"))
        except OSError as exc:
            raise MonteCarloError(
                f"{q}: cannot read: {exc.strerror}{not_shipped_hint(q)}"
            ) from None
        except tomllib.TOMLDecodeError as exc:
            raise MonteCarloError(f"{q}: not valid TOML: {exc}") from None

    return parse_montecarlo_spec(read(p), str(p), lambda rel: read(p.parent / rel))


# ---------------------------------------------------------------------------------------
# sampling and case construction


def draw(seed: int, index: int, sample: dict[str, tuple[float, float]]) -> dict[str, float]:
    """Run `index`'s sampled parameters: a function of (seed, index) only."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    u = rng.random(len(SAMPLE_KEYS))
    out = {}
    for j, key in enumerate(SAMPLE_KEYS):
        if key in sample:
            lo, hi = sample[key]
            out[key] = float(lo + (hi - lo) * u[j])
    return out


def run_document(spec: MonteCarloSpec, index: int, seed: int | None = None) -> dict[str, Any]:
    """The one-case scenario document of run `index` (what `scenario_toml` writes)."""
    seed = spec.seed if seed is None else seed
    params = draw(seed, index, spec.sample)
    doc = copy.deepcopy(spec.base_doc)
    doc["name"] = spec.name
    doc["description"] = (
        f"run {index} of Monte Carlo study {spec.name!r} (seed {seed}, law {spec.law}): "
        + ", ".join(f"{k} = {v!r}" for k, v in params.items())
    )
    case = doc["cases"][0]
    case["name"] = f"run-{index:05d}"
    case["law"] = spec.law
    agent = case.setdefault("agent", {})
    if ("range_m" in params or "los_deg" in params) and "position_m" in agent:
        # switch the base to range/LOS form so either can be replaced
        base = scenario_from_dict(copy.deepcopy(spec.base_doc), spec.source).cases[0]
        d = base.initial.p_p - base.initial.p_u
        agent.pop("position_m")
        agent["range_m"] = float(np.hypot(d[0], d[1]))
        agent["los_deg"] = math.degrees(math.atan2(d[1], d[0]))
    for key, v in params.items():
        table = _SAMPLE_TABLE[key]
        if table is None:
            case[key] = v
        else:
            case.setdefault(table, {})[key] = v
    return doc


def build_case(spec: MonteCarloSpec, index: int, seed: int | None = None) -> Case:
    """Run `index` as a validated Case."""
    doc = run_document(spec, index, seed)
    try:
        return scenario_from_dict(doc, f"{spec.source} run {index}").cases[0]
    except ScenarioError as exc:
        raise MonteCarloError(str(exc)) from None


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            raise ValueError("nan: has no TOML value here")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"{type(v).__name__}: not representable in TOML")


def scenario_toml(doc: dict[str, Any], header: str = "") -> str:
    """A scenario document as TOML text (floats by repr, so values round-trip exactly)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    tables = {k: v for k, v in doc.items() if isinstance(v, dict)}
    for k, v in doc.items():
        if k != "cases" and not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables.items():
        lines += ["", f"[{k}]", *(f"{kk} = {_toml_value(x)}" for kk, x in v.items())]
    for case in doc.get("cases", []):
        lines += ["", "[[cases]]"]
        sub = {k: v for k, v in case.items() if isinstance(v, dict)}
        lines += [f"{k} = {_toml_value(v)}" for k, v in case.items() if not isinstance(v, dict)]
        for k, v in sub.items():
            lines += ["", f"[cases.{k}]", *(f"{kk} = {_toml_value(x)}" for kk, x in v.items())]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# running


@dataclass
class RunRecord:
    """One run: index, sampled parameters, summary (docs/summary-schema.md), trajectory."""

    index: int
    sample: dict[str, float]
    summary: dict[str, Any]
    traj: np.ndarray | None = None  # (m, 2) float32 U positions, every trajectory_every steps


@dataclass
class MonteCarloResult:
    spec: MonteCarloSpec
    records: list[RunRecord]
    params: dict[str, Any] = field(default_factory=dict)  # of run 0 (gains and limits shared)


def chunks(runs: int, chunk: int) -> list[range]:
    """The fixed batches [0, chunk), [chunk, 2 chunk), ... (independent of workers)."""
    return [range(s, min(s + chunk, runs)) for s in range(0, runs, chunk)]


def _keeps_trajectory(spec: MonteCarloSpec, runs: int, index: int) -> bool:
    if spec.trajectory_every <= 0 or spec.max_trajectories <= 0:
        return False
    stride = max(1, math.ceil(runs / spec.max_trajectories))
    return index % stride == 0


def run_chunk(spec: MonteCarloSpec, indices: range, runs: int) -> list[RunRecord]:
    """Simulate one batch of runs (top level so a process pool can call it)."""
    cases = [build_case(spec, i) for i in indices]
    results = simulate_batch(cases, trajectory_every=spec.trajectory_every)
    out = []
    for i, res in zip(indices, results, strict=True):
        traj = None
        if _keeps_trajectory(spec, runs, i):
            xy = res.series["traj_xy"]
            traj = xy[np.isfinite(xy[:, 0])].astype(np.float32)
        summ = {k: v for k, v in res.summary.items() if k != "params"}
        summ["initial"] = res.case.initial.as_dict()
        out.append(RunRecord(index=i, sample=draw(spec.seed, i, spec.sample), summary=summ,
                             traj=traj))  # fmt: skip
    return out


def _chunk_task(spec: MonteCarloSpec, task: tuple[range, int]) -> list[RunRecord]:
    return run_chunk(spec, *task)


def run_montecarlo(
    spec: MonteCarloSpec,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    scheduler: str | None = None,
) -> MonteCarloResult:
    """Run every chunk of the study where `studies.cluster.Engine` says.

    In-process (workers = 1), on `workers` local worker processes (a Dask LocalCluster
    where dask.distributed is installed, else a process pool), or on the Dask cluster at
    `scheduler`. `progress(n)` is called with the number of runs of each finished chunk.
    The records are assembled in chunk order: the same result wherever it ran.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise MonteCarloError(f"workers: must be an integer >= 1 (got {workers!r})")
    parts = chunks(spec.runs, spec.chunk)
    done = run_ordered(
        _chunk_task,
        [(idx, spec.runs) for idx in parts],
        workers=workers,
        scheduler=scheduler,
        shared=spec,
        done=(lambda j, _res: progress(len(parts[j]))) if progress else None,
    )
    records = [r for part in done for r in part]
    params = build_case(spec, 0).params()
    params.pop("initial", None)
    params.pop("landing_angle_deg", None)
    return MonteCarloResult(spec=spec, records=records, params=params)


# ---------------------------------------------------------------------------------------
# judging and summarising


def failure_reasons(summary: dict[str, Any], tolerances: dict[str, float]) -> list[str]:
    """Why a run fails docs/simulation.md (empty if it succeeds)."""
    out = []
    if not summary["landed"]:
        out.append(f"not landed ({summary['outcome']} at t = {summary['t_end_s']:.2f} s)")
    elif not summary["soft"]:
        out.append(f"not soft (relative speed {summary['v_rel_final_mps']:.3g} m/s)")
    if summary.get("limits_exceeded"):
        out.append("a UAV limit was exceeded")
    for key in TOLERANCE_KEYS:
        v = summary.get(key)
        if v is not None and not abs(v) < tolerances[key]:
            out.append(f"|{key}| = {abs(v):.3g} >= {tolerances[key]:g}")
    return out


def _dist(values: list[float | None]) -> dict[str, Any]:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0}
    out: dict[str, Any] = {"n": int(x.size), "min": float(x.min()), "mean": float(x.mean())}
    for p in PERCENTILES:
        out[f"p{p:g}"] = float(np.percentile(x, p))
    out["max"] = float(x.max())
    return out


def _abs_dist(values: list[float | None]) -> dict[str, Any]:
    return _dist([abs(v) if v is not None else None for v in values])


def summarise(result: MonteCarloResult, wall_s: float | None = None) -> dict[str, Any]:
    """`summary.json`: success rate, worst/percentile errors, landing times, limits, bounds."""
    spec, recs = result.spec, result.records
    sums = [r.summary for r in recs]
    n = len(sums)
    reasons = [failure_reasons(s, spec.tolerances) for s in sums]
    ok = [not r for r in reasons]
    t_land = [s["t_land_s"] for s in sums]
    met = [s["metrics"] for s in sums]
    stationary = sums[0]["kind"] == "stationary" if sums else True
    bounds = sums[0]["bounds_s"] if sums else {}
    measured = {
        "t_land_s": _dist(t_land),
        "T_s1_s": _dist([m["T_s1_s"] for m in met]),
        "T_s1_enter_s": _dist([m["T_s1_enter_s"] for m in met]),
        "T_s2_s": _dist([m["T_s2_s"] for m in met]),
        "T_s2_enter_s": _dist([m["T_s2_enter_s"] for m in met]),
        "T_s1_never_stays": sum(m["T_s1_s"] is None for m in met),
        "T_s2_never_stays": sum(m["T_s2_s"] is None for m in met),
    }
    if stationary:
        pairs = [("T_r", "t_land_s"), ("T_theta", "T_s2_enter_s"), ("T_theta", "T_s2_s")]
    else:
        pairs = [("T_r_prime", "t_land_s"), ("T_theta_prime", "T_s2_enter_s")]
    bound_vs = []
    for bname, mname in pairs:
        b = bounds.get(bname)
        m = measured[mname]
        worst = m.get("max")
        bound_vs.append({
            "bound": bname, "bound_s": b, "measured": mname, "measured_max_s": worst,
            "measured_p50_s": m.get("p50"), "runs_measured": m.get("n", 0),
            "holds": None if b is None or worst is None else bool(worst <= b),
        })  # fmt: skip
    limits = {}
    for f in FLAGS:
        key = f[4:]
        fr = [s["limit_active_fraction"][key] for s in sums]
        limits[key] = {
            "mean_fraction": float(np.mean(fr)) if fr else 0.0,
            "max_fraction": float(np.max(fr)) if fr else 0.0,
            "runs_active": int(sum(x > 0.0 for x in fr)),
        }
    failed = [
        {
            "index": r.index,
            "seed": spec.seed,
            "spawn_key": [r.index],
            "reasons": why,
            "sample": r.sample,
            "initial": r.summary["initial"],
            "outcome": r.summary["outcome"],
        }
        for r, why in zip(recs, reasons, strict=True)
        if why
    ]
    resid_key = "S2_max" if stationary else "S3_max"
    peak = {
        "accel_mps2_max": max(
            (max(s["peak_accel_mps2"][k]) for s in sums for k in "AB"), default=None
        ),
        "speed_mps_max": max((s["peak_speed_mps"][k] for s in sums for k in "AB"), default=None),
    }
    return {
        "study": spec.name,
        "description": spec.description,
        "scenario": sums[0]["scenario"] if sums else None,
        "law": spec.law,
        "seed": spec.seed,
        "runs": n,
        "chunk": spec.chunk,
        "wall_s": wall_s,
        "sample": {k: list(v) for k, v in spec.sample.items()},
        "tolerances": spec.tolerances,
        "success": {
            "rule": "landed, soft, no UAV limit exceeded, |errors| below the tolerances",
            "succeeded": int(sum(ok)),
            "rate": float(sum(ok)) / n if n else 0.0,
            "landed": int(sum(s["landed"] for s in sums)),
            "soft": int(sum(s["soft"] for s in sums)),
            "limits_exceeded": int(sum(bool(s["limits_exceeded"]) for s in sums)),
        },
        "errors_abs": {
            "landing_angle_error_deg": _abs_dist([s["landing_angle_error_deg"] for s in sums]),
            "los_error_deg": _abs_dist([s["los_error_deg"] for s in sums]),
            "link_error_deg": _abs_dist([s["link_error_deg"] for s in sums]),
            "r_final_m": _abs_dist([s["r_final_m"] for s in sums]),
            "v_rel_final_mps": _abs_dist([s["v_rel_final_mps"] for s in sums]),
            "touchdown_speed_mps": _dist([s["touchdown_speed_mps"] for s in sums]),
        },
        "landing_time_s": _dist(t_land),
        "metrics": {
            k: _dist([m[k] for m in met])
            for k in ("RMSE_r_m", "RMSE_rho_deg", "IACE", "ISCE", "E_A", "E_B", "TV_aU_per_s")
        },
        "residual": {
            resid_key: _dist([s["residual"][resid_key] for s in sums]),
            "S_xi_max": _dist([s["residual"]["S_xi_max"] for s in sums]),
        },
        "limit_activity": limits,
        "bounds_s": bounds,
        "bounds_vs_measured": bound_vs,
        "bounds_note": "the bounds assume unlimited acceleration (docs/errata.md)",
        "peak": peak,
        "failed": failed,
        "params": result.params,
    }


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested summary -> one CSV row: keys joined by '.', 2-lists as .x/.y, None as ''."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list | tuple) and len(v) == 2 and not isinstance(v[0], dict | list):
            out[key + ".x"], out[key + ".y"] = v
        elif isinstance(v, list | tuple):
            out[key] = ";".join(str(x) for x in v)
        else:
            out[key] = "" if v is None else v
    return out


def table_rows(result: MonteCarloResult) -> list[dict[str, Any]]:
    """The per-run table: index, seed, sampled parameters, success, the summary fields."""
    rows = []
    for r in result.records:
        why = failure_reasons(r.summary, result.spec.tolerances)
        row: dict[str, Any] = {"index": r.index, "seed": result.spec.seed, "success": not why}
        row.update(flatten(r.sample, "sample."))
        row.update(flatten(r.summary))
        row["failure"] = "; ".join(why)
        rows.append(row)
    return rows
