"""A standalone Python module for an expression set, needing only numpy.

:func:`generate_python` returns ``<name>.py`` with:

``evaluate(sym1, sym2, ...) -> dict``
    The expressions on samples of the signal symbols.
``filter_signals(dt, raw1, raw2, ...) -> dict``
    The state-variable filter: every signal symbol from raw samples (uniform ``dt``).
    Each state is a first-order recursion, run blockwise (blocks of 64 samples as one
    matrix product, the carries between blocks by the same method recursively), so there
    is no Python loop per sample and no scipy.
``evaluate_raw(dt, raw1, raw2, ...) -> dict``
    Both.
``init(dt, raw0) -> state``, ``step(state, raw) -> out``
    The streaming state machine of the C target, one sample at a time: ``out`` is the
    step's output vector (``LAYOUT``, :func:`codegen._source.step_layout`).

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x")
>>> src = generate_python(ExpressionSet("sq", {"y": x**2}, {"x": [x]}))["sq.py"]
>>> "def evaluate(x):" in src
True
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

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
from codegen.pyruntime import runtime_source

__all__ = ["generate_python", "write_python"]


def _print(expr: sp.Expr) -> str:
    return NumPyPrinter({"fully_qualified_modules": True}).doprint(expr)


_RUNTIME = runtime_source()


def generate_python(
    exprset: ExpressionSet, estimator: StateVariableFilter | None = None
) -> dict[str, str]:
    """The text of the standalone module ``<name>.py``.

    The module carries its runtime (:mod:`codegen.pyruntime`) and the filter *estimator*
    (default as :func:`codegen._source.default_filter`) as ``FILTER_TAU`` and
    ``FILTER_ORDER``, and imports only numpy.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> list(generate_python(ExpressionSet("sq", {"y": x**2}, {"x": [x]})))
    ['sq.py']
    """
    filt, name, syms, raws, outs = target_names(exprset, estimator)
    calls = [
        f"evaluate({', '.join(syms)}) -> dict of {', '.join(outs)}",
        f"filter_signals(dt, {', '.join(raws)}) -> dict of {', '.join(syms)}",
        f"evaluate_raw(dt, {', '.join(raws)}) -> dict of {', '.join(outs)}",
        f"init(dt, raw0) -> state; raw0 = [{', '.join(exprset.signals)}] (RAW)",
        "step(state, raw) -> out (LAYOUT); ValueError for a non-finite sample",
    ]
    head = header_lines(exprset, filt, calls) + step_layout_lines(exprset)
    reserved = {
        "dt",
        "numpy",
        "math",
        "shape",
        "evaluate",
        "evaluate_raw",
        "filter_signals",
        "out",
        "static",
        "step",
        "phi",
        "STARTUP",
        "bound",
        "res",
        "thr",
        "side",
        "term",
        "init",
        "state",
        "raw",
        "raw0",
        "RAW",
        "ALARMS",
        "ALARM_RTOL",
        "LAYOUT",
    }
    taken = set(syms) | set(outs) | set(raws) | reserved
    clash = (set(syms) | set(outs)) & (reserved | set(raws))
    if clash:
        raise ExpressionError(f"names {sorted(clash)} clash with names of the generated module")
    repl, reduced = cse_all(list(exprset.bound_expressions().values()), taken)
    lines = ['"""' + head[0], *head[1:], "", "Needs only numpy.", '"""', ""]
    lines += ["import math", "", "import numpy", ""]
    lines += ["__all__ = ['evaluate', 'evaluate_raw', 'filter_signals', 'init', 'step']", ""]
    lines += [f"NAME = {name!r}", f"OUTPUTS = {tuple(outs)!r}", f"SYMBOLS = {tuple(syms)!r}"]
    lines += [
        f"SIGNALS = {dict((s, tuple(x.name for x in v)) for s, v in exprset.signals.items())!r}",
        f"FILTER_TAU = {filt.tau!r}",
        f"FILTER_ORDER = {filt.order}",
        f"STARTUP = {dict(exprset.startup)!r}",
        f"RAW = {tuple(exprset.signals)!r}",
        f"ALARMS = {dict(exprset.alarms)!r}",
        f"ALARM_RTOL = {float(exprset.alarm_rtol)!r}",
        f"LAYOUT = {tuple(step_layout(exprset))!r}",
    ]
    lines.append(_RUNTIME)
    lines += ["", f"def evaluate({', '.join(syms)}):"]
    lines.append('    """The expressions on samples of the signal symbols, as a dict."""')
    lines += [f"    {s} = numpy.asarray({s}, dtype=float)" for s in syms]
    lines.append(f"    shape = numpy.broadcast_shapes({', '.join(f'{s}.shape' for s in syms)})")
    lines += [f"    {s} = {_print(e)}" for s, e in repl]
    lines += [f"    {o} = {_print(e)}" for o, e in zip(outs, reduced, strict=True)]
    items = ", ".join(f"{o!r}: numpy.broadcast_to({o}, shape).astype(float)" for o in outs)
    lines += [f"    return {{{items}}}", ""]
    lines += ["", f"def filter_signals(dt, {', '.join(raws)}):"]
    lines.append('    """Every signal symbol from raw samples through the derivative filter."""')
    lines += [
        "    a = dt / FILTER_TAU",
        "    if not (0.0 < a <= 700.0):",
        "        raise ValueError(f'dt/tau must be in (0, 700], got {a}')",
        "    Ad, b0, b1 = _coefficients(FILTER_ORDER, a)",
        "    out = {}",
    ]
    for sname, ssyms in exprset.signals.items():
        if sname in exprset.unfiltered:  # taken as it is (ExpressionSet.unfiltered)
            lines.append(f"    out[{ssyms[0].name!r}] = _raw({sname!r}, raw_{sname}) + 0.0")
            continue
        lines.append(f"    x = _states(Ad, b0, b1, _raw({sname!r}, raw_{sname}))")
        for k, sym in enumerate(ssyms):
            terms, scale = output_weights(filt, k)
            comb = " + ".join(f"({w!r}) * x[{j}]" for j, w in terms)
            val = f"({comb}) * {scale!r}" if k else f"{comb} + 0.0"
            lines.append(f"    out[{sym.name!r}] = {val}")
    lines += ["    return out", ""]
    lines += ["", f"def evaluate_raw(dt, {', '.join(raws)}):"]
    lines.append('    """Filter the raw samples, then evaluate the expressions."""')
    lines.append(f"    f = filter_signals(dt, {', '.join(raws)})")
    lines.append(f"    out = evaluate({', '.join(f'f[{s!r}]' for s in syms)})")
    if exprset.startup:
        # the start-up term: the outputs on the first raw samples with every derivative zero
        first = []
        for sname, ssyms in exprset.signals.items():
            first.append(f"_raw({sname!r}, raw_{sname}).ravel()[0]")
            first += ["0.0"] * (len(ssyms) - 1)
        lines += [
            f"    static = evaluate({', '.join(first)})",
            f"    n = f[{syms[0]!r}].shape[0]",
            "    step = numpy.ones(n)",
            "    step[0] = 0.0",
            "    Ad, b0, b1 = _coefficients(FILTER_ORDER, dt / FILTER_TAU)",
            "    x = _states(Ad, b0, b1, step)",
            f"    phi = 1.0 - ({_order0(filt, 'x[{j}]')})",
            "    phi[0] = 1.0",
            "    for bound, (res, thr, side) in STARTUP.items():",
            "        term = abs(float(static[res])) + float(static[thr])",
            "        out[bound] = out[bound] + side * term * phi",
        ]
    lines += ["    return out", ""]
    lines += _state_machine(exprset, filt)
    return {f"{name}.py": _with_imports(lines)}


def _order0(filt: StateVariableFilter, state: str) -> str:
    """The filter's order-0 output from its states, *state* formatted with ``j``."""
    terms, _scale = output_weights(filt, 0)
    return " + ".join(f"({w!r}) * {state.format(j=j)}" for j, w in terms)


