"""Octave/MATLAB source for an expression set: vectorised functions, one per file.

:func:`generate_octave` returns three function files:

``[out1, out2, ...] = <name>_eval(sym1, sym2, ...)``
    The expressions on samples of the signal symbols (element-wise, column or row vectors).
``[sym1, sym2, ...] = <name>_filter(dt, raw1, raw2, ...)``
    The state-variable filter: every signal symbol from the raw samples (uniform ``dt``);
    each state is a first-order recursion run by the built-in ``filter``.
``[out1, ...] = <name>_eval_raw(dt, raw1, raw2, ...)``
    Both.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x")
>>> sorted(generate_octave(ExpressionSet("sq", {"y": x**2}, {"x": [x]})))
['sq_eval.m', 'sq_eval_raw.m', 'sq_filter.m']
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sympy.printing.octave import OctaveCodePrinter

from codegen._source import header_lines, output_weights, target_names, write_files
from codegen.cse import cse_all
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter

__all__ = ["generate_octave", "write_octave"]


def _print(expr: sp.Expr) -> str:
    return OctaveCodePrinter({"inline": True}).doprint(expr)


def _coefficients_function(name: str) -> list[str]:
    return [
        f"function [Ad, b0, b1] = {name}_coefficients(order, a)",
        "  % Exact first-order-hold discretisation of the chain of lags (positive series).",
        "  e = exp(-a);",
        "  c = zeros(1, order);",
        "  c(1) = e;",
        "  for d = 2:order",
        "    c(d) = c(d - 1) * a / (d - 1);",
        "  end",
        "  Ad = zeros(order, order);",
        "  for i = 1:order",
        "    for j = 1:i",
        "      Ad(i, j) = c(i - j + 1);",
        "    end",
        "  end",
        "  b0 = zeros(order, 1);",
        "  b1 = zeros(order, 1);",
        "  for i0 = 0:order - 1",
        "    term = e;",
        "    for m = 1:i0 + 1",
        "      term = term * a / m;",
        "    end",
        "    s0 = 0.0;",
        "    s1 = 0.0;",
        "    m = i0 + 1;",
        "    while true",
        "      s0 = s0 + term * (i0 + 1.0) / (m + 1.0);",
        "      s1 = s1 + term * (m - i0) / (m + 1.0);",
        "      if (m > a && term < 1e-17 * (s0 + s1)) || m > 100000",
        "        break;",
        "      end",
        "      m = m + 1;",
        "      term = term * a / m;",
        "    end",
        "    b0(i0 + 1) = s0;",
        "    b1(i0 + 1) = s1;",
        "  end",
        "end",
    ]


def _states_function(name: str) -> list[str]:
    return [
        f"function x = {name}_states(Ad, b0, b1, y)",
        "  % States x(j, k) of the lag chain, at steady state on y(1); one filter() per state.",
        "  y = y(:).';",
        "  order = numel(b0);",
        "  N = numel(y);",
        "  x = zeros(order, N);",
        "  p = Ad(1, 1);",
        "  for j = 1:order",
        "    x(j, 1) = y(1);",
        "    if N > 1",
        "      f = b0(j) * y(1:N - 1) + b1(j) * y(2:N);",
        "      for m = 1:j - 1",
        "        f = f + Ad(j, m) * x(m, 1:N - 1);",
        "      end",
        "      x(j, 2:N) = filter(1, [1, -p], f, p * y(1));",
        "    end",
        "  end",
        "end",
    ]


def generate_octave(
    exprset: ExpressionSet, estimator: StateVariableFilter | None = None
) -> dict[str, str]:
    """The text of ``<name>_eval.m``, ``<name>_filter.m`` and ``<name>_eval_raw.m``.

    One function per file, as Octave and MATLAB look them up; the filter's helpers are
    local functions of ``<name>_filter.m``, with the tau and order of *estimator* (default
    as :func:`codegen._source.default_filter`) inlined.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> "y = x.^2;" in generate_octave(ExpressionSet("sq", {"y": x**2}, {"x": [x]}))["sq_eval.m"]
    True
    """
    filt, name, syms, raws, outs = target_names(exprset, estimator)
    calls = [
        f"[{', '.join(outs)}] = {name}_eval({', '.join(syms)})",
        f"[{', '.join(syms)}] = {name}_filter(dt, {', '.join(raws)})",
        f"[{', '.join(outs)}] = {name}_eval_raw(dt, {', '.join(raws)})",
    ]
    head = ["% " + h if h else "%" for h in header_lines(exprset, filt, calls)]
    taken = set(syms) | set(outs) | set(raws) | {"dt"}
    clash = {v for v in set(syms) | set(outs) if v.startswith("svf_") or v == "dt"}
    clash |= (set(syms) | set(outs)) & set(raws)
    if clash:
        raise ExpressionError(f"names {sorted(clash)} clash with locals of the generated Octave")
    repl, reduced = cse_all(list(exprset.bound_expressions().values()), taken)
    ev = [f"function [{', '.join(outs)}] = {name}_eval({', '.join(syms)})", *head]
    ev += [f"  {s} = {_print(e)};" for s, e in repl]
    ev += [f"  {o} = {_print(e)};" for o, e in zip(outs, reduced, strict=True)]
    # Constant outputs and bare inputs still take the shape of the samples.
    shape = syms[0]
    ev += [
        f"  {o} = {o} + zeros(size({shape}));"
        for o, e in zip(outs, reduced, strict=True)
        if not e.free_symbols
    ]
    ev.append("end")
    fi = [f"function [{', '.join(syms)}] = {name}_filter(dt, {', '.join(raws)})", *head]
    fi += [
        f"  svf_a = dt / {filt.tau!r};  % dt / tau",
        "  if ~(svf_a > 0 && svf_a <= 700)",
        f"    error('{name}_filter: dt/tau must be in (0, 700], got %g', svf_a);",
        "  end",
        f"  [svf_Ad, svf_b0, svf_b1] = {name}_coefficients({filt.order}, svf_a);",
    ]
    for sname, ssyms in exprset.signals.items():
        fi.append(f"  svf_x = {name}_states(svf_Ad, svf_b0, svf_b1, raw_{sname});")
        for k, sym in enumerate(ssyms):
            terms, scale = output_weights(filt, k)
            comb = " + ".join(f"({w!r}) * svf_x({j + 1}, :)" for j, w in terms)
            val = f"({comb}) * {scale!r}" if k else comb
            fi.append(f"  {sym.name} = reshape({val}, size(raw_{sname}));")
    fi += ["end", "", *_coefficients_function(name), "", *_states_function(name)]
    er = [
        f"function [{', '.join(outs)}] = {name}_eval_raw(dt, {', '.join(raws)})",
        *head,
        f"  [{', '.join(syms)}] = {name}_filter(dt, {', '.join(raws)});",
        f"  [{', '.join(outs)}] = {name}_eval({', '.join(syms)});",
    ]
    if exprset.startup:
        # the start-up term (see ExpressionSet.startup): outputs on the first raw samples
        # with every derivative zero, and phi = 1 - F[step]
        first = []
        for sname, ssyms in exprset.signals.items():
            first.append(f"raw_{sname}(1)")
            first += ["0"] * (len(ssyms) - 1)
        st = [f"svf_st_{o}" for o in outs]
        ref = f"raw_{next(iter(exprset.signals))}"
        # the filter of a step, through the set's own filter (its helpers are local to the
        # filter's file): every raw input a step, and the first signal's order-0 output
        stepped = [f"svf_f{k}" for k in range(len(syms))]
        er += [
            f"  [{', '.join(st)}] = {name}_eval({', '.join(first)});",
            f"  svf_step = ones(size({ref}));",
            "  svf_step(1) = 0;",
            f"  [{', '.join(stepped)}] = {name}_filter(dt, {', '.join('svf_step' for _ in raws)});",
            "  svf_phi = 1 - svf_f0;",
            "  svf_phi(1) = 1;",
        ]
        er += [
            f"  {b} = {b} + {side} * (abs(svf_st_{r}) + svf_st_{a}) * svf_phi;"
            for b, (r, a, side) in exprset.startup.items()
        ]
    er.append("end")
    return {
        f"{name}_eval.m": "\n".join(ev) + "\n",
        f"{name}_filter.m": "\n".join(fi) + "\n",
        f"{name}_eval_raw.m": "\n".join(er) + "\n",
    }


def write_octave(
    exprset: ExpressionSet, out_dir: str | Path, estimator: StateVariableFilter | None = None
) -> list[Path]:
    """Write the three ``.m`` files of :func:`generate_octave` into *out_dir*.

    The same as ``codegen.write_target("octave", exprset, out_dir, estimator)``.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("sq", {"y": x}, {"x": [x]})
    >>> [p.name for p in write_octave(es, tempfile.mkdtemp())]
    ['sq_eval.m', 'sq_filter.m', 'sq_eval_raw.m']
    """
    return write_files(generate_octave(exprset, estimator), out_dir)
