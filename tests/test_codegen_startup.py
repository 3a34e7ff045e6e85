"""Generated code carries the filters' start-up term: the same bounds as ARRSet.evaluate.

A run that starts with a step (the DC motor switched on at 24 V) is where the term matters:
without it the filtered ARR1 leaves its threshold in the first milliseconds.
"""

from __future__ import annotations

import ctypes
import importlib.util
import subprocess

import numpy as np
import pytest
import sympy as sp
from conftest import requires_octave

import codegen
from bondgraph import simulate
from bondgraph.evaluation import compile_arrs, evaluate_expressions
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter


@pytest.fixture(scope="module")
def case():
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint(current_bound=0.005, speed_bound=0.01)
    arrs = bg.arrs()
    run = simulate(bg, 1.0, {"U": 24.0}, 1000.0, seed=0)
    est = StateVariableFilter(0.01, 2)
    es = compile_arrs(arrs, {k: est.noise_gain(k) for k in range(2)})
    raw = run.signals("measured")
    ins = [np.ascontiguousarray(raw[s], dtype=float) for s in es.signals]
    return arrs, run, est, es, ins


def _expected(arrs, run):
    ev = arrs.evaluate(run, method="filter", tau=0.01)
    out = {}
    for n in arrs.names:
        out[f"r_{n}"], out[f"a_{n}"] = ev.residuals[n], ev.thresholds[n]
        out[f"lo_{n}"], out[f"hi_{n}"] = ev.lower[n], ev.upper[n]
    return out


def _compare(got, expected, names):
    for o in names:
        np.testing.assert_allclose(got[o], expected[o], rtol=1e-9, atol=1e-9, err_msg=o)


def test_the_term_matters_on_this_run(case):
    arrs, run, *_ = case
    _, plain, _ = evaluate_expressions(arrs, run, method="filter", tau=0.01, startup_bound=False)
    r, a = plain["r_ARR1"], plain["a_ARR1"]
    assert np.max(np.abs(r) / a) > 10  # without the term: a false alarm at the start
    assert _expected(arrs, run)["a_ARR1"][0] > 20 * a[0]


def test_python_target(case, tmp_path):
    arrs, run, est, es, ins = case
    (path,) = codegen.write_target("python", es, tmp_path, estimator=est)
    spec = importlib.util.spec_from_file_location("startup_py", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    got = module.evaluate_raw(0.001, *ins)
    _compare(got, _expected(arrs, run), es.names)


def test_c_target(case, tmp_path):
    arrs, run, est, es, ins = case
    paths = codegen.write_target("c", es, tmp_path, estimator=est)
    (cfile,) = [p for p in paths if p.suffix == ".c"]
    lib = tmp_path / "libstartup.so"
    subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-Wall",
            "-Werror",
            "-O2",
            "-shared",
            "-fPIC",
            str(cfile),
            "-o",
            str(lib),
            "-lm",
        ],
        check=True,
    )
    fn = getattr(ctypes.CDLL(str(lib)), f"{es.name}_eval_raw")
    fn.restype = ctypes.c_int
    n = len(run.t)
    outs = {o: np.zeros(n) for o in es.names}
    ptr = ctypes.POINTER(ctypes.c_double)
    rc = fn(
        ctypes.c_size_t(n),
        ctypes.c_double(0.001),
        *[a.ctypes.data_as(ptr) for a in ins],
        *[outs[o].ctypes.data_as(ptr) for o in es.names],
    )
    assert rc == 0
    _compare(outs, _expected(arrs, run), es.names)


@requires_octave
def test_octave_target(case, tmp_path):
    arrs, run, est, es, ins = case
    codegen.write_target("octave", es, tmp_path, estimator=est)
    np.savetxt(tmp_path / "raw.csv", np.column_stack(ins), delimiter=",", fmt="%.17g")
    names = list(es.names)
    args = ", ".join(f"M(:,{k + 1})" for k in range(len(ins)))
    script = (
        f"M = csvread('raw.csv'); [{', '.join(names)}] = {es.name}_eval_raw(0.001, {args});"
        f" dlmwrite('out.csv', [{', '.join(names)}], 'precision', 17);"
    )
    subprocess.run(
        ["octave", "--no-gui", "--quiet", "--eval", script],
        check=True,
        cwd=tmp_path,
        capture_output=True,
    )
    table = np.loadtxt(tmp_path / "out.csv", delimiter=",")
    _compare({o: table[:, k] for k, o in enumerate(names)}, _expected(arrs, run), names)


def test_startup_entries_are_checked():
    x = sp.Symbol("x")
    with pytest.raises(ExpressionError, match="unknown output 'nope'"):
        ExpressionSet("s", {"r": x, "a": abs(x)}, {"x": [x]}, startup={"a": ("nope", "a", 1)})
    with pytest.raises(ExpressionError, match="side must be 1 or -1"):
        ExpressionSet("s", {"r": x, "a": abs(x)}, {"x": [x]}, startup={"a": ("r", "a", 2)})
