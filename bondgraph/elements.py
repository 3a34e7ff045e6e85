"""Bond-graph elements: immutable values with their constitutive relations.

Every element has a user-given ``name``; it becomes the sympy symbol of the element's
parameter (``R("Ra", 8.13)`` has the symbol ``Ra``), the name of a source's input signal
(``MSe("U")`` reads ``U(t)``) or of a sensor's measured signal (``Df("i")`` gives ``i(t)``).

Constitutive laws are written for power flowing *into* a passive element (out of a
source), with the placeholders :data:`effort`, :data:`flow`, :data:`momentum` and
:data:`displacement`.

Examples
--------
>>> import sympy as sp
>>> R("Ra", 8.13).effort_of(sp.Symbol("x"))
Ra*x
>>> fc = R("fc", effort_law=sp.Symbol("Fc") * sp.sign(flow) + sp.Symbol("b") * flow,
...        params={"Fc": 0.2, "b": 0.01})
>>> fc.effort_of(sp.Symbol("w"))
Fc*sign(w) + b*w
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.laws import diff_real, invert_law, round_trip
from bondgraph.uncertainty import ParamLike, Uncertain, check_interval, param_value

__all__ = [
    "GY",
    "MGY",
    "MTF",
    "TF",
    "C",
    "De",
    "Df",
    "Element",
    "I",
    "IField",
    "Junction",
    "MSe",
    "MSf",
    "One",
    "R",
    "Se",
    "Sensor",
    "Sf",
    "Source",
    "Storage",
    "TwoPort",
    "ValuedElement",
    "Zero",
    "diff_real",
    "displacement",
    "effort",
    "flow",
    "momentum",
    "signal",
    "t",
]

#: Time, the independent variable of every signal.
t = sp.Symbol("t", real=True)
#: Placeholder for a port's effort in constitutive laws.
effort = sp.Symbol("effort")
#: Placeholder for a port's flow in constitutive laws.
flow = sp.Symbol("flow")
#: Placeholder for the momentum of an I element in its law.
momentum = sp.Symbol("momentum")
#: Placeholder for the displacement of a C element in its law.
displacement = sp.Symbol("displacement")

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_RESERVED = {"t", "effort", "flow", "momentum", "displacement"}


def signal(name: str) -> sp.Expr:
    """The measured or input signal ``name`` as a function of time, ``name(t)``.

    Use it in modulated laws: ``MTF("r", modulus=sp.cos(signal("theta")))``.

    Examples
    --------
    >>> signal("theta")
    theta(t)
    """
    return sp.Function(name)(t)


@dataclass(frozen=True)
class Element(ABC):
    """Base class of every element: a name and the parameters of its law.

    Examples
    --------
    >>> One("je").name
    'je'
    """

    name: str
    kind: ClassVar[str] = "element"
    #: number of bonds the element takes (None: any number >= 2)
    n_ports: ClassVar[int | None] = 1

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ModelError(
                f"element name {self.name!r} must start with a letter and hold only "
                "letters, digits and underscores"
            )
        if self.name in _RESERVED:
            raise ModelError(f"element name {self.name!r} is reserved")

    @property
    def symbol(self) -> sp.Symbol:
        """The sympy symbol named after the element."""
        return sp.Symbol(self.name)

    @property
    def parameters(self) -> dict[sp.Symbol, ParamLike | None]:
        """The element's parameters: symbol to value (None when symbolic)."""
        return {}

    @abstractmethod
    def renamed(self, names: Mapping[str, str]) -> Element:
        """A copy with element, parameter and signal names mapped through ``names``."""

    def _rename_expr(self, expr: sp.Expr | None, names: Mapping[str, str]) -> sp.Expr | None:
        if expr is None:
            return None
        syms = {s: sp.Symbol(names[s.name]) for s in expr.free_symbols if s.name in names}
        expr = expr.xreplace(syms)
        for fn in {a.func for a in expr.atoms(sp.core.function.AppliedUndef)}:
            if fn.__name__ in names:
                expr = expr.replace(fn, sp.Function(names[fn.__name__]))
        return expr


def _params_tuple(owner: str, params: Mapping[str, ParamLike] | None) -> tuple:
    if params is None:
        return ()
    if not isinstance(params, Mapping):
        raise ModelError(f"params of {owner!r} must be a mapping of name to value")
    out = []
    for key, value in params.items():
        key = str(key)
        if not _NAME.match(key) or key in _RESERVED:
            raise ModelError(f"parameter name {key!r} of {owner!r} is not a valid name")
        out.append((key, param_value(value, owner)))
    return tuple(sorted(out))


