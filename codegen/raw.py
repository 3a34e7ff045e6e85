"""The raw-sample path: derivative filter, expressions, start-up term and alarms in one call.

:func:`compile_raw` turns an :class:`~codegen.expressions.ExpressionSet` and its
:class:`~codegen.filters.StateVariableFilter` into a :class:`RawEvaluator`, which takes
uniform raw samples and returns every output (with the filters' start-up term of
:attr:`ExpressionSet.startup`) and the alarm flags of :attr:`ExpressionSet.alarms`:

``backend="numpy"``
    The filters of all signals at once, by chunks of samples that stay in cache: the
    chunk of every signal cut into rows of 16 samples, each row with the sample before it
    and the filter's state at its start, so that one matrix product per derivative order
    filters every signal (:func:`codegen.filters.svf_block_matrices`); only the states at
    the rows' starts run as a recursion, carried from chunk to chunk.  Then the compiled
    evaluator on the chunk, into the output arrays, the start-up term over the samples
    where it is not yet below 1e-300 and the alarm rule, while the chunk is in cache.
``backend="c"``
    The fused kernel of :func:`codegen.c.generate_fused_c`, built with ``-O3
    -march=native``: one pass over the samples, the filters' recursion, expressions,
    start-up term and alarm flags by tiles of 64 samples in L1, nothing written but the
    outputs (with non-temporal stores on long records).

Both agree with :func:`codegen.filters.evaluate_filtered` plus the start-up term to
rounding (tests: 1e-12 relative; the alarms are the same).  A non-finite raw sample stays
in the filter's state, so both look for one only when the state at the end is not finite
(:class:`~codegen.errors.DataError` names the first, as before).  The raw path runs on
one thread: the filter is a recursion, and the chunks the numpy evaluator is given are
below the length it splits over threads (``threads`` changes nothing measurable).

Examples
--------
>>> import numpy as np, sympy as sp
>>> x, dx = sp.symbols("x dx")
>>> es = ExpressionSet("ramp", {"r": dx - 2.0, "lo": -1e-6 + 0 * x, "hi": 1e-6 + 0 * x},
...                    {"x": [x, dx]}, alarms={"A": ("r", "lo", "hi")})
>>> out, alarms = compile_raw(es)(1e-3, {"x": 2e-3 * np.arange(1000.0)})
>>> bool(abs(out["r"][-1]) < 1e-9)   # the slope, once the filter has settled
True
>>> bool(alarms["A"][0]), bool(alarms["A"][-1])   # the filter starts from rest
(True, False)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from codegen.c import generate_c, generate_fused_c
from codegen.cbuild import build_c
from codegen.errors import DataError, ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter, svf_block_matrices

__all__ = ["RAW_BACKENDS", "RawEvaluator", "compile_raw"]

#: The backends of :func:`compile_raw`.
RAW_BACKENDS = ("numpy", "c")

# Samples per chunk of the numpy path: a chunk of every signal and output stays in cache.
_BLOCK = 1 << 15

# Samples per row of the numpy filter's matrix form (codegen.filters.svf_block_matrices).
_ROW = 16

# The most m n k of one matrix product of the numpy filter: OpenBLAS runs larger ones on
# several threads (its threshold is 4 x 65536), see _products.
_BLAS_MNK = 240000

# The start-up decay phi is computed until it is below this (then it is zero in double).
_PHI_FLOOR = 1e-300


def _dest(out: Mapping[str, np.ndarray] | None, name: str, n: int, dtype: type) -> np.ndarray:
    """``out[name]`` checked (C-contiguous, *dtype*, ``(n,)``), or a new array."""
    if out is None or name not in out:
        return np.empty(n, dtype=dtype)
    arr = out[name]
    if (
        not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.shape != (n,)
        or not arr.flags.c_contiguous or not arr.flags.writeable
    ):
        raise DataError(
            f"output array {name!r} must be a writeable C-contiguous {np.dtype(dtype).name} "
            f"array of shape ({n},)"
        )
    return arr


def _products(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[s] = a[s] @ b`` for every ``s``, by products of at most :data:`_BLAS_MNK`.

    OpenBLAS splits a larger product over its threads: on a busy machine a filter chunk so
    split ran 20x slower than on one thread.  ``inf * 0`` in a product is left to the
    check of the state at the end (it names the sample).
    """
    rows = max(1, _BLAS_MNK // (a.shape[-1] * b.shape[-1]))
    with np.errstate(invalid="ignore"):
        for r0 in range(0, a.shape[1], rows):
            np.matmul(a[:, r0 : r0 + rows], b, out=out[:, r0 : r0 + rows])


def _alarm_rule(
    r: np.ndarray, lo: np.ndarray, hi: np.ndarray, rtol: float, flags: np.ndarray
) -> np.ndarray:
    """``r < lo - tol or r > hi + tol``, ``tol = rtol max(|lo|, |hi|)``, by blocks."""
    n = r.shape[0]
    t1, t2 = np.empty(min(n, _BLOCK)), np.empty(min(n, _BLOCK))
    b1, b2 = np.empty(min(n, _BLOCK), dtype=bool), np.empty(min(n, _BLOCK), dtype=bool)
    for s in range(0, n, _BLOCK):
        e = min(s + _BLOCK, n)
        m = e - s
        tol, lim = t1[:m], t2[:m]
        np.abs(lo[s:e], out=tol)
        np.abs(hi[s:e], out=lim)
        np.maximum(tol, lim, out=tol)
        tol *= rtol
        np.subtract(lo[s:e], tol, out=lim)
        np.less(r[s:e], lim, out=b1[:m])
        np.add(hi[s:e], tol, out=lim)
        np.greater(r[s:e], lim, out=b2[:m])
        np.logical_or(b1[:m], b2[:m], out=flags[s:e])
    return flags


@dataclass
class RawEvaluator:
    """Raw samples to outputs and alarms: see the module docstring; from :func:`compile_raw`.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> x = sp.Symbol("x")
    >>> ev = compile_raw(ExpressionSet("g", {"y": 3 * x}, {"x": [x]}))
    >>> ev(0.1, {"x": np.ones(4)})[0]["y"]
    array([3., 3., 3., 3.])
    """

    exprset: ExpressionSet
    filt: StateVariableFilter
    backend: str = "numpy"
    threads: int = 1
    _kernel: Any = field(default=None, repr=False, compare=False)

    def __call__(
        self,
        dt: float,
        raw: Mapping[str, np.ndarray | float],
        *,
        startup: bool = True,
        alarms: bool = True,
        out: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Every output and alarm flag on the raw samples *raw* taken every *dt* seconds.

        Parameters
        ----------
        dt : float
            The sample time.
        raw : mapping of str to array or float
            One entry per raw signal of the set (a float: a constant signal).
        startup : bool
            Add the filters' start-up term (:attr:`ExpressionSet.startup`); the C
            backend always does.
        alarms : bool
            Compute the alarm flags (the C backend computes them anyway).
        out : mapping of str to ndarray, optional
            Preallocated C-contiguous arrays of the samples' length to write into, by
            output name (float64) and alarm name (bool); the others are allocated
            (reusing arrays saves the page faults of fresh memory).

        Returns
        -------
        (dict of str to ndarray, dict of str to ndarray of bool)
            The outputs by name, the alarm flags by alarm name.

        Raises
        ------
        DataError
            A missing signal, arrays of unequal length, a non-finite sample (naming the
            signal and the sample), or a bad ``dt``.
        """
        a = dt / self.filt.tau
        if not (0.0 < a <= 700.0):
            raise DataError(f"{self.exprset.name}: dt/tau must be in (0, 700], got {a}")
        # a non-finite sample stays in the filter's state: both paths check it at the end
        ys = self._inputs(raw, check=False)
        n = ys[0].shape[0]
        es = self.exprset
        outs = {o: _dest(out, o, n, np.float64) for o in es.names}
        flags = {a: _dest(out, a, n, np.bool_) for a in es.alarms}
        if self.backend == "c":
            return self._run_c(dt, ys, outs, flags)
        return self._run_numpy(dt, ys, startup, outs, flags if alarms else {})

    # -- inputs ------------------------------------------------------------------------
    def _inputs(
        self, raw: Mapping[str, np.ndarray | float], check: bool = True
    ) -> list[np.ndarray]:
        arrays: list[np.ndarray | float] = []
        n = None
        for s in self.exprset.signals:
            if s not in raw:
                raise DataError(f"signal {s!r} is missing from the raw samples")
            y = np.asarray(raw[s], dtype=np.float64)
            if y.ndim == 0:
                arrays.append(float(y))
                continue
            if y.ndim != 1 or (n is not None and y.shape[0] != n):
                raise DataError(f"signal {s!r} has shape {y.shape}, expected ({n},)")
            n = y.shape[0]
            arrays.append(np.ascontiguousarray(y))
        if n is None or n == 0:
            raise DataError(f"{self.exprset.name}: the raw samples hold no array of samples")
        ys = [y if isinstance(y, np.ndarray) else np.full(n, y) for y in arrays]
        if check:
            self._check_finite(ys)
        return ys

    def _check_finite(self, ys: list[np.ndarray]) -> None:
        """Raise :class:`DataError` at the first non-finite sample, naming its signal."""
        bad = [(int(np.flatnonzero(~np.isfinite(y))[0]), j) for j, y in enumerate(ys)
               if not math.isfinite(float(np.sum(y))) and not np.isfinite(y).all()]
        if bad:
            k, j = min(bad)
            s = list(self.exprset.signals)[j]
            raise DataError(f"signal {s!r} is not finite ({ys[j][k]}) at sample {k}")

    # -- numpy -------------------------------------------------------------------------
    def _run_numpy(
        self, dt: float, ys: list[np.ndarray], startup: bool, out: dict, flags: dict
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        es = self.exprset
        ev = es.compile(threads=self.threads)
        phi, terms = self._startup_terms(dt, ys, ev) if startup and es.startup else (None, {})
        end: list[np.ndarray] = []
        for lo, hi, feed in self._filtered(dt, ys, end):
            chunk = {o: v[lo:hi] for o, v in out.items()}
            ev(feed, check=False, out=chunk)
            if phi is not None and lo < phi.shape[0]:  # the start-up term, while phi > 0
                e = min(hi, phi.shape[0])
                for bound, term in terms.items():
                    out[bound][lo:e] += term * phi[lo:e]
            for name, dest in flags.items():  # the alarm rule while the chunk is in cache
                r, lo_, hi_ = es.alarms[name]
                _alarm_rule(chunk[r], chunk[lo_], chunk[hi_], es.alarm_rtol, dest[lo:hi])
        # a non-finite sample stays in the filter's state; unfiltered signals are summed
        direct = [y for y, s in zip(ys, es.signals, strict=True) if s in es.unfiltered]
        if not all(math.isfinite(float(np.sum(v))) for v in end + direct):
            self._check_finite(ys)
        return out, flags

    def filtered(self, dt: float, raw: Mapping[str, np.ndarray | float]) -> dict[str, np.ndarray]:
        """The filtered signal symbols by name (what the expressions are evaluated on).

        Examples
        --------
        >>> import numpy as np, sympy as sp
        >>> x, dx = sp.symbols("x dx")
        >>> ev = compile_raw(ExpressionSet("d", {"r": dx}, {"x": [x, dx]}))
        >>> round(float(ev.filtered(1e-3, {"x": 3e-3 * np.arange(500.0)})["dx"][-1]), 9)
        3.0
        """
        ys = self._inputs(raw)
        n = ys[0].shape[0]
        full = {s.name: np.empty(n) for s in self.exprset.symbols}
        for lo, hi, feed in self._filtered(dt, ys):
            for k, v in feed.items():
                full[k][lo:hi] = v
        return full

    def _filtered(self, dt: float, ys: list[np.ndarray], end: list | None = None):
        """``(lo, hi, filtered symbols of samples lo:hi)`` by chunks, all signals at once.

        The first sample is the filters' rest (the sample itself, derivatives zero); then
        chunks of :data:`_BLOCK` samples, each cut into rows of :data:`_ROW` samples: the
        rows of every signal stacked in one array with the sample before each row and the
        state at its start (:func:`~codegen.filters.svf_block_matrices`), so that one matrix
        product per derivative order filters every signal of the chunk; only the states at
        the rows' starts run as a recursion (one :func:`scipy.signal.lfilter` per state on
        a chunk ``_ROW`` times shorter), carried from chunk to chunk.  The values of
        :meth:`StateVariableFilter.derivatives` to rounding (1e-15 relative: sums of
        ``_ROW + 1 + n`` terms instead of a recursion).  The arrays yielded are reused by
        the next chunk; the last states go into *end* (a non-finite sample stays in them).
        """
        from scipy.signal import lfilter  # lazy: scipy.signal costs ~0.7 s to import

        N, L = self.filt.order, _ROW
        es = self.exprset
        # the signals taken as they are (ExpressionSet.unfiltered) pass by the filter
        direct = {es.signals[u][0].name: ys[list(es.signals).index(u)] for u in es.unfiltered}
        kept = sorted(
            ((y, syms) for y, (s, syms) in zip(ys, es.signals.items(), strict=True)
             if s not in es.unfiltered),
            key=lambda p: -len(p[1]),
        )  # most orders first: order k is wanted by a prefix of the rows
        n = (kept or [(next(iter(direct.values())), ())])[0][0].shape[0]
        rows = len(kept)
        first = {sym.name: np.full(1, y[0] if k == 0 else 0.0)
                 for y, syms in kept for k, sym in enumerate(syms)}
        yield 0, 1, first | {k: v[:1] for k, v in direct.items()}
        if n == 1 or not rows:
            if n > 1:
                yield 1, n, {k: v[1:] for k, v in direct.items()}
            return
        K = len(kept[0][1])
        W, E, M = svf_block_matrices(self.filt, dt, L, K)
        wanted = [sum(len(syms) > k for _, syms in kept) for k in range(K)]
        B = min(max(1, _BLOCK // L) * L, -(-(n - 1) // L) * L)  # whole rows per chunk
        nb_max = B // L
        Y = np.empty((rows, nb_max, L + 1 + N))  # sample before, L samples, start state
        Z = [np.empty((wanted[k], nb_max, L)) for k in range(K)]
        G = np.empty((rows, nb_max, N))
        X0 = np.empty((rows, nb_max + 1, N))
        X0[:, 0] = np.array([y[0] for y, _ in kept])[:, None]
        prev = X0[:, 0, 0].copy()
        p = M[0, 0]
        for lo in range(1, n, B):
            hi = min(lo + B, n)
            m = hi - lo
            nb, full = -(-m // L), m // L
            Yc = Y[:, :nb]
            for r, (y, _) in enumerate(kept):
                Yc[r, :full, 1 : L + 1] = y[lo : lo + full * L].reshape(full, L)
                if full < nb:  # the last row of the record: padded with its last sample
                    Yc[r, full, 1 : 1 + m - full * L] = y[lo + full * L : hi]
                    Yc[r, full, 1 + m - full * L : L + 1] = y[hi - 1]
            Yc[:, 0, 0] = prev
            Yc[:, 1:, 0] = Yc[:, :-1, L]
            Gc = G[:, :nb]
            _products(Yc[:, :, : L + 1], E, Gc)
            for i in range(N):  # the state at each row's start: X0[b+1] = M X0[b] + G[b]
                f = Gc[:, :, i].copy()
                for l_ in range(i):
                    f += M[i, l_] * X0[:, :nb, l_]
                X0[:, 1 : nb + 1, i] = lfilter([1.0], [1.0, -p], f, axis=1,
                                               zi=p * X0[:, :1, i])[0]
            Yc[:, :, L + 1 :] = X0[:, :nb]
            feed = {k: v[lo:hi] for k, v in direct.items()}
            for k in range(K):
                Zk = Z[k][:, :nb]
                _products(Yc[: wanted[k]], W[k], Zk)
                for r in range(wanted[k]):
                    feed[kept[r][1][k].name] = Zk[r].reshape(-1)[:m]
            yield lo, hi, feed
            prev = Yc[:, nb - 1, L].copy()
            X0[:, 0] = X0[:, nb]
        if end is not None:
            end.append(X0[:, 0].copy())

    def _startup_terms(
        self, dt: float, ys: list[np.ndarray], ev: Any
    ) -> tuple[np.ndarray, dict[str, float]]:
        """``phi`` and ``{bound: side (|r_static| + a_static)}``: the start-up term is their
        product (see :attr:`ExpressionSet.startup`); *ev* the compiled evaluator."""
        es = self.exprset
        first = {}
        for y, syms in zip(ys, es.signals.values(), strict=True):
            first[syms[0].name] = float(y[0])
            for s in syms[1:]:
                first[s.name] = 0.0
        static = ev(first)
        terms = {bound: side * (abs(float(static[r])) + float(static[a]))
                 for bound, (r, a, side) in es.startup.items()}
        return self._decay(dt, ys[0].shape[0]), terms

    def _decay(self, dt: float, n: int) -> np.ndarray:
        """``phi = 1 - F[step]`` (step 0 at the first sample, 1 after) until it underflows.

        By linearity and the filter's unit DC gain, ``1 - F[step] = F[1 - step]``: the
        chain started at steady state on 1 with the input 0 from the second sample on, so
        phi decays to zero without the rounding of ``1 - F`` near 1; it is computed over
        as many samples as it takes to fall below 1e-300 (zero beyond, in double).
        """
        a = dt / self.filt.tau
        N = self.filt.order
        # exp(-k a) (k a)^(N-1) < 1e-300 well before k a = 2 (700 + 50 N)
        m = min(n, math.ceil(2 * (700.0 + 50.0 * N) / a) + 2)
        if m == 1:
            return np.ones(1)
        impulse = np.zeros(m)
        impulse[0] = 1.0
        phi = self.filt._states(dt, impulse)[N - 1]
        big = np.flatnonzero(np.abs(phi) >= _PHI_FLOOR)
        return phi[: int(big[-1]) + 1]

    # -- C -----------------------------------------------------------------------------
    def _run_c(
        self, dt: float, ys: list[np.ndarray], out: dict, flags: dict
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        es = self.exprset
        if self._kernel is None:
            self._kernel = _build_kernel(es, self.filt)
        n = ys[0].shape[0]
        rc = self._kernel(
            n, *[y.ctypes.data for y in ys], dt,
            *[out[o].ctypes.data for o in es.names], *[flags[a].ctypes.data for a in es.alarms],
        )
        if rc == -2:  # a state is not finite: find the sample (an overflow of finite ones
            self._check_finite(ys)  # passes: the outputs are what the recursion gives)
        elif rc != 0:  # dt was checked: nothing else is left
            raise DataError(f"{es.name}: the generated C returned {rc} (dt = {dt!r})")
        return out, flags


def _build_kernel(es: ExpressionSet, filt: StateVariableFilter):
    """The fused kernel ``<name>_fused(n, raw..., dt, out..., alarm...)`` of
    :func:`codegen.c.generate_fused_c`, built and loaded."""
    # fused multiply-adds: the filter's recursion is a chain of them
    return build_c(
        generate_fused_c(es, filt), f"{es.name}_fused", len(es.signals), 1,
        len(es.names) + len(es.alarms), ("-ffp-contract=fast",),
    )


def _build_run_kernel(es: ExpressionSet, filt: StateVariableFilter):
    """The previous C path, kept as a reference for the tests and the benchmark: the
    generated state machine plus ``<name>_raw_kernel(n, raw..., dt, out..., alarm...)``."""
    files = generate_c(es, filt)
    name = es.name
    raws = [f"raw_{s}" for s in es.signals]
    flags = [f"alarm_{a}" for a in es.alarms]
    args = ", ".join(
        ["size_t n_", *[f"const double *{r}" for r in raws], "double dt"]
        + [f"double *{o}" for o in es.names] + [f"unsigned char *{f}" for f in flags]
    )
    wrapper = [
        f"int {name}_raw_kernel({args})",
        "{",
        f"    {name}_state s_;",
        f"    const double u_[{name.upper()}_N_RAW] = {{{', '.join(f'{r}[0]' for r in raws)}}};",
        f"    const int rc_ = {name}_init(&s_, dt, u_);",
        "    if (rc_ != 0) return rc_;",
        f"    return {name}_run(&s_, n_, {', '.join(raws + list(es.names) + flags)});",
        "}",
        "",
    ]
    source = files[f"{name}.c"].replace(f'#include "{name}.h"', files[f"{name}.h"])
    source += "\n" + "\n".join(wrapper)
    # fused multiply-adds: the filter's recursion is a chain of them (1.3x faster here)
    return build_c(
        source, f"{name}_raw_kernel", len(raws), 1, len(es.names) + len(flags),
        ("-ffp-contract=fast",),
    )


def compile_raw(
    exprset: ExpressionSet,
    estimator: StateVariableFilter | None = None,
    *,
    backend: str = "numpy",
    threads: int = 1,
) -> RawEvaluator:
    """The :class:`RawEvaluator` of *exprset* with the filter *estimator* (cached on the set).

    Parameters
    ----------
    exprset : ExpressionSet
        The expressions, their start-up term and alarms.
    estimator : StateVariableFilter, optional
        Default ``StateVariableFilter(order=max(2, exprset.max_order + 1))``.
    backend : {"numpy", "c"}
        See the module docstring; ``"c"`` needs gcc.
    threads : int
        Threads of the numpy evaluator of the expressions; its chunks (2^15 samples) are
        below what it splits over threads (:data:`codegen.threads.MIN_CHUNKS_PER_THREAD`
        chunks of :data:`codegen.numpy_backend.PARALLEL_CHUNK`), so the path runs on one
        thread whatever this says: never slower than one.

    Returns
    -------
    RawEvaluator

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> compile_raw(ExpressionSet("g", {"y": x}, {"x": [x]})).backend
    'numpy'
    """
    if backend not in RAW_BACKENDS:
        raise ExpressionError(f"unknown raw backend {backend!r}; choose one of {RAW_BACKENDS}")
    filt = estimator or StateVariableFilter(order=max(2, exprset.max_order + 1))
    if not isinstance(filt, StateVariableFilter) or filt.order <= exprset.max_order:
        raise ExpressionError(
            f"{exprset.name!r}: the raw path needs a StateVariableFilter of order > "
            f"{exprset.max_order}, not {filt!r}"
        )
    cache: dict[Any, RawEvaluator] = exprset._cache  # type: ignore[attr-defined]
    key = ("raw", backend, filt, threads)
    if key not in cache:
        cache[key] = RawEvaluator(exprset, filt, backend, threads)
    return cache[key]
