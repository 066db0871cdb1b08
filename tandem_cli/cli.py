"""The `tandem` command line: one sub-command per module.

Each module named in `COMMAND_MODULES` exposes `register(subparsers)`, which adds
its sub-command(s) with `set_defaults(func=...)`; `func(args) -> int` is the exit code.
`COMMANDS` names the module of each sub-command, so `tandem NAME ...` imports only that
module: building every sub-command imports matplotlib, Rerun and MAVSDK, seconds of
start-up that `tandem demo` paid again for each helper process it starts (a test keeps
the table equal to what the modules register).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from bridge.provenance import version_line
from guidance.argv import ArgumentParser

COMMAND_MODULES: tuple[str, ...] = (
    "tandem_cli.cmd_sim",
    "sim_autopilot.cli",
    "tandem_cli.cmd_montecarlo",
    "tandem_cli.cmd_fly",
    "tandem_cli.cmd_platform",
    "tandem_cli.cmd_demo",
    "tandem_cli.cmd_pil",
    "tandem_cli.cmd_netem",
    "tandem_cli.cmd_scenarios",
)

COMMANDS: dict[str, str] = {
    "sim": "tandem_cli.cmd_sim",
    "emulate": "sim_autopilot.cli",
    "montecarlo": "tandem_cli.cmd_montecarlo",
    "compare": "tandem_cli.cmd_montecarlo",
    "fly": "tandem_cli.cmd_fly",
    "platform": "tandem_cli.cmd_platform",
    "demo": "tandem_cli.cmd_demo",
    "pil": "tandem_cli.cmd_pil",
    "netem": "tandem_cli.cmd_netem",
    "scenarios": "tandem_cli.cmd_scenarios",
}


class _Version(argparse.Action):
    """`--version`: the version line, computed only when asked (it may run git)."""

    def __init__(self, option_strings: list[str], dest: str, **kw: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(version_line())
        parser.exit()


def build_parser(modules: tuple[str, ...] = COMMAND_MODULES) -> argparse.ArgumentParser:
    """The argument parser with the sub-commands of `modules` (default: all of them)."""
    parser = ArgumentParser(
        prog="tandem",
        description="tandem-lift: equivalent-agent guidance of two UAVs carrying one payload.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `tandem` console script."""
    words = sys.argv[1:] if argv is None else argv
    module = COMMANDS.get(words[0]) if words else None
    parser = build_parser((module,) if module else COMMAND_MODULES)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