def _undeclared(what: str, extra: set, law: sp.Basic, declared, port=None) -> str:
    """The message of a law using symbols it does not declare, with hints: a symbol named
    like the time or port variable but not it, and the declared parameters it leaves out."""
    names = ", ".join(sorted(map(str, extra)))
    msg = f"{what} uses {names}: declare them in params="
    twins = sorted(str(s) for s in extra if str(s) in {"t", str(port)})
    if twins:
        msg += f"; {', '.join(twins)} is not bondgraph's own symbol (import it from bondgraph)"
    unused = sorted(str(s) for s in declared if s not in law.free_symbols)
    if unused:
        msg += f"; declared in params= but unused in this law: {', '.join(unused)}"
    return msg + (f" (the port variable is {port})" if port is not None else "")


@dataclass(frozen=True)
class ValuedElement(Element):
    """An element with an optional value and optional named law parameters.

    The base of sources, R, C, I and the two-ports.  ``params`` is given as a mapping of
    name to value (or as pairs) and kept as sorted pairs, so that the element stays
    immutable and hashable.

    Examples
    --------
    >>> r = R("V", flow_law=sp.Symbol("Cd") * effort, params={"Cd": 2.0})
    >>> isinstance(r, ValuedElement), r.params, r.uses_value
    (True, (('Cd', 2.0),), False)
    """

    value: ParamLike | None = None
    params: Mapping[str, ParamLike] | tuple[tuple[str, ParamLike], ...] = field(
        default=(), kw_only=True
    )
    #: what the element's own value is, for messages (e.g. "resistance")
    quantity: ClassVar[str] = "value"
    #: True when a negative value would make the element generate energy
    nonnegative: ClassVar[bool] = False
    #: True when the value may have either sign but not be 0 (a ratio): an interval across 0
    nonzero: ClassVar[bool] = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.value is not None:
            object.__setattr__(self, "value", param_value(self.value, self.name))
            number = self.value.nominal if isinstance(self.value, Uncertain) else self.value
            if self.uses_value and isinstance(number, float):
                self.check_value(number)
                check_interval(
                    self.value,
                    f"{self.kind} {self.name!r}",
                    self.quantity,
                    nonnegative=self.nonnegative,
                    nonzero=self.nonzero,
                )
        if not isinstance(self.params, tuple):
            object.__setattr__(self, "params", _params_tuple(self.name, self.params))

    def value_problem(self, value: float) -> str | None:
        """Why ``value`` is not admissible as the element's own value, or None if it is.

        A value must be finite; a resistance, an inertia and a compliance must also be
        ``>= 0`` (a negative one would generate energy, which a passive element cannot).
        Zero is admissible here (an ideal frictionless bearing, a massless link); the
        simulator rejects it only where its equations divide by it (an I in integral
        causality, f = p / I).  Of an :class:`~bondgraph.uncertainty.Uncertain` value the
        nominal is checked here; an interval reaching below 0 (or, for a ratio, across 0)
        gives an :class:`~bondgraph.uncertainty.IntervalWarning` naming the element (one
        reaching 0 does not: a BG-LFT bound may, as ``Uncertain(0.03, 0.03)`` does).

        Parameters
        ----------
        value : float

        Returns
        -------
        str or None

        Examples
        --------
        >>> I("Jm", 0.03).value_problem(-1.0)
        'an inertia must be >= 0, got -1 (a negative one would generate energy)'
        >>> TF("N", 30).value_problem(-30.0) is None   # a reversing gear
        True
        """
        if not math.isfinite(value):
            return f"its {self.quantity} must be finite, got {value}"
        if self.nonnegative and value < 0:
            article = "an" if self.quantity[0] in "aeiou" else "a"
            return (
                f"{article} {self.quantity} must be >= 0, got {value:.6g} "
                "(a negative one would generate energy)"
            )
        return None

    def check_value(self, value: float) -> None:
        """Raise :class:`ModelError` naming the element unless ``value`` is admissible.

        See :meth:`value_problem` for the rules.

        Parameters
        ----------
        value : float

        Examples
        --------
        >>> R("fm", 0.4).check_value(0.0)
        >>> R("fm", 0.4).check_value(-0.1)
        Traceback (most recent call last):
        ...
        bondgraph.errors.ModelError: R 'fm': a resistance must be >= 0, got -0.1 (a negative \
one would generate energy)
        """
        problem = self.value_problem(value)
        if problem:
            raise ModelError(f"{self.kind} {self.name!r}: {problem}")

    @property
    def law_symbols(self) -> dict[sp.Symbol, ParamLike]:
        return {sp.Symbol(k): v for k, v in self.params}

    @property
    def parameters(self) -> dict[sp.Symbol, ParamLike | None]:
        out: dict[sp.Symbol, ParamLike | None] = {}
        if self.uses_value:
            out[self.symbol] = self.value
        out.update(self.law_symbols)
        return out

    @property
    def uses_value(self) -> bool:
        """True when the element's own value enters its law (False for a law of its own)."""
        return True

    def _renamed_fields(self, names: Mapping[str, str]) -> dict:
        return {
            "name": names.get(self.name, self.name),
            "params": tuple(sorted((names.get(k, k), v) for k, v in self.params)),
        }

    def _check_law(self, law: sp.Expr | None, placeholder: sp.Symbol, label: str) -> None:
        if law is None:
            return
        if not isinstance(law, sp.Expr):
            raise ModelError(f"{label} of {self.name!r} must be a sympy expression, got {law!r}")
        allowed = {placeholder, t} | set(self.law_symbols)
        extra = law.free_symbols - allowed
        if extra:
            where = f"{label} of {self.kind} {self.name!r}"
            raise ModelError(_undeclared(where, extra, law, self.law_symbols, placeholder))


