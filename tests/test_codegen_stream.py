"""The generated state machines (C, Octave, Python ``init``/``step``) give, sample by sample,
what batch ``evaluate(method="filter")`` gives; the raw path of :mod:`codegen.raw` gives what
the filter and the evaluator give one after the other."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from conftest import requires_octave

from bondgraph import ParameterChange, SensorBias, simulate
from bondgraph.evaluation import evaluate, evaluate_expressions, raw_inputs
from bondgraph.examples.dc_motor import dc_motor_joint
from codegen import (
    ExpressionSet,
    StateVariableFilter,
    compile_raw,
    evaluate_filtered,
    filtered_signals,
)
from codegen._source import step_layout
from codegen.c import generate_c
from codegen.errors import ExpressionError

RTOL = 1e-12
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")

# init on the first sample, then step through all of them (out: the step's vector), then
# init again and run through the arrays (outputs in output order, then the alarm flags)
DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "@name@.h"
int main(void) {
    double dt; size_t n;
    if (fread(&dt, sizeof dt, 1, stdin) != 1 || fread(&n, sizeof n, 1, stdin) != 1) return 90;
    double *raw = malloc(n * @P@_N_RAW * sizeof(double));
    if (!raw || fread(raw, sizeof(double), n * @P@_N_RAW, stdin) != n * @P@_N_RAW) return 91;
    @name@_state s;
    double out[@P@_N_OUT];
    int rc = @name@_init(&s, dt, raw);
    if (rc != 0) return 10 - rc;
    for (size_t k = 0; k < n; ++k) {
        if ((rc = @name@_step(&s, raw + k * @P@_N_RAW, out)) != 0) return 20 - rc;
        fwrite(out, sizeof(double), @P@_N_OUT, stdout);
    }
    double *col = malloc(n * @P@_N_RAW * sizeof(double));
    double *res = malloc(n * @P@_N_OUTPUTS * sizeof(double));
    unsigned char *fl = malloc(n * (@P@_N_ALARMS + 1));
    if (!col || !res || !fl) return 92;
    for (size_t k = 0; k < n; ++k)
        for (size_t j = 0; j < @P@_N_RAW; ++j) col[j * n + k] = raw[k * @P@_N_RAW + j];
    if ((rc = @name@_init(&s, dt, raw)) != 0) return 30 - rc;
    if ((rc = @name@_run(&s, n, @cols@, @res@@flags@)) != 0) return 40 - rc;
    fwrite(res, sizeof(double), n * @P@_N_OUTPUTS, stdout);
    fwrite(fl, 1, n * @P@_N_ALARMS, stdout);
    free(raw); free(col); free(res); free(fl);
    return 0;
}
"""


def build_driver(es: ExpressionSet, filt, tmp: Path, flags: tuple[str, ...] = ()) -> Path:
    """The generated C and the driver above, compiled with the strict flags (and *flags*)."""
    for fname, text in generate_c(es, filt).items():
        (tmp / fname).write_text(text)
    n_out, n_raw = len(es.names), len(es.signals)
    cols = ", ".join(f"col + {j} * n" for j in range(n_raw))
    res = ", ".join(f"res + {k} * n" for k in range(n_out))
    flag_args = "".join(f", fl + {k} * n" for k in range(len(es.alarms)))
    src = DRIVER.replace("@name@", es.name).replace("@P@", es.name.upper())
    src = src.replace("@cols@", cols).replace("@res@", res).replace("@flags@", flag_args)
    (tmp / "driver.c").write_text(src)
    exe = tmp / "driver"
    cmd = ["gcc", *STRICT, "-O2", *flags, "-o", str(exe), str(tmp / "driver.c"),
           str(tmp / f"{es.name}.c"), "-lm"]
    res_ = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res_.returncode == 0, res_.stderr
    return exe


