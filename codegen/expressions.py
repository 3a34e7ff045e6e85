"""A named set of expressions over sampled signals, their derivatives and parameters.

:class:`ExpressionSet` is the one description that the numeric evaluators
(:mod:`codegen.numeric`), the derivative-free evaluation (:mod:`codegen.filters`) and the
source generators (:mod:`codegen.c`, :mod:`codegen.octave`, :mod:`codegen.python`) share.
Each raw sampled signal is listed with the symbols that stand for its derivatives of order
0, 1, 2, ... in the expressions, so that a derivative is never taken by the expressions
themselves but supplied by a derivative estimator.

Examples
--------
>>> import sympy as sp
>>> i, di, U = sp.symbols("i di U")
>>> La, Ra = sp.symbols("La Ra")
>>> es = ExpressionSet("coil", {"r": U - La * di - Ra * i},
...                    signals={"i": [i, di], "U": [U]}, params={La: 0.1, Ra: 2.0})
>>> es.symbols
(i, di, U)
>>> es.max_order
1
"""

from __future__ import annotations

import keyword
import math
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import sympy as sp

from codegen.errors import ExpressionError
from codegen.numeric import CompiledExpressions, compile_expressions

if TYPE_CHECKING:
    import numpy as np

__all__ = ["ExpressionSet", "check_identifier"]

# Names that would clash in one of the generated languages (C99, Octave, Python).
_RESERVED = frozenset(
    {
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
        "end",
        "endif",
        "endfor",
        "endwhile",
        "endfunction",
        "function",
        "global",
        "persistent",
        "otherwise",
        "until",
        "unwind_protect",
        "dt",
        "size_t",
        "ans",
        "pi",
        "Inf",
        "NaN",
    }
) | frozenset(keyword.kwlist)


def check_identifier(name: str, what: str) -> str:
    """Check that *name* is usable as an identifier in C99, Octave and Python.

    Parameters
    ----------
    name : str
        The proposed name.
    what : str
        What the name is for, used in the error message.

    Returns
    -------
    str
        *name*, unchanged.

    Raises
    ------
    ExpressionError
        If the name is not an ASCII identifier, starts with an underscore or is reserved.

    Examples
    --------
    >>> check_identifier("omega_d1", "symbol")
    'omega_d1'
    """
    if (
        not isinstance(name, str)
        or not name.isidentifier()
        or not name.isascii()
        or name.startswith("_")
        or name in _RESERVED
    ):
        raise ExpressionError(
            f"{what} {name!r} is not usable as an identifier in C, Octave and Python "
            "(ASCII letters, digits and '_', not starting with '_' or a digit, not reserved)"
        )
    return name


def _checked_alarms(
    alarms: Mapping[str, Sequence[str]], exprs: Mapping[str, sp.Expr]
) -> dict[str, tuple[str, str, str]]:
    """The alarm specification of an :class:`ExpressionSet`, each name checked."""
    out = {}
    for alarm, spec in dict(alarms).items():
        check_identifier(alarm, "alarm name")
        if alarm in exprs:
            raise ExpressionError(f"alarm {alarm!r} has the name of an output")
        if isinstance(spec, str) or len(spec) != 3:
            raise ExpressionError(f"alarm {alarm!r} must be (residual, lower, upper)")
        for n in spec:
            if n not in exprs:
                raise ExpressionError(f"alarm {alarm!r} names unknown output {n!r}")
        out[alarm] = (str(spec[0]), str(spec[1]), str(spec[2]))
    return out


def _freeze_mapping(m: Mapping[Any, Any]) -> types.MappingProxyType[Any, Any]:
    return types.MappingProxyType(dict(m))


