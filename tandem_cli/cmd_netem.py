"""`tandem netem`: run fault-injecting MAVLink relays on loopback (see sim_autopilot/netem.py).

    tandem netem --listen 127.0.0.1:14600 --upstream 127.0.0.1:14580 --loss 0.1 --jitter-ms 50
    tandem netem --listen 127.0.0.1:14600 --upstream 127.0.0.1:14580 \\
                 --listen 127.0.0.1:14601 --upstream 127.0.0.1:14581 --seed 3 \\
                 --rule up:SET_POSITION_TARGET_LOCAL_NED:loss=0.3 --blackout 20:2

`--listen`/`--upstream` (and optionally `--ground`/`--upstream-bind`) repeat, paired in
order: one relay per vehicle, relay i seeded with seed * 1000 + i. The impairment options
apply to both directions; `--rule DIR:MSG:key=value,...` overrides one direction (up, down
or both) for one message (a name or id, `*` for the direction default). Prints
``READY {json}`` once bound, ``STATS {json}`` every --stats-interval, ``DONE {json}`` with
the counters on exit (after --duration, or on Ctrl-C). Bad input: exit code 2, one line on
stderr naming the option.

The parser is built by `add_relay_arguments` and the config by `config_from_args`, so
other sub-commands (the sweep) can reuse both.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from typing import Any

from sim_autopilot.netem import (
    DIRECTIONS,
    IMPAIRMENT_FIELDS,
    Blackout,
    DirectionRules,
    GilbertElliott,
    Impairments,
    NetemConfig,
    Relay,
    loopback_addr,
    msg_id,
)
from studies.cluster import SCHEDULER_HELP, ClusterError, describe


class NetemArgsError(ValueError):
    """Invalid `tandem netem` input; the text names the option."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "netem",
        help="fault-injecting MAVLink relay on loopback (loss, delay, jitter, duplication, ...)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_relay_arguments(p)
    w = p.add_argument_group("tolerance sweep (tandem_cli/sweep.py; no --listen/--upstream)")
    w.add_argument("--sweep", action="store_true",
                   help="fly the stationary and M1 missions over the loss x jitter x "
                   "dup+reorder grid; writes sweep.md, sweep.png, sweep.json")  # fmt: skip
    w.add_argument("--sweep-fast", action="store_true", help="only the 2-cell fast grid")
    w.add_argument("--sweep-out", default="runs/sweep", help="output directory")
    w.add_argument("--jobs", type=int, default=2, help="missions flown at once (default 2)")
    w.add_argument("--seeds", type=int, default=1,
                   help="seeds per cell: --seed, --seed+1, ... (default 1; the multi-seed "
                   "table with delivery rates and Wilson intervals is cells.md)")  # fmt: skip
    w.add_argument("--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP)
    w.add_argument(
        "--losses",
        type=_floats,
        metavar="P,P,...",
        help="only these loss probabilities (default 0,0.05,0.1,0.2,0.3)",
    )
    w.add_argument(
        "--jitters",
        type=_floats,
        metavar="MS,MS,...",
        help="only these jitters [ms] (default 0,20,50,100)",
    )
    w.add_argument(
        "--dup-reorder",
        choices=("off", "on", "both"),
        default="both",
        help="cells without, with, or both ways (default) of duplication+reordering",
    )
    w.add_argument("--flight", choices=("radio", "paper"), default="radio",
                   help="how the missions are flown: radio (smooth law, position loop in "
                   "the bridge, terminal tracking from 0.5 m over a moving platform: the "
                   "configuration for a radio link; default) or paper (the scenarios' law, "
                   "PX4's position loop, the scenarios' landing radius: the sweep before "
                   "issue 12's second part; docs/reliability.md)")  # fmt: skip
    p.set_defaults(func=run)


def _floats(text: str) -> tuple[float, ...]:
    """'0,0.1,0.2' -> (0.0, 0.1, 0.2); argparse turns a ValueError into a usage error."""
    try:
        out = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a comma-separated list of numbers (got {text!r})"
        ) from None
    if not out or not all(math.isfinite(x) and x >= 0.0 for x in out):
        raise argparse.ArgumentTypeError(f"finite numbers >= 0, at least one (got {text!r})")
    return out


