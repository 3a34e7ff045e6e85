"""The symbols the ARR, LFT and evaluation layers exchange, and what they mean.

An ARR is a sympy expression in signals, which are functions of time named after their
sensor or source (``i(t)``, ``Derivative(i(t), t)``), in parameters, symbols named after
their element (``Ra``), and in bound symbols: ``Delta_*`` for the deviation of an
uncertain parameter (:class:`ParameterBound`) and ``zeta_*`` for a sensor's error bound
(:class:`SensorBound`).  A bound symbol's meaning is data held by the :class:`BoundNamer`
that made it, never parsed back from its name, so that any sensor name works.  This module
is the lowest of the ARR layers: :mod:`bondgraph.relation`, :mod:`bondgraph.bounds`,
:mod:`bondgraph.arr`, :mod:`bondgraph.lft` and :mod:`bondgraph.evaluation` all read it.

Examples
--------
>>> from bondgraph.elements import signal
>>> sorted(signal_atoms(signal("i") + sp.Derivative(signal("i"), t)))
[('i', 0), ('i', 1)]
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from sympy.core.cache import CACHE
from sympy.simplify.simplify import signsimp

from bondgraph.elements import Sensor, t
from bondgraph.errors import BondGraphError
from bondgraph.graph import Graph
from bondgraph.uncertainty import Uncertain

__all__ = [
    "Abs",
    "BoundNamer",
    "Max",
    "Min",
    "ParameterBound",
    "SensorBound",
    "abs_of",
    "abs_xreplace",
    "fresh_namer",
    "frozen_abs",
    "graph_namer",
    "memo",
    "positive_abs",
    "positive_parameters",
    "real_diff",
    "real_gradient",
    "signal_atoms",
    "signal_symbol",
]


def signal_symbol(name: str, order: int = 0) -> sp.Symbol:
    """The plain symbol standing for signal ``name`` (or its ``order``-th derivative).

    Used when ARRs are compiled: ``i(t)`` becomes ``i`` and ``Derivative(i(t), t)``
    becomes ``i__d1``.

    Examples
    --------
    >>> signal_symbol("i", 1)
    i__d1
    """
    return sp.Symbol(name if order == 0 else f"{name}__d{order}")


def signal_atoms(expr: sp.Expr) -> dict[tuple[str, int], sp.Expr]:
    """Every signal and derivative of one in ``expr``: (name, order) -> atom."""
    out: dict[tuple[str, int], sp.Expr] = {}
    for d in expr.atoms(sp.Derivative):
        f = d.expr
        if isinstance(f, sp.core.function.AppliedUndef) and f.args == (t,):
            out[(f.func.__name__, int(d.derivative_count))] = d
    for f in expr.atoms(sp.core.function.AppliedUndef):
        if f.args == (t,):
            out[(f.func.__name__, 0)] = f
    return out


#: Most entries of one of the project's memos (:func:`memo`) before the oldest are dropped.
MEMO_SIZE = 1 << 16


def memo(func: Callable) -> Callable:
    """``func`` memoised in a dict of its own, emptied by sympy's ``clear_cache()``.

    The key is the arguments with their types (as ``functools.lru_cache(typed=True)``, so
    that sympy's ``Abs`` and :class:`Abs`, equal, stay apart).  Unlike sympy's ``cacheit``
    (an LRU of ``SYMPY_CACHE_SIZE``, 1000, entries per function), the dict holds up to
    :data:`MEMO_SIZE` entries and drops the oldest beyond: a derivation of many
    sub-systems keeps every entry it reuses.  The wrapper has ``cache_info().currsize``,
    ``cache_clear()`` and ``__wrapped__``, and is registered with sympy's cache registry,
    so ``sympy.core.cache.clear_cache()`` empties it.

    Examples
    --------
    >>> from sympy.core.cache import clear_cache
    >>> square = memo(lambda e: e**2)
    >>> square(sp.Symbol("x")), square.cache_info().currsize
    (x**2, 1)
    >>> clear_cache(); square.cache_info().currsize
    0
    """
    table: dict[Any, Any] = {}

    @functools.wraps(func)
    def wrapper(*args):
        key = (args, tuple(type(a) for a in args))
        try:
            return table[key]
        except KeyError:
            pass
        except TypeError:  # an unhashable argument: computed on its own
            return func(*args)
        out = func(*args)
        if len(table) >= MEMO_SIZE:
            del table[next(iter(table))]
        table[key] = out
        return out

    wrapper.cache_info = lambda: _MemoInfo(len(table))  # type: ignore[attr-defined]
    wrapper.cache_clear = table.clear  # type: ignore[attr-defined]
    CACHE.append(wrapper)
    return wrapper


@dataclass(frozen=True)
class _MemoInfo:
    """What ``cache_info()`` of a :func:`memo` reports."""

    currsize: int


def abs_of(e: sp.Expr) -> sp.Expr:
    """``sympy.Abs(e)``, the same expression, without most of sympy's assumption queries.

    sympy's ``Abs`` of a sum asks the sign of the sum (``is_zero``, ``is_extended_nonnegative``
    and the others, then its conjugate), which on the large sums of a sensor term over a
    box vertex is most of a first derivation's time.  Here ``Abs``'s own steps are taken
    as sympy takes them (its ``signsimp``, the numerator test, the product rule) and the
    question it asks of a sum is answered by numbers: where the sum takes both signs at
    sample points of its symbols (reals, positive where a symbol is), no sound sign
    query can prove its sign, so sympy's answer is the unevaluated ``Abs`` of the sum
    and so is this one.  Anything else (a sum whose samples keep one sign, a function or
    assumption the sampler does not know) is left to sympy's ``Abs``.  Memoised
    (:func:`memo`).

    Examples
    --------
    >>> x, y = sp.Symbol("x", real=True), sp.Symbol("R", positive=True)
    >>> abs_of(-y * (x - 1)), abs_of(-y * (x - 1)) == sp.Abs(-y * (x - 1))
    (R*Abs(x - 1), True)
    """
    e = sp.sympify(e)
    if not isinstance(e, sp.Add | sp.Mul):
        if _plain_signal(e):  # no sign known: sympy's queries all answer None
            return sp.Abs(e, evaluate=False)
        return sp.Abs(e)
    return _abs_of(e)


def _plain_signal(e: sp.Expr) -> bool:
    """A signal ``y(t)`` of a function without assumptions, or a derivative of one by t."""
    if isinstance(e, sp.Derivative):
        if not all(isinstance(v, sp.Symbol) for v, _ in e.variable_count):
            return False
        e = e.expr
    return (
        isinstance(e, sp.core.function.AppliedUndef)
        and not e.func.default_assumptions
        and e.args == (t,)
    )


@memo
def _abs_of(arg: sp.Expr) -> sp.Expr:
    """:func:`abs_of` of a sum or product: ``Abs.eval``'s steps, in its order."""
    b = signsimp(arg, evaluate=False)
    if not isinstance(b, sp.Add | sp.Mul):
        return sp.Abs(arg)
    n, d = b.as_numer_denom()
    if d.free_symbols and not n.free_symbols:
        return sp.Abs(arg)
    if isinstance(b, sp.Mul):  # each factor's |.|, the unknown ones under one Abs
        known, unk = [], []
        for f in b.args:
            if f.is_Pow and f.exp.is_integer and f.exp.is_negative:
                bnew = abs_of(f.base)
                if isinstance(bnew, sp.Abs):
                    unk.append(f)
                else:
                    known.append(sp.Pow(bnew, f.exp))
            else:
                fnew = abs_of(f)
                if isinstance(fnew, sp.Abs):
                    unk.append(f)
                else:
                    known.append(fnew)
        return sp.Mul(*known) * (sp.Abs(sp.Mul(*unk), evaluate=False) if unk else sp.S.One)
    if _takes_both_signs(b):
        return sp.Abs(arg, evaluate=False)
    return sp.Abs(arg)


