"""Compile named sympy expressions into fast numeric evaluators.

The input is a mapping of names to sympy expressions over named input symbols (sampled
signals) and parameter symbols; the output is one function that evaluates all of them
at once, with common subexpressions shared across the whole set.

This module holds the public evaluator (:class:`CompiledExpressions`,
:func:`compile_expressions`, :func:`compile_scalar`); each backend, behind that one
interface, lives in its own module:

``"numpy"`` (default)
    Generated Python source: CSE across all outputs, then every operation as a numpy
    ufunc writing in place (``out=``) into scratch buffers of ``chunk_size`` samples, so
    that the intermediate results stay in cache; no compiler needed.  An output that is a
    sum of scaled terms (an LTI residual, a BG-LFT threshold) is a *linear layer*: its
    terms' array factors are computed into the rows of a feature block and the sums are
    one BLAS matrix product per group of outputs sharing terms (:mod:`codegen.numpy_backend`).
    Long inputs are split over threads (:mod:`codegen.threads`, :func:`default_threads`):
    ufuncs and BLAS release the GIL.
``"c"``
    The same CSE'd expressions printed as a C99 loop (:mod:`codegen.ckernel`), compiled
    with the system ``gcc`` into a cached shared library and called through :mod:`ctypes`
    (:mod:`codegen.cbuild`).
``"lambdify"``
    Plain :func:`sympy.lambdify` on whole arrays (the reference the others are
    benchmarked against).

Examples
--------
>>> import numpy as np, sympy as sp
>>> x, k = sp.symbols("x k")
>>> ev = compile_expressions({"y": k * x**2, "z": k * x**2 + 1}, inputs=[x], params={k: 2.0})
>>> ev({"x": np.array([1.0, 2.0])})["z"]
array([3., 9.])
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from codegen.cbuild import build_c, c_runner, gcc_path
from codegen.ckernel import c_kernel_source
from codegen.errors import CodegenError, DataError, ExpressionError
from codegen.numpy_backend import numpy_runner
from codegen.threads import THREADS_ENV, Run, default_threads

__all__ = [
    "BACKENDS",
    "THREADS_ENV",
    "CompiledExpressions",
    "available_backends",
    "compile_expressions",
    "compile_scalar",
    "default_threads",
]

#: Backend names accepted by :func:`compile_expressions`.
BACKENDS = ("numpy", "c", "lambdify")

NanPolicy = Literal["raise", "propagate"]



def _as_symbol(s: sp.Symbol | str) -> sp.Symbol:
    return sp.Symbol(s) if isinstance(s, str) else s


def _check_free_symbols(exprs: Mapping[str, sp.Expr], allowed: set[sp.Symbol], what: str) -> None:
    for name, expr in exprs.items():
        extra = sp.sympify(expr).free_symbols - allowed
        if extra:
            names = ", ".join(sorted(str(s) for s in extra))
            raise ExpressionError(f"{what} {name!r} uses unknown symbol(s): {names}")


def available_backends() -> tuple[str, ...]:
    """The backends usable on this machine (``"c"`` needs ``gcc`` on the PATH).

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> "numpy" in available_backends()
    True
    """
    return tuple(b for b in BACKENDS if b != "c" or gcc_path() is not None)


def _lazy_lambdify(args: list[sp.Symbol], exprs: list[sp.Expr], cse: bool):
    """``sympy.lambdify`` built on first call: the compiled backends rarely need it."""
    built: list[Callable[..., Any]] = []

    def call(*values: Any) -> Any:
        if not built:
            built.append(sp.lambdify(args, exprs, modules="numpy", cse=cse))
        return built[0](*values)

    return call



@dataclass(frozen=True)
class CompiledExpressions:
    """A set of named expressions compiled into one vectorised evaluator.

    Call it with a mapping of input name to 1-D array (or scalar); it returns a dict of
    output name to float64 array.  Parameters not bound at compile time are passed per
    call.  Build it with :func:`compile_expressions`.

    Attributes
    ----------
    names, inputs, free_params : tuple of str
        Output names, input names (argument order) and per-call parameter names.
    expressions : tuple of sympy expressions
        The outputs, with the bound parameters substituted.
    function : callable
        ``function(*inputs, *free_params) -> list of arrays``, no input checks.
    backend : str
        ``"numpy"``, ``"c"`` or ``"lambdify"``.
    nan_policy : str
        ``"raise"``: a non-finite input raises :class:`DataError`; ``"propagate"``: the
        outputs are NaN at the samples where any input is NaN or infinite.
    chunk_size : int or None
        Samples per block as given to :func:`compile_expressions` (None: its defaults).
    threads : int
        Threads the ``"numpy"`` and ``"c"`` backends split long inputs over.
    source : str
        The generated source (Python or C); empty for ``"lambdify"``.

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
    backend: str = "numpy"
    nan_policy: str = "raise"
    chunk_size: int | None = None
    threads: int = 1
    source: str = ""
    _run: Run | None = field(
        default=None, repr=False, compare=False
    )
    _groups: tuple[tuple[int, ...], ...] = field(default=(), repr=False, compare=False)

    def __call__(
        self,
        data: Mapping[str, np.ndarray | float],
        params: Mapping[str, float] | None = None,
        *,
        check: bool = True,
        out: Mapping[str, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """Evaluate all outputs on *data*; see the class docstring.

        Parameters
        ----------
        data : mapping of str to array or float
            One entry per name in :attr:`inputs`.
        params : mapping of str to float, optional
            Values of :attr:`free_params`.
        check : bool
            Check shapes and finiteness (as :attr:`nan_policy` says).  ``False`` skips
            the checks for trusted data.
        out : mapping of str to ndarray, optional
            Preallocated C-contiguous float64 output arrays of the data's length (the
            ``"numpy"`` and ``"c"`` backends write into them; reusing them across calls
            saves the page faults of fresh memory).

        Returns
        -------
        dict of str to ndarray
        """
        arrays, length = self._gather(data)
        pvals = self._params(params)
        if self._run is None:
            shape = () if length is None else (length,)
            out_l = self.function(*arrays, *pvals)
            result = {
                n: np.array(np.broadcast_to(np.asarray(v, dtype=np.float64), shape))
                for n, v in zip(self.names, out_l, strict=True)
            }
            if out is not None and length is not None:
                for name in self.names:
                    if name in out:
                        dest = self._out_array(out, name, length)
                        np.copyto(dest, result[name])
                        result[name] = dest
            flat = [np.atleast_1d(a) for a in arrays]
            if check and not all(math.isfinite(float(np.sum(a))) for a in flat):
                self._bad(
                    flat,
                    [np.atleast_1d(v) for v in result.values()],
                    [(0, max(len(a) for a in flat))],
                )
            return result
        scalar = length is None
        n = 1 if length is None else length
        if self.backend == "c":
            full = [a if a.ndim == 1 else np.full(n, float(a)) for a in arrays]
        else:
            full = [a if a.ndim == 1 else np.broadcast_to(a, (n,)) for a in arrays]
        blocks = None
        if out is None and self._groups:
            # A group's outputs as rows of one array: its product writes them directly.
            blocks = [np.empty((len(g), n)) for g in self._groups]
            pairs = zip(self._groups, blocks, strict=True)
            row = {k: b[j] for g, b in pairs for j, k in enumerate(g)}
            outs = [row[k] if k in row else np.empty(n) for k in range(len(self.names))]
        else:
            outs = [self._out_array(out, name, n) for name in self.names]
        flagged = self._run(full, pvals, outs, blocks, n, check)
        if flagged:
            self._bad(full, outs, flagged)
        result = dict(zip(self.names, outs, strict=True))
        if scalar:
            result = {k: v.reshape(()) for k, v in result.items()}
        return result

    def _bad(
        self, arrays: list[np.ndarray], outs: list[np.ndarray], flagged: list[tuple[int, int]]
    ) -> None:
        """Raise for, or NaN-mark, the non-finite input samples inside the flagged chunks."""
        for lo, hi in flagged:
            masks = [~np.isfinite(np.broadcast_to(a, (len(outs[0]),))[lo:hi]) for a in arrays]
            if self.nan_policy == "raise":
                firsts = [(int(np.flatnonzero(m)[0]), k) for k, m in enumerate(masks) if m.any()]
                if firsts:
                    pos, k = min(firsts)
                    value = np.broadcast_to(arrays[k], (len(outs[0]),))[lo + pos]
                    raise DataError(
                        f"signal {self.inputs[k]!r} is not finite ({value}) at sample {lo + pos}"
                    )
            else:
                bad = np.logical_or.reduce(masks)
                for o in outs:
                    o[lo:hi][bad] = np.nan

    def _gather(
        self, data: Mapping[str, np.ndarray | float]
    ) -> tuple[list[np.ndarray], int | None]:
        arrays = []
        length = None
        for name in self.inputs:
            if name not in data:
                raise DataError(f"signal {name!r} is missing from the data")
            arr = np.asarray(data[name], dtype=np.float64)
            if arr.ndim == 1 and not arr.flags.c_contiguous:
                arr = np.ascontiguousarray(arr)
            if arr.ndim > 1:
                raise DataError(f"signal {name!r} must be 1-D, got shape {arr.shape}")
            if arr.ndim == 1:
                if length is None:
                    length = arr.shape[0]
                elif arr.shape[0] != length:
                    raise DataError(
                        f"signal {name!r} has {arr.shape[0]} samples, expected {length} "
                        f"(the length of the signals before it)"
                    )
            arrays.append(arr)
        return arrays, length

    def _params(self, params: Mapping[str, float] | None) -> list[float]:
        params = dict(params or {})
        vals = []
        for name in self.free_params:
            if name not in params:
                raise DataError(f"parameter {name!r} must be passed to this evaluator")
            v = float(params[name])
            if not math.isfinite(v):
                raise DataError(f"parameter {name!r} is not finite: {v}")
            vals.append(v)
        return vals

    @staticmethod
    def _out_array(out: Mapping[str, np.ndarray] | None, name: str, n: int) -> np.ndarray:
        if out is None or name not in out:
            return np.empty(n)
        arr = out[name]
        if (
            not isinstance(arr, np.ndarray)
            or arr.dtype != np.float64
            or arr.shape != (n,)
            or not arr.flags.c_contiguous
            or not arr.flags.writeable
        ):
            raise DataError(
                f"output array {name!r} must be a writeable C-contiguous float64 array of "
                f"shape ({n},)"
            )
        return arr

    def __repr__(self) -> str:
        return (
            f"CompiledExpressions(outputs={list(self.names)}, inputs={list(self.inputs)}, "
            f"free_params={list(self.free_params)}, backend={self.backend!r})"
        )


def compile_expressions(
    expressions: Mapping[str, sp.Expr],
    inputs: Iterable[sp.Symbol | str],
    params: Mapping[sp.Symbol | str, float] | None = None,
    free_params: Iterable[sp.Symbol | str] = (),
    *,
    cse: bool = True,
    backend: str = "numpy",
    nan_policy: NanPolicy = "raise",
    chunk_size: int | None = None,
    threads: int | None = None,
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
    backend : {"numpy", "c", "lambdify"}
        Code generator; see the module docstring.  All give the same values to rounding.
    nan_policy : {"raise", "propagate"}
        What a NaN or infinite input does: raise :class:`DataError` naming the signal and
        the first bad sample, or make the outputs NaN at the bad samples.
    chunk_size : int, optional
        Samples per block of the ``"numpy"`` and ``"c"`` backends (cache locality);
        default 8192 on one thread, 131072 when the samples are split over threads.
    threads : int, optional
        Threads the ``"numpy"`` and ``"c"`` backends split long inputs over (each takes
        at least four chunks); default :func:`default_threads`.  The values do not depend
        on it: every sample is computed by the same operations.

    Returns
    -------
    CompiledExpressions

    Raises
    ------
    ExpressionError
        An expression uses an unknown symbol or an unsupported function.
    CodegenError
        The C backend cannot be built.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> compile_expressions({"y": 2 * x}, [x])({"x": 1.5})["y"]
    array(3.)
    """
    if backend not in BACKENDS:
        raise CodegenError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if nan_policy not in ("raise", "propagate"):
        raise CodegenError(f"nan_policy must be 'raise' or 'propagate', not {nan_policy!r}")
    if chunk_size is not None and (not isinstance(chunk_size, int) or chunk_size < 1):
        raise CodegenError(f"chunk_size must be a positive integer, not {chunk_size!r}")
    nthreads = default_threads() if threads is None else threads
    if not isinstance(nthreads, int) or nthreads < 1:
        raise CodegenError(f"threads must be a positive integer, not {threads!r}")
    input_syms = [_as_symbol(s) for s in inputs]
    free_syms = [_as_symbol(s) for s in free_params]
    bound = {_as_symbol(k): sp.Float(float(v)) for k, v in (params or {}).items()}
    exprs = {n: sp.sympify(e).xreplace(bound) for n, e in expressions.items()}
    _check_free_symbols(exprs, set(input_syms) | set(free_syms), "expression")
    names = tuple(exprs)
    ordered = [exprs[n] for n in names]
    fn = (
        sp.lambdify(input_syms + free_syms, ordered, modules="numpy", cse=cse)
        if backend == "lambdify"
        else _lazy_lambdify(input_syms + free_syms, ordered, cse)
    )
    run = None
    source = ""
    groups: tuple[tuple[int, ...], ...] = ()
    if backend == "numpy":
        source, groups, run = numpy_runner(
            names, ordered, input_syms, free_syms, cse=cse, threads=nthreads, chunk_size=chunk_size
        )
    elif backend == "c":
        cname = "codegen_kernel"
        source = c_kernel_source(cname, names, ordered, input_syms, free_syms, cse=cse)
        cfunc = build_c(source, cname, len(input_syms), len(free_syms), len(names))
        run = c_runner(cfunc, nthreads, chunk_size)

    return CompiledExpressions(
        names=names,
        inputs=tuple(str(s) for s in input_syms),
        free_params=tuple(str(s) for s in free_syms),
        expressions=tuple(ordered),
        function=fn,
        backend=backend,
        nan_policy=nan_policy,
        chunk_size=chunk_size,
        threads=nthreads,
        source=source,
        _run=run,
        _groups=groups,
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
    # our own source and exec, not sympy.lambdify: lambdify registers every function in the
    # linecache with a finaliser that can delete the entry while linecache.checkcache
    # iterates (a KeyError seen in doctests), and the simulator compiles many functions
    local = {a: sp.Symbol(f"_a{i}") for i, a in enumerate(args)}
    exprs = [e.xreplace(local) for e in exprs]
    printer = _ScalarPrinter({"fully_qualified_modules": True})
    steps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c")) if cse else ([], exprs)
    lines = [f"def _scalar({', '.join(str(s) for s in local.values())}):"]
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in steps]
    lines.append(f"    return [{', '.join(printer.doprint(e) for e in reduced)}]")
    namespace: dict[str, Any] = {"math": math}
    exec(compile("\n".join(lines), "<codegen.compile_scalar>", "exec"), namespace)
    return namespace["_scalar"]


class _ScalarPrinter(PythonCodePrinter):
    """Python source on floats with the ``math`` module; refuses what it cannot print."""

    def _print_Derivative(self, expr):
        raise ExpressionError(f"cannot compile the derivative {expr} into scalar code")
