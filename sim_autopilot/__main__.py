"""`python -m sim_autopilot`: the same as `tandem emulate`."""

from __future__ import annotations

import argparse
import sys

from sim_autopilot.cli import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_autopilot",
        description="PX4-compatible MAVLink autopilot emulator (two vehicles, one payload)",
    )
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
