"""The BG-LFT expanded graph and the ARRs derived on it (docs/bg-lft.md).

Every uncertain parameter ``theta = theta_n (1 + delta)`` of an element is pulled out of
the element as a fictitious modulated source ``w = delta z``: the element keeps its name,
its symbol and its nominal value, and a new junction between it and the rest of the graph
adds ``w`` to the variable the element's relation gives (Djeziri, Merzouki, Ould Bouamama
and Dauphin-Tanguy).  The relation and its junction follow the diagnostic causality:

=====================  =====================  ==========  ============================
element                relation               junction    fictitious input
=====================  =====================  ==========  ============================
R, resistance          e = R_n f              1 + MSe     w = delta_R R_n f
R, conductance         f = e / R_n            0 + MSf     w = delta_(1/R) e / R_n
I (derivative)         e = I_n df/dt          1 + MSe     w = delta_I I_n df/dt
C (derivative)         f = C_n de/dt          0 + MSf     w = delta_C C_n de/dt
Se / Sf                e = Se_n / f = Sf_n    1 / 0       w = delta Se_n / delta Sf_n
TF (f1 = m f2,         both                   0 on port 1 delta_m m_n f2 and
e2 = m e1)                                    1 on port 2 delta_m m_n e1 (one delta)
GY (e1 = r f2,         both                   1 on both   delta_r r_n f2 and
e2 = r f1)                                                delta_r r_n f1 (one delta)
=====================  =====================  ==========  ============================

``z`` is the nominal element's output (the variable of its own bond, next to the new
junction), taken with the sign that makes ``w = delta z`` exact for a relation linear in
theta.  Uncertain parameters of nonlinear laws (``effort_law=``, ``flow_law=``, the modulus
of an MTF or MGY, the law of a modulated source) get one ``w`` each with
``z = theta_n dF/dtheta``, the first-order term of the law F; such ARRs say so
(:attr:`LFTARR.first_order`).  These are the first-order bounds of the literature, equal to
``bg.arrs(bounds="first-order")``; the default thresholds of ``bg.arrs()`` hold over the
whole parameter box instead (:mod:`bondgraph.arr`).

:func:`lft_arrs` derives the ARRs of the expanded graph, in which each ``w_*`` is a known
input: ``r = r_n + sum_i sum_k c_ik d^k w_i/dt^k``.  With ``w_i = delta_i z_i`` the nominal
residual of the healthy system obeys ``r_n = -sum_theta delta_theta g_theta`` with
``g_theta = sum_{i of theta} sum_k c_ik d^k z_i/dt^k`` (the terms that share one delta are
grouped before taking absolute values), hence ``|r_n| <= sum_theta Delta_theta |g_theta|``
and the interval form for asymmetric bounds.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> g = lft(dc_motor_joint())
>>> [w.name for w in g.inputs]
['w_Ra', 'w_La', 'w_K_port1', 'w_K_port2', 'w_Jm', 'w_fm']
>>> arr = lft_arrs(dc_motor_joint())[0]
>>> arr.residual
-K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)
>>> arr.threshold
Delta_K*Abs(omega(t)) + Delta_La*Abs(Derivative(i(t), t)) + Delta_Ra*Abs(i(t))
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field

import sympy as sp

from bondgraph.arr import derive_arrs
from bondgraph.bounds import measurement_bound
from bondgraph.causality import assign_causality
from bondgraph.elements import (
    MGY,
    MTF,
    C,
    Element,
    I,
    MSe,
    MSf,
    One,
    R,
    Sensor,
    Source,
    TwoPort,
    Zero,
    t,
)
from bondgraph.errors import DerivationError
from bondgraph.graph import Bond, Graph
from bondgraph.symbols import BoundNamer, fresh_namer, graph_namer
from bondgraph.uncertainty import Uncertain

__all__ = ["LFTARR", "FictitiousInput", "LFTError", "LFTGraph", "lft", "lft_arrs"]


class LFTError(DerivationError):
    """The BG-LFT expansion or its ARRs cannot be built (the message names the element).

    Examples
    --------
    >>> from bondgraph.errors import BondGraphError
    >>> issubclass(LFTError, BondGraphError)
    True
    """


@dataclass(frozen=True)
class FictitiousInput:
    """One fictitious input ``w = delta z`` of the expanded graph.

    Attributes
    ----------
    name : str
        The name of the modulated source and of its signal, ``w_Ra`` (``w_Ra(t)`` in ARRs).
    parameter : sympy.Symbol
        The uncertain parameter whose relative deviation ``delta`` multiplies ``z``.
    uncertain : Uncertain
        The parameter's declared uncertainty.
    element : str
        The nominal element the input was pulled out of.
    relation : str
        ``"resistance"``, ``"conductance"``, ``"inertia"``, ``"capacitance"``,
        ``"source"``, ``"flow"``/``"effort"`` (TF) or ``"port1"``/``"port2"`` (GY).
    junction : str
        The new junction carrying ``w`` (a 1-junction for an effort, 0 for a flow).
    kind : str
        ``"MSe"`` or ``"MSf"``.
    bond : int
        The expanded graph's bond between the nominal element and the new junction.
    z : sympy.Expr
        ``z`` over the expanded graph's bond variables, written ``e<k>(t)`` and ``f<k>(t)``.
    parametrisation : str
        ``"theta"`` (delta is the parameter's own relative deviation) or ``"1/theta"``
        (a linear R in conductance causality: ``delta_(1/R)``).
    exact : bool
        False when ``z`` is only the first-order term of a law nonlinear in the parameter.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> w = lft(dc_motor_joint()).input("w_Ra")
    >>> w.parameter, w.junction, w.kind, w.z
    (Ra, 'lft_Ra', 'MSe', Ra*f3(t))
    """

    name: str
    parameter: sp.Symbol
    uncertain: Uncertain
    element: str
    relation: str
    junction: str
    kind: str
    bond: int
    z: sp.Expr
    parametrisation: str = "theta"
    exact: bool = True

    @property
    def signal(self) -> sp.Expr:
        """The input as a signal of time, ``w_Ra(t)``."""
        return sp.Function(self.name)(t)

    def __str__(self) -> str:
        delta = "delta_(1/{})" if self.parametrisation == "1/theta" else "delta_{}"
        first = "" if self.exact else "  (first order)"
        return (
            f"{self.name} = {delta.format(self.parameter)} * ({self.z})  "
            f"[{self.kind} on {self.junction}, {self.relation} of {self.element}, "
            f"{self.uncertain!r}]{first}"
        )


class LFTGraph(Graph):
    """The expanded BG-LFT graph: a :class:`Graph` with its fictitious inputs.

    Build it with :func:`lft`.  The nominal elements keep their names and symbols with their
    nominal values; every ``w_*`` is a plain known :class:`MSe` or :class:`MSf`.

    Attributes
    ----------
    original : Graph
        The graph that was expanded.
    inputs : tuple of FictitiousInput
        The fictitious inputs, in the order of the original elements.
    causality_of : dict of str to str
        ``"resistance"`` or ``"conductance"`` for every uncertain R, as read from the
        original graph's diagnostic (derivative) causality.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> g = lft(dc_motor_joint())
    >>> g["Ra"], g["lft_Ra"].kind, g.causality_of
    (R('Ra', 8.13), '1', {'Ra': 'resistance', 'fm': 'resistance'})
    >>> g.validate()
    """

    def __init__(self, name: str, original: Graph) -> None:
        super().__init__(name)
        self.original = original
        self.inputs: tuple[FictitiousInput, ...] = ()
        self.causality_of: dict[str, str] = {}

    def input(self, name: str) -> FictitiousInput:
        """The fictitious input called ``name``."""
        for w in self.inputs:
            if w.name == name:
                return w
        have = ", ".join(w.name for w in self.inputs) or "none"
        raise KeyError(f"{self.name}: no fictitious input {name!r} (have {have})")

    def inputs_of(self, parameter: sp.Symbol | str) -> tuple[FictitiousInput, ...]:
        """The fictitious inputs sharing the deviation of ``parameter``."""
        p = sp.Symbol(parameter) if isinstance(parameter, str) else parameter
        return tuple(w for w in self.inputs if w.parameter == p)

    def __str__(self) -> str:
        lines = [
            f"BG-LFT expansion of {self.original.name!r}: {len(self)} elements, "
            f"{len(self.bonds)} bonds, {len(self.inputs)} fictitious input(s)"
        ]
        lines += ["  " + str(w) for w in self.inputs]
        if not self.inputs:
            lines.append("  (no uncertain parameter: the graph is its own nominal graph)")
        return "\n".join(lines)

    def _repr_pretty_(self, p, cycle):  # IPython
        p.text(str(self))


# --- building the expanded graph -------------------------------------------------------------


def _fn(var: str) -> sp.Expr:
    """A bond variable as a function of time, ``f3(t)``."""
    return sp.Function(var)(t)


def _nominal_element(el: Element) -> Element:
    """``el`` with every Uncertain (value and law parameters) replaced by its nominal value."""

    def nom(v):
        return v.nominal if isinstance(v, Uncertain) else v

    params = tuple((k, nom(v)) for k, v in getattr(el, "params", ()))
    if isinstance(el, MTF | MGY):
        return type(el)(el.name, el.modulus_law, params=params)
    if isinstance(el, Sensor) or not hasattr(el, "value"):
        return el
    return dataclasses.replace(el, value=nom(el.value), params=params)


def _uncertain_parameters(el: Element) -> list[tuple[sp.Symbol, Uncertain, bool]]:
    """(symbol, Uncertain, is-the-element's-own-value) for each uncertain parameter."""
    out = []
    if isinstance(getattr(el, "value", None), Uncertain) and el.symbol in el.parameters:
        out.append((el.symbol, el.value, True))
    for k, v in getattr(el, "params", ()):
        if isinstance(v, Uncertain):
            out.append((sp.Symbol(k), v, False))
    return out


@dataclass
class _Split:
    """A junction to insert on one bond next to one element."""

    element: str
    side: str  # "tail" or "head": which end of the original bond the element is at
    common: str  # "flow" (1-junction, w is an effort) or "effort" (0-junction, w is a flow)
    junction: str
    relation: str
    ws: list[tuple[str, sp.Symbol, Uncertain, bool]] = field(default_factory=list)
    new_bond: int = 0  # the expanded bond between the element and the junction
    w_names: list[str] = field(default_factory=list)


def _r_causality(bg: Graph, caus, el: R) -> str:
    """``"conductance"`` when the diagnostic propagation computed the R's flow from its law."""
    (b,) = bg.bonds_of(el.name)
    by = caus.propagation.computed_by.get(f"f{b.index}")
    if by is not None and caus.propagation.equations[by].owner == el.name:
        return "conductance"
    return "resistance"


def lft(bg: Graph) -> LFTGraph:
    """The BG-LFT expanded graph of ``bg``.

    Each element with an :class:`~bondgraph.uncertainty.Uncertain` parameter becomes its
    nominal element plus one fictitious source ``w_<param>`` per uncertain relation (two,
    sharing one deviation, for a TF or GY), on a new junction ``lft_<element>`` (for a TF or
    GY: ``lft_<element>_<relation>``) inserted on the element's bond.  An R goes on a
    1-junction when the diagnostic causality of ``bg`` uses it in resistance causality and on
    a 0-junction in conductance causality; I and C are always in derivative causality in
    diagnosis.  Names that would clash with the user's get a numeric suffix.

    Parameters
    ----------
    bg : Graph

    Returns
    -------
    LFTGraph

    Raises
    ------
    LFTError
        For an uncertain parameter of an element kind the expansion does not know.

    Examples
    --------
    >>> from bondgraph import BondGraph, MSe, One, R, Df, Uncertain
    >>> bg = BondGraph("r")
    >>> _ = [bg.add(x) for x in (MSe("U"), One("j"), R("R1", Uncertain(2.0, 0.1)), Df("i"))]
    >>> _ = [bg.connect(a, b) for a, b in [("U", "j"), ("j", "R1"), ("j", "i")]]
    >>> print(lft(bg))
    BG-LFT expansion of 'r': 6 elements, 5 bonds, 1 fictitious input(s)
      w_R1 = delta_R1 * (R1*f3(t))  [MSe on lft_R1, resistance of R1, Uncertain(2, 0.1)]
    """
    bg.validate()
    uncertain = {el.name: _uncertain_parameters(el) for el in bg}
    uncertain = {k: v for k, v in uncertain.items() if v}
    caus = assign_causality(bg, "derivative") if uncertain else None
    fresh = fresh_namer(set(bg.elements))

    splits: dict[tuple[int, str], _Split] = {}  # (original bond index, side) -> split
    out = LFTGraph(f"{bg.name}_lft", bg)
    order: list[_Split] = []
    for el in bg:
        params = uncertain.get(el.name)
        if not params:
            continue
        bonds = bg.bonds_of(el.name)
        if isinstance(el, TwoPort):
            (b1,) = [b for b in bonds if b.head == el.name]
            (b2,) = [b for b in bonds if b.tail == el.name]
            if el.kind in ("TF", "MTF"):
                rels = [(b1, "head", "effort", "flow"), (b2, "tail", "flow", "effort")]
            else:
                rels = [(b1, "head", "flow", "port1"), (b2, "tail", "flow", "port2")]
            for b, side, common, rel in rels:
                sp_ = _Split(el.name, side, common, fresh(f"lft_{el.name}_{rel}"), rel)
                for sym, unc, own in params:
                    sp_.ws.append((fresh(f"w_{sym.name}_{rel}"), sym, unc, own))
                splits[(b.index, side)] = sp_
                order.append(sp_)
            continue
        if not isinstance(el, R | I | C | Source):
            raise LFTError(
                f"{bg.name}: {el.kind} {el.name!r} has an uncertain parameter, but the "
                "BG-LFT expansion knows only R, I, C, sources, TF, GY and their modulated forms"
            )
        (b,) = bonds
        side = "head" if b.head == el.name else "tail"
        if isinstance(el, R):
            rel = _r_causality(bg, caus, el)
            out.causality_of[el.name] = rel
            common = "flow" if rel == "resistance" else "effort"
        elif isinstance(el, I):
            rel, common = "inertia", "flow"
        elif isinstance(el, C):
            rel, common = "capacitance", "effort"
        else:
            rel = "source"
            common = "flow" if el.imposes == "effort" else "effort"
        sp_ = _Split(el.name, side, common, fresh(f"lft_{el.name}"), rel)
        for sym, unc, own in params:
            sp_.ws.append((fresh(f"w_{sym.name}"), sym, unc, own))
        splits[(b.index, side)] = sp_
        order.append(sp_)

    for el in bg:
        out.add(_nominal_element(el))
    for sp_ in order:
        out.add(One(sp_.junction) if sp_.common == "flow" else Zero(sp_.junction))
        for name, *_ in sp_.ws:
            out.add(MSe(name) if sp_.common == "flow" else MSf(name))
            sp_.w_names.append(name)

    for b in bg.bonds:
        chain = [b.tail]
        tail_split = splits.get((b.index, "tail"))
        head_split = splits.get((b.index, "head"))
        if tail_split:
            chain.append(tail_split.junction)
        if head_split:
            chain.append(head_split.junction)
        chain.append(b.head)
        made = [out.connect(a, c) for a, c in itertools.pairwise(chain)]
        if tail_split:
            tail_split.new_bond = made[0].index
        if head_split:
            head_split.new_bond = made[-1].index
    for sp_ in order:
        for name in sp_.w_names:
            # an MSe adds to the element's effort with the bond pointing away from the
            # junction on the element's near side (see the sign rules in docs/bg-lft.md)
            if sp_.common == "flow" and sp_.side == "head":
                out.connect(sp_.junction, name)
            else:
                out.connect(name, sp_.junction)

    inputs: list[FictitiousInput] = []
    for sp_ in order:
        el = bg[sp_.element]
        nominal = out[sp_.element]
        bond = next(x for x in out.bonds if x.index == sp_.new_bond)
        for (name, sym, unc, own), _ in zip(sp_.ws, sp_.w_names, strict=True):
            z, param, exact = _z_expression(out, nominal, sp_, bond, sym, own)
            kind = "MSe" if sp_.common == "flow" else "MSf"
            inputs.append(
                FictitiousInput(
                    name,
                    sym,
                    unc,
                    el.name,
                    sp_.relation,
                    sp_.junction,
                    kind,
                    bond.index,
                    z,
                    param,
                    exact,
                )
            )
    out.inputs = tuple(inputs)
    out.validate()
    return out


def _other_bond_var(out: Graph, el: TwoPort, which: str, var: str) -> sp.Expr:
    """The variable ``var`` ("e" or "f") of the two-port's own bond on port ``which``."""
    bonds = out.bonds_of(el.name)
    if which == "1":
        (b,) = [b for b in bonds if b.head == el.name]
    else:
        (b,) = [b for b in bonds if b.tail == el.name]
    return _fn(f"{var}{b.index}")


def _z_expression(
    out: Graph, el: Element, sp_: _Split, bond: Bond, sym: sp.Symbol, own: bool
) -> tuple[sp.Expr, str, bool]:
    """z over bond variables for one w, its parametrisation, and whether it is exact.

    The new junction gives, on the element's far side, ``v_far = v_near + sign w`` where
    ``v_near`` is the nominal relation F of the element; ``w = delta theta_n dF/dtheta``
    then reproduces the uncertain relation (exactly when F is linear in theta).
    """
    e, f = _fn(f"e{bond.index}"), _fn(f"f{bond.index}")
    passive = 1 if bond.head == el.name else -1
    source = -passive
    if isinstance(el, TwoPort):
        m = el.modulus
        if sp_.relation == "flow":  # f1 = m f2
            F = m * _other_bond_var(out, el, "2", "f")
        elif sp_.relation == "effort":  # e2 = m e1
            F = m * _other_bond_var(out, el, "1", "e")
        elif sp_.relation == "port1":  # e1 = r f2
            F = m * _other_bond_var(out, el, "2", "f")
        else:  # e2 = r f1
            F = m * _other_bond_var(out, el, "1", "f")
    elif isinstance(el, R):
        F = el.effort_of(passive * f) if sp_.relation == "resistance" else passive * el.flow_of(e)
    elif isinstance(el, I):
        F = sp.diff(el.momentum_of_flow(passive * f), t)
    elif isinstance(el, C):
        F = passive * sp.diff(el.displacement_of_effort(e), t)
    else:  # a source: its effort, or its flow out of it
        F = el.output if el.imposes == "effort" else source * el.output
    # far = near + w for a 1-junction (the MSe bond is oriented for it); for a 0-junction
    # the MSf always injects w, which adds to the far side only when the element is the tail
    sign = 1 if sp_.common == "flow" or sp_.side == "tail" else -1
    if isinstance(el, R) and el.is_linear and sp_.relation == "conductance" and own:
        return sign * F, "1/theta", True
    z = sign * sp.expand(sym * sp.diff(F, sym))
    exact = sp.diff(F, sym, 2) == 0
    return z, "theta", bool(exact)


# --- ARRs on the expanded graph ---------------------------------------------------------------


@dataclass(frozen=True)
class LFTARR:
    """One ARR of the expanded graph, split into its nominal and uncertain parts.

    Attributes
    ----------
    name : str
        ``ARR1``, ``ARR2``, ... in the order the expanded graph gives them.
    junction : str
        The element whose equation is redundant (a sensed junction, usually).
    residual : sympy.Expr
        The nominal residual r_n (every w set to 0).
    full_residual : sympy.Expr
        The residual of the expanded graph, ``r_n + sum c_ik d^k w_i/dt^k``.
    coefficients : dict of str to dict of int to sympy.Expr
        ``c_ik = dr / d(d^k w_i/dt^k)`` per fictitious input and derivative order.
    z : dict of str to sympy.Expr
        ``z_i`` in known signals for each fictitious input of the ARR (at w = 0).
    terms : dict of sympy.Symbol to sympy.Expr
        ``g_theta = sum c_ik d^k z_i/dt^k`` over the inputs sharing theta's deviation.
    threshold : sympy.Expr
        ``a = sum Delta_rel |g|`` (plus the sensor terms): ``|r_n| <= a`` when healthy.
    threshold_low, threshold_high : sympy.Expr
        The interval form ``threshold_low <= r_n <= threshold_high``.
    values : dict of sympy.Symbol to float
        Numbers for the parameters and the bound symbols (``Delta_*``, as in
        :class:`bondgraph.arr.ARR`, and ``zeta_*`` for bounded sensors).
    first_order : bool
        True when the bound is first order: some z depends on the w (a relation used
        backwards, as the gear in the speed-to-torque direction), the residual is not linear
        in the w, or a law is not linear in its uncertain parameter.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = lft_arrs(dc_motor_joint())[1]
    >>> arr.coefficients["w_fm"], arr.z["w_fm"]
    ({0: -1}, fm*omega(t))
    """

    name: str
    junction: str
    residual: sp.Expr
    full_residual: sp.Expr
    coefficients: dict
    z: dict
    terms: dict
    threshold: sp.Expr
    threshold_low: sp.Expr
    threshold_high: sp.Expr
    values: dict
    first_order: bool = False

    def to_latex(self) -> str:
        """``r = ...`` and ``a = ...`` as a LaTeX ``aligned`` block."""
        return (
            rf"\begin{{aligned}} r_{{\mathrm{{{self.name}}}}} &= {sp.latex(self.residual)} \\ "
            rf"a_{{\mathrm{{{self.name}}}}} &= {sp.latex(self.threshold)} \end{{aligned}}"
        )

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"

    def __str__(self) -> str:
        lines = [f"{self.name} (on {self.junction}, BG-LFT): r_n = {self.residual}"]
        for w, cs in self.coefficients.items():
            c = ", ".join(f"d^{k}: {v}" if k else f"{v}" for k, v in cs.items())
            lines.append(f"    c[{w}] = {c};  z = {self.z[w]}")
        lines.append(f"    a = {self.threshold}")
        if self.first_order:
            lines.append("    (first-order bound)")
        return "\n".join(lines)


def _signs(params: Mapping[sp.Symbol, object]) -> dict[sp.Symbol, sp.Symbol]:
    """Dummies carrying the sign of every numeric parameter (to simplify |.|)."""
    out = {}
    for s, v in params.items():
        x = v.nominal if isinstance(v, Uncertain) else v
        if isinstance(x, float | int) and x != 0:
            out[s] = sp.Dummy(s.name, positive=True) if x > 0 else sp.Dummy(s.name, negative=True)
    return out


def _abs(expr: sp.Expr, signs: Mapping[sp.Symbol, sp.Symbol]) -> sp.Expr:
    back = {v: k for k, v in signs.items()}
    return sp.Abs(expr.xreplace(signs)).xreplace(back)


def _relative_bounds(
    sym: sp.Symbol, unc: Uncertain, parametrisation: str, conductance: str, namer: BoundNamer
) -> tuple[sp.Expr, sp.Expr, sp.Expr, dict[sp.Symbol, float]]:
    """(largest |delta|, delta_low, delta_high) over the bound symbols, and their values."""
    B, L, U = (namer.delta((sym.name,), sym, side) for side in ("magnitude", "low", "high"))
    values = {B: unc.bound, L: unc.minus, U: unc.plus}
    if unc.symmetric:
        d = B / sp.Abs(sym) if unc.nominal < 0 else B / sym
        lo, hi = -d, d
    elif unc.nominal > 0:
        lo, hi = L / sym, U / sym
    else:
        lo, hi = U / sym, L / sym
    if parametrisation == "theta":
        mag = d if unc.symmetric else (B / sp.Abs(sym) if unc.nominal < 0 else B / sym)
        return mag, lo, hi, values
    # delta_(1/R) = 1/(1 + delta_R) - 1 = -delta_R/(1 + delta_R), decreasing in delta_R
    if unc.delta_low <= -1:
        raise LFTError(
            f"R {sym.name!r} in conductance causality: its interval {unc.interval} reaches "
            "zero resistance, so its conductance is unbounded"
        )
    if conductance == "first_order":
        clo, chi = -hi, -lo
    else:
        clo, chi = -hi / (1 + hi), -lo / (1 + lo)
    nums = {sym: unc.nominal, **values}
    mag = chi if abs(float(chi.subs(nums))) >= abs(float(clo.subs(nums))) else -clo
    return mag, clo, chi, values


def lft_arrs(bg: Graph, *, conductance: str = "exact") -> list[LFTARR]:
    """Derive the ARRs on the BG-LFT expanded graph with their thresholds.

    Parameters
    ----------
    bg : Graph
        The model (not expanded: :func:`lft` is applied here).
    conductance : {"exact", "first_order"}
        How an R in conductance causality is bounded: with the exact deviation of its
        conductance, ``delta_(1/R)`` in ``[-D_hi/(1 + D_hi), -D_lo/(1 + D_lo)]`` (the
        default, rigorous), or to first order, ``[-D_hi, -D_lo]`` (what differentiating
        the residual in R gives, as :mod:`bondgraph.arr` does).

    Returns
    -------
    list of LFTARR

    Raises
    ------
    LFTError
        A fictitious input enters an ARR but the nominal output it multiplies cannot be
        expressed in known signals (naming the element), or a conductance is unbounded.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> [str(a.threshold) for a in lft_arrs(dc_motor_joint())][1]
    'Delta_Jm*Abs(Derivative(omega(t), t)) + Delta_K*Abs(i(t)) + Delta_fm*Abs(omega(t))'
    """
    if conductance not in ("exact", "first_order"):
        raise LFTError(f"conductance must be 'exact' or 'first_order', got {conductance!r}")
    g = lft(bg)
    arrset = derive_arrs(g)
    caus = arrset.causality
    params = bg.parameters()
    signs = _signs(params)
    ws = {w.name: w for w in g.inputs}
    w_fns = {w.signal: w for w in g.inputs}
    bounded = {s.name: s.bound for s in bg.of_type(Sensor) if s.bound}
    namer = graph_namer(bg)  # the same bound symbols as bondgraph.arr's, by meaning
    base_values: dict[sp.Symbol, float] = {}
    for s, v in params.items():
        if isinstance(v, Uncertain):
            base_values[s] = v.nominal
        elif isinstance(v, float | int):
            base_values[s] = float(v)

    def known_z(w: FictitiousInput) -> sp.Expr | None:
        subs = {}
        for fn in w.z.atoms(sp.core.function.AppliedUndef):
            var = fn.func.__name__
            if var not in caus.values:
                return None
            subs[fn] = caus.values[var]
        return w.z.subs(subs).doit()

    results: list[LFTARR] = []
    for a in arrset:
        r = a.residual
        atoms: dict[str, dict[int, sp.Expr]] = {}
        for d in r.atoms(sp.Derivative):
            if d.expr in w_fns:
                atoms.setdefault(w_fns[d.expr].name, {})[int(d.derivative_count)] = d
        for fn in r.atoms(sp.core.function.AppliedUndef):
            if fn in w_fns:
                atoms.setdefault(w_fns[fn].name, {})[0] = fn
        rn = sp.expand(_without_w(r, w_fns))
        first_order = False
        coeffs: dict[str, dict[int, sp.Expr]] = {}
        zs: dict[str, sp.Expr] = {}
        terms: dict[sp.Symbol, sp.Expr] = {}
        for name in sorted(atoms, key=[w.name for w in g.inputs].index):
            w = ws[name]
            z = known_z(w)
            if z is None:
                raise LFTError(
                    f"{bg.name}: {name} of {w.element!r} enters {a.name} but the nominal "
                    f"output z = {w.z} of {w.element!r} is not computed from known signals"
                )
            z0 = _without_w(z, w_fns)
            if z0 != z:
                first_order = True
                z = z0
            if not w.exact:
                first_order = True
            zs[name] = z
            coeffs[name] = {}
            g_i = sp.S.Zero
            for k, atom in sorted(atoms[name].items()):
                c = sp.diff(r, atom)
                c0 = _without_w(c, w_fns)
                if c0 != c:
                    first_order = True
                if c0 != 0:
                    coeffs[name][k] = c0
                    g_i += c0 * sp.diff(z, t, k)
            terms[w.parameter] = terms.get(w.parameter, sp.S.Zero) + g_i
        values = dict(base_values)
        sym_terms, low_terms, high_terms = [], [], []
        for sym, gsum in terms.items():
            gsum = sp.expand(gsum)
            terms[sym] = gsum
            if gsum == 0:
                continue
            par = {w.parametrisation for w in g.inputs_of(sym)}
            par = "1/theta" if "1/theta" in par else "theta"
            unc = g.inputs_of(sym)[0].uncertain
            mag, lo, hi, vals = _relative_bounds(sym, unc, par, conductance, namer)
            values.update(vals)
            absg = _abs(gsum, signs)
            sym_terms.append(_simplify(mag * absg, signs))
            # r_n = -delta g with delta in [lo, hi]
            low_terms.append(_simplify(-((hi + lo) * gsum + (hi - lo) * absg) / 2, signs))
            high_terms.append(_simplify(-((hi + lo) * gsum - (hi - lo) * absg) / 2, signs))
        # the sensor terms over the sensor intervals and the parameter box, as bg.arrs()
        where = f"{bg.name}: {a.name} (on {a.junction}, BG-LFT)"
        meas, _ = measurement_bound(rn, signs, bounded, namer, values, params, where)
        results.append(
            LFTARR(
                name=a.name,
                junction=a.junction,
                residual=rn,
                full_residual=r,
                coefficients=coeffs,
                z=zs,
                terms=terms,
                threshold=sp.Add(*sym_terms) + meas,
                threshold_low=sp.Add(*low_terms) - meas,
                threshold_high=sp.Add(*high_terms) + meas,
                values=values,
                first_order=first_order,
            )
        )
    return results


def _simplify(expr: sp.Expr, signs: Mapping[sp.Symbol, sp.Symbol]) -> sp.Expr:
    """Cancel the parameter magnitudes in a bound term (``Delta/Ra * Ra |i|``)."""
    back = {v: k for k, v in signs.items()}
    return sp.factor_terms(sp.expand(sp.cancel(expr.xreplace(signs)))).xreplace(back)


def _without_w(expr: sp.Expr, w_fns: Mapping[sp.Expr, FictitiousInput]) -> sp.Expr:
    """``expr`` with every fictitious input and its derivatives set to zero."""
    derivs = {d: sp.S.Zero for d in expr.atoms(sp.Derivative) if d.expr in w_fns}
    return expr.xreplace(derivs).xreplace(dict.fromkeys(w_fns, sp.S.Zero))
