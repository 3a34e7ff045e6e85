"""The numpy-only runtime a generated standalone Python module carries, as real code.

:func:`codegen.python.generate_python` copies the source of these functions
(:func:`runtime_source`) into every module it writes, so the generated module needs only
numpy and never imports ``codegen``; :func:`codegen.filters.svf_coefficients` computes the
filter's discretisation with the same function (:func:`lag_chain_coefficients`), so the
series is written once.

``_coefficients(order, a)``
    The exact first-order-hold discretisation ``(Ad, b0, b1)`` of ``order`` lags.
``_recursion(f, p, y0)``
    ``y[k] = p y[k-1] + f[k]`` by blocks of 64 samples (matrix products), no loop per sample.
``_states(Ad, b0, b1, y)``
    The states of the lag chain at every sample, at steady state on ``y[0]``.
``_raw(name, y)``
    A raw signal as a finite 1-D float array, or a ``ValueError`` naming it.

Their names are those of the generated module (private there); this module's public API
is :func:`runtime_source` and :func:`lag_chain_coefficients`.

Examples
--------
>>> Ad, b0, b1 = lag_chain_coefficients(2, 0.5)
>>> float(Ad[0, 0] + b0[0] + b1[0])  # unit DC gain of the first lag
1.0
"""

from __future__ import annotations

import inspect
import math

import numpy

__all__ = ["lag_chain_coefficients", "runtime_source"]


def _coefficients(order, a):
    """Exact first-order-hold discretisation of the chain of lags (positive series)."""
    e = math.exp(-a)
    c = [e]
    for d in range(1, order):
        c.append(c[-1] * a / d)
    Ad = numpy.zeros((order, order))
    for i in range(order):
        for j in range(i + 1):
            Ad[i, j] = c[i - j]
    b0 = numpy.zeros(order)
    b1 = numpy.zeros(order)
    for i in range(order):
        term = e
        for m in range(1, i + 2):
            term *= a / m
        m = i + 1
        s0 = s1 = 0.0
        while True:
            s0 += term * (i + 1.0) / (m + 1.0)
            s1 += term * (m - i) / (m + 1.0)
            if (m > a and term < 1e-17 * (s0 + s1)) or m > 100000:
                break
            m += 1
            term *= a / m
        b0[i] = s0
        b1[i] = s1
    return Ad, b0, b1


def _recursion(f, p, y0, block=64):
    """y[k] = p y[k-1] + f[k] with y[-1] = y0, without a Python loop per sample."""
    n = f.shape[0]
    if n <= block:
        y = numpy.empty(n)
        prev = y0
        for k in range(n):
            prev = p * prev + f[k]
            y[k] = prev
        return y
    nb = -(-n // block)
    padded = numpy.zeros(nb * block)
    padded[:n] = f
    lag = numpy.subtract.outer(numpy.arange(block), numpy.arange(block))
    powers = p ** numpy.arange(block + 1, dtype=float)
    T = numpy.where(lag >= 0, powers[numpy.clip(lag, 0, block)], 0.0)
    local = padded.reshape(nb, block) @ T.T  # each block from a zero start
    ends = _recursion(local[:, -1], powers[block], y0, block)  # the carries
    starts = numpy.concatenate(([y0], ends[:-1]))
    return (local + starts[:, None] * powers[1:][None, :]).ravel()[:n]


def _states(Ad, b0, b1, y):
    """States of the lag chain at every sample, at steady state on y[0]."""
    order = b0.shape[0]
    p = Ad[0, 0]
    x = numpy.empty((order, y.shape[0]))
    for j in range(order):
        x[j, 0] = y[0]
        if y.shape[0] > 1:
            f = b0[j] * y[:-1] + b1[j] * y[1:]
            for m in range(j):
                f += Ad[j, m] * x[m, :-1]
            x[j, 1:] = _recursion(f, p, y[0])
    return x


def _raw(name, y):
    y = numpy.asarray(y, dtype=float)
    if y.ndim != 1 or y.shape[0] < 1:
        raise ValueError(f"raw signal {name!r} must be a non-empty 1-D array")
    bad = ~numpy.isfinite(y)
    if bad.any():
        first = int(numpy.flatnonzero(bad)[0])
        raise ValueError(f"raw signal {name!r} is not finite at sample {first}")
    return y


def lag_chain_coefficients(
    order: int, a: float
) -> tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray]:
    """``(Ad, b0, b1)`` of ``order`` lags ``1/(tau s + 1)`` for ``a = dt/tau > 0``.

    The function the generated module runs as ``_coefficients``; no check of *a*
    (:func:`codegen.filters.svf_coefficients` checks it, and documents the series).

    Parameters
    ----------
    order : int
        Number of lags.
    a : float
        ``dt / tau``.

    Returns
    -------
    (Ad, b0, b1) : ndarrays of shapes (order, order), (order,), (order,)

    Examples
    --------
    >>> lag_chain_coefficients(1, 1.0)[0]
    array([[0.36787944]])
    """
    return _coefficients(order, a)


def runtime_source() -> str:
    """The text of the runtime functions as a generated module holds them.

    Two blank lines before each function, the functions in the order above.

    Returns
    -------
    str

    Examples
    --------
    >>> runtime_source().splitlines()[2]
    'def _coefficients(order, a):'
    """
    functions = (_coefficients, _recursion, _states, _raw)
    return "\n\n" + "\n\n".join(inspect.getsource(f) for f in functions)