#: Sample points per sign test of :func:`abs_of`.
_SAMPLES = 24

_NUMERIC = {
    sp.sin: np.sin,
    sp.cos: np.cos,
    sp.tan: np.tan,
    sp.exp: np.exp,
    sp.log: np.log,
    sp.tanh: np.tanh,
    sp.atan: np.arctan,
    sp.sinh: np.sinh,
    sp.cosh: np.cosh,
    sp.asinh: np.arcsinh,
    sp.sign: np.sign,
    sp.Abs: np.abs,
}


class _NotSampledError(BondGraphError):
    """A node the sampler of :func:`abs_of` does not evaluate."""


def _takes_both_signs(b: sp.Expr) -> bool:
    """True when b is clearly positive at one sample point and negative at another.

    Every symbol, signal and derivative is sampled as a real (positive where it is
    declared positive): values it can take, so that a sign query, which must hold for all
    of them, cannot be proved either way.  Also requires what makes sympy's conjugate test
    give up: every leaf real, or a non-real one outside any ``|.|``.
    """
    rng = np.random.default_rng(20261216)
    leaves: dict[sp.Expr, np.ndarray] = {}
    flags = {"complex_outside": False, "all_real": True}
    try:
        with np.errstate(all="ignore"):
            v = _sample(b, leaves, rng, {}, False, flags)
    except _NotSampledError:
        return False
    if not (flags["all_real"] or flags["complex_outside"]):
        return False
    v = v[np.isfinite(v)]
    if v.size == 0:
        return False
    tol = 1e-6 * float(np.max(np.abs(v)))
    return bool(np.any(v > tol) and np.any(v < -tol))


