"""Generated C, Octave and Python agree with the numpy evaluator, directly and through the
filter; golden files pin the generated text."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from conftest import requires_octave

import codegen
from codegen import (
    TARGETS,
    ExpressionSet,
    StateVariableFilter,
    evaluate_filtered,
    generate_target,
    write_target,
)
from codegen.errors import CodegenError, ExpressionError

GOLDEN = Path(__file__).parent / "golden" / "codegen"
RTOL = 1e-12


def dc_motor_set() -> ExpressionSet:
    i, di, w, dw, U = sp.symbols("i i_d1 omega omega_d1 U")
    Ra, La, K, fm, J = sp.symbols("Ra La K fm J")
    zi, zw = 0.005, 0.01
    filt = StateVariableFilter()
    g0, g1 = filt.noise_gain(0), filt.noise_gain(1)
    return ExpressionSet(
        "dc_motor",
        {
            "r1": U - La * di - Ra * i - K * w,
            "r2": K * i - fm * w - J * dw,
            "a1": 0.5 * abs(i) + 0.005 * abs(di) + 0.004 * abs(w)
            + (Ra * g0 * zi + La * g1 * zi + K * g0 * zw),
            "a2": 0.004 * abs(i) + 0.04 * abs(w) + 0.03 * abs(dw)
            + (K * g0 * zi + fm * g0 * zw + J * g1 * zw),
        },
        {"i": [i, di], "omega": [w, dw], "U": [U]},
        {Ra: 8.13, La: 0.085, K: 0.043, fm: 0.4, J: 0.03 + 1.0 / 30**2},
        description="DC motor joint: electrical and mechanical ARRs with thresholds.",
    )


def nonlinear_set() -> ExpressionSet:
    """Second derivatives, a nonlinear function and powers: beyond the DC motor."""
    x, dx, ddx, y = sp.symbols("x x_d1 x_d2 y")
    m, c = sp.symbols("m c")
    return ExpressionSet(
        "pendulum",
        {
            "r": m * ddx + c * dx * sp.Abs(dx) + sp.sin(x) - y,
            "q": sp.sqrt(x**2 + 1) / (y**2 + 2) + dx**3,
        },
        {"x": [x, dx, ddx], "y": [y]},
        {m: 0.7, c: 0.25},
    )


def assert_close(a: np.ndarray, b: np.ndarray) -> None:
    # Relative to the magnitude of the samples: residuals cancel terms of order one.
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


def random_symbols(es: ExpressionSet, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {s.name: rng.uniform(-3.0, 3.0, n) for s in es.symbols}


def random_raw(es: ExpressionSet, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    return {
        s: np.sin(2 * np.pi * (1 + k) * t) + rng.uniform(-0.05, 0.05, n) + k
        for k, s in enumerate(es.signals)
    }


SETS = [dc_motor_set, nonlinear_set]


# ---------------------------------------------------------------------------------- C
def build_c(es: ExpressionSet, tmp: Path) -> ctypes.CDLL:
    write_target("c", es, tmp)
    lib = tmp / f"lib{es.name}.so"
    cmd = ["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-fPIC", "-shared",
           "-o", str(lib), str(tmp / f"{es.name}.c"), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    return ctypes.CDLL(str(lib))


def ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)


@pytest.mark.parametrize("make", SETS)
def test_c_target_agrees_with_numpy(make, tmp_path):
    es = make()
    lib = build_c(es, tmp_path)
    n = 3001
    data = random_symbols(es, n, 1)
    outs = {o: np.empty(n) for o in es.names}
    rc = getattr(lib, f"{es.name}_eval")(
        ctypes.c_size_t(n), *[ptr(data[s.name]) for s in es.symbols],
        *[ptr(outs[o]) for o in es.names]
    )
    assert rc == 0
    ref = es.evaluate(data)
    for o in es.names:
        assert_close(outs[o], ref[o])

    raw = random_raw(es, n, 2)
    t = np.arange(n) * 1e-3
    filt = StateVariableFilter(order=max(2, es.max_order + 1))
    ref_f = evaluate_filtered(es, t, raw, filt)
    dt = ctypes.c_double(1e-3)
    raws = [ptr(np.ascontiguousarray(raw[s])) for s in es.signals]
    rc = getattr(lib, f"{es.name}_eval_raw")(
        ctypes.c_size_t(n), dt, *raws, *[ptr(outs[o]) for o in es.names]
    )
    assert rc == 0
    for o in es.names:
        assert_close(outs[o], ref_f[o])
    filtered = {s.name: np.empty(n) for s in es.symbols}
    rc = getattr(lib, f"{es.name}_filter")(
        ctypes.c_size_t(n), dt, *raws, *[ptr(filtered[s.name]) for s in es.symbols]
    )
    assert rc == 0
    ref_sig = codegen.filtered_signals(es, t, raw, filt)
    for s in es.symbols:
        assert_close(filtered[s.name], ref_sig[s.name])
    # A bad sample time is reported, not computed with.
    assert getattr(lib, f"{es.name}_filter")(
        ctypes.c_size_t(n), ctypes.c_double(-1.0), *raws,
        *[ptr(filtered[s.name]) for s in es.symbols]
    ) == -1


# ------------------------------------------------------------------------------ Octave
def run_octave(script: str, cwd: Path) -> None:
    res = subprocess.run(
        ["octave", "--no-gui", "--quiet", "--no-window-system", "--eval", script],
        cwd=cwd, capture_output=True, text=True, timeout=120, check=False,
    )
    assert res.returncode == 0, res.stdout + res.stderr


@requires_octave
@pytest.mark.parametrize("make", SETS)
def test_octave_target_agrees_with_numpy(make, tmp_path):
    es = make()
    write_target("octave", es, tmp_path)
    n = 2001
    data = random_symbols(es, n, 3)
    raw = random_raw(es, n, 4)
    for k, v in data.items():
        np.savetxt(tmp_path / f"sym_{k}.txt", v, fmt="%.17g")
    for k, v in raw.items():
        np.savetxt(tmp_path / f"raw_{k}.txt", v, fmt="%.17g")
    syms = [s.name for s in es.symbols]
    outs = list(es.names)
    load = "; ".join(f"{s} = load('sym_{s}.txt')" for s in syms)
    loadr = "; ".join(f"raw_{s} = load('raw_{s}.txt')" for s in es.signals)
    save = "; ".join(f"fid = fopen('out_{o}.txt', 'w'); fprintf(fid, '%.17g\\n', {o}); "
                     f"fclose(fid)" for o in outs)
    saver = save.replace("out_", "rout_")
    script = (
        f"{load}; [{', '.join(outs)}] = {es.name}_eval({', '.join(syms)}); {save}; "
        f"{loadr}; [{', '.join(outs)}] = {es.name}_eval_raw(1e-3, "
        f"{', '.join('raw_' + s for s in es.signals)}); {saver};"
    )
    run_octave(script, tmp_path)
    ref = es.evaluate(data)
    t = np.arange(n) * 1e-3
    ref_f = evaluate_filtered(es, t, raw, StateVariableFilter(order=max(2, es.max_order + 1)))
    for o in outs:
        assert_close(np.loadtxt(tmp_path / f"out_{o}.txt"), ref[o])
        assert_close(np.loadtxt(tmp_path / f"rout_{o}.txt"), ref_f[o])


# ------------------------------------------------------------------------------ Python
BLOCK_SYMPY = (
    "import sys; sys.modules['sympy'] = None; sys.modules['scipy'] = None; "
    "sys.modules['codegen'] = None; sys.path.insert(0, sys.argv[1]); "
    "import numpy as np, importlib; m = importlib.import_module(sys.argv[2]); "
    "d = np.load(sys.argv[3]); "
    "sy = [d['sym_' + s] for s in m.SYMBOLS]; raw = [d['raw_' + s] for s in m.SIGNALS]; "
    "a = m.evaluate(*sy); b = m.evaluate_raw(1e-3, *raw); "
    "np.savez(sys.argv[4], **{'e_' + k: v for k, v in a.items()}, "
    "**{'r_' + k: v for k, v in b.items()})"
)


@pytest.mark.parametrize("make", SETS)
def test_python_target_runs_without_sympy(make, tmp_path):
    es = make()
    write_target("python", es, tmp_path)
    n = 5003  # not a multiple of the 64-sample blocks
    data = random_symbols(es, n, 5)
    raw = random_raw(es, n, 6)
    np.savez(tmp_path / "in.npz", **{f"sym_{k}": v for k, v in data.items()},
             **{f"raw_{k}": v for k, v in raw.items()})
    res = subprocess.run(
        [sys.executable, "-c", BLOCK_SYMPY, str(tmp_path), es.name, str(tmp_path / "in.npz"),
         str(tmp_path / "out.npz")],
        capture_output=True, text=True, check=False, cwd=tmp_path,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    assert res.returncode == 0, res.stderr
    got = np.load(tmp_path / "out.npz")
    ref = es.evaluate(data)
    t = np.arange(n) * 1e-3
    ref_f = evaluate_filtered(es, t, raw, StateVariableFilter(order=max(2, es.max_order + 1)))
    for o in es.names:
        assert_close(got[f"e_{o}"], ref[o])
        assert_close(got[f"r_{o}"], ref_f[o])


def test_python_blocker_really_blocks(tmp_path):
    res = subprocess.run([sys.executable, "-c", BLOCK_SYMPY.split(" sys.path")[0]
                          + " import sympy"], capture_output=True, text=True, check=False)
    assert res.returncode != 0 and "import of sympy halted" in res.stderr
    # the generated module carries codegen's runtime as text, never an import of codegen
    res = subprocess.run([sys.executable, "-c", BLOCK_SYMPY.split(" sys.path")[0]
                          + " import codegen"], capture_output=True, text=True, check=False)
    assert res.returncode != 0 and "import of codegen halted" in res.stderr


# ------------------------------------------------------------------------------ golden
@pytest.mark.parametrize("target", sorted(TARGETS))
def test_golden_files(target):
    files = generate_target(target, dc_motor_set())
    for fname, text in files.items():
        golden = GOLDEN / fname
        if os.environ.get("CODEGEN_UPDATE_GOLDEN"):
            golden.parent.mkdir(parents=True, exist_ok=True)
            golden.write_text(text)
        assert golden.read_text() == text, f"{fname} differs from its golden file"


def test_generation_is_deterministic():
    for target in TARGETS:
        assert generate_target(target, dc_motor_set()) == generate_target(target, dc_motor_set())


def test_c_header_names_model_expressions_and_argument_order():
    h = generate_target("c", dc_motor_set())["dc_motor.h"]
    assert "dc_motor" in h and "r1 = " in h and "DC motor joint" in h
    assert ("int dc_motor_eval(size_t n_, const double *i, const double *i_d1, "
            "const double *omega, const double *omega_d1, const double *U, double *r1") in h


def test_target_errors():
    with pytest.raises(CodegenError, match="unknown target"):
        generate_target("fortran", dc_motor_set())
    with pytest.raises(ExpressionError, match="StateVariableFilter"):
        generate_target("c", dc_motor_set(), codegen.SavitzkyGolay())  # type: ignore[arg-type]
    with pytest.raises(ExpressionError, match="order"):
        generate_target("c", nonlinear_set(), StateVariableFilter(order=2))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed for the C backend")
def test_c_backend_listed():
    assert "c" in codegen.available_backends()
