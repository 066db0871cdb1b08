"""Command-line text rules shared by every parser (`tandem ...`, `python -m sim_autopilot`).

argparse reads a value that starts with `-` as an option unless it is a single negative
number, so `--origin -33.8688,151.2093,30` (south of the equator, or a western longitude
first) fails with "expected one argument". `join_negative_values` rewrites such a pair to
`--origin=-33.8688,151.2093,30` before parsing; `ArgumentParser` does it on every parse,
so each sub-command's coordinate options accept the plain spelling without code of their
own. Pure text, no I/O.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from typing import Any

# A negative number followed by more comma-separated fields: "-33.8,151.2,30",
# "-.5,1", "-1e-3,2". Never an option name (options have no commas).
_NEGATIVE_LIST = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?,")


def join_negative_values(argv: Sequence[str]) -> list[str]:
    """`["--origin", "-33.8,151.2,30"]` -> `["--origin=-33.8,151.2,30"]`; all else kept.

    Only a long option (`--name`, no `=` yet) directly followed by a negative list is
    joined; tokens after a bare `--` are left alone.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (
            nxt is not None
            and token.startswith("--")
            and len(token) > 2
            and "=" not in token
            and _NEGATIVE_LIST.match(nxt)
        ):
            out.append(f"{token}={nxt}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


class ArgumentParser(argparse.ArgumentParser):
    """argparse.ArgumentParser that accepts `--option -LAT,LON,...` (see module doc).

    Sub-parsers made with `add_subparsers().add_parser` are of this class too.
    """

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: Any = None
    ) -> tuple[argparse.Namespace, list[str]]:
        argv = sys.argv[1:] if args is None else list(args)
        return super().parse_known_args(join_negative_values(argv), namespace)


def lat_lon_alt(text: str) -> tuple[float, float, float]:
    """argparse type for LAT,LON,ALT (`guidance.geodesy.parse_lat_lon_alt`)."""
    from guidance.geodesy import parse_lat_lon_alt

    try:
        return parse_lat_lon_alt(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
