"""The README's result tables, from fresh runs: `python -m benchmarks.results` (`make results`).

Each section runs the `tandem` commands a user would run (from a temporary directory, so
nothing lands in the repository), reads their `summary.json` files and writes one Markdown
block between the README's markers `<!-- results:NAME ... -->` and `<!-- /results:NAME -->`:

    sim         tandem sim paper-stationary / paper-maneuvering, --law paper and smooth
    montecarlo  tandem montecarlo montecarlo-case1 / -case2, laws paper, smooth, baseline
    compare     tandem compare (the shipped baseline gains)
    demo        tandem demo --moving (emulator, simulated platform, bridge)
    speed       python -m benchmarks --quick (or --speed-json FILE from a full `make bench`)

`--only sim,demo` regenerates some; `--check` writes nothing and exits 1 where the README
differs. `tests/test_readme_results.py` re-runs the sim section and compares it with the
README (`check_sim`).

Reproducibility. The simulator is deterministic: the same code, numpy build and CPU give
the same bits. The smooth law converges, so its numbers are reproducible anywhere. The
paper law ends in a limit cycle ([docs/errata.md](../docs/errata.md#power-term-limit)):
its landing-step samples (landing time of a maneuvering case, touchdown speed, the three
errors) change with the last bit of any operation; a different CPU or numpy build moves
them. The sim block therefore records a fingerprint of this machine's floating-point
functions (`numerics_fingerprint`); where the fingerprint matches, every cell must match;
where it does not, the paper law's cells are held to the tolerances and the smooth law's
cells must still match.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SECTIONS = ("sim", "montecarlo", "compare", "demo", "speed")

# the sim table: columns, and which of them are limit-cycle samples for the paper law
SIM_HEAD = [
    "case", "law", "t_land s", "touchdown m/s", "landing-angle err deg", "LOS err deg",
    "link err deg", "residual S2 or S3 / S_xi", "residual rho / e_xi deg",
]  # fmt: skip
PAPER_SAMPLED = {"t_land s", "touchdown m/s", "landing-angle err deg", "LOS err deg",
                 "link err deg", "residual S2 or S3 / S_xi",
                 "residual rho / e_xi deg"}  # fmt: skip
# where the numerics differ: what a paper-law cell must still satisfy (docs/simulation.md)
TOLERANCE = {"landing-angle err deg": 1.0, "LOS err deg": 0.5, "link err deg": 1.0}
# the residual angles ("rho / e_xi"): each within the landing-angle and link tolerances
RESIDUAL_TOL_DEG = (TOLERANCE["landing-angle err deg"], TOLERANCE["link err deg"])
T_LAND_SLACK_S = 1.0
SOFT_MPS = 0.2


# ---------------------------------------------------------------------------------------
# running the commands


def tandem_exe() -> list[str]:
    """The `tandem` of this interpreter's environment."""
    exe = Path(sys.executable).with_name("tandem")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tandem_cli.cli"]


def run_tandem(args: Sequence[str], cwd: Path, timeout: float = 1800.0) -> None:
    """Run one `tandem` command in `cwd`; raise with its output if it could not run.

    Exit 1 is a result, not a failure: a run that did not land softly, a Monte Carlo study
    with failed runs, a mission not delivered. Their summaries are written and reported.
    """
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [*tandem_exe(), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )
    if proc.returncode not in (0, 1):
        raise RuntimeError(
            f"tandem {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
        )


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def numerics_fingerprint() -> str:
    """A digest of this machine's float64 results of the functions the simulator uses."""
    x = np.random.default_rng(20261215).uniform(-40.0, 40.0, 4099)
    parts = [np.sin(x), np.cos(x), np.exp(x / 8.0), np.log(np.abs(x) + 1e-3),
             np.arctan2(x, x[::-1]), np.hypot(x, x[::-1]), np.sqrt(np.abs(x)),
             np.mod(x, 2.0 * math.pi)]  # fmt: skip
    h = hashlib.sha256()
    for p in parts:
        h.update(np.ascontiguousarray(p, dtype="<f8").tobytes())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------------------
# formatting


