"""The campaign package: its public API from one import path, modules of one concept each.

The names are those of the single module ``bondgraph/campaign.py`` the package replaced;
the structure checks read the package's source with :mod:`ast`, independently of what the
modules export.
"""

from __future__ import annotations

import ast
import importlib
import pickle
from functools import partial
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import bondgraph.campaign as campaign
from bondgraph.campaign import CampaignTable, FaultSpec, RunSpec

PACKAGE = Path(campaign.__file__).parent
MODULES = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__")

#: ``__all__`` of bondgraph/campaign.py before the split.
OLD_API = [
    "DETECTION_LEVEL",
    "CampaignTable",
    "FaultFamily",
    "FaultSpec",
    "Progress",
    "RunSpec",
    "alarm_summary",
    "clopper_pearson",
    "draw_runs",
    "plot_delay_histograms",
    "plot_detection_probability",
    "plot_estimation_error",
    "run_campaign",
    "save_figures",
]


def _package_imports(name: str) -> list[tuple[str, list[str]]]:
    """(module, imported names) of every ``from bondgraph.campaign.X import ...``."""
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
            "bondgraph.campaign."
        ):
            out.append((node.module.rsplit(".", 1)[1], [a.name for a in node.names]))
    return out


@pytest.mark.parametrize("name", OLD_API)
def test_every_old_name_is_importable_from_the_package(name):
    assert name in campaign.__all__
    assert getattr(campaign, name) is not None


def test_the_split_modules():
    assert MODULES == ["alarms", "draws", "plots", "runner", "stats", "table"]


@pytest.mark.parametrize("name", MODULES)
def test_each_module_declares_all_and_defines_it(name):
    module = importlib.import_module(f"bondgraph.campaign.{name}")
    assert module.__all__
    for public in module.__all__:
        assert public.isupper() or getattr(module, public).__module__ == module.__name__


@pytest.mark.parametrize("name", [*MODULES, "__init__"])
def test_no_private_name_crosses_modules(name):
    for _module, names in _package_imports(name):
        assert not [n for n in names if n.startswith("_")], (name, names)


def test_no_import_cycle_inside_the_package():
    graph = nx.DiGraph()
    graph.add_nodes_from(MODULES)
    for name in MODULES:
        graph.add_edges_from((name, dep) for dep, _ in _package_imports(name))
    assert list(nx.simple_cycles(graph)) == []
    assert set(graph.successors("stats")) == set()  # the statistics need no table


def _worker(spec: RunSpec) -> dict:
    return {"doubled": 2 * spec.seed}


def test_specs_and_the_task_pickle_for_worker_processes():
    from bondgraph.campaign import runner

    spec = RunSpec(3, 11, {"R": 1.5}, "corner", FaultSpec("f", "sensor", "i", 0.2, 1.0, 4.0))
    assert pickle.loads(pickle.dumps(spec)) == spec
    task = pickle.loads(pickle.dumps(partial(runner._execute, _worker)))
    row = task(spec)
    assert (row["index"], row["param.R"], row["magnitude"]) == (3, 1.5, 0.2)
    assert (row["doubled"], row["error"]) == (22, None)


def test_a_numpy_float_cell_round_trips_through_csv(tmp_path):
    # a worker's np.float64 was written as its repr "np.float64(0.25)" and read back as str
    table = CampaignTable([{"index": 0, "delay": np.float64(0.25), "n": np.int64(3)}])
    back = CampaignTable.from_csv(table.to_csv(tmp_path / "t.csv")).rows[0]
    assert back == {"index": 0, "delay": 0.25, "n": 3}
    assert type(back["delay"]) is float
