"""C99 printing: expressions, CSE'd statements, and the kernel of the ``"c"`` backend.

:func:`c_kernel_source` writes the self-contained loop :mod:`codegen.numeric` compiles
(:mod:`codegen.cbuild`); :func:`c_print` and :func:`c_statements` are shared with the
C target (:mod:`codegen.c`).  Nothing here knows of expression sets or filters.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x")
>>> c_print(1 / x**2)
'(1.0/(x*x))'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp
from sympy.printing.c import C99CodePrinter

from codegen.cse import cse_all

__all__ = ["c_kernel_source", "c_print", "c_statements"]


class _Printer(C99CodePrinter):
    """C99 printer with small integer powers as products (exact, and vectorisable)."""

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, ex = expr.base, expr.exp
        if ex.is_Integer and 2 <= abs(int(ex)) <= 8:
            b = self.parenthesize(base, 100)  # always parenthesise compound bases
            prod = "*".join([b] * abs(int(ex)))
            return f"({prod})" if ex > 0 else f"(1.0/({prod}))"
        return super()._print_Pow(expr)


def c_print(expr: sp.Expr) -> str:
    """*expr* as a C99 expression, small integer powers written as products.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> c_print(x**3 + sp.sin(x))
    '(x*x*x) + sin(x)'
    """
    return _Printer().doprint(expr)


def c_statements(
    exprs: Sequence[sp.Expr],
    subs: Mapping[sp.Symbol, str],
    lvalues: Sequence[str],
    taken: set[str],
    indent: str,
) -> list[str]:
    """C statements computing *exprs* into *lvalues*, with CSE temporaries as constants.

    Parameters
    ----------
    exprs : sequence of sympy expressions
        The values.
    subs : mapping of sympy symbol to str
        How each symbol is printed (``x`` as ``x[k]``, say).
    lvalues : sequence of str
        Where each value goes, one per expression.
    taken : set of str
        Names the temporaries must avoid.
    indent : str
        Prefix of every line.

    Returns
    -------
    list of str

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> c_statements([sp.sin(x) + 1, 2 * sp.sin(x)], {x: "x[k]"}, ["a", "b"], {"x"}, "")
    ['const double cse0 = sin(x[k]);', 'a = cse0 + 1;', 'b = 2*cse0;']
    """
    repl, reduced = cse_all(exprs, taken)
    names = {s: sp.Symbol(v) for s, v in subs.items()}
    lines = []
    for sym, e in repl:
        lines.append(f"{indent}const double {sym} = {c_print(e.xreplace(names))};")
    for lv, e in zip(lvalues, reduced, strict=True):
        lines.append(f"{indent}{lv} = {c_print(e.xreplace(names))};")
    return lines


def c_kernel_source(
    func: str,
    names: Sequence[str],
    exprs: Sequence[sp.Expr],
    inputs: Sequence[sp.Symbol],
    free: Sequence[sp.Symbol] = (),
    *,
    cse: bool = True,
) -> str:
    """A self-contained C99 kernel ``int func(n, inputs..., free params..., outputs...)``.

    Internal argument names (``x0``, ``p0``, ``o0`` ...) make any symbol names usable;
    :mod:`codegen.numeric` compiles this for its ``"c"`` backend (:mod:`codegen.cbuild`).

    Parameters
    ----------
    func : str
        Function name.
    names : sequence of str
        Output names (for the comment only).
    exprs : sequence of sympy expressions
        The outputs, parameters already substituted except *free*.
    inputs : sequence of sympy symbols
        Array arguments, in order.
    free : sequence of sympy symbols
        Scalar arguments, in order.
    cse : bool
        Share common subexpressions.

    Returns
    -------
    str

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> print(c_kernel_source("f", ["y"], [2 * x], [x]).splitlines()[-4])
            o0[k] = 2*x0[k];
    """
    subs = {s: f"x{k}[k]" for k, s in enumerate(inputs)} | {s: f"p{k}" for k, s in enumerate(free)}
    args = (
        ["size_t n"]
        + [f"const double *restrict x{k}" for k in range(len(inputs))]
        + [f"double p{k}" for k in range(len(free))]
        + [f"double *restrict o{k}" for k in range(len(names))]
    )
    taken = {f"x{k}" for k in range(len(inputs))} | {f"o{k}" for k in range(len(names))}
    taken |= {f"p{k}" for k in range(len(free))}
    lv = [f"o{k}[k]" for k in range(len(names))]
    if cse:
        body = c_statements(exprs, subs, lv, taken, "        ")
    else:
        nm = {s: sp.Symbol(v) for s, v in subs.items()}
        body = [f"        {a} = {c_print(e.xreplace(nm))};" for a, e in zip(lv, exprs, strict=True)]
    outs = ", ".join(f"o{k} = {n}" for k, n in enumerate(names))
    # Non-finite inputs are flagged by their exponent bits: integer operations that the
    # compiler vectorises (isfinite() on doubles would need -ffast-math-like liberties).
    flags = " | ".join(f"nonfinite(x{k}[k])" for k in range(len(inputs))) or "0"
    return "\n".join(
        [
            "#include <math.h>",
            "#include <stddef.h>",
            "#include <stdint.h>",
            "#include <string.h>",
            "static inline uint64_t nonfinite(double v)",
            "{",
            "    uint64_t u;",
            "    memcpy(&u, &v, sizeof u);",
            "    return (u & 0x7ff0000000000000ULL) == 0x7ff0000000000000ULL;",
            "}",
            f"/* outputs: {outs}; returns 1 if any input is NaN or infinite */",
            f"int {func}({', '.join(args)})",
            "{",
            "    uint64_t bad = 0;",
            "    for (size_t k = 0; k < n; ++k) {",
            f"        bad |= {flags};",
            *body,
            "    }",
            "    return bad != 0;",
            "}",
            "",
        ]
    )