def _num(x: float | None, fmt: str) -> str:
    if x is None:
        return "-"
    s = format(x, fmt)
    return s.replace("-0.000", "+0.000") if fmt.startswith("+") else s


def prose(*parts: str) -> str:
    """One paragraph, wrapped like the rest of the README."""
    return textwrap.fill("".join(parts), width=92, break_on_hyphens=False)


def markdown(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def parse_markdown_rows(block: str) -> list[list[str]]:
    """The body rows of every Markdown table in `block` (header and rule skipped)."""
    rows, in_table = [], False
    for line in block.splitlines():
        if not line.startswith("|"):
            in_table = False
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not in_table:
            in_table, header = True, True
            continue
        if header and all(set(c) <= {"-", ":"} for c in cells):
            header = False
            continue
        rows.append(cells)
    return rows


# ---------------------------------------------------------------------------------------
# sections


def sim_rows(summaries: Sequence[dict[str, Any]]) -> list[list[str]]:
    rows = []
    for s in summaries:
        r = s["residual"]
        los_key = "S2_max" if s["kind"] == "stationary" else "S3_max"
        rho = "-" if r.get("rho_max_deg") is None else f"{r['rho_max_deg']:.2f}"
        rows.append(
            [
                s["case"], s["law"], _num(s["t_land_s"], ".2f"),
                _num(s["touchdown_speed_mps"], ".4f"),
                _num(s["landing_angle_error_deg"], "+.3f"), _num(s["los_error_deg"], "+.3f"),
                _num(s["link_error_deg"], "+.3f"),
                f"{r[los_key]:.2f} / {r['S_xi_max']:.2f}", f"{rho} / {r['e_xi_max_deg']:.2f}",
            ]
        )  # fmt: skip
    return rows


def run_sim(work: Path) -> list[dict[str, Any]]:
    """Fresh `tandem sim` summaries: both paper scenarios, both laws."""
    out = []
    for scenario in ("paper-stationary", "paper-maneuvering"):
        for law in ("paper", "smooth"):
            d = work / f"sim-{scenario}-{law}"
            run_tandem(["sim", scenario, "--law", law, "--no-figures", "--out", str(d)], work)
            out += _load(d / "summary.json")["cases"]
    return out


def sim_block(summaries: Sequence[dict[str, Any]]) -> str:
    stat = [s for s in summaries if s["kind"] == "stationary"]
    man = [s for s in summaries if s["kind"] == "maneuvering"]
    return "\n".join(
        [
            prose(
                "`tandem sim paper-stationary --law paper|smooth` and `tandem sim "
                "paper-maneuvering --law paper|smooth` ([simulation rules](docs/simulation.md): "
                "landed at r < 0.01 m, soft under 0.2 m/s)."
            ),
            "",
            markdown(SIM_HEAD, sim_rows(stat)),
            "",
            markdown(SIM_HEAD, sim_rows(man)),
            "",
            prose(
                "Definitions ([docs/metrics.md](docs/metrics.md#landing-errors)): t_land is the "
                "first sample with r < 0.01 m; touchdown is the closing speed -r_dot there; the "
                "landing-angle error is U's heading at that sample against theta_d = -theta_L "
                "(stationary) or the platform's heading (maneuvering); the LOS error is "
                "rho = theta - theta_d and the link error xi - xi_d at that sample; the residuals "
                "are the largest |S2| (|S3| maneuvering), |S_xi|, |rho| and |e_xi| over the last "
                "3 s. For the **paper** law the landing-step columns are samples of its limit "
                "cycle: they depend on the last bit of every operation (a 1e-12 m change of the "
                "start moves the landing-angle error by up to 1.3 deg), so another CPU or numpy "
                "build prints different values inside the same tolerances; its residual columns "
                "are the reproducible measure of that cycle. The smooth law's numbers are "
                "reproducible anywhere."
            ),
        ]
    )


def run_montecarlo(work: Path) -> list[dict[str, Any]]:
    out = []
    for study in ("montecarlo-case1", "montecarlo-case2"):
        for law in ("paper", "smooth", "baseline"):
            d = work / f"mc-{study}-{law}"
            run_tandem(["montecarlo", study, "--law", law, "--workers", "2", "--no-figures",
                        "--no-progress", "--out", str(d)], work)  # fmt: skip
            out.append(_load(d / "summary.json"))
    return out


def montecarlo_block(studies: Sequence[dict[str, Any]]) -> str:
    head = ["study", "law", "succeeded", "worst landing-angle err deg", "worst LOS err deg",
            "worst link err deg", "t_land median / max s"]  # fmt: skip
    rows = []
    for m in studies:
        e, t = m["errors_abs"], m["landing_time_s"]
        rows.append(
            [
                m["study"], m["law"], f"{m['success']['succeeded']}/{m['runs']}",
                _num(e["landing_angle_error_deg"].get("max"), ".2g"),
                _num(e["los_error_deg"].get("max"), ".2g"),
                _num(e["link_error_deg"].get("max"), ".2g"),
                f"{_num(t.get('p50'), '.1f')} / {_num(t.get('max'), '.1f')}",
            ]
        )  # fmt: skip
    return "\n".join(
        [
            prose(
                "`tandem montecarlo montecarlo-case1 --law L` and `montecarlo-case2` (500 seeded "
                "runs each; success = landed, soft, no UAV limit exceeded, errors within 1 / 0.5 "
                "/ 1 deg):"
            ),
            "",
            markdown(head, rows),
        ]
    )


def run_compare(work: Path) -> dict[str, Any]:
    d = work / "compare"
    run_tandem(["compare", "--no-figures", "--out", str(d)], work)
    return _load(d / "summary.json")


COMPARE_KEYS = (
    ("t_land_s", "landing time", "s", ".1f"),
    ("touchdown_speed_mps", "touchdown speed", "m/s", ".3f"),
    ("T_s1_s", "S1 stays within eps from", "s", ".1f"),
    ("T_s2_s", "S2 stays within eps from", "s", ".1f"),
    ("RMSE_r_m", "RMSE_r", "m", ".1f"),
    ("RMSE_rho_deg", "RMSE_rho", "deg", ".1f"),
    ("IACE", "IACE", "m/s", ".0f"),
    ("ISCE", "ISCE", "m^2/s^3", ".0f"),
    ("E_A", "E_A", "m^2/s^3", ".0f"),
    ("E_B", "E_B", "m^2/s^3", ".0f"),
    ("TV_aU_per_s", "chatter: total variation of a_U", "m/s^2 per s", ".1f"),
)


def _compare_value(s: dict[str, Any], key: str) -> float | None:
    return s[key] if key in s else s["metrics"].get(key)


def compare_block(cmp: dict[str, Any]) -> str:
    laws = cmp["laws"]
    head = ["mean over the four angles", "unit", *laws]
    rows = []
    for key, label, unit, fmt in COMPARE_KEYS:
        cells = []
        for law in laws:
            vals = [_compare_value(s, key) for s in cmp["runs"][law]]
            if any(v is None for v in vals):
                n = sum(v is None for v in vals)
                cells.append("never" if n == len(vals) else f"never at {n} of {len(vals)}")
            else:
                cells.append(format(float(np.mean(vals)), fmt))
        rows.append([label, unit, *cells])
    g = cmp["baseline_gains"]
    lost = cmp["paper_does_not_beat_baseline"]
    return "\n".join(
        [
            prose(
                "`tandem compare`: the paper law, the conventional sliding-mode baseline (gains "
                + ", ".join(f"{k} = {v:g}" for k, v in g.items())
                + ", from the grid search of [docs/metrics.md](docs/metrics.md#baseline), "
                "`scenarios/baseline-gains.toml`) and the smooth variant on the four stationary "
                "angles. Lower is better."
            ),
            "",
            markdown(head, rows),
            "",
            prose(
                f"The paper law does not beat the baseline in {len(lost)} "
                "of 32 (metric, angle) pairs (`tandem compare` writes each in `summary.json`, "
                "`paper_does_not_beat_baseline`)."
            ),
        ]
    )


def run_demo(work: Path) -> dict[str, Any]:
    d = work / "demo"
    run_tandem(["demo", "--moving", "--out", str(d)], work)
    return {p.parent.name: _load(p) for p in sorted(d.glob("*/summary.json"))}


def demo_block(missions: dict[str, dict[str, Any]]) -> str:
    head = ["mission", "delivered", "t_land s", "v_rel m/s", "landing-angle err deg",
            "link err deg", "touchdown range m", "max link length error m"]  # fmt: skip
    rows = []
    for name, s in missions.items():
        term = s.get("terminal") or {}
        rows.append(
            [
                name, "yes" if s.get("delivered") else "no", _num(s.get("t_land_s"), ".2f"),
                _num(s.get("v_rel_final_mps"), ".3f"),
                _num(s.get("landing_angle_error_deg"), "+.2f"),
                _num(s.get("link_error_deg"), "+.2f"),
                _num(term.get("touchdown_range_m"), ".3f"),
                _num(s.get("link_length_max_error_m"), ".1e"),
            ]
        )  # fmt: skip
    return "\n".join(
        [
            prose(
                "`tandem demo --moving` (lockstep emulator with the `px4` vehicle response and a "
                "rigid payload, simulated platform on Zenoh, the bridge in `track` mode):"
            ),
            "",
            markdown(head, rows),
        ]
    )


def _python(args: Sequence[str], timeout: float = 3600.0) -> str:
    proc = subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode != 0:
        raise RuntimeError(f"python {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout


def run_speed(work: Path, speed_json: Path | None) -> dict[str, Any]:
    """The benchmark suite (quick, unless a full run's bench.json is given) and the emulator."""
    if speed_json is not None:
        bench = _load(speed_json)
    else:
        out = work / "bench.json"
        _python(["-m", "benchmarks", "--quick", "--out", str(out)])
        bench = _load(out)
    bench["load_average_1min"] = os.getloadavg()[0]  # other jobs on the machine slow it down
    text = _python(["-m", "sim_autopilot.bench", "--seconds", "3", "--steps", "3000"])
    for line in text.splitlines():
        if line.startswith("lockstep "):
            bench["emulator_lockstep"] = json.loads(line.split(" ", 1)[1])
    return bench


def _stack_rows(b: dict[str, Any]) -> list[list[str]]:
    """The speed targets' figures, each from the same run: the single step against C,
    the whole stack in lockstep, its ceiling, PX4 SIH, the real-time cycle."""
    rows = []
    ratio = b["single_step"].get("vs_c", {}).get("ratio_to_c")
    if ratio:
        label = "single-state step as a multiple of the same step in C, compiled in the run"
        value = f"`scalar_step` {ratio['scalar_step']:.1f}x, `Guidance.step` "
        rows.append([label, value + f"{ratio['Guidance.step']:.1f}x"])
    s = b.get("stack") or {}
    loop = (s.get("lockstep") or {}).get("loop_speed_x")
    if loop:
        label = "whole stack in lockstep (`tandem demo`: emulator, platform and bridge, two "
        label += "vehicles, 100 Hz, recording on), flight loop"
        rows.append([label, f"{loop:.1f}x real time"])
    cl = s.get("ceiling") or {}
    if "speed_x" in cl:
        label = "the emulator's own process in lockstep answered by a client that does nothing"
        label += " else: no bridge can make the stack faster"
        rows.append([label, f"{cl['speed_x']:.1f}x real time"])
    best = (s.get("px4_sih") or {}).get("best_stable")
    if best:
        label = "two PX4 SIH at rest, best stable `--speed-factor`"
        rows.append([label, f"{best['speed_x']:.1f}x real time (factor {best['factor']:g})"])
    rt = s.get("realtime") or {}
    lat, jit = rt.get("telemetry_to_setpoint_ms"), rt.get("cycle_jitter_ms")
    if lat and jit:
        label = "real time (`tandem pil --realtime --law smooth`)"
        value = f"telemetry to setpoint p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms; "
        value += f"cycle jitter p99 {jit['p99']:.2f} ms"
        sd = rt.get("start_delay_ms")
        if sd:  # event-driven: the bridge's own part of the jitter
            value += f" (the bridge's start after the completing sample p99 {sd['p99']:.2f} ms)"
        rows.append([label, value])
    return rows


def speed_block(b: dict[str, Any]) -> str:
    step = b["single_step"]["Guidance.step"]
    big = max(b["batch"], key=int)
    mc = b["montecarlo"]
    mc2 = mc.get("dask-2") or mc["pool-2"]  # on Dask where it is installed (benchmarks.suite)
    seq = b["sequential"]
    rows = [
        ["one guidance cycle (`Guidance.step`)",
         f"{step['p50_us']:.0f} us median, {step['mean_us']:.0f} us mean, "
         f"{step['p99_us']:.0f} us p99"],
        [f"batched simulator at {int(big):,} runs",
         f"{b['batch'][big]['sim_per_run_step_us']:.2f} us per run-step"],
        ["both Monte Carlo cases (1,000 runs), 2 workers", f"{mc2['total_s']:.1f} s"],
        ["the same runs one after another (single-run simulator)",
         f"{seq['wall_s']:.0f} s" + (" (extrapolated from a sample)" if b.get("quick") else "")],
        ["speed-up of the Monte Carlo engine", f"{b['targets']['mc_speedup_2_workers']:.0f}x"],
    ]  # fmt: skip
    if "emulator_lockstep" in b:
        e = b["emulator_lockstep"]
        label = "emulator in lockstep (two vehicles, a client answering every step)"
        value = f"{e['steps_per_s']:.0f} steps per second ({e['sim_speed_x']:.1f}x real time)"
        rows.append([label, value])
    if "study" in b:
        st = b["study"]
        rows.append([f"a {st.get('runs', 0):,}-run study", _study_text(st)])
    rows += _stack_rows(b)
    m = b["machine"]
    load = b.get("load_average_1min")
    shared = (
        f" The machine was shared while it ran (load average {load:.1f} on {m['cpus']} cores): "
        "rerun on an idle machine for representative times."
        if load is not None and load > m["cpus"]
        else ""
    )
    return "\n".join(
        [
            ("`python -m benchmarks --quick`" if b.get("quick") else "`make bench`")
            + f" on {m['cpus']} cores, Python {m['python']}, numpy {m['numpy']}.{shared}",
            "",
            markdown(["what", "measured"], rows),
        ]
    )


def _study_text(st: dict[str, Any]) -> str:
    return (
        f"{st['wall_s']:.1f} s on {st['workers']} workers, peak memory "
        f"{st['peak_rss_main_mb']:.0f} MB (largest worker {st['peak_rss_largest_worker_mb']:.0f} "
        f"MB), {st['trajectory_mb']:.1f} MB of decimated trajectories kept instead of "
        f"{st['full_series_would_need_mb'] / 1024:.1f} GB of time series"
    )


# ---------------------------------------------------------------------------------------
# the README


MARKER = re.compile(
    r"<!-- results:(?P<name>\w+)(?P<attrs>[^>]*)-->\n(?P<body>.*?)<!-- /results:(?P=name) -->",
    re.S,
)


@dataclass
class Block:
    name: str
    attrs: dict[str, str]
    body: str


def read_blocks(text: str) -> dict[str, Block]:
    out = {}
    for m in MARKER.finditer(text):
        attrs = dict(re.findall(r"(\w+)=(\S+)", m["attrs"]))
        out[m["name"]] = Block(m["name"], attrs, m["body"])
    return out


def replace_block(text: str, name: str, body: str, attrs: dict[str, str] | None = None) -> str:
    """`text` with the block `name` replaced (it must exist)."""
    if name not in read_blocks(text):
        raise ValueError(f"README: no <!-- results:{name} --> ... <!-- /results:{name} --> block")
    a = "".join(f" {k}={v}" for k, v in (attrs or {}).items())
    new = f"<!-- results:{name}{a} -->\n{body.rstrip()}\n<!-- /results:{name} -->"
    return MARKER.sub(lambda m: new if m["name"] == name else m[0], text)


# ---------------------------------------------------------------------------------------
# the staleness check of the sim tables


def _float(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def check_sim(readme_body: str, readme_fingerprint: str | None,
              summaries: Sequence[dict[str, Any]]) -> list[str]:  # fmt: skip
    """Every disagreement between the README's sim tables and fresh summaries (empty: none)."""
    fresh = sim_rows([s for s in summaries if s["kind"] == "stationary"]) + sim_rows(
        [s for s in summaries if s["kind"] == "maneuvering"]
    )
    shown = parse_markdown_rows(readme_body)
    same = readme_fingerprint == numerics_fingerprint()
    problems = []
    if [r[:2] for r in shown] != [r[:2] for r in fresh]:
        return [f"rows differ: README {[r[:2] for r in shown]} vs fresh {[r[:2] for r in fresh]}"]
    for old, new in zip(shown, fresh, strict=True):
        for col, a, b in zip(SIM_HEAD, old, new, strict=True):
            if a == b:
                continue
            where = f"{old[0]} {old[1]}, {col}: README {a}, fresh {b}"
            if same or old[1] != "paper" or col not in PAPER_SAMPLED:
                problems.append(where)
                continue
            # other numerics: the paper law's sampled cells must still meet the rules
            va = _float(a)
            if col in TOLERANCE and (va is None or abs(va) >= TOLERANCE[col]):
                problems.append(where + f" (outside the {TOLERANCE[col]} deg tolerance)")
            elif col == "t_land s" and (va is None or abs(va - float(b)) > T_LAND_SLACK_S):
                problems.append(where + f" (more than {T_LAND_SLACK_S} s apart)")
            elif col == "touchdown m/s" and (va is None or not 0.0 < va < SOFT_MPS):
                problems.append(where + " (not a soft touchdown)")
            elif col == "residual rho / e_xi deg" and not (_residuals_ok(a) and _residuals_ok(b)):
                problems.append(where + f" (outside the {RESIDUAL_TOL_DEG} deg tolerances)")
    return problems


def _residuals_ok(cell: str) -> bool:
    """'0.21 / 0.77' or '- / 0.77': each angle present is within its tolerance."""
    parts = [q.strip() for q in cell.split("/")]
    if len(parts) != 2:
        return False
    for text, tol in zip(parts, RESIDUAL_TOL_DEG, strict=True):
        if text == "-":
            continue
        v = _float(text)
        if v is None or abs(v) >= tol:
            return False
    return True


# ---------------------------------------------------------------------------------------


Sections = dict[str, tuple[str, dict[str, str]]]


def generate(
    names: Sequence[str], work: Path, speed_json: Path | None, log: Callable[[str], None] = print
) -> Sections:
    """{section: (markdown body, marker attributes)} from fresh runs."""
    out: Sections = {}
    for name in names:
        log(f"results: {name} ...")
        if name == "sim":
            out[name] = (sim_block(run_sim(work)), {"numerics": numerics_fingerprint()})
        elif name == "montecarlo":
            out[name] = (montecarlo_block(run_montecarlo(work)), {})
        elif name == "compare":
            out[name] = (compare_block(run_compare(work)), {})
        elif name == "demo":
            out[name] = (demo_block(run_demo(work)), {})
        elif name == "speed":
            out[name] = (speed_block(run_speed(work, speed_json)), {})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.results",
                                description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("--only", help=f"comma-separated sections (default all: {','.join(SECTIONS)})")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    p.add_argument("--readme", default=str(README), help="the README to update")
    p.add_argument("--speed-json", help="use this bench.json (from `make bench`) for speed")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.only.split(",")] if args.only else list(SECTIONS)
    bad = [n for n in names if n not in SECTIONS]
    if bad:
        p.error(f"--only: unknown section(s) {bad}; sections: {', '.join(SECTIONS)}")
    readme = Path(args.readme)
    text = readme.read_text(encoding="utf-8")
    blocks = read_blocks(text)
    missing = [n for n in names if n not in blocks]
    if missing:
        p.error(f"{readme}: no results block for {missing}")
    with tempfile.TemporaryDirectory(prefix="tandem-results-") as tmp:
        fresh = generate(names, Path(tmp), Path(args.speed_json) if args.speed_json else None)
    new = text
    for name, (body, attrs) in fresh.items():
        new = replace_block(new, name, body, attrs)
    if args.check:
        stale = [n for n in names if read_blocks(new)[n].body != blocks[n].body]
        for n in stale:
            print(f"{readme}: results:{n} is stale", file=sys.stderr)
        return 1 if stale else 0
    readme.write_text(new, encoding="utf-8")
    print(f"wrote {', '.join(names)} into {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
