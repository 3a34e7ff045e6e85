"""Explicit state equations from the integral-causality reading of a bond graph.

States are named after their elements: ``p_<I>`` (momentum of an I), ``q_<C>``
(displacement of a C) and ``x_<sensor>`` (the displacement a position sensor integrates).
Dependent storages (derivative causality) bring the time derivative of other states into the
balances; the state derivatives are then solved for together, one strongly connected group
at a time (``docs/causality.md``), which gives the reflected inertia Jm + Jz/N^2 of a rigid
load behind a gear.

Examples
--------
>>> from bondgraph import BondGraph, Se, One, R, I
>>> bg = BondGraph("rl")
>>> for el in (Se("V", 1.0), One("j"), R("R1", 2.0), I("L1", 0.1)):
...     _ = bg.add(el)
>>> for a, b in [("V", "j"), ("j", "R1"), ("j", "L1")]:
...     _ = bg.connect(a, b)
>>> se = bg.state_equations()
>>> se.states, se.rhs
([p_L1], [V - R1*p_L1/L1])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import sympy as sp
from sympy.solvers.solveset import NonlinearError

from bondgraph.causality import Causality, assign_causality
from bondgraph.elements import Source, TwoPort, diff_real, t
from bondgraph.errors import CausalityError, DerivationError
from bondgraph.graph import Graph

__all__ = ["StateEquations", "state_equations"]


@dataclass
class StateEquations:
    """dx/dt = f(x, u, p, t) and y = h(x, u, p, t) as sympy objects.

    Attributes
    ----------
    states : list of sympy.Symbol
        The state variables, named after their elements.
    rhs : list of sympy.Expr
        dx/dt for each state, over states, input symbols, parameters and ``t``.
    outputs : dict of str to sympy.Expr
        The true value of each sensor's signal.
    inputs : list of str
        Names of the known inputs (modulated sources without a law).
    parameters : dict of sympy.Symbol to value
        Every parameter with its declared value (None when symbolic).
    state_elements : dict of str to str
        The element each state belongs to.
    causality : Causality
        The integral-causality reading the equations came from.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> se = dc_motor_joint().state_equations()
    >>> [str(s) for s in se.states]
    ['p_La', 'p_Jm']
    """

    graph_name: str
    states: list[sp.Symbol]
    rhs: list[sp.Expr]
    outputs: dict[str, sp.Expr]
    inputs: list[str]
    parameters: dict[sp.Symbol, object]
    state_elements: dict[str, str]
    causality: Causality
    input_symbols: dict[str, sp.Symbol] = field(default_factory=dict)

    def output_derivative(self, name: str) -> sp.Expr:
        """The exact time derivative of output ``name`` along the state equations.

        Raises :class:`DerivationError` if it needs the derivative of an input.
        """
        y = self.outputs[name]
        d = sp.Add(*[diff_real(y, x) * f for x, f in zip(self.states, self.rhs, strict=True)])
        d += diff_real(y, t)
        for u, sym in self.input_symbols.items():
            if y.has(sym):
                raise DerivationError(
                    f"the derivative of output {name!r} needs the derivative of input {u!r}"
                )
        return d

    @property
    def is_linear(self) -> bool:
        """True when f and h are linear in the states and inputs."""
        vars_ = [*self.states, *self.input_symbols.values()]
        exprs = [*self.rhs, *self.outputs.values()]
        try:
            return all(sp.Poly(e, *vars_).total_degree() <= 1 for e in exprs if e != 0) and not any(
                e.has(t) for e in exprs
            )
        except sp.PolynomialError:
            return False

    def linear_matrices(self) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix, sp.Matrix]:
        """(A, B, C, D) with dx/dt = A x + B u and y = C x + D u, for a linear graph.

        Outputs are in the order of :attr:`outputs`, inputs in the order of :attr:`inputs`.
        """
        if not self.is_linear:
            raise DerivationError(f"{self.graph_name}: the state equations are not linear")
        u = [self.input_symbols[n] for n in self.inputs]
        x = self.states
        f = sp.Matrix(self.rhs)
        h = sp.Matrix(list(self.outputs.values()))
        A = f.jacobian(x) if x else sp.zeros(0, 0)
        B = f.jacobian(u) if u else sp.zeros(len(x), 0)
        Cm = h.jacobian(x) if x else sp.zeros(len(h), 0)
        D = h.jacobian(u) if u else sp.zeros(len(h), 0)
        return A, B, Cm, D

    def to_latex(self) -> str:
        """The state and output equations as a LaTeX ``aligned`` block."""
        rows = [
            rf"\dot{{{sp.latex(x)}}} &= {sp.latex(f)}"
            for x, f in zip(self.states, self.rhs, strict=True)
        ]
        rows += [rf"{sp.latex(sp.Symbol(n))} &= {sp.latex(h)}" for n, h in self.outputs.items()]
        return r"\begin{aligned}" + r" \\ ".join(rows) + r"\end{aligned}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"

    def __str__(self) -> str:
        lines = [f"state equations of {self.graph_name}:"]
        lines += [f"  d{x}/dt = {f}" for x, f in zip(self.states, self.rhs, strict=True)]
        lines += [f"  {n} = {h}" for n, h in self.outputs.items()]
        return "\n".join(lines)


def _solve_state_derivatives(dx: dict[sp.Expr, sp.Expr], graph_name: str) -> dict[sp.Expr, sp.Expr]:
    """Solve dx_i = F_i(x, u, dx) for dx, one strongly connected group at a time."""
    deriv = {x: sp.Derivative(x, t) for x in dx}
    of_derivative = {d: x for x, d in deriv.items()}
    graph = nx.DiGraph()
    graph.add_nodes_from(dx)
    for x, f in dx.items():
        for d in f.atoms(sp.Derivative):
            if d in of_derivative:
                graph.add_edge(of_derivative[d], x)  # x needs that state's derivative
    solved: dict[sp.Expr, sp.Expr] = {}
    cond = nx.condensation(graph)
    for comp in nx.topological_sort(cond):
        members = sorted(cond.nodes[comp]["members"], key=str)
        syms = [sp.Dummy(f"d{x.func.__name__}") for x in members]
        rep = {deriv[x]: s for x, s in zip(members, syms, strict=True)}
        rep.update({deriv[x]: v for x, v in solved.items()})
        eqs = [s - dx[x].xreplace(rep) for x, s in zip(members, syms, strict=True)]
        try:
            A, b = sp.linear_eq_to_matrix(eqs, syms)
        except NonlinearError as exc:
            names = ", ".join(str(x.func) for x in members)
            raise DerivationError(
                f"{graph_name}: the state derivatives of {names} enter nonlinearly"
            ) from exc
        if A.det() == 0:
            names = ", ".join(str(x.func) for x in members)
            raise DerivationError(f"{graph_name}: the state derivatives of {names} are singular")
        sol = A.LUsolve(b) if len(members) > 1 else sp.Matrix([b[0] / A[0, 0]])
        for x, v in zip(members, sol, strict=True):
            # no simplify: it is very slow on coupled rigid-body terms, and the compiled
            # evaluator shares common subexpressions anyway
            solved[x] = v if len(members) > 1 else sp.factor_terms(v)
    return solved


def state_equations(bg: Graph) -> StateEquations:
    """Derive the explicit state equations and sensor outputs of ``bg``.

    Parameters
    ----------
    bg : Graph

    Returns
    -------
    StateEquations

    Raises
    ------
    CausalityError
        A causal conflict or an unsolvable algebraic loop.
    DerivationError
        State derivatives that cannot be solved for.
    """
    caus = assign_causality(bg, "integral")
    values = caus.values
    prop = caus.propagation
    owner = {
        var[3:]: prop.equations[prop.computed_by[var]].owner
        for var in values
        if var.startswith("dx:")
    }
    # states in the order their elements were added to the graph
    position = {name: k for k, name in enumerate(bg.elements)}
    order = sorted(owner, key=lambda x: (position[owner[x]], x))
    dx = {sp.Function(x)(t): values[f"dx:{x}"] for x in order}
    outputs = {var[2:]: expr for var, expr in values.items() if var.startswith("y:")}
    # modulated laws may read sensor signals: replace them by the true outputs, in the order
    # of their dependencies; a sensor whose value depends on its own signal is a loop
    sensor_fns = {sp.Function(n)(t): n for n in outputs}
    deps = nx.DiGraph()
    deps.add_nodes_from(outputs)
    for n, h in outputs.items():
        for f in h.atoms(sp.core.function.AppliedUndef):
            if f in sensor_fns:
                deps.add_edge(sensor_fns[f], n)
    try:
        sensor_order = list(nx.topological_sort(deps))
    except nx.NetworkXUnfeasible:
        cycle = [a for a, _ in nx.find_cycle(deps)]
        loop = {sp.Function(c)(t) for c in cycle}
        readers = sorted(
            el.name
            for el in bg.of_type(TwoPort, Source)
            if any(
                law is not None and law.atoms(sp.core.function.AppliedUndef) & loop
                for law in (getattr(el, "modulus_law", None), getattr(el, "law", None))
            )
        )
        raise CausalityError(
            f"{bg.name}: the measured signal(s) {', '.join(cycle)} feed a modulated law "
            f"({', '.join(readers) or 'a modulus'}) that sets their own value: an algebraic "
            "loop through the modulation; measure the modulating signal elsewhere"
        ) from None
    resolved: dict[sp.Expr, sp.Expr] = {}
    for n in sensor_order:
        outputs[n] = outputs[n].xreplace(resolved)
        resolved[sp.Function(n)(t)] = outputs[n]
    dx = {k: v.xreplace(resolved) for k, v in dx.items()}
    solved = _solve_state_derivatives(dx, bg.name)
    inputs = [el.input_signal for el in bg.of_type(Source) if el.input_signal]
    for expr in [*solved.values(), *outputs.values()]:
        ders = sorted({str(d.expr) for d in expr.atoms(sp.Derivative)})
        if ders:
            raise DerivationError(
                f"{bg.name}: the state equations need the time derivative of {', '.join(ders)}: "
                "a storage element in derivative causality is driven directly by a source "
                "(give it a resistance in series, or make the source a state)"
            )
    plain = {x: sp.Symbol(x.func.__name__) for x in dx}
    plain.update({sp.Function(u)(t): sp.Symbol(u) for u in inputs})
    states = [plain[x] for x in dx]
    rhs = [solved[x].xreplace(plain) for x in dx]
    outs = {n: h.xreplace(plain) for n, h in outputs.items()}
    for expr in [*rhs, *outs.values()]:
        stray = [a for a in expr.atoms(sp.core.function.AppliedUndef)]
        if stray:
            raise DerivationError(
                f"{bg.name}: the state equations read signal(s) "
                f"{', '.join(sorted(map(str, stray)))} that no sensor or input provides"
            )
    state_el = {x: owner[x] for x in order}
    return StateEquations(
        graph_name=bg.name,
        states=states,
        rhs=rhs,
        outputs=outs,
        inputs=inputs,
        parameters=bg.parameters(),
        state_elements=state_el,
        causality=caus,
        input_symbols={u: sp.Symbol(u) for u in inputs},
    )
