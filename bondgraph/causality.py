"""Causality: SCAP run as a propagation over the graph's equations.

Every causal reading of a bond graph is the same set of equations (junction balances,
constitutive laws, TF and GY relations, sensor relations) together with a *matching* that
gives each equation the one variable it computes; the causal strokes are that matching
drawn on the bonds (``docs/causality.md``).  :func:`assign_causality` builds the matching
the way SCAP assigns strokes:

1. sources (and, for diagnosis, the dualised sensors) impose their variable, and the
   consequences are propagated through junctions, TFs, GYs and Rs as far as they are forced;
2. storage elements are taken one at a time in their preferred causality (integral for
   simulation); one that propagation has already forced is *dependent* (derivative causality);
   in diagnosis every storage is in derivative causality;
3. if unknowns remain, an R is given a causality by *tearing* one of its variables; the
   equations that close the loop later solve for the tear (a linear algebraic loop is solved
   symbolically, a nonlinear one is reported with its elements).

An equation whose variables are all known before it is used is over-determined: a causal
conflict in simulation, an ARR candidate in diagnosis.

Examples
--------
>>> from bondgraph import BondGraph, Se, One, R, I
>>> bg = BondGraph("rl")
>>> for el in (Se("V", 1.0), One("j"), R("R1", 2.0), I("L1", 0.1)):
...     _ = bg.add(el)
>>> for a, b in [("V", "j"), ("j", "R1"), ("j", "L1")]:
...     _ = bg.connect(a, b)
>>> print(bg.causality())
causality of rl (integral):
  bond 1 V -> j: effort set by V
  bond 2 j -> R1: effort set by R1
  bond 3 j -> L1: effort set by j
  storages: L1 integral
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import sympy as sp

from bondgraph.elements import (
    C,
    De,
    Df,
    I,
    IField,
    Junction,
    One,
    R,
    Sensor,
    Source,
    TwoPort,
    diff_real,
    t,
)
from bondgraph.errors import CausalityError
from bondgraph.graph import Bond, Graph
from bondgraph.symbols import memo

__all__ = ["Causality", "Equation", "assign_causality", "build_equations"]

Var = str
Solver = Callable[[Mapping[Var, sp.Expr]], sp.Expr]


def e_(b: Bond | int) -> Var:
    """Name of the effort variable of a bond."""
    return f"e{b if isinstance(b, int) else b.index}"


def f_(b: Bond | int) -> Var:
    """Name of the flow variable of a bond."""
    return f"f{b if isinstance(b, int) else b.index}"


def state_function(prefix: str, name: str) -> sp.Expr:
    """A state variable as a function of time, e.g. ``p_La(t)``."""
    return sp.Function(f"{prefix}_{name}")(t)


@dataclass(frozen=True)
class Equation:
    """One equation of the structural system.

    ``solvers`` maps each variable the equation can compute to a function of the other
    variables' values; ``residual`` gives ``lhs - rhs`` from all of them.
    """

    owner: str
    role: str
    variables: tuple[Var, ...]
    solvers: Mapping[Var, Solver]
    residual: Solver
    priority: int = 0

    def __repr__(self) -> str:
        return f"Equation({self.owner}: {self.role} over {', '.join(self.variables)})"


def _port_sign(bond: Bond, name: str, source: bool = False) -> int:
    """+1 when the bond carries power into a passive element (out of a source)."""
    into = bond.head == name
    return (1 if not into else -1) if source else (1 if into else -1)


# The small expressions of the propagation, memoised in the project's own dicts (not in
# sympy's 1000-entry cache, which a repeated derivation of many joints overflows).


@memo
def _combination(terms: tuple[tuple[sp.Expr, sp.Expr], ...], const: sp.Expr) -> sp.Expr:
    """``sum c v + const`` over the (c, v) of ``terms``."""
    return sp.Add(*[c * x for c, x in terms]) + const


@memo
def _solved(rest: sp.Expr, coeff: sp.Expr) -> sp.Expr:
    """``-rest / coeff``: v from ``coeff v + rest = 0``."""
    return -rest / coeff


@memo
def _difference(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """``a - b``."""
    return a - b


@memo
def _product(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """``a * b``."""
    return a * b


@memo
def _quotient(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """``a / b``."""
    return a / b


def _linear_solvers(coeffs: Mapping[Var, sp.Expr], const: Solver | None = None):
    """Solvers for sum_k c_k v_k + const = 0, solvable for every v_k."""

    def residual(v: Mapping[Var, sp.Expr]) -> sp.Expr:
        terms = tuple((c, v[k]) for k, c in coeffs.items())
        return _combination(terms, const(v) if const else sp.S.Zero)

    def make(var: Var) -> Solver:
        def solve(v: Mapping[Var, sp.Expr]) -> sp.Expr:
            terms = tuple((c, v[k]) for k, c in coeffs.items() if k != var)
            rest = _combination(terms, const(v) if const else sp.S.Zero)
            return _solved(rest, coeffs[var])

        return solve

    return {k: make(k) for k in coeffs}, residual


def _equality(owner: str, role: str, a: Var, b: Var, scale: sp.Expr = sp.S.One) -> Equation:
    """The equation a = scale * b, solvable for either side."""
    return Equation(
        owner,
        role,
        (a, b),
        {a: lambda v: _product(scale, v[b]), b: lambda v: _quotient(v[a], scale)},
        lambda v: _difference(v[a], _product(scale, v[b])),
    )


#: Propagation order: knowns first, then derived ones, then the derivative of a measured
#: displacement (a weaker known than a measured flow), then the balances of sensed junctions.
PRIORITY = {"source": -1, "sensor": -1, "sensor-derivative": 1, "sensed-balance": 2}


def _assign(owner: str, role: str, var: Var, value: Solver, deps: tuple[Var, ...] = ()):
    """The equation var = value(deps), solvable for ``var`` only."""
    prio = PRIORITY.get(role, 0)
    return Equation(
        owner, role, (var, *deps), {var: value}, lambda v: _difference(v[var], value(v)), prio
    )


def build_equations(bg: Graph, mode: str) -> tuple[list[Equation], dict[str, list[Equation]]]:
    """The graph's equations, and the storage equations offered to SCAP step 2 per element.

    ``mode`` is ``"integral"`` (simulation: sensors detect, storages may integrate) or
    ``"derivative"`` (diagnosis: sensors dualised into sources of their measured signal,
    storages in derivative causality only).
    """
    bg.validate()
    diagnosis = mode == "derivative"
    eqs: list[Equation] = []
    storage: dict[str, list[Equation]] = {}
    sensed = {bg.bonds_of(s.name)[0].other(s.name) for s in bg.of_type(Sensor)}
    for el in bg:
        bonds = bg.bonds_of(el.name)
        if isinstance(el, Junction):
            common = f"J:{el.name}"
            along, across = (f_, e_) if isinstance(el, One) else (e_, f_)
            for b in bonds:
                eqs.append(_equality(el.name, "common", along(b), common))
            coeffs = {across(b): sp.Integer(1 if b.head == el.name else -1) for b in bonds}
            solvers, residual = _linear_solvers(coeffs)
            prio = PRIORITY["sensed-balance"] if diagnosis and el.name in sensed else 0
            eqs.append(Equation(el.name, "balance", tuple(coeffs), solvers, residual, prio))
        elif isinstance(el, Source):
            if diagnosis and not el.known:
                continue  # a disturbance: its variable stays unknown to the diagnosis
            b = bonds[0]
            s = _port_sign(b, el.name, source=True)
            out = el.output
            if el.imposes == "effort":
                eqs.append(_assign(el.name, "source", e_(b), lambda v, out=out: out))
            else:
                eqs.append(_assign(el.name, "source", f_(b), lambda v, out=out, s=s: s * out))
        elif isinstance(el, R):
            b = bonds[0]
            s = _port_sign(b, el.name)
            ev, fv = e_(b), f_(b)

            def r_effort(v, el=el, fv=fv, s=s):
                return el.effort_of(s * v[fv])

            def r_flow(v, el=el, ev=ev, s=s):
                return s * el.flow_of(v[ev])

            eqs.append(
                Equation(
                    el.name,
                    "law",
                    (ev, fv),
                    {ev: r_effort, fv: r_flow},
                    lambda v, ev=ev, r_effort=r_effort: v[ev] - r_effort(v),
                )
            )
        elif isinstance(el, I | C):
            b = bonds[0]
            s = _port_sign(b, el.name)
            ev, fv = e_(b), f_(b)
            if isinstance(el, I):
                x = state_function("p", el.name)

                def deriv(v, el=el, fv=fv, s=s):
                    return diff_real(el.momentum_of_flow(s * v[fv]), t)

                derivative = _assign(el.name, "storage", ev, deriv, (fv,))
                integral = [
                    _assign(
                        el.name,
                        "storage",
                        fv,
                        lambda v, el=el, x=x, s=s: s * el.flow_of_momentum(x),
                    ),
                    _assign(
                        el.name, "state", f"dx:{x.func.__name__}", lambda v, ev=ev: v[ev], (ev,)
                    ),
                ]
            else:
                x = state_function("q", el.name)

                def deriv(v, el=el, ev=ev, s=s):
                    return s * diff_real(el.displacement_of_effort(v[ev]), t)

                derivative = _assign(el.name, "storage", fv, deriv, (ev,))
                integral = [
                    _assign(
                        el.name, "storage", ev, lambda v, el=el, x=x: el.effort_of_displacement(x)
                    ),
                    _assign(
                        el.name,
                        "state",
                        f"dx:{x.func.__name__}",
                        lambda v, fv=fv, s=s: s * v[fv],
                        (fv,),
                    ),
                ]
            if diagnosis:
                eqs.append(derivative)
            else:
                storage[el.name] = ([integral[0].variables[0]], [derivative], integral)
        elif isinstance(el, TwoPort):
            (b1,) = [b for b in bonds if b.head == el.name]
            (b2,) = [b for b in bonds if b.tail == el.name]
            m = el.modulus
            if el.kind in ("TF", "MTF"):
                eqs.append(_equality(el.name, "flow", f_(b1), f_(b2), m))
                eqs.append(_equality(el.name, "effort", e_(b2), e_(b1), m))
            else:
                eqs.append(_equality(el.name, "port1", e_(b1), f_(b2), m))
                eqs.append(_equality(el.name, "port2", e_(b2), f_(b1), m))
        elif isinstance(el, Sensor):
            b = bonds[0]
            zero_var, meas_var = (e_(b), f_(b)) if isinstance(el, Df) else (f_(b), e_(b))
            eqs.append(_assign(el.name, "no-power", zero_var, lambda v: sp.Integer(0)))
            y = el.signal
            integral = isinstance(el, Df) and el.integral
            junction = b.other(el.name)
            if diagnosis:
                val = sp.diff(y, t) if integral else y
                role = "sensor-derivative" if integral else "sensor"
                eqs.append(_assign(el.name, role, meas_var, lambda v, val=val: val))
                if integral:
                    eqs.append(_assign(el.name, "sensor", f"X:{junction}", lambda v, y=y: y))
            elif integral:
                eqs.append(
                    _assign(
                        el.name,
                        "output",
                        f"y:{el.name}",
                        lambda v, x=f"X:{junction}": v[x],
                        (f"X:{junction}",),
                    )
                )
            else:
                eqs.append(
                    _assign(
                        el.name, "output", f"y:{el.name}", lambda v, m=meas_var: v[m], (meas_var,)
                    )
                )
        elif isinstance(el, IField):
            ports = [b for b in bonds if b.head == el.name]
            flows = [f_(b) for b in ports]
            disp = [f"X:{b.tail}" for b in ports]
            derivative = []
            for k, b in enumerate(ports):

                def lagrange(v, el=el, k=k, flows=flows, disp=disp):
                    return el.lagrange_forces([v[f] for f in flows], [v[x] for x in disp])[k]

                derivative.append(_assign(el.name, "storage", e_(b), lagrange, (*flows, *disp)))
            if diagnosis:
                eqs.extend(derivative)
            else:
                storage[el.name] = (flows, derivative, _ifield_integral(el, ports, flows, disp))
        else:  # pragma: no cover - new element kinds must be added here
            raise CausalityError(f"element {el.name!r} of kind {el.kind} has no equations")
    if not diagnosis:
        # a 1-junction whose displacement is read (by an encoder or an I-field) integrates it
        for j in sorted(
            {v[2:] for eq in eqs for v in eq.variables if v.startswith("X:")}
            | {
                v[2:]
                for eqs_ in storage.values()
                for group in eqs_[1:]
                for eq in group
                for v in eq.variables
                if v.startswith("X:")
            }
        ):
            x = state_function("x", j)
            eqs.append(_assign(j, "source", f"X:{j}", lambda v, x=x: x))
            eqs.append(
                _assign(
                    j, "state", f"dx:{x.func.__name__}", lambda v, c=f"J:{j}": v[c], (f"J:{j}",)
                )
            )
    return eqs, storage


def _ifield_integral(el: IField, ports, flows, disp) -> list[Equation]:
    """Hamiltonian form: f = M(q)^-1 p and dp_k/dt = e_k + v^T (dM/dq_k) v / 2."""
    moms = [state_function("p", f"{el.name}_{c}") for c in el.coordinates]
    qs = el.coordinate_symbols
    Minv = el.mass_matrix.inv()
    out = []
    for k in range(len(ports)):

        def velocity(v, k=k):
            q = [v[x] for x in disp]
            return (Minv.xreplace(dict(zip(qs, q, strict=True))) * sp.Matrix(moms))[k]

        out.append(_assign(el.name, "storage", flows[k], velocity, tuple(disp)))
    for k, b in enumerate(ports):
        dM = sp.diff(el.mass_matrix, qs[k])

        def dp(v, k=k, b=b, dM=dM):
            q = dict(zip(qs, [v[x] for x in disp], strict=True))
            vel = sp.Matrix([v[f] for f in flows])
            return v[e_(b)] + (vel.T * sp.Matrix(dM.xreplace(q)) * vel)[0, 0] / 2

        out.append(
            _assign(el.name, "state", f"dx:{moms[k].func.__name__}", dp, (e_(b), *flows, *disp))
        )
    return out


@dataclass
class _Propagation:
    """Forward propagation of known variables through equations (the matching)."""

    equations: list[Equation]
    values: dict[Var, sp.Expr] = field(default_factory=dict)
    computed_by: dict[Var, int] = field(default_factory=dict)
    used: set[int] = field(default_factory=set)
    redundant: list[int] = field(default_factory=list)
    order: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._by_var: dict[Var, list[int]] = {}
        self._unknown: list[int] = []
        self._heap: list[tuple[int, int, int]] = []
        self._seq = 0
        for k in range(len(self.equations)):
            self._index(k)

    def _index(self, k: int) -> None:
        eq = self.equations[k]
        for var in eq.variables:
            self._by_var.setdefault(var, []).append(k)
        self._unknown.append(sum(1 for var in eq.variables if var not in self.values))
        self._check(k)

    def add(self, eq: Equation) -> int:
        self.equations.append(eq)
        k = len(self.equations) - 1
        self._index(k)
        return k

    def _check(self, k: int) -> None:
        if k in self.used:
            return
        n = self._unknown[k]
        if n == 0:
            if k not in self.redundant:
                self.redundant.append(k)
        elif n == 1:
            # FIFO within a priority: breadth-first from the knowns, i.e. shortest causal
            # paths, which keeps each ARR in its simplest form
            self._seq += 1
            heapq.heappush(self._heap, (self.equations[k].priority, self._seq, k))

    def know(self, var: Var, expr: sp.Expr, by: int | None = None) -> None:
        self.values[var] = expr
        if by is not None:
            self.computed_by[var] = by
        for k in self._by_var.get(var, ()):
            self._unknown[k] -= 1
            self._check(k)

    def run(self) -> None:
        while self._heap:
            _, _, k = heapq.heappop(self._heap)
            if k in self.used or self._unknown[k] != 1:
                continue
            eq = self.equations[k]
            (var,) = [v for v in eq.variables if v not in self.values]
            if var not in eq.solvers:
                continue  # cannot compute it this way; may become redundant later
            self.used.add(k)
            self.order.append(k)
            self.know(var, eq.solvers[var](self.values), by=k)

    def unknown_variables(self) -> set[Var]:
        return {v for eq in self.equations for v in eq.variables if v not in self.values}


@dataclass
class Causality:
    """A causal reading of a bond graph: which equation computes which variable.

    Attributes
    ----------
    graph : Graph
    mode : str
        ``"integral"`` (simulation) or ``"derivative"`` (diagnosis).
    effort_setter : dict of int to str
        For each bond, the element at the end that imposes its effort.
    storage : dict of str to str
        ``"integral"`` or ``"derivative"`` for each storage element.
    dependent : list of str
        Storages forced into derivative causality by the others (simulation).
    loops : list of list of str
        The elements of each algebraic loop that was solved (their R was torn).
    redundant : list of Equation
        Over-determined equations: ARR candidates in diagnosis.

    Examples
    --------
    >>> from bondgraph import BondGraph, MSe, One, R, Df
    >>> bg = BondGraph("r"); _ = [bg.add(x) for x in (MSe("U"), One("j"), R("R1", 1.0), Df("i"))]
    >>> _ = [bg.connect(a, b) for a, b in [("U", "j"), ("j", "R1"), ("j", "i")]]
    >>> bg.causality("derivative").effort_setter[3]
    'j'
    """

    graph: Graph
    mode: str
    propagation: _Propagation
    storage: dict[str, str]
    dependent: list[str]
    loops: list[list[str]]
    tears: dict[sp.Expr, Var]
    effort_setter: dict[int, str] = field(default_factory=dict)

    @property
    def values(self) -> dict[Var, sp.Expr]:
        """Every computed variable as an expression of the knowns."""
        return self.propagation.values

    @property
    def redundant(self) -> list[Equation]:
        return [self.propagation.equations[k] for k in self.propagation.redundant]

    def setter(self, bond: int) -> str:
        """The element that imposes the effort on bond ``bond`` (by index)."""
        return self.effort_setter[bond]

    def __str__(self) -> str:
        lines = [f"causality of {self.graph.name} ({self.mode}):"]
        for b in self.graph.bonds:
            who = self.effort_setter.get(b.index, "?")
            lines.append(f"  bond {b.index} {b.tail} -> {b.head}: effort set by {who}")
        if self.storage:
            lines.append("  storages: " + ", ".join(f"{k} {v}" for k, v in self.storage.items()))
        if self.dependent:
            lines.append("  dependent storages: " + ", ".join(self.dependent))
        for loop in self.loops:
            lines.append("  algebraic loop through: " + ", ".join(loop))
        return "\n".join(lines)

    __repr__ = __str__

    def _repr_pretty_(self, p, cycle):  # IPython
        p.text(str(self))


def _conflict_message(bg: Graph, prop: _Propagation, k: int) -> str:
    eq = prop.equations[k]
    sources = []
    for var in eq.variables:
        by = prop.computed_by.get(var)
        if by is not None:
            owner = prop.equations[by].owner
            if owner != eq.owner and owner not in sources:
                sources.append(owner)
    el = bg[eq.owner]
    where = (
        f"{el.kind}-junction {el.name!r}" if isinstance(el, Junction) else f"{el.kind} {el.name!r}"
    )
    return (
        f"causal conflict at {where}: {', '.join(repr(s) for s in sources) or 'its neighbours'} "
        f"over-determine{'s' if len(sources) == 1 else ''} its {eq.role} equation"
    )


def _solve_tears(
    bg: Graph,
    prop: _Propagation,
    tears: dict[sp.Expr, Var],
    closures: list[int],
    strict: bool = True,
) -> tuple[dict[sp.Expr, sp.Expr], list[int]]:
    """Solve the loop-closing equations for the tear variables and substitute back.

    Returns the solution and the closing equations used.  With ``strict=False``
    (diagnosis), closures through a derivative are not loops and are left alone.
    """
    syms = list(tears)
    residuals = [prop.equations[k].residual(prop.values) for k in closures]
    names = sorted(
        {prop.equations[k].owner for k in closures} | {tears[s].split(":")[-1] for s in syms}
    )
    if not strict:
        algebraic = [
            (k, r)
            for k, r in zip(closures, residuals, strict=True)
            if not any(r.has(sp.Derivative(s, t)) for s in syms)
        ]
        closures = [k for k, _ in algebraic]
        residuals = [r for _, r in algebraic]
        used = {s for r in residuals for s in syms if r.has(s)}
        syms = [s for s in syms if s in used]
        if not closures or len(closures) != len(syms):
            return {}, []  # not loops: the torn part is simply not determined (unmonitored)
    for r in residuals:
        if any(r.has(sp.Derivative(s, t)) for s in syms):
            raise CausalityError(
                "loop through " + ", ".join(names) + " is closed through a derivative: "
                "it is not an algebraic loop (a storage element is missing its state)"
            )
    dummies = [sp.Dummy(f"tear{i}") for i in range(len(syms))]
    rep = dict(zip(syms, dummies, strict=True))
    eqs = [sp.expand(r.xreplace(rep)) for r in residuals]
    linear = all(sp.Poly(e, *dummies).total_degree() <= 1 for e in eqs if e.is_polynomial(*dummies))
    linear = linear and all(e.is_polynomial(*dummies) for e in eqs)
    if not linear:
        raise CausalityError(
            "nonlinear algebraic loop through " + ", ".join(names) + ": cannot solve it "
            "symbolically; break it with a small storage element"
        )
    sol = sp.solve(eqs, dummies, dict=True)
    if len(sol) != 1 or len(sol[0]) != len(dummies):
        raise CausalityError(
            "singular algebraic loop through " + ", ".join(names) + ": the loop equations "
            "do not determine its variables"
        )
    back = {s: sp.simplify(sol[0][d]) for s, d in zip(syms, dummies, strict=True)}
    for var, expr in list(prop.values.items()):
        prop.values[var] = expr.xreplace(back)
    return back, closures


def assign_causality(bg: Graph, mode: str = "integral") -> Causality:
    """Assign causality by SCAP (see the module docstring) and return the matching.

    Parameters
    ----------
    bg : Graph
    mode : {"integral", "derivative"}
        Integral preference for simulation; derivative preference with dualised sensors
        for diagnosis.

    Raises
    ------
    CausalityError
        A causal conflict (naming the junction or element and the elements that conflict),
        or an algebraic loop that cannot be solved (naming its elements).
    """
    if mode not in ("integral", "derivative"):
        raise CausalityError(f"unknown causality mode {mode!r}: use 'integral' or 'derivative'")
    diagnosis = mode == "derivative"
    eqs, storage_eqs = build_equations(bg, mode)
    prop = _Propagation(list(eqs))
    prop.run()
    if prop.redundant and not diagnosis:
        raise CausalityError(_conflict_message(bg, prop, prop.redundant[0]))
    storage: dict[str, str] = {}
    dependent: list[str] = []
    # one-port storages first, I-fields last: a rigid arm behind gears then becomes the
    # dependent storage and the motors keep their states (no symbolic M(q)^-1 needed)
    order = sorted(storage_eqs, key=lambda n: isinstance(bg[n], IField))
    for name in order:
        port_vars, derivative, integral = storage_eqs[name]
        known = [v in prop.values for v in port_vars]
        if any(known) and not all(known):
            raise CausalityError(
                f"IField {name!r} would need mixed causality (some ports imposed, some not): "
                "not supported; make every port dependent or none"
            )
        if all(known):
            storage[name] = "derivative"
            dependent.append(name)
            for eq in derivative:
                prop.add(eq)
        else:
            storage[name] = "integral"
            for eq in integral:
                prop.add(eq)
        prop.run()
        if prop.redundant:
            raise CausalityError(_conflict_message(bg, prop, prop.redundant[0]))
    if diagnosis:
        storage = {el.name: "derivative" for el in bg.of_type(I, C, IField)}
    tears: dict[sp.Expr, Var] = {}
    loops: list[list[str]] = []
    n_before = len(prop.redundant)
    for el in bg.of_type(R):
        b = bg.bonds_of(el.name)[0]
        if e_(b) in prop.values or f_(b) in prop.values:
            continue
        tear = sp.Function(f"tear_{el.name}")(t)
        tears[tear] = f_(b) + ":" + el.name
        prop.know(f_(b), tear)
        prop.run()
    if tears:
        closures = [
            k
            for k in prop.redundant[n_before:]
            if any(prop.equations[k].residual(prop.values).has(s) for s in tears)
        ]
        if len(closures) < len(tears) and not diagnosis:
            names = ", ".join(v.split(":")[1] for v in tears.values())
            raise CausalityError(f"the causality of {names} is not determined by the graph")
        # prefer closing loops with unsensed equations: sensed balances are the ARRs
        closures.sort(key=lambda k: prop.equations[k].priority)
        chosen = closures[: len(tears)]
        back, used = _solve_tears(bg, prop, tears, chosen, strict=not diagnosis)
        for k in used:
            prop.redundant.remove(k)
            prop.used.add(k)
        if used:
            loops.append(
                sorted(
                    {prop.equations[k].owner for k in used} | {tears[s].split(":")[1] for s in back}
                )
            )
    if not diagnosis:
        left = sorted(prop.unknown_variables())
        if left:
            raise CausalityError(f"variables {', '.join(left)} of {bg.name} are not determined")
    caus = Causality(bg, mode, prop, storage, dependent, loops, tears)
    caus.effort_setter = _strokes(bg, prop, diagnosis)
    return caus


def _strokes(bg: Graph, prop: _Propagation, diagnosis: bool) -> dict[int, str]:
    out: dict[int, str] = {}
    for b in bg.bonds:
        by = prop.computed_by.get(e_(b))
        owner = prop.equations[by].owner if by is not None else None
        if diagnosis:
            el = bg[b.tail] if isinstance(bg[b.tail], Sensor) else bg[b.head]
            if isinstance(el, Df | De):
                meas = f_(b) if isinstance(el, Df) else e_(b)
                mby = prop.computed_by.get(meas)
                dualised = mby is not None and prop.equations[mby].owner == el.name
                if isinstance(el, Df):
                    owner = b.other(el.name) if dualised else el.name
                else:
                    owner = el.name if dualised else b.other(el.name)
        if owner is None:
            by = prop.computed_by.get(f_(b))
            flow_owner = prop.equations[by].owner if by is not None else None
            owner = b.other(flow_owner) if flow_owner in (b.tail, b.head) else "?"
        out[b.index] = owner
    return out