def add_relay_arguments(p: argparse.ArgumentParser) -> None:
    """Every option of one relay set (addresses, impairments, rules, run control)."""
    a = p.add_argument_group("addresses (repeat for one relay per vehicle, paired in order)")
    a.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="127.0.0.1:PORT",
        help="where the ground side (bridge) sends; down traffic leaves from here",
    )
    a.add_argument(
        "--upstream",
        action="append",
        default=[],
        metavar="127.0.0.1:PORT",
        help="the autopilot's bound port (where up traffic goes)",
    )
    a.add_argument(
        "--ground",
        action="append",
        default=[],
        metavar="127.0.0.1:PORT",
        help="fixed destination of down traffic (a listening ground side); "
        "default: the last sender to --listen",
    )
    a.add_argument(
        "--upstream-bind",
        action="append",
        default=[],
        metavar="127.0.0.1:PORT",
        help="the relay's autopilot-facing port (default any free port); point "
        "an autopilot that sends first here",
    )
    i = p.add_argument_group("impairments (both directions; override with --rule)")
    i.add_argument("--seed", type=int, default=0, help="RNG seed (default 0)")
    i.add_argument("--loss", type=float, default=0.0, help="Bernoulli loss probability")
    i.add_argument(
        "--burst",
        metavar="P/R[/LG/LB]",
        help="Gilbert-Elliott loss: P(good->bad), P(bad->good), loss in good, in bad",
    )
    i.add_argument("--delay-ms", type=float, default=0.0, help="fixed delay [ms]")
    i.add_argument(
        "--jitter-ms", type=float, default=0.0, help="extra delay uniform in [0, jitter] [ms]"
    )
    i.add_argument(
        "--out-of-order",
        action="store_true",
        help="let jitter reorder segments (default: FIFO, like a serial radio)",
    )
    i.add_argument("--duplicate", type=float, default=0.0, help="duplication probability")
    i.add_argument(
        "--reorder",
        type=float,
        default=0.0,
        help="probability a segment is held back behind the next one",
    )
    i.add_argument(
        "--reorder-hold-ms",
        type=float,
        default=50.0,
        help="longest hold of a reordered segment [ms] (default 50)",
    )
    i.add_argument("--corrupt", type=float, default=0.0, help="bit-flip probability per segment")
    i.add_argument("--corrupt-bits", type=int, default=1, help="bits flipped (default 1)")
    i.add_argument(
        "--rule",
        action="append",
        default=[],
        metavar="DIR:MSG:key=value,...",
        help=f"per-direction / per-message override; keys: {', '.join(_RULE_KEYS)}",
    )
    i.add_argument(
        "--blackout",
        action="append",
        default=[],
        metavar="START:DURATION[:DIR]",
        help="nothing passes for DURATION s from START s after start (repeatable)",
    )
    r = p.add_argument_group("run control")
    r.add_argument(
        "--duration",
        type=float,
        default=0.0,
        help="stop after this many seconds (default: run until interrupted)",
    )
    r.add_argument("--stats-interval", type=float, default=0.0,
                   help="print STATS lines this often [s] (default: never)")  # fmt: skip


_RULE_KEYS = IMPAIRMENT_FIELDS


def _burst(text: str, what: str) -> GilbertElliott:
    parts = text.split("/")
    if len(parts) not in (2, 4):
        raise NetemArgsError(f"{what} {text!r}: must be P/R or P/R/LOSS_GOOD/LOSS_BAD")
    try:
        vals = [float(x) for x in parts]
        return GilbertElliott(*vals)
    except ValueError as exc:
        raise NetemArgsError(f"{what} {text!r}: {exc}") from None


def _value(key: str, text: str, what: str) -> Any:
    if key == "burst":
        return None if text.lower() in ("none", "off", "0") else _burst(text, what)
    if key == "in_order":
        if text.lower() not in ("true", "false", "1", "0"):
            raise NetemArgsError(f"{what}: in_order must be true or false, got {text!r}")
        return text.lower() in ("true", "1")
    try:
        return int(text) if key == "corrupt_bits" else float(text)
    except ValueError:
        raise NetemArgsError(f"{what}: {key} must be a number, got {text!r}") from None


def parse_rule(text: str) -> tuple[tuple[str, ...], int | None, dict[str, Any]]:
    """``DIR:MSG:key=value,...`` -> (directions, msgid or None for the default, changes)."""
    what = f"--rule {text!r}"
    parts = text.split(":", 2)
    if len(parts) != 3 or not parts[2]:
        raise NetemArgsError(f"{what}: must look like up:SET_POSITION_TARGET_LOCAL_NED:loss=1")
    d, m, kvs = parts
    if d not in (*DIRECTIONS, "both"):
        raise NetemArgsError(f"{what}: direction must be up, down or both, got {d!r}")
    dirs = DIRECTIONS if d == "both" else (d,)
    try:
        mid = None if m == "*" else msg_id(m)
    except ValueError as exc:
        raise NetemArgsError(f"{what}: {exc}") from None
    changes: dict[str, Any] = {}
    for kv in kvs.split(","):
        key, sep, val = kv.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in _RULE_KEYS:
            raise NetemArgsError(f"{what}: {kv!r} is not key=value with a key of {_RULE_KEYS}")
        changes[key] = _value(key, val.strip(), what)
    return dirs, mid, changes


