"""Compile named sympy expressions into fast numeric evaluators.

The input is a mapping of names to sympy expressions over named input symbols (sampled
signals) and parameter symbols; the output is one function that evaluates all of them
at once, with common subexpressions shared across the whole set.

Backends (one interface, :class:`CompiledExpressions`):

``"numpy"`` (default)
    Generated Python source: CSE across all outputs, then every operation as a numpy
    ufunc writing in place (``out=``) into scratch buffers of ``chunk_size`` samples, so
    that the intermediate results stay in cache; no compiler needed.  An output that is a
    sum of scaled terms (an LTI residual, a BG-LFT threshold) is a *linear layer*: its
    terms' array factors are computed into the rows of a feature block and the sums are
    one BLAS matrix product per group of outputs sharing terms.  Long inputs are split
    over threads (:func:`default_threads`): ufuncs and BLAS release the GIL.
``"c"``
    The same CSE'd expressions printed as a C99 loop (:mod:`codegen.c`), compiled with the
    system ``gcc`` into a shared library and called through :mod:`ctypes`.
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

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from codegen.errors import CodegenError, DataError, ExpressionError

__all__ = [
    "BACKENDS",
    "CompiledExpressions",
    "available_backends",
    "compile_expressions",
    "compile_scalar",
    "default_threads",
]

#: Backend names accepted by :func:`compile_expressions`.
BACKENDS = ("numpy", "c", "lambdify")

NanPolicy = Literal["raise", "propagate"]

# Samples per chunk of the numpy kernel: L2-sized when one thread runs it; longer when
# threads share the GIL, whose hand-offs per call then cost more than cache misses
# (measured in benchmarks/bench_codegen.py).
_SERIAL_CHUNK = 8192
_PARALLEL_CHUNK = 131072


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
    return tuple(b for b in BACKENDS if b != "c" or shutil.which("gcc") is not None)


# --------------------------------------------------------------------------------------
# The numpy backend: a small code generator emitting in-place ufunc calls.
# --------------------------------------------------------------------------------------

_UFUNCS: dict[type, str] = {
    sp.Abs: "absolute",
    sp.sin: "sin",
    sp.cos: "cos",
    sp.tan: "tan",
    sp.asin: "arcsin",
    sp.acos: "arccos",
    sp.atan: "arctan",
    sp.sinh: "sinh",
    sp.cosh: "cosh",
    sp.tanh: "tanh",
    sp.exp: "exp",
    sp.log: "log",
    sp.sign: "sign",
    sp.floor: "floor",
    sp.ceiling: "ceil",
}
_BINARY: dict[type, str] = {sp.atan2: "arctan2", sp.Max: "maximum", sp.Min: "minimum"}


@dataclass
class _Operand:
    """A value in the generated kernel: an array variable or a scalar expression."""

    code: str
    is_array: bool
    owned: int | None = None  # scratch buffer index the consumer may overwrite and free


class _NumpyKernel:
    """Translate CSE'd assignments into straight-line numpy code over one chunk."""

    def __init__(self, array_syms: Mapping[sp.Symbol, str], scalar_syms: Mapping[sp.Symbol, str]):
        self.env: dict[sp.Symbol, _Operand] = {
            s: _Operand(v, True) for s, v in array_syms.items()
        } | {s: _Operand(v, False) for s, v in scalar_syms.items()}
        self.pre: list[str] = []  # per call, outside the chunk loop
        self.body: list[str] = []  # per chunk
        self.nbuf = 0
        self.free: list[int] = []
        self.printer = PythonCodePrinter({"fully_qualified_modules": True})
        self.nscalar = 0

    # buffers ---------------------------------------------------------------------------
    def _alloc(self) -> int:
        if self.free:
            return self.free.pop()
        self.nbuf += 1
        return self.nbuf - 1

    def release(self, op: _Operand) -> None:
        if op.owned is not None:
            self.free.append(op.owned)
            op.owned = None

    def _dest(self, target: str | None, candidates: Sequence[_Operand]) -> _Operand:
        """Where to write: the target slice, else an owned operand's buffer, else a new one."""
        if target is not None:
            return _Operand(target, True)
        for c in candidates:
            if c.owned is not None:
                idx = c.owned
                c.owned = None
                return _Operand(f"t{idx}", True, idx)
        idx = self._alloc()
        return _Operand(f"t{idx}", True, idx)

    # scalars ---------------------------------------------------------------------------
    def _is_array(self, expr: sp.Expr) -> bool:
        return any(self.env[s].is_array for s in expr.free_symbols)

    def _scalar(self, expr: sp.Expr) -> _Operand:
        if expr.is_Number:
            return _Operand(repr(float(expr)), False)
        sub = {s: sp.Symbol(self.env[s].code) for s in expr.free_symbols}
        code = self.printer.doprint(expr.xreplace(sub))
        name = f"s{self.nscalar}"
        self.nscalar += 1
        self.pre.append(f"{name} = float({code})")
        return _Operand(name, False)

    # arrays ----------------------------------------------------------------------------
    def emit(self, expr: sp.Expr, target: str | None = None) -> _Operand:
        """Emit code computing *expr*; write into *target* when given."""
        if isinstance(expr, sp.Symbol) or not self._is_array(expr):
            op = self.env[expr] if isinstance(expr, sp.Symbol) else self._scalar(expr)
            if target is not None:
                self.body.append(f"{target}[...] = {op.code}")
                self.release(op)
                return _Operand(target, True)
            return op
        if isinstance(expr, sp.Add):
            return self._add(expr, target)
        if isinstance(expr, sp.Mul):
            return self._mul(expr, target)
        if isinstance(expr, sp.Pow):
            return self._pow(expr, target)
        # by the class or a base of it (an unevaluated subclass of Max is still Max)
        func = next((c for c in type(expr).__mro__ if c in _UFUNCS or c in _BINARY), type(expr))
        if func in _UFUNCS and len(expr.args) == 1:
            a = self.emit(expr.args[0])
            dst = self._dest(target, [a])
            self.body.append(f"np.{_UFUNCS[func]}({a.code}, out={dst.code})")
            self.release(a)
            return dst
        if func in _BINARY:
            args = list(expr.args)
            acc = self.emit(args[0])
            for arg in args[1:]:
                b = self.emit(arg)
                dst = self._dest(target, [acc, b])
                self.body.append(f"np.{_BINARY[func]}({acc.code}, {b.code}, out={dst.code})")
                self.release(acc)
                self.release(b)
                acc = dst
            return acc
        raise ExpressionError(f"function {func.__name__} is not supported by the numpy backend")

    def _binary_chain(
        self, first: _Operand, rest: list[tuple[str, _Operand]], target: str | None
    ) -> _Operand:
        acc = first
        for ufunc, b in rest:
            dst = self._dest(target, [acc, b])
            self.body.append(f"np.{ufunc}({acc.code}, {b.code}, out={dst.code})")
            if acc.owned is not None and acc.owned != dst.owned:
                self.release(acc)
            self.release(b)
            acc = dst
        return acc

    def _add(self, expr: sp.Add, target: str | None) -> _Operand:
        scalars = [t for t in expr.args if not self._is_array(t)]
        arrays = [t for t in expr.args if self._is_array(t)]
        pos = [t for t in arrays if not t.could_extract_minus_sign()]
        neg = [-t for t in arrays if t.could_extract_minus_sign()]
        ops: list[tuple[str, sp.Expr]] = [("add", t) for t in pos] + [("subtract", t) for t in neg]
        if ops[0][0] == "subtract":
            # All array terms negative: start from the scalar part (or zero) minus the first.
            start = self._scalar(sp.Add(*scalars)) if scalars else _Operand("0.0", False)
            scalars = []
        else:
            start = self.emit(ops.pop(0)[1])
        rest = [(u, self.emit(t)) for u, t in ops]
        if scalars:
            rest.append(("add", self._scalar(sp.Add(*scalars))))
        return self._binary_chain(start, rest, target)

    def _mul(self, expr: sp.Mul, target: str | None) -> _Operand:
        scalars = [f for f in expr.args if not self._is_array(f)]
        num: list[sp.Expr] = []
        den: list[sp.Expr] = []
        for f in expr.args:
            if not self._is_array(f):
                continue
            if isinstance(f, sp.Pow) and f.exp.is_Number and f.exp < 0:
                den.append(sp.Pow(f.base, -f.exp))
            else:
                num.append(f)
        scal = self._scalar(sp.Mul(*scalars)) if scalars else None
        rest: list[tuple[str, _Operand]] = []
        if num:
            start = self.emit(num[0])
            rest += [("multiply", self.emit(f)) for f in num[1:]]
            if scal is not None:
                rest.append(("multiply", scal))
        else:
            start = scal if scal is not None else _Operand("1.0", False)
        rest += [("divide", self.emit(f)) for f in den]
        return self._binary_chain(start, rest, target)

    def _pow(self, expr: sp.Pow, target: str | None) -> _Operand:
        base, ex = expr.base, expr.exp
        if self._is_array(ex):
            b = self.emit(base)
            e = self.emit(ex)
            return self._binary_chain(b, [("power", e)], target)
        if ex.is_Integer and 1 <= abs(int(ex)) <= 8:
            k = abs(int(ex))
            if k == 1:
                return self._binary_chain(
                    _Operand("1.0", False), [("divide", self.emit(base))], target
                )
            b = self.emit(base)
            bidx, b.owned = b.owned, None  # the base is read k times: never overwrite it
            acc = b
            for j in range(k - 1):
                # Left-to-right repeated product, the order the C printer uses too.
                last = j == k - 2 and ex > 0
                acc = self._binary_chain(acc, [("multiply", b)], target if last else None)
            if bidx is not None:
                self.free.append(bidx)
            if ex < 0:
                return self._binary_chain(_Operand("1.0", False), [("divide", acc)], target)
            return acc
        if ex == sp.S.Half or ex == -sp.S.Half:
            b = self.emit(base)
            dst = self._dest(target if ex > 0 else None, [b])
            self.body.append(f"np.sqrt({b.code}, out={dst.code})")
            self.release(b)
            if ex < 0:
                return self._binary_chain(_Operand("1.0", False), [("divide", dst)], target)
            return dst
        b = self.emit(base)
        return self._binary_chain(b, [("power", self._scalar(ex))], target)