def run_driver(exe: Path, es: ExpressionSet, dt: float, raw: dict[str, np.ndarray]):
    """(step vectors (n, N_OUT), run outputs by name, run alarm flags by name)."""
    R = np.column_stack([np.asarray(raw[s], dtype=float) for s in es.signals])
    n = R.shape[0]
    data = np.float64(dt).tobytes() + np.uint64(n).tobytes() + R.tobytes()
    res = subprocess.run([str(exe)], input=data, capture_output=True, check=False)
    assert res.returncode == 0, (res.returncode, res.stderr.decode()[-3000:])
    n_out, n_al = len(step_layout(es)), len(es.alarms)
    k1 = n * n_out * 8
    k2 = k1 + n * len(es.names) * 8
    steps = np.frombuffer(res.stdout[:k1], dtype=np.float64).reshape(n, n_out)
    outs = np.frombuffer(res.stdout[k1:k2], dtype=np.float64).reshape(len(es.names), n)
    flags = np.frombuffer(res.stdout[k2:], dtype=np.uint8).reshape(n_al, n)
    return steps, dict(zip(es.names, outs, strict=True)), dict(zip(es.alarms, flags, strict=True))


def close(a: np.ndarray, b: np.ndarray) -> None:
    # relative to the magnitude of the samples: residuals cancel terms of order one
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


def same_alarms(flags: np.ndarray, ev, name: str, out: dict[str, np.ndarray]) -> None:
    """The flags equal evaluate()'s alarms wherever r is not at its bound within rounding."""
    r, lo, hi = out[f"r_{name}"], out[f"lo_{name}"], out[f"hi_{name}"]
    margin = np.minimum(np.abs(r - lo), np.abs(r - hi))
    clear = margin > 1e-9 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    np.testing.assert_array_equal(np.asarray(flags, dtype=bool)[clear], ev.alarms[name][clear])


def check_against_evaluate(arrs, data, steps, es, **options) -> None:
    """The step vectors equal evaluate()'s residuals, bounds and alarms at every sample."""
    ev = evaluate(arrs, data, method="filter", **options)
    _, full, _ = evaluate_expressions(arrs, data, method="filter", **options)
    for k, (kind, name) in enumerate(step_layout(es)):
        if kind == "output":
            close(steps[:, k], full[name])
        else:
            same_alarms(steps[:, k], ev, name, full)


# ------------------------------------------------------------------------------ models
@pytest.fixture(scope="module")
def exact_motor():
    """Exact sensors: the interpolation bounds eps_i, eps_omega enter as raw inputs."""
    bg = dc_motor_joint()
    run = simulate(bg, t_end=1.5, inputs={"U": lambda t: 24.0 * (t > 0.3)}, rate=1000.0)
    return bg.arrs(), run


@pytest.fixture(scope="module")
def bounded_motor():
    """Bounded, noisy sensors and a current-sensor bias at 0.8 s: alarms fire."""
    bg = dc_motor_joint(0.005, 0.01)
    run = simulate(bg, t_end=1.5, inputs={"U": 24.0}, rate=1000.0, seed=2,
                   faults=[SensorBias("i", 0.6, at=0.8)])
    return bg.arrs(), run


@pytest.fixture(scope="module")
def scara():
    from robots.campaign import scara_system

    system = scara_system("paper")
    run = system.run([ParameterChange("Ra2", delta=2.0, at=1.0)], seed=1, t_end=2.0)
    return system.arrs, run


CASES = [
    ("exact_motor", {}),
    ("bounded_motor", {}),
    ("bounded_motor", {"tau": 0.02, "params": {"Ra": 8.5}}),
    ("scara", {}),
]


# ----------------------------------------------------------------------------------- C
@needs_gcc
@pytest.mark.parametrize(("model", "options"), CASES)
def test_c_step_is_batch_evaluate_sample_by_sample(model, options, request, tmp_path):
    arrs, run = request.getfixturevalue(model)
    dt, est, es, raw = raw_inputs(arrs, run, **options)
    exe = build_driver(es, est, tmp_path)
    steps, outs, flags = run_driver(exe, es, dt, raw)
    check_against_evaluate(arrs, run, steps, es, **options)
    # run over the arrays is the same state machine as step, sample for sample
    for k, (kind, name) in enumerate(step_layout(es)):
        ref = flags[name] if kind == "alarm" else outs[name]
        np.testing.assert_array_equal(steps[:, k], ref)
    if model == "bounded_motor" and not options:
        assert flags["ARR1"][900:].any() and not flags["ARR1"][:700].any()


