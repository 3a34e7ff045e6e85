"""Hypothesis strategies for the fuzz tests: bond graphs, valid and broken, and data.

A graph is generated as a *plan* (:class:`GraphPlan`): a list of elements and a list of
bonds by name, built into a :class:`~bondgraph.model.BondGraph` only inside the test so
that errors raised while building (a duplicate name, a self-bond) are checked like every
other error.  The valid case is a random tree of junctions with two-ports on some of its
edges, one-ports and sensors hung on the junctions; mutations then break it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import sympy as sp
from hypothesis import strategies as st

from bondgraph import (
    GY,
    MGY,
    MTF,
    TF,
    BondGraph,
    C,
    De,
    Df,
    I,
    MSe,
    MSf,
    One,
    R,
    Se,
    Sf,
    Uncertain,
    Zero,
    displacement,
    effort,
    flow,
    momentum,
    signal,
    t,
)
from bondgraph.elements import Element, Junction, Sensor

__all__ = [
    "MUTATIONS",
    "GraphPlan",
    "broken_graphs",
    "graph_plans",
    "params",
    "small_valid_graphs",
]

#: The mutations :func:`broken_graphs` applies to a valid plan.
MUTATIONS = (
    "drop_bond",
    "add_bond",
    "reverse_bond",
    "sensor_wrong_junction",
    "duplicate_name",
    "self_bond",
    "dangling",
)


@dataclass
class GraphPlan:
    """A bond graph to build: elements in order and bonds as (tail, head) names."""

    elements: list[Element] = field(default_factory=list)
    bonds: list[tuple[str, str]] = field(default_factory=list)
    mutation: str = "none"

    @property
    def reads_signals(self) -> bool:
        """Whether a modulated two-port's modulus reads a measured signal."""
        return any(
            getattr(e, "modulated", False)
            and getattr(e, "modulus_law", None) is not None
            and e.modulus_law.atoms(sp.core.function.AppliedUndef)
            for e in self.elements
        )

    @property
    def nonlinear(self) -> bool:
        """Whether an element has a nonlinear law or a modulus law."""
        laws = ("effort_law", "flow_law", "modulus_law")
        return any(getattr(e, k, None) is not None for e in self.elements for k in laws)

    def build(self) -> BondGraph:
        """Build the graph; may raise :class:`~bondgraph.errors.ModelError`."""
        bg = BondGraph("fuzz")
        for el in self.elements:
            bg.add(el)
        for a, b in self.bonds:
            bg.connect(a, b)
        return bg

    def __repr__(self) -> str:
        els = ", ".join(_element_repr(e) for e in self.elements)
        bonds = ", ".join(f"{a}->{b}" for a, b in self.bonds)
        return f"GraphPlan(mutation={self.mutation!r}, elements=[{els}], bonds=[{bonds}])"


def _element_repr(el: Element) -> str:
    """``repr(el)`` plus its law parameters, so that a reported plan can be rebuilt."""
    text = repr(el)
    law_params = getattr(el, "params", ())
    if law_params:
        text = f"{text[:-1]}, params={dict(law_params)!r})"
    return text


# --- parameter values --------------------------------------------------------------------------

_positive = st.floats(0.01, 100.0, allow_nan=False, allow_infinity=False)


@st.composite
def params(draw: st.DrawFn) -> float | Uncertain:
    """A positive parameter value: a number, or Uncertain in its three forms."""
    nominal = draw(_positive)
    kind = draw(st.sampled_from(["plain", "plain", "bound", "rel", "interval"]))
    if kind == "plain":
        return nominal
    if kind == "bound":
        return Uncertain(nominal, draw(st.floats(0.0, 0.5)) * nominal)
    if kind == "rel":
        return Uncertain(nominal, rel=draw(st.floats(0.0, 0.5)))
    lo = nominal * (1 - draw(st.floats(0.0, 0.5)))
    hi = nominal * (1 + draw(st.floats(0.0, 0.5)))
    return Uncertain(nominal, lower=lo, upper=hi)


# --- elements ---------------------------------------------------------------------------------

_a, _b = sp.Symbol("a"), sp.Symbol("b")


def _own(name: str, law: sp.Expr, draw: st.DrawFn) -> tuple[sp.Expr, dict]:
    """The law with its parameters ``a``, ``b`` renamed after the element, and their values.

    A parameter symbol means one value in a graph (the model rejects a shared name with two
    values), so each element's law gets its own ``a_<name>``, ``b_<name>``.
    """
    a, b = sp.Symbol(f"a_{name}"), sp.Symbol(f"b_{name}")
    return law.xreplace({_a: a, _b: b}), {a.name: draw(params()), b.name: draw(params())}


