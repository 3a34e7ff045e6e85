"""The numpy backend's linear layer and threads: sums of scaled terms as matrix products,
samples split over threads, and the finiteness check that rides on the outputs."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
import sympy as sp

from codegen import available_backends, compile_expressions
from codegen.errors import CodegenError, DataError
from codegen.numeric import THREADS_ENV, default_threads

x, y, z, w, k = sp.symbols("x y z w k")
# Two groups sharing terms (r1, r2, c1, c2 through y and exp(x*y); a alone), a coefficient
# that is a per-call parameter, products and functions as terms, a CSE'd term in two
# outputs, constants, and a one-term output left to the ufunc chain.
EXPRS = {
    "r1": 2 * x - 3 * y + 0.5 * z * x + k * w - 1,
    "r2": -y + 4 * sp.sin(w),
    "c1": 2 * sp.exp(x * y) + z,
    "c2": -sp.exp(x * y) + 3 * w + y,
    "a": 0.1 * sp.Abs(x) + 0.2 * sp.Abs(y) + 3,
    "single": 5 * x,
}
LONG = 1_200_000  # over 4 parallel chunks per thread for two threads


def by_hand(d, kv):
    X, Y, Z, W = d["x"], d["y"], d["z"], d["w"]
    return {
        "r1": 2 * X - 3 * Y + 0.5 * Z * X + kv * W - 1,
        "r2": -Y + 4 * np.sin(W),
        "c1": 2 * np.exp(X * Y) + Z,
        "c2": -np.exp(X * Y) + 3 * W + Y,
        "a": 0.1 * np.abs(X) + 0.2 * np.abs(Y) + 3,
        "single": 5 * X,
    }


def data(n, seed=0):
    rng = np.random.default_rng(seed)
    return {s: rng.uniform(-1.5, 1.5, n) for s in "xyzw"}


def compile_set(**options):
    return compile_expressions(EXPRS, [x, y, z, w], free_params=[k], **options)


def test_sums_of_terms_become_matrix_products():
    src = compile_set().source
    assert src.count(" = np.array([[") == 2  # coefficients of {r1, r2, c1, c2} and of {a}
    assert any(  # the one-term output stays a ufunc
        line.strip().startswith("np.multiply(") and line.strip().endswith(", 5.0, out=o5)")
        for line in src.splitlines()
    )


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("n", [1, 9000, LONG])
def test_linear_layer_matches_hand_written_numpy(threads, n):
    d = data(n)
    ev = compile_set(threads=threads)
    ref = by_hand(d, 0.7)
    fresh = ev(d, params={"k": 0.7})
    out = {name: np.empty(n) for name in EXPRS}
    reused = ev(d, params={"k": 0.7}, out=out)
    for name in EXPRS:
        np.testing.assert_allclose(fresh[name], ref[name], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(reused[name], ref[name], rtol=1e-13, atol=1e-13)
        assert reused[name] is out[name]
        assert fresh[name].flags.writeable and fresh[name].shape == (n,)


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "lambdify"])
def test_threads_do_not_change_a_single_bit(backend):
    d = data(LONG, seed=3)
    one = compile_set(backend=backend, threads=1)(d, params={"k": -2.0})
    two = compile_set(backend=backend, threads=2)(d, params={"k": -2.0})
    for name in EXPRS:
        np.testing.assert_array_equal(one[name], two[name])


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "lambdify"])
def test_a_bad_sample_in_the_second_thread_is_named(backend):
    d = data(LONG)
    d["y"][1_000_003] = np.nan
    with pytest.raises(DataError, match=r"'y'.*sample 1000003"):
        compile_set(backend=backend, threads=2)(d, params={"k": 1.0})
    got = compile_set(backend=backend, threads=2, nan_policy="propagate")(d, params={"k": 1.0})
    for name in EXPRS:
        assert np.isnan(got[name][1_000_003])
        assert np.isfinite(np.delete(got[name], 1_000_003)).all()


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_an_input_only_seen_through_a_bounded_function_is_still_checked(value):
    # exp(-inf) = 0: the output stays finite, so only the input's own sum can catch it.
    ev = compile_expressions({"r": 2 * y + 3 * z + sp.exp(-x)}, [x, y, z])
    d = data(20000)
    d["x"][12345] = value
    with pytest.raises(DataError, match=r"'x'.*sample 12345"):
        ev(d)


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_an_input_checked_through_an_output_is_caught(value):
    # y enters r1 with coefficient -3 and a with 0.2|y|: those outputs are the witnesses.
    d = data(20000)
    d["y"][777] = value
    with pytest.raises(DataError, match=r"'y'.*sample 777"):
        compile_set()(d, params={"k": 1.0})


def test_thread_count_setting(monkeypatch):
    monkeypatch.setenv(THREADS_ENV, "3")
    assert default_threads() == 3
    assert compile_set().threads == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(THREADS_ENV, bad)
        with pytest.raises(CodegenError, match=THREADS_ENV):
            default_threads()
    monkeypatch.delenv(THREADS_ENV)
    assert 1 <= default_threads() <= 8
    with pytest.raises(CodegenError, match="threads"):
        compile_set(threads=0)


def _evaluate_in_child(n):
    ev = compile_set(threads=2)
    return float(ev(data(n), params={"k": 1.0})["r1"].sum())


def test_a_forked_worker_gets_its_own_thread_pool():
    # The parent's pool exists; a forked child inherits it without its threads.
    d = data(LONG)
    parent = float(compile_set(threads=2)(d, params={"k": 1.0})["r1"].sum())
    ctx = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        child = pool.submit(_evaluate_in_child, LONG).result(timeout=120)
    assert child == parent


def test_default_threads_leave_busy_cpus_alone(monkeypatch):
    # a second thread was measured ~20 % slower than one where the CPUs were busy
    import os

    monkeypatch.delenv(THREADS_ENV, raising=False)
    cpus = min(8, len(os.sched_getaffinity(0)))
    monkeypatch.setattr(os, "getloadavg", lambda: (64.0, 64.0, 64.0))
    assert default_threads() == 1
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert default_threads() == cpus
    # one busy CPU left to others of two: the caller's own thread and the free one
    monkeypatch.setattr(os, "getloadavg", lambda: (cpus - 1.0, 0.0, 0.0))
    assert default_threads() == min(cpus, 2)