# --- sources -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Source(ValuedElement):
    """Base of the sources; the law gives the imposed effort (Se) or flow (Sf)."""

    law: sp.Expr | None = field(default=None, kw_only=True)
    #: False for a disturbance: an input the simulator is given but the diagnosis cannot see
    known: bool = field(default=True, kw_only=True)
    imposes: ClassVar[str] = "effort"
    modulated: ClassVar[bool] = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.law is not None:
            if not isinstance(self.law, sp.Expr):
                raise ModelError(f"law of {self.name!r} must be a sympy expression")
            extra = self.law.free_symbols - {t} - set(self.law_symbols)
            if extra:
                where = f"law of {self.kind} {self.name!r}"
                raise ModelError(_undeclared(where, extra, self.law, self.law_symbols))
        if not self.modulated and self.law is not None:
            raise ModelError(f"{self.kind} {self.name!r} is constant: use M{self.kind} for a law")
        if not self.known and (not self.modulated or self.law is not None):
            raise ModelError(
                f"{self.kind} {self.name!r}: only a modulated source without a law can be unknown"
            )

    @property
    def uses_value(self) -> bool:
        return not self.modulated

    @property
    def output(self) -> sp.Expr:
        """The imposed effort or flow, as an expression of time, signals and parameters."""
        if self.law is not None:
            return self.law
        if self.modulated:
            return signal(self.name)
        return self.symbol

    @property
    def input_signal(self) -> str | None:
        """The name of the known input this source reads (None for a constant source)."""
        return self.name if self.modulated and self.law is None else None

    def renamed(self, names: Mapping[str, str]) -> Source:
        return type(self)(
            value=self.value,
            law=self._rename_expr(self.law, names),
            known=self.known,
            **self._renamed_fields(names),
        )

    def __repr__(self) -> str:
        if self.modulated:
            extra = f", law={self.law}" if self.law is not None else ""
            extra += "" if self.known else ", known=False"
            return f"{self.kind}({self.name!r}{extra})"
        return f"{self.kind}({self.name!r}, {self.value!r})"


@dataclass(frozen=True, repr=False)
class Se(Source):
    """Constant effort source, ``Se("g", 9.81)``.

    Examples
    --------
    >>> Se("V0", 12.0).output
    V0
    """

    kind: ClassVar[str] = "Se"


@dataclass(frozen=True, repr=False)
class Sf(Source):
    """Constant flow source, ``Sf("Q0", 1e-4)``.

    Examples
    --------
    >>> Sf("Q0", 1e-4).imposes
    'flow'
    """

    kind: ClassVar[str] = "Sf"
    imposes: ClassVar[str] = "flow"


@dataclass(frozen=True, repr=False)
class MSe(Source):
    """Modulated effort source: a known input ``U(t)`` or a law of time and signals.

    ``known=False`` makes it a disturbance (say, an unknown load torque): the simulator
    takes its value, the diagnosis treats it as unknown and eliminates it or loses the ARR.

    Examples
    --------
    >>> MSe("U").output
    U(t)
    """

    kind: ClassVar[str] = "MSe"
    modulated: ClassVar[bool] = True


@dataclass(frozen=True, repr=False)
class MSf(Source):
    """Modulated flow source: a known input ``Q(t)`` or a law of time and signals.

    Examples
    --------
    >>> MSf("Qp").output
    Qp(t)
    """

    kind: ClassVar[str] = "MSf"
    imposes: ClassVar[str] = "flow"
    modulated: ClassVar[bool] = True