@needs_gcc
def test_c_under_address_and_undefined_behaviour_sanitizers(bounded_motor, tmp_path):
    arrs, run = bounded_motor
    dt, est, es, raw = raw_inputs(arrs, run)
    sanitize = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                "-fno-sanitize-recover=all")
    exe = build_driver(es, est, tmp_path, sanitize)
    steps, _outs, _flags = run_driver(exe, es, dt, raw)
    check_against_evaluate(arrs, run, steps, es)


@pytest.fixture(scope="module")
def tanks():
    """A nonlinear model: two tanks, valve laws sqrt(|dp|) sign(dp) (the phi terms)."""
    from box_models import two_tanks

    from bondgraph import Simulator
    from bondgraph import t as time

    bg = two_tanks(outlet_sensor=False)
    pump = {"Qp": 1.5e-4 * (1 + sp.sin(0.05 * time) / 2)}
    run = Simulator(bg).run(60.0, pump, 10.0, x0={"q_C1": 0.025, "q_C2": 0.075})
    return bg.arrs(), run


SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer",
            "-fno-sanitize-recover=all")


@needs_gcc
@pytest.mark.parametrize("model", ["bounded_motor", "tanks"])
def test_c_step_is_the_python_monitor_sample_by_sample(model, request, tmp_path):
    # the same samples, one at a time, to the generated C (strict flags, sanitizers) and to
    # Monitor.update (straight-line Python, its own filter and sampling-bound recurrences)
    from bondgraph.monitor import Monitor

    arrs, run = request.getfixturevalue(model)
    dt, est, es, raw = raw_inputs(arrs, run)
    steps, _outs, _flags = run_driver(build_driver(es, est, tmp_path, SANITIZE), es, dt, raw)
    mon = Monitor(arrs, dt=dt, diagnose=False)
    signals = run.signals()
    blocks = [mon.update({"t": float(tk), **{s: float(signals[s][k]) for s in mon.signals}})
              for k, tk in enumerate(run.t)]
    blocks.append(mon.flush())
    col = {key: k for k, key in enumerate(step_layout(es))}
    n = len(run.t)
    for a in arrs.names:
        got = {q: np.concatenate([getattr(b, q)[a] for b in blocks])
               for q in ("residuals", "lower", "upper", "alarms")}
        assert got["residuals"].shape == (n,)
        r, lo, hi = (steps[:, col["output", f"{q}_{a}"]] for q in ("r", "lo", "hi"))
        scale = max(1.0, float(np.max(np.abs(lo))), float(np.max(np.abs(hi))))
        for mine, ref in ((got["residuals"], r), (got["lower"], lo), (got["upper"], hi)):
            np.testing.assert_allclose(mine, ref, rtol=RTOL, atol=RTOL * scale)
        flag = steps[:, col["alarm", a]].astype(bool)
        margin = np.minimum(np.abs(r - lo), np.abs(r - hi))
        clear = margin > 1e-9 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
        np.testing.assert_array_equal(got["alarms"][clear], flag[clear])
    if model == "bounded_motor":  # the bias shows in both, from 0.8 s on
        alarms = steps[:, col["alarm", "ARR1"]]
        assert alarms[900:].any() and not alarms[:700].any()