def _sample(e, leaves, rng, done, inside_abs, flags) -> np.ndarray:
    """The values of e at the sample points (leaves drawn as met, in tree order)."""
    got = done.get(e)
    if got is not None:
        return got
    if isinstance(e, sp.Add):
        v = sum(_sample(a, leaves, rng, done, inside_abs, flags) for a in e.args)
    elif isinstance(e, sp.Mul):
        v = np.ones(_SAMPLES)
        for a in e.args:
            v = v * _sample(a, leaves, rng, done, inside_abs, flags)
    elif isinstance(e, sp.Pow):
        if not e.exp.is_Number:
            raise _NotSampledError
        v = np.power(_sample(e.base, leaves, rng, done, inside_abs, flags), float(e.exp))
    elif isinstance(e, sp.Number):
        if not e.is_finite:
            raise _NotSampledError
        v = np.full(_SAMPLES, float(e))
    elif e is sp.pi or e is sp.E:
        v = np.full(_SAMPLES, float(e))
    elif isinstance(e, sp.Symbol | sp.Derivative | sp.core.function.AppliedUndef):
        v = leaves.get(e)
        if v is None:
            if isinstance(e, sp.Symbol) and (e.is_integer or e.is_rational or e.is_negative):
                raise _NotSampledError
            if e.is_extended_real is not True:
                flags["all_real"] = False
            if e.is_positive:
                v = rng.uniform(0.05, 5.0, _SAMPLES)
            else:
                v = rng.normal(0.0, 1.0, _SAMPLES) * np.exp(rng.normal(0.0, 1.0, _SAMPLES))
            leaves[e] = v
        if not inside_abs and e.is_extended_real is not True:
            flags["complex_outside"] = True
    elif type(e) in _NUMERIC or isinstance(e, sp.Abs):
        inner = inside_abs or isinstance(e, sp.Abs)
        fn = _NUMERIC[sp.Abs if isinstance(e, sp.Abs) else type(e)]
        v = fn(_sample(e.args[0], leaves, rng, done, inner, flags))
    else:
        raise _NotSampledError
    done[e] = v
    return v


def abs_xreplace(e: sp.Expr, rule: Mapping[sp.Expr, sp.Expr]) -> sp.Expr:
    """``e.xreplace(rule)``, the same expression, each sympy ``Abs`` rebuilt by :func:`abs_of`.

    Examples
    --------
    >>> x, m = sp.Symbol("x", real=True), sp.Dummy("m", positive=True)
    >>> e = sp.Abs(m * x - 1)
    >>> abs_xreplace(e, {m: sp.Symbol("M")}) == e.xreplace({m: sp.Symbol("M")})
    True
    """
    return _abs_xreplace(e, rule)[0]


