"""The `tandem` command line: one sub-command per module.

Each module named in `COMMAND_MODULES` exposes `register(subparsers)`, which adds
its sub-command(s) with `set_defaults(func=...)`; `func(args) -> int` is the exit code.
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


class _Version(argparse.Action):
    """`--version`: the version line, computed only when asked (it may run git)."""

    def __init__(self, option_strings: list[str], dest: str, **kw: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(version_line())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered sub-command."""
    parser = ArgumentParser(
        prog="tandem",
        description="tandem-lift: equivalent-agent guidance of two UAVs carrying one payload.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `tandem` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