# Nonlinear laws: some invertible, some not (several or no closed-form inverse).
_R_LAWS: list[tuple[str, sp.Expr]] = [
    ("effort_law", _a * flow + _b * flow**3),
    ("effort_law", _a * sp.sign(flow) + _b * flow),
    ("effort_law", _a * sp.tanh(_b * flow)),
    ("effort_law", _a * flow * sp.Abs(flow)),
    ("flow_law", _a * effort + _b * effort**3),
    ("flow_law", _a * sp.sqrt(sp.Abs(effort)) * sp.sign(effort) + _b * effort),
]
_C_LAWS: list[sp.Expr] = [
    displacement / _a + _b * displacement**3,
    _a * sp.sinh(_b * displacement),
    _a * displacement + _b * displacement**2,
]
_I_LAWS: list[sp.Expr] = [
    momentum / _a + _b * momentum**3,
    _a * sp.atan(_b * momentum),
]


@st.composite
def one_port(draw: st.DrawFn, name: str) -> Element:
    """A source or a passive one-port named ``name`` (linear or with a nonlinear law)."""
    kind = draw(st.sampled_from(["Se", "Sf", "MSe", "MSf", "R", "R", "C", "I", "I"]))
    nonlinear = draw(st.integers(0, 4)) == 0
    if kind == "Se":
        return Se(name, draw(params()))
    if kind == "Sf":
        return Sf(name, draw(params()))
    if kind == "MSe":
        return MSe(name, known=draw(st.integers(0, 5)) > 0)
    if kind == "MSf":
        return MSf(name)
    if kind == "R":
        if nonlinear:
            which, law = draw(st.sampled_from(_R_LAWS))
            law, values = _own(name, law, draw)
            return R(name, **{which: law}, params=values)
        return R(name, draw(params()))
    if kind == "C":
        if nonlinear:
            law, values = _own(name, draw(st.sampled_from(_C_LAWS)), draw)
            return C(name, effort_law=law, params=values)
        return C(name, draw(params()))
    if nonlinear:
        law, values = _own(name, draw(st.sampled_from(_I_LAWS)), draw)
        return I(name, flow_law=law, params=values)
    return I(name, draw(params()))


@st.composite
def two_port(draw: st.DrawFn, name: str, sensors: list[str]) -> Element:
    """A TF, GY, MTF or MGY; a modulated one reads a sensor's signal when there is one."""
    kind = draw(st.sampled_from(["TF", "TF", "GY", "GY", "MTF", "MGY"]))
    if kind == "TF":
        return TF(name, draw(params()))
    if kind == "GY":
        return GY(name, draw(params()))
    k0 = sp.Symbol(f"k_{name}")
    if sensors:
        x = signal(draw(st.sampled_from(sensors)))
        law = draw(st.sampled_from([k0 * x, k0 + sp.cos(x), k0 * (2 + sp.sin(x))]))
    else:
        law = k0 * (2 + sp.sin(t))
    cls = MTF if kind == "MTF" else MGY
    return cls(name, law, params={f"k_{name}": draw(params())})


_bound = st.one_of(st.none(), st.floats(0.0, 0.1))


# --- graphs -------------------------------------------------------------------------------------


@st.composite
def graph_plans(
    draw: st.DrawFn,
    max_junctions: int = 4,
    max_one_ports: int = 5,
    max_sensors: int = 3,
    linear_only: bool = False,
) -> GraphPlan:
    """A structurally valid plan: a junction tree, two-ports on edges, one-ports, sensors.

    Sensors sit on junctions of the right kind (De on 0, Df on 1).  With
    ``linear_only`` every element is linear and every source constant or a known input.
    """
    n_j = draw(st.integers(1, max_junctions))
    kinds = [draw(st.sampled_from([Zero, One])) for _ in range(n_j)]
    junctions: list[Junction] = [k(f"j{i}") for i, k in enumerate(kinds)]
    plan = GraphPlan(elements=list(junctions))
    # sensors first, so that modulated two-ports can read them
    sensors: list[tuple[Sensor, str]] = []
    for s in range(draw(st.integers(0, max_sensors))):
        jn = draw(st.sampled_from(junctions))
        name = f"y{s}"
        if isinstance(jn, Zero):
            sensor: Sensor = De(name, draw(_bound))
        else:
            sensor = Df(name, draw(_bound), integral=draw(st.integers(0, 3)) == 0)
        sensors.append((sensor, jn.name))
    sensor_names = [s.name for s, _ in sensors]
    degree = dict.fromkeys((j.name for j in junctions), 0)
    for i in range(1, n_j):
        parent = junctions[draw(st.integers(0, i - 1))].name
        child = junctions[i].name
        a, b = (parent, child) if draw(st.booleans()) else (child, parent)
        if draw(st.booleans()):
            tp = draw(two_port(f"w{i}", [] if linear_only else sensor_names))
            if linear_only and tp.kind in ("MTF", "MGY"):
                tp = TF(tp.name, 2.0)
            plan.elements.append(tp)
            plan.bonds += [(a, tp.name), (tp.name, b)]
        else:
            plan.bonds.append((a, b))
        degree[parent] += 1
        degree[child] += 1
    n_p = draw(st.integers(1, max_one_ports))
    for k in range(n_p):
        el = draw(one_port(f"p{k}"))
        if linear_only:
            el = _linearised(el)
        jn = draw(st.sampled_from(junctions)).name
        plan.elements.append(el)
        if el.kind in ("Se", "Sf", "MSe", "MSf"):
            plan.bonds.append((el.name, jn))
        else:
            plan.bonds.append((jn, el.name) if draw(st.integers(0, 5)) else (el.name, jn))
        degree[jn] += 1
    for sensor, jn in sensors:
        plan.elements.append(sensor)
        plan.bonds.append((jn, sensor.name))
        degree[jn] += 1
    # a junction with fewer than two bonds gets a resistor: keep the plan valid
    for jname, d in degree.items():
        for m in range(d, 2):
            r = R(f"r_{jname}_{m}", draw(params()))
            plan.elements.append(r)
            plan.bonds.append((jname, r.name))
    return plan


