"""Full-scale fuzzing of the receive paths (`python -m benchmarks.fuzz`).

    python -m benchmarks.fuzz [--target emulator|bridge] [--frames 100000] [--seed 1]
                              [--json out.json]

`--target bridge` (`benchmarks.fuzz_bridge`): the frames as telemetry into the bridge's
`AutopilotLink` receive path and as many platform messages into its `PlatformFeed`.

Runs `benchmarks.fuzz_mavlink.run_fuzz`: the frames in-process (state compared around every
one, tracemalloc over a window), then over UDP into a running emulator; prints the counts,
the durations and every finding with the (seed, index) that reproduces it. Exit code 1 when
anything was found.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from benchmarks.fuzz_mavlink import run_fuzz


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fuzz", description=__doc__)
    p.add_argument("--target", choices=("emulator", "bridge"), default="emulator",
                   help="whose receive path (default emulator)")  # fmt: skip
    p.add_argument("--frames", type=int, default=100_000, help="cases (default 100000)")
    p.add_argument("--seed", type=int, default=1, help="case stream seed (default 1)")
    p.add_argument("--traced", type=int, default=5000,
                   help="cases per emulator run under tracemalloc (default 5000)")  # fmt: skip
    p.add_argument("--no-udp", action="store_true", help="skip the UDP phase")
    p.add_argument("--json", help="also write the report here")
    args = p.parse_args(argv)
    if args.frames < 10 or args.seed < 0 or args.traced < 0:
        p.error("--frames must be >= 10, --seed and --traced >= 0")
    if args.target == "bridge":
        return bridge_main(args)
    t0 = time.perf_counter()
    rep = run_fuzz(args.frames, args.seed, udp=not args.no_udp, traced=args.traced,
                   progress=lambda s: print(f"fuzz: {s}", flush=True))  # fmt: skip
    total = time.perf_counter() - t0
    s = rep.summary()
    s["seconds"]["total"] = round(total, 2)
    s["seed"] = args.seed
    print(f"fuzz: {s['frames']} frames, seed {args.seed}, {total:.1f} s "
          f"(in-process {s['seconds'].get('in_process', 0):.1f} s, "
          f"udp {s['seconds'].get('udp', 0):.1f} s)")  # fmt: skip
    print("fuzz: by kind " + ", ".join(f"{k} {v}" for k, v in s["by_kind"].items()))
    print(
        f"fuzz: memory growth (tracemalloc) {s['memory_growth_bytes']} B, "
        f"RSS {s['rss_growth_bytes'] / 1e6:.1f} MB"
    )
    print(f"fuzz: telemetry {s['telemetry_hz']} Hz under load ({s['telemetry_idle_hz']} Hz "
          f"idle); a valid command answered after: {s['answers_after']}")  # fmt: skip
    return _finish(s, args)


def _finish(s: dict, args: argparse.Namespace) -> int:
    """Print every finding with the (seed, index) that reproduces it; exit 1 if any."""
    for f in s["findings"]:
        print(f"FINDING seed={f['seed']} index={f['index']} kind={f['kind']} "
              f"path={f['path']}: {f['what']}")  # fmt: skip
    print(f"fuzz: {len(s['findings'])} finding(s)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(s, fh, indent=1)
    return 1 if s["findings"] else 0


def bridge_main(args: argparse.Namespace) -> int:
    """The bridge's receive paths (`benchmarks.fuzz_bridge.run_bridge_fuzz`)."""
    from benchmarks.fuzz_bridge import run_bridge_fuzz

    t0 = time.perf_counter()
    rep = run_bridge_fuzz(args.frames, args.seed, traced=args.traced,
                          progress=lambda s: print(f"fuzz: {s}", flush=True))  # fmt: skip
    s = rep.summary()
    s["seconds"]["total"] = round(time.perf_counter() - t0, 2)
    s["seed"], s["target"] = args.seed, "bridge"
    s["platform_feed"] = rep.platform_counts
    print(f"fuzz: bridge, {s['frames']} telemetry frames + {s['frames']} platform messages, "
          f"seed {args.seed}, {s['seconds']['total']:.1f} s ({s['seconds']})")  # fmt: skip
    print("fuzz: by kind " + ", ".join(f"{k} {v}" for k, v in s["by_kind"].items()))
    print(f"fuzz: memory growth (tracemalloc, per traced window) {s['memory_growth_bytes']} B")
    print(f"fuzz: platform feed {s['platform_feed']}")
    return _finish(s, args)


if __name__ == "__main__":
    sys.exit(main())
