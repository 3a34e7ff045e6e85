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

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import sympy as sp

from bondgraph.bounds import BOUNDS, first_order_arr, robust_arr
from bondgraph.causality import Causality, assign_causality
from bondgraph.elements import Sensor, t
from bondgraph.errors import DerivationError
from bondgraph.evaluation import Evaluation, evaluate
from bondgraph.graph import Graph
from bondgraph.relation import ARR, ParameterGroup, measure_conservativeness
from bondgraph.signature import FaultSignatureMatrix
from bondgraph.symbols import (
    Abs,
    BoundNamer,
    ParameterBound,
    SensorBound,
    abs_of,
    frozen_abs,
    graph_namer,
    memo,
    positive_parameters,
    signal_atoms,
    signal_symbol,
)

__all__ = [
    "ARR",
    "BOUNDS",
    "ARRSet",
    "ParameterBound",
    "ParameterGroup",
    "SensorBound",
    "derive_arrs",
    "graph_namer",
    "measure_conservativeness",
    "signal_symbol",
]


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
    graph: Graph = field(repr=False)
    #: What evaluation compiles from this set (evaluators, bound expressions), by its
    #: options; owned by :mod:`bondgraph.evaluation`, empty in a copy.
    cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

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
    def signature(self) -> FaultSignatureMatrix:
        """The fault signature matrix (see :mod:`bondgraph.signature`)."""
        return FaultSignatureMatrix.from_arrs(self)

    def evaluate(self, data: Any, **options: Any) -> Evaluation:
        """Residuals, thresholds and alarms on sampled data.

        See :func:`bondgraph.evaluation.evaluate` for ``data`` and ``options``.
        """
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
    positive = positive_parameters(params)
    bounded = {s.name: s.bound for s in sensors if s.bound}
    sensor_names = {s.name for s in sensors}
    namer = graph_namer(bg)
    tears = list(caus.tears)
    arrs: list[ARR] = []
    supports: list[set[str]] = []
    derived = _Derived(params, positive, bounded, namer)
    for k in prop.redundant:
        eq = prop.equations[k]
        r = eq.residual(prop.values)
        if tears:
            r = r.doit()
        if any(r.has(s) for s in tears):
            continue  # the loop closed through this relation but it was not needed
        if r == 0:
            continue
        atoms = signal_atoms(r)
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
        robust = robust_arr if bounds == "exact" else first_order_arr
        arrs.append(derived(robust, name, owner, r, supports[-1], bg))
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


