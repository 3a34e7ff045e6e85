"""Thresholds that bound a residual over the parameter box and the sensor error bounds.

For a residual ``r(theta, y)`` derived at nominal parameters ``theta_n``, the healthy value
of ``r_n = r(theta_n, y_m)`` with the true parameters anywhere in their box and the measured
signals ``y_m`` within their sensors' bounds of the true ones is bounded here: the
parameter part group by group (exactly at the vertices where the dependency is monotone,
by a verified interval enclosure otherwise, or to first order on request), the sensor part
over the box and the sensor interval (:func:`measurement_bound`).  :func:`robust_arr` and
:func:`first_order_arr` turn one residual into its :class:`~bondgraph.relation.ARR`.

Examples
--------
>>> x = sp.Symbol("x")
>>> range_of(1 / x**2, [x], {x: (0.5, 2.0)}, "demo")  # monotone: the vertices, exact
(0.25, 4.0, True)
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Mapping

import numpy as np
import sympy as sp

from bondgraph.errors import DerivationError
from bondgraph.graph import Graph
from bondgraph.relation import ARR, ParameterGroup
from bondgraph.symbols import (
    BoundNamer,
    Max,
    Min,
    abs_xreplace,
    frozen_abs,
    memo,
    positive_abs,
    real_diff,
    real_gradient,
    signal_atoms,
)
from bondgraph.uncertainty import Uncertain

__all__ = [
    "BOUNDS",
    "MAX_CORNERS",
    "SensorBox",
    "first_order_arr",
    "measurement_bound",
    "power_base",
    "power_deviation",
    "range_of",
    "robust_arr",
]


#: The ways a threshold can bound the parameter deviations (``derive_arrs(bounds=...)``).
BOUNDS = ("exact", "first-order")


#: Most corners of a parameter group's box evaluated for an exact bound (2**6).
MAX_CORNERS = 64


def _nominal_values(r: sp.Expr, params: Mapping[sp.Symbol, object]) -> dict[sp.Symbol, float]:
    values: dict[sp.Symbol, float] = {}
    own = r.free_symbols
    for s, v in params.items():
        if s not in own:
            continue
        if isinstance(v, Uncertain):
            values[s] = v.nominal
        elif isinstance(v, float | int):
            values[s] = float(v)
    return values


def measurement_bound(
    r: sp.Expr,
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    namer: BoundNamer,
    values: dict[sp.Symbol, float],
    params: Mapping[sp.Symbol, object] | None = None,
    where: str = "",
) -> tuple[sp.Expr, dict[tuple[str, int], sp.Expr]]:
    """The sensor part of the bound, over the sensor errors and the parameter box.

    With the measured signals ``y_m = y + e``, ``|e| <= zeta``, and the true parameters
    theta anywhere in the box, it bounds ``|r(theta, y_m) - r(theta, y)|``
    (docs/thresholds.md, section 3).  A term that is a power of one linear combination of
    signals (``sign(Q) Q^2``, ``sign(p1 - p2) sqrt|p1 - p2|``) gets its exact range over the
    sensor interval; the rest gets the mean-value bound ``sum_y zeta_y sup |dr/dy|``, with
    ``dr/dy`` at its worst over the parameter box at the measured signals plus an enclosure
    of its change over the sensor intervals.  Where r is linear in the signals with
    coefficients free of uncertain parameters this is the classical
    ``sum_y zeta_y |dr/dy|``.  Returns the bound and ``dr/dy`` (at the nominal values) per
    bounded signal and derivative order.
    """
    atoms = {k: a for k, a in sorted(signal_atoms(r).items()) if k[0] in bounded}
    meas_terms: dict[tuple[str, int], sp.Expr] = {}
    zetas: dict[sp.Expr, sp.Symbol] = {}
    grad = real_gradient(r, atoms.values())
    for (sig, order), atom in atoms.items():
        g = grad[atom]
        if g == 0:
            continue
        meas_terms[(sig, order)] = g
        z = namer.zeta(sig, order)
        if order == 0:  # derivative bounds depend on how derivatives are estimated
            values[z] = bounded[sig]
        zetas[atom] = z
    if not zetas:
        return sp.S.Zero, meas_terms
    box = SensorBox(params or {}, positive, zetas, namer, values)
    pieces, rest = _power_pieces(r, set(zetas))
    meas = sp.S.Zero
    for (x, p, odd), (c, coeffs) in pieces.items():
        meas += box.sup(c) * power_deviation(x, p, odd, box.spread(coeffs))
    left = set(signal_atoms(rest).values())
    # dr/dy of the rest: r's own where nothing was split off
    rest_grad = grad if rest is r else real_gradient(rest, [a for a in zetas if a in left])
    for atom, z in zetas.items():
        g = rest_grad[atom] if atom in left else sp.S.Zero
        if g == 0:
            continue
        sup, dev = box.sup(g), box.deviation(g)
        if sup is None or dev is None:  # a pole of dr/dy, a parameter inside a function
            warnings.warn(
                f"{where}: no bound of dr/d{atom} = {g} over the parameter box and the "
                "sensor interval is known: its sensor term is first order, at the nominal "
                "parameters and the measured signals",
                stacklevel=4,
            )
            meas += z * positive_abs(g, positive)
            continue
        meas += z * (sup + dev)
    return meas, meas_terms


def _power_pieces(r: sp.Expr, bounded: set[sp.Expr]) -> tuple[dict, sp.Expr]:
    """Split off the terms ``c(theta) h(x)`` with h a nonlinear power of one linear x.

    ``h = sign(x)^s |x|^a x^q`` (:func:`power_base`) and x a linear combination of signals
    (with numeric coefficients) that reads a bounded sensor.  Returns ``{(x, p, odd): (c,
    {atom: coefficient in x})}`` and the rest of r (r itself when nothing is split off).
    """
    pieces: dict = {}
    rest = []
    terms = sp.Add.make_args(sp.expand(r))
    for term in terms:
        atoms = list(signal_atoms(term).values())
        c, h = term.as_independent(*atoms, as_Add=False) if atoms else (term, sp.S.One)
        shape = power_base(h)
        x = shape[0] if shape else None
        if x is None or h == x or not (set(signal_atoms(x).values()) & bounded):
            rest.append(term)
            continue
        ats = signal_atoms(x).values()
        coeffs = {a: real_diff(x, a) for a in ats}
        offset = x - sp.Add(*[k * a for a, k in coeffs.items()])
        if not all(k.is_number for k in coeffs.values()) or signal_atoms(sp.expand(offset)):
            rest.append(term)
            continue
        key = shape
        old = pieces.get(key, (sp.S.Zero, coeffs))[0]
        pieces[key] = (old + c, coeffs)
    if not pieces:
        return pieces, r
    return pieces, sp.Add(*rest)


def power_base(h: sp.Expr) -> tuple[sp.Expr, sp.Expr, bool] | None:
    """``(x, p, odd)`` when ``h = sign(x)^s |x|^a x^q`` (q integer, ``p = a + q > 0``).

    ``odd``: h is ``sign(x) |x|^p`` (``s + q`` odd), else ``|x|^p``.  None otherwise.
    """
    base, power, flips = None, sp.S.Zero, 0
    for f in sp.Mul.make_args(h):
        if isinstance(f, sp.sign):
            b, flips = f.args[0], flips + 1
        elif isinstance(f, sp.Abs):
            b, power = f.args[0], power + 1
        elif isinstance(f, sp.Pow) and isinstance(f.base, sp.Abs) and f.exp.is_number:
            b, power = f.base.args[0], power + f.exp
        elif isinstance(f, sp.Pow) and f.exp.is_Integer:
            b, power, flips = f.base, power + f.exp, flips + int(f.exp)
        elif isinstance(f, sp.core.function.AppliedUndef | sp.Derivative | sp.Add):
            b, power, flips = f, power + 1, flips + 1  # a signal or a combination
        else:
            return None  # another function of the signals (cos, exp...)
        if base is not None and b != base:
            return None
        base = b
    if base is None or not power.is_positive:
        return None
    return base, power, flips % 2 == 1


def power_deviation(x: sp.Expr, p: sp.Expr, odd: bool, spread: sp.Expr) -> sp.Expr:
    """``max |h(x') - h(x)|`` over ``|x' - x| <= spread`` for ``h = sign(x)^odd |x|^p``.

    Exact: an odd h is monotone, so its worst change is at an end of the interval; an even
    h is monotone in ``|x|``, which moves by at most ``spread``.
    """
    if odd:

        def h(v):
            return sp.sign(v) * sp.Abs(v) ** p

        return Max(sp.Abs(h(x + spread) - h(x)), sp.Abs(h(x) - h(x - spread)))
    A = sp.Abs(x)
    return Max((A + spread) ** p - A**p, A**p - Max(A - spread, 0) ** p)


@memo
def _vertex_dummy(name: str, positive: bool) -> sp.Dummy:
    """One dummy per name and sign for a vertex's parameter, the same at each call.

    Fresh dummies would make every ``|e|`` at a vertex a new expression: with this one
    the memos of :func:`~bondgraph.symbols.positive_abs` and of the vertices recognise
    the terms that recur across the ARRs and derivations of a model.
    """
    return sp.Dummy(name, positive=True) if positive else sp.Dummy(name)


@memo
def _xreplace(e: sp.Expr, rule: tuple[tuple[sp.Expr, sp.Expr], ...]) -> sp.Expr:
    """``e.xreplace(dict(rule))``, memoised (a vertex substituted into its ``|e|``).

    The same expression as sympy's ``xreplace``, each ``|.|`` rebuilt by
    :func:`~bondgraph.symbols.abs_of` instead of sympy's sign queries.
    """
    return abs_xreplace(e, dict(rule))


class SensorBox:
    """Bounds over the parameter box and the sensor intervals ``[y_m - zeta, y_m + zeta]``.

    ``sup(e)`` bounds ``|e(theta, y_m)|`` over the parameter box (the worst vertex where e
    is monotone in each parameter), ``magnitude(e)`` the same by sums and products of such
    bounds, ``deviation(e)`` bounds ``|e(theta, y) - e(theta, y_m)|`` over the sensor
    intervals, ``widest(e)`` bounds ``|e(theta, y)|`` over both; None where no bound is
    known (a pole, a root of a signal).
    """

    def __init__(self, params, positive, zetas, namer, values) -> None:
        self.params = params
        self.positive = positive
        self.zetas = zetas
        self.namer = namer
        self.values = values
        # each bound per expression, once: deviation and widest call each other and
        # magnitude on the same factors (what they add to values is the same each time)
        self._memo: dict[tuple[str, sp.Expr], sp.Expr | None] = {}

    def _once(self, kind: str, e: sp.Expr, bound) -> sp.Expr | None:
        key = (kind, e)
        if key not in self._memo:
            self._memo[key] = bound(e)
        return self._memo[key]

    def uncertain(self, e: sp.Expr) -> list[sp.Symbol]:
        return sorted(
            (s for s in e.free_symbols if isinstance(self.params.get(s), Uncertain)), key=str
        )

    def corner(self, p: sp.Symbol) -> tuple[sp.Expr, sp.Expr]:
        u = self.params[p]
        if u.symmetric:
            B = self.namer.delta((p.name,), p)
            self.values[B] = u.bound
            return (p - B, p + B)
        L, U = self.namer.delta((p.name,), p, "low"), self.namer.delta((p.name,), p, "high")
        self.values[L], self.values[U] = u.minus, u.plus
        return (p + L, p + U)

    def sup(self, e: sp.Expr) -> sp.Expr | None:
        """``max over the box of |e(theta, y_m)|``, a closed form in the signals."""
        return self._once("sup", e, self._sup)

    def _sup(self, e: sp.Expr) -> sp.Expr | None:
        ps = self.uncertain(e)
        if not ps:
            return positive_abs(e, self.positive)
        box = {p: self.params[p].interval for p in ps}
        ex = sp.expand(e)
        if all(_monotone_in(ex, p, *box[p]) for p in ps) and 2 ** len(ps) <= MAX_CORNERS:
            ends = [self.corner(p) for p in ps]
            cands = []
            # |e| at a vertex depends on the vertex only through which of its parameters
            # are positive there: one |e| per sign pattern, the vertices substituted into it
            by_signs: dict[tuple[bool, ...], tuple[sp.Expr, list[sp.Dummy]]] = {}
            for idx in itertools.product((0, 1), repeat=len(ps)):
                # the vertex theta -+ Delta as a positive symbol where its interval is > 0
                signs = tuple(
                    (self.params[p].lower, self.params[p].upper)[k] > 0
                    for p, k in zip(ps, idx, strict=True)
                )
                if signs not in by_signs:
                    dums = [_vertex_dummy(p.name, pos) for p, pos in zip(ps, signs, strict=True)]
                    absolute = positive_abs(
                        e.xreplace(dict(zip(ps, dums, strict=True))), self.positive
                    )
                    by_signs[signs] = absolute, dums
                absolute, dums = by_signs[signs]
                back = {d: ends[j][k] for j, (d, k) in enumerate(zip(dums, idx, strict=True))}
                cands.append(_xreplace(absolute, tuple(back.items())))
            if not signal_atoms(e):  # the worst vertex by its number
                nums = {k: sp.Float(v) for k, v in self.values.items()}
                try:
                    return max(cands, key=lambda c: float(c.xreplace(nums).xreplace(nums)))
                except TypeError:  # a symbol without a number: every vertex
                    pass
            return Max(*cands)
        if not signal_atoms(e):
            fixed = {s: sp.Float(self.values[s]) for s in e.free_symbols - set(ps)}
            lo, hi, _ = range_of(e.xreplace(fixed), ps, box, "a sensor term")
            return sp.Float(max(abs(lo), abs(hi)))
        return self.magnitude(e, split=True)

    def magnitude(self, e: sp.Expr, split: bool = False) -> sp.Expr | None:
        """A bound on ``|e(theta, y_m)|`` over the box, by sums and products of bounds."""
        if split:
            return self._magnitude(e, True)
        return self._once("magnitude", e, self._magnitude)

    def _magnitude(self, e: sp.Expr, split: bool = False) -> sp.Expr | None:
        if not self.uncertain(e):
            return positive_abs(e, self.positive)
        if not signal_atoms(e) and not split:
            return self.sup(e)
        if isinstance(e, sp.Add | sp.Mul):
            parts = [self.magnitude(a) for a in e.args]
            if any(p is None for p in parts):
                return None
            return sp.Add(*parts) if isinstance(e, sp.Add) else sp.Mul(*parts)
        if isinstance(e, sp.Pow) and e.exp.is_number and e.exp > 0:
            m = self.magnitude(e.base)
            return None if m is None else m**e.exp
        if isinstance(e, sp.sin | sp.cos | sp.sign | sp.tanh):
            return sp.S.One
        if isinstance(e, sp.Abs):
            return self.magnitude(e.args[0])
        return None

    def widest(self, e: sp.Expr) -> sp.Expr | None:
        """A bound on ``|e(theta, y)|`` over the box and the sensor intervals."""
        return self._once("widest", e, self._widest)

    def _widest(self, e: sp.Expr) -> sp.Expr | None:
        if isinstance(e, sp.sin | sp.cos | sp.sign | sp.tanh):
            return sp.S.One
        m, d = self.magnitude(e), self.deviation(e)
        return None if m is None or d is None else m + d

    def spread(self, coeffs: Mapping[sp.Expr, sp.Expr]) -> sp.Expr:
        """How far ``sum c_a y_a`` moves over the sensor intervals: ``sum |c_a| zeta_a``."""
        return sp.Add(*[abs(c) * self.zetas[a] for a, c in coeffs.items() if a in self.zetas])

    def deviation(self, e: sp.Expr) -> sp.Expr | None:
        """A bound on ``|e(theta, y) - e(theta, y_m)|`` over the sensor intervals."""
        return self._once("deviation", e, self._deviation)

    def _deviation(self, e: sp.Expr) -> sp.Expr | None:
        if not any(a in self.zetas for a in signal_atoms(e).values()):
            return sp.S.Zero
        if e in self.zetas:
            return self.zetas[e]
        if isinstance(e, sp.Add):
            parts = [self.deviation(a) for a in e.args]
            return None if any(p is None for p in parts) else sp.Add(*parts)
        if isinstance(e, sp.Mul):
            # prod f(y) - prod f(y_m) =
            #     sum_i [prod_(j<i) f_j(y_m)] (f_i(y) - f_i(y_m)) [prod_(j>i) f_j(y)]
            fs = e.args
            out = sp.S.Zero
            for i, f in enumerate(fs):
                d = self.deviation(f)
                if d is None:
                    return None
                if d == 0:
                    continue
                left = [self.magnitude(g) for g in fs[:i]]
                right = [self.widest(g) for g in fs[i + 1 :]]
                if any(x is None for x in left + right):
                    return None
                out += sp.Mul(*left) * d * sp.Mul(*right)
            return out
        if isinstance(e, sp.Pow):
            b, n = e.args
            if not (n.is_Integer and n >= 1):
                return None  # a root or a pole of a signal: not Lipschitz
            d, w = self.deviation(b), self.widest(b)
            return None if d is None or w is None else n * w ** (n - 1) * d
        if isinstance(e, sp.Abs | sp.sin | sp.cos | sp.atan | sp.tanh):
            return self.deviation(e.args[0])  # Lipschitz with constant 1
        if isinstance(e, sp.sign):
            return sp.Integer(2)  # a jump
        return None


def _parameter_derivatives(
    r: sp.Expr, params: Mapping[sp.Symbol, object]
) -> dict[sp.Symbol, sp.Expr]:
    """``dr/dtheta`` for every uncertain parameter r depends on, in name order.

    Differentiated once here and reused (the symbols r depends on, its parameter terms and
    its uncertain part all read them).
    """
    out: dict[sp.Symbol, sp.Expr] = {}
    for s in sorted(r.free_symbols, key=str):
        if isinstance(params.get(s), Uncertain):
            d = sp.diff(r, s)
            if d != 0:
                out[s] = d
    return out


def first_order_arr(
    name: str,
    junction: str,
    r: sp.Expr,
    params: Mapping[sp.Symbol, object],
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    support: set[str],
    namer: BoundNamer,
    bg: Graph,
) -> ARR:
    """The linearised bound ``sum_theta Delta_theta |dr/dtheta|`` (exact in 1/theta)."""
    values = _nominal_values(r, params)
    sym_terms = []
    low_terms = []
    high_terms = []
    h_terms: dict[sp.Symbol, sp.Expr] = {}
    groups = []
    uncertain = sp.S.Zero
    first_order = False
    drs = _parameter_derivatives(r, params)
    uncertain_syms = list(drs)
    for k, s in enumerate(uncertain_syms):
        ds = drs[s]
        if any(ds.has(o) for o in uncertain_syms[k + 1 :]):
            first_order = True  # products of deviations are left out of the bound
    for s in uncertain_syms:
        v = params[s]
        h = drs[s]
        g = s
        lo, hi, bound = v.minus, v.plus, v.bound
        symmetric = v.symmetric
        if h.has(s):
            # affine in 1/theta (a conductance), tested structurally, not by simplify (which
            # can take minutes on trigonometric and sign terms): r = r0 + g / theta
            _, dep = sp.expand(r).as_independent(s, as_Add=True)
            gg = sp.expand(dep * s)
            if v.nominal > 0 and v.lower > 0 and not gg.has(s):
                # exact in the deviation of 1/theta, in [1/(th+U) - 1/th, 1/(th+L) - 1/th]
                h, g = gg, 1 / s
                th = v.nominal
                lo, hi = 1 / (th + v.plus) - 1 / th, 1 / (th + v.minus) - 1 / th
                bound, symmetric = max(-lo, hi), False
            else:
                first_order = True
        B, L, U = (namer.delta((s.name,), g, side) for side in ("magnitude", "low", "high"))
        h_terms[s] = h
        values[B], values[L], values[U] = bound, lo, hi
        absh = positive_abs(h, positive)
        sym_terms.append(B * absh)
        # r_n = -h d with d in [L, U]
        low_terms.append(-((U + L) * h + (U - L) * absh) / 2 if not symmetric else -B * absh)
        high_terms.append(-((U + L) * h - (U - L) * absh) / 2 if not symmetric else B * absh)
        uncertain += sp.Symbol(f"delta_{s.name}") * s * drs[s]
        method = "first-order" if first_order or h.has(s) else "exact"
        groups.append(ParameterGroup((s.name,), method, g * h, B * absh, _box([s], params)))
    meas, meas_terms = measurement_bound(
        r, positive, bounded, namer, values, params, f"{bg.name}: {name} (on {junction})"
    )
    a = sp.Add(*sym_terms) + meas
    if first_order:
        groups = [dataclasses.replace(gr, method="first-order") for gr in groups]
    return ARR(
        name=name,
        junction=junction,
        residual=r,
        threshold=a,
        threshold_low=sp.Add(*low_terms) - meas,
        threshold_high=sp.Add(*high_terms) + meas,
        parameter_terms=h_terms,
        measurement_terms=meas_terms,
        values=values,
        support=tuple(sorted(support)),
        first_order=first_order,
        uncertain_part=uncertain,
        bounds=_meanings(namer, values, a),
        groups=tuple(groups),
    )


def _meanings(namer: BoundNamer, values: Mapping[sp.Symbol, float], *exprs: sp.Expr) -> dict:
    used = set(values).union(*(e.free_symbols for e in exprs))
    return {s: m for s, m in namer.meaning.items() if s in used}


def _box(syms, params) -> tuple[tuple[str, float, float, float], ...]:
    return tuple((s.name, params[s].nominal, params[s].lower, params[s].upper) for s in syms)


_MONOTONE_FUNCTIONS = (sp.exp, sp.log, sp.atan, sp.tanh, sp.sinh, sp.asinh, sp.erf, sp.sign)


def _monotone_factor(g: sp.Expr, p: sp.Symbol, lo: float, hi: float) -> bool:
    """True when g is monotone in p on [lo, hi] for every value of everything else.

    A sufficient, structural test: g affine in p, a power of p that does not cross zero,
    an odd power or a monotone function of something monotone in p.
    """
    if not g.has(p) or g == p or sp.diff(g, p, 2) == 0:
        return True
    if isinstance(g, sp.Mul):  # a factor free of p does not change monotonicity
        dep = g.as_independent(p, as_Add=False)[1]
        return dep != g and _monotone_factor(dep, p, lo, hi)
    if isinstance(g, sp.Pow):
        base, e = g.args
        if e.has(p):
            return bool(base.is_number and base.is_positive) and _monotone_factor(e, p, lo, hi)
        if not e.is_number:
            return False
        if base == p:
            if lo > 0 or hi < 0:
                return True
            return bool(e.is_Integer and e > 0 and (e % 2 == 1 or lo >= 0 or hi <= 0))
        return bool(e.is_Integer and e > 0 and e % 2 == 1) and _monotone_factor(base, p, lo, hi)
    if isinstance(g, _MONOTONE_FUNCTIONS):
        return _monotone_factor(g.args[0], p, lo, hi)
    return False


def _monotone_in(part: sp.Expr, p: sp.Symbol, lo: float, hi: float) -> bool:
    """True when ``part = A + B g(p)`` with A, B free of p and g monotone in p."""
    deps = set()
    for term in sp.Add.make_args(part):
        if term.has(p):
            deps.add(term.as_independent(p, as_Add=False)[1])
    if len(deps) <= 1:
        return all(_monotone_factor(g, p, lo, hi) for g in deps)
    return sp.diff(part, p, 2) == 0


def _corners(syms, corner_values):
    """Every vertex of the box as a substitution."""
    return [dict(zip(syms, c, strict=True)) for c in itertools.product(*corner_values)]


_IV_NAMES = ("sin", "cos", "tan", "exp", "log", "sqrt", "atan", "tanh", "sinh", "cosh")


def range_of(
    g: sp.Expr, syms: list[sp.Symbol], box: Mapping[sp.Symbol, tuple[float, float]], where: str
) -> tuple[float, float, bool]:
    """A verified enclosure of the range of the parameter-only function g over the box.

    Vertices when g is monotone in each parameter (then it is the range itself, and the
    flag is True); interval arithmetic on a subdivided box otherwise.
    """
    exact = all(_monotone_factor(g, p, *box[p]) for p in syms)
    if exact:
        vals = []
        for c in _corners(syms, [box[p] for p in syms]):
            try:
                vals.append(float(g.xreplace({k: sp.Float(v) for k, v in c.items()})))
            except (TypeError, ZeroDivisionError):
                vals.append(math.inf)
        lo, hi = min(vals), max(vals)
    else:
        from mpmath import iv

        funcs = {n: getattr(iv, n) for n in _IV_NAMES if hasattr(iv, n)}
        import mpmath

        def const(x):  # constants as intervals: an mpf divided by an interval is an error
            return iv.mpf(mpmath.mpf(x))

        mods = [funcs | {"Abs": abs, "pi": iv.pi, "mpf": const}, "mpmath"]
        f = sp.lambdify(syms, g, modules=mods)
        pieces = max(1, int(4096 ** (1 / len(syms))))
        edges = [np.linspace(*box[p], pieces + 1) for p in syms]
        lo, hi = math.inf, -math.inf
        try:
            for idx in itertools.product(range(pieces), repeat=len(syms)):
                args = [iv.mpf([e[k], e[k + 1]]) for e, k in zip(edges, idx, strict=True)]
                y = iv.mpf(f(*args))
                lo, hi = min(lo, float(y.a)), max(hi, float(y.b))
        except (TypeError, ValueError, ZeroDivisionError, AttributeError) as exc:
            raise DerivationError(
                f"{where}: cannot enclose {g} over the box of {', '.join(map(str, syms))} "
                f"({exc}); use bounds='first-order'"
            ) from exc
    if not (math.isfinite(lo) and math.isfinite(hi)):
        ranges = ", ".join(f"{p} in {list(box[p])}" for p in syms)
        raise DerivationError(
            f"{where}: {g} is unbounded over the parameter box ({ranges}): an interval that "
            "reaches a pole (zero) of the law cannot be bounded"
        )
    return lo, hi, exact


def robust_arr(
    name: str,
    junction: str,
    r: sp.Expr,
    params: Mapping[sp.Symbol, object],
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    support: set[str],
    namer: BoundNamer,
    bg: Graph,
) -> ARR:
    """Bounds that hold over the whole parameter box (docs/thresholds.md, section 2).

    With the true parameters theta in the box, the healthy nominal residual is
    ``r_n = r(theta_n, y) - r(theta, y)``.  Write ``r = r0 + sum_j g_j(theta) Z_j(y)`` and
    group the terms by shared parameters.  A group whose part is monotone in each of its
    parameters for every y (affine, a power, a monotone function of something monotone)
    has its extremes at the vertices of its box: its bound is exact (one symbol times
    ``|Z|`` for a single function of one parameter; Max/Min over the vertices otherwise).
    Any other group is enclosed term by term: the sum of each term's exact range.
    """
    where = f"{bg.name}: {name} (on {junction})"
    values = _nominal_values(r, params)
    drs = _parameter_derivatives(r, params)
    usyms = list(drs)
    box = {s: (params[s].lower, params[s].upper) for s in usyms}
    # r = r0 + sum_j dep_j Z_j, each dep_j the product of the factors holding parameters
    parts: dict[sp.Expr, sp.Expr] = {}
    if usyms:
        for term in sp.Add.make_args(sp.expand(r)):
            indep, dep = term.as_independent(*usyms, as_Add=False)
            if dep != 1:
                parts[dep] = parts.get(dep, sp.S.Zero) + indep
    parts = {d: z for d, z in parts.items() if z != 0}
    # connected groups of parameters (union-find over the terms' parameter sets)
    root = {s: s for s in usyms}

    def find(s):
        while root[s] != s:
            s = root[s]
        return s

    for dep in parts:
        ps = sorted(dep.free_symbols & set(usyms), key=str)
        for q in ps[1:]:
            root[find(q)] = find(ps[0])
    by_root: dict[sp.Symbol, list[sp.Expr]] = {}
    for dep in parts:
        ps = dep.free_symbols & set(usyms)
        by_root.setdefault(find(next(iter(ps))), []).append(dep)
    sym_terms, low_terms, high_terms, groups = [], [], [], []

    def deviation(ps, g):
        """(dlo, dhi, exact): the range of g(theta) - g(theta_n) over the box of ps."""
        # known parameters inside g (sqrt(Cd N) with N exact) take their values
        gv = g.xreplace({s: sp.Float(values[s]) for s in g.free_symbols - set(ps) if s in values})
        lo, hi, exact = range_of(gv, ps, box, where)
        gn = float(gv.xreplace({p: sp.Float(params[p].nominal) for p in ps}))
        if g in usyms:  # the declared deviations themselves, free of rounding
            return params[g].minus, params[g].plus, True
        return min(lo - gn, 0.0), max(hi - gn, 0.0), exact

    def add_pure(ps, g, Z):
        """r_n gains -(g(theta) - g(theta_n)) Z: (a, low, high, exact) of that term."""
        names = tuple(p.name for p in ps)
        dlo, dhi, exact = deviation(ps, g)
        B = namer.delta(names, g)
        values[B] = max(-dlo, dhi)
        absz = positive_abs(Z, positive)
        sym = B * absz
        if (g in usyms and params[g].symmetric) or math.isclose(-dlo, dhi, rel_tol=1e-12):
            return sym, -sym, sym, exact
        L, U = namer.delta(names, g, "low"), namer.delta(names, g, "high")
        values[L], values[U] = dlo, dhi
        low = -((U + L) * Z + (U - L) * absz) / 2
        return sym, low, -((U + L) * Z - (U - L) * absz) / 2, exact

    def corner_values(p):
        if params[p].symmetric:
            B = namer.delta((p.name,), p)
            values[B] = params[p].bound
            return (p - B, p + B)
        L, U = namer.delta((p.name,), p, "low"), namer.delta((p.name,), p, "high")
        values[L], values[U] = params[p].minus, params[p].plus
        return (p + L, p + U)

    def add_corners(ps, part):
        """Exact range of part over the vertices: r_n = part(theta_n) - part(theta)."""
        devs = [part - part.xreplace(c) for c in _corners(ps, [corner_values(p) for p in ps])]
        return Max(*[sp.Abs(d) for d in devs]), Min(*devs), Max(*devs)

    def add_mixed(ps, part):
        """Vertices of the parameters part is monotone in, intervals for the others.

        The worst case over the box sits at a vertex of the monotone parameters M (for any
        value of the others O); at each such vertex, part is a sum of functions of O times
        signals, each with its exact range over O: ``part_c in [mid - rad, mid + rad]``.
        None when no parameter is monotone, or a function of O holds signals.
        """
        mono = [p for p in ps if _monotone_in(part, p, *box[p])]
        other = [p for p in ps if p not in mono]
        if not mono or not other or 2 ** len(mono) > MAX_CORNERS:
            return None
        centres, radii = [], []
        for c in _corners(mono, [corner_values(p) for p in mono]):
            terms: dict[sp.Expr, sp.Expr] = {}
            for term in sp.Add.make_args(sp.expand(part.xreplace(c))):
                indep, dep = term.as_independent(*other, as_Add=False)
                terms[dep] = terms.get(dep, sp.S.Zero) + indep
            mid, rad = sp.S.Zero, sp.S.Zero
            for dep, z in terms.items():
                if dep == 1:
                    mid += z
                    continue
                if signal_atoms(dep):
                    return None
                dps = sorted(dep.free_symbols & set(other), key=str)
                names = tuple(p.name for p in dps)
                dlo, dhi, _ = deviation(dps, dep)
                L, U = namer.delta(names, dep, "low"), namer.delta(names, dep, "high")
                values[L], values[U] = dlo, dhi
                mid += (dep + (L + U) / 2) * z
                rad += (U - L) / 2 * positive_abs(z, positive)
            centres.append(part - mid)
            radii.append(rad)
        a = Max(*[sp.Abs(d) + q for d, q in zip(centres, radii, strict=True)])
        low = Min(*[d - q for d, q in zip(centres, radii, strict=True)])
        high = Max(*[d + q for d, q in zip(centres, radii, strict=True)])
        return a, low, high

    def add_first_order(ps, part):
        """sum_p Delta_p |d part/dp| at the nominal values: the linearised bound."""
        a, lows, highs = sp.S.Zero, [], []
        for p in ps:
            h = sp.diff(part, p)
            absh = positive_abs(h, positive)
            B = namer.delta((p.name,), p)
            values[B] = params[p].bound
            if params[p].symmetric:
                lows.append(-B * absh)
                highs.append(B * absh)
            else:
                L, U = namer.delta((p.name,), p, "low"), namer.delta((p.name,), p, "high")
                values[L], values[U] = params[p].minus, params[p].plus
                lows.append(-((U + L) * h + (U - L) * absh) / 2)
                highs.append(-((U + L) * h - (U - L) * absh) / 2)
            a += B * absh
        return a, sp.Add(*lows), sp.Add(*highs)

    for rt in sorted(by_root, key=str):
        deps = by_root[rt]
        ps = sorted({s for d in deps for s in d.free_symbols & set(usyms)}, key=str)
        part = sp.Add(*[d * parts[d] for d in deps])
        pure = all(not signal_atoms(d) for d in deps)
        monotone = all(_monotone_in(part, p, *box[p]) for p in ps)
        if len(deps) == 1 and pure:  # one function: exact where its range is
            *bound, exact = add_pure(ps, deps[0], parts[deps[0]])
            method = "exact" if exact else "enclosure"
        elif monotone and 2 ** len(ps) <= MAX_CORNERS:
            bound, method = add_corners(ps, part), "exact"
        else:

            def enclosable(d):
                dps = sorted(d.free_symbols & set(usyms), key=str)
                return not signal_atoms(d) or (
                    all(_monotone_factor(d, p, *box[p]) for p in dps)
                    and 2 ** len(dps) <= MAX_CORNERS
                )

            bad = [d for d in deps if not enclosable(d)]
            if bad:
                # no enclosure known for a term non-monotone in a parameter and holding
                # signals (a pole of the law may sit inside the box): first order, flagged
                warnings.warn(
                    f"{where}: the term {bad[0] * parts[bad[0]]} is not monotone in its "
                    "parameters and no enclosure of it is known: the bound of "
                    f"{', '.join(map(str, ps))} is first order (ARR.first_order)",
                    stacklevel=4,
                )
                bound, method = add_first_order(ps, part), "first-order"
            else:
                shares = []
                for d in deps:
                    dps = sorted(d.free_symbols & set(usyms), key=str)
                    if not signal_atoms(d):
                        shares.append(add_pure(dps, d, parts[d])[:3])
                    else:
                        shares.append(add_corners(dps, d * parts[d]))
                bound = tuple(sp.Add(*x) for x in zip(*shares, strict=True))
                mixed = add_mixed(ps, part)
                if mixed is not None:  # both enclose the range: take the tighter
                    bound = (
                        Min(bound[0], mixed[0]),
                        Max(bound[1], mixed[1]),
                        Min(bound[2], mixed[2]),
                    )
                method = "enclosure"
        thr, low_g, high_g = bound
        sym_terms.append(thr)
        low_terms.append(low_g)
        high_terms.append(high_g)
        names = tuple(p.name for p in ps)
        groups.append(ParameterGroup(names, method, part, thr, _box(ps, params)))
    meas, meas_terms = measurement_bound(
        r, positive, bounded, namer, values, params, f"{bg.name}: {name} (on {junction})"
    )
    a = sp.Add(*sym_terms) + meas
    low, high = sp.Add(*low_terms) - meas, sp.Add(*high_terms) + meas
    # the same thresholds, whose |.| no longer re-simplify at each later substitution
    a, low, high = frozen_abs(a), frozen_abs(low), frozen_abs(high)
    return ARR(
        name=name,
        junction=junction,
        residual=r,
        threshold=a,
        threshold_low=low,
        threshold_high=high,
        parameter_terms=dict(drs),
        measurement_terms=meas_terms,
        values=values,
        support=tuple(sorted(support)),
        first_order=any(g.method == "first-order" for g in groups),
        uncertain_part=sp.Add(*[sp.Symbol(f"delta_{s.name}") * s * d for s, d in drs.items()]),
        bounds=_meanings(namer, values, a, low, high),
        groups=tuple(groups),
    )