RETURN_CODES = r"""
#include <math.h>
#include <stdio.h>
#include "@name@.h"
int main(void) {
    @name@_state s, kept;
    double raw[@P@_N_RAW], out[@P@_N_OUT], ref[@P@_N_OUT];
    for (int j = 0; j < @P@_N_RAW; ++j) raw[j] = 1.0 + j;
    if (@name@_init(&s, 0.0, raw) != -1) return 1;          /* dt = 0 */
    if (@name@_init(&s, 10.0, raw) != -1) return 2;         /* dt/tau = 1000 > 700 */
    if (@name@_init(&s, 1e-3, raw) != 0) return 3;
    raw[0] += 1.0;
    if (@name@_step(&s, raw, out) != -3) return 4;          /* not init's samples */
    raw[0] -= 1.0;
    if (@name@_step(&s, raw, out) != 0) return 5;
    kept = s;
    raw[@P@_N_RAW - 1] = NAN;
    if (@name@_step(&s, raw, out) != -2) return 6;          /* the state is kept */
    raw[@P@_N_RAW - 1] = INFINITY;
    if (@name@_step(&s, raw, out) != -2) return 7;
    raw[@P@_N_RAW - 1] = @P@_N_RAW;
    if (@name@_step(&s, raw, out) != 0 || @name@_step(&kept, raw, ref) != 0) return 8;
    for (int k = 0; k < @P@_N_OUT; ++k) if (out[k] != ref[k]) return 9;
    return 0;
}
"""


