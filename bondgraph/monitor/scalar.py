"""Straight-line Python for the monitor's per-sample path (no numpy per sample).

The generated functions do the batch filter's arithmetic in the batch filter's order
(:class:`codegen.filters.StateVariableFilter`), so that a record fed sample by sample gives
the numbers of a record fed in blocks.

Examples
--------
>>> import numpy as np
>>> Ad, b0, b1 = np.array([[0.5]]), np.array([0.2]), np.array([0.3])
>>> f = generate_filter_step(2, Ad, b0, b1, 1.0, [0, 0])
>>> S = [1.0, 1.0, 0.0, 0.0]          # a channel at rest on 1, the unit step at 0
>>> f(S, [1.0])                        # the channel stays, the step's lag moves
[1.0, 0.3]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from bondgraph.elements import t as time_symbol
from bondgraph.evaluation import ALARM_RTOL, SAMPLING_SAFETY
from codegen.filters import svf_output_weights
from codegen.numeric import compile_scalar

if TYPE_CHECKING:
    from bondgraph.monitor.core import Monitor

__all__: list[str] = []  # internal to bondgraph.monitor

#: A sampling bound below this times the largest |y| so far is rounding (batch's floor).
FLOOR = 64 * np.finfo(float).eps


def phi_function(expr: sp.Expr) -> Callable[[dict[str, float]], float]:
    """A new signal of the derivative-free nonlinear terms, on one sample's values."""
    atoms = sorted({f for f in expr.atoms(sp.Function) if f.args == (time_symbol,)},
                   key=str)
    syms = [sp.Symbol(f"_y{i}") for i in range(len(atoms))]
    f = compile_scalar([expr.xreplace(dict(zip(atoms, syms, strict=True)))], syms)
    names = [str(a.func) for a in atoms]

    def value(vals: dict[str, float]) -> float:
        return float(f(*[vals[n] for n in names])[0])

    return value


def generate_sample(mon: Monitor, subs) -> Callable[..., tuple]:
    """One sample after the start (sample 2 on) as one straight-line Python function.

    ``f(S, E, C, t, *raw)``: the filters' update (:func:`generate_filter_step`'s lines),
    the sampling bounds' update (``E``, as :meth:`Monitor._eps_update`), the expressions
    (common subexpressions once), the start-up term (``C``: the static bounds) and the
    alarm rule; returns the row of :class:`MonitorBlock`.  The same arithmetic as the
    general path, without a function call or a list per step.
    """
    es = mon._es
    Ad, b0, b1 = mon._coef
    orders = [len(es.signals[n]) - 1 for n in mon._channels] + [0]
    r = repr
    args = [f"y{c}" for c in range(len(mon._channels))]
    lines = [f"def _sample(S, E, C, t, {', '.join(args)}):"]
    lines += _filter_lines(len(mon._channels) + 1, Ad, b0, b1, mon._est.tau, orders, args)
    for i, name in enumerate(mon._samp):
        b = 4 * i
        y = args[mon._channels.index(name)]
        lines += [
            f"    d2 = abs({y} - 2 * E[{b + 1}] + E[{b}])",
            f"    if d2 > E[{b + 2}]:",
            f"        E[{b + 2}] = d2",
            f"    E[{b}] = E[{b + 1}]",
            f"    E[{b + 1}] = {y}",
            f"    ay = abs({y})",
            f"    if ay > E[{b + 3}]:",
            f"        E[{b + 3}] = ay",
            f"    e{i} = {r(float(SAMPLING_SAFETY))} * E[{b + 2}] / 8.0",
            f"    if not e{i} > {r(float(FLOOR))} * E[{b + 3}]:",
            f"        e{i} = 0.0",
        ]
    local: dict[sp.Symbol, sp.Symbol] = {}
    c = 0
    for ci, name in enumerate(mon._channels):
        for k, sym in enumerate(es.signals[name]):
            local[sym] = sp.Symbol(f"o{ci}_{k}")
            c += 1
    for i, sym in enumerate(mon._eps_syms):
        local[sym] = sp.Symbol(f"e{i}")
    exprs = [es.expressions[n].xreplace(subs).xreplace(local) for n in mon._exprs]
    printer = PythonCodePrinter({"fully_qualified_modules": True})
    steps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"))
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in steps]
    lines += [f"    v{i} = {printer.doprint(e)}" for i, e in enumerate(reduced)]
    step_out = f"o{len(mon._channels)}_0"
    lines.append(f"    phi = 1.0 - {step_out}")
    cols: list[list[str]] = [[], [], [], [], []]
    for j, (ir, ilo, ihi, ia) in enumerate(mon._iout):
        lines += [
            f"    x = C[{j}] * phi",
            f"    lo{j} = v{ilo} - x",
            f"    hi{j} = v{ihi} + x",
            f"    a{j} = v{ia} + x",
            f"    tol = {r(float(ALARM_RTOL))} * max(abs(lo{j}), abs(hi{j}))",
            f"    al{j} = v{ir} < lo{j} - tol or v{ir} > hi{j} + tol",
        ]
        for q, name in enumerate((f"v{ir}", f"lo{j}", f"hi{j}", f"a{j}", f"al{j}")):
            cols[q].append(name)
    out = ["t", *(x for col in cols for x in col), *cols[4]]
    lines.append(f"    return ({', '.join(out)})")
    namespace: dict[str, Any] = {"math": math}
    exec(compile("\n".join(lines), "<bondgraph.monitor.sample>", "exec"), namespace)
    return namespace["_sample"]