# --- passive one-ports -----------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class R(ValuedElement):
    """Resistor: linear ``e = R f``, or a law ``effort_law(flow)`` / ``flow_law(effort)``.

    A law given one way is inverted where the causality needs the other way: sympy's
    unique solution when it holds on both sides of 0, else by peeling strictly monotone
    layers (signed powers ``c sign(x) |x|**p`` and ``c x |x|**(p-1)``, odd powers,
    ``exp``/``log``, ``sinh``, ``tanh``, ``atan``... and their compositions).  Both laws
    may be given (say, a valve's flow law and its inverse as the data sheet writes it):
    they are checked against each other at sample points, law parameters at their
    nominal values, and each is used in its own direction.

    Examples
    --------
    >>> import sympy as sp
    >>> R("Rv", 2.0).flow_of(sp.Symbol("x"))
    x/Rv
    >>> valve = R("V2", flow_law=sp.Symbol("Cd") * sp.sign(effort) * sp.sqrt(sp.Abs(effort)),
    ...           params={"Cd": 8e-4})
    >>> valve.effort_of(sp.Symbol("Q"))
    Q**2*sign(Q)/Cd**2
    """

    effort_law: sp.Expr | None = field(default=None, kw_only=True)
    flow_law: sp.Expr | None = field(default=None, kw_only=True)
    kind: ClassVar[str] = "R"
    quantity: ClassVar[str] = "resistance"
    nonnegative: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_law(self.effort_law, flow, "effort_law")
        self._check_law(self.flow_law, effort, "flow_law")
        if self.effort_law is not None and self.flow_law is not None:
            self._check_inverse_pair()

    def _check_inverse_pair(self) -> None:
        """Both laws given: each must undo the other at sample points on both sides of 0."""
        y = sp.Dummy("y")
        checked = 0
        for forward, var, back, label in (
            (self.effort_law, flow, self.flow_law.xreplace({effort: y}), "flow"),
            (self.flow_law, effort, self.effort_law.xreplace({flow: y}), "effort"),
        ):
            n, bad = round_trip(forward, back, var, y, self.law_symbols)
            checked += n
            if bad is not None:
                x0, fx, back_x = bad
                first, second = (
                    ("effort_law", "flow_law") if label == "flow" else ("flow_law", "effort_law")
                )
                raise ModelError(
                    f"R {self.name!r}: effort_law and flow_law disagree: at {label} = {x0:g}, "
                    f"{first} gives {float(fx):.6g} and {second} maps that back to "
                    f"{'nothing real' if back_x is None else f'{float(back_x):.6g}'} "
                    "(law parameters at their nominal values)"
                )
        if not checked:
            raise ModelError(
                f"R {self.name!r}: effort_law and flow_law cannot be checked against each "
                "other: no sample point where both are defined"
            )

    @property
    def is_linear(self) -> bool:
        return self.effort_law is None and self.flow_law is None

    @property
    def uses_value(self) -> bool:
        return self.is_linear

    def effort_of(self, f: sp.Expr) -> sp.Expr:
        """Effort as a function of the flow into the element (resistance causality)."""
        if self.is_linear:
            return self.symbol * f
        if self.effort_law is not None:
            return self.effort_law.xreplace({flow: f})
        return self._inverse_flow_law.xreplace({effort: f})

    def flow_of(self, e: sp.Expr) -> sp.Expr:
        """Flow into the element as a function of its effort (conductance causality)."""
        if self.is_linear:
            return e / self.symbol
        if self.flow_law is not None:
            return self.flow_law.xreplace({effort: e})
        return self._inverse_effort_law.xreplace({flow: e})

    @cached_property
    def _inverse_effort_law(self) -> sp.Expr:
        # the result is a law in `flow` standing for the effort argument
        return invert_law(self.effort_law, flow, f"R {self.name!r}", "flow", self.law_symbols)

    @cached_property
    def _inverse_flow_law(self) -> sp.Expr:
        return invert_law(self.flow_law, effort, f"R {self.name!r}", "effort", self.law_symbols)

    def renamed(self, names: Mapping[str, str]) -> R:
        return R(
            value=self.value,
            effort_law=self._rename_expr(self.effort_law, names),
            flow_law=self._rename_expr(self.flow_law, names),
            **self._renamed_fields(names),
        )

    def __repr__(self) -> str:
        if self.is_linear:
            return f"R({self.name!r}, {self.value!r})"
        laws = [
            f"{which}={law}"
            for which, law in (("effort_law", self.effort_law), ("flow_law", self.flow_law))
            if law is not None
        ]
        return f"R({self.name!r}, {', '.join(laws)})"


