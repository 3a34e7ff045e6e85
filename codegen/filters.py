"""Derivatives of measured signals, and derivative-free evaluation of expression sets.

Residuals contain derivatives of measured signals (``r = U - La di/dt - Ra i - K w``);
differences of noisy samples amplify the noise by ``1/dt``.  Three estimators share one
interface, :class:`DerivativeEstimator`:

:class:`StateVariableFilter` (the default, causal, online)
    Every signal passes through the same low-pass ``F(s) = 1/(tau s + 1)^n``, realised as a
    chain of ``n`` first-order lags whose states also give ``s^k F(s) y`` for ``k < n``,
    discretised exactly (matrix exponential, first-order hold) and initialised at steady
    state on the first sample.  For an ARR that is linear time-invariant in its signals the
    filtered residual is the filtered true residual, and the noise bounds are multiplied by
    ``||h_{s^k F}||_1`` (:meth:`StateVariableFilter.noise_gain`).
:class:`SavitzkyGolay` (offline)
    Local polynomial least squares on a centred window (:func:`scipy.signal.savgol_filter`).
:class:`FiniteDifference` (raw)
    :func:`numpy.gradient`, repeated for higher orders; valid only for noise-free data.

:func:`evaluate_filtered` evaluates an :class:`~codegen.expressions.ExpressionSet` on the
estimator's outputs, each symbol of order ``k`` replaced by the ``k``-th output of the
estimator on its raw signal.  See ``docs/codegen.md`` for the method.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0.0, 1.0, 1e-3)
>>> y0, y1 = StateVariableFilter(tau=0.01).derivatives(t, 3.0 * t, 1)
>>> round(float(y1[-1]), 9)     # the slope, after the transient
3.0
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from codegen.errors import DataError, ExpressionError
from codegen.expressions import ExpressionSet
from codegen.pyruntime import lag_chain_coefficients

__all__ = [
    "DEFAULT_TAU",
    "UNIFORM_RTOL",
    "DerivativeEstimator",
    "FiniteDifference",
    "SavitzkyGolay",
    "StateVariableFilter",
    "check_time",
    "evaluate_filtered",
    "filtered_signals",
    "svf_block_matrices",
    "svf_coefficients",
    "svf_output_weights",
]

#: Default time constant of :class:`StateVariableFilter`, in seconds.  With ``n = 2`` it
#: delays a fault by about ``n tau = 20 ms`` and multiplies a first-derivative noise bound
#: by ``2/(e tau) = 74 /s`` (against ``2/dt = 2000 /s`` for differences at 1 kHz).
DEFAULT_TAU = 0.01

#: Relative tolerance on the spread of the sampling interval for "uniform" time stamps.
UNIFORM_RTOL = 1e-6

# A step a = dt/tau above this underflows exp(-a); such a filter would not filter anyway.
_MAX_STEP_RATIO = 700.0


def check_time(t: np.ndarray) -> float:
    """Check that *t* is finite, strictly increasing and uniform; return the sample time.

    Parameters
    ----------
    t : array_like
        Time stamps, at least two.

    Returns
    -------
    float
        ``(t[-1] - t[0]) / (len(t) - 1)``.

    Raises
    ------
    DataError
        Naming the first bad sample: non-finite, not increasing, or an interval differing
        from the first by more than :data:`UNIFORM_RTOL` relative.

    Examples
    --------
    >>> check_time(np.array([0.0, 0.5, 1.0]))
    0.5
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise DataError(f"time stamps must be a 1-D array of at least 2 samples, got {t.shape}")
    bad = ~np.isfinite(t)
    if bad.any():
        raise DataError(f"time stamp is not finite at sample {int(np.flatnonzero(bad)[0])}")
    d = np.diff(t)
    nonpos = d <= 0
    if nonpos.any():
        k = int(np.flatnonzero(nonpos)[0]) + 1
        raise DataError(
            f"time stamps are not strictly increasing at sample {k} (t = {float(t[k])!r})"
        )
    dt = float((t[-1] - t[0]) / (t.shape[0] - 1))
    off = np.abs(d - d[0]) > UNIFORM_RTOL * d[0]
    if off.any():
        k = int(np.flatnonzero(off)[0]) + 1
        raise DataError(
            f"time stamps are not uniform at sample {k}: interval {float(d[k - 1])!r} "
            f"against the first interval {float(d[0])!r} (relative tolerance {UNIFORM_RTOL})"
        )
    return dt


