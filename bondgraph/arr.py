"""Analytical Redundancy Relations from the diagnostic bond graph, with BG-LFT thresholds.

The graph is read in derivative causality with its sensors dualised (a flow sensor imposes
its measured flow, an effort sensor its measured effort); the propagation of
:mod:`bondgraph.causality` computes every variable it can from the known ones (inputs,
measured signals and their derivatives), using the balance of a sensed junction only when
nothing else can go on.  Every equation whose variables are then all known without having
been used is an ARR: ``r(u, y, dy/dt, ..., theta) = 0`` when the system behaves as its model.

Uncertain parameters: with the true parameters theta anywhere in the box of their
intervals, the healthy nominal residual is ``r_n = r(theta_n, y) - r(theta, y)``, and the
threshold bounds it over the whole box (``bounds="exact"``, the default): the residual is
split into groups of parameters that share terms, a group monotone in each of its
parameters (powers, ``1/theta^k``, products of parameters, monotone functions inside a law)
is bounded exactly at the vertices of its box, any other by the sum of its terms' exact
ranges, an enclosure (:attr:`ARR.groups`, :attr:`ARR.conservativeness`).  For an ARR linear
in each parameter this is the classical BG-LFT bound ``sum_theta Delta_theta |dr/dtheta|``,
the same terms that the expanded LFT graph of :mod:`bondgraph.lft` produces as the
coefficients of its fictitious inputs ``w``.  ``bounds="first-order"`` keeps that
linearised form for every ARR, flagged :attr:`ARR.first_order` where a healthy system can
exceed it.  Sensor errors add ``sum_y zeta_y |dr/dy|``.  What each bound symbol stands for is
data (:attr:`ARR.bounds`), never parsed from its name.  See ``docs/thresholds.md``.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> arrs = dc_motor_joint().arrs()
>>> [a.junction for a in arrs]
['je', 'jm']
>>> arrs[0].residual
-K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)
>>> arrs[0].threshold
Delta_K*Abs(omega(t)) + Delta_La*Abs(Derivative(i(t), t)) + Delta_Ra*Abs(i(t))
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import sympy as sp

from bondgraph.causality import Causality, assign_causality
from bondgraph.elements import Sensor, t
from bondgraph.errors import DerivationError
from bondgraph.graph import Graph
from bondgraph.uncertainty import Uncertain

__all__ = [
    "ARR",
    "BOUNDS",
    "ARRSet",
    "ParameterBound",
    "ParameterGroup",
    "SensorBound",
    "derive_arrs",
    "graph_namer",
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


def _signal_atoms(expr: sp.Expr) -> dict[tuple[str, int], sp.Expr]:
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


def _positive(expr: sp.Expr, positive: Mapping[sp.Symbol, sp.Symbol]) -> sp.Expr:
    """|expr| simplified: the mapped parameters are positive and signals are real."""
    real = {
        atom: sp.Dummy(f"s{k}", real=True) for k, atom in enumerate(_signal_atoms(expr).values())
    }
    # derivatives first, so that i(t) inside Derivative(i(t), t) is not replaced alone
    ders = {a: d for a, d in real.items() if isinstance(a, sp.Derivative)}
    plain = {a: d for a, d in real.items() if not isinstance(a, sp.Derivative)}
    e = expr.xreplace(ders).xreplace(plain).xreplace(positive)
    back = {v: k for k, v in positive.items()}
    back.update({d: a for a, d in real.items()})
    return sp.Abs(e).xreplace(back)


def _real_diff(r: sp.Expr, atom: sp.Expr) -> sp.Expr:
    """dr/d(atom) with the signals real (sign(y) differentiates to 0 almost everywhere).

    ``sympy.diff`` by a function of time leaves ``Derivative(sign(y(t)), y(t))`` unevaluated;
    with real symbols in its place it gives DiracDelta, which is 0 but at one point.
    """
    atoms = _signal_atoms(r)
    real = {a: sp.Dummy(f"y{k}", real=True) for k, a in enumerate(atoms.values())}
    ders = {a: d for a, d in real.items() if isinstance(a, sp.Derivative)}
    plain = {a: d for a, d in real.items() if not isinstance(a, sp.Derivative)}
    e = r.xreplace(ders).xreplace(plain)
    g = sp.diff(e, real[atom]).replace(sp.DiracDelta, lambda *args: sp.S.Zero)
    return g.xreplace({d: a for a, d in real.items()})


@dataclass(frozen=True)
class ARR:
    """One analytical redundancy relation: the nominal residual and its robust bounds.

    Attributes
    ----------
    name : str
        ``ARR1``, ``ARR2``, ... in derivation order.
    junction : str
        The element whose equation is redundant (a junction balance, usually).
    residual : sympy.Expr
        The nominal residual r_n; measured signals and inputs are functions of time.
    threshold : sympy.Expr
        The symmetric bound a >= 0: ``|r_n| <= a`` when healthy.
    threshold_low, threshold_high : sympy.Expr
        The interval form ``threshold_low <= r_n <= threshold_high`` (asymmetric bounds).
    parameter_terms : dict of sympy.Symbol to sympy.Expr
        ``h_theta = dr/dtheta`` for every uncertain parameter theta (``dr/d(1/theta)`` for a
        parameter that enters as ``1/theta``, a conductance, whose bound is then exact).
    measurement_terms : dict of (str, int) to sympy.Expr
        ``dr/dy^(k)`` for every bounded sensor signal y and derivative order k.
    values : dict of sympy.Symbol to float
        Numbers for the symbols of the bounds (``Delta_*``, ``zeta_*``) and the parameters.
    support : tuple of str
        The elements whose equations the ARR was built from (its structural support).
    first_order : bool
        True when the bound of some parameter group is first order, so that it may be
        exceeded inside the box: with ``bounds="first-order"``, a parameter entering r
        nonlinearly (other than as 1/theta) or two multiplying each other; by default, only
        a group with no known enclosure (a warning says which).
    bounds : dict of sympy.Symbol to ParameterBound or SensorBound
        What each bound symbol of the thresholds stands for (names are only for display).
    groups : tuple of ParameterGroup
        The parameter groups of the threshold and how each is bounded.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint().arrs()["ARR2"]
    >>> arr.signals, [str(p) for p in arr.parameters]
    (('i', 'omega'), ['Jm', 'Jz', 'K', 'N', 'fm'])
    """

    name: str
    junction: str
    residual: sp.Expr
    threshold: sp.Expr
    threshold_low: sp.Expr
    threshold_high: sp.Expr
    parameter_terms: dict
    measurement_terms: dict
    values: dict
    support: tuple[str, ...]
    sensitive_to: tuple[str, ...] = ()
    first_order: bool = False
    uncertain_part: sp.Expr = sp.S.Zero
    bounds: dict = field(default_factory=dict)
    groups: tuple = ()

    @property
    def bound_method(self) -> str:
        """``"exact"``, ``"enclosure"`` or ``"first-order"``: the weakest of the groups'.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[1].bound_method
        'exact'
        """
        methods = {g.method for g in self.groups}
        for m in ("first-order", "enclosure"):
            if m in methods:
                return m
        return "exact"

    @cached_property
    def conservativeness(self) -> float:
        """Ratio of the threshold's parameter part to the worst case found on a grid.

        Measured at 64 random signal points (uniform in [-2, 2], fixed seed) on a grid of
        the box (up to 4096 points, vertices included); the largest ratio over the points
        and the groups.  1.0 for exact groups by construction; for an enclosure, how much
        it gives away; below 1 only for a first-order bound that is exceeded.  See
        :func:`measure_conservativeness` for other points.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[0].conservativeness
        1.0
        """
        return max(
            (measure_conservativeness(self, g) for g in self.groups if g.method != "exact"),
            default=1.0,
        )

    @property
    def signals(self) -> tuple[str, ...]:
        """The names of the measured signals and inputs the residual reads."""
        return tuple(sorted({n for n, _ in _signal_atoms(self.residual)}))

    @property
    def derivative_orders(self) -> dict[str, int]:
        """The highest derivative order of each signal in the residual."""
        out: dict[str, int] = {}
        for n, k in _signal_atoms(self.residual):
            out[n] = max(out.get(n, 0), k)
        return out

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        """The parameter symbols of the residual, sorted by name."""
        return tuple(sorted(self.residual.free_symbols - {t}, key=str))

    def numeric(self, expr: sp.Expr | None = None) -> sp.Expr:
        """``expr`` (the threshold by default) with the numbers of :attr:`values` put in.

        Derivative noise bounds (``zeta_*_d1``...) depend on how derivatives are estimated
        and stay symbolic.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[0].numeric()
        0.5*Abs(i(t)) + 0.004*Abs(omega(t)) + 0.005*Abs(Derivative(i(t), t))
        """
        expr = self.threshold if expr is None else expr
        return expr.xreplace({k: sp.Float(v) for k, v in self.values.items()})

    def _latex_rows(self) -> str:
        r = sp.latex(self.residual)
        a = sp.latex(self.threshold)
        return (
            rf"r_{{\mathrm{{{self.name}}}}} &= {r} \\ "
            rf"a_{{\mathrm{{{self.name}}}}} &= {a}"
        )

    def to_latex(self) -> str:
        """``r = ...`` and ``a = ...`` as a LaTeX ``aligned`` block."""
        return rf"\begin{{aligned}} {self._latex_rows()} \end{{aligned}}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"

    def __str__(self) -> str:
        return f"{self.name} (on {self.junction}): r = {self.residual}\n    a = {self.threshold}"


@dataclass
class ARRSet(Sequence):
    """The ARRs of a model: iterable, indexable by position and by name.

    Attributes
    ----------
    model : str
    unmonitored : tuple of str
        Elements that no ARR monitors (outside every ARR's structural support).
    non_redundant_sensors : tuple of str
        Sensors that gave no ARR of their own.
    causality : Causality
        The diagnostic (derivative-causality) reading the ARRs came from.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arrs = dc_motor_joint().arrs()
    >>> len(arrs), arrs.names
    (2, ('ARR1', 'ARR2'))
    """

    model: str
    arrs: list[ARR]
    unmonitored: tuple[str, ...]
    non_redundant_sensors: tuple[str, ...]
    causality: Causality
    graph: Graph = field(repr=False, default=None)

    def __getitem__(self, key):
        if isinstance(key, str):
            for a in self.arrs:
                if a.name == key:
                    return a
            raise KeyError(f"{self.model}: no ARR named {key!r} (have {', '.join(self.names)})")
        return self.arrs[key]

    def __len__(self) -> int:
        return len(self.arrs)

    def __iter__(self) -> Iterator[ARR]:
        return iter(self.arrs)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.arrs)

    @cached_property
    def signature(self):
        """The fault signature matrix (see :mod:`bondgraph.signature`)."""
        from bondgraph.signature import FaultSignatureMatrix

        return FaultSignatureMatrix.from_arrs(self)

    def evaluate(self, data, **options):
        """Residuals, thresholds and alarms on sampled data (see :mod:`bondgraph.evaluation`)."""
        from bondgraph.evaluation import evaluate

        return evaluate(self, data, **options)

    def to_latex(self) -> str:
        """Every ARR's ``r`` and ``a`` in one LaTeX ``aligned`` block."""
        rows = r" \\ ".join(a._latex_rows() for a in self.arrs)
        return rf"\begin{{aligned}} {rows} \end{{aligned}}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"

    def __str__(self) -> str:
        lines = [f"{len(self)} ARR(s) of {self.model}:"]
        lines += ["  " + str(a).replace("\n", "\n  ") for a in self.arrs]
        if self.unmonitored:
            lines.append("  not monitored: " + ", ".join(self.unmonitored))
        return "\n".join(lines)

    __repr__ = __str__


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


@dataclass(frozen=True)
class ParameterGroup:
    """Uncertain parameters bounded together, and how.

    Attributes
    ----------
    parameters : tuple of str
        Parameters that share terms of the residual (a connected group).
    method : str
        ``"exact"`` (the bound is the worst case over the box), ``"enclosure"`` (a verified
        bound, never below the worst case, possibly above it) or ``"first-order"``.
    part : sympy.Expr
        ``S(theta, y)``, the terms of the residual that hold these parameters.
    threshold : sympy.Expr
        The group's share of ``a`` (its bound on ``|S(theta_n, y) - S(theta, y)|``).
    box : tuple of (str, float, float, float)
        ``(name, nominal, lower, upper)`` per parameter.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> [(g.parameters, g.method) for g in dc_motor_joint().arrs()[0].groups]
    [(('K',), 'exact'), (('La',), 'exact'), (('Ra',), 'exact')]
    """

    parameters: tuple[str, ...]
    method: str
    part: sp.Expr
    threshold: sp.Expr
    box: tuple[tuple[str, float, float, float], ...] = ()


class _Namer:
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


def graph_namer(bg: Graph) -> _Namer:
    """The namer of one graph's bound symbols, order-0 sensor and parameter names first.

    Reserving ``zeta_<sensor>`` for every bounded sensor and ``Delta_<param>`` for every
    uncertain parameter first keeps those names whatever other sensor or parameter names
    exist (a sensor ``i_d1`` keeps ``zeta_i_d1``; the derivative bound of ``i`` then gets
    another name).
    """
    taken = set(bg.elements) | {s.name for s in bg.parameters()}
    namer = _Namer(taken)
    for s in sorted(bg.of_type(Sensor), key=lambda s: s.name):
        if s.bound:
            namer.zeta(s.name, 0)
    for s, v in sorted(bg.parameters().items(), key=lambda kv: kv[0].name):
        if isinstance(v, Uncertain):
            namer.delta((s.name,), s)
    return namer


def _support(caus: Causality, eq_index: int) -> set[str]:
    prop = caus.propagation
    seen_eq: set[int] = set()
    owners: set[str] = set()
    stack = [eq_index]
    while stack:
        k = stack.pop()
        if k in seen_eq:
            continue
        seen_eq.add(k)
        eq = prop.equations[k]
        owners.add(eq.owner)
        for var in eq.variables:
            by = prop.computed_by.get(var)
            if by is not None:
                stack.append(by)
    return owners


#: The ways a threshold can bound the parameter deviations (``derive_arrs(bounds=...)``).
BOUNDS = ("exact", "first-order")

#: Most corners of a parameter group's box evaluated for an exact bound (2**6).
MAX_CORNERS = 64


def derive_arrs(bg: Graph, *, bounds: str = "exact") -> ARRSet:
    """Derive the ARRs of ``bg`` with their BG-LFT thresholds.

    Parameters
    ----------
    bg : Graph
    bounds : {"exact", "first-order"}
        ``"exact"`` (the default): every threshold is at least the worst case of
        ``|r(theta_n, y) - r(theta, y)|`` over the parameter box, exactly that worst case
        where the dependency is monotone (see :class:`ParameterGroup` for each group's
        method).  ``"first-order"``: ``sum |dr/dtheta| Delta_theta``, the linearised bound
        of the BG-LFT literature, which a nonlinear dependency can exceed at the box's
        corners (:attr:`ARR.first_order` says where).

    Returns
    -------
    ARRSet

    Raises
    ------
    DerivationError
        The graph has no sensor, or its sensors add no redundancy (naming them), a law
        that the diagnosis must invert cannot be inverted (naming the element), a relation
        holds between inputs alone (naming them), or a parameter-only function of a law is
        unbounded over its box (a pole inside it, naming the ARR and the parameters).

    Warns
    -----
    UserWarning
        A group's part is not monotone in a parameter and holds signals, so that no
        enclosure of it is known: its bound is first order (``ARR.first_order``).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> derive_arrs(dc_motor_joint(), bounds="first-order")[0].first_order
    False
    """
    if bounds not in BOUNDS:
        raise DerivationError(f"{bg.name}: bounds must be one of {BOUNDS}, got {bounds!r}")
    sensors = bg.of_type(Sensor)
    if not sensors:
        raise DerivationError(f"{bg.name}: the model has no sensor, so it has no ARR")
    caus = assign_causality(bg, "derivative")
    prop = caus.propagation
    params = bg.parameters()
    positive = _positive_parameters(params)
    bounded = {s.name: s.bound for s in sensors if s.bound}
    sensor_names = {s.name for s in sensors}
    namer = graph_namer(bg)
    tears = list(caus.tears)
    arrs: list[ARR] = []
    supports: list[set[str]] = []
    for k in prop.redundant:
        eq = prop.equations[k]
        r = eq.residual(prop.values)
        if tears:
            r = r.doit()
        if any(r.has(s) for s in tears):
            continue  # the loop closed through this relation but it was not needed
        if r == 0:
            continue
        atoms = _signal_atoms(r)
        if not atoms:
            raise DerivationError(
                f"{bg.name}: the {eq.role} equation of {eq.owner!r} reduces to {r} = 0, a "
                "relation between parameters and constant sources that no measurement "
                "enters: the model is inconsistent there (a source or a sensor is missing)"
            )
        if not {n for n, _ in atoms} & sensor_names:
            inputs = ", ".join(sorted({n for n, _ in atoms}))
            raise DerivationError(
                f"{bg.name}: the {eq.role} equation of {eq.owner!r} reduces to {r} = 0, a "
                f"relation between the inputs {inputs} alone that no measurement enters: "
                "the sources impose one variable twice (a causal conflict), so the model "
                "constrains its inputs instead of being diagnosable there"
            )
        name = f"ARR{len(arrs) + 1}"
        supports.append(_support(caus, k))
        owner = eq.owner
        if isinstance(bg[owner], Sensor):  # a redundant measurement: report its junction
            owner = bg.bonds_of(owner)[0].other(owner)
        robust = _robust if bounds == "exact" else _robust_first_order
        arrs.append(robust(name, owner, r, params, positive, bounded, supports[-1], namer, bg))
    if not arrs:
        raise DerivationError(
            f"{bg.name}: the sensors {', '.join(s.name for s in sensors)} add no redundancy "
            "(every measurement is needed to compute an unknown): there is no ARR"
        )
    monitored = set().union(*supports)
    unmonitored = tuple(el.name for el in bg if el.name not in monitored)
    sensed_by = {s.name: bg.bonds_of(s.name)[0].other(s.name) for s in sensors}
    non_redundant = tuple(
        s
        for s, j in sensed_by.items()
        if not any(a.junction in (j, s) for a in arrs)
        and not any(
            sp.Function(s) in {f.func for f in a.residual.atoms(sp.core.function.AppliedUndef)}
            for a in arrs
        )
    )
    result = ARRSet(bg.name, arrs, unmonitored, non_redundant, caus, bg)
    for i, a in enumerate(result.arrs):
        object.__setattr__(a, "sensitive_to", result.signature.sensitive_to(a.name))
        result.arrs[i] = a
    return result


def _positive_parameters(params: Mapping[sp.Symbol, object]) -> dict[sp.Symbol, sp.Symbol]:
    """A positive dummy for every parameter with a positive (nominal) value, to simplify |.|."""
    return {
        s: sp.Dummy(s.name, positive=True)
        for s, v in params.items()
        if isinstance(v, Uncertain | float | int) and float(getattr(v, "nominal", v)) > 0
    }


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


def _measurement_bound(
    r: sp.Expr,
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    namer: _Namer,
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
    atoms = {k: a for k, a in sorted(_signal_atoms(r).items()) if k[0] in bounded}
    meas_terms: dict[tuple[str, int], sp.Expr] = {}
    zetas: dict[sp.Expr, sp.Symbol] = {}
    for (sig, order), atom in atoms.items():
        g = _real_diff(r, atom)
        if g == 0:
            continue
        meas_terms[(sig, order)] = g
        z = namer.zeta(sig, order)
        if order == 0:  # derivative bounds depend on how derivatives are estimated
            values[z] = bounded[sig]
        zetas[atom] = z
    if not zetas:
        return sp.S.Zero, meas_terms
    box = _SensorBox(params or {}, positive, zetas, namer, values)
    pieces, rest = _power_pieces(r, set(zetas))
    meas = sp.S.Zero
    for (x, p, odd), (c, coeffs) in pieces.items():
        meas += box.sup(c) * _power_deviation(x, p, odd, box.spread(coeffs))
    left = set(_signal_atoms(rest).values())
    for atom, z in zetas.items():
        g = _real_diff(rest, atom) if atom in left else sp.S.Zero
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
            meas += z * _positive(g, positive)
            continue
        meas += z * (sup + dev)
    return meas, meas_terms


def _power_pieces(r: sp.Expr, bounded: set[sp.Expr]) -> tuple[dict, sp.Expr]:
    """Split off the terms ``c(theta) h(x)`` with h a nonlinear power of one linear x.

    ``h = sign(x)^s |x|^a x^q`` (:func:`_power_base`) and x a linear combination of signals
    (with numeric coefficients) that reads a bounded sensor.  Returns ``{(x, p, odd): (c,
    {atom: coefficient in x})}`` and the rest of r (r itself when nothing is split off).
    """
    pieces: dict = {}
    rest = []
    terms = sp.Add.make_args(sp.expand(r))
    for term in terms:
        atoms = list(_signal_atoms(term).values())
        c, h = term.as_independent(*atoms, as_Add=False) if atoms else (term, sp.S.One)
        shape = _power_base(h)
        x = shape[0] if shape else None
        if x is None or h == x or not (set(_signal_atoms(x).values()) & bounded):
            rest.append(term)
            continue
        ats = _signal_atoms(x).values()
        coeffs = {a: _real_diff(x, a) for a in ats}
        offset = x - sp.Add(*[k * a for a, k in coeffs.items()])
        if not all(k.is_number for k in coeffs.values()) or _signal_atoms(sp.expand(offset)):
            rest.append(term)
            continue
        key = shape
        old = pieces.get(key, (sp.S.Zero, coeffs))[0]
        pieces[key] = (old + c, coeffs)
    if not pieces:
        return pieces, r
    return pieces, sp.Add(*rest)


def _power_base(h: sp.Expr) -> tuple[sp.Expr, sp.Expr, bool] | None:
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


def _power_deviation(x: sp.Expr, p: sp.Expr, odd: bool, spread: sp.Expr) -> sp.Expr:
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


class _SensorBox:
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
        ps = self.uncertain(e)
        if not ps:
            return _positive(e, self.positive)
        box = {p: self.params[p].interval for p in ps}
        ex = sp.expand(e)
        if all(_monotone_in(ex, p, *box[p]) for p in ps) and 2 ** len(ps) <= MAX_CORNERS:
            ends = [self.corner(p) for p in ps]
            cands = []
            for idx in itertools.product((0, 1), repeat=len(ps)):
                # the vertex theta -+ Delta as a positive symbol where its interval is > 0
                dums, back = {}, {}
                for p, k in zip(ps, idx, strict=True):
                    num = (self.params[p].lower, self.params[p].upper)[k]
                    d = sp.Dummy(p.name, positive=True) if num > 0 else sp.Dummy(p.name)
                    dums[p], back[d] = d, ends[ps.index(p)][k]
                cands.append(_positive(e.xreplace(dums), self.positive).xreplace(back))
            if not _signal_atoms(e):  # the worst vertex by its number
                nums = {k: sp.Float(v) for k, v in self.values.items()}
                try:
                    return max(cands, key=lambda c: float(c.xreplace(nums).xreplace(nums)))
                except TypeError:  # a symbol without a number: every vertex
                    pass
            return Max(*cands)
        if not _signal_atoms(e):
            fixed = {s: sp.Float(self.values[s]) for s in e.free_symbols - set(ps)}
            lo, hi, _ = _range_of(e.xreplace(fixed), ps, box, "a sensor term")
            return sp.Float(max(abs(lo), abs(hi)))
        return self.magnitude(e, split=True)

    def magnitude(self, e: sp.Expr, split: bool = False) -> sp.Expr | None:
        """A bound on ``|e(theta, y_m)|`` over the box, by sums and products of bounds."""
        if not self.uncertain(e):
            return _positive(e, self.positive)
        if not _signal_atoms(e) and not split:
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
        if isinstance(e, sp.sin | sp.cos | sp.sign | sp.tanh):
            return sp.S.One
        m, d = self.magnitude(e), self.deviation(e)
        return None if m is None or d is None else m + d

    def spread(self, coeffs: Mapping[sp.Expr, sp.Expr]) -> sp.Expr:
        """How far ``sum c_a y_a`` moves over the sensor intervals: ``sum |c_a| zeta_a``."""
        return sp.Add(*[abs(c) * self.zetas[a] for a, c in coeffs.items() if a in self.zetas])

    def deviation(self, e: sp.Expr) -> sp.Expr | None:
        """A bound on ``|e(theta, y) - e(theta, y_m)|`` over the sensor intervals."""
        if not any(a in self.zetas for a in _signal_atoms(e).values()):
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


def _uncertain_symbols(r: sp.Expr, params: Mapping[sp.Symbol, object]) -> list[sp.Symbol]:
    return [
        s
        for s in sorted(r.free_symbols, key=str)
        if isinstance(params.get(s), Uncertain) and sp.diff(r, s) != 0
    ]


def _robust_first_order(
    name: str,
    junction: str,
    r: sp.Expr,
    params: Mapping[sp.Symbol, object],
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    support: set[str],
    namer: _Namer,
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
    uncertain_syms = _uncertain_symbols(r, params)
    for k, s in enumerate(uncertain_syms):
        ds = sp.diff(r, s)
        if any(ds.has(o) for o in uncertain_syms[k + 1 :]):
            first_order = True  # products of deviations are left out of the bound
    for s in uncertain_syms:
        v = params[s]
        h = sp.diff(r, s)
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
        absh = _positive(h, positive)
        sym_terms.append(B * absh)
        # r_n = -h d with d in [L, U]
        low_terms.append(-((U + L) * h + (U - L) * absh) / 2 if not symmetric else -B * absh)
        high_terms.append(-((U + L) * h - (U - L) * absh) / 2 if not symmetric else B * absh)
        uncertain += sp.Symbol(f"delta_{s.name}") * s * sp.diff(r, s)
        method = "first-order" if first_order or h.has(s) else "exact"
        groups.append(ParameterGroup((s.name,), method, g * h, B * absh, _box([s], params)))
    meas, meas_terms = _measurement_bound(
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


def _meanings(namer: _Namer, values: Mapping[sp.Symbol, float], *exprs: sp.Expr) -> dict:
    used = set(values).union(*(e.free_symbols for e in exprs))
    return {s: m for s, m in namer.meaning.items() if s in used}


def _box(syms, params) -> tuple[tuple[str, float, float, float], ...]:
    return tuple((s.name, params[s].nominal, params[s].lower, params[s].upper) for s in syms)


# --- exact and enclosing bounds over the parameter box (docs/thresholds.md, section 2) ------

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


def _range_of(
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


def _robust(
    name: str,
    junction: str,
    r: sp.Expr,
    params: Mapping[sp.Symbol, object],
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    support: set[str],
    namer: _Namer,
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
    usyms = _uncertain_symbols(r, params)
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
        lo, hi, exact = _range_of(gv, ps, box, where)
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
        absz = _positive(Z, positive)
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
                if _signal_atoms(dep):
                    return None
                dps = sorted(dep.free_symbols & set(other), key=str)
                names = tuple(p.name for p in dps)
                dlo, dhi, _ = deviation(dps, dep)
                L, U = namer.delta(names, dep, "low"), namer.delta(names, dep, "high")
                values[L], values[U] = dlo, dhi
                mid += (dep + (L + U) / 2) * z
                rad += (U - L) / 2 * _positive(z, positive)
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
            absh = _positive(h, positive)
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
        pure = all(not _signal_atoms(d) for d in deps)
        monotone = all(_monotone_in(part, p, *box[p]) for p in ps)
        if len(deps) == 1 and pure:  # one function: exact where its range is
            *bound, exact = add_pure(ps, deps[0], parts[deps[0]])
            method = "exact" if exact else "enclosure"
        elif monotone and 2 ** len(ps) <= MAX_CORNERS:
            bound, method = add_corners(ps, part), "exact"
        else:

            def enclosable(d):
                dps = sorted(d.free_symbols & set(usyms), key=str)
                return not _signal_atoms(d) or (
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
                    if not _signal_atoms(d):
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
    meas, meas_terms = _measurement_bound(
        r, positive, bounded, namer, values, params, f"{bg.name}: {name} (on {junction})"
    )
    a = sp.Add(*sym_terms) + meas
    low, high = sp.Add(*low_terms) - meas, sp.Add(*high_terms) + meas
    return ARR(
        name=name,
        junction=junction,
        residual=r,
        threshold=a,
        threshold_low=low,
        threshold_high=high,
        parameter_terms={s: sp.diff(r, s) for s in usyms},
        measurement_terms=meas_terms,
        values=values,
        support=tuple(sorted(support)),
        first_order=any(g.method == "first-order" for g in groups),
        uncertain_part=sp.Add(*[sp.Symbol(f"delta_{s.name}") * s * sp.diff(r, s) for s in usyms]),
        bounds=_meanings(namer, values, a, low, high),
        groups=tuple(groups),
    )


def measure_conservativeness(
    arr: ARR,
    group: ParameterGroup,
    points: Mapping[sp.Expr, np.ndarray] | None = None,
    *,
    grid: int = 4096,
    seed: int = 0,
) -> float:
    """How far one group's bound lies above the worst case found on a grid of its box.

    Returns ``max over the signal points of a_group / max over the grid of
    |S(theta_n, y) - S(theta, y)|``: at least 1 for a valid bound (the grid's worst case is
    at most the true one), 1 when the bound is exact.

    Parameters
    ----------
    arr : ARR
    group : ParameterGroup
        One of ``arr.groups``.
    points : mapping of signal atom to array, optional
        Values of the group's signals (``i(t)``, ``Derivative(i(t), t)``...); by default 64
        random points, uniform in [-2, 2].
    grid : int
        About how many points of the box to try (vertices and the nominal point included).
    seed : int
        Seed of the random signal points.

    Returns
    -------
    float

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint().arrs()[0]
    >>> round(measure_conservativeness(arr, arr.groups[0]), 9)
    1.0
    """
    atoms = {**_signal_atoms(group.part), **_signal_atoms(group.threshold)}
    # derivatives first, so that i(t) inside Derivative(i(t), t) is not replaced alone
    order = sorted(atoms.values(), key=lambda a: not isinstance(a, sp.Derivative))
    dummies = {a: sp.Dummy(f"y{k}") for k, a in enumerate(order)}
    syms = [sp.Symbol(n) for n in group.parameters]
    own = set(syms)
    nums = {k: sp.Float(v) for k, v in arr.values.items()}
    part = group.part
    for a in order:
        part = part.xreplace({a: dummies[a]})
    thr = group.threshold
    for a in order:
        thr = thr.xreplace({a: dummies[a]})
    part = part.xreplace({k: v for k, v in nums.items() if k not in own})
    thr = thr.xreplace(nums)
    ys = list(dummies.values())
    f_part = sp.lambdify([*syms, *ys], part, "numpy")
    f_thr = sp.lambdify(ys, thr, "numpy")
    rng = np.random.default_rng(seed)
    if points is None:
        vals = [rng.uniform(-2.0, 2.0, 64) for _ in ys]
    else:
        vals = [np.asarray(points[a], dtype=float) for a in order]
    n = len(vals[0]) if vals else 1
    ys_vals = [v.reshape(1, -1) for v in vals]
    k = max(2, round(grid ** (1 / max(1, len(syms)))))
    axes = [np.union1d(np.linspace(lo, hi, k), [nom]) for _, nom, lo, hi in group.box]
    mesh = [m.reshape(-1, 1) for m in np.meshgrid(*axes, indexing="ij")]
    nominal = [np.full((1, 1), nom) for _, nom, _, _ in group.box]
    with np.errstate(all="ignore"):
        s_n = np.broadcast_to(f_part(*nominal, *ys_vals), (1, n))
        s_g = np.broadcast_to(f_part(*mesh, *ys_vals), (mesh[0].shape[0], n))
        worst = np.nanmax(np.abs(s_g - s_n), axis=0)
        a = np.broadcast_to(np.asarray(f_thr(*ys_vals), dtype=float).reshape(-1), (n,))
        ok = np.isfinite(worst) & np.isfinite(a) & (worst > 1e-12 * np.nanmax(worst))
        ratio = a[ok] / worst[ok]
    return float(ratio.max()) if ratio.size else 1.0
