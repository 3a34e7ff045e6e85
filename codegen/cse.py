"""Common-subexpression elimination across a whole set, temporaries clear of taken names.

Examples
--------
>>> import sympy as sp
>>> x = sp.Symbol("x")
>>> repl, reduced = cse_all([sp.sin(x) + 1, sp.sin(x) ** 2], taken={"x"})
>>> repl
[(cse0, sin(x))]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import sympy as sp

__all__ = ["cse_all"]


def cse_all(
    exprs: Sequence[sp.Expr], taken: Iterable[str], prefix: str = "cse"
) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
    """CSE across all *exprs* at once, temporaries named ``<prefix><k>`` clear of *taken*.

    Parameters
    ----------
    exprs : sequence of sympy expressions
        All outputs of one set.
    taken : iterable of str
        Names already in use (signals, outputs, arguments).
    prefix : str
        Preferred prefix; lengthened with ``x`` until no taken name starts with it.

    Returns
    -------
    (replacements, reduced)
        As :func:`sympy.cse`.

    Examples
    --------
    >>> import sympy as sp
    >>> a = sp.Symbol("a")
    >>> cse_all([a + 1], taken={"cse0"})[0]
    []
    """
    taken = set(taken)
    while any(t.startswith(prefix) for t in taken):
        prefix += "x"
    return sp.cse(list(exprs), symbols=sp.numbered_symbols(prefix), order="none")