def parse_blackout(text: str) -> Blackout:
    what = f"--blackout {text!r}"
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise NetemArgsError(f"{what}: must look like START:DURATION or START:DURATION:up")
    try:
        start, dur = float(parts[0]), float(parts[1])
    except ValueError:
        raise NetemArgsError(f"{what}: START and DURATION must be seconds") from None
    dirs = DIRECTIONS if len(parts) == 2 or parts[2] == "both" else (parts[2],)
    try:
        return Blackout(start, dur, dirs)
    except ValueError as exc:
        raise NetemArgsError(f"{what}: {exc}") from None


def config_from_args(args: argparse.Namespace) -> NetemConfig:
    """The NetemConfig the options describe; NetemArgsError names the bad option."""
    try:
        base = Impairments(
            loss=args.loss,
            burst=_burst(args.burst, "--burst") if args.burst else None,
            delay_ms=args.delay_ms,
            jitter_ms=args.jitter_ms,
            in_order=not args.out_of_order,
            duplicate=args.duplicate,
            reorder=args.reorder,
            reorder_hold_ms=args.reorder_hold_ms,
            corrupt=args.corrupt,
            corrupt_bits=args.corrupt_bits,
        )
    except ValueError as exc:  # "delay_ms: must be ..." -> "--delay-ms: must be ..."
        name, _, rest = str(exc).partition(": ")
        raise NetemArgsError(f"--{name.replace('_', '-')}: {rest}") from None
    rules = {d: DirectionRules(base) for d in DIRECTIONS}
    for text in args.rule:
        dirs, mid, changes = parse_rule(text)
        for d in dirs:
            r = rules[d]
            try:
                if mid is None:
                    rules[d] = replace(r, default=replace(r.default, **changes))
                else:
                    new = replace(r.by_msg.get(mid, r.default), **changes)
                    rules[d] = replace(r, by_msg={**r.by_msg, mid: new})
            except ValueError as exc:
                raise NetemArgsError(f"--rule {text!r}: {exc}") from None
    if args.seed < 0:
        raise NetemArgsError(f"--seed: must be >= 0, got {args.seed}")
    blackouts = tuple(parse_blackout(b) for b in args.blackout)
    return NetemConfig(up=rules["up"], down=rules["down"], blackouts=blackouts, seed=args.seed)


def relays_from_args(args: argparse.Namespace, config: NetemConfig) -> list[Relay]:
    """Bind one relay per --listen/--upstream pair (not started)."""
    n = len(args.listen)
    if n == 0 or len(args.upstream) != n:
        raise NetemArgsError(
            f"--listen/--upstream: give them in pairs (got {n} --listen, "
            f"{len(args.upstream)} --upstream)"
        )
    for opt in ("ground", "upstream_bind"):
        got = getattr(args, opt)
        if got and len(got) != n:
            raise NetemArgsError(f"--{opt.replace('_', '-')}: give one per relay ({n}) or none")
    try:
        addrs = [
            (
                loopback_addr(args.listen[i], "--listen"),
                loopback_addr(args.upstream[i], "--upstream"),
                loopback_addr(args.ground[i], "--ground") if args.ground else None,
                loopback_addr(args.upstream_bind[i], "--upstream-bind")
                if args.upstream_bind
                else ("127.0.0.1", 0),
            )
            for i in range(n)
        ]
    except ValueError as exc:
        raise NetemArgsError(str(exc)) from None
    relays: list[Relay] = []
    try:
        for i, (listen, upstream, ground, ubind) in enumerate(addrs):
            relays.append(
                Relay(listen, upstream, config.for_instance(i), ground=ground, upstream_bind=ubind)
            )
    except OSError as exc:
        for r in relays:
            r.stop()
        raise NetemArgsError(f"--listen/--upstream-bind: cannot bind: {exc}") from None
    return relays


def _fmt(addr: tuple[str, int]) -> str:
    return f"{addr[0]}:{addr[1]}"


def _line(tag: str, obj: Any) -> None:
    print(f"{tag} {json.dumps(obj, sort_keys=True)}", flush=True)