def _state_machine(exprset: ExpressionSet, filt: StateVariableFilter) -> list[str]:
    """``init(dt, raw0)`` and ``step(state, raw)``: the streaming evaluation, per sample."""
    syms = [s.name for s in exprset.symbols]
    lines = ["", "def init(dt, raw0):"]
    lines += [
        '    """The state of a streaming evaluation, at steady state on the first raw samples.',
        "",
        "    raw0 holds one sample of every raw signal, in the order of RAW.",
        '    """',
        "    a_ = dt / FILTER_TAU",
        "    if not (0.0 < a_ <= 700.0):",
        "        raise ValueError(f'dt/tau must be in (0, 700], got {a_}')",
        "    raw0 = _sample(raw0)",
        "    Ad_, b0_, b1_ = _coefficients(FILTER_ORDER, a_)",
        "    state = {'Ad': Ad_, 'b0': b0_, 'b1': b1_, 'raw0': raw0, 'u': raw0, 'k': 0,",
        "             'x': numpy.repeat(raw0[:, None], FILTER_ORDER, axis=1),",
        "             'x_step': numpy.zeros(FILTER_ORDER)}",
    ]
    first = []
    for j, ssyms in enumerate(exprset.signals.values()):
        first += [f"raw0[{j}]"] + ["0.0"] * (len(ssyms) - 1)
    lines += [
        f"    state['static'] = evaluate({', '.join(first)})",
        "    return state",
        "",
        "",
        "def _sample(raw):",
        "    raw = numpy.array(raw, dtype=float).ravel()",
        "    if raw.shape != (len(RAW),):",
        "        raise ValueError(f'a sample holds {len(RAW)} raw values {RAW}, got {raw.size}')",
        "    bad_ = ~numpy.isfinite(raw)",
        "    if bad_.any():",
        "        raise ValueError(f'raw signal {RAW[int(numpy.flatnonzero(bad_)[0])]!r} is not '",
        "                         'finite')",
        "    return raw",
        "",
        "",
        "def step(state, raw):",
        '    """One sample of every raw signal (RAW order; the first: raw0 again) -> out.',
        "",
        "    out follows LAYOUT: residuals, lower bounds, upper bounds, alarm flags (1.0/0.0),",
        "    then the other outputs.  The state is updated in place; a ValueError (non-finite",
        "    sample, or a first sample other than init's) leaves it unchanged.",
        '    """',
        "    raw = _sample(raw)",
        "    if state['k'] > 0:",
        "        Ad_, b0_, b1_ = state['Ad'], state['b0'], state['b1']",
        "        state['x'] = (state['x'] @ Ad_.T + numpy.outer(state['u'], b0_)",
        "                      + numpy.outer(raw, b1_))",
        "        prev_ = 0.0 if state['k'] == 1 else 1.0",
        "        state['x_step'] = Ad_ @ state['x_step'] + b0_ * prev_ + b1_",
        "    elif (raw != state['raw0']).any():",
        "        raise ValueError('the first step takes the samples given to init')",
        "    state['u'] = raw",
        "    x_ = state['x']",
    ]
    for j, (sname, ssyms) in enumerate(exprset.signals.items()):
        for k, sym in enumerate(ssyms):
            terms, scale = output_weights(filt, k)
            comb = " + ".join(f"({w!r}) * x_[{j}, {i}]" for i, w in terms)
            value = f"({comb}) * {scale!r}" if k else comb
            if sname in exprset.unfiltered:
                value = f"raw[{j}]"
            lines.append(f"    {sym.name} = {value}")
    lines += [
        f"    o_ = {{k_: float(v_) for k_, v_ in evaluate({', '.join(syms)}).items()}}",
    ]
    if exprset.startup:
        phi = _order0(filt, "xs_[{j}]")
        lines += [
            "    xs_ = state['x_step']",
            f"    phi_ = 1.0 if state['k'] == 0 else 1.0 - ({phi})",
            "    st_ = state['static']",
            "    for b_, (r_, a_, side_) in STARTUP.items():",
            "        o_[b_] += side_ * (abs(float(st_[r_])) + float(st_[a_])) * phi_",
        ]
    lines += [
        "    state['k'] += 1",
        "    out_ = []",
        "    for kind_, n_ in LAYOUT:",
        "        if kind_ == 'alarm':",
        "            r_, lo_, hi_ = (o_[v_] for v_ in ALARMS[n_])",
        "            tol_ = ALARM_RTOL * max(abs(lo_), abs(hi_))",
        "            out_.append(1.0 if (r_ < lo_ - tol_ or r_ > hi_ + tol_) else 0.0)",
        "        else:",
        "            out_.append(o_[n_])",
        "    return out_",
        "",
    ]
    return lines


def _with_imports(lines: list[str]) -> str:
    """The module's text, importing functools where the printer used it (Max/Min of 3+)."""
    if any("functools." in line for line in lines):
        lines.insert(lines.index("import math"), "import functools")
    return "\n".join(lines) + "\n"


def write_python(
    exprset: ExpressionSet, out_dir: str | Path, estimator: StateVariableFilter | None = None
) -> list[Path]:
    """Write the module ``<name>.py`` of :func:`generate_python` into *out_dir*.

    The same as ``codegen.write_target("python", exprset, out_dir, estimator)``.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("sq", {"y": x}, {"x": [x]})
    >>> [p.name for p in write_python(es, tempfile.mkdtemp())]
    ['sq.py']
    """
    return write_files(generate_python(exprset, estimator), out_dir)
