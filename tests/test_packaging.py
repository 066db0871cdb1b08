"""pyproject.toml lists every package (the list is explicit so that scenarios/ can ship as
the data package `tandem_scenarios`): a forgotten package would be missing from a wheel."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOT_SHIPPED = {"tests", "benchmarks"}  # repository tooling, not part of the product


def _config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_directory_is_listed() -> None:
    cfg = _config()
    mapped = cfg.get("package-dir", {})
    found = set()
    for init in ROOT.rglob("__init__.py"):
        rel = init.parent.relative_to(ROOT)
        if rel.parts[0] in NOT_SHIPPED or rel.parts[0].startswith(".") or "build" in rel.parts:
            continue
        name = ".".join(rel.parts)
        for pkg, folder in mapped.items():  # a mapped folder installs under its package name
            if name == folder.replace("/", ".") or name.startswith(folder.replace("/", ".") + "."):
                name = pkg + name[len(folder) :].replace("/", ".")
        found.add(name)
    assert set(cfg["packages"]) == found


def test_scenarios_ship_as_package_data() -> None:
    cfg = _config()
    assert cfg["package-dir"]["tandem_scenarios"] == "scenarios"
    assert "*.toml" in cfg["package-data"]["tandem_scenarios"]
    assert (ROOT / "scenarios" / "__init__.py").is_file()
