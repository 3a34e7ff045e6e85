"""The ``bondgraph`` command line: text, LaTeX and the stable JSON (docs/cli.md), generated code
that evaluates what the library evaluates, simulation, and one-line errors with status 2."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from bondgraph import simulate
from bondgraph.cli import arrs_to_json, compile_codegen, load_factory, main, parse_expression
from bondgraph.elements import t
from bondgraph.evaluation import evaluate_expressions
from codegen import write_target

ROOT = Path(__file__).resolve().parents[1]
MODEL = "examples/dc_motor.py:dc_motor_joint"
NOISY = "tests/cli_models.py:noisy_joint"

ARR_KEYS = {"name", "residual", "threshold", "signals", "parameters", "sensitive_to"}
SIG_KEYS = {"faults", "arrs", "matrix", "detectable", "isolable"}
# the documented extras (docs/cli.md): the documented JSON allows keys beyond the listed ones
ARR_EXTRA = {"junction", "threshold_low", "threshold_high", "values", "first_order"}
TOP_EXTRA = {"unmonitored", "non_redundant_sensors"}


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch):
    monkeypatch.chdir(ROOT)


def _json(capsys, *extra: str) -> dict:
    assert main(["arrs", MODEL, "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def _hand_r1() -> sp.Expr:
    U, i, w = (sp.Function(n)(t) for n in ("U", "i", "omega"))
    La, Ra, K = sp.symbols("La Ra K")
    return U - La * i.diff(t) - Ra * i - K * w


def _hand_r2() -> sp.Expr:
    i, w = (sp.Function(n)(t) for n in ("i", "omega"))
    K, Jm, fm, N, Jz = sp.symbols("K Jm fm N Jz")
    return K * i - fm * w - (Jm + Jz / N**2) * w.diff(t)


def _same_up_to_sign(a: sp.Expr, b: sp.Expr) -> bool:
    return sp.simplify(a - b) == 0 or sp.simplify(a + b) == 0


# -- arrs --------------------------------------------------------------------------------


def test_text_output(capsys):
    assert main(["arrs", MODEL]) == 0
    out = capsys.readouterr().out
    assert "ARR1 (on je)" in out and "ARR2 (on jm)" in out
    assert "r = -K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)" in out
    assert "a = Delta_K*Abs(omega(t))" in out
    assert "Mb" in out and "Ib" in out
    assert "Not monitored: none" in out


def test_json_keys_exactly(capsys):
    doc = _json(capsys)
    assert set(doc) == {"model", "arrs", "signature"} | TOP_EXTRA
    assert doc["model"] == "dc_motor_joint"
    for rec in doc["arrs"]:
        assert set(rec) == ARR_KEYS | ARR_EXTRA
        assert all(isinstance(rec[k], str) for k in ("residual", "threshold"))
        assert all(isinstance(v, float) for v in rec["values"].values())
    assert set(doc["signature"]) == SIG_KEYS
    assert [a["name"] for a in doc["arrs"]] == doc["signature"]["arrs"] == ["ARR1", "ARR2"]


def test_json_residuals_parse_back_to_the_hand_derivation(capsys):
    doc = _json(capsys)
    lib = load_factory(MODEL).arrs()
    hand = {"ARR1": _hand_r1(), "ARR2": _hand_r2()}
    for rec, arr in zip(doc["arrs"], lib, strict=True):
        for key in ("residual", "threshold", "threshold_low", "threshold_high"):
            parsed = parse_expression(rec[key], rec)
            assert parsed == getattr(arr, key), key
        r = parse_expression(rec["residual"], rec)
        assert _same_up_to_sign(r, hand[rec["name"]])
    # the record's bound numbers are the library's
    assert doc["arrs"][0]["values"]["Delta_Ra"] == 0.5
    assert doc["arrs"][1]["values"]["Delta_Jm"] == 0.03


def test_plain_sympify_needs_the_locals(capsys):
    """Why parse_expression exists: sympy reads ``N`` as its own N() and ``t`` as not real."""
    rec = _json(capsys)["arrs"][1]
    with pytest.raises((TypeError, sp.SympifyError)):
        sp.sympify(rec["residual"])
    r1 = _json(capsys)["arrs"][0]
    plain = sp.sympify(r1["residual"])
    assert plain != load_factory(MODEL).arrs()[0].residual  # t without real=True
    assert plain.xreplace({sp.Symbol("t"): t}) == load_factory(MODEL).arrs()[0].residual


def test_json_signature_rows(capsys):
    sig = _json(capsys)["signature"]
    faults = sig["faults"]
    rows = {
        a: {f for f, hit in zip(faults, row, strict=True) if hit}
        for a, row in zip(sig["arrs"], sig["matrix"], strict=True)
    }
    assert rows["ARR1"] == {"U", "Ra", "La", "K", "i", "omega"}
    assert rows["ARR2"] == {"K", "Jm", "fm", "N", "Jz", "i", "omega"}
    assert all(sig["detectable"][f] == 1 for f in faults)
    assert all(sig["isolable"][f] == 0 for f in faults)
    for rec in _json(capsys)["arrs"]:
        assert set(rec["sensitive_to"]) == rows[rec["name"]]


def test_json_signals_and_parameters(capsys):
    arrs = _json(capsys)["arrs"]
    assert arrs[0]["signals"] == ["U", "i", "omega"]
    assert arrs[0]["parameters"] == ["K", "La", "Ra"]
    assert arrs[1]["signals"] == ["i", "omega"]
    assert arrs[1]["parameters"] == ["Jm", "Jz", "K", "N", "fm"]


def test_json_carries_sensor_bounds(capsys):
    assert main(["arrs", NOISY, "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)["arrs"][0]
    assert rec["values"]["zeta_i"] == 0.005 and rec["values"]["zeta_omega"] == 0.01
    a = parse_expression(rec["threshold"], rec)
    assert sp.Symbol("zeta_i_d1") in a.free_symbols  # set by the derivative estimator


def test_python_m_subprocess_json():
    proc = subprocess.run(
        [sys.executable, "-m", "bondgraph", "arrs", MODEL, "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert set(doc) == {"model", "arrs", "signature"} | TOP_EXTRA
    assert set(doc["signature"]) == SIG_KEYS
    rec = doc["arrs"][0]
    assert set(rec) == ARR_KEYS | ARR_EXTRA
    assert _same_up_to_sign(parse_expression(rec["residual"], rec), _hand_r1())
    assert doc == arrs_to_json(load_factory(MODEL).arrs())


def test_latex(capsys):
    assert main(["arrs", MODEL, "--latex"]) == 0
    out = capsys.readouterr().out
    assert r"r_{\mathrm{ARR1}}" in out and r"a_{\mathrm{ARR2}}" in out
    assert r"\frac{d}{d t} i{\left(t \right)}" in out
    assert r"\begin{array}" in out and "M_b" in out and "I_b" in out
    assert "Derivative" not in out


def test_json_and_latex_exclusive(capsys):
    assert main(["arrs", MODEL, "--json", "--latex"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_dotted_module_name(capsys, monkeypatch):
    monkeypatch.chdir(ROOT / "tests")
    assert main(["arrs", "cli_models:noisy_joint"]) == 0
    assert "ARR2 (on jm)" in capsys.readouterr().out


# -- codegen -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("target", "files"),
    [
        ("c", ["dc_motor_joint.h", "dc_motor_joint.c"]),
        (
            "octave",
            ["dc_motor_joint_eval.m", "dc_motor_joint_filter.m", "dc_motor_joint_eval_raw.m"],
        ),
        ("python", ["dc_motor_joint.py"]),
    ],
)
def test_codegen_targets(capsys, tmp_path, target, files):
    out = tmp_path / target
    assert main(["codegen", MODEL, "--target", target, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "filter tau = 0.01 s, order 2" in printed
    for f in files:
        assert (out / f).is_file()
        assert str(out / f) in printed


def _import(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def noisy_run():
    import cli_models

    bg = cli_models.noisy_joint()
    run = simulate(bg, t_end=2.0, inputs={"U": 24.0}, rate=1000.0, seed=3)
    return bg, run


def _check_generated(module, arrs, run, tau):
    """The generated module gives the library's residuals, thresholds and alarms."""
    dt = float(run.t[1] - run.t[0])
    raw = run.signals("measured")
    gen = module.evaluate_raw(dt, **{f"raw_{s}": raw[s] for s in module.SIGNALS})
    ev = arrs.evaluate(run, method="filter", tau=tau)
    _, plain, _ = evaluate_expressions(arrs, run, method="filter", tau=tau, startup_bound=False)
    for name in arrs.names:
        np.testing.assert_allclose(gen[f"r_{name}"], ev.residuals[name], rtol=1e-9, atol=1e-9)
        # thresholds with the filters' start-up term, as the library's
        np.testing.assert_allclose(gen[f"a_{name}"], ev.thresholds[name], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(gen[f"hi_{name}"], ev.upper[name], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(gen[f"lo_{name}"], ev.lower[name], rtol=1e-9, atol=1e-12)
        # the start-up term is there (it widens the bound at the start) and decays
        assert gen[f"a_{name}"][0] > plain[f"a_{name}"][0]
        late = run.t > 20 * tau
        np.testing.assert_allclose(
            gen[f"a_{name}"][late], plain[f"a_{name}"][late], rtol=1e-6, atol=1e-9
        )
        r, lo, hi = gen[f"r_{name}"], gen[f"lo_{name}"], gen[f"hi_{name}"]
        assert not ((r < lo) | (r > hi)).any()  # no false alarm, from the first sample on


def test_generated_python_matches_library_api(tmp_path, noisy_run):
    """compile_codegen + write_target directly, on the noisy joint of examples/dc_motor.py."""
    bg, run = noisy_run
    arrs = bg.arrs()
    es, est = compile_codegen(arrs, tau=0.02)
    (path,) = write_target("python", es, tmp_path, estimator=est)
    _check_generated(_import(path, "gen_api_dc_motor_joint"), arrs, run, 0.02)


def test_generated_python_matches_library_cli(tmp_path, noisy_run, capsys):
    """The same through ``bondgraph codegen`` on a zero-argument factory."""
    bg, run = noisy_run
    assert main(["codegen", NOISY, "--target", "python", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    module = _import(tmp_path / "dc_motor_joint.py", "gen_cli_dc_motor_joint")
    assert module.FILTER_TAU == 0.01 and module.FILTER_ORDER == 2
    _check_generated(module, bg.arrs(), run, 0.01)


def test_codegen_bad_tau(capsys, tmp_path):
    assert main(["codegen", MODEL, "--target", "c", "--out", str(tmp_path), "--tau", "0"]) == 2
    assert capsys.readouterr().err.strip() == "bondgraph: error: --tau must be positive, got 0.0"


# -- simulate ----------------------------------------------------------------------------


def test_simulate_csv(capsys, tmp_path):
    out = tmp_path / "run.csv"
    argv = [
        "simulate",
        NOISY,
        "--t-end",
        "0.5",
        "--input",
        "U=24",
        "--rate",
        "200",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert str(out) in capsys.readouterr().out
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "i", "omega", "U"]
    assert len(rows) == 1 + 101
    data = np.array(rows[1:], dtype=float)
    ref = simulate(load_factory(NOISY), t_end=0.5, inputs={"U": 24.0}, rate=200.0, seed=0)
    np.testing.assert_array_equal(data[:, 0], ref.t)
    np.testing.assert_array_equal(data[:, 1], ref.measured["i"])
    np.testing.assert_array_equal(data[:, 3], 24.0)


def test_simulate_summary(capsys):
    assert main(["simulate", MODEL, "--t-end", "1", "--input", "U=24"]) == 0
    out = capsys.readouterr().out
    assert "1001 samples" in out
    assert "omega" in out and "(input)" in out


# -- errors and help ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["arrs", "examples/dc_motor.py"], "is not MODULE:FACTORY"),
        (["arrs", "no_such_module_xyz:f"], "cannot import module 'no_such_module_xyz'"),
        (["arrs", "examples/nope.py:f"], "no such file 'examples/nope.py'"),
        (["arrs", "examples/dc_motor.py:nope"], "has no attribute 'nope'"),
        (
            ["arrs", "tests/cli_models.py:not_a_graph"],
            "not_a_graph() returned str, not a BondGraph",
        ),
        (["arrs", "tests/cli_models.py:CURRENT_BOUND"], "'CURRENT_BOUND' is not callable"),
        (["arrs", "tests/cli_models.py:model_error"], "element 'X': port left open"),
        (["arrs", "tests/cli_models.py:sensorless"], "sensorless: the model has no sensor"),
        (["simulate", MODEL, "--t-end", "1"], "no value given for input(s) U"),
        (["simulate", MODEL, "--t-end", "1", "--input", "U24"], "is not NAME=VALUE"),
        (["simulate", MODEL, "--t-end", "1", "--input", "U=x"], "'x' is not a number"),
        (["codegen", MODEL, "--target", "java", "--out", "x"], "invalid choice: 'java'"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_errors_exit_2_with_one_line(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith("bondgraph: error: ")
    assert message in last
    assert "Traceback" not in err


def test_error_subprocess_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "bondgraph", "arrs", "tests/cli_models.py:not_a_graph"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        "bondgraph: error: 'tests/cli_models.py:not_a_graph': not_a_graph() returned str, "
        "not a BondGraph"
    ]


@pytest.mark.parametrize("sub", [[], ["arrs"], ["codegen"], ["simulate"]])
def test_help_with_examples(capsys, sub):
    assert main([*sub, "--help"]) == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "dc_motor.py:dc_motor_joint" in out
    assert out.startswith("usage: bondgraph")
