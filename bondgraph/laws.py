"""Constitutive laws as sympy expressions: real derivatives, and inversion of monotone laws.

A law is written one way (an R's effort as a function of its flow, a valve's flow as a
function of its pressure drop) and used the way the causality needs.  :func:`invert_law`
turns ``y = law(x)`` into ``x = g(y)``: sympy's unique solution when it holds on both sides
of 0, else the strictly monotone layers of the law peeled one by one (sums, products,
signed powers ``sign(u) |u|**p``, constant powers on their positive range, exp/log/sinh/
tanh/atan/erf and their inverses), and the result checked at sample points by a round
trip.  :func:`diff_real` differentiates with every symbol and signal taken as real.

Examples
--------
>>> import sympy as sp
>>> x, Cd = sp.symbols("x Cd")
>>> invert_law(Cd * sp.sign(x) * sp.sqrt(sp.Abs(x)), x, "R 'V'", "effort", {Cd: 8e-4})
x**2*sign(x)/Cd**2
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from bondgraph.errors import DerivationError
from bondgraph.uncertainty import Uncertain

__all__ = ["diff_real", "invert_law", "round_trip"]


#: The time of the signals (``bondgraph.elements.t``, which imports this module).
_T = sp.Symbol("t", real=True)

# functions whose derivative sympy writes with re/im unless the argument is real
_NOT_ANALYTIC = (sp.Abs, sp.sign, sp.Heaviside, sp.Min, sp.Max, sp.re, sp.im, sp.arg)


def diff_real(expr: sp.Expr, var: sp.Expr) -> sp.Expr:
    """``d expr / d var`` with every symbol and signal taken as real, as the physical
    quantities they stand for are.

    sympy differentiates ``Abs(y(t))`` of a signal of unknown realness with ``re`` and
    ``im``; taken as real it is ``sign(y) y'``.  ``sign`` and ``Heaviside`` differentiate
    to 0 (away from their jump, where the derivative exists).  ``var`` may be a symbol,
    the time ``t``, a signal ``y(t)`` or a derivative ``y'(t)`` (the other signals and
    derivatives then held fixed).  Expressions without such functions are differentiated
    as they are.

    Parameters
    ----------
    expr : sympy.Expr
    var : sympy.Expr

    Returns
    -------
    sympy.Expr

    Examples
    --------
    >>> from bondgraph.elements import signal, t
    >>> y = signal("y")
    >>> diff_real(sp.Symbol("c") * y * sp.Abs(y), t)
    2*c*Abs(y(t))*Derivative(y(t), t)
    >>> diff_real(sp.sign(y) * sp.sqrt(sp.Abs(y)), t)
    Derivative(y(t), t)/(2*sqrt(Abs(y(t))))
    >>> diff_real(sp.sign(y) * sp.sqrt(sp.Abs(y)), y)
    1/(2*sqrt(Abs(y(t))))
    """
    if not expr.has(*_NOT_ANALYTIC):
        if var == _T:
            fast = _diff_signals_in_time(expr)
            if fast is not None:
                return fast
        return sp.diff(expr, var)
    rep: dict = {}
    if isinstance(var, sp.Derivative | sp.core.function.AppliedUndef):
        # signals and their derivatives as independent real unknowns
        for der in sorted(expr.atoms(sp.Derivative), key=sp.default_sort_key):
            rep[der] = sp.Dummy("d", real=True)
        for f in expr.atoms(sp.core.function.AppliedUndef):
            rep[f] = sp.Dummy(f.func.__name__, real=True)
        rep.setdefault(var, sp.Dummy("v", real=True))
    else:  # through time: real signals, differentiable in t
        for f in expr.atoms(sp.core.function.AppliedUndef):
            rep[f] = sp.Function(f.func.__name__, real=True)(*f.args)
    for sym in {*expr.xreplace(rep).free_symbols, *var.xreplace(rep).free_symbols}:
        if sym.is_real is None:
            rep[sym] = sp.Dummy(sym.name, real=True)
    body = expr.xreplace(rep)
    d = sp.diff(body, var.xreplace(rep))
    d = d.replace(sp.DiracDelta, lambda *args: sp.S.Zero).replace(
        lambda e: isinstance(e, sp.Derivative) and e.expr.func in (sp.sign, sp.Heaviside),
        lambda e: sp.S.Zero,
    )
    # sign(-u) = -sign(u); u sign(u) = |u| everywhere; sign(u)**2 = 1 but at u = 0, where
    # such a derivative (of a signed power) is singular or 0 with either form
    d = d.replace(
        lambda e: e.func is sp.sign and e.args[0].could_extract_minus_sign(),
        lambda e: -sp.sign(-e.args[0]),
    )
    for sg in d.atoms(sp.sign):
        d = d.subs(sg.args[0] * sg, sp.Abs(sg.args[0])).subs(sg**2, 1)
    return d.xreplace({v: k for k, v in rep.items()})


def _diff_signals_in_time(expr: sp.Expr) -> sp.Expr | None:
    """``sympy.diff(expr, t)`` for a sum of time-free coefficients times one signal each.

    A signal ``y(t)`` (or its k-th derivative) times factors free of t differentiates to
    the factors times ``Derivative(y(t), (_T, k + 1))``: the same expression as sympy's
    product rule gives, without its general machinery (the storage laws of linear
    elements, differentiated once per element).  None for any other form.
    """
    out = []
    for term in sp.Add.make_args(expr):
        coeff, signal = [], None
        for f in sp.Mul.make_args(term):
            if _T not in f.free_symbols:
                coeff.append(f)
            elif signal is None and _is_signal(f):
                signal = f
            else:
                return None
        if signal is None:
            continue
        if isinstance(signal, sp.Derivative):
            ((_, k),) = signal.variable_count
            d = sp.Derivative(signal.expr, (_T, k + 1))
        else:
            d = sp.Derivative(signal, _T)
        out.append(sp.Mul(*coeff, d))
    return sp.Add(*out)


def _is_signal(f: sp.Expr) -> bool:
    """``y(t)`` or a derivative of it by t alone."""
    if isinstance(f, sp.Derivative):
        return (
            isinstance(f.expr, sp.core.function.AppliedUndef)
            and f.expr.args == (_T,)
            and len(f.variable_count) == 1
            and f.variable_count[0][0] == _T
        )
    return isinstance(f, sp.core.function.AppliedUndef) and f.args == (_T,)


def _odd_power(factors: list[sp.Expr], x: sp.Symbol) -> tuple[sp.Expr, sp.Expr] | None:
    """``(u, p)`` when the product of ``factors`` is ``sign(u) |u|**p`` with ``p > 0``.

    The factors are ``sign(u)**k``, ``Abs(u)**k`` and ``u**k`` (integer k) of one
    expression ``u`` of ``x``: ``c sign(u) |u|**p`` and ``c u |u|**(p - 1)`` are the signed
    powers of valves and quadratic drag, odd and strictly increasing in ``u``.
    """
    u, s, a = None, 0, sp.Integer(0)
    for f in factors:
        base, k = (f.base, f.exp) if f.is_Pow else (f, sp.Integer(1))
        if not k.is_number or not k.is_real:
            return None
        kind = {sp.sign: "sign", sp.Abs: "abs"}.get(base.func, "plain")
        inner = base.args[0] if kind != "plain" else base
        if u is None:
            u = inner
        elif inner != u:
            return None
        if kind == "abs":
            a += k
        elif k.is_integer:  # sign(u)**k, and u**k = sign(u)**k |u|**k
            s += int(k)
            a += k if kind == "plain" else 0
        else:
            return None
    if u is None or not u.has(x) or s % 2 != 1 or not a.is_positive:
        return None
    return u, a


def _signed_power(y: sp.Expr, p: sp.Expr) -> sp.Expr:
    """``sign(y) |y|**p``, the real odd power (the inverse of a signed power is one).

    Integer powers are written without ``Abs``: ``y**3``, ``sign(y) * y**2``.
    """
    if p == 1:
        return y
    if p.is_integer:
        return y**p if p.is_odd else sp.sign(y) * y**p
    return sp.sign(y) * sp.Abs(y) ** p


def _scaled_signed_power(y: sp.Expr, c: sp.Expr, p: sp.Expr, positive) -> sp.Expr:
    """``sign(y/c) |y/c|**p``, with a constant ``c`` of known sign taken out of it:
    ``sign(y) |y|**p / c**p`` for ``c > 0``, so that the parameters stay outside the
    signed power (the form a threshold's monotonicity analysis reads)."""
    for sign_c, mag in ((1, c), (-1, -c)):
        if positive(mag):
            rep = {s: sp.Dummy(s.name, positive=True) for s in mag.free_symbols}
            scale = (mag.xreplace(rep) ** p).xreplace({v: k for k, v in rep.items()})
            return sign_c * _signed_power(y, p) / scale
    return _signed_power(y / c, p)


# strictly monotone functions and their inverses (on the function's range)
_INVERSES = {
    sp.exp: sp.log,
    sp.log: sp.exp,
    sp.sinh: sp.asinh,
    sp.asinh: sp.sinh,
    sp.tanh: sp.atanh,
    sp.atanh: sp.tanh,
    sp.atan: sp.tan,
    sp.erf: sp.erfinv,
}


def _peel(expr: sp.Expr, x: sp.Symbol, y: sp.Expr, positive) -> sp.Expr | None:
    """The ``x`` with ``expr(x) = y``, peeling strictly monotone layers; None if unknown.

    Handles sums and products with terms free of ``x``, odd integer powers, signed powers
    (:func:`_odd_power`), other constant powers (on their positive range), constant bases
    raised to ``x``, and the monotone functions of ``_INVERSES``: compositions of these,
    with ``x`` reached along one path.  ``positive(c)`` says whether a constant is known
    to be positive.
    """
    if expr == x:
        return y
    if not expr.has(x):
        return None
    if expr.is_Add:
        dep = [a for a in expr.args if a.has(x)]
        return _peel(dep[0], x, y - (expr - dep[0]), positive) if len(dep) == 1 else None
    if expr.is_Mul:
        dep = [a for a in expr.args if a.has(x)]
        const = sp.Mul(*[a for a in expr.args if not a.has(x)])
        if len(dep) == 1:
            if dep[0].is_Pow or dep[0].func is sp.Abs or dep[0].func is sp.sign:
                odd = _odd_power(dep, x)
                if odd is not None:
                    inner = _scaled_signed_power(y, const, 1 / odd[1], positive)
                    return _peel(odd[0], x, inner, positive)
            return _peel(dep[0], x, y / const, positive)
        odd = _odd_power(dep, x)
        if odd is None:
            return None
        return _peel(odd[0], x, _scaled_signed_power(y, const, 1 / odd[1], positive), positive)
    if expr.is_Pow:
        base, k = expr.args
        if k.has(x):
            if not base.is_positive:
                return None
            return _peel(k, x, sp.log(y) / sp.log(base), positive)
        if not k.is_number or not k.is_real or k == 0:
            return None
        odd = _odd_power([expr], x)
        if odd is not None:
            return _peel(odd[0], x, _signed_power(y, 1 / odd[1]), positive)
        if k.is_integer:  # an even power: two branches
            return None
        return _peel(base, x, y ** (1 / k), positive)  # sqrt and kin: on the positive range
    inverse = _INVERSES.get(expr.func)
    if inverse is not None and len(expr.args) == 1:
        return _peel(expr.args[0], x, inverse(y), positive)
    return None


def _positivity(values: Mapping):
    """A predicate: is a constant expression positive when every parameter of ``values``
    whose whole range is positive is taken as positive?"""
    pos = set()
    for sym, v in values.items():
        lo = v.lower if isinstance(v, Uncertain) else v
        if isinstance(lo, int | float) and lo > 0:
            pos.add(sym)

    def positive(expr: sp.Expr) -> bool:
        if not expr.free_symbols <= pos:
            return False
        rep = {s: sp.Dummy(s.name, positive=True) for s in expr.free_symbols}
        return bool(expr.xreplace(rep).is_positive)

    return positive


def _sample_values(exprs: list[sp.Expr], x: sp.Symbol, values: Mapping) -> dict:
    """Numbers for every symbol and signal of ``exprs`` but ``x``: nominal values, else 0.7."""
    subs: dict = {}
    for e in exprs:
        for s in e.free_symbols - {x}:
            v = values.get(s)
            v = v.nominal if isinstance(v, Uncertain) else v
            try:
                subs[s] = sp.Float(float(v), 30)
            except (TypeError, ValueError):
                subs[s] = sp.Float(0.7, 30)
        for f in e.atoms(sp.core.function.AppliedUndef):
            subs[f] = sp.Float(0.7, 30)
    return subs


_SAMPLES = (-23.0, -1.7, -0.31, -0.013, 0.013, 0.31, 1.7, 23.0)


def _number(expr: sp.Expr, subs: dict) -> sp.Float | None:
    """``expr`` at ``subs`` to 30 digits, or None where it is not a finite real."""
    try:
        v = sp.sympify(expr).xreplace(subs).evalf(30)
    except (TypeError, ValueError, ZeroDivisionError, ArithmeticError):
        return None
    return v if v.is_real and v.is_finite else None


def round_trip(forward, inverse, x, y, values, tol: float = 1e-9):
    """``(checked, failure)``: points where ``inverse(forward(x)) = x`` was checked, and the
    first point where it fails as ``(x, forward(x), inverse(forward(x)))`` (or None).

    Points where ``forward`` is undefined, or so flat that its inverse is ill-conditioned
    (a saturated tanh), are skipped.

    Examples
    --------
    >>> x, y = sp.symbols("x y")
    >>> round_trip(x**3, sp.sign(y) * sp.Abs(y) ** sp.Rational(1, 3), x, y, {})
    (8, None)
    >>> round_trip(x**2, sp.sqrt(y), x, y, {})[1]   # wrong for x < 0
    (-23.0, 529.000000000000000000000000000, 23.0000000000000000000000000000)
    """
    subs = _sample_values([forward, inverse], x, values)
    subs.pop(y, None)
    checked = 0
    for x0 in _SAMPLES:
        xs = sp.Float(x0, 30)
        fx = _number(forward, {**subs, x: xs})
        if fx is None or fx == 0:
            continue
        h = sp.Float(1e-12, 30) * abs(xs)
        f1, f2 = _number(forward, {**subs, x: xs + h}), _number(forward, {**subs, x: xs - h})
        if f1 is None or f2 is None or abs((f1 - f2) / (2 * h) * xs / fx) < 1e-6:
            continue
        back = _number(inverse, {**subs, y: fx})
        checked += 1
        if back is None or abs(back - xs) > tol * abs(xs):
            return checked, (x0, fx, back)
    return checked, None


def invert_law(law: sp.Expr, var: sp.Symbol, owner: str, what: str, values: Mapping) -> sp.Expr:
    """The inverse ``g`` of a law ``y = law(var)``, as an expression in ``var`` standing for y.

    sympy's unique solution is kept when it holds at sample points on both sides of 0;
    otherwise (no solution, several, or one valid on half the domain, as sympy's
    ``Cd*sqrt(y)`` for ``sign(x) x**2 / Cd**2``) the monotone layers are peeled
    (:func:`_peel`) and the result checked the same way.

    Parameters
    ----------
    law : sympy.Expr
        ``y`` as a function of ``var``.
    var : sympy.Symbol
    owner, what : str
        The element (``"R 'V2'"``) and the variable (``"effort"``) for the error message.
    values : Mapping
        Parameter values (numbers or :class:`~bondgraph.uncertainty.Uncertain`): which
        constants are positive, and the sample points of the check.

    Raises
    ------
    DerivationError
        No inverse found that passes the round trip; the message names ``owner``.

    Examples
    --------
    >>> x, c = sp.symbols("x c")
    >>> invert_law(sp.exp(c * x), x, "R 'Rd'", "flow", {c: 2.0})
    log(x)/c
    """
    y = sp.Dummy("y")
    reason = ""
    try:
        sols = sp.solve(sp.Eq(law, y), var, dict=False)
    except (NotImplementedError, ValueError, TypeError) as exc:
        # sympy.solve signals a law it cannot invert with these (not a stub of ours)
        sols, reason = [], str(exc)
    if len(sols) == 1:
        _, bad = round_trip(law, sols[0], var, y, values)
        if bad is None:
            return sols[0].xreplace({y: var})
        reason = f"sympy's {sols[0].xreplace({y: var})} fails at {var} = {bad[0]:g}"
    elif sols:
        listed = str([s.xreplace({y: var}) for s in sols])
        reason = f"{len(sols)} solutions {listed if len(listed) < 200 else listed[:200] + '...'}"
    elif not reason:
        reason = "no solution"
    peeled = _peel(law, var, y, _positivity(values))
    if peeled is not None:
        _, bad = round_trip(law, peeled, var, y, values)
        if bad is None:
            return peeled.xreplace({y: var})
        reason += f"; {peeled.xreplace({y: var})} fails at {var} = {bad[0]:g}"
    raise DerivationError(
        f"cannot invert the law of {owner} for its {what}: {reason}; give the inverse "
        "law too (an R takes both effort_law= and flow_law=)"
    )
