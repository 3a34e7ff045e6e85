"""The numeric evaluators: backends against hand-written numpy, input checks, NaN policy,
free parameters, and the ExpressionSet description."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from codegen import ExpressionSet, available_backends, compile_expressions, compile_scalar
from codegen.errors import CodegenError, DataError, ExpressionError

x, y, z, k = sp.symbols("x y z k")
EXPRS = {
    "lin": 3.0 * x - 0.5 * y + z - 2.0,
    "abs": 0.5 * sp.Abs(x) + 0.25 * sp.Abs(y * z) + 1.0,
    "nl": sp.sin(x) ** 2 / (y**2 + 1) - sp.sqrt(z**2 + 2) * x**3 + sp.exp(-(x**2)) / z,
    "mx": sp.Max(x, y, 0.3) - sp.Min(x, z),
    "const": sp.Float(4.0),
    "same": y,
}


def by_hand(d):
    X, Y, Z = d["x"], d["y"], d["z"]
    return {
        "lin": 3.0 * X - 0.5 * Y + Z - 2.0,
        "abs": 0.5 * np.abs(X) + 0.25 * np.abs(Y * Z) + 1.0,
        "nl": np.sin(X) ** 2 / (Y**2 + 1) - np.sqrt(Z**2 + 2) * X**3 + np.exp(-(X**2)) / Z,
        "mx": np.maximum(np.maximum(X, Y), 0.3) - np.minimum(X, Z),
        "const": np.full(X.shape, 4.0),
        "same": Y,
    }


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("n", [1, 7, 40000])  # 40000: several chunks and a partial one
def test_backends_match_hand_written_numpy(backend, n):
    rng = np.random.default_rng(n)
    d = {s: rng.uniform(0.5, 2.0, n) * rng.choice([-1, 1], n) for s in "xyz"}
    ev = compile_expressions(EXPRS, [x, y, z], backend=backend, chunk_size=4096)
    got = ev(d)
    ref = by_hand(d)
    for name in EXPRS:
        np.testing.assert_allclose(got[name], ref[name], rtol=1e-13, atol=1e-13)
        assert got[name].dtype == np.float64 and got[name].shape == (n,)


@pytest.mark.parametrize("backend", available_backends())
def test_free_params_scalars_and_out(backend):
    ev = compile_expressions({"y": k * x + k**2, "w": x / k}, [x], free_params=[k],
                             backend=backend)
    got = ev({"x": np.array([1.0, 2.0])}, params={"k": 3.0})
    np.testing.assert_allclose(got["y"], [12.0, 15.0])
    np.testing.assert_allclose(got["w"], [1 / 3, 2 / 3])
    assert ev({"x": 2.0}, params={"k": 1.0})["y"].shape == ()
    out = {"y": np.empty(2), "w": np.empty(2)}
    res = ev({"x": np.array([1.0, 2.0])}, params={"k": 2.0}, out=out)
    assert res["y"] is out["y"]
    np.testing.assert_allclose(out["y"], [6.0, 8.0])
    with pytest.raises(DataError, match="parameter 'k' must be passed"):
        ev({"x": 1.0})
    with pytest.raises(DataError, match="output array 'y'"):
        ev({"x": np.ones(3)}, params={"k": 1.0}, out={"y": np.empty(2)})


@pytest.mark.parametrize("backend", available_backends())
def test_input_checks(backend):
    ev = compile_expressions({"s": x + y}, [x, y], backend=backend)
    with pytest.raises(DataError, match="signal 'y' is missing"):
        ev({"x": np.ones(3)})
    with pytest.raises(DataError, match="signal 'y' has 4 samples, expected 3"):
        ev({"x": np.ones(3), "y": np.ones(4)})
    bad = np.ones(100000)
    bad[70001] = np.inf
    yy = np.ones(100000)
    yy[80000] = np.nan
    with pytest.raises(DataError, match="signal 'x' is not finite \\(inf\\) at sample 70001"):
        ev({"x": bad, "y": yy})
    evp = compile_expressions({"s": x + y, "c": sp.Float(1.0)}, [x, y], backend=backend,
                              nan_policy="propagate")
    got = evp({"x": bad, "y": yy})
    assert np.isnan(got["s"][70001]) and np.isnan(got["s"][80000])
    assert np.isnan(got["c"][70001])  # marked even where the value does not depend on x
    assert np.isfinite(np.delete(got["s"], [70001, 80000])).all()


def test_compile_errors():
    with pytest.raises(ExpressionError, match="unknown symbol"):
        compile_expressions({"a": x + y}, [x])
    with pytest.raises(ExpressionError, match="not supported"):
        compile_expressions({"a": sp.gamma(x)}, [x])
    with pytest.raises(CodegenError, match="unknown backend"):
        compile_expressions({"a": x}, [x], backend="fortran")
    with pytest.raises(CodegenError, match="nan_policy"):
        compile_expressions({"a": x}, [x], nan_policy="ignore")  # type: ignore[arg-type]


def test_numpy_kernel_uses_cse_and_in_place_ops():
    ev = compile_expressions({"a": sp.Abs(x) + 1, "b": 2 * sp.Abs(x)}, [x])
    assert ev.source.count("np.absolute") == 1
    assert "out=" in ev.source


def test_compile_scalar():
    f = compile_scalar([x * y + 1, sp.sin(x)], [x, y])
    assert f(2.0, 3.0) == [7.0, pytest.approx(np.sin(2.0))]


def test_expression_set_validation():
    i, di = sp.symbols("i di")
    with pytest.raises(ExpressionError, match="unknown symbol"):
        ExpressionSet("s", {"r": i + k}, {"i": [i]})
    with pytest.raises(ExpressionError, match="listed for both"):
        ExpressionSet("s", {"r": i}, {"i": [i], "j": [i]})
    with pytest.raises(ExpressionError, match="identifier"):
        ExpressionSet("bad name", {"r": i}, {"i": [i]})
    es = ExpressionSet("s", {"r": k * di + i}, {"i": [i, di]}, {k: 2.0})
    assert es.signal_of(di) == ("i", 1) and es.max_order == 1
    assert "r = " in str(es) and es._repr_latex_().startswith("$\\displaystyle")
    np.testing.assert_allclose(es.evaluate({"i": np.ones(2), "di": np.ones(2)})["r"], 3.0)
    with pytest.raises(AttributeError):
        es.name = "other"  # type: ignore[misc]


def test_from_time_functions():
    t, La, Ra = sp.symbols("t La Ra")
    i, U = sp.Function("i")(t), sp.Function("U")(t)
    es = ExpressionSet.from_time_functions(
        "coil", {"r": U - La * i.diff(t) - Ra * i, "q": i.diff(t, 2)}, {La: 0.1, Ra: 2.0}
    )
    i0, i1, i2, u = sp.symbols("i i_d1 i_d2 U")
    assert es.signals == {"U": (u,), "i": (i0, i1, i2)}
    assert es.expressions["r"] == u - La * i1 - Ra * i0
    assert es.expressions["q"] == i2
