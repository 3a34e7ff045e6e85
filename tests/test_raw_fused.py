"""The raw path's fused C kernel and blocked numpy filter against the previous path.

The reference is the path before them, computed independently of :mod:`codegen.raw`: each
signal through :meth:`StateVariableFilter.derivatives`, the evaluator, ``phi = 1 -
F[step]`` for the start-up term, and :func:`bondgraph.evaluation.exceeds` for the alarms
(``startup_reference`` of ``test_codegen_stream``).  Records long enough to cross the
numpy path's chunks, the C kernel's tiles, the end of the start-up term and the length
from which the C kernel streams its stores.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp
from test_codegen_stream import close, startup_reference

import codegen.raw as raw_module
from bondgraph import SensorBias, simulate
from bondgraph.evaluation import ALARM_RTOL, exceeds, raw_inputs
from bondgraph.examples.dc_motor import dc_motor_joint
from codegen import ExpressionSet, StateVariableFilter, compile_raw
from codegen.c import FUSED_STREAM_MIN, FUSED_TILE, generate_fused_c
from codegen.errors import DataError
from codegen.filters import svf_block_matrices
from codegen.raw import RawEvaluator, _build_run_kernel

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
BACKENDS = ["numpy", pytest.param("c", marks=needs_gcc)]
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


@pytest.fixture(scope="module")
def motor_long():
    """The DC-motor joint's set with bounded sensors on 70001 synthetic raw samples: two
    numpy chunks and more, over 1000 C tiles, streamed stores; a current step at 40 s
    (the samples do not obey the motor's law: both alarms are raised part of the time)."""
    bg = dc_motor_joint(0.005, 0.01)
    run = simulate(bg, t_end=0.2, inputs={"U": 24.0}, rate=1000.0, seed=0)
    dt, est, es, _ = raw_inputs(bg.arrs(), run)
    n = 70001
    assert n > 2 * raw_module._BLOCK and n > FUSED_STREAM_MIN and n > 100 * FUSED_TILE
    rng = np.random.default_rng(3)
    t = np.arange(n) * dt
    U = 24.0 + 0.5 * np.sin(2 * np.pi * t)
    omega = 100.0 + 20 * np.sin(0.5 * t)
    i = (U - 0.043 * omega) / 8.13  # about ARR1's law (slow: La di/dt is small)
    raw = {
        "U": U,
        "i": i + rng.uniform(-0.005, 0.005, n) + 0.5 * (t > 40.0),
        "omega": omega + rng.uniform(-0.01, 0.01, n),
    }
    return es, est, dt, t, raw


@pytest.fixture(scope="module")
def scara():
    """The SCARA's ARRs (all four joints) on a 1.5-s run, joint 2's current sensor biased
    from 0.8 s."""
    from robots.campaign import scara_system

    system = scara_system("paper")
    run = system.run([SensorBias("i2", 0.6, at=0.8)], seed=1, t_end=1.5)
    dt, est, es, raw = raw_inputs(system.arrs, run)
    return es, est, dt, run.t, raw


def reference_alarms(es, ref) -> dict[str, np.ndarray]:
    return {a: exceeds(ref[r], ref[lo], ref[hi], ALARM_RTOL) for a, (r, lo, hi) in
            es.alarms.items()}


def same_flags(flags, ref_flags, es, ref) -> None:
    """Identical alarms wherever r is not at a bound within rounding (nearly everywhere)."""
    for a, (r, lo, hi) in es.alarms.items():
        margin = np.minimum(np.abs(ref[r] - ref[lo]), np.abs(ref[r] - ref[hi]))
        clear = margin > 1e-9 * np.maximum(1.0, np.maximum(np.abs(ref[lo]), np.abs(ref[hi])))
        assert clear.mean() > 0.999
        np.testing.assert_array_equal(flags[a][clear], ref_flags[a][clear])


@pytest.fixture(scope="module")
def motor_reference(motor_long):
    es, est, _, t, raw = motor_long
    ref = startup_reference(es, t, raw, est)
    return ref, reference_alarms(es, ref)


@pytest.mark.parametrize("backend", BACKENDS)
def test_long_record_is_the_previous_path(backend, motor_long, motor_reference):
    es, est, dt, _, raw = motor_long
    ref, ref_flags = motor_reference
    out, flags = RawEvaluator(es, est, backend)(dt, raw)
    for name in es.names:
        close(out[name], ref[name])
    same_flags(flags, ref_flags, es, ref)
    assert 0.01 < ref_flags["ARR1"].mean() < 0.99  # raised and not


@pytest.mark.parametrize("backend", BACKENDS)
def test_outputs_into_given_arrays_are_the_fresh_ones(backend, motor_long):
    es, est, dt, _, raw = motor_long
    ev = RawEvaluator(es, est, backend)
    fresh, fresh_flags = ev(dt, raw)
    n = raw["U"].shape[0]
    given = {o: np.full(n, np.nan) for o in es.names} | {a: np.ones(n, bool) for a in es.alarms}
    out, flags = ev(dt, raw, out=given)
    for name in es.names:
        assert out[name] is given[name]
        np.testing.assert_array_equal(out[name], fresh[name])
    for a in es.alarms:
        np.testing.assert_array_equal(flags[a], fresh_flags[a])


@needs_gcc
def test_fused_c_is_the_previous_c_state_machine(motor_long):
    es, est, dt, _, raw = motor_long
    n = raw["U"].shape[0]
    out, flags = RawEvaluator(es, est, "c")(dt, raw)
    old = _build_run_kernel(es, est)
    prev = {o: np.empty(n) for o in es.names}
    prev_flags = {a: np.empty(n, np.uint8) for a in es.alarms}
    ys = [np.ascontiguousarray(raw[s], dtype=float) for s in es.signals]
    assert old(n, *[y.ctypes.data for y in ys], dt, *[prev[o].ctypes.data for o in es.names],
               *[prev_flags[a].ctypes.data for a in es.alarms]) == 0
    for name in es.names:
        close(out[name], prev[name])
    ref = {k: v for k, v in prev.items()}
    same_flags(flags, {a: v.astype(bool) for a, v in prev_flags.items()}, es, ref)


@pytest.mark.parametrize("backend", BACKENDS)
def test_scara_across_chunks(backend, scara, monkeypatch):
    es, est, dt, t, raw = scara
    monkeypatch.setattr(raw_module, "_BLOCK", 400)  # chunks of 400 samples (25 rows)
    ref = startup_reference(es, t, raw, est)
    out, flags = RawEvaluator(es, est, backend)(dt, raw)
    for name in es.names:
        close(out[name], ref[name])
    same_flags(flags, reference_alarms(es, ref), es, ref)
    raised = [a for a in es.alarms if flags[a][t > 1.0].all()]
    assert "ARR2" in raised and not any(flags[a][t < 0.8].any() for a in es.alarms)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("signal", "k", "value"),
                         [("i", 40000, np.nan), ("omega", 0, np.inf), ("U", 70000, -np.inf)])