def run_sweep_cli(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tandem_cli.sweep import FLIGHTS, grid, run_sweep, write_reports

    if args.listen or args.upstream:
        print("tandem netem: --sweep: runs its own relays; drop --listen/--upstream",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.jobs < 1:
        print(f"tandem netem: --jobs: must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    if args.seed < 0:
        print(f"tandem netem: --seed: must be >= 0, got {args.seed}", file=sys.stderr)
        return 2
    if args.seeds < 1:
        print(f"tandem netem: --seeds: must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    out = Path(args.sweep_out)
    dups = {"off": (False,), "on": (True,), "both": (False, True)}[args.dup_reorder]
    axes = {"dup_reorder": dups}
    if args.losses is not None:
        if any(x > 1.0 for x in args.losses):
            print(f"tandem netem: --losses: probabilities must be <= 1 (got {args.losses})",
                  file=sys.stderr)  # fmt: skip
            return 2
        axes["losses"] = args.losses
    if args.jitters is not None:
        axes["jitters_ms"] = args.jitters
    cells = grid(fast=args.sweep_fast, **axes)
    try:
        for c in cells:
            c.impairments()
    except ValueError as exc:
        print(f"tandem netem: --jitters: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()

    def show(row: dict[str, Any]) -> None:
        print(f"SWEEP {row['case']:<9} loss {row['loss']:.0%} jitter {row['jitter_ms']:g} ms "
              f"dup/reorder {'on' if row['dup_reorder'] else 'off'}: {row['result']} "
              f"({row.get('reason', '')}) {row.get('wall_s', '-')} s", flush=True)  # fmt: skip

    seeds = range(args.seed, args.seed + args.seeds)
    print(f"sweep of {len(cells)} cells x {len(seeds)} seed(s) on "
          f"{describe(args.jobs, args.scheduler)}", flush=True)  # fmt: skip
    try:
        rows = run_sweep(cells, out, seed=args.seed, jobs=args.jobs, progress=show,
                         scheduler=args.scheduler, seeds=seeds,
                         flight=FLIGHTS[args.flight])  # fmt: skip
    except ClusterError as exc:
        print(f"tandem netem: --{exc}", file=sys.stderr)
        return 2
    wall = time.monotonic() - t0
    meta = {"cells": len(cells), "runs": len(rows), "wall_s": round(wall, 1), "seed": args.seed,
            "seeds": list(seeds), "jobs": args.jobs, "scheduler": args.scheduler,
            "flight": args.flight, "cell_labels": [c.label for c in cells]}  # fmt: skip
    paths = write_reports(rows, out, meta)
    print(paths["md"].read_text())
    print(paths["cells"].read_text())
    print(f"DONE sweep of {len(rows)} runs in {wall:.0f} s wall ({args.jobs} jobs): "
          + ", ".join(str(p) for p in paths.values()))  # fmt: skip
    return 0 if all(r["result"] != "failed" for r in rows) else 1


def run(args: argparse.Namespace) -> int:
    if getattr(args, "sweep", False) or getattr(args, "sweep_fast", False):
        return run_sweep_cli(args)
    try:
        if args.duration < 0 or args.stats_interval < 0:
            raise NetemArgsError("--duration/--stats-interval: must be >= 0")
        config = config_from_args(args)
        relays = relays_from_args(args, config)
    except NetemArgsError as exc:
        print(f"tandem netem: {exc}", file=sys.stderr)
        return 2
    for r in relays:
        r.start()
    _line(
        "READY",
        {
            "relays": [
                {
                    "listen": _fmt(r.listen_addr),
                    "upstream": _fmt(r.upstream),
                    "upstream_bind": _fmt(r.upstream_bind_addr),
                    "ground": None if r.ground_fixed is None else _fmt(r.ground_fixed),
                    "seed": r.config.seed,
                }
                for r in relays
            ]
        },
    )
    t0 = time.monotonic()
    next_stats = t0 + args.stats_interval if args.stats_interval else float("inf")
    try:
        while args.duration == 0 or time.monotonic() - t0 < args.duration:
            time.sleep(0.05)
            if time.monotonic() >= next_stats:
                _line("STATS", {"counters": [r.counters() for r in relays]})
                next_stats += args.stats_interval
    except KeyboardInterrupt:
        pass
    finally:
        counters = [r.counters() for r in relays]
        errors = [e for r in relays for e in r.errors]
        for r in relays:
            r.stop()
    _line("DONE", {"counters": counters, "errors": errors})
    return 0