def _abs_xreplace(e: sp.Expr, rule: Mapping[sp.Expr, sp.Expr]) -> tuple[sp.Expr, bool]:
    """``Basic._xreplace`` with sympy's ``Abs`` nodes evaluated by :func:`abs_of`."""
    if e in rule:
        return rule[e], True
    if type(e) is sp.Abs:
        a, changed = _abs_xreplace(e.args[0], rule)
        return (abs_of(a), True) if changed else (e, False)
    if isinstance(e, sp.Add | sp.Mul | sp.Pow):
        args, changed = [], False
        for a in e.args:
            x, c = _abs_xreplace(a, rule)
            args.append(x)
            changed |= c
        return (e.func(*args), True) if changed else (e, False)
    return e._xreplace(rule) if rule else (e, False)


def positive_abs(expr: sp.Expr, positive: Mapping[sp.Symbol, sp.Symbol]) -> sp.Expr:
    """|expr| simplified: the mapped parameters are positive and signals are real.

    The result depends only on ``expr`` and on which of its symbols are mapped (the
    dummies of ``positive`` are all positive), so it is memoised on those: the same terms
    recur across the ARRs of one model and across derivations.  The memo is the
    project's own (:func:`memo`; :func:`sympy.core.cache.clear_cache` empties it).

    Examples
    --------
    >>> from bondgraph.elements import signal
    >>> R = sp.Symbol("R")
    >>> positive_abs(-R * signal("i"), {R: sp.Dummy("R", positive=True)})
    R*Abs(i(t))
    """
    mapped = tuple(sorted((s for s in expr.free_symbols if s in positive), key=str))
    return _positive_abs(expr, mapped)


@memo
def _positive_abs(expr: sp.Expr, mapped: tuple[sp.Symbol, ...]) -> sp.Expr:
    positive = {s: sp.Dummy(s.name, positive=True) for s in mapped}
    real = {
        atom: sp.Dummy(f"s{k}", real=True) for k, atom in enumerate(signal_atoms(expr).values())
    }
    # derivatives first, so that i(t) inside Derivative(i(t), t) is not replaced alone
    ders = {a: d for a, d in real.items() if isinstance(a, sp.Derivative)}
    plain = {a: d for a, d in real.items() if not isinstance(a, sp.Derivative)}
    e = expr.xreplace(ders).xreplace(plain).xreplace(positive)
    back = {v: k for k, v in positive.items()}
    back.update({d: a for a, d in real.items()})
    # sympy's Abs(e).xreplace(back), the same expression (abs_of, abs_xreplace)
    return abs_xreplace(abs_of(e), back)


def frozen_abs(e: sp.Expr) -> sp.Expr:
    """``e`` with every sympy ``Abs`` made an :class:`Abs`, which rebuilds unevaluated.

    The same expression (the same text, equal); only its later substitutions differ,
    which no longer redo sympy's sign simplification of each ``|.|``.

    Examples
    --------
    >>> x, k = sp.symbols("x k")
    >>> e = frozen_abs(k * sp.Abs(x - 1))
    >>> e == k * sp.Abs(x - 1), e.xreplace({k: 2.0, x: sp.Symbol("y")})
    (True, 2.0*Abs(y - 1))
    """
    return _frozen_abs(e)


@memo
def _frozen_abs(e: sp.Expr) -> sp.Expr:
    if not e.has(sp.Abs):
        return e
    if isinstance(e, sp.Abs) and not isinstance(e, Abs):
        return Abs(frozen_abs(e.args[0]))
    args = [frozen_abs(a) for a in e.args]
    if all(a is b for a, b in zip(args, e.args, strict=True)):
        return e
    if isinstance(e, sp.Add | sp.Mul | sp.Pow):  # the same node: its arguments are its own
        return e.func(*args, evaluate=False)
    return e.func(*args)


def real_diff(r: sp.Expr, atom: sp.Expr) -> sp.Expr:
    """dr/d(atom) with the signals real (sign(y) differentiates to 0 almost everywhere).

    ``sympy.diff`` by a function of time leaves ``Derivative(sign(y(t)), y(t))`` unevaluated;
    with real symbols in its place it gives DiracDelta, which is 0 but at one point.
    """
    return real_gradient(r, [atom])[atom]


def real_gradient(r: sp.Expr, atoms) -> dict[sp.Expr, sp.Expr]:
    """:func:`real_diff` of r by each of ``atoms``, with one substitution of the signals.

    Examples
    --------
    >>> from bondgraph.elements import signal
    >>> i, w = signal("i"), signal("w")
    >>> real_gradient(i * w + sp.sign(w), [i, w]) == {i: w, w: i}
    True
    """
    atoms = tuple(atoms)
    return dict(zip(atoms, _real_gradient(r, atoms), strict=True))