def test_non_finite_sample_is_named(backend, motor_long, signal, k, value):
    es, est, dt, _, raw = motor_long
    bad = dict(raw)
    bad[signal] = raw[signal].copy()
    bad[signal][k] = value
    bad["i"] = bad["i"].copy()
    bad["i"][k + 1 :] = np.nan  # a later bad sample of another signal is not the first
    with pytest.raises(DataError, match=rf"signal '{signal}' is not finite .* at sample {k}$"):
        RawEvaluator(es, est, backend)(dt, bad)


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_finite_unfiltered_signal_is_named(backend):
    x, dx, e = sp.symbols("x dx e")
    es = ExpressionSet("u", {"r": dx + x, "a": e + 0 * x}, {"x": [x, dx], "e": [e]},
                       unfiltered=("e",))
    n = 3000
    raw = {"x": np.sin(np.arange(n) * 1e-2), "e": np.linspace(0.0, 1.0, n)}
    out, _ = RawEvaluator(es, StateVariableFilter(0.05, 2), backend)(1e-3, raw)
    np.testing.assert_array_equal(out["a"], raw["e"])  # passed by the filter as it is
    raw["e"][1234] = np.nan
    with pytest.raises(DataError, match=r"signal 'e' is not finite .* at sample 1234"):
        RawEvaluator(es, StateVariableFilter(0.05, 2), backend)(1e-3, raw)


@pytest.mark.parametrize(("a", "order"), [(1e-3, 3), (0.1, 2), (3.0, 4), (700.0, 2)])
def test_block_matrices_are_the_recursion(a, order):
    """Rows of the matrix form against the recursion of StateVariableFilter.states."""
    filt = StateVariableFilter(1.0, order)
    L, rows = 16, 5
    rng = np.random.default_rng(7)
    y = rng.normal(size=L * rows + 1)
    t = np.arange(y.shape[0]) * a
    ref = filt.derivatives(t, y, order - 1)
    W, E, M = svf_block_matrices(filt, a, L, order)
    x = filt.states(t, y)
    for b in range(rows):
        s0 = b * L
        v = np.concatenate([y[s0 : s0 + L + 1], x[:, s0]])
        for k in range(order):
            scale = max(1.0, float(np.max(np.abs(ref[k]))))
            np.testing.assert_allclose(v @ W[k], ref[k][s0 + 1 : s0 + L + 1], rtol=1e-12,
                                       atol=1e-12 * scale)
        np.testing.assert_allclose(y[s0 : s0 + L + 1] @ E + M @ x[:, s0], x[:, s0 + L],
                                   rtol=1e-12, atol=1e-12 * max(1.0, np.max(np.abs(x))))


@needs_gcc
@pytest.mark.parametrize("variant", ["alarms", "plain", "unfiltered"])
def test_fused_source_is_strict_c99(variant, tmp_path):
    x, dx, e = sp.symbols("x dx e")
    if variant == "alarms":
        es = ExpressionSet("al", {"r": dx - x, "lo": -1 - abs(x), "hi": 1 + abs(x)},
                           {"x": [x, dx]}, alarms={"A": ("r", "lo", "hi")},
                           startup={"hi": ("r", "hi", 1)})
    elif variant == "plain":
        es = ExpressionSet("pl", {"y": sp.sin(x) * dx}, {"x": [x, dx]})
    else:
        es = ExpressionSet("un", {"y": dx * e}, {"x": [x, dx], "e": [e]}, unfiltered=("e",))
    src = tmp_path / "k.c"
    src.write_text(generate_fused_c(es, StateVariableFilter(0.02, 3)))
    res = subprocess.run(["gcc", *STRICT, "-O2", "-c", "-o", str(tmp_path / "k.o"), str(src)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("backend", BACKENDS)
def test_short_records_across_tiles_and_rows(backend):
    x, dx, ddx = sp.symbols("x dx ddx")
    es = ExpressionSet("s3", {"r": ddx + dx + x}, {"x": [x, dx, ddx]})
    filt = StateVariableFilter(0.05, 3)
    ev = compile_raw(es, filt, backend=backend)
    for n in (1, 2, 17, FUSED_TILE, FUSED_TILE + 1, 3 * FUSED_TILE + 5):
        t = np.arange(n) * 1e-3
        y = np.sin(7 * t) + 0.3 * t
        out, _ = ev(1e-3, {"x": y})
        if n == 1:
            assert out["r"][0] == y[0]
        else:
            d = filt.derivatives(t, y, 2)
            close(out["r"], d[0] + d[1] + d[2])
