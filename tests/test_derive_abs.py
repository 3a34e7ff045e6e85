"""``abs_of`` and ``abs_xreplace`` give sympy's own ``Abs`` and ``xreplace`` (issue 13).

The derivation's ``|e|`` of the sensor terms takes sympy's ``Abs`` steps but answers the sign
queries of a sum by sample points (``bondgraph.symbols.abs_of``).  The reference is sympy's
``Abs`` itself, compared as text (``sympy.srepr``) and type: on every ``|e|`` that the
derivations of two reference models ask for (the SCARA's coupled arm ARRs among them),
and on random sums and products of the kinds a residual holds (real signals, positive and
unknown-sign parameters, sin, cos, sign, |.|, integer and half powers).
"""

from __future__ import annotations

import random
import warnings

import pytest
import sympy as sp
from derivation_reference import MODELS
from sympy.core.cache import clear_cache

import bondgraph.symbols as symbols_module
from bondgraph.elements import signal, t
from bondgraph.symbols import abs_of, abs_xreplace, memo


def _same(a: sp.Expr, b: sp.Expr) -> bool:
    return sp.srepr(a) == sp.srepr(b) and type(a) is type(b)


@pytest.mark.parametrize("name", ["scara_paper", "box_two_tanks_sensors"])
def test_every_abs_of_a_derivation_is_sympys(monkeypatch, name):
    inner = symbols_module.abs_of
    seen, wrong = [], []

    def checked(e):
        out = inner(e)
        seen.append(e)
        if not _same(out, sp.Abs(sp.sympify(e))):
            wrong.append(e)
        return out

    monkeypatch.setattr(symbols_module, "abs_of", checked)  # the recursion's calls too
    clear_cache()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        MODELS[name]().arrs()
    assert len(seen) > 10 and wrong == []


_REAL = sp.symbols("x y", real=True)
_POSITIVE = sp.symbols("R C", positive=True)
_PLAIN = sp.symbols("m k")
_SIGNALS = (signal("i"), signal("w"), sp.Derivative(signal("i"), t))


def _random_expr(rng: random.Random, depth: int) -> sp.Expr:
    leaves = (*_REAL, *_POSITIVE, *_PLAIN, *_SIGNALS)
    if depth == 0 or rng.random() < 0.25:
        leaf = rng.choice(leaves)
        return sp.Rational(rng.randint(-5, 5) or 1, rng.randint(1, 4)) * leaf
    kind = rng.choice(["add", "add", "mul", "pow", "fun"])
    if kind == "add":
        return sp.Add(*[_random_expr(rng, depth - 1) for _ in range(rng.randint(2, 4))])
    if kind == "mul":
        return sp.Mul(*[_random_expr(rng, depth - 1) for _ in range(rng.randint(2, 3))])
    if kind == "pow":
        exp = rng.choice([-2, -1, 2, 3, sp.Rational(1, 2)])
        return _random_expr(rng, depth - 1) ** exp
    fun = rng.choice([sp.sin, sp.cos, sp.sign, sp.Abs])
    return fun(_random_expr(rng, depth - 1))


def test_abs_of_random_expressions_is_sympys():
    rng = random.Random(13)
    fast = 0
    for _ in range(100):
        e = _random_expr(rng, 3)
        clear_cache()
        ref = sp.Abs(e)
        clear_cache()
        got = abs_of(e)
        assert _same(got, ref), e
        fast += isinstance(got, sp.Abs) and isinstance(e, sp.Add)
    assert fast > 10  # the sampled path, not only sympy's, was taken


def test_abs_xreplace_random_expressions_is_sympys():
    rng = random.Random(14)
    dummies = {s: sp.Dummy(s.name, positive=True) for s in _PLAIN}
    back = {d: s for s, d in dummies.items()}
    for _ in range(60):
        e = sp.Abs(_random_expr(rng, 3).xreplace(dummies))
        clear_cache()
        ref = e.xreplace(back)
        clear_cache()
        assert _same(abs_xreplace(e, back), ref), e


def test_a_sum_of_known_sign_is_left_to_sympy():
    x, R = sp.Symbol("x", real=True), sp.Symbol("R", positive=True)
    assert abs_of(-(R * x**2 + R)) == R * x**2 + R  # positive everywhere: no |.|
    assert abs_of(x - 1) == sp.Abs(x - 1)  # both signs: sympy's unevaluated Abs
    zero = sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1  # samples all ~0: sympy's own answer
    assert _same(abs_of(zero), sp.Abs(zero))


def test_memo_drops_the_oldest_and_empties_on_clear_cache(monkeypatch):
    monkeypatch.setattr(symbols_module, "MEMO_SIZE", 2)
    calls = []
    square = memo(lambda v: calls.append(v) or v * v)
    assert [square(k) for k in (1, 2, 1, 3, 1)] == [1, 4, 1, 9, 1]
    assert calls == [1, 2, 3, 1]  # 1 was the oldest when 3 came: dropped, computed again
    assert square.cache_info().currsize == 2
    clear_cache()
    assert square.cache_info().currsize == 0


def test_time_derivative_of_linear_storage_laws_is_sympys():
    """``diff_real(e, t)``'s shortcut for coefficients times signals is sympy's ``diff``."""
    from bondgraph.laws import _diff_signals_in_time, diff_real

    L, k = sp.symbols("L k")
    i, w = signal("i"), signal("w")
    cases = [
        L * i,
        -2 * L * k * i,
        L / k * sp.Derivative(i, t),
        L * i + k * w - 3 * sp.Derivative(w, (t, 2)),
        L * i + 5,
        sp.Integer(3),
    ]
    for e in cases:
        assert _diff_signals_in_time(e) is not None
        clear_cache()
        ref = sp.diff(e, t)
        clear_cache()
        assert sp.srepr(diff_real(e, t)) == sp.srepr(ref), e
    assert diff_real(L * i, t) == L * sp.Derivative(i, t)  # by hand
    assert _diff_signals_in_time(i * w) is None  # a product of signals: sympy's diff
    assert _diff_signals_in_time(sp.sin(i)) is None
