"""No import cycle between the project's modules, imports inside functions included.

``tools/import_cycles.py`` reads every import statement from the sources (module level and
inside functions; ``if TYPE_CHECKING:`` blocks excepted) and reports the strongly connected
components of the import graph.  The core is layered: symbols -> graph and elements ->
causality -> equations -> relation -> bounds -> evaluation -> arr -> lft -> model.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import import_cycles  # noqa: E402


def test_no_import_cycle_in_the_packages():
    assert import_cycles.cycles(["bondgraph", "codegen", "robots"]) == []


def test_the_core_layers_go_one_way():
    graph = import_cycles.import_graph(["bondgraph"])
    below = {  # module -> modules it must never import, directly or through others
        "bondgraph.symbols": {"bondgraph.arr", "bondgraph.bounds", "bondgraph.evaluation"},
        "bondgraph.graph": {"bondgraph.model", "bondgraph.causality", "bondgraph.arr"},
        "bondgraph.evaluation": {"bondgraph.arr", "bondgraph.model", "bondgraph.lft"},
        "bondgraph.bounds": {"bondgraph.arr", "bondgraph.evaluation"},
        "bondgraph.causality": {"bondgraph.model", "bondgraph.arr"},
    }
    import networkx as nx

    for module, forbidden in below.items():
        reach = nx.descendants(graph, module)
        assert not reach & forbidden, (module, sorted(reach & forbidden))


def test_the_checker_sees_a_cycle_hidden_in_a_function(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from pkg.a import g\n    return g\n")
    script = ROOT / "tools" / "import_cycles.py"
    # the script reads the packages below its own folder's parent: run a copy over tmp_path
    src = script.read_text().replace(
        "ROOT = Path(__file__).resolve().parents[1]", f"ROOT = Path({str(tmp_path)!r})"
    )
    (tmp_path / "checker.py").write_text(src)
    res = subprocess.run(
        [sys.executable, str(tmp_path / "checker.py"), "pkg"], capture_output=True, text=True
    )
    assert res.returncode == 1 and "pkg.a <-> pkg.b" in res.stdout, res.stdout