@memo
def _real_gradient(r: sp.Expr, atoms: tuple[sp.Expr, ...]) -> tuple[sp.Expr, ...]:
    """:func:`real_gradient` memoised per residual and atoms (:func:`memo`)."""
    real = {a: sp.Dummy(f"y{k}", real=True) for k, a in enumerate(signal_atoms(r).values())}
    ders = {a: d for a, d in real.items() if isinstance(a, sp.Derivative)}
    plain = {a: d for a, d in real.items() if not isinstance(a, sp.Derivative)}
    e = r.xreplace(ders).xreplace(plain)
    back = {d: a for a, d in real.items()}
    out = []
    for atom in atoms:
        if atom not in real:
            out.append(sp.S.Zero)
            continue
        g = sp.diff(e, real[atom]).replace(sp.DiracDelta, lambda *args: sp.S.Zero)
        out.append(g.xreplace(back))
    return tuple(out)


@dataclass(frozen=True)
class ParameterBound:
    """What a ``Delta_*`` symbol stands for, as data (its name is only for display).

    For the function ``g`` of the uncertain ``parameters`` and the box of their intervals:
    ``side="magnitude"`` is ``max |g(theta) - g(theta_n)|``, ``"low"`` and ``"high"`` are
    ``min`` and ``max`` of ``g(theta) - g(theta_n)``.  For ``g = theta`` these are the
    declared bound and the interval's ends as deviations (``Uncertain.minus``, ``.plus``).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint().arrs()[0]
    >>> arr.bounds[sp.Symbol("Delta_Ra")]
    ParameterBound(parameters=('Ra',), function=Ra, side='magnitude')
    """

    parameters: tuple[str, ...]
    function: sp.Expr
    side: str = "magnitude"


@dataclass(frozen=True)
class SensorBound:
    """What a ``zeta_*`` symbol stands for: the error bound of a sensor's signal.

    ``order`` 0 is the sensor's declared bound; ``order`` k the bound on the error of its
    k-th derivative, which depends on how derivatives are estimated (set at evaluation).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint(current_bound=0.005).arrs()[0]
    >>> sorted((b.sensor, b.order) for b in arr.bounds.values() if isinstance(b, SensorBound))
    [('i', 0), ('i', 1)]
    """

    sensor: str
    order: int = 0


class BoundNamer:
    """Bound symbols by meaning: one symbol per meaning, names unique among all names."""

    def __init__(self, taken: set[str]) -> None:
        self.taken = set(taken)
        self.by_meaning: dict[object, sp.Symbol] = {}
        self.meaning: dict[sp.Symbol, object] = {}

    def __call__(self, meaning: object, name: str) -> sp.Symbol:
        if meaning in self.by_meaning:
            return self.by_meaning[meaning]
        base, k = name, 2
        while name in self.taken:
            name, k = f"{base}_{k}", k + 1
        self.taken.add(name)
        sym = sp.Symbol(name)
        self.by_meaning[meaning] = sym
        self.meaning[sym] = meaning
        return sym

    def zeta(self, sensor: str, order: int) -> sp.Symbol:
        return self(SensorBound(sensor, order), f"zeta_{sensor}" + (f"_d{order}" if order else ""))

    def delta(self, params: tuple[str, ...], g: sp.Expr, side: str = "magnitude") -> sp.Symbol:
        suffix = {"magnitude": "", "low": "_lo", "high": "_hi"}[side]
        return self(ParameterBound(params, g, side), f"Delta_{_function_name(g)}{suffix}")


class Max(sp.Max):
    """sympy's Max, left unevaluated when rebuilt (``xreplace``, ``subs``, CSE).

    sympy's own simplification of a Max compares every pair of its arguments; over the
    vertex expressions of a threshold that takes seconds at each substitution.

    Examples
    --------
    >>> x, y = sp.symbols("x y")
    >>> Max(x, y).xreplace({y: 2 * x}).func is Max, Max(x, y).subs({x: 1, y: 2})
    (True, 2)
    """

    def __new__(cls, *args, **assumptions):
        args = [sp.sympify(a) for a in args]
        if all(a.is_number for a in args):  # numbers: the plain value
            return sp.Max(*args)
        assumptions["evaluate"] = False
        return super().__new__(cls, *args, **assumptions)