@dataclass(frozen=True, repr=False)
class Storage(ValuedElement):
    """The common part of C and I: a stored quantity and the law of the port variable in it.

    A storage element holds a state ``x`` (displacement for C, momentum for I) and gives its
    output port variable (effort for C, flow for I) either linearly, ``x / theta``, or by
    a law ``law(x)`` of the class's state symbol.  Integral causality reads the output from
    the state (:meth:`output_of_state`); derivative causality needs the inverse
    (:meth:`state_of_output`), found once and checked at sample points.

    Examples
    --------
    >>> import sympy as sp
    >>> isinstance(C("C1", 1e-3), Storage), C("C1", 1e-3).output_of_state(sp.Symbol("q"))
    (True, q/C1)
    """

    state: ClassVar[sp.Symbol]
    law_field: ClassVar[str]

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_law(self.law, self.state, self.law_field)

    @property
    def law(self) -> sp.Expr | None:
        """The nonlinear law of the output in :attr:`state`, or None when linear."""
        return getattr(self, self.law_field)

    @property
    def is_linear(self) -> bool:
        return self.law is None

    @property
    def uses_value(self) -> bool:
        return self.is_linear

    def output_of_state(self, x: sp.Expr) -> sp.Expr:
        """The output port variable as a function of the stored quantity (integral causality)."""
        if self.is_linear:
            return x / self.symbol
        return self.law.xreplace({self.state: x})

    def state_of_output(self, y: sp.Expr) -> sp.Expr:
        """The stored quantity as a function of the output variable (derivative causality)."""
        if self.is_linear:
            return self.symbol * y
        return self._inverse_law.xreplace({self.state: y})

    @cached_property
    def _inverse_law(self) -> sp.Expr:
        # the state as a law in the state symbol standing for the output
        return invert_law(
            self.law, self.state, f"{self.kind} {self.name!r}", self.state.name, self.law_symbols
        )

    def renamed(self, names: Mapping[str, str]) -> Storage:
        law = {self.law_field: self._rename_expr(self.law, names)}
        return type(self)(value=self.value, **law, **self._renamed_fields(names))

    def __repr__(self) -> str:
        if self.is_linear:
            return f"{self.kind}({self.name!r}, {self.value!r})"
        return f"{self.kind}({self.name!r}, {self.law_field}={self.law})"


@dataclass(frozen=True, repr=False)
class C(Storage):
    """Capacitor (spring, tank): linear ``e = q / C``, or ``effort_law(displacement)``.

    Examples
    --------
    >>> import sympy as sp
    >>> C("C1", 1e-3).effort_of_displacement(sp.Symbol("q"))
    q/C1
    """

    effort_law: sp.Expr | None = field(default=None, kw_only=True)
    kind: ClassVar[str] = "C"
    quantity: ClassVar[str] = "compliance"
    nonnegative: ClassVar[bool] = True
    state: ClassVar[sp.Symbol] = displacement
    law_field: ClassVar[str] = "effort_law"

    def effort_of_displacement(self, q: sp.Expr) -> sp.Expr:
        """Effort as a function of the stored displacement (integral causality)."""
        return self.output_of_state(q)

    def displacement_of_effort(self, e: sp.Expr) -> sp.Expr:
        """Displacement as a function of the effort (derivative causality)."""
        return self.state_of_output(e)


@dataclass(frozen=True, repr=False)
class I(Storage):
    """Inertia (inductance, mass): linear ``f = p / I``, or ``flow_law(momentum)``.

    Examples
    --------
    >>> import sympy as sp
    >>> I("La", 0.085).momentum_of_flow(sp.Symbol("x"))
    La*x
    """

    flow_law: sp.Expr | None = field(default=None, kw_only=True)
    kind: ClassVar[str] = "I"
    quantity: ClassVar[str] = "inertia"
    nonnegative: ClassVar[bool] = True
    state: ClassVar[sp.Symbol] = momentum
    law_field: ClassVar[str] = "flow_law"

    def flow_of_momentum(self, p: sp.Expr) -> sp.Expr:
        """Flow as a function of the momentum (integral causality)."""
        return self.output_of_state(p)

    def momentum_of_flow(self, f: sp.Expr) -> sp.Expr:
        """Momentum as a function of the flow (derivative causality)."""
        return self.state_of_output(f)


