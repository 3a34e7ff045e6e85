"""Compile named sympy expressions into fast numeric evaluators.

The input is a mapping of names to sympy expressions over named input symbols (sampled
signals) and parameter symbols; the output is one function that evaluates all of them
at once, with common subexpressions shared across the whole set.

Examples
--------
>>> import numpy as np, sympy as sp
>>> x, k = sp.symbols("x k")
>>> ev = compile_expressions({"y": k * x**2, "z": k * x**2 + 1}, inputs=[x], params={k: 2.0})
>>> ev({"x": np.array([1.0, 2.0])})["z"]
array([3., 9.])
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from codegen.errors import DataError, ExpressionError

__all__ = ["CompiledExpressions", "compile_expressions", "compile_scalar"]


def _as_symbol(s: sp.Symbol | str) -> sp.Symbol:
    return sp.Symbol(s) if isinstance(s, str) else s


def _check_free_symbols(
    exprs: Mapping[str, sp.Expr], allowed: set[sp.Symbol], what: str
) -> None:
    for name, expr in exprs.items():
        extra = sp.sympify(expr).free_symbols - allowed
        if extra:
            names = ", ".join(sorted(str(s) for s in extra))
            raise ExpressionError(f"{what} {name!r} uses unknown symbol(s): {names}")


@dataclass(frozen=True)
class CompiledExpressions:
    """A set of named expressions compiled into one vectorised numpy function.

    Call it with a mapping of input name to 1-D array (or scalar); it returns a dict of
    output name to array.  Parameters not bound at compile time are passed per call.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> x, a = sp.symbols("x a")
    >>> ev = compile_expressions({"y": a * x}, inputs=[x], free_params=[a])
    >>> ev({"x": np.ones(2)}, params={"a": 3.0})["y"]
    array([3., 3.])
    """

    names: tuple[str, ...]
    inputs: tuple[str, ...]
    free_params: tuple[str, ...]
    expressions: tuple[sp.Expr, ...]
    function: Callable[..., Sequence[np.ndarray]]

    def __call__(
        self,
        data: Mapping[str, np.ndarray | float],
        params: Mapping[str, float] | None = None,
        *,
        check: bool = True,
    ) -> dict[str, np.ndarray]:
        params = dict(params or {})
        arrays = []
        length = None
        for name in self.inputs:
            if name not in data:
                raise DataError(f"signal {name!r} is missing from the data")
            arr = np.asarray(data[name], dtype=np.float64)
            if check:
                if arr.ndim > 1:
                    raise DataError(f"signal {name!r} must be 1-D, got shape {arr.shape}")
                if arr.ndim == 1:
                    if length is None:
                        length = arr.shape[0]
                    elif arr.shape[0] != length:
                        raise DataError(
                            f"signal {name!r} has {arr.shape[0]} samples, expected {length}"
                        )
                bad = ~np.isfinite(arr)
                if bad.any():
                    first = int(np.flatnonzero(bad.ravel())[0])
                    raise DataError(
                        f"signal {name!r} is not finite (NaN or inf) at sample {first}"
                    )
            arrays.append(arr)
        for name in self.free_params:
            if name not in params:
                raise DataError(f"parameter {name!r} must be passed to this evaluator")
            arrays.append(np.float64(params[name]))
        out = self.function(*arrays)
        shape = (length,) if length is not None else ()
        return {
            n: np.broadcast_to(np.asarray(v, dtype=np.float64), shape).copy()
            if np.ndim(v) < len(shape)
            else np.asarray(v, dtype=np.float64)
            for n, v in zip(self.names, out, strict=True)
        }


def compile_expressions(
    expressions: Mapping[str, sp.Expr],
    inputs: Iterable[sp.Symbol | str],
    params: Mapping[sp.Symbol | str, float] | None = None,
    free_params: Iterable[sp.Symbol | str] = (),
    *,
    cse: bool = True,
) -> CompiledExpressions:
    """Compile named expressions into one vectorised evaluator.

    Parameters
    ----------
    expressions : mapping of str to sympy expression
        The outputs, by name.
    inputs : iterable of sympy symbols or names
        The sampled signals the expressions read, in argument order.
    params : mapping, optional
        Parameter values bound at compile time.
    free_params : iterable of symbols or names
        Parameters passed at each call instead.
    cse : bool
        Share common subexpressions across all outputs.

    Returns
    -------
    CompiledExpressions

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> compile_expressions({"y": 2 * x}, [x])({"x": 1.5})["y"]
    array(3.)
    """
    input_syms = [_as_symbol(s) for s in inputs]
    free_syms = [_as_symbol(s) for s in free_params]
    bound = {_as_symbol(k): sp.Float(float(v)) for k, v in (params or {}).items()}
    exprs = {n: sp.sympify(e).xreplace(bound) for n, e in expressions.items()}
    _check_free_symbols(exprs, set(input_syms) | set(free_syms), "expression")
    names = tuple(exprs)
    fn = sp.lambdify(input_syms + free_syms, [exprs[n] for n in names], modules="numpy", cse=cse)
    return CompiledExpressions(
        names=names,
        inputs=tuple(str(s) for s in input_syms),
        free_params=tuple(str(s) for s in free_syms),
        expressions=tuple(exprs[n] for n in names),
        function=fn,
    )


def compile_scalar(
    expressions: Sequence[sp.Expr], args: Sequence[sp.Symbol], *, cse: bool = True
) -> Callable[..., list[float]]:
    """Compile expressions into a fast function of scalar arguments (an ODE right-hand side).

    Uses the ``math`` module, which beats numpy on scalars by an order of magnitude.

    Examples
    --------
    >>> import sympy as sp
    >>> x, y = sp.symbols("x y")
    >>> compile_scalar([x + y, x * y], [x, y])(2.0, 3.0)
    [5.0, 6.0]
    """
    exprs = [sp.sympify(e) for e in expressions]
    _check_free_symbols({str(i): e for i, e in enumerate(exprs)}, set(args), "expression #")
    return sp.lambdify(list(args), exprs, modules=["math"], cse=cse)