class Abs(sp.Abs):
    """sympy's Abs, left unevaluated when rebuilt (``xreplace``, ``subs``, CSE).

    :func:`positive_abs` simplifies ``|e|`` once; sympy's own ``Abs`` would redo that sign
    simplification, with its assumption queries, at every later substitution of the
    expression (the vertices of a box, the parameter values bound at compile time, the
    signals made symbols), which is most of the time those take.  Numbers still evaluate.

    Examples
    --------
    >>> x = sp.Symbol("x")
    >>> Abs(-x).xreplace({x: 2 * x}).func is Abs, Abs(-x).subs(x, -2)
    (True, 2)
    """

    def __new__(cls, arg, **assumptions):
        arg = sp.sympify(arg)
        if arg.is_number:  # numbers: the plain value
            return sp.Abs(arg)
        assumptions["evaluate"] = False
        return super().__new__(cls, arg, **assumptions)

    def __eq__(self, other):  # equal to sympy's Abs of the same argument
        if isinstance(other, sp.Abs):
            return self.args == other.args
        return super().__eq__(other)

    __hash__ = sp.Abs.__hash__


class Min(sp.Min):
    """sympy's Min, left unevaluated when rebuilt (see :class:`Max`).

    Examples
    --------
    >>> x = sp.Symbol("x")
    >>> Min(x, 1).func is Min
    True
    """

    def __new__(cls, *args, **assumptions):
        args = [sp.sympify(a) for a in args]
        if all(a.is_number for a in args):  # numbers: the plain value
            return sp.Min(*args)
        assumptions["evaluate"] = False
        return super().__new__(cls, *args, **assumptions)


def _function_name(g: sp.Expr) -> str:
    """A readable name for g: ``Ra``, ``inv_Rl``, ``inv_Cd2_pow2``, ``Jz_inv_N_pow2``."""
    parts = []
    for b, e in sorted(g.as_powers_dict().items(), key=lambda kv: str(kv[0])):
        if not (isinstance(b, sp.Symbol) and e.is_Integer):
            names = "_".join(sorted(s.name for s in g.free_symbols))
            return f"f_{names}"
        k = int(e)
        name = b.name if k > 0 else f"inv_{b.name}"
        parts.append(name if abs(k) == 1 else f"{name}_pow{abs(k)}")
    return "_".join(parts)


def fresh_namer(taken: set[str]) -> Callable[[str], str]:
    """A namer of new names: ``base``, else ``base_2``, ``base_3``... not in ``taken`` nor
    given by an earlier call (``taken`` is updated).

    Examples
    --------
    >>> new = fresh_namer({"w"})
    >>> new("w"), new("w"), new("x")
    ('w_2', 'w_3', 'x')
    """

    def new_name(base: str) -> str:
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        return name

    return new_name


def graph_namer(bg: Graph) -> BoundNamer:
    """The namer of one graph's bound symbols, order-0 sensor and parameter names first.

    Reserving ``zeta_<sensor>`` for every bounded sensor and ``Delta_<param>`` for every
    uncertain parameter first keeps those names whatever other sensor or parameter names
    exist (a sensor ``i_d1`` keeps ``zeta_i_d1``; the derivative bound of ``i`` then gets
    another name).
    """
    taken = set(bg.elements) | {s.name for s in bg.parameters()}
    namer = BoundNamer(taken)
    for s in sorted(bg.of_type(Sensor), key=lambda s: s.name):
        if s.bound:
            namer.zeta(s.name, 0)
    for s, v in sorted(bg.parameters().items(), key=lambda kv: kv[0].name):
        if isinstance(v, Uncertain):
            namer.delta((s.name,), s)
    return namer


def positive_parameters(params: Mapping[sp.Symbol, object]) -> dict[sp.Symbol, sp.Symbol]:
    """A positive dummy for every parameter with a positive (nominal) value, to simplify |.|."""
    return {
        s: sp.Dummy(s.name, positive=True)
        for s, v in params.items()
        if isinstance(v, Uncertain | float | int) and float(getattr(v, "nominal", v)) > 0
    }