@needs_gcc
def test_c_return_codes(bounded_motor, tmp_path):
    es = raw_inputs(*bounded_motor)[2]
    for fname, text in generate_c(es).items():
        (tmp_path / fname).write_text(text)
    src = RETURN_CODES.replace("@name@", es.name).replace("@P@", es.name.upper())
    (tmp_path / "codes.c").write_text(src)
    exe = tmp_path / "codes"
    cmd = ["gcc", *STRICT, "-o", str(exe), str(tmp_path / "codes.c"),
           str(tmp_path / f"{es.name}.c"), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert subprocess.run([str(exe)], check=False).returncode == 0


@needs_gcc
def test_strict_flags_on_every_generated_c(tmp_path):
    # the batch functions of old failed -Wpedantic at the filter step's Ad argument
    from test_codegen_targets import SETS

    for make in SETS:
        es = make()
        for fname, text in generate_c(es).items():
            (tmp_path / fname).write_text(text)
        cmd = ["gcc", *STRICT, "-c", "-o", str(tmp_path / "x.o"), str(tmp_path / f"{es.name}.c")]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert res.returncode == 0, res.stderr


def test_header_documents_the_state_machine():
    i, di, U = sp.symbols("i di U")
    es = ExpressionSet("coil", {"r": U - 0.1 * di - 2 * i, "lo": -1 + 0 * i, "hi": 1 + 0 * i},
                       {"i": [i, di], "U": [U]}, alarms={"R": ("r", "lo", "hi")},
                       alarm_rtol=1e-9)
    h = generate_c(es)["coil.h"]
    for text in ("typedef struct {", "} coil_state;", "int coil_init(coil_state *s, double dt",
                 "int coil_step(coil_state *s, const double *raw, double *out)",
                 "#define COIL_RAW_I 0", "#define COIL_RAW_U 1", "#define COIL_OUT_R 0",
                 "#define COIL_OUT_LO 1", "#define COIL_OUT_HI 2", "#define COIL_OUT_ALARM_R 3",
                 "-2: a raw sample is not finite"):
        assert text in h
    with pytest.raises(ExpressionError, match="unknown output"):
        ExpressionSet("c", {"r": i}, {"i": [i]}, alarms={"R": ("r", "lo", "hi")})


# ------------------------------------------------------------------------ Python, Octave
def load_module(es: ExpressionSet, filt, tmp: Path):
    from codegen import write_target

    path = write_target("python", es, tmp, filt)[0]
    spec = importlib.util.spec_from_file_location(f"gen_{es.name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(("model", "options"), CASES)
def test_python_step_is_batch_evaluate(model, options, request, tmp_path):
    arrs, run = request.getfixturevalue(model)
    dt, est, es, raw = raw_inputs(arrs, run, **options)
    mod = load_module(es, est, tmp_path)
    R = np.column_stack([raw[s] for s in es.signals])
    state = mod.init(dt, R[0])
    steps = np.array([mod.step(state, r) for r in R])
    check_against_evaluate(arrs, run, steps, es, **options)
    bad = R[5].copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match=f"raw signal {next(iter(es.signals))!r} is not finite"):
        mod.step(state, bad)


@requires_octave
def test_octave_step_is_batch_evaluate(bounded_motor, tmp_path):
    from codegen import write_target

    arrs, run = bounded_motor
    n = 300  # Octave steps slowly; the first 300 samples carry the start-up transient
    data = {"t": run.t[:n], **{k: v[:n] for k, v in run.signals("measured").items()}}
    dt, est, es, raw = raw_inputs(arrs, data)
    write_target("octave", es, tmp_path, est)
    R = np.column_stack([raw[s] for s in es.signals])
    np.savetxt(tmp_path / "raw.txt", R, fmt="%.17g")
    script = (
        f"R = load('raw.txt'); s = {es.name}_init({dt!r}, R(1, :));\n"
        f"O = zeros(rows(R), {len(step_layout(es))});\n"
        f"for k = 1:rows(R)\n  [s, out] = {es.name}_step(s, R(k, :)); O(k, :) = out.';\nend\n"
        "fid = fopen('out.txt', 'w'); fprintf(fid, '%.17g ', O.'); fclose(fid);\n"
    )
    (tmp_path / "drive.m").write_text(script)
    res = subprocess.run(["octave", "--no-gui", "--quiet", "--eval", "drive"], cwd=tmp_path,
                         capture_output=True, text=True, check=False, timeout=600)
    assert res.returncode == 0, res.stderr
    steps = np.loadtxt(tmp_path / "out.txt").reshape(n, -1)
    check_against_evaluate(arrs, data, steps, es)


# ------------------------------------------------------------------------ the raw path
def startup_reference(es, t, raw, filt) -> dict[str, np.ndarray]:
    """The filtered signals (the unfiltered ones as they are), the evaluator, and the
    start-up term, as evaluate() computed them before the raw path: phi = 1 - F[step]
    through StateVariableFilter.derivatives."""
    feed = filtered_signals(es, t, raw, filt)
    for name in es.unfiltered:
        feed[es.signals[name][0].name] = raw[name]
    out = dict(es.evaluate(feed))
    first = {}
    for s, syms in es.signals.items():
        first[syms[0].name] = float(np.asarray(raw[s], dtype=float).ravel()[0])
        first.update({x.name: 0.0 for x in syms[1:]})
    static = es.evaluate(first)
    step = np.ones_like(t)
    step[0] = 0.0
    phi = 1.0 - filt.derivatives(t, step, 0)[0]
    phi[0] = 1.0
    for bound, (r, a, side) in es.startup.items():
        out[bound] = out[bound] + side * (abs(float(static[r])) + float(static[a])) * phi
    return out


@pytest.mark.parametrize("backend", ["numpy", pytest.param("c", marks=needs_gcc)])
@pytest.mark.parametrize(("model", "options"), CASES)
def test_raw_path_is_filter_then_evaluator(backend, model, options, request):
    arrs, run = request.getfixturevalue(model)
    dt, est, es, raw = raw_inputs(arrs, run, **options)
    t = run.t
    ref = startup_reference(es, t, raw, est)
    out, flags = compile_raw(es, est, backend=backend)(dt, raw)
    for name in es.names:
        close(out[name], ref[name])
    ev = evaluate(arrs, run, method="filter", **options)
    for name in es.alarms:
        same_alarms(flags[name], ev, name, ref)


def test_raw_path_of_short_records_and_blocks():
    x, dx = sp.symbols("x dx")
    es = ExpressionSet("d", {"r": dx + x}, {"x": [x, dx]})
    filt = StateVariableFilter(0.05, 3)
    for n in (1, 2, 3, 16384, 16385, 40000):  # one sample, and across the block edges
        t = np.arange(n) * 1e-3
        y = np.sin(7 * t) + 0.3 * t
        out, _ = compile_raw(es, filt)(1e-3, {"x": y})
        if n == 1:
            assert out["r"][0] == y[0]
        else:
            close(out["r"], evaluate_filtered(es, t, {"x": y}, filt)["r"])
