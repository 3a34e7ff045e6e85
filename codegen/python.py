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

from codegen._source import header_lines, output_weights, target_names, write_files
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
    ]
    head = header_lines(exprset, filt, calls)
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
    }
    taken = set(syms) | set(outs) | set(raws) | reserved
    clash = (set(syms) | set(outs)) & (reserved | set(raws))
    if clash:
        raise ExpressionError(f"names {sorted(clash)} clash with names of the generated module")
    repl, reduced = cse_all(list(exprset.bound_expressions().values()), taken)
    lines = ['"""' + head[0], *head[1:], "", "Needs only numpy.", '"""', ""]
    lines += ["import math", "", "import numpy", ""]
    lines += ["__all__ = ['evaluate', 'evaluate_raw', 'filter_signals']", ""]
    lines += [f"NAME = {name!r}", f"OUTPUTS = {tuple(outs)!r}", f"SYMBOLS = {tuple(syms)!r}"]
    lines += [
        f"SIGNALS = {dict((s, tuple(x.name for x in v)) for s, v in exprset.signals.items())!r}",
        f"FILTER_TAU = {filt.tau!r}",
        f"FILTER_ORDER = {filt.order}",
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
    if not exprset.startup:
        lines.append(f"    return evaluate({', '.join(f'f[{s!r}]' for s in syms)})")
        return {f"{name}.py": _with_imports(lines)}
    lines.append(f"    out = evaluate({', '.join(f'f[{s!r}]' for s in syms)})")
    # the start-up term: the outputs on the first raw samples with every derivative zero
    first = []
    for sname, ssyms in exprset.signals.items():
        first.append(f"_raw({sname!r}, raw_{sname}).ravel()[0]")
        first += ["0.0"] * (len(ssyms) - 1)
    terms, _scale = output_weights(filt, 0)
    comb = " + ".join(f"({w!r}) * x[{j}]" for j, w in terms)
    lines += [
        f"    static = evaluate({', '.join(first)})",
        f"    n = f[{syms[0]!r}].shape[0]",
        "    step = numpy.ones(n)",
        "    step[0] = 0.0",
        "    Ad, b0, b1 = _coefficients(FILTER_ORDER, dt / FILTER_TAU)",
        "    x = _states(Ad, b0, b1, step)",
        f"    phi = 1.0 - ({comb})",
        "    phi[0] = 1.0",
        "    for bound, (res, thr, side) in STARTUP.items():",
        "        term = abs(float(static[res])) + float(static[thr])",
        "        out[bound] = out[bound] + side * term * phi",
        "    return out",
    ]
    startup_line = f"STARTUP = {dict(exprset.startup)!r}"
    lines.insert(lines.index(f"FILTER_ORDER = {filt.order}") + 1, startup_line)
    return {f"{name}.py": _with_imports(lines)}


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
