"""Start-up: importing the packages and asking the CLIs for help load no heavy optional module.

``scipy.signal`` (~0.7 s), ``scipy.integrate`` and matplotlib are imported when a filter,
a simulation or a figure needs them, not by ``import bondgraph`` or ``scara-fdi --help``.
Each check runs in a fresh interpreter (a subprocess), where nothing was imported before.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy.signal", "scipy.integrate", "matplotlib")


def _loaded_after(code: str) -> dict[str, bool]:
    """Which of HEAVY a fresh interpreter has in ``sys.modules`` after running ``code``."""
    report = f"print(json.dumps({{m: m in sys.modules for m in {HEAVY!r}}}))"
    probe = f"{code}\nimport json, sys\n{report}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=ROOT,
        timeout=120, check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("code", ["import bondgraph", "import robots", "import codegen",
                                  "import bondgraph.cli", "import robots.cli"])
def test_import_loads_no_heavy_module(code):
    loaded = _loaded_after(code)
    assert loaded == dict.fromkeys(HEAVY, False), f"{code!r} imported {loaded}"


@pytest.mark.parametrize("module", ["robots.cli", "bondgraph.cli"])
def test_help_loads_no_heavy_module(module):
    # what the console scripts (pyproject.toml [project.scripts]) run: module.main
    code = (
        "import contextlib, io\n"
        f"from {module} import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        "    main(['--help'])\n"
        "assert 'usage' in out.getvalue().lower(), out.getvalue()\n"
    )
    loaded = _loaded_after(code)
    assert loaded == dict.fromkeys(HEAVY, False), f"{module} --help imported {loaded}"


def test_public_names_still_importable_and_load_on_use():
    # the lazily imported modules arrive when used: a filter run loads scipy.signal, and
    # the filter's states equal those of scipy's own lfilter recursion written out by hand
    code = (
        "import numpy as np\n"
        "from codegen import StateVariableFilter, SavitzkyGolay, evaluate_filtered\n"
        "from bondgraph import Simulator, simulate\n"
        "t = np.arange(50) * 0.01\n"
        "y = np.sin(t)\n"
        "x = StateVariableFilter(tau=0.05, order=1).states(t, y)[0]\n"
        "a = np.exp(-0.01 / 0.05)\n"
        "ref = [y[0]]\n"
        "Ad, b0, b1 = StateVariableFilter(tau=0.05, order=1).coefficients(0.01)\n"
        "for k in range(1, 50):\n"
        "    ref.append(a * ref[-1] + b0[0] * y[k - 1] + b1[0] * y[k])\n"
        "assert abs(Ad[0, 0] - a) < 1e-15 and abs(b0[0] + b1[0] - (1 - a)) < 1e-15\n"
        "assert np.allclose(x, ref, rtol=1e-12, atol=1e-14)\n"
    )
    loaded = _loaded_after(code)
    assert loaded["scipy.signal"] is True
    assert loaded["matplotlib"] is False