def _linearised(el: Element) -> Element:
    """The linear counterpart of a one-port (known inputs for modulated sources)."""
    if isinstance(el, R | C | I) and not el.is_linear:
        return type(el)(el.name, 1.0)
    if isinstance(el, MSe) and not el.known:
        return MSe(el.name)
    return el


_MUTATORS: dict[str, Callable[[st.DrawFn, GraphPlan], None]] = {}


def _mutator(name: str) -> Callable[[Callable[[st.DrawFn, GraphPlan], None]], Callable]:
    def register(fn: Callable[[st.DrawFn, GraphPlan], None]) -> Callable:
        _MUTATORS[name] = fn
        return fn

    return register


@_mutator("drop_bond")
def _drop_bond(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Remove one bond (leaves an open port or a junction with too few bonds)."""
    if plan.bonds:
        del plan.bonds[draw(st.integers(0, len(plan.bonds) - 1))]


@_mutator("add_bond")
def _add_bond(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Add a bond between two random elements (possibly the same one)."""
    names = [e.name for e in plan.elements]
    plan.bonds.append((draw(st.sampled_from(names)), draw(st.sampled_from(names))))


@_mutator("reverse_bond")
def _reverse_bond(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Reverse one bond's power direction."""
    if plan.bonds:
        k = draw(st.integers(0, len(plan.bonds) - 1))
        a, b = plan.bonds[k]
        plan.bonds[k] = (b, a)


@_mutator("sensor_wrong_junction")
def _sensor_wrong(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Add a sensor on a junction of the wrong kind (De on a 1, Df on a 0)."""
    junctions = [e for e in plan.elements if isinstance(e, Junction)]
    jn = draw(st.sampled_from(junctions))
    s: Sensor = Df("ybad", 0.01) if isinstance(jn, Zero) else De("ybad", 0.01)
    plan.elements.append(s)
    plan.bonds.append((jn.name, s.name))


@_mutator("duplicate_name")
def _duplicate(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Add a second element under an existing name."""
    name = draw(st.sampled_from([e.name for e in plan.elements]))
    plan.elements.append(R(name, 1.0))


@_mutator("self_bond")
def _self_bond(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Bond an element to itself."""
    name = draw(st.sampled_from([e.name for e in plan.elements]))
    plan.bonds.append((name, name))


@_mutator("dangling")
def _dangling(draw: st.DrawFn, plan: GraphPlan) -> None:
    """Add an element with no bond at all."""
    plan.elements.append(draw(st.one_of(one_port("dangling"), two_port("dangling", []))))


@st.composite
def broken_graphs(draw: st.DrawFn) -> GraphPlan:
    """A valid plan with one to three random mutations applied."""
    plan = draw(graph_plans())
    done = []
    for _ in range(draw(st.integers(1, 3))):
        m = draw(st.sampled_from(MUTATIONS))
        _MUTATORS[m](draw, plan)
        done.append(m)
    plan.mutation = "+".join(done)
    return plan


def small_valid_graphs() -> st.SearchStrategy[GraphPlan]:
    """Small linear plans, cheap enough to simulate."""
    return graph_plans(max_junctions=3, max_one_ports=4, max_sensors=2, linear_only=True)