def _check_signal(y: np.ndarray, n: int, name: str) -> np.ndarray:
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 1 or y.shape[0] != n:
        raise DataError(f"signal {name!r} has shape {y.shape}, expected ({n},) like the time")
    if not math.isfinite(float(np.sum(y))):
        bad = ~np.isfinite(y)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DataError(f"signal {name!r} is not finite ({y[k]}) at sample {k}")
    return y


@runtime_checkable
class DerivativeEstimator(Protocol):
    """What :func:`evaluate_filtered` needs from a derivative estimator.

    ``derivatives(t, y, max_order, name=...)`` returns ``[y_0, y_1, ..., y_max_order]``
    (order 0 first, each the length of *t*); ``noise_gain(order, dt)`` returns the factor
    ``g`` such that a sample error bounded by ``z`` gives an error of the order-``k`` output
    bounded by ``g z``.

    Examples
    --------
    >>> isinstance(StateVariableFilter(), DerivativeEstimator)
    True
    """

    def derivatives(
        self, t: np.ndarray, y: np.ndarray, max_order: int, *, name: str = "y"
    ) -> list[np.ndarray]:
        """Estimates of ``y`` and its derivatives up to *max_order*."""
        ...

    def noise_gain(self, order: int, dt: float | None = None) -> float:
        """The bound on the order-*order* output per unit bound of sample noise."""
        ...


# --------------------------------------------------------------------------------------
# State-variable filter
# --------------------------------------------------------------------------------------