def _linear_terms(expr: sp.Expr, is_array: Callable[[sp.Expr], bool]):
    """``({atom: coefficient}, scalar part)`` of *expr* read as a sum of scaled array atoms.

    An atom is the product of a term's array-valued factors; its coefficient gathers the
    scalar factors (numbers and per-call parameters) of every term with that atom.
    """
    coeffs: dict[sp.Expr, sp.Expr] = {}
    scalars: list[sp.Expr] = []
    for term in sp.Add.make_args(expr):
        if not is_array(term):
            scalars.append(term)
            continue
        factors = sp.Mul.make_args(term)
        atom = sp.Mul(*[f for f in factors if is_array(f)])
        coeff = sp.Mul(*[f for f in factors if not is_array(f)])
        coeffs[atom] = coeffs.get(atom, sp.S.Zero) + coeff
    return coeffs, sp.Add(*scalars)


def _components(supports: Mapping[int, set[sp.Expr]]) -> list[list[int]]:
    """Groups of outputs that share atoms (connected components), in first-seen order."""
    groups: list[tuple[list[int], set[sp.Expr]]] = []
    for k, atoms in supports.items():
        joined = [g for g in groups if g[1] & atoms]
        members, union = [k], set(atoms)
        for g in joined:
            members = g[0] + members
            union |= g[1]
            groups.remove(g)
        groups.append((sorted(members), union))
    return [g[0] for g in groups]


