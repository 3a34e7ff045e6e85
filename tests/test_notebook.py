"""The SCARA notebook executes top to bottom and shows the paper's diagnosis."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOK = NOTEBOOKS / "scara_fault_diagnosis.ipynb"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The notebook, executed in a ``python3`` kernel of this very interpreter."""
    # A kernelspec named python3 that runs sys.executable, first on JUPYTER_PATH: a
    # python3 spec elsewhere (the user's, another environment's) cannot shadow it.
    spec_dir = tmp_path_factory.mktemp("jupyter") / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (test)",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    mp = pytest.MonkeyPatch()
    mp.setenv("JUPYTER_PATH", str(spec_dir.parents[1]))
    try:
        nb = nbformat.read(NOTEBOOK, as_version=4)
        client = nbclient.NotebookClient(
            nb, timeout=300, kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOKS)}},
        )
        client.execute()
    finally:
        mp.undo()
    return nb


def _text(nb) -> str:
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.output_type == "stream":
                out.append(o.text)
            elif "data" in o:
                out.append(o.data.get("text/latex", "") + o.data.get("text/plain", ""))
    return "\n".join(out)


def test_saved_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


def test_runs_without_errors(executed):
    errors = [o for c in executed.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, errors


def test_current_sensor_fault_isolated_as_i2(executed):
    text = _text(executed)
    assert "current-sensor: isolated; consistent ['i2']" in text
    assert "resistance: ambiguous; consistent ['Ra2', 'U2:gain']" in text
    est = re.search(r"-> i2 = ([0-9.]+), guaranteed in \[([0-9.]+), ([0-9.]+)\]", text)
    assert est and abs(float(est[1]) - 0.6) < 0.01 and float(est[2]) <= 0.6 <= float(est[3])
    assert "healthy: max |r|/a before the fault" in text and "fired: none" in text


def test_shows_joint_2_arrs_plots_and_the_decoupled_false_alarm(executed):
    text = _text(executed)
    for name in ("ARR2", "ARR6", "ARR10"):
        assert rf"r_{{\mathrm{{{name}}}}}" in text
    images = sum(
        "image/png" in o.get("data", {}) for c in executed.cells for o in c.get("outputs", [])
    )
    assert images >= 3
    joint4 = next(line for line in text.splitlines() if line.strip().startswith("4 "))
    assert not joint4.rstrip().endswith("none")  # the decoupled ARR of joint 4 fires
