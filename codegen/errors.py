"""Exceptions raised by :mod:`codegen`.

``codegen`` knows nothing of bond graphs, so it has its own small hierarchy;
:mod:`bondgraph.errors` derives its ``DataError`` from :class:`DataError` here so that
one ``except`` catches both.
"""

from __future__ import annotations

__all__ = ["CodegenError", "DataError", "ExpressionError"]


class CodegenError(Exception):
    """Root of the errors raised by :mod:`codegen`."""


class ExpressionError(CodegenError, ValueError):
    """An expression cannot be compiled (an unknown symbol, an unsupported function)."""


class DataError(CodegenError, ValueError):
    """Sampled data given to an evaluator is unusable (missing, NaN, unequal lengths).

    The message names the signal and, where there is one, the first bad sample.
    """