def _finiteness_witnesses(
    inputs: Sequence[sp.Symbol], linear: Mapping[int, tuple[dict[sp.Expr, sp.Expr], sp.Expr]]
) -> list[str]:
    """Arrays whose chunk sums are finite only if every input's chunk is finite.

    A linear output with a nonzero numeric coefficient on ``x`` or ``|x|`` is not finite
    where ``x`` is not (IEEE: a non-finite term makes any sum non-finite, whatever the
    other terms), so summing that output, just computed and still in cache, checks ``x``;
    the inputs no output covers this way are summed themselves.
    """
    covers: dict[int, set[sp.Symbol]] = {}
    for k, (coeffs, _) in linear.items():
        for atom, c in coeffs.items():
            base = atom.args[0] if isinstance(atom, sp.Abs) else atom
            if base in inputs and c.is_Number and c != 0:
                covers.setdefault(k, set()).add(base)
    left = set(inputs)
    chosen: list[str] = []
    while covers:  # greedy set cover: the output covering most unchecked inputs first
        k = max(covers, key=lambda j: (len(covers[j] & left), -j))
        if not covers[k] & left:
            break
        chosen.append(f"o{k}")
        left -= covers.pop(k)
    return chosen + [f"x{k}" for k, x in enumerate(inputs) if x in left]


