"""The raw-sample path: derivative filter, expressions, start-up term and alarms in one call.

:func:`compile_raw` turns an :class:`~codegen.expressions.ExpressionSet` and its
:class:`~codegen.filters.StateVariableFilter` into a :class:`RawEvaluator`, which takes
uniform raw samples and returns every output (with the filters' start-up term of
:attr:`ExpressionSet.startup`) and the alarm flags of :attr:`ExpressionSet.alarms`:

``backend="numpy"``
    The filters of all signals at once, by blocks of samples that stay in cache: each lag
    of the chain is one :func:`scipy.signal.lfilter` call on a 2-D block (one row per
    signal), the state carried from block to block, so the filtered signals are those of
    :meth:`StateVariableFilter.derivatives` bit for bit; then the compiled evaluator on
    the block, into the output arrays; the start-up term over the samples where it is
    not yet below 1e-300, and the alarm rule by blocks.
``backend="c"``
    The generated C state machine (:mod:`codegen.c`, ``<name>_init`` and ``<name>_run``)
    built with ``-O3 -march=native``: filter, expressions, start-up term and alarm flags
    fused in one pass over the samples, no intermediate array.

Both agree with :func:`codegen.filters.evaluate_filtered` plus the start-up term to
rounding (tests: 1e-12 relative).  The filter is a recursion, so one call runs on one
thread.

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
from codegen.filters import StateVariableFilter, svf_output_weights

__all__ = ["RAW_BACKENDS", "RawEvaluator", "compile_raw"]

#: The backends of :func:`compile_raw`.
RAW_BACKENDS = ("numpy", "c")

# Samples per block of the numpy filter: a block of every signal and state stays in L2.
_BLOCK = 16384

# The start-up decay phi is computed until it is below this (then it is zero in double).
_PHI_FLOOR = 1e-300


def _outputs(wanted, dest: dict[str, np.ndarray], x: np.ndarray) -> dict[str, np.ndarray]:
    """The filter's outputs ``tau^-k sum_j w_j x_j`` into *dest* (x: rows, N, samples).

    The sums in the order of :meth:`StateVariableFilter.derivatives` (from 0, weight by
    weight), so that the values are the same.
    """
    for s, k, name, w, scale in wanted:
        d = dest[name]
        terms = [j for j in range(w.shape[0]) if w[j] != 0.0]
        if len(terms) == 1 and w[terms[0]] == 1.0 and not k:
            d[:] = x[s, terms[0]]  # 0 + 1.0 x: x itself
            continue
        d[:] = 0.0
        for j in terms:
            d += w[j] * x[s, j]
        if k:
            d *= scale
    return dest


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
        # the C kernel finds a non-finite sample itself (it stays in the filter's state)
        ys = self._inputs(raw, check=self.backend != "c")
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
        for lo, hi, feed in self._filtered(dt, ys):
            ev(feed, check=False, out={o: v[lo:hi] for o, v in out.items()})
        if startup and es.startup:
            self._add_startup(dt, ys, out)
        for name, dest in flags.items():
            r, lo_, hi_ = es.alarms[name]
            _alarm_rule(out[r], out[lo_], out[hi_], es.alarm_rtol, dest)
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

    def _filtered(self, dt: float, ys: list[np.ndarray]):
        """``(lo, hi, filtered symbols of samples lo:hi)`` by blocks, all signals at once.

        Each lag of the chain is one :func:`scipy.signal.lfilter` call on the block of
        every signal (one row each), its state carried from block to block: the values of
        :meth:`StateVariableFilter.derivatives`, bit for bit.  (One transfer function of
        order n per output would need fewer calls, but its repeated pole in direct form
        loses digits: 6e-12 relative at n = 3, tau = 50 dt.)  The arrays yielded are
        reused by the next block.
        """
        from scipy.signal import lfilter  # lazy: scipy.signal costs ~0.7 s to import

        Ad, b0, b1 = self.filt.coefficients(dt)
        N, p = self.filt.order, Ad[0, 0]
        es = self.exprset
        # the signals taken as they are (ExpressionSet.unfiltered) pass by the filter
        direct = {es.signals[u][0].name: ys[list(es.signals).index(u)] for u in es.unfiltered}
        kept = [(y, syms) for y, (s, syms) in zip(ys, es.signals.items(), strict=True)
                if s not in es.unfiltered]
        ys = [y for y, _ in kept]
        n, rows = (ys or [next(iter(direct.values()))])[0].shape[0], len(ys)
        wanted = [
            (s, k, sym.name, svf_output_weights(N, k), 1.0 / self.filt.tau**k)
            for s, (_, syms) in enumerate(kept)
            for k, sym in enumerate(syms)
        ]
        if not rows:
            yield 0, n, dict(direct)
            return
        B = min(_BLOCK, max(n - 1, 1))
        buf = {name: np.empty(B) for _, _, name, _, _ in wanted}
        x_last = np.repeat(np.array([y[0] for y in ys])[:, None], N, axis=1)  # (rows, N)
        first = _outputs(wanted, {k: v[:1] for k, v in buf.items()}, x_last[:, :, None])
        yield 0, 1, first | {k: v[:1] for k, v in direct.items()}
        U = np.empty((rows, B + 1))
        X = np.empty((N, rows, B + 1))  # column 0: the previous sample
        F, T = np.empty((rows, B)), np.empty((rows, B))
        U[:, 0] = x_last[:, 0]
        for lo in range(1, n, B):
            hi = min(lo + B, n)
            m = hi - lo
            for r, y in enumerate(ys):
                U[r, 1 : m + 1] = y[lo:hi]
            f, tmp = F[:, :m], T[:, :m]
            for j in range(N):
                X[j, :, 0] = x_last[:, j]
                np.multiply(U[:, :m], b0[j], out=f)
                np.multiply(U[:, 1 : m + 1], b1[j], out=tmp)
                f += tmp
                for l_ in range(j):
                    np.multiply(X[l_, :, :m], Ad[j, l_], out=tmp)
                    f += tmp
                X[j, :, 1 : m + 1] = lfilter([1.0], [1.0, -p], f, axis=1, zi=p * X[j, :, :1])[0]
            x = X[:, :, 1 : m + 1].transpose(1, 0, 2)
            feed = _outputs(wanted, {k: v[:m] for k, v in buf.items()}, x)
            yield lo, hi, feed | {k: v[lo:hi] for k, v in direct.items()}
            x_last = X[:, :, m].T.copy()
            U[:, 0] = U[:, m]

    def _add_startup(self, dt: float, ys: list[np.ndarray], out: dict[str, np.ndarray]) -> None:
        """Widen by ``(|r_static| + a_static) phi``, ``phi = 1 - F[step]`` (see startup)."""
        es = self.exprset
        first = {}
        for y, syms in zip(ys, es.signals.values(), strict=True):
            first[syms[0].name] = float(y[0])
            for s in syms[1:]:
                first[s.name] = 0.0
        static = es.compile(threads=self.threads)(first)  # the compile _run_numpy made
        phi = self._decay(dt, ys[0].shape[0])
        m = phi.shape[0]
        for bound, (r, a, side) in es.startup.items():
            term = abs(float(static[r])) + float(static[a])
            out[bound][:m] += side * term * phi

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
        phi = self.filt.states(np.arange(m) * dt, impulse, name="step")[N - 1]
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
        Threads of the numpy evaluator of the expressions (the filter runs on one).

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
