"""The benchmark suite of issue 3, measured in one process run, printed and written as JSON.

1. single-state guidance step: `guidance.controller.Guidance.step` (the real-time API) and
   `decide` on 0-d inputs, per call: mean, p50, p99, max over `--step-calls` calls;
2. batch cost per run-step of the simulator (`simulate_batch`, 10 s of flight, no run
   lands) at N = 100, 1,000, 10,000 runs, and of `decide` alone on N-arrays;
3. wall time of both Monte Carlo cases (scenarios/montecarlo-case{1,2}.toml, 500 runs each,
   paper law) with 1 and 2 workers;
4. the same 1,000 runs one after another through the single-run simulator
   (`simulate_batch([case])` each); `--quick` times a sample and extrapolates (labelled);
5. a `--study-runs` (10,000) run study on 2 workers: wall time and peak memory (max RSS of
   this process and of the largest worker), beside what full time series would need.

Targets (issue 3): Monte Carlo >= 20x faster than (4); batch per run-step at 10,000 runs
<= 1/20 of the single-state step.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import singlestep, stack
from guidance.allocation import uav_positions, uav_velocities
from guidance.controller import Guidance, Plan, decide
from guidance.sim import SERIES, simulate_batch
from studies import cluster
from studies import montecarlo as mc

ROOT = Path(__file__).resolve().parents[1]
SPECS = {
    "case1": ROOT / "scenarios" / "montecarlo-case1.toml",
    "case2": ROOT / "scenarios" / "montecarlo-case2.toml",
}
BATCH_SIZES = (100, 1_000, 10_000)
BATCH_T_S = 10.0  # simulated seconds per batch measurement (no run lands this early)


def _stats_us(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    return {
        "mean_us": float(us.mean()),
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "calls": int(us.size),
    }


def bench_single_step(calls: int) -> dict[str, Any]:
    """Per-call cost of one guidance cycle on a single state (0-d arrays)."""
    spec = mc.load_montecarlo_spec(SPECS["case1"])
    case = mc.build_case(spec, 0)
    ini = case.initial
    p_a, p_b = uav_positions(ini.p_u, ini.xi, case.link.L, case.link.sigma)
    v_a, v_b = uav_velocities(ini.v_u, ini.xi, ini.omega, case.link.L, case.link.sigma)
    g = Guidance(case)
    plan = Plan.from_case(case)
    args = (
        plan,
        ini.p_u[0],
        ini.p_u[1],
        ini.v_u[0],
        ini.v_u[1],
        ini.xi,
        ini.omega,
        ini.p_p[0],
        ini.p_p[1],
        ini.v_p[0],
        ini.v_p[1],
        case.theta_d,
    )
    out = {}
    for name, fn in (
        ("Guidance.step", lambda: g.step(p_a, v_a, p_b, v_b, ini.p_p, ini.v_p)),
        ("decide_0d", lambda: decide(*args)),
    ):
        for _ in range(min(1000, calls)):
            fn()  # warm-up
        ns = np.empty(calls, dtype=np.int64)
        clock = time.perf_counter_ns
        for i in range(calls):
            t0 = clock()
            fn()
            ns[i] = clock() - t0
        out[name] = _stats_us(ns)
    out["vs_c"] = singlestep.bench(g, (p_a, v_a, p_b, v_b, ini.p_p, ini.v_p), args, decide, calls)
    return out


def bench_batch(sizes: tuple[int, ...]) -> dict[str, Any]:
    """Simulator and decide cost per run-step at each batch size (case-2 initial states)."""
    spec = mc.load_montecarlo_spec(SPECS["case2"])
    out = {}
    for n in sizes:
        cases = [mc.build_case(spec, i) for i in range(n)]
        cases = [replace(c, sim=replace(c.sim, t_max=BATCH_T_S)) for c in cases]
        steps = math.floor(BATCH_T_S / cases[0].sim.dt + 1e-9)
        t0 = time.perf_counter()
        res = simulate_batch(cases)
        wall = time.perf_counter() - t0
        assert all(r.summary["outcome"] == "timeout" for r in res), "a run ended early"
        plan = Plan.from_case(cases[0])
        ini = [c.initial for c in cases]

        def col(f: Any, ini: list[Any] = ini) -> np.ndarray:
            return np.array([f(i) for i in ini])

        st = (
            col(lambda i: i.p_u[0]),
            col(lambda i: i.p_u[1]),
            col(lambda i: i.v_u[0]),
            col(lambda i: i.v_u[1]),
            col(lambda i: i.xi),
            col(lambda i: i.omega),
            col(lambda i: i.p_p[0]),
            col(lambda i: i.p_p[1]),
            col(lambda i: i.v_p[0]),
            col(lambda i: i.v_p[1]),
        )
        theta_d = np.array([c.theta_d for c in cases])
        reps = max(5, 20_000 // n)
        decide(plan, *st, theta_d)
        t1 = time.perf_counter()
        for _ in range(reps):
            decide(plan, *st, theta_d)
        dwall = time.perf_counter() - t1
        out[str(n)] = {
            "runs": n,
            "steps": steps,
            "sim_wall_s": wall,
            "sim_per_run_step_us": wall / (n * steps) * 1e6,
            "decide_per_run_us": dwall / (reps * n) * 1e6,
        }
    return out


def bench_montecarlo(workers: tuple[int, ...]) -> dict[str, Any]:
    """Wall time of both paper cases (500 runs each, paper law): in-process (key "1") and on
    a Dask LocalCluster of each worker count (key "dask-N"; cluster start not timed), or on
    a process pool where dask is not installed ("pool-N"). Throughput in runs/s."""
    out: dict[str, Any] = {}
    for w in (1, *workers):
        inproc = w == 1 and "1" not in out
        key = "1" if inproc else (f"dask-{w}" if cluster.have_dask() else f"pool-{w}")
        if key in out:
            continue
        row: dict[str, Any] = {"workers": w}
        total = 0.0
        with contextlib.ExitStack() as stack:
            sched = None
            if not inproc and cluster.have_dask():
                from distributed import LocalCluster

                lc = stack.enter_context(
                    LocalCluster(
                        n_workers=w,
                        threads_per_worker=1,
                        host="127.0.0.1",
                        dashboard_address=None,
                        silence_logs=40,
                    )
                )
                sched = lc.scheduler_address
            for name, path in SPECS.items():
                spec = mc.load_montecarlo_spec(path)
                t0 = time.perf_counter()
                res = mc.run_montecarlo(spec, workers=w, scheduler=sched)
                wall = time.perf_counter() - t0
                s = mc.summarise(res, wall)
                row[name] = {
                    "runs": spec.runs,
                    "wall_s": wall,
                    "succeeded": s["success"]["succeeded"],
                    "runs_per_s": spec.runs / wall,
                }
                total += wall
        row["total_s"] = total
        row["runs_per_s"] = sum(row[n]["runs"] for n in SPECS) / total
        out[key] = row
    return out


def bench_sequential(sample_every: int) -> dict[str, Any]:
    """The same 1,000 runs one after another, each through `simulate_batch([case])`."""
    cases = []
    for path in SPECS.values():
        spec = mc.load_montecarlo_spec(path)
        cases += [mc.build_case(spec, i) for i in range(spec.runs)]
    chosen = cases[::sample_every]
    t0 = time.perf_counter()
    for c in chosen:
        simulate_batch([c])
    wall = time.perf_counter() - t0
    return {
        "runs_total": len(cases),
        "runs_timed": len(chosen),
        "wall_timed_s": wall,
        "wall_s": wall * len(cases) / len(chosen),
        "estimated": len(chosen) < len(cases),
        "per_run_s": wall / len(chosen),
    }


def bench_study(runs: int, workers: int) -> dict[str, Any]:
    """A large study (case 2, paper law): wall time and peak memory; no time series kept."""
    spec = mc.load_montecarlo_spec(SPECS["case2"]).with_(runs=runs)
    t0 = time.perf_counter()
    res = mc.run_montecarlo(spec, workers=workers)
    wall = time.perf_counter() - t0
    s = mc.summarise(res, wall)
    steps = sum(r.summary["steps"] + 1 for r in res.records)
    kept = [r.traj for r in res.records if r.traj is not None]
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {
        "runs": runs,
        "workers": workers,
        "wall_s": wall,
        "succeeded": s["success"]["succeeded"],
        "peak_rss_main_mb": self_kb / 1024,
        "peak_rss_largest_worker_mb": child_kb / 1024,
        "trajectories_kept": len(kept),
        "trajectory_mb": sum(t.nbytes for t in kept) / 2**20,
        "full_series_would_need_mb": steps * len(SERIES) * 8 / 2**20,
    }


def _table(r: dict[str, Any]) -> str:
    m = r["machine"]
    la0, la1 = m.get("load_average_at_start"), m.get("load_average_at_end")
    lines = [f"machine: {m['cpus']} cpus, 1-min load average {la0[0]:.1f} at start, "
             f"{la1[0]:.1f} at end (ratios below are measured in this run)"]  # fmt: skip
    st = r["single_step"]
    for name, s in st.items():
        if name == "vs_c":
            continue
        lines.append(
            f"single-state {name:14s} mean {s['mean_us']:8.1f} us  p50 {s['p50_us']:8.1f}  "
            f"p99 {s['p99_us']:8.1f}  max {s['max_us']:9.1f}  ({s['calls']} calls)"
        )
    vc = st["vs_c"]
    c_us = vc["us"].get("C")
    lines.append(f"single-state step, {vc['clock']} ({vc['rounds']} rounds):")
    for name, us in vc["us"].items():
        ratio = f"{us / c_us:7.1f}x C" if c_us else ""
        lines.append(f"  {name:14s} {us:9.3f} us  {ratio}")
    for name, note in vc["notes"].items():
        lines.append(f"  {name:14s} {note}")
    if c_us:
        lines.append(f"  C results equal to the Python step: {vc['c_equal_results']}")
    for n, b in r["batch"].items():
        ratio = (
            f" ({b['sim_per_run_step_us'] / c_us:.1f}x / {b['decide_per_run_us'] / c_us:.1f}x C)"
            if c_us
            else ""
        )
        lines.append(
            f"batch N = {int(n):6d}: simulator {b['sim_per_run_step_us']:7.3f} us/run-step"
            f", decide {b['decide_per_run_us']:7.3f} us/run{ratio}"
        )
    for w, row in r["montecarlo"].items():
        c1, c2 = row["case1"], row["case2"]
        where = "in-process" if w == "1" else w.replace("-", ", ") + " workers"
        lines.append(
            f"Monte Carlo {where:18s}: case1 {c1['wall_s']:6.1f} s ({c1['succeeded']}/500), "
            f"case2 {c2['wall_s']:6.1f} s ({c2['succeeded']}/500), total {row['total_s']:6.1f} s,"
            f" {row['runs_per_s']:6.1f} runs/s"
        )
    sq = r["sequential"]
    est = f" (estimated from {sq['runs_timed']} runs)" if sq["estimated"] else ""
    lines.append(
        f"sequential single runs: {sq['runs_total']} runs {sq['wall_s']:8.1f} s"
        f" ({sq['per_run_s']:.3f} s/run){est}"
    )
    if r.get("study"):
        s = r["study"]
        lines.append(
            f"study {s['runs']} runs on {s['workers']} workers: {s['wall_s']:.1f} s, "
            f"{s['succeeded']} succeeded; peak RSS main {s['peak_rss_main_mb']:.0f} MB, "
            f"worker {s['peak_rss_largest_worker_mb']:.0f} MB; trajectories "
            f"{s['trajectory_mb']:.1f} MB; full series would need "
            f"{s['full_series_would_need_mb']:.0f} MB"
        )
    if r.get("stack"):
        lines += stack.table(r["stack"])
    t = r["targets"]
    lines.append(
        f"target MC speed-up vs sequential >= 20x: {t['mc_speedup_2_workers']:.1f}x "
        f"(2 workers), {t['mc_speedup_1_worker']:.1f}x (1 worker) -> "
        f"{'met' if t['mc_speedup_met'] else 'NOT met'}"
    )
    if "dask_scaling_2" in t:
        lines.append(
            f"target Dask 2 workers >= 0.8 x 2 x 1 worker: {t['dask_scaling_2']:.2f}x the "
            f"1-worker throughput -> {'met' if t['dask_scaling_met'] else 'NOT met'}"
        )
    lines.append(
        f"target batch run-step at 10k <= step/20: ratio {t['decide_over_batch_10k']:.1f} "
        f"(decide 0-d / decide per run; Guidance.step / simulator run-step "
        f"{t['step_over_batch_10k']:.1f}) -> "
        f"{'met' if t['batch_ratio_met'] else 'NOT met'}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    p.add_argument(
        "--quick",
        action="store_true",
        help="1e4 step calls, 1 in 20 sequential runs timed, 2,000-run study",
    )
    p.add_argument("--step-calls", type=int, help="single-state calls (default 1e5)")
    p.add_argument("--study-runs", type=int, help="runs of the memory study (default 10,000)")
    p.add_argument("--out", default="bench.json", help="JSON output (default bench.json)")
    p.add_argument("--no-stack", action="store_true", help="skip the whole-stack section")
    p.add_argument("--no-px4", action="store_true", help="skip PX4 SIH even where present")
    args = p.parse_args(argv)
    calls = args.step_calls or (10_000 if args.quick else 100_000)
    study_runs = (
        args.study_runs if args.study_runs is not None else (2_000 if args.quick else 10_000)
    )
    t_all = time.perf_counter()
    r: dict[str, Any] = {
        "machine": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average_at_start": os.getloadavg(),
        },
        "quick": args.quick,
    }
    print("single-state step ...", flush=True)
    r["single_step"] = bench_single_step(calls)
    print("batch cost per run-step ...", flush=True)
    r["batch"] = bench_batch(BATCH_SIZES)
    n_cpu = os.cpu_count() or 1
    counts = tuple(sorted({1, 2, n_cpu}))
    print(f"Monte Carlo, both cases, in-process and on {counts} workers ...", flush=True)
    r["montecarlo"] = bench_montecarlo(counts)
    print("the same 1,000 runs one after another ...", flush=True)
    r["sequential"] = bench_sequential(20 if args.quick else 1)
    if study_runs > 0:
        print(f"{study_runs}-run study ...", flush=True)
        r["study"] = bench_study(study_runs, 2)
    if not args.no_stack:
        print("whole stack: lockstep demo, real-time PIL, PX4 SIH ...", flush=True)
        r["stack"] = stack.bench(px4=not args.no_px4, moving=not args.quick)
    seq = r["sequential"]["wall_s"]
    mcs = r["montecarlo"]
    pre = "dask" if "dask-2" in mcs else "pool"
    mc1, mc2 = mcs["1"]["total_s"], mcs[f"{pre}-2"]["total_s"]
    big = r["batch"][str(BATCH_SIZES[-1])]
    r["targets"] = {
        "mc_speedup_1_worker": seq / mc1,
        "mc_speedup_2_workers": seq / mc2,
        "mc_speedup_met": seq / min(mc1, mc2) >= 20.0,
        "step_over_batch_10k": r["single_step"]["Guidance.step"]["mean_us"]
        / big["sim_per_run_step_us"],
        "decide_over_batch_10k": r["single_step"]["decide_0d"]["mean_us"]
        / big["decide_per_run_us"],
        # the same function (decide) on one state and per run of a batch: Guidance.step
        # no longer runs decide (guidance.scalar_step), so it is no yardstick for batching
        "batch_ratio_met": r["single_step"]["decide_0d"]["mean_us"] / big["decide_per_run_us"]
        >= 20.0,
    }
    if pre == "dask":
        scale = mcs["dask-2"]["runs_per_s"] / mcs["dask-1"]["runs_per_s"]
        r["targets"]["dask_scaling_2"] = scale
        r["targets"]["dask_scaling_met"] = scale >= 1.6
    r["wall_s"] = time.perf_counter() - t_all
    r["machine"]["load_average_at_end"] = os.getloadavg()
    print()
    print(_table(r))
    out = Path(args.out)
    out.write_text(json.dumps(r, indent=2) + "\n", encoding="utf-8")
    print(f"\nwritten: {out} (total {r['wall_s']:.0f} s)")
    return 0