@dataclass(frozen=True, eq=True)
class ExpressionSet:
    """Named expressions over sampled signals (and their derivatives) and parameters.

    Parameters
    ----------
    name : str
        Name of the set (the model); becomes the prefix of generated functions.
    expressions : mapping of str to sympy expression
        The outputs (for instance residuals and thresholds), by name, in output order.
    signals : mapping of str to sequence of sympy symbols
        Each raw sampled signal, with the symbols standing for its derivatives of order
        0, 1, 2, ... in the expressions: ``{"i": [i, di], "U": [U]}``.
    params : mapping of sympy symbol to float
        The parameter values (all bound: the generated code inlines them).
    description : str, optional
        Free text copied into generated headers.
    startup : mapping of str to (str, str, int), optional
        Bounds to widen by the filters' start-up transient when evaluated from raw samples:
        ``{bound: (residual, threshold, side)}`` adds ``side (|residual_0| + threshold_0)
        phi(t)`` to output ``bound``, where ``residual_0``, ``threshold_0`` are those outputs
        on the first raw samples with every derivative zero and ``phi = 1 - F[step]``.  The
        filters start as if the signals had been constant before the first sample; for a
        linear time-invariant residual this term is exactly what that fictitious history
        adds (``bondgraph.evaluation`` derives it), so the bound stays valid from the start.
    alarms : mapping of str to (str, str, str), optional
        Alarm flags of the generated state machines (``<name>_step``): ``{alarm: (residual,
        lower, upper)}`` raises ``alarm`` where ``residual < lower - tol`` or ``residual >
        upper + tol``, ``tol = alarm_rtol * max(|lower|, |upper|)``; the outputs named are
        those the step's output vector lists first (residuals, lows, highs, then the flags).
    alarm_rtol : float, optional
        The relative tolerance of that rule (default 0).
    unfiltered : sequence of str, optional
        Raw signals that evaluation from raw samples takes as they are, the derivative
        filter bypassed (each with one symbol, of order 0): bounds fed as signals, such as
        a growing interpolation bound, which a filter would delay.

    Raises
    ------
    ExpressionError
        A name that is not an identifier, a symbol listed twice, or an expression using a
        symbol that is neither a signal symbol nor a parameter.

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx, k = sp.symbols("x dx k")
    >>> es = ExpressionSet("osc", {"r": dx + k * x}, {"x": [x, dx]}, {k: 3.0})
    >>> es.signal_of(dx)
    ('x', 1)
    """

    name: str
    expressions: Mapping[str, sp.Expr]
    signals: Mapping[str, Sequence[sp.Symbol]]
    params: Mapping[sp.Symbol, float] = field(default_factory=dict)
    description: str = ""
    startup: Mapping[str, tuple[str, str, int]] = field(default_factory=dict)
    alarms: Mapping[str, tuple[str, str, str]] = field(default_factory=dict)
    alarm_rtol: float = 0.0
    unfiltered: Sequence[str] = ()

    def __post_init__(self) -> None:
        check_identifier(self.name, "expression set name")
        exprs = {}
        for n, e in self.expressions.items():
            check_identifier(n, "expression name")
            try:
                exprs[n] = sp.sympify(e)
            except (sp.SympifyError, TypeError) as exc:
                raise ExpressionError(f"expression {n!r} is not a sympy expression") from exc
        if not exprs:
            raise ExpressionError(f"expression set {self.name!r} has no expressions")
        sigs: dict[str, tuple[sp.Symbol, ...]] = {}
        seen: dict[sp.Symbol, str] = {}
        for sname, syms in self.signals.items():
            check_identifier(sname, "signal name")
            syms_t = tuple(sp.Symbol(s) if isinstance(s, str) else s for s in syms)
            if not syms_t:
                raise ExpressionError(f"signal {sname!r} lists no symbols")
            for s in syms_t:
                if not isinstance(s, sp.Symbol):
                    raise ExpressionError(f"signal {sname!r}: {s!r} is not a sympy Symbol")
                check_identifier(s.name, f"symbol of signal {sname!r}")
                if s in seen:
                    raise ExpressionError(
                        f"symbol {s} is listed for both signal {seen[s]!r} and {sname!r}"
                    )
                seen[s] = sname
            sigs[sname] = syms_t
        params: dict[sp.Symbol, float] = {}
        for p, v in self.params.items():
            psym = sp.Symbol(p) if isinstance(p, str) else p
            check_identifier(psym.name, "parameter")
            if psym in seen:
                raise ExpressionError(f"parameter {psym} is also a signal symbol")
            try:
                fv = float(v)
            except (TypeError, ValueError) as exc:
                raise ExpressionError(f"parameter {psym} has no numeric value: {v!r}") from exc
            if not math.isfinite(fv):
                raise ExpressionError(f"parameter {psym} is not finite: {fv}")
            params[psym] = fv
        names = {s.name for s in seen} | {p.name for p in params}
        for n, e in exprs.items():
            if n in names:
                raise ExpressionError(f"expression name {n!r} is also a symbol name")
            extra = e.free_symbols - set(seen) - set(params)
            if extra:
                raise ExpressionError(
                    f"expression {n!r} uses unknown symbol(s): "
                    + ", ".join(sorted(str(s) for s in extra))
                )
        object.__setattr__(self, "expressions", _freeze_mapping(exprs))
        object.__setattr__(self, "signals", _freeze_mapping(sigs))
        object.__setattr__(self, "params", _freeze_mapping(params))
        startup = {}
        for bound, spec in dict(self.startup).items():
            try:
                res, thr, side = spec
            except (TypeError, ValueError):
                raise ExpressionError(
                    f"startup entry {bound!r} must be (residual, threshold, side)"
                ) from None
            for n in (bound, res, thr):
                if n not in exprs:
                    raise ExpressionError(f"startup entry {bound!r} names unknown output {n!r}")
            if side not in (1, -1):
                raise ExpressionError(f"startup entry {bound!r}: side must be 1 or -1")
            startup[bound] = (res, thr, int(side))
        object.__setattr__(self, "startup", _freeze_mapping(startup))
        object.__setattr__(self, "alarms", _freeze_mapping(_checked_alarms(self.alarms, exprs)))
        if not (math.isfinite(self.alarm_rtol) and self.alarm_rtol >= 0):
            raise ExpressionError(f"alarm_rtol must be finite and >= 0, got {self.alarm_rtol}")
        for u in self.unfiltered:
            if u not in sigs or len(sigs[u]) != 1:
                raise ExpressionError(
                    f"unfiltered signal {u!r} must be a signal with one symbol (order 0)"
                )
        object.__setattr__(self, "unfiltered", tuple(self.unfiltered))
        object.__setattr__(self, "_cache", {})

    # -- construction from functions of time -------------------------------------------
    @classmethod
    def from_time_functions(
        cls,
        name: str,
        expressions: Mapping[str, sp.Expr],
        params: Mapping[sp.Symbol, float],
        *,
        t: sp.Symbol | None = None,
        description: str = "",
        startup: Mapping[str, tuple[str, str, int]] | None = None,
    ) -> ExpressionSet:
        """Build a set from expressions in ``x(t)`` and ``Derivative(x(t), (t, k))``.

        Each function of time ``x(t)`` becomes the signal ``"x"``, represented by the
        symbol ``x`` (order 0) and ``x_d1``, ``x_d2``, ... for its derivatives.

        Parameters
        ----------
        name : str
            Name of the set.
        expressions : mapping of str to sympy expression
            Expressions over functions of time and parameter symbols.
        params : mapping of sympy symbol to float
            Parameter values.
        t : sympy Symbol, optional
            The time symbol; by default the one found in the expressions (``t``).
        description : str, optional
            Free text for generated headers.
        startup : mapping, optional
            As for the class: bounds to widen by the filters' start-up transient.

        Returns
        -------
        ExpressionSet

        Examples
        --------
        >>> import sympy as sp
        >>> t, La = sp.symbols("t La")
        >>> i = sp.Function("i")(t)
        >>> es = ExpressionSet.from_time_functions("c", {"r": La * i.diff(t)}, {La: 0.1})
        >>> es.expressions["r"], es.signals["i"]
        (La*i_d1, (i, i_d1))
        """
        exprs = {n: sp.sympify(e) for n, e in expressions.items()}
        funcs: dict[str, int] = {}
        tsym = t
        for e in exprs.values():
            for f in e.atoms(sp.core.function.AppliedUndef):
                if len(f.args) != 1 or not isinstance(f.args[0], sp.Symbol):
                    raise ExpressionError(f"{f} is not a function of time alone")
                if tsym is None:
                    tsym = f.args[0]
                elif f.args[0] != tsym:
                    raise ExpressionError(f"{f} is a function of {f.args[0]}, not of {tsym}")
                funcs.setdefault(f.func.__name__, 0)
            for d in e.atoms(sp.Derivative):
                if not isinstance(d.expr, sp.core.function.AppliedUndef):
                    raise ExpressionError(f"derivative {d} is not of a sampled signal")
                order = sum(c for v, c in d.variable_count if v == tsym)
                if order != d.derivative_count:
                    raise ExpressionError(f"derivative {d} is not with respect to {tsym}")
                fname = d.expr.func.__name__
                funcs[fname] = max(funcs.get(fname, 0), order)
        repl: dict[sp.Expr, sp.Symbol] = {}
        signals: dict[str, list[sp.Symbol]] = {}
        for fname in sorted(funcs):
            f = sp.Function(fname)(tsym)
            syms = [sp.Symbol(fname)] + [
                sp.Symbol(f"{fname}_d{k}") for k in range(1, funcs[fname] + 1)
            ]
            signals[fname] = syms
            for k, s in enumerate(syms):
                repl[f if k == 0 else sp.Derivative(f, (tsym, k))] = s
        # Derivatives first, so that x(t) inside Derivative(x(t), t) is not replaced alone.
        new = {}
        for n, e in exprs.items():
            e = e.xreplace({k: v for k, v in repl.items() if isinstance(k, sp.Derivative)})
            new[n] = e.xreplace({k: v for k, v in repl.items() if not isinstance(k, sp.Derivative)})
        return cls(name, new, signals, params, description, dict(startup or {}))

    # -- views -----------------------------------------------------------------------
    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        """All signal symbols, signal by signal, order 0 first.

        Examples
        --------
        >>> import sympy as sp
        >>> x, dx = sp.symbols("x dx")
        >>> ExpressionSet("s", {"r": dx}, {"x": [x, dx]}).symbols
        (x, dx)
        """
        return tuple(s for syms in self.signals.values() for s in syms)

    @property
    def max_order(self) -> int:
        """The highest derivative order listed for any signal.

        Examples
        --------
        >>> import sympy as sp
        >>> x = sp.Symbol("x")
        >>> ExpressionSet("s", {"r": 2 * x}, {"x": [x]}).max_order
        0
        """
        return max((len(s) for s in self.signals.values()), default=1) - 1

    @property
    def names(self) -> tuple[str, ...]:
        """The expression names, in output order.

        Examples
        --------
        >>> import sympy as sp
        >>> x = sp.Symbol("x")
        >>> ExpressionSet("s", {"a": x, "b": -x}, {"x": [x]}).names
        ('a', 'b')
        """
        return tuple(self.expressions)

    def signal_of(self, symbol: sp.Symbol) -> tuple[str, int]:
        """The raw signal and derivative order that *symbol* stands for.

        Parameters
        ----------
        symbol : sympy Symbol
            A signal symbol of this set.

        Returns
        -------
        (str, int)

        Examples
        --------
        >>> import sympy as sp
        >>> x, dx = sp.symbols("x dx")
        >>> ExpressionSet("s", {"r": dx}, {"x": [x, dx]}).signal_of(x)
        ('x', 0)
        """
        for sname, syms in self.signals.items():
            if symbol in syms:
                return sname, syms.index(symbol)
        raise ExpressionError(f"{symbol} is not a signal symbol of {self.name!r}")

    def bound_expressions(self) -> dict[str, sp.Expr]:
        """The expressions with the parameter values substituted.

        Returns
        -------
        dict of str to sympy expression

        Examples
        --------
        >>> import sympy as sp
        >>> x, k = sp.symbols("x k")
        >>> ExpressionSet("s", {"r": k * x}, {"x": [x]}, {k: 2.0}).bound_expressions()
        {'r': 2.0*x}
        """
        sub = {p: sp.Float(v) for p, v in self.params.items()}
        return {n: e.xreplace(sub) for n, e in self.expressions.items()}

    # -- evaluation ----------------------------------------------------------------------
    def compile(self, backend: str = "numpy", **options: Any) -> CompiledExpressions:
        """Compile the set (parameters bound) into an evaluator over the signal symbols.

        Parameters
        ----------
        backend : str
            ``"numpy"`` (default), ``"c"`` or ``"lambdify"``; see
            :func:`codegen.numeric.compile_expressions`.
        **options
            Further keyword arguments of :func:`codegen.numeric.compile_expressions`.

        Returns
        -------
        CompiledExpressions
            Cached: compiling twice with the same options returns the same object.

        Examples
        --------
        >>> import numpy as np, sympy as sp
        >>> x, k = sp.symbols("x k")
        >>> ev = ExpressionSet("s", {"r": k * x}, {"x": [x]}, {k: 2.0}).compile()
        >>> ev({"x": np.array([1.0, 2.0])})["r"]
        array([2., 4.])
        """
        key = (backend, tuple(sorted(options.items())))
        cache: dict[Any, CompiledExpressions] = self._cache  # type: ignore[attr-defined]
        if key not in cache:
            cache[key] = compile_expressions(
                self.expressions, self.symbols, params=self.params, backend=backend, **options
            )
        return cache[key]

    def evaluate(
        self, data: Mapping[str, np.ndarray | float], **options: Any
    ) -> dict[str, np.ndarray]:
        """Evaluate on samples of the signal symbols (derivatives already known).

        Parameters
        ----------
        data : mapping of str to array
            One array per signal symbol name (``"i"``, ``"di"``, ...).
        **options
            Passed to :meth:`compile` (``backend=``, ``nan_policy=`` ...).

        Returns
        -------
        dict of str to ndarray

        Examples
        --------
        >>> import sympy as sp
        >>> x, dx = sp.symbols("x dx")
        >>> ExpressionSet("s", {"r": dx - x}, {"x": [x, dx]}).evaluate({"x": 1.0, "dx": 3.0})
        {'r': array(2.)}
        """
        return self.compile(**options)(data)

    # -- display -------------------------------------------------------------------------
    def __repr__(self) -> str:
        sigs = ", ".join(
            f"{s}: [{', '.join(str(x) for x in syms)}]" for s, syms in self.signals.items()
        )
        return (
            f"ExpressionSet({self.name!r}, {len(self.expressions)} expressions, "
            f"signals {{{sigs}}}, {len(self.params)} params)"
        )

    def __str__(self) -> str:
        desc = f": {self.description}" if self.description else ""
        lines = [f"ExpressionSet {self.name}{desc}"]
        lines += [f"  {n} = {e}" for n, e in self.expressions.items()]
        lines.append(
            "  signals: "
            + ", ".join(
                f"{s} -> ({', '.join(str(x) for x in syms)})" for s, syms in self.signals.items()
            )
        )
        if self.params:
            lines.append("  params: " + ", ".join(f"{p} = {v:g}" for p, v in self.params.items()))
        return "\n".join(lines)

    def to_latex(self) -> str:
        r"""LaTeX of the expressions, one ``name = expr`` per line.

        Returns
        -------
        str

        Examples
        --------
        >>> import sympy as sp
        >>> x = sp.Symbol("x")
        >>> ExpressionSet("s", {"r": x**2}, {"x": [x]}).to_latex()
        '\\begin{aligned}\\mathrm{r} &= x^{2}\\end{aligned}'
        """
        rows = []
        for n, e in self.expressions.items():
            escaped = n.replace("_", r"\_")
            rows.append(rf"\mathrm{{{escaped}}} &= {sp.latex(e)}")
        return r"\begin{aligned}" + r"\\ ".join(rows) + r"\end{aligned}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"
