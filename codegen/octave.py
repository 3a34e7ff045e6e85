"""Octave/MATLAB source for an expression set: vectorised functions, one per file.

:func:`generate_octave` returns five function files:

``[out1, out2, ...] = <name>_eval(sym1, sym2, ...)``
    The expressions on samples of the signal symbols (element-wise, column or row vectors).
``[sym1, sym2, ...] = <name>_filter(dt, raw1, raw2, ...)``
    The state-variable filter: every signal symbol from the raw samples (uniform ``dt``);
    each state is a first-order recursion run by the built-in ``filter``.
``[out1, ...] = <name>_eval_raw(dt, raw1, raw2, ...)``
    Both.
``s = <name>_init(dt, raw0)``, ``[s, out] = <name>_step(s, raw)``
    The streaming state machine of the C target, one sample at a time: ``out`` is the
    step's output vector (:func:`codegen._source.step_layout`), ``s`` a struct.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x")
>>> sorted(generate_octave(ExpressionSet("sq", {"y": x**2}, {"x": [x]})))
['sq_eval.m', 'sq_eval_raw.m', 'sq_filter.m', 'sq_init.m', 'sq_step.m']
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sympy.printing.octave import OctaveCodePrinter

from codegen._source import (
    header_lines,
    output_weights,
    step_layout,
    step_layout_lines,
    target_names,
    write_files,
)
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
    """The text of ``<name>_eval.m``, ``_filter.m``, ``_eval_raw.m``, ``_init.m``, ``_step.m``.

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
        f"s = {name}_init(dt, raw0), raw0 = [{'; '.join(exprset.signals)}]",
        f"[s, out] = {name}_step(s, raw): out as below; error() for a non-finite sample",
    ]
    lines = header_lines(exprset, filt, calls) + step_layout_lines(exprset, 1)
    head = ["% " + h if h else "%" for h in lines]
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
        if sname in exprset.unfiltered:  # taken as it is (ExpressionSet.unfiltered)
            fi.append(f"  {ssyms[0].name} = raw_{sname};")
            continue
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
    init, step = _state_machine(exprset, filt, head)
    return {
        f"{name}_eval.m": "\n".join(ev) + "\n",
        f"{name}_filter.m": "\n".join(fi) + "\n",
        f"{name}_eval_raw.m": "\n".join(er) + "\n",
        f"{name}_init.m": "\n".join(init) + "\n",
        f"{name}_step.m": "\n".join(step) + "\n",
    }


def _state_machine(
    exprset: ExpressionSet, filt: StateVariableFilter, head: list[str]
) -> tuple[list[str], list[str]]:
    """``<name>_init.m`` and ``<name>_step.m``: the streaming evaluation, per sample."""
    name = exprset.name
    n_raw = len(exprset.signals)
    order = filt.order
    first = []
    for j, ssyms in enumerate(exprset.signals.values()):
        first += [f"raw0({j + 1})"] + ["0"] * (len(ssyms) - 1)
    outs = list(exprset.names)
    init = [f"function s = {name}_init(dt, raw0)", *head]
    init += [
        f"  a = dt / {filt.tau!r};  % dt / tau",
        "  if ~(a > 0 && a <= 700)",
        f"    error('{name}_init: dt/tau must be in (0, 700], got %g', a);",
        "  end",
        f"  raw0 = {name}_sample(raw0);",
        f"  [s.Ad, s.b0, s.b1] = {name}_coefficients({order}, a);",
        "  s.raw0 = raw0;",
        "  s.u = raw0;",
        f"  s.x = repmat(raw0, 1, {order});  % row j: the lag chain of raw signal j",
        f"  s.x_step = zeros({order}, 1);",
        "  s.k = 0;",
        f"  [{', '.join(f'st.{o}' for o in outs)}] = {name}_eval({', '.join(first)});",
        "  s.static = st;",
        "end",
        "",
        *_coefficients_function(name),
    ]
    signals = ", ".join(f"'{s}'" for s in exprset.signals)
    sample = [
        f"function raw = {name}_sample(raw)",
        f"  names = {{{signals}}};",
        "  raw = raw(:);",
        f"  if numel(raw) ~= {n_raw}",
        f"    error('{name}: a sample holds {n_raw} raw values, got %d', numel(raw));",
        "  end",
        "  bad = find(~isfinite(raw), 1);",
        "  if ~isempty(bad)",
        f"    error('{name}: raw signal %s is not finite', names{{bad}});",
        "  end",
        "end",
    ]
    init += ["", *sample]
    step = [f"function [s, out] = {name}_step(s, raw)", *head]
    step += [
        f"  raw = {name}_sample(raw);",
        "  if s.k > 0",
        "    s.x = s.x * s.Ad.' + s.u * s.b0.' + raw * s.b1.';",
        "    s.x_step = s.Ad * s.x_step + s.b0 * (s.k > 1) + s.b1;",
        "  elseif any(raw ~= s.raw0)",
        f"    error('{name}_step: the first step takes the samples given to {name}_init');",
        "  end",
        "  s.u = raw;",
    ]
    args = []
    for j, (sname, ssyms) in enumerate(exprset.signals.items()):
        for k, _sym in enumerate(ssyms):
            terms, scale = output_weights(filt, k)
            comb = " + ".join(f"({w!r}) * s.x({j + 1}, {i + 1})" for i, w in terms)
            if sname in exprset.unfiltered:  # taken as it is (ExpressionSet.unfiltered)
                comb = f"raw({j + 1})"
            args.append(f"({comb}) * {scale!r}" if k else comb)
    step.append(f"  [{', '.join(f'o.{o}' for o in outs)}] = {name}_eval({', '.join(args)});")
    if exprset.startup:
        terms, _scale = output_weights(filt, 0)
        comb = " + ".join(f"({w!r}) * s.x_step({i + 1})" for i, w in terms)
        step += [
            "  if s.k == 0",
            "    phi = 1;",
            "  else",
            f"    phi = 1 - ({comb});",
            "  end",
        ]
        step += [
            f"  o.{b} = o.{b} + {side} * (abs(s.static.{r}) + s.static.{a}) * phi;"
            for b, (r, a, side) in exprset.startup.items()
        ]
    step += ["  s.k = s.k + 1;", f"  out = zeros({len(step_layout(exprset))}, 1);"]
    rtol = repr(float(exprset.alarm_rtol))
    for k, (kind, n) in enumerate(step_layout(exprset)):
        if kind == "alarm":
            r, lo, hi = (f"o.{v}" for v in exprset.alarms[n])
            tol = f"{rtol} * max(abs({lo}), abs({hi}))"
            step.append(f"  out({k + 1}) = {r} < {lo} - {tol} || {r} > {hi} + {tol};")
        else:
            step.append(f"  out({k + 1}) = o.{n};")
    step += ["end", "", *sample]
    return init, step


def write_octave(
    exprset: ExpressionSet, out_dir: str | Path, estimator: StateVariableFilter | None = None
) -> list[Path]:
    """Write the five ``.m`` files of :func:`generate_octave` into *out_dir*.

    The same as ``codegen.write_target("octave", exprset, out_dir, estimator)``.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("sq", {"y": x}, {"x": [x]})
    >>> [p.name for p in write_octave(es, tempfile.mkdtemp())]
    ['sq_eval.m', 'sq_filter.m', 'sq_eval_raw.m', 'sq_init.m', 'sq_step.m']
    """
    return write_files(generate_octave(exprset, estimator), out_dir)
