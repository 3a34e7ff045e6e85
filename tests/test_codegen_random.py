"""Random expression sets: the generated numpy and C kernels against sympy.lambdify.

The sets mix what the numpy generator treats apart: sums of scaled terms (the linear layer,
grouped by shared terms), terms that are inputs, magnitudes, products, powers and functions,
coefficients that are per-call parameters, subexpressions shared by several outputs (CSE),
constants, and one-term outputs.  ``lambdify`` evaluates the same expressions on whole
arrays by a different route; both must agree to rounding.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codegen import available_backends, compile_expressions

INPUTS = sp.symbols("a b c d")
PARAMS = sp.symbols("p q")


@st.composite
def atoms(draw) -> sp.Expr:
    """An array term: an input, its magnitude, a product, a power or a function of one."""
    x, y = draw(st.sampled_from(INPUTS)), draw(st.sampled_from(INPUTS))
    kind = draw(st.sampled_from(["x", "abs", "prod", "pow", "sin", "exp", "sqrt", "absprod"]))
    return {
        "x": x,
        "abs": sp.Abs(x),
        "prod": x * y,
        "pow": x ** draw(st.integers(2, 3)),
        "sin": sp.sin(x + y),
        "exp": sp.exp(-(x**2)),
        "sqrt": sp.sqrt(x**2 + 1),
        "absprod": sp.Abs(x * y),
    }[kind]


coefficients = st.one_of(
    st.floats(-5, 5, allow_nan=False).filter(lambda v: abs(v) > 1e-3).map(sp.Float),
    st.sampled_from(PARAMS),
    st.sampled_from(PARAMS).map(lambda p: 2 * p + 1),
)


@st.composite
def expression_sets(draw) -> dict[str, sp.Expr]:
    shared = draw(atoms())  # appears in several outputs: CSE
    outputs = {}
    for k in range(draw(st.integers(1, 6))):
        n_terms = draw(st.integers(1, 5))
        terms = [draw(coefficients) * draw(atoms()) for _ in range(n_terms)]
        if draw(st.booleans()):
            terms.append(draw(coefficients) * shared)
        if draw(st.booleans()):
            terms.append(sp.Float(draw(st.floats(-3, 3, allow_nan=False))))
        outputs[f"y{k}"] = sp.Add(*terms)
    return outputs


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(exprs=expression_sets(), n=st.sampled_from([1, 5, 9000]), seed=st.integers(0, 99))
def test_generated_kernels_agree_with_lambdify(exprs, n, seed):
    rng = np.random.default_rng(seed)
    data = {str(s): rng.uniform(-2, 2, n) for s in INPUTS}
    pvals = {"p": float(rng.uniform(-2, 2)), "q": float(rng.uniform(-2, 2))}
    ref = compile_expressions(exprs, INPUTS, free_params=PARAMS, backend="lambdify")(
        data, params=pvals
    )
    # The size of the largest term bounds the rounding of a sum that cancels.
    scale = 1 + sum(
        float(np.max(np.abs(sp.lambdify([*INPUTS, *PARAMS], t, "numpy")(
            *data.values(), *pvals.values()))))
        for e in exprs.values() for t in sp.Add.make_args(e)
    )
    for backend in [b for b in available_backends() if b != "lambdify"]:
        ev = compile_expressions(
            exprs, INPUTS, free_params=PARAMS, backend=backend, chunk_size=4096, threads=1
        )
        fresh = ev(data, params=pvals)
        out = {k: np.empty(n) for k in exprs}
        reused = ev(data, params=pvals, out=out)
        for name in exprs:
            np.testing.assert_allclose(fresh[name], ref[name], rtol=1e-12, atol=1e-13 * scale)
            np.testing.assert_array_equal(reused[name], fresh[name])
