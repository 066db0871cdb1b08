"""`tandem scenarios`: list the shipped scenario files, or copy one out to start your own.

    tandem scenarios                          name, kind and description of every file
    tandem scenarios --copy NAME [--to PATH]  write NAME.toml (default ./NAME.toml)

A copied Monte Carlo study names its base scenario relative to itself, so that base file is
copied beside it too (unless one is already there). Nothing is overwritten without
`--force`. Every command also takes a shipped name where it takes a file
(`tandem sim paper-stationary`).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tomllib
from pathlib import Path

from guidance import shipped


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenarios", help="list the shipped scenario files or copy one out")
    p.add_argument("--copy", metavar="NAME", help="copy this shipped file out")
    p.add_argument("--to", metavar="PATH", help="destination file or directory (default .)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(func=run)


def describe(path: Path) -> tuple[str, str]:
    """(kind, description) of a shipped file."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    if "runs" in data and "scenario" in data:
        kind = "montecarlo"
    elif "cases" in data:
        kind = f"scenario ({data.get('kind', '?')}, {len(data['cases'])} cases)"
    else:
        kind = "baseline gains" if "baseline" in data else "data"
    text = str(data.get("description", ""))
    if not text:  # a file without a description: its first comment line
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.startswith("#"):
                text = line.lstrip("# ").strip()
                break
    return kind, text


def _list() -> int:
    rows = [(name, *describe(shipped.folder() / f"{name}.toml")) for name in shipped.names()]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"shipped scenario files ({shipped.folder()}):")
    for name, kind, text in rows:
        print(f"  {name:<{w0}}  {kind:<{w1}}  {text}")
    print("use a name wherever a file is asked for (tandem sim paper-stationary), or copy one")
    print("out to edit it: tandem scenarios --copy paper-stationary --to my-scenario.toml")
    return 0


def _copy(name: str, to: str | None, force: bool) -> int:
    src = shipped.shipped(name)
    if src is None:
        print(
            f"tandem scenarios: --copy {name}: not a shipped file "
            f"(shipped: {', '.join(shipped.names())})",
            file=sys.stderr,
        )
        return 2
    dest = Path(to) if to else Path(".")
    if dest.is_dir() or (to or "").endswith(("/", "\\")):
        dest = dest / src.name
    plan = [(src, dest)]
    data = tomllib.loads(src.read_text(encoding="utf-8"))
    base = data.get("scenario") if "runs" in data else None
    if isinstance(base, str):  # a Monte Carlo study: its base scenario goes beside it
        base_src = src.parent / base
        base_dest = dest.parent / base
        if base_src.is_file() and not base_dest.exists():
            plan.append((base_src, base_dest))
    for _, d in plan:
        if d.exists() and not force:
            print(f"tandem scenarios: {d}: exists (use --force to overwrite)", file=sys.stderr)
            return 2
    for s, d in plan:
        d.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(s, d)
        print(f"wrote {d} (from the shipped {s.stem})")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.copy:
        return _copy(args.copy, args.to, args.force)
    if args.to or args.force:
        print("tandem scenarios: --to and --force need --copy NAME", file=sys.stderr)
        return 2
    return _list()
