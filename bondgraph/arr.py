"""Analytical Redundancy Relations from the diagnostic bond graph, with BG-LFT thresholds.

The graph is read in derivative causality with its sensors dualised (a flow sensor imposes
its measured flow, an effort sensor its measured effort); the propagation of
:mod:`bondgraph.causality` computes every variable it can from the known ones (inputs,
measured signals and their derivatives), using the balance of a sensed junction only when
nothing else can go on.  Every equation whose variables are then all known without having
been used is an ARR: ``r(u, y, dy/dt, ..., theta) = 0`` when the system behaves as its model.

Uncertain parameters (BG-LFT, METHOD.md section 4): with ``theta = theta_n + d`` and the
deviation ``d`` in ``[L, U]`` (``[-B, B]`` when symmetric), the healthy nominal residual
obeys ``r_n = -sum_theta h_theta d_theta`` with ``h_theta = dr/dtheta`` at the nominal
values, so ``|r_n| <= a = sum_theta B_theta |h_theta| + sum_y zeta_y |dr/dy|``.  The same
``h_theta z`` terms are what the expanded LFT graph of :mod:`bondgraph.lft` produces as the
coefficients of its fictitious inputs ``w``; :func:`bondgraph.lft.lft_arrs` derives them
that way and the tests check that both agree.  A parameter that enters as ``1/theta`` (an R
in conductance causality) is bounded exactly through the deviation of ``1/theta``, whose
interval is asymmetric (METHOD.md section 4).  Other nonlinear parameters, or products of
two uncertain ones, make the bound first order; such ARRs say so (:attr:`ARR.first_order`).

Examples
--------
>>> import sys; sys.path.insert(0, "examples")
>>> from dc_motor import dc_motor_joint
>>> arrs = dc_motor_joint().arrs()
>>> [a.junction for a in arrs]
['je', 'jm']
>>> arrs[0].residual
-K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)
>>> arrs[0].threshold
Delta_K*Abs(omega(t)) + Delta_La*Abs(Derivative(i(t), t)) + Delta_Ra*Abs(i(t))
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import sympy as sp

from bondgraph.causality import Causality, assign_causality
from bondgraph.elements import Sensor, t
from bondgraph.errors import DerivationError
from bondgraph.model import BondGraph
from bondgraph.uncertainty import Uncertain

__all__ = ["ARR", "ARRSet", "derive_arrs", "signal_symbol"]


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
        True when the bound is first order: an uncertain parameter enters r nonlinearly
        (other than as 1/theta) or two of them multiply each other.

    Examples
    --------
    >>> import sys; sys.path.insert(0, "examples")
    >>> from dc_motor import dc_motor_joint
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
        >>> import sys; sys.path.insert(0, "examples")
        >>> from dc_motor import dc_motor_joint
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
    >>> import sys; sys.path.insert(0, "examples")
    >>> from dc_motor import dc_motor_joint
    >>> arrs = dc_motor_joint().arrs()
    >>> len(arrs), arrs.names
    (2, ('ARR1', 'ARR2'))
    """

    model: str
    arrs: list[ARR]
    unmonitored: tuple[str, ...]
    non_redundant_sensors: tuple[str, ...]
    causality: Causality
    graph: BondGraph = field(repr=False, default=None)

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


def _bound_symbols(name: str) -> tuple[sp.Symbol, sp.Symbol, sp.Symbol]:
    return (
        sp.Symbol(f"Delta_{name}"),
        sp.Symbol(f"Delta_{name}_lo"),
        sp.Symbol(f"Delta_{name}_hi"),
    )


def _zeta(name: str, order: int) -> sp.Symbol:
    return sp.Symbol(f"zeta_{name}" if order == 0 else f"zeta_{name}_d{order}")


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