def svf_coefficients(order: int, a: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact first-order-hold discretisation of the chain of ``order`` lags ``1/(tau s+1)``.

    With states ``x_j = y / (tau s + 1)^(j+1)``, ``j = 0..order-1``, and ``a = dt/tau``::

        x[k+1] = Ad x[k] + b0 y[k] + b1 y[k+1]
        Ad[i, j] = exp(-a) a^(i-j) / (i-j)!                     (i >= j)
        b0[i]    = exp(-a) sum_{m>i} a^m/m! (i+1)/(m+1)
        b1[i]    = exp(-a) sum_{m>i} a^m/m! (m-i)/(m+1)

    (``y`` linear between samples).  The series have positive terms only, so no digits are
    lost to cancellation when ``a`` is small; the generated C, Octave and Python code
    computes them the same way (the Python with this very function,
    :func:`codegen.pyruntime.lag_chain_coefficients`).

    Parameters
    ----------
    order : int
        Number of lags ``n``.
    a : float
        ``dt / tau``, positive.

    Returns
    -------
    (Ad, b0, b1) : ndarrays of shapes (n, n), (n,), (n,)

    Examples
    --------
    >>> Ad, b0, b1 = svf_coefficients(1, 0.1)
    >>> bool(np.isclose(Ad[0, 0] + b0[0] + b1[0], 1.0))   # unit DC gain
    True
    """
    if not (0.0 < a <= _MAX_STEP_RATIO):
        raise ExpressionError(f"dt/tau must be in (0, {_MAX_STEP_RATIO}], got {a}")
    return lag_chain_coefficients(order, a)


def svf_output_weights(order: int, k: int) -> np.ndarray:
    """Integer weights ``w`` with ``s^k F y = tau^-k sum_j w[j] x_j`` for ``F = 1/(tau s+1)^n``.

    From ``s = ((tau s + 1) - 1)/tau``: ``s^k F = tau^-k sum_{j<=k} C(k,j) (-1)^(k-j)
    (tau s+1)^(j-n)``, i.e. state ``x_{n-1-j}`` with weight ``C(k,j) (-1)^(k-j)``.

    Parameters
    ----------
    order : int
        ``n``.
    k : int
        Derivative order, ``0 <= k < n``.

    Returns
    -------
    ndarray of float, shape (n,)

    Examples
    --------
    >>> svf_output_weights(2, 1)
    array([ 1., -1.])
    """
    if not 0 <= k < order:
        raise ExpressionError(f"derivative order {k} needs a filter of order > {k}, not {order}")
    w = np.zeros(order)
    for j in range(k + 1):
        w[order - 1 - j] = math.comb(k, j) * (-1) ** (k - j)
    return w


@functools.lru_cache(maxsize=32)
def svf_block_matrices(
    filt: StateVariableFilter, dt: float, rows: int, orders: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filter's recursion over *rows* samples at once, as matrices: ``(W, E, M)``.

    For a row of samples ``y[s0], ..., y[s0 + L]`` (``L = rows``; ``y[s0]`` the sample
    before the row) and the state ``x[s0]``, the exact recursion of
    :func:`svf_coefficients` gives, with ``v = [y[s0], ..., y[s0 + L], x[s0]]``::

        output k at s0 + i  =  (v @ W[k])[i - 1]      i = 1..L, k < orders
        x[s0 + L]           =  y[s0:s0+L+1] @ E  +  M @ x[s0]

    so that rows of samples stacked in a matrix are filtered by one matrix product per
    order, and only the state at the start of every row (``M``, a recursion ``L`` times
    shorter) is left to run sample by sample.  The matrices are the recursion run on unit
    inputs and unit states (float64, cached).

    Parameters
    ----------
    filt : StateVariableFilter
        The filter (order ``n``, time constant ``tau``).
    dt : float
        The sample time.
    rows : int
        ``L``, the samples of a row.
    orders : int
        Outputs ``0..orders-1`` (``s^k F``, as :meth:`StateVariableFilter.derivatives`).

    Returns
    -------
    W : ndarray, shape (orders, L + 1 + n, L)
    E : ndarray, shape (L + 1, n)
    M : ndarray, shape (n, n)
        ``Ad^L``.

    Examples
    --------
    >>> W, E, M = svf_block_matrices(StateVariableFilter(1.0, 2), 0.1, 4, 1)
    >>> bool(np.allclose(W[0].sum(axis=0), 1.0))   # unit DC gain at every sample
    True
    """
    Ad, b0, b1 = filt.coefficients(dt)
    n, L = filt.order, rows
    c = np.array([svf_output_weights(n, k) / filt.tau**k for k in range(orders)])  # (K, n)
    # the states at samples 1..L of every unit input y_j (rows j), from zero state
    x = np.zeros((L + 1, n))
    resp = np.empty((L, L + 1, n))
    unit = np.eye(L + 1)
    for i in range(1, L + 1):
        x = x @ Ad.T + np.outer(unit[:, i - 1], b0) + np.outer(unit[:, i], b1)
        resp[i - 1] = x
    # the states at samples 1..L of every unit state, with zero input: Ad^i
    free = np.empty((L, n, n))
    p = np.eye(n)
    for i in range(L):
        p = Ad @ p
        free[i] = p
    W = np.empty((orders, L + 1 + n, L))
    W[:, : L + 1] = np.einsum("ijs,ks->kji", resp, c)
    W[:, L + 1 :] = np.einsum("isl,ks->kli", free, c)
    return W, resp[L - 1].copy(), free[L - 1].copy()


def _lag_chain_derivative_l1(order: int, k: int) -> float:
    """``tau^k ||h_{s^k F}||_1`` for ``F = 1/(tau s+1)^n``, exactly, via the sign changes.

    ``tau^(m+1) h^(m)(tau v) = exp(-v) q_m(v)`` with ``q_0 = v^(n-1)/(n-1)!`` and
    ``q_{m+1} = q_m' - q_m``; between consecutive zeros of ``q_k`` the integral of
    ``|h^(k)|`` is the change of ``h^(k-1)``.
    """
    P = np.polynomial.Polynomial
    q = [P([0.0] * (order - 1) + [1.0 / math.factorial(order - 1)])]
    for _ in range(k):
        q.append(q[-1].deriv() - q[-1])
    if k == 0:
        return 1.0
    zeros = np.asarray(q[k].roots(), dtype=complex)
    roots = sorted(float(r.real) for r in zeros if abs(r.imag) < 1e-9 and r.real > 1e-12)
    pts = [0.0, *roots]
    vals = [math.exp(-v) * float(q[k - 1](v)) for v in pts] + [0.0]
    return float(sum(abs(b - a) for a, b in itertools.pairwise(vals)))


@dataclass(frozen=True)
class StateVariableFilter:
    """Causal derivative estimator: ``s^k F(s)`` with ``F(s) = 1/(tau s + 1)^n``.

    Parameters
    ----------
    tau : float
        Time constant in seconds (default :data:`DEFAULT_TAU`).  Larger: less noise
        (``||h_{s^k F}||_1`` scales as ``tau^-k``) but a longer detection delay (``F``
        delays by ``n tau`` at low frequency) and less bandwidth (``1/tau`` rad/s).
    order : int
        ``n``, the number of lags; must exceed the highest derivative order (default 2,
        for ARRs with first derivatives).

    Examples
    --------
    >>> f = StateVariableFilter(tau=0.02, order=2)
    >>> round(f.noise_gain(1), 4)     # 2 / (e tau)
    36.7879
    """

    tau: float = DEFAULT_TAU
    order: int = 2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau) and self.tau > 0):
            raise ExpressionError(f"tau must be positive, got {self.tau}")
        if int(self.order) != self.order or self.order < 1:
            raise ExpressionError(f"filter order must be a positive integer, got {self.order}")

    @property
    def delay(self) -> float:
        """Low-frequency group delay ``n tau`` (s): the detection delay's order of magnitude.

        Examples
        --------
        >>> StateVariableFilter(tau=0.01, order=3).delay
        0.03
        """
        return self.order * self.tau

    def coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Ad, b0, b1)`` of :func:`svf_coefficients` for sample time *dt*.

        Examples
        --------
        >>> StateVariableFilter(tau=1.0, order=1).coefficients(1.0)[0]
        array([[0.36787944]])
        """
        return svf_coefficients(self.order, dt / self.tau)

    def states(self, t: np.ndarray, y: np.ndarray, *, name: str = "y") -> np.ndarray:
        """The filter states ``x_j = y/(tau s+1)^(j+1)`` at every sample, shape (n, len(t)).

        Started at steady state on ``y[0]`` (all states equal to ``y[0]``), so a signal
        constant from the start gives constant outputs and zero derivatives.  Runs as one
        first-order :func:`scipy.signal.lfilter` per state (``Ad`` is lower triangular).

        Examples
        --------
        >>> t = np.arange(4.0)
        >>> StateVariableFilter(tau=1.0).states(t, np.full(4, 2.0))
        array([[2., 2., 2., 2.],
               [2., 2., 2., 2.]])
        """
        return self._states(check_time(t), _check_signal(y, len(t), name))

    def _states(self, dt: float, y: np.ndarray) -> np.ndarray:
        """:meth:`states` of checked samples *y* taken every *dt* seconds."""
        from scipy.signal import lfilter  # lazy: scipy.signal costs ~0.7 s to import

        Ad, b0, b1 = self.coefficients(dt)
        p = Ad[0, 0]
        x = np.empty((self.order, y.shape[0]))
        for j in range(self.order):
            f = b0[j] * y[:-1] + b1[j] * y[1:]
            for m in range(j):
                f += Ad[j, m] * x[m, :-1]
            x[j, 0] = y[0]
            x[j, 1:] = lfilter([1.0], [1.0, -p], f, zi=[p * y[0]])[0]
        return x

    def derivatives(
        self, t: np.ndarray, y: np.ndarray, max_order: int, *, name: str = "y"
    ) -> list[np.ndarray]:
        """``[F y, s F y, ..., s^max_order F y]`` at the sample times.

        Parameters
        ----------
        t : array_like
            Uniform, strictly increasing time stamps.
        y : array_like
            Raw samples, same length.
        max_order : int
            Highest derivative wanted, below :attr:`order`.
        name : str
            Signal name for error messages.

        Returns
        -------
        list of ndarray

        Examples
        --------
        >>> t = np.arange(0.0, 2.0, 1e-3)
        >>> d = StateVariableFilter(tau=0.05, order=3).derivatives(t, t**2, 2)
        >>> round(float(d[2][-1]), 6)
        2.0
        """
        if max_order >= self.order:
            raise ExpressionError(
                f"a filter of order {self.order} gives derivatives up to {self.order - 1}, "
                f"not {max_order}: use StateVariableFilter(order={max_order + 1})"
            )
        return self._derivatives(check_time(t), _check_signal(y, len(t), name), max_order)

    def _derivatives(self, dt: float, y: np.ndarray, max_order: int) -> list[np.ndarray]:
        """:meth:`derivatives` of checked samples *y* taken every *dt* seconds."""
        x = self._states(dt, y)
        out = []
        for k in range(max_order + 1):
            w = svf_output_weights(self.order, k)
            acc = np.zeros(x.shape[1])
            for j in range(self.order):
                if w[j] != 0.0:
                    acc += w[j] * x[j]
            out.append(acc * (1.0 / self.tau**k) if k else acc)
        return out

    def noise_gain(self, order: int, dt: float | None = None) -> float:
        """``||h_{s^k F}||_1``, the impulse response's L1 norm, as the noise gain.

        With the first-order hold, the filter acts on the piecewise-linear interpolation of
        the samples, whose sup is the sup of the samples, so this continuous norm bounds
        the discrete outputs as well; *dt* is therefore not needed.

        Parameters
        ----------
        order : int
            Derivative order ``k < n``.
        dt : float, optional
            Ignored.

        Returns
        -------
        float
            ``1`` for ``k = 0``; ``2/(e tau)`` for ``k = 1``, ``n = 2``.

        Examples
        --------
        >>> StateVariableFilter(tau=0.5, order=2).noise_gain(0)
        1.0
        """
        svf_output_weights(self.order, order)  # validates the order
        return _lag_chain_derivative_l1(self.order, order) / self.tau**order


# --------------------------------------------------------------------------------------
# Offline and raw estimators
# --------------------------------------------------------------------------------------


def _operator_gain(apply: object, size: int) -> float:
    """Max row L1 norm of a linear operator on signals of length *size* (edges included)."""
    eye = np.eye(size)
    mat = np.column_stack([apply(eye[:, j]) for j in range(size)])  # type: ignore[operator]
    return float(np.max(np.sum(np.abs(mat), axis=1)))


@dataclass(frozen=True)
class SavitzkyGolay:
    """Offline smoother and differentiator: local least-squares polynomial fits.

    Non-causal (a centred window of ``window_length`` samples), so for recorded data only;
    the ``interp`` edge mode fits the first and last windows.  It differentiates
    polynomials of degree <= ``polyorder`` exactly; its bias on a smooth signal grows with
    the window, its noise gain falls with it.

    Parameters
    ----------
    window_length : int
        Odd number of samples in the window (default 51: 50 ms at 1 kHz).
    polyorder : int
        Degree of the local polynomial (default 3); at least the derivative order.

    Examples
    --------
    >>> t = np.arange(0.0, 1.0, 1e-3)
    >>> d = SavitzkyGolay(31, 3).derivatives(t, t**3, 1)
    >>> bool(np.allclose(d[1], 3 * t**2))
    True
    """

    window_length: int = 51
    polyorder: int = 3

    def __post_init__(self) -> None:
        if self.window_length % 2 != 1 or self.window_length <= self.polyorder:
            raise ExpressionError(
                f"window_length must be odd and exceed polyorder, got {self.window_length}"
            )

    def derivatives(
        self, t: np.ndarray, y: np.ndarray, max_order: int, *, name: str = "y"
    ) -> list[np.ndarray]:
        """``[y_0, ..., y_max_order]`` from the local fits.

        Parameters
        ----------
        t : array_like
            Uniform time stamps, at least ``window_length`` of them.
        y : array_like
            Raw samples.
        max_order : int
            Highest derivative, at most ``polyorder``.
        name : str
            Signal name for error messages.

        Returns
        -------
        list of ndarray

        Examples
        --------
        >>> t = np.arange(0.0, 0.1, 1e-3)
        >>> [round(float(v[50]), 6) for v in SavitzkyGolay(11, 2).derivatives(t, 2 * t, 1)]
        [0.1, 2.0]
        """
        from scipy.signal import savgol_filter  # lazy, like lfilter in states

        if max_order > self.polyorder:
            raise ExpressionError(f"polyorder {self.polyorder} < derivative order {max_order}")
        dt = check_time(t)
        y = _check_signal(y, len(t), name)
        if len(y) < self.window_length:
            raise DataError(
                f"signal {name!r} has {len(y)} samples, fewer than window_length "
                f"{self.window_length}"
            )
        return [
            savgol_filter(y, self.window_length, self.polyorder, deriv=k, delta=dt)
            for k in range(max_order + 1)
        ]

    def noise_gain(self, order: int, dt: float | None = None) -> float:
        """Max L1 norm of the fit's weights over all output samples (edges included).

        Interior samples alone give ``sum |savgol_coeffs(...)|``; the edge fits are larger.

        Parameters
        ----------
        order : int
            Derivative order.
        dt : float
            Sample time (required for ``order > 0``).

        Returns
        -------
        float

        Examples
        --------
        >>> round(SavitzkyGolay(5, 1).noise_gain(0), 3)   # an edge fit; 1.0 inside
        1.4
        """
        from scipy.signal import savgol_coeffs, savgol_filter  # lazy, as in states

        if order > 0 and dt is None:
            raise ExpressionError("SavitzkyGolay.noise_gain needs dt for derivatives")
        delta = 1.0 if dt is None else dt
        size = 2 * self.window_length + 1

        def apply(v: np.ndarray) -> np.ndarray:
            return savgol_filter(v, self.window_length, self.polyorder, deriv=order, delta=delta)

        interior = float(np.sum(np.abs(
            savgol_coeffs(self.window_length, self.polyorder, deriv=order, delta=delta)
        )))
        return max(interior, _operator_gain(apply, size))


@dataclass(frozen=True)
class FiniteDifference:
    """Raw differences by :func:`numpy.gradient` (central inside, one-sided at the ends).

    Valid for noise-free or very smooth, finely sampled data only: the noise gain of the
    first derivative is ``1/dt`` inside (``2/dt`` at the ends), of the second ``1/dt^2``.

    Parameters
    ----------
    edge_order : {1, 2}
        Accuracy order of the one-sided end differences (:func:`numpy.gradient`).

    Examples
    --------
    >>> FiniteDifference().noise_gain(1, dt=0.001)
    2000.0
    """

    edge_order: Literal[1, 2] = 1

    def derivatives(
        self, t: np.ndarray, y: np.ndarray, max_order: int, *, name: str = "y"
    ) -> list[np.ndarray]:
        """``[y, dy/dt, d2y/dt2, ...]`` by repeated :func:`numpy.gradient`.

        Parameters
        ----------
        t : array_like
            Uniform time stamps.
        y : array_like
            Raw samples.
        max_order : int
            Highest derivative.
        name : str
            Signal name for error messages.

        Returns
        -------
        list of ndarray

        Examples
        --------
        >>> FiniteDifference().derivatives(np.arange(4.0), np.arange(4.0) ** 2, 1)[1]
        array([1., 2., 4., 5.])
        """
        dt = check_time(t)
        y = _check_signal(y, len(t), name)
        if len(y) < self.edge_order + 1:
            raise DataError(f"signal {name!r} is too short for differences")
        out = [y.copy()]
        for _ in range(max_order):
            out.append(np.gradient(out[-1], dt, edge_order=self.edge_order))
        return out

    def noise_gain(self, order: int, dt: float | None = None) -> float:
        """Max row L1 norm of the difference operator (ends included).

        Parameters
        ----------
        order : int
            Derivative order.
        dt : float
            Sample time (required for ``order > 0``).

        Returns
        -------
        float

        Examples
        --------
        >>> FiniteDifference().noise_gain(0)
        1.0
        """
        if order == 0:
            return 1.0
        if dt is None:
            raise ExpressionError("FiniteDifference.noise_gain needs dt for derivatives")
        t = np.arange(4 * order + 8) * dt
        return _operator_gain(lambda v: self.derivatives(t, v, order)[order], len(t))


# --------------------------------------------------------------------------------------
# Expression sets on estimated derivatives
# --------------------------------------------------------------------------------------


def filtered_signals(
    exprset: ExpressionSet,
    t: np.ndarray,
    raw_samples: Mapping[str, np.ndarray | float],
    estimator: DerivativeEstimator | None = None,
) -> dict[str, np.ndarray]:
    """The estimator's outputs for every signal symbol of *exprset*, by symbol name.

    Parameters
    ----------
    exprset : ExpressionSet
        Lists the raw signals and the symbols of their derivatives.
    t : array_like
        Uniform time stamps.
    raw_samples : mapping of str to array or float
        One entry per raw signal name; a float is a constant signal.
    estimator : DerivativeEstimator, optional
        Default: :class:`StateVariableFilter` of order ``max(2, exprset.max_order + 1)``.

    Returns
    -------
    dict of str to ndarray

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx = sp.symbols("x dx")
    >>> es = ExpressionSet("s", {"r": dx}, {"x": [x, dx]})
    >>> t = np.arange(0.0, 1.0, 0.01)
    >>> sorted(filtered_signals(es, t, {"x": t}))
    ['dx', 'x']
    """
    if estimator is None:
        estimator = StateVariableFilter(order=max(2, exprset.max_order + 1))
    t = np.asarray(t, dtype=np.float64)
    out: dict[str, np.ndarray] = {}
    # the state-variable filter: the time stamps checked once, not once per signal
    svf = estimator if isinstance(estimator, StateVariableFilter) else None
    dt = check_time(t) if svf is not None else 0.0
    for sname, syms in exprset.signals.items():
        if sname not in raw_samples:
            raise DataError(f"signal {sname!r} is missing from the raw samples")
        y = raw_samples[sname]
        y = np.full(t.shape, float(y)) if np.ndim(y) == 0 else np.asarray(y, dtype=np.float64)
        if svf is not None and len(syms) <= svf.order:
            ders = svf._derivatives(dt, _check_signal(y, len(t), sname), len(syms) - 1)
        else:
            ders = estimator.derivatives(t, y, len(syms) - 1, name=sname)
        for s, d in zip(syms, ders, strict=True):
            out[s.name] = d
    return out


def evaluate_filtered(
    exprset: ExpressionSet,
    t: np.ndarray,
    raw_samples: Mapping[str, np.ndarray | float],
    estimator: DerivativeEstimator | None = None,
    *,
    backend: str = "numpy",
) -> dict[str, np.ndarray]:
    """Evaluate *exprset* with every signal symbol replaced by the estimator's output.

    Every signal (inputs too) goes through the same estimator, so for a linear
    time-invariant relation the result is the filtered true residual; a threshold of the
    form ``sum_i Delta_i |z_i|`` evaluated the same way stays a valid bound.

    Parameters
    ----------
    exprset : ExpressionSet
        The expressions (residuals, thresholds ...).
    t : array_like
        Uniform time stamps.
    raw_samples : mapping of str to array or float
        Raw samples of each signal of *exprset*.
    estimator : DerivativeEstimator, optional
        Default as in :func:`filtered_signals`.
    backend : str
        Evaluator backend (:func:`codegen.numeric.compile_expressions`).

    Returns
    -------
    dict of str to ndarray

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx = sp.symbols("x dx")
    >>> es = ExpressionSet("s", {"r": dx - 2.0}, {"x": [x, dx]})
    >>> t = np.arange(0.0, 1.0, 1e-3)
    >>> r = evaluate_filtered(es, t, {"x": 2.0 * t})["r"]
    >>> bool(abs(r[-1]) < 1e-9)
    True
    """
    data = filtered_signals(exprset, t, raw_samples, estimator)
    return exprset.compile(backend=backend)(data)
