"""The public API as a type checker sees it: a typed user program checked by mypy.

``tests/typing/public_api.py`` calls the README's API with annotated results; mypy must
accept it with ``--disallow-untyped-calls`` (every public function it calls is annotated)
and ``--warn-return-any``.  Errors inside the package are silenced (``--follow-imports=
silent``): this checks the interface users program against, and that ``py.typed`` ships.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
mypy = pytest.importorskip("mypy", reason="mypy is in the test extra")


def test_every_package_ships_py_typed():
    for package in ("bondgraph", "codegen", "robots"):
        assert (ROOT / package / "py.typed").is_file(), package


def test_the_public_api_type_checks(tmp_path):
    cmd = [
        sys.executable, "-m", "mypy", "--follow-imports=silent", "--ignore-missing-imports",
        "--disallow-untyped-calls", "--warn-return-any", "--no-incremental",
        "--cache-dir", str(tmp_path), str(ROOT / "tests" / "typing" / "public_api.py"),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr


def test_a_wrong_call_is_caught(tmp_path):
    """The check can fail: a call the annotations reject is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text(
        "from bondgraph import BondGraph\n"
        "bg: BondGraph = BondGraph(3)\n"  # the name is a str
    )
    cmd = [sys.executable, "-m", "mypy", "--follow-imports=silent", "--ignore-missing-imports",
           "--no-incremental", "--cache-dir", str(tmp_path / "c"), str(bad)]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 1 and "arg-type" in res.stdout, res.stdout