def _filter_lines(
    channels: int, Ad: np.ndarray, b0: np.ndarray, b1: np.ndarray, tau: float,
    orders: Sequence[int], args: Sequence[str],
) -> list[str]:
    """The lines of the filters' update on one sample; the step's raw value is 1."""
    m = Ad.shape[0]
    r = repr
    lines = []
    for c in range(channels):
        base = c * (m + 1)
        y = args[c] if c < channels - 1 else "1.0"
        lines.append(f"    y = {y}; yp = S[{base + m}]")
        lines += [f"    x{j} = S[{base + j}]" for j in range(m)]
        for j in range(m):
            f = f"{r(float(b0[j]))} * yp + {r(float(b1[j]))} * y"
            for q in range(j):
                f = f"({f}) + {r(float(Ad[j, q]))} * x{q}"
            lines.append(f"    n{j} = ({f}) + {r(float(Ad[0, 0]))} * x{j}")
        lines += [f"    S[{base + j}] = n{j}" for j in range(m)]
        lines.append(f"    S[{base + m}] = y")
        for k in range(orders[c] + 1):
            w = svf_output_weights(m, k)
            # the sum 0.0 + w_0 n_0 + w_1 n_1 + ... in order, with the exact identities
            # 0.0 + x = x, 1.0 * x = x, x + -1.0 * y = x - y (IEEE 754; a zero's sign aside)
            acc = None
            for j in range(m):
                wj = float(w[j])
                if wj == 0.0:
                    continue
                term = f"n{j}" if wj in (1.0, -1.0) else f"{r(abs(wj))} * n{j}"
                if acc is None:
                    acc = term if wj > 0 else f"-({term})" if wj != -1.0 else f"-n{j}"
                else:
                    acc = f"({acc} {'+' if wj > 0 else '-'} {term})"
            acc = acc or "0.0"
            if k:
                acc = f"{acc} * {r(1.0 / tau**k)}"
            lines.append(f"    o{c}_{k} = {acc}")
    return lines


def generate_filter_step(
    channels: int, Ad: np.ndarray, b0: np.ndarray, b1: np.ndarray, tau: float,
    orders: Sequence[int],
) -> Callable[[list[float], list[float]], list[float]]:
    """The filters' update on one sample as straight-line Python (no numpy overhead).

    ``f(S, Y)``: the state ``S`` holds, per channel, the ``n`` lag states and the previous
    raw sample, ``Y`` the raw samples; the last channel is the unit step behind the
    start-up term.  The arithmetic is the batch filter's, in the same order:
    ``x_j = (b0_j y_prev + b1_j y + sum_{m<j} Ad_jm x_m) + p x_j``.  Returns every
    channel's outputs ``s^k F y`` (k up to its order), then the step's order-0 output.
    """
    args = [f"Y[{c}]" for c in range(channels - 1)]
    lines = ["def _filter_step(S, Y):"]
    lines += _filter_lines(channels, Ad, b0, b1, tau, orders, args)
    outs = [f"o{c}_{k}" for c in range(channels) for k in range(orders[c] + 1)]
    lines.append(f"    return [{', '.join(outs)}]")
    namespace: dict[str, Any] = {}
    exec(compile("\n".join(lines), "<bondgraph.monitor.filter_step>", "exec"), namespace)
    return namespace["_filter_step"]
