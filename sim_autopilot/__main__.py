"""`python -m sim_autopilot`: the same as `tandem emulate`."""

from __future__ import annotations

import sys

from guidance.argv import ArgumentParser
from sim_autopilot.cli import add_arguments, run


def build_parser() -> ArgumentParser:
    """The emulator's parser (accepts `--origin -33.8,151.2,30`, see `guidance.argv`)."""
    parser = ArgumentParser(
        prog="python -m sim_autopilot",
        description="PX4-compatible MAVLink autopilot emulator (two vehicles, one payload)",
    )
    add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
