"""Report import cycles between the project's modules, counting imports inside functions.

Python resolves an import inside a function lazily, so a cycle hidden that way never fails
at import time; it still ties two modules together.  This script reads every module of the
given packages with :mod:`ast` (no import is executed), builds the graph of "module A
imports module B" over every ``import``/``from ... import`` statement anywhere in the file
(``if TYPE_CHECKING:`` blocks excepted: they exist only for the type checker), and prints
each strongly connected component of more than one module.  A package's ``__init__`` that
re-exports its submodules is the package's face, not a layer: imports *of* a package
resolve to the submodule named when there is one.

Usage: ``python tools/import_cycles.py [PACKAGE ...]`` (default: bondgraph codegen robots);
exit status 1 when a cycle exists.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                for sub in node.body:
                    lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def import_graph(packages: list[str]) -> nx.DiGraph:
    """The directed graph of imports between the modules of ``packages``."""
    files = [p for pkg in packages for p in sorted((ROOT / pkg).rglob("*.py"))]
    modules = {_module_name(p): p for p in files}
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_lines(tree)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                           for a in node.names]
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name and not name.startswith(target + "."):
                    graph.add_edge(name, target)
    return graph


def cycles(packages: list[str]) -> list[list[str]]:
    """Every set of modules that import each other, directly or through others."""
    graph = import_graph(packages)
    return [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]


def main(argv: list[str]) -> int:
    packages = argv or ["bondgraph", "codegen", "robots"]
    found = cycles(packages)
    for comp in found:
        print("cycle:", " <-> ".join(comp))
    print(f"{len(found)} import cycle(s) in {', '.join(packages)}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
