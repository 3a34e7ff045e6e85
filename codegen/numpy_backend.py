"""The ``"numpy"`` backend: a small code generator emitting in-place ufunc calls.

CSE across all outputs, then every operation as a numpy ufunc writing in place (``out=``)
into scratch buffers of one chunk of samples, so that the intermediate results stay in
cache; no compiler needed.  An output that is a sum of scaled terms (an LTI residual, a
BG-LFT threshold) is a *linear layer*: its terms' array factors are computed into the rows
of a feature block and the sums are one BLAS matrix product per group of outputs sharing
terms.  :func:`numpy_runner` compiles the generated kernel and spreads it over threads
(:mod:`codegen.threads`).

Examples
--------
>>> import numpy as np, sympy as sp
>>> x = sp.Symbol("x")
>>> source, groups, run = numpy_runner(["y"], [2 * x + 1], [x], [], cse=True, threads=1)
>>> out = np.empty(3)
>>> run([np.arange(3.0)], [], [out], None, 3, True), out
([], array([1., 3., 5.]))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from codegen.errors import ExpressionError
from codegen.threads import Run, spread

__all__ = ["PARALLEL_CHUNK", "SERIAL_CHUNK", "numpy_runner"]

#: Samples per chunk of the numpy kernel: L2-sized when one thread runs it; longer when
#: threads share the GIL, whose hand-offs per call then cost more than cache misses
#: (measured in benchmarks/bench_codegen.py).
SERIAL_CHUNK = 8192
PARALLEL_CHUNK = 131072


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


def numpy_runner(
    names: Sequence[str],
    exprs: Sequence[sp.Expr],
    inputs: Sequence[sp.Symbol],
    free: Sequence[sp.Symbol],
    *,
    cse: bool,
    threads: int,
    chunk_size: int | None = None,
) -> tuple[str, tuple[tuple[int, ...], ...], Run]:
    """The numpy kernel of *exprs*: its source, its linear groups and its threaded runner.

    Parameters
    ----------
    names : sequence of str
        Output names, in output order.
    exprs : sequence of sympy expressions
        The outputs, bound parameters already substituted.
    inputs, free : sequence of sympy symbols
        The array arguments and the per-call scalar parameters, in argument order.
    cse : bool
        Share common subexpressions across all outputs.
    threads : int
        Threads long inputs are split over.
    chunk_size : int, optional
        Samples per chunk; default :data:`SERIAL_CHUNK` on one thread,
        :data:`PARALLEL_CHUNK` on the parts of a split run.

    Returns
    -------
    (source, groups, run)
        The generated Python source; the output indices of each matrix-product group
        (the outputs of one group may be rows of one array, ``blocks``); and
        ``run(ins, ps, outs, blocks, n, check)`` as :func:`codegen.threads.spread` makes
        it, returning the chunks whose inputs may not all be finite.

    Raises
    ------
    ExpressionError
        An expression uses a function the backend does not support.

    Examples
    --------
    >>> import sympy as sp
    >>> x, y = sp.symbols("x y")
    >>> numpy_runner(["r"], [x + 2 * y], [x, y], [], cse=True, threads=1)[1]
    ((0,),)
    """
    source, groups = _numpy_source(names, exprs, inputs, free, cse)
    namespace: dict[str, Any] = {"np": np, "math": math, "isfinite": math.isfinite}
    # The source is generated here from sympy trees, never from user text.
    exec(compile(source, "<codegen.numeric kernel>", "exec"), namespace)
    kernel = namespace["kernel"]

    def span(ins, ps, outs, blocks, lo, hi, chunk, check):
        return kernel(ins, ps, outs, blocks, lo, hi, chunk, check)

    run = spread(span, threads, chunk_size or SERIAL_CHUNK, chunk_size or PARALLEL_CHUNK)
    return source, groups, run