class _Derived:
    """The ARRs derived so far, by the form of their residual with names taken out.

    Independent copies of one sub-system (the joints of a robot, ``BondGraph.include``
    with suffixes) give residuals that differ only in their names: the parameters and
    signals of one copy for the other's, with the same values, boxes and sensor bounds.
    Such a residual's ARR is the first copy's with the names put back (its bound symbols
    registered in the namer as its own derivation would), not derived again.  The key
    renames the residual's parameters and signals by rank in name order (which the
    derivation's name-sorted choices depend on), so that the two derivations make the
    same choices; a derivation that warns is never reused (its message names the copy).
    """

    def __init__(
        self,
        params: Mapping[sp.Symbol, object],
        positive: Mapping[sp.Symbol, sp.Symbol],
        bounded: Mapping[str, float],
        namer: BoundNamer,
    ) -> None:
        self.params, self.positive, self.bounded, self.namer = params, positive, bounded, namer
        self.seen: dict[Any, tuple[ARR, list[sp.Symbol], list[str]]] = {}

    def _key(
        self, robust: Callable[..., ARR], r: sp.Expr
    ) -> tuple[Any, list[sp.Symbol], list[str]]:
        syms = sorted((s for s in r.free_symbols if s in self.params), key=lambda s: s.name)
        sigs = sorted({n for n, _ in signal_atoms(r)})
        rule: dict[sp.Expr, sp.Expr] = {s: sp.Symbol(f"_p{k:04d}") for k, s in enumerate(syms)}
        rule.update({_signal(n): _signal(f"_s{k:04d}") for k, n in enumerate(sigs)})
        key = (
            robust,
            r.xreplace(rule),
            tuple((self.params[s], s in self.positive) for s in syms),
            tuple(self.bounded.get(n) for n in sigs),
        )
        return key, syms, sigs

    def __call__(
        self,
        robust: Callable[..., ARR],
        name: str,
        owner: str,
        r: sp.Expr,
        support: set[str],
        bg: Graph,
    ) -> ARR:
        import warnings

        try:
            key, syms, sigs = self._key(robust, r)
            hash(key)
        except TypeError:  # a parameter value that cannot be a key: derive it
            key = None
        if key is not None and key in self.seen:
            first, fsyms, fsigs = self.seen[key]
            return self._renamed(first, fsyms, fsigs, syms, sigs, name, owner, r, support)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            arr = robust(
                name, owner, r, self.params, self.positive, self.bounded, support, self.namer, bg
            )
        for w in caught:  # as they came, to the caller's filters
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        if key is not None and not caught:
            self.seen[key] = (arr, syms, sigs)
        return arr

    def _renamed(
        self,
        first: ARR,
        fsyms: list[sp.Symbol],
        fsigs: list[str],
        syms: list[sp.Symbol],
        sigs: list[str],
        name: str,
        owner: str,
        r: sp.Expr,
        support: set[str],
    ) -> ARR:
        """``first`` with its parameters ``fsyms`` and signals ``fsigs`` renamed."""
        rule: dict[sp.Expr, sp.Expr] = dict(zip(fsyms, syms, strict=True))
        rule.update(
            {sp.Symbol(f"delta_{a.name}"): sp.Symbol(f"delta_{b.name}") for a, b in rule.items()}
        )
        rule.update({_signal(a): _signal(b) for a, b in zip(fsigs, sigs, strict=True)})
        names = {a.name: b.name for a, b in zip(fsyms, syms, strict=True)}
        signals = dict(zip(fsigs, sigs, strict=True))
        mine = signal_atoms(r)
        for (n, k), atom in signal_atoms(first.residual).items():
            if k:  # the derivatives as atoms too: rebuilding a Derivative is costly
                rule[atom] = mine[(signals[n], k)]
        # the bound symbols, registered in the order the first copy's were
        for sym, meaning in list(self.namer.meaning.items()):
            if sym not in first.bounds:
                continue
            if isinstance(meaning, SensorBound):
                new = self.namer.zeta(signals.get(meaning.sensor, meaning.sensor), meaning.order)
            else:
                g = _rename(meaning.function, rule, {})
                params = tuple(names.get(n, n) for n in meaning.parameters)
                new = self.namer.delta(params, g, meaning.side)
            if new != sym:
                rule[sym] = new

        # every expression of the ARR renamed at once, memoised on them and the rule: a
        # repeated derivation of many copies renames each copy once, whatever sympy's
        # own cache (1000 entries) still holds
        groups = first.groups
        exprs = (
            first.threshold,
            first.threshold_low,
            first.threshold_high,
            first.uncertain_part,
            *first.parameter_terms.values(),
            *first.measurement_terms.values(),
            *(e for g in groups for e in (g.part, g.threshold)),
        )
        # |.| unevaluated when substituted later where the first copy's are (robust_arr's);
        # a key of the memo, which equal expressions with the other Abs would share
        frozen = any(isinstance(x, Abs) for x in first.threshold.atoms(sp.Abs))
        out = iter(_rename_all(exprs, tuple(rule.items()), frozen))
        a, low, high, uncertain = (next(out) for _ in range(4))
        values = {rule.get(k, k): v for k, v in first.values.items()}
        parameter_terms = {rule.get(k, k): next(out) for k in first.parameter_terms}
        measurement_terms = {(signals.get(n, n), k): next(out) for n, k in first.measurement_terms}
        renamed_groups = tuple(
            ParameterGroup(
                tuple(names.get(n, n) for n in g.parameters),
                g.method,
                next(out),
                next(out),
                tuple((names.get(n, n), *rest) for n, *rest in g.box),
            )
            for g in groups
        )
        used = set(values).union(a.free_symbols, low.free_symbols, high.free_symbols)
        return ARR(
            name=name,
            junction=owner,
            residual=r,
            threshold=a,
            threshold_low=low,
            threshold_high=high,
            parameter_terms=parameter_terms,
            measurement_terms=measurement_terms,
            values=values,
            support=tuple(sorted(support)),
            first_order=first.first_order,
            uncertain_part=uncertain,
            bounds={s: m for s, m in self.namer.meaning.items() if s in used},
            groups=renamed_groups,
        )


def _signal(name: str) -> sp.Expr:
    return sp.Function(name)(t)


@memo
def _rename_all(
    exprs: tuple[sp.Expr, ...], rule: tuple[tuple[sp.Expr, sp.Expr], ...], frozen: bool
) -> tuple[sp.Expr, ...]:
    """Each of ``exprs`` renamed by ``rule`` (:func:`_rename`, one memo of sub-expressions),
    the first three (the thresholds) with :func:`frozen_abs` when ``frozen``."""
    table = dict(rule)
    done: dict[sp.Expr, sp.Expr] = {}
    out = [_rename(e, table, done) for e in exprs]
    if frozen:
        out[:3] = [frozen_abs(e) for e in out[:3]]
    return tuple(out)


def _rename(e: sp.Expr, rule: dict, memo: dict) -> sp.Expr:
    """``e.xreplace(rule)``, with every ``|.|`` rebuilt by sympy's Abs (its sign choice is
    by name, so that the renamed expression is the one a derivation under the new names
    gives; :func:`~bondgraph.symbols.abs_of`, the same expression); ``memo`` holds the
    subexpressions already renamed under the same rule."""
    if e in rule:
        return rule[e]
    if not e.args:
        return e
    done = memo.get(e)
    if done is not None:
        return done
    args = [_rename(a, rule, memo) for a in e.args]
    if isinstance(e, sp.Abs):
        out = abs_of(args[0])
    elif all(a is b for a, b in zip(args, e.args, strict=True)):
        out = e
    else:
        out = e.func(*args)
    memo[e] = out
    return out

