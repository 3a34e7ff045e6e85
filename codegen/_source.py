"""Helpers shared by the source generators: header text, the filter, the file writer.

``cse_all`` is re-exported from :mod:`codegen.cse`.

Examples
--------
>>> output_weights(StateVariableFilter(0.1, 2), 0)
([(1, 1.0)], 1.0)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import sympy as sp

from codegen.cse import cse_all
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import DEFAULT_TAU, StateVariableFilter, svf_output_weights

__all__ = [
    "TargetNames",
    "cse_all",
    "default_filter",
    "header_lines",
    "output_weights",
    "step_layout",
    "step_layout_lines",
    "target_names",
    "write_files",
]


def default_filter(exprset: ExpressionSet, estimator: object | None) -> StateVariableFilter:
    """The state-variable filter a generated target carries (checked against *exprset*).

    Parameters
    ----------
    exprset : ExpressionSet
        The set; its highest derivative order fixes the least filter order.
    estimator : StateVariableFilter or None
        ``None`` for ``StateVariableFilter(DEFAULT_TAU, max(2, max_order + 1))``.

    Returns
    -------
    StateVariableFilter

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx = sp.symbols("x dx")
    >>> default_filter(ExpressionSet("s", {"r": dx}, {"x": [x, dx]}), None).order
    2
    """
    if estimator is None:
        return StateVariableFilter(DEFAULT_TAU, max(2, exprset.max_order + 1))
    if not isinstance(estimator, StateVariableFilter):
        raise ExpressionError(
            "generated code carries the causal StateVariableFilter only, not "
            f"{type(estimator).__name__}"
        )
    if estimator.order <= exprset.max_order:
        raise ExpressionError(
            f"{exprset.name!r} needs derivatives of order {exprset.max_order}: a filter of "
            f"order {estimator.order} is too low"
        )
    return estimator


class TargetNames(NamedTuple):
    """The filter a generated target carries and the names its code is written in."""

    filt: StateVariableFilter
    name: str  #: the set's name, the prefix of the generated functions
    syms: list[str]  #: the signal symbols, signal by signal, order 0 first
    raws: list[str]  #: ``raw_<signal>``, the raw-sample arguments
    outs: list[str]  #: the outputs, in output order


def target_names(exprset: ExpressionSet, estimator: object | None) -> TargetNames:
    """The :class:`TargetNames` of *exprset*, its filter checked by :func:`default_filter`.

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx = sp.symbols("x dx")
    >>> target_names(ExpressionSet("s", {"r": dx}, {"x": [x, dx]}), None)[1:]
    ('s', ['x', 'dx'], ['raw_x'], ['r'])
    """
    return TargetNames(
        default_filter(exprset, estimator),
        exprset.name,
        [s.name for s in exprset.symbols],
        [f"raw_{s}" for s in exprset.signals],
        list(exprset.names),
    )


def output_weights(filt: StateVariableFilter, k: int) -> tuple[list[tuple[int, float]], float]:
    """Nonzero ``(state index, weight)`` pairs and the scale ``tau^-k`` of output *k*.

    Examples
    --------
    >>> output_weights(StateVariableFilter(0.5, 2), 1)
    ([(0, 1.0), (1, -1.0)], 2.0)
    """
    w = svf_output_weights(filt.order, k)
    return [(j, float(w[j])) for j in range(filt.order) if w[j] != 0.0], 1.0 / filt.tau**k


def step_layout(exprset: ExpressionSet) -> list[tuple[str, str]]:
    """What each entry of the state machine's output vector holds, in order.

    ``("output", name)`` for an output of *exprset*, ``("alarm", name)`` for an alarm
    flag (1 raised, 0 not).  With alarms (:attr:`ExpressionSet.alarms`): their residuals,
    their lower bounds, their upper bounds, their flags, then the other outputs in output
    order; without: the outputs in output order.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("s", {"r": x, "lo": -1 + 0 * x, "hi": 1 + 0 * x, "q": 2 * x},
    ...                    {"x": [x]}, alarms={"A": ("r", "lo", "hi")})
    >>> [n for _, n in step_layout(es)]
    ['r', 'lo', 'hi', 'A', 'q']
    """
    specs = list(exprset.alarms.values())
    first = [spec[k] for k in range(3) for spec in specs]
    layout = [("output", n) for n in first]
    layout += [("alarm", a) for a in exprset.alarms]
    layout += [("output", n) for n in exprset.names if n not in first]
    return layout


def step_layout_lines(exprset: ExpressionSet, index_base: int = 0) -> list[str]:
    """The header text describing the output vector of ``step`` (see :func:`step_layout`).

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> step_layout_lines(ExpressionSet("s", {"y": 2 * x}, {"x": [x]}))
    ['Output vector of step (index: content):', '  0: y']
    """
    lines = ["Output vector of step (index: content):"]
    for k, (kind, n) in enumerate(step_layout(exprset)):
        if kind == "alarm":
            r, lo, hi = exprset.alarms[n]
            what = (f"alarm {n}: 1 if {r} < {lo} - tol or {r} > {hi} + tol, else 0 "
                    f"(tol = {exprset.alarm_rtol!r} max(|{lo}|, |{hi}|))")
        else:
            what = n
        lines.append(f"  {k + index_base}: {what}")
    return lines


def header_lines(
    exprset: ExpressionSet, filt: StateVariableFilter, calls: Sequence[str]
) -> list[str]:
    """The text of a generated file's header comment (without comment markers).

    Parameters
    ----------
    exprset : ExpressionSet
        The model.
    filt : StateVariableFilter
        The filter carried by the generated code.
    calls : sequence of str
        One line per generated function, giving its argument order.

    Returns
    -------
    list of str

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("s", {"r": 2 * x}, {"x": [x]})
    >>> header_lines(es, StateVariableFilter(), ["s_eval(x) -> r"])[0]
    's: generated by bondgraph-fdi codegen; do not edit.'
    """
    lines = [f"{exprset.name}: generated by bondgraph-fdi codegen; do not edit."]
    if exprset.description:
        lines += ["", *exprset.description.splitlines()]
    lines += ["", "Expressions:"]
    lines += [f"  {n} = {sp.sstr(e)}" for n, e in exprset.expressions.items()]
    lines += ["Signals (raw signal: symbols of its derivatives of order 0, 1, ...):"]
    lines += [
        f"  {s}: {', '.join(x.name for x in syms)}" for s, syms in exprset.signals.items()
    ]
    if exprset.params:
        lines += ["Parameters (inlined):"]
        lines += [f"  {p} = {v!r}" for p, v in exprset.params.items()]
    lines += [
        "Derivative filter: F(s) = 1/(tau s + 1)^n applied to every raw signal, outputs",
        f"  s^k F(s) y for k < n; tau = {filt.tau!r} s, n = {filt.order}; exact discretisation",
        "  with a first-order hold (signal linear between samples); state at steady state on",
        "  the first sample.  Uniform sample time dt required.",
        "Functions and argument order:",
    ]
    lines += [f"  {c}" for c in calls]
    return lines


def write_files(files: Mapping[str, str], out_dir: str | Path) -> list[Path]:
    """Write generated *files* (``{file name: text}``) into *out_dir*, created if absent.

    The one writer of every target (:func:`codegen.write_target`).

    Parameters
    ----------
    files : mapping of str to str
        As a generator of :data:`codegen.TARGETS` returns them.
    out_dir : str or Path
        Target directory.

    Returns
    -------
    list of Path
        The files written, in the order of *files*.

    Examples
    --------
    >>> import tempfile
    >>> [p.name for p in write_files({"a.txt": "a", "b.txt": "b"}, tempfile.mkdtemp())]
    ['a.txt', 'b.txt']
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, text in files.items():
        p = out / fname
        p.write_text(text)
        paths.append(p)
    return paths
