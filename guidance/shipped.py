"""The scenario and Monte Carlo files shipped with the package, found by name.

The files are kept in the repository's `scenarios/` folder; pyproject.toml installs that
folder as the data package `tandem_scenarios`, so an editable install and a wheel carry
them. `folder()` finds them through importlib.resources, and beside this package in a
source tree that was never installed. `resolve(arg)` turns what a user typed into a file:
an existing path as given, else a shipped name (`paper-stationary`,
`paper-stationary.toml` or `scenarios/paper-stationary.toml`), so every command works from
any directory. An argument that is neither comes back unchanged, and the loader then says
it cannot read it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE = "tandem_scenarios"
SUFFIX = ".toml"


def folder() -> Path:
    """The directory holding the shipped files."""
    try:
        root = resources.files(PACKAGE)
    except ModuleNotFoundError:  # a source tree used without installing it
        return Path(__file__).resolve().parent.parent / "scenarios"
    return Path(str(root))


def names() -> list[str]:
    """Every shipped file's name without `.toml`, sorted."""
    return sorted(p.stem for p in folder().glob(f"*{SUFFIX}"))


def shipped(name: str) -> Path | None:
    """The shipped file called `name` (with or without `.toml`), or None."""
    stem = name[: -len(SUFFIX)] if name.endswith(SUFFIX) else name
    if not stem or "/" in stem or "\\" in stem or stem.startswith("."):
        return None
    path = folder() / f"{stem}{SUFFIX}"
    return path if path.is_file() else None


def resolve(arg: str | Path) -> Path:
    """An existing path as given; else the shipped file it names; else `arg` unchanged."""
    path = Path(arg)
    if path.exists():
        return path
    parts = path.parts
    if len(parts) == 1 or (len(parts) == 2 and parts[0] == "scenarios"):
        found = shipped(parts[-1])
        if found is not None:
            return found
    return path


def not_shipped_hint(path: Path) -> str:
    """A note for "cannot read" errors on a bare name that is not shipped either."""
    if path.exists() or len(path.parts) != 1:
        return ""
    return f" (and no shipped file is called {path.stem!r}; `tandem scenarios` lists them)"
