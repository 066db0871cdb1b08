"""The layering of docs/architecture.md, checked over every import (module level, inside
functions and under TYPE_CHECKING alike):

    guidance  <-  studies, bridge (the service), sim_autopilot (the stand-ins)  <-  tandem_cli
    mavwire (the wire both sides speak) sits beside guidance and imports neither.

Only tandem_cli (and benchmarks, tests) may compose the middle layer. Project modules also
form no import cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("guidance", "mavwire", "studies", "bridge", "sim_autopilot", "tandem_cli")
# package -> the project packages it may import (itself always)
ALLOWED: dict[str, set[str]] = {
    "guidance": set(),
    "mavwire": set(),
    "studies": {"guidance"},
    "bridge": {"guidance", "mavwire"},
    "sim_autopilot": {"guidance", "mavwire"},
    "tandem_cli": {"guidance", "mavwire", "studies", "bridge", "sim_autopilot"},
    "benchmarks": {"guidance", "mavwire", "studies", "bridge", "sim_autopilot", "tandem_cli"},
}


def modules() -> dict[str, Path]:
    out = {}
    for pkg in (*PACKAGES, "benchmarks"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def imports(name: str, path: Path) -> set[str]:
    """Every project module `name` imports (relative imports resolved)."""
    found: set[str] = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: len(name.split(".")) - node.level + is_pkg]
                mod = ".".join([*base, *(node.module.split(".") if node.module else [])])
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # `from pkg import module`
    return {m for m in found if m.split(".")[0] in ALLOWED}


MODULES = modules()


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_only_from_allowed_layers(name: str) -> None:
    pkg = name.split(".")[0]
    bad = sorted(
        m for m in imports(name, MODULES[name])
        if m.split(".")[0] != pkg and m.split(".")[0] not in ALLOWED[pkg]
    )  # fmt: skip
    assert not bad, f"{name} ({pkg}) may import only {sorted(ALLOWED[pkg])}, imports {bad}"


def test_service_and_emulator_never_import_each_other() -> None:
    for name, path in MODULES.items():
        deps = {m.split(".")[0] for m in imports(name, path)}
        if name.startswith("bridge"):
            assert "sim_autopilot" not in deps, name
        if name.startswith("sim_autopilot"):
            assert "bridge" not in deps, name


def test_no_import_cycles() -> None:
    graph = {
        name: {m for m in imports(name, path) if m in MODULES and m != name}
        for name, path in MODULES.items()
    }
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            # a package's __init__ importing its own modules is not a cycle with them
            if node == dep.rsplit(".", 1)[0] or dep == node.rsplit(".", 1)[0]:
                continue
            if state.get(dep) == 1:
                cycle = [*stack[stack.index(dep) :], dep] if dep in stack else [node, dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, [*stack, dep])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_the_check_sees_a_forbidden_import(tmp_path: Path) -> None:
    """The walker finds function-level and TYPE_CHECKING imports, and `from pkg import mod`."""
    src = tmp_path / "service.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from sim_autopilot.node import Node\n"
        "def f():\n    from sim_autopilot import emulator\n"
    )
    found = imports("bridge.service", src)
    assert {"sim_autopilot.node", "sim_autopilot.emulator"} <= found