def _numpy_source(
    names: Sequence[str],
    exprs: Sequence[sp.Expr],
    inputs: Sequence[sp.Symbol],
    free: Sequence[sp.Symbol],
    cse: bool,
) -> tuple[str, tuple[tuple[int, ...], ...]]:
    """Source of ``kernel(ins, ps, outs, blocks, start, stop, chunk, check)``, and groups.

    The kernel walks samples ``start:stop`` by chunks.  An output with two or more array
    terms is a linear layer: its atoms (inputs, ``|x|``, products, any other array
    subexpression) are computed into the rows of one feature block by ufuncs, and every
    group of outputs sharing atoms is one matrix product of its coefficients with its
    rows.  One BLAS call replaces the two ufunc passes (scale, then add) each term costs
    otherwise, which is what bounds numpy on the residuals and thresholds of an LTI ARR.
    Other outputs are chains of in-place ufuncs.  With *check*, the kernel returns the
    ``(lo, hi)`` chunks whose inputs may not all be finite (see
    :func:`_finiteness_witnesses`); summing a chunk still in cache is far cheaper than a
    separate pass.
    """
    array_syms = {s: f"x{k}" for k, s in enumerate(inputs)}
    scalar_syms = {s: f"p{k}" for k, s in enumerate(free)}
    if cse:
        repl, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("_cse"), order="none")
    else:
        repl, reduced = [], list(exprs)
    gen = _NumpyKernel(array_syms, scalar_syms)
    for lhs, _ in repl:  # CSE temporaries are arrays or scalars as their definitions are
        gen.env[lhs] = _Operand(str(lhs), False)
    for lhs, e in repl:
        gen.env[lhs] = _Operand(str(lhs), gen._is_array(e))

    # The linear layer: which outputs, their atoms (the feature rows) and coefficients.
    linear: dict[int, tuple[dict[sp.Expr, sp.Expr], sp.Expr]] = {}
    for k, e in enumerate(reduced):
        coeffs, const = _linear_terms(e, gen._is_array)
        if len(coeffs) >= 2:
            linear[k] = (coeffs, const)
    groups = _components({k: set(c) for k, (c, _) in linear.items()})
    # Feature rows, group after group; a row of ones after a group's atoms carries the
    # constants of its outputs into the product.
    rows: dict[sp.Expr, int] = {}
    ones: list[int] = []
    spans: list[tuple[int, int]] = []
    for g in groups:
        first = len(rows) + len(ones)
        for k in g:
            for atom in linear[k][0]:
                if atom not in rows:
                    rows[atom] = len(rows) + len(ones)
        if any(linear[k][1] != 0 for k in g):
            ones.append(len(rows) + len(ones))
        spans.append((first, len(rows) + len(ones)))
    row_of_temp = {lhs: rows[lhs] for lhs, _ in repl if lhs in rows}

    stmts: list[tuple[sp.Symbol | int, sp.Expr]] = list(repl) + list(enumerate(reduced))
    last_use: dict[sp.Symbol, int] = {}
    for idx, (_, e) in enumerate(stmts):
        for s in e.free_symbols:
            last_use[s] = idx
    held: dict[sp.Symbol, int] = {}  # CSE temporaries and the buffer each one occupies
    done: set[sp.Expr] = set()  # atoms already in their feature row
    for atom, r in sorted(rows.items(), key=lambda item: item[1]):
        if atom in array_syms:  # an input: copied first, then read from the cached copy
            gen.body.append(f"np.copyto(f{r}, {gen.env[atom].code})")
            gen.env[atom] = _Operand(f"f{r}", True)
            done.add(atom)
    for idx, (lhs, e) in enumerate(stmts):
        if isinstance(lhs, sp.Symbol):
            if lhs in row_of_temp:  # computed straight into its feature row
                op = gen.emit(e, target=f"f{row_of_temp[lhs]}")
                done.add(lhs)
            else:
                op = gen.emit(e)
                if op.owned is not None:
                    held[lhs] = op.owned
            gen.env[lhs] = _Operand(op.code, op.is_array)  # shared: consumers must not steal it
        elif lhs in linear:
            for atom in linear[lhs][0]:
                if atom not in done:
                    gen.emit(atom, target=f"f{rows[atom]}")
                    done.add(atom)
        else:
            gen.emit(e, target=f"o{lhs}")
        for s, last in last_use.items():
            if last == idx and s in held:
                gen.free.append(held.pop(s))

    # One matrix product per group.  It goes straight into the group's output rows when
    # the outputs are rows of one array (``blocks``), else through the scratch T.
    layer: list[str] = []
    # Views of the scratch buffers, made once per call and again for a last short chunk.
    views = [f"t{k} = B{k}[:m]" for k in range(gen.nbuf)]
    views += [f"f{j} = S[{j}, :m]" for j in sorted(rows.values())]
    for gi, (g, (lo, hi)) in enumerate(zip(groups, spans, strict=True)):
        atoms = sorted({a for k in g for a in linear[k][0]}, key=rows.__getitem__)
        matrix = [[linear[k][0].get(a, sp.S.Zero) for a in atoms] for k in g]
        if hi - lo > len(atoms):  # the ones row
            matrix = [[*row, linear[k][1]] for row, k in zip(matrix, g, strict=True)]
        codes = [[gen._scalar(c).code for c in row] for row in matrix]
        gen.pre.append(f"C{gi} = np.array([{', '.join('[' + ', '.join(r) + ']' for r in codes)}])")
        gen.pre.append(f"Y{gi} = None if blocks is None else blocks[{gi}]")
        views += [f"g{gi} = S[{lo}:{hi}, :m]", f"u{gi} = T[:{len(g)}, :m]"]
        layer.append(f"y = u{gi} if Y{gi} is None else Y{gi}[:, lo:hi]")
        # Column blocks keep each product under OpenBLAS's threading threshold
        # (m*n*k <= 65536*4): its worker threads would fight the evaluator's own.
        cols = max(1024, (1 << 18) // (len(g) * (hi - lo)) // 1024 * 1024)
        layer.append(f"if m <= {cols}:")
        layer.append(f"    np.matmul(C{gi}, g{gi}, out=y)")
        layer.append("else:")
        layer.append(f"    for c in range(0, m, {cols}):")
        layer.append(f"        d = min(c + {cols}, m)")
        layer.append(f"        np.matmul(C{gi}, g{gi}[:, c:d], out=y[:, c:d])")
        layer.append(f"if Y{gi} is None:")
        layer += [f"    np.copyto(o{k}, y[{j}])" for j, k in enumerate(g)]
    tmax = max((len(g) for g in groups), default=0)

    lines = ["def kernel(ins, ps, outs, blocks, start, stop, chunk, check):", "    flagged = []"]
    if inputs:
        lines.append("    " + "".join(f"X{k}, " for k in range(len(inputs))) + "= ins")
    if free:
        lines.append("    " + "".join(f"p{k}, " for k in range(len(free))) + "= ps")
    lines.append("    " + "".join(f"O{k}, " for k in range(len(names))) + "= outs")
    lines += [f"    {p}" for p in gen.pre]
    lines += [f"    B{k} = np.empty(chunk)" for k in range(gen.nbuf)]
    if groups:
        lines.append(f"    S = np.empty(({len(rows) + len(ones)}, chunk))")
        lines += [f"    S[{r}] = 1.0" for r in ones]
        lines.append(f"    T = np.empty(({tmax}, chunk))")
    lines.append("    m = chunk")
    lines += [f"    {v}" for v in views]
    lines.append("    for lo in range(start, stop, chunk):")
    lines.append("        hi = lo + chunk")
    lines.append("        if hi > stop:")
    lines.append("            hi = stop")
    lines.append("            m = hi - lo")
    lines += [f"            {v}" for v in views]
    lines += [f"        x{k} = X{k}[lo:hi]" for k in range(len(inputs))]
    lines += [f"        o{k} = O{k}[lo:hi]" for k in range(len(names))]
    lines += [f"        {b}" for b in gen.body]
    if layer:
        # A non-finite input is the check's business: the product need not warn of it.
        lines.append('        with np.errstate(invalid="ignore"):')
        lines += [f"            {b}" for b in layer]
    if inputs:
        sums = [f"isfinite({v}.sum())" for v in _finiteness_witnesses(inputs, linear)]
        lines.append(f"        if check and not ({' and '.join(sums)}):")
        lines.append("            flagged.append((lo, hi))")
    lines.append("    return flagged")
    return "\n".join(lines) + "\n", tuple(tuple(g) for g in groups)


def _lazy_lambdify(args: list[sp.Symbol], exprs: list[sp.Expr], cse: bool):
    """``sympy.lambdify`` built on first call: the compiled backends rarely need it."""
    built: list[Callable[..., Any]] = []

    def call(*values: Any) -> Any:
        if not built:
            built.append(sp.lambdify(args, exprs, modules="numpy", cse=cse))
        return built[0](*values)

    return call


# --------------------------------------------------------------------------------------
# The C backend: codegen.c's kernel compiled with gcc, called through ctypes.
# --------------------------------------------------------------------------------------

_C_FLAGS = ("-std=c99", "-O3", "-march=native", "-fno-math-errno", "-fPIC", "-shared")


def _cache_dir() -> Path:
    base = os.environ.get("CODEGEN_CACHE_DIR") or os.path.join(
        tempfile.gettempdir(), f"codegen-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"
    )
    path = Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _build_c(source: str, func: str, nin: int, npar: int, nout: int) -> Callable[..., None]:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise CodegenError("backend 'c' needs gcc on the PATH")
    key = hashlib.sha256((source + " ".join(_C_FLAGS)).encode()).hexdigest()[:20]
    lib = _cache_dir() / f"k_{key}.so"
    if not lib.exists():
        src = lib.with_suffix(".c")
        src.write_text(source)
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        cmd = [gcc, *_C_FLAGS, "-o", str(tmp), str(src), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0 and "-march=native" in res.stderr:
            cmd.remove("-march=native")
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise CodegenError(f"gcc failed on the generated kernel:\n{res.stderr}")
        os.replace(tmp, lib)  # atomic: concurrent builders never see a partial library
    cfunc = getattr(ctypes.CDLL(str(lib)), func)
    cfunc.restype = ctypes.c_int
    cfunc.argtypes = (
        [ctypes.c_size_t]
        + [ctypes.c_void_p] * nin
        + [ctypes.c_double] * npar
        + [ctypes.c_void_p] * nout
    )
    return cfunc


# --------------------------------------------------------------------------------------
# Threads: chunks are independent, and numpy's ufuncs, BLAS and ctypes calls release the
# GIL, so the samples are split into one span per thread.
# --------------------------------------------------------------------------------------

#: Environment variable overriding the default number of evaluation threads.
THREADS_ENV = "BONDGRAPH_FDI_THREADS"
_MIN_CHUNKS_PER_THREAD = 4  # below this, thread hand-off costs more than it saves
_POOL: tuple[ThreadPoolExecutor, int] | None = None  # the shared pool and its size
_POOL_LOCK = threading.Lock()


def default_threads() -> int:
    """Threads an evaluator uses unless told otherwise.

    The value of the ``BONDGRAPH_FDI_THREADS`` environment variable if set, else the CPUs
    this process may run on, at most 8 (more rarely pays: the evaluation is memory-bound).

    Returns
    -------
    int

    Examples
    --------
    >>> default_threads() >= 1
    True
    """
    env = os.environ.get(THREADS_ENV)
    if env:
        try:
            value = int(env)
        except ValueError:
            value = 0
        if value < 1:
            raise CodegenError(f"{THREADS_ENV}={env!r} is not a positive integer")
        return value
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, 8))


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None or _POOL[1] < workers:
            _POOL = (ThreadPoolExecutor(workers, thread_name_prefix="codegen"), workers)
        return _POOL[0]