# --- two-ports ---------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class TwoPort(ValuedElement):
    """TF or GY (and MTF, MGY): port 1 is the bond into the element, port 2 the bond out.

    Examples
    --------
    >>> isinstance(TF("N", 30), TwoPort), TF("N", 30).modulus
    (True, N)
    """

    modulus_law: sp.Expr | None = field(default=None, kw_only=True)
    n_ports: ClassVar[int | None] = 2
    modulated: ClassVar[bool] = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.modulated:
            if self.modulus_law is None or not isinstance(self.modulus_law, sp.Expr):
                raise ModelError(f"{self.kind} {self.name!r} needs a sympy modulus expression")
            extra = self.modulus_law.free_symbols - {t} - set(self.law_symbols)
            if extra:
                where = f"modulus of {self.kind} {self.name!r}"
                raise ModelError(_undeclared(where, extra, self.modulus_law, self.law_symbols))
        elif self.modulus_law is not None:
            raise ModelError(f"{self.kind} {self.name!r}: use M{self.kind} for a modulus law")

    @property
    def uses_value(self) -> bool:
        return not self.modulated

    @property
    def modulus(self) -> sp.Expr:
        """The ratio: the element's symbol, or the modulus expression of an MTF/MGY."""
        return self.modulus_law if self.modulated else self.symbol

    def renamed(self, names: Mapping[str, str]) -> TwoPort:
        return type(self)(
            value=self.value,
            modulus_law=self._rename_expr(self.modulus_law, names),
            **self._renamed_fields(names),
        )

    def __repr__(self) -> str:
        if self.modulated:
            return f"{self.kind}({self.name!r}, modulus={self.modulus_law})"
        return f"{self.kind}({self.name!r}, {self.value!r})"


@dataclass(frozen=True, repr=False)
class TF(TwoPort):
    """Transformer of ratio n: ``f1 = n f2`` and ``e2 = n e1`` (port 1 = bond in).

    For the gear of the DC-motor joint (:mod:`bondgraph.examples.dc_motor`), ``TF("N", 30)``
    wired motor -> TF -> load means motor speed = 30 x load speed.

    Examples
    --------
    >>> TF("N", 30).modulus
    N
    """

    kind: ClassVar[str] = "TF"
    quantity: ClassVar[str] = "ratio"
    nonzero: ClassVar[bool] = True


@dataclass(frozen=True, repr=False)
class GY(TwoPort):
    """Gyrator of ratio r: ``e1 = r f2`` and ``e2 = r f1`` (port 1 = bond in).

    Examples
    --------
    >>> GY("K", 0.043).kind
    'GY'
    """

    kind: ClassVar[str] = "GY"
    quantity: ClassVar[str] = "ratio"
    nonzero: ClassVar[bool] = True


class _Modulated(TwoPort):
    """An MTF or MGY: no value of its own, a modulus law of parameters and signals."""

    modulated: ClassVar[bool] = True

    def __init__(self, name: str, modulus_law: sp.Expr | None = None, *, params=()) -> None:
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "value", None)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "modulus_law", modulus_law)
        self.__post_init__()

    def renamed(self, names: Mapping[str, str]) -> _Modulated:
        fields = self._renamed_fields(names)
        return type(self)(
            fields["name"], self._rename_expr(self.modulus_law, names), params=fields["params"]
        )


@dataclass(frozen=True, repr=False, init=False)
class MTF(_Modulated):
    """Modulated transformer: the ratio is an expression of parameters and signals.

    Examples
    --------
    >>> import sympy as sp
    >>> MTF("m", modulus_law=sp.cos(signal("theta"))).modulus
    cos(theta(t))
    """

    kind: ClassVar[str] = "MTF"


@dataclass(frozen=True, repr=False, init=False)
class MGY(_Modulated):
    """Modulated gyrator: the ratio is an expression of parameters and signals.

    Examples
    --------
    >>> import sympy as sp
    >>> MGY("g", modulus_law=sp.Symbol("k0") * signal("ifield"), params={"k0": 1.0}).kind
    'MGY'
    """

    kind: ClassVar[str] = "MGY"


