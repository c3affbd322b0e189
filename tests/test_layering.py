"""The package's layering: subpackages import each other without cycles, and nothing below the command line
imports it.

Every ``import`` and ``from ... import`` of every module under ``src/cosim`` and ``controllers/`` counts, at
any depth (inside functions too). A module belongs to its unit: the subpackage right below ``cosim``
(``cosim.master`` for ``cosim.master.runner``), a top-level module on its own (``cosim.errors``), or the
package ``cosim`` itself for its ``__init__``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Where each importable name's files are (``controllers/`` is installed as ``cosim.controllers``).
SOURCES = {"cosim": ROOT / "src" / "cosim", "cosim.controllers": ROOT / "controllers"}
CLI = "cosim.cli"


def module_files() -> dict[str, Path]:
    """Every module's dotted name and file."""
    modules: dict[str, Path] = {}
    for package, folder in SOURCES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([package, *parts])] = path
    return modules


MODULES = module_files()


def imported_modules(name: str, path: Path) -> Iterator[tuple[str, int]]:
    """The cosim modules (or packages) that module ``name`` imports, with the line of each import."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package[:len(package) - node.level + 1]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                yield (submodule if submodule in MODULES else base), node.lineno


def unit_of(module: str) -> str:
    """``cosim.master.runner`` -> ``cosim.master``; ``cosim.errors`` -> itself; ``cosim`` -> ``cosim``."""
    return ".".join(module.split(".")[:2])


def import_graph() -> dict[str, dict[str, list[str]]]:
    """unit -> imported unit -> where (``module:line``), for imports between different units."""
    graph: dict[str, dict[str, list[str]]] = {}
    for name, path in MODULES.items():
        for target, line in imported_modules(name, path):
            if target.split(".")[0] != "cosim":
                continue
            source_unit, target_unit = unit_of(name), unit_of(target)
            if source_unit != target_unit:
                graph.setdefault(source_unit, {}).setdefault(target_unit, []).append(f"{name}:{line}")
    return graph


def cycles(graph: dict[str, dict[str, list[str]]]) -> list[list[str]]:
    """The strongly connected components of more than one unit (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for successor in graph.get(node, {}):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_parser_sees_imports_at_every_depth(tmp_path: Path) -> None:
    module = tmp_path / "simulate.py"
    module.write_text("import numpy\n\n\ndef run():\n    from cosim.master.runner import run\n\n\n"
                      "class Late:\n    import cosim.errors\n\n    def method(self):\n"
                      "        from ..values import parse_toml\n        from . import simulate\n")
    found = {target for target, _ in imported_modules("cosim.api.simulate", module)}
    assert found == {"numpy", "cosim.master.runner", "cosim.errors", "cosim.values", "cosim.api.simulate"}


def test_cycle_search_finds_a_planted_cycle():
    graph = {"a": {"b": []}, "b": {"c": []}, "c": {"a": []}, "d": {"a": []}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b": []}, "b": {}}) == []


def test_subpackages_import_each_other_without_cycles():
    graph = import_graph()
    found = cycles(graph)
    where = "; ".join(f"{a} -> {b} ({', '.join(graph[a][b][:3])})" for component in found
                      for a in component for b in graph.get(a, {}) if b in component)
    assert not found, f"import cycles between subpackages: {found}: {where}"


def test_nothing_below_the_command_line_imports_it():
    offenders = [f"{name}:{line} imports {target}" for name, path in MODULES.items() if unit_of(name) != CLI
                 for target, line in imported_modules(name, path) if target == CLI or target.startswith(CLI + ".")]
    assert not offenders, f"the library imports the command line: {offenders}; move what it needs into the library"
