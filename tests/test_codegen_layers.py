"""codegen's modules import one another along the layers its package docstring lists.

Every import counts, at module level, inside functions and under ``TYPE_CHECKING``: an
import inside a function hides a cycle from the interpreter, not from this test.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import networkx as nx

import codegen

PACKAGE = Path(codegen.__file__).parent


def modules() -> set[str]:
    return {"codegen" if p.stem == "__init__" else p.stem for p in PACKAGE.glob("*.py")}


def imports(module: str) -> set[str]:
    """The codegen modules *module* imports, read from its source (nothing is run)."""
    path = PACKAGE / ("__init__.py" if module == "codegen" else f"{module}.py")
    return imports_in(path.read_text(), module)


def imports_in(source: str, module: str) -> set[str]:
    """The codegen modules *source* (the text of *module*) imports, wherever it does."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{module}: relative import")
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
            if node.module == "codegen":  # from codegen import x: x may be a submodule
                names += [f"codegen.{a.name}" for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] != "codegen":
                continue
            sub = parts[1] if len(parts) > 1 else "codegen"
            found.add(sub if sub in modules() else "codegen")
    found.discard(module)
    return found


def documented_layers() -> dict[str, int]:
    """``{module: layer}`` from the numbered list under "Layers" in codegen's docstring."""
    text = codegen.__doc__.split("Layers\n------\n")[1]
    layers: dict[str, int] = {}
    current = None
    for line in text.splitlines():
        m = re.match(r"(\d+)\. ", line)
        if m:
            current = int(m.group(1))
        elif not line.startswith("   "):
            current = None
        if current is None:
            continue
        for name in re.findall(r"``(\w+)``", line):
            assert name not in layers, f"{name} listed twice in the layers"
            layers[name] = current
    return layers


def test_the_docstring_lists_every_module_once():
    assert set(documented_layers()) == modules()


def test_every_import_goes_down_the_layers():
    layer = documented_layers()
    upward = [
        f"{m} (layer {layer[m]}) imports {d} (layer {layer[d]})"
        for m in sorted(modules())
        for d in sorted(imports(m))
        if layer[d] >= layer[m]
    ]
    assert not upward, upward


def test_no_import_cycle():
    graph = nx.DiGraph([(m, d) for m in modules() for d in imports(m)])
    assert list(nx.simple_cycles(graph)) == []


def test_the_reader_sees_imports_wherever_they_hide():
    # the cycle of old: ExpressionSet.compile imported codegen.numeric inside the method,
    # and compile_expressions imported codegen.c inside its C branch
    src = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from codegen.filters import StateVariableFilter\n"
        "class E:\n    def compile(self):\n        from codegen.numeric import f\n"
        "def g():\n    if True:\n        import codegen.c\n"
        "from codegen import octave, ExpressionSet\n"
    )
    assert imports_in(src, "expressions") == {"filters", "numeric", "c", "octave", "codegen"}