def derive_arrs(bg: BondGraph) -> ARRSet:
    """Derive the ARRs of ``bg`` with their BG-LFT thresholds.

    Parameters
    ----------
    bg : BondGraph

    Returns
    -------
    ARRSet

    Raises
    ------
    DerivationError
        The graph has no sensor, or its sensors add no redundancy (naming them), or a law
        that the diagnosis must invert cannot be inverted (naming the element).
    """
    sensors = bg.of_type(Sensor)
    if not sensors:
        raise DerivationError(f"{bg.name}: the model has no sensor, so it has no ARR")
    caus = assign_causality(bg, "derivative")
    prop = caus.propagation
    params = bg.parameters()
    positive = {
        s: sp.Dummy(s.name, positive=True)
        for s, v in params.items()
        if isinstance(v, Uncertain | float | int) and float(getattr(v, "nominal", v)) > 0
    }
    bounded = {s.name: s.bound for s in sensors if s.bound}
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
        if not _signal_atoms(r):
            raise DerivationError(
                f"{bg.name}: the {eq.role} equation of {eq.owner!r} reduces to {r} = 0, a "
                "relation between parameters and constant sources that no measurement "
                "enters: the model is inconsistent there (a source or a sensor is missing)"
            )
        name = f"ARR{len(arrs) + 1}"
        supports.append(_support(caus, k))
        owner = eq.owner
        if isinstance(bg[owner], Sensor):  # a redundant measurement: report its junction
            owner = bg.bonds_of(owner)[0].other(owner)
        arrs.append(_robust(name, owner, r, params, positive, bounded, supports[-1]))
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


def _robust(
    name: str,
    junction: str,
    r: sp.Expr,
    params: Mapping[sp.Symbol, object],
    positive: Mapping[sp.Symbol, sp.Symbol],
    bounded: Mapping[str, float],
    support: set[str],
) -> ARR:
    values: dict[sp.Symbol, float] = {}
    own = r.free_symbols
    for s, v in params.items():
        if s not in own:
            continue
        if isinstance(v, Uncertain):
            values[s] = v.nominal
        elif isinstance(v, float | int):
            values[s] = float(v)
    sym_terms = []
    low_terms = []
    high_terms = []
    h_terms: dict[sp.Symbol, sp.Expr] = {}
    uncertain = sp.S.Zero
    first_order = False
    uncertain_syms = [
        s
        for s in sorted(r.free_symbols, key=str)
        if isinstance(params.get(s), Uncertain) and sp.diff(r, s) != 0
    ]
    for k, s in enumerate(uncertain_syms):
        ds = sp.diff(r, s)
        if any(ds.has(o) for o in uncertain_syms[k + 1 :]):
            first_order = True  # products of deviations are left out of the bound
    for s in uncertain_syms:
        v = params[s]
        h = sp.diff(r, s)
        B, L, U = _bound_symbols(s.name)
        lo, hi, bound = v.minus, v.plus, v.bound
        symmetric = v.symmetric
        if h.has(s):
            # affine in 1/theta (a conductance), tested structurally, not by simplify (which
            # can take minutes on trigonometric and sign terms): r = r0 + g / theta
            _, dep = sp.expand(r).as_independent(s, as_Add=True)
            g = sp.expand(dep * s)
            if v.nominal > 0 and v.lower > 0 and not g.has(s):
                # exact in the deviation of 1/theta, in [1/(th+U) - 1/th, 1/(th+L) - 1/th]
                h = g
                B, L, U = _bound_symbols(f"inv_{s.name}")
                th = v.nominal
                lo, hi = 1 / (th + v.plus) - 1 / th, 1 / (th + v.minus) - 1 / th
                bound, symmetric = max(-lo, hi), False
            else:
                first_order = True
        h_terms[s] = h
        values[B], values[L], values[U] = bound, lo, hi
        absh = _positive(h, positive)
        sym_terms.append(B * absh)
        # r_n = -h d with d in [L, U]
        low_terms.append(-((U + L) * h + (U - L) * absh) / 2 if not symmetric else -B * absh)
        high_terms.append(-((U + L) * h - (U - L) * absh) / 2 if not symmetric else B * absh)
        uncertain += sp.Symbol(f"delta_{s.name}") * s * sp.diff(r, s)
    meas_terms: dict[tuple[str, int], sp.Expr] = {}
    meas = sp.S.Zero
    for (sig, order), atom in sorted(_signal_atoms(r).items()):
        if sig not in bounded:
            continue
        g = sp.diff(r, atom)
        if g == 0:
            continue
        meas_terms[(sig, order)] = g
        z = _zeta(sig, order)
        if order == 0:  # derivative bounds depend on how derivatives are estimated
            values[z] = bounded[sig]
        meas += z * _positive(g, positive)
    a = sp.Add(*sym_terms) + meas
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
    )
