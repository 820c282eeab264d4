"""Package-level checks: public names import; the architecture's rules, read from the sources.

The import graph is computed from every ``import`` statement in the sources, those inside
functions (lazy imports) included, so a rule cannot be dodged by importing late.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("fpca_robot", "hw", "sim")
MAX_MODULE_LINES = 450
MAX_ROOT_MODULES = 8


def _modules() -> list[str]:
    names = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names.append(pkg_name)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{pkg_name}."):
            if not info.name.endswith("__main__"):
                names.append(info.name)
    return names


def _source_files() -> dict[str, Path]:
    """Module name -> source file, for every module of the three packages."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules (of the packages, or ``mujoco``, ``dynamixel_sdk``...) it imports.

    ``from a.b import c`` counts as importing ``a.b.c`` where that is a module, else ``a.b``.
    """
    files = _source_files()
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                for alias in node.names:
                    sub = f"{module}.{alias.name}"
                    deps.add(sub if sub in files else module)
        graph[name] = {d for d in deps if d != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


@pytest.mark.parametrize("module_name", _modules())
def test_every_name_in_all_imports(module_name: str) -> None:
    module = importlib.import_module(module_name)
    for name in getattr(module, "__all__", ()):
        assert hasattr(module, name), f"{module_name}.__all__ lists {name!r}, which is missing"


def test_the_graph_sees_lazy_imports() -> None:
    """The reader finds imports inside functions (the ones a sys.modules test misses)."""
    graph = import_graph()
    assert "fpca_robot.motion.bvh" in graph["fpca_robot.cli.fit"]   # imported in run_fit
    assert "hw.emulator" in graph["fpca_robot.twin.servo_twin"]


def test_no_import_circles() -> None:
    assert _cycles(import_graph()) == []


def test_cycle_finder_finds_a_circle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("leaf, forbidden", [("hw", ("fpca_robot", "sim", "mujoco")),
                                             ("sim", ("fpca_robot", "hw", "dynamixel_sdk"))])
def test_leaf_packages_import_nothing_above_them(leaf: str, forbidden: tuple[str, ...]) -> None:
    """hw and sim know nothing of each other or of fpca_robot, not even lazily."""
    bad = sorted(f"{m} imports {d}" for m, deps in import_graph().items()
                 if m.split(".")[0] == leaf for d in deps if d.split(".")[0] in forbidden)
    assert bad == []


def test_the_motion_side_needs_no_mujoco() -> None:
    """Motions, their maths and their models stand without the MuJoCo side."""
    graph = import_graph()
    rooms = ("fpca_robot.motion", "fpca_robot.fda", "fpca_robot.model")
    bad = sorted(f"{m} imports {d}" for m, deps in graph.items() if m.startswith(rooms)
                 for d in deps if d.split(".")[0] in ("sim", "mujoco", "hw"))
    assert bad == []


def test_only_the_command_line_imports_the_command_line() -> None:
    """The library's modules run without the CLI (no import runs back up into it)."""
    bad = sorted(f"{m} imports {d}" for m, deps in import_graph().items()
                 if not m.startswith(("fpca_robot.cli", "fpca_robot.__main__"))
                 for d in deps if d.startswith("fpca_robot.cli"))
    assert bad == []


def test_modules_are_small() -> None:
    big = {name: n for name, path in _source_files().items()
           if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES}
    assert big == {}


def test_the_package_root_is_small() -> None:
    root = sorted(p.name for p in (REPO / "fpca_robot").glob("*.py"))
    assert len(root) <= MAX_ROOT_MODULES, root


def test_cli_help_lists_commands() -> None:
    out = subprocess.run([sys.executable, "-m", "fpca_robot", "--help"], capture_output=True,
                         text=True, check=True)
    assert "fpca-robot" in out.stdout