def _forget_pool() -> None:
    # A forked child (a process-pool worker) inherits the pool but not its threads, and
    # perhaps the lock held.
    global _POOL, _POOL_LOCK
    _POOL = None
    _POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


Span = Callable[[list, list, list, Any, int, int, int, bool], list[tuple[int, int]]]


def _spread(
    span: Span, threads: int, serial_chunk: int, parallel_chunk: int
) -> Callable[..., list[tuple[int, int]]]:
    """``run(ins, ps, outs, blocks, n, check)``: *span* on chunk-aligned parts of ``0:n``.

    ``span(ins, ps, outs, blocks, lo, hi, chunk, check)`` evaluates samples ``lo:hi``
    and returns its flagged chunks.  The parts are at least four parallel chunks long.
    """

    def run(
        ins: list[np.ndarray],
        ps: list[float],
        outs: list[np.ndarray],
        blocks: list[np.ndarray] | None,
        n: int,
        check: bool,
    ) -> list[tuple[int, int]]:
        parts = min(threads, n // (_MIN_CHUNKS_PER_THREAD * parallel_chunk))
        if parts <= 1:
            return span(ins, ps, outs, blocks, 0, n, min(serial_chunk, n), check)
        step = -(-n // (parts * parallel_chunk)) * parallel_chunk
        pool = _pool(parts)
        futures = [
            pool.submit(span, ins, ps, outs, blocks, lo, min(lo + step, n), parallel_chunk, check)
            for lo in range(0, n, step)
        ]
        return [bad for f in futures for bad in f.result()]

    return run


# --------------------------------------------------------------------------------------
# The evaluator object
# --------------------------------------------------------------------------------------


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
    _run: Callable[..., list[tuple[int, int]]] | None = field(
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
        n = 1 if scalar else length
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
        source, groups = _numpy_source(names, ordered, input_syms, free_syms, cse)
        namespace: dict[str, Any] = {"np": np, "math": math, "isfinite": math.isfinite}
        # The source is generated here from sympy trees, never from user text.
        exec(compile(source, "<codegen.numeric kernel>", "exec"), namespace)
        kernel = namespace["kernel"]

        def span(ins, ps, outs, blocks, lo, hi, chunk, check):
            return kernel(ins, ps, outs, blocks, lo, hi, chunk, check)

        run = _spread(
            span, nthreads, chunk_size or _SERIAL_CHUNK, chunk_size or _PARALLEL_CHUNK
        )

    elif backend == "c":
        from codegen.c import c_kernel_source

        cname = "codegen_kernel"
        source = c_kernel_source(cname, names, ordered, input_syms, free_syms, cse=cse)
        cfunc = _build_c(source, cname, len(input_syms), len(free_syms), len(names))

        # The kernel flags non-finite inputs itself; blocks of 64k samples keep the ctypes
        # call overhead (a few microseconds) negligible.  ctypes releases the GIL.
        step = max(chunk_size or 0, 1 << 16)

        def span(ins, ps, outs, blocks, lo, hi, chunk, check):
            iptr = [a.ctypes.data for a in ins]
            optr = [o.ctypes.data for o in outs]
            flagged = []
            for b in range(lo, hi, step):
                m = min(step, hi - b)
                off = 8 * b
                if cfunc(m, *[p + off for p in iptr], *ps, *[p + off for p in optr]) and check:
                    flagged.append((b, b + m))
            return flagged

        run = _spread(span, nthreads, step, step)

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
