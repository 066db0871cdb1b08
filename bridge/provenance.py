"""Which code made a result: the package version and, from a git checkout, the commit.

`provenance()` goes into every `summary.json` (`bridge.outputs.write_json`) and every
`.rrd` recording (`bridge.recorder`), `version_line()` is `tandem --version`. The version
comes from the installed distribution's metadata (`importlib.metadata`); the commit from
`git` when the package's source tree is a git checkout (a repository clone or an editable
install). A wheel has no `.git`: its commit and dirty flag are `None`, never a guess.
"""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

DIST = "tandem-lift"
GIT_TIMEOUT_S = 5.0


def version() -> str:
    """The installed distribution's version, or "0+unknown" when it is not installed."""
    try:
        return metadata.version(DIST)
    except metadata.PackageNotFoundError:
        return "0+unknown"


def _source_root() -> Path:
    return Path(__file__).resolve().parent.parent


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            timeout=GIT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_state(root: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the source tree at `root`; (None, None) where it is not a checkout."""
    root = root or _source_root()
    if not (root / ".git").exists():  # a wheel in site-packages: no checkout to ask
        return None, None
    head = _git(root, "rev-parse", "HEAD")
    if head is None:
        return None, None
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return head.strip(), (None if status is None else bool(status.strip()))


@functools.cache
def provenance() -> dict[str, Any]:
    """{"package", "version", "commit", "dirty"} of the running code (computed once)."""
    commit, dirty = git_state()
    return {"package": DIST, "version": version(), "commit": commit, "dirty": dirty}


def version_line() -> str:
    """`tandem --version`: e.g. "tandem-lift 0.1.0 (git 1a2b3c4d5e6f, modified)"."""
    p = provenance()
    if p["commit"] is None:
        return f"{DIST} {p['version']}"
    extra = ", modified" if p["dirty"] else ""
    return f"{DIST} {p['version']} (git {p['commit'][:12]}{extra})"