@dataclass(frozen=True, repr=False)
class IField(Element):
    """Multiport inertia of coupled rigid bodies: kinetic co-energy ``T* = v^T M(q) v / 2``.

    Port k (the k-th bond *into* the element, in bond order) carries the generalised force
    and velocity of coordinate ``coordinates[k]``; each port must come from a 1-junction,
    whose displacement is that coordinate.  In integral causality the element gives the
    Hamiltonian state equations (states: the momenta ``p = M(q) v`` and the coordinates);
    in derivative causality Lagrange's equations
    ``e_k = d/dt (dT*/dv_k) - dT*/dq_k`` (Lagrange's equations; ``docs/causality.md``, the I-field).

    Parameters
    ----------
    name : str
    coordinates : sequence of str
        Names of the generalised coordinates, in port order; ``mass_matrix`` uses them as
        symbols.
    mass_matrix : sympy Matrix
        Symmetric, positive definite, a function of the coordinates and of ``params``.
    params : mapping of str to value
        The parameters of the mass matrix (masses, inertias, a payload), each a number or
        an :class:`~bondgraph.uncertainty.Uncertain`: an uncertain one enters the ARRs'
        thresholds (the mass matrix is affine in masses, so its bound is exact), and each
        is a fault candidate of the signature matrix.

    Examples
    --------
    >>> import sympy as sp
    >>> q2, m = sp.symbols("q2 m")
    >>> arm = IField("arm", ("q1", "q2"), sp.Matrix([[2 + sp.cos(q2), 1], [1, m]]),
    ...              params={"m": 1.0})
    >>> arm.coenergy([1, 0], [0, 0])
    3/2
    """

    coordinates: tuple[str, ...] = ()
    mass_matrix: sp.ImmutableMatrix = field(default_factory=lambda: sp.ImmutableMatrix([]))
    params: tuple = field(default=(), kw_only=True)
    kind: ClassVar[str] = "IField"
    n_ports: ClassVar[int | None] = None

    def __post_init__(self) -> None:
        super().__post_init__()
        coords = tuple(str(c) for c in self.coordinates)
        object.__setattr__(self, "coordinates", coords)
        if not coords:
            raise ModelError(f"IField {self.name!r} needs at least one coordinate")
        for c in coords:
            if not _NAME.match(c) or c in _RESERVED:
                raise ModelError(f"IField {self.name!r}: coordinate name {c!r} is not valid")
        if len(set(coords)) != len(coords):
            raise ModelError(f"IField {self.name!r}: duplicate coordinate names {coords}")
        if not isinstance(self.params, tuple):
            object.__setattr__(self, "params", _params_tuple(self.name, self.params))
        try:
            M = sp.ImmutableMatrix(self.mass_matrix)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"IField {self.name!r}: mass_matrix is not a matrix: {exc}") from exc
        n = len(coords)
        if M.shape != (n, n):
            raise ModelError(
                f"IField {self.name!r}: mass_matrix is {M.shape[0]}x{M.shape[1]}, "
                f"expected {n}x{n} for coordinates {coords}"
            )
        if any(sp.simplify(M[i, j] - M[j, i]) != 0 for i in range(n) for j in range(i)):
            raise ModelError(f"IField {self.name!r}: mass_matrix must be symmetric")
        allowed = set(self.coordinate_symbols) | {sp.Symbol(k) for k, _ in self.params}
        extra = M.free_symbols - allowed
        if extra:
            declared = {sp.Symbol(k) for k, _ in self.params}
            msg = _undeclared(f"IField {self.name!r}: mass_matrix", extra, M, declared)
            raise ModelError(msg.replace("params=", "params= or as coordinates", 1))
        object.__setattr__(self, "mass_matrix", M)

    @property
    def coordinate_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(c) for c in self.coordinates)

    @property
    def parameters(self) -> dict[sp.Symbol, ParamLike | None]:
        return {sp.Symbol(k): v for k, v in self.params}

    def mass(self, q, nominal: bool = True) -> sp.Matrix:
        """M(q) with the coordinates replaced by ``q``.

        Parameters
        ----------
        q : sequence
            Values (or expressions) of the coordinates, in port order.
        nominal : bool
            True (the default): the parameters with a value take it (the nominal value of
            an :class:`~bondgraph.uncertainty.Uncertain` one), so that numbers give a
            number; False: they stay symbols (as in the ARRs, whose thresholds cover an
            uncertain mass or payload over its whole range).

        Returns
        -------
        sympy.Matrix

        Examples
        --------
        >>> import sympy as sp
        >>> from bondgraph import Uncertain
        >>> m = sp.Symbol("m")
        >>> arm = IField("arm", ("q1",), sp.Matrix([[1 + m]]), params={"m": Uncertain(0.5, 0.5)})
        >>> arm.mass([0.0]), arm.mass([0.0], nominal=False)
        (Matrix([[1.5]]), Matrix([[m + 1]]))
        """
        M = self.mass_matrix.xreplace(dict(zip(self.coordinate_symbols, q, strict=True)))
        if nominal:
            M = M.xreplace(
                {
                    sp.Symbol(k): sp.Float(getattr(v, "nominal", v))
                    for k, v in self.params
                    if v is not None
                }
            )
        return sp.Matrix(M)

    def coenergy(self, v, q) -> sp.Expr:
        """T*(q, v) = v^T M(q) v / 2 (the parameters as symbols)."""
        v = sp.Matrix(v)
        return (v.T * self.mass(q, nominal=False) * v)[0, 0] / 2

    def lagrange_forces(self, v, q, time: sp.Symbol = t) -> list[sp.Expr]:
        """``d/dt (M(q) v)_k - dT*/dq_k`` for velocities and coordinates given in time."""
        v = sp.Matrix(v)
        p = self.mass(q, nominal=False) * v
        out = []
        for k, qk in enumerate(self.coordinate_symbols):
            dM = sp.Matrix(sp.diff(self.mass_matrix, qk)).xreplace(
                dict(zip(self.coordinate_symbols, q, strict=True))
            )
            out.append(sp.diff(p[k], time) - (v.T * dM * v)[0, 0] / 2)
        return out

    def renamed(self, names: Mapping[str, str]) -> IField:
        rename = {sp.Symbol(k): sp.Symbol(names[k]) for k, _ in self.params if k in names}
        rename.update({sp.Symbol(c): sp.Symbol(names[c]) for c in self.coordinates if c in names})
        return IField(
            names.get(self.name, self.name),
            tuple(names.get(c, c) for c in self.coordinates),
            self.mass_matrix.xreplace(rename),
            params=tuple(sorted((names.get(k, k), v) for k, v in self.params)),
        )

    def __repr__(self) -> str:
        return f"IField({self.name!r}, coordinates={self.coordinates})"


# --- junctions and sensors ------------------------------------------------------------------


@dataclass(frozen=True)
class Junction(Element):
    """Base of the 0- and 1-junctions."""

    n_ports: ClassVar[int | None] = None
    common: ClassVar[str] = "effort"

    def renamed(self, names: Mapping[str, str]) -> Junction:
        return type(self)(names.get(self.name, self.name))


@dataclass(frozen=True)
class Zero(Junction):
    """0-junction: a common effort, flows sum to zero.

    Examples
    --------
    >>> Zero("p1").common
    'effort'
    """

    kind: ClassVar[str] = "0"


@dataclass(frozen=True)
class One(Junction):
    """1-junction: a common flow, efforts sum to zero.

    Examples
    --------
    >>> One("je").common
    'flow'
    """

    kind: ClassVar[str] = "1"
    common: ClassVar[str] = "flow"


@dataclass(frozen=True)
class Sensor(Element):
    """Base of the sensors: they draw no power and report a measured signal.

    ``bound`` is the sensor's error bound (|measured - true| <= bound); None means exact.
    """

    bound: float | None = None
    #: quantisation step (an encoder's resolution); the error bound is at least half of it
    resolution: float | None = field(default=None, kw_only=True)
    measures: ClassVar[str] = "effort"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.resolution is not None:
            q = param_value(self.resolution, self.name)
            if not isinstance(q, float) or q <= 0:
                raise ModelError(f"resolution of sensor {self.name!r} must be a number > 0")
            object.__setattr__(self, "resolution", q)
            if self.bound is None:
                object.__setattr__(self, "bound", q / 2)
        if self.bound is not None:
            b = param_value(self.bound, self.name)
            if not isinstance(b, float) or b < 0:
                raise ModelError(f"error bound of sensor {self.name!r} must be a number >= 0")
            object.__setattr__(self, "bound", b)
            if self.resolution is not None and b < self.resolution / 2 * (1 - 1e-12):
                raise ModelError(
                    f"error bound {b} of sensor {self.name!r} is below half its resolution "
                    f"{self.resolution}: quantisation alone can exceed it"
                )

    @property
    def signal(self) -> sp.Expr:
        """The measured signal ``name(t)``."""
        return signal(self.name)

    def renamed(self, names: Mapping[str, str]) -> Sensor:
        return type(self)(names.get(self.name, self.name), self.bound, resolution=self.resolution)


@dataclass(frozen=True)
class De(Sensor):
    """Effort sensor on a 0-junction.

    Examples
    --------
    >>> De("v", bound=0.01).signal
    v(t)
    """

    kind: ClassVar[str] = "De"


@dataclass(frozen=True)
class Df(Sensor):
    """Flow sensor on a 1-junction; ``integral=True`` measures the displacement (encoder).

    Examples
    --------
    >>> Df("theta", integral=True).measures
    'displacement'
    """

    integral: bool = False
    kind: ClassVar[str] = "Df"

    @property
    def measures(self) -> str:  # type: ignore[override]
        return "displacement" if self.integral else "flow"

    def renamed(self, names: Mapping[str, str]) -> Df:
        return Df(
            names.get(self.name, self.name), self.bound, self.integral, resolution=self.resolution
        )
