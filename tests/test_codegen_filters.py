"""The derivative estimators: exact discretisation, exactness after the transient, the
noise gains, the steady-state start, and the data checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import sympy as sp

from codegen import (
    DerivativeEstimator,
    ExpressionSet,
    FiniteDifference,
    SavitzkyGolay,
    StateVariableFilter,
    evaluate_filtered,
)
from codegen.errors import DataError, ExpressionError
from codegen.filters import svf_coefficients


@pytest.mark.parametrize(("order", "a"), [(1, 0.1), (2, 0.05), (3, 0.3), (4, 2.0)])
def test_coefficients_match_matrix_exponential(order, a):
    """x[k+1] = Ad x + b0 u[k] + b1 u[k+1] against expm of the augmented FOH matrix."""
    tau, h = 1.0, a
    A = (np.eye(order, k=-1) - np.eye(order)) / tau
    B = np.zeros((order, 1))
    B[0, 0] = 1.0 / tau
    M = np.zeros((order + 2, order + 2))
    M[:order, :order] = A * h
    M[:order, order:order + 1] = B * h
    M[order, order + 1] = 1.0
    E = scipy.linalg.expm(M)
    Phi, G1, G2 = E[:order, :order], E[:order, order], E[:order, order + 1]
    Ad, b0, b1 = svf_coefficients(order, a)
    np.testing.assert_allclose(Ad, Phi, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(b0, G1 - G2, rtol=1e-11, atol=1e-16)
    np.testing.assert_allclose(b1, G2, rtol=1e-11, atol=1e-16)


def test_l1_norms():
    tau = 0.02
    assert StateVariableFilter(tau, 2).noise_gain(0) == pytest.approx(1.0, rel=1e-14)
    assert StateVariableFilter(tau, 2).noise_gain(1) == pytest.approx(2 / (math.e * tau), 1e-12)
    # Against quadrature of scipy's impulse responses of s^k/(tau s + 1)^n.
    tt = np.linspace(0.0, 40 * tau, 400001)
    for n in (2, 3, 4):
        den = np.poly1d([tau, 1.0]) ** n
        for k in range(n):
            num = np.poly1d([1.0] + [0.0] * k)
            _, h = scipy.signal.impulse((num.coeffs, den.coeffs), T=tt)
            ref = np.trapezoid(np.abs(h), tt)
            assert StateVariableFilter(tau, n).noise_gain(k) == pytest.approx(ref, rel=2e-4)


def test_noise_gain_bounds_filtered_noise():
    rng = np.random.default_rng(0)
    t = np.arange(20000) * 1e-3
    f = StateVariableFilter(0.01, 3)
    d = f.derivatives(t, rng.uniform(-1, 1, t.size), 2)
    for k in range(3):
        assert np.max(np.abs(d[k])) <= f.noise_gain(k)


def test_steady_state_start():
    t = np.arange(500) * 1e-3
    for n in (1, 2, 3):
        d = StateVariableFilter(0.01, n).derivatives(t, np.full(t.size, 3.7), n - 1)
        np.testing.assert_allclose(d[0], 3.7, rtol=1e-15)
        for k in range(1, n):
            np.testing.assert_allclose(d[k], 0.0, atol=1e-12)


def test_exact_on_polynomial_after_transient():
    tau, n = 0.02, 3
    t = np.arange(3000) * 1e-3
    d = StateVariableFilter(tau, n).derivatives(t, 1.0 + 2.0 * t + 0.5 * t**2, 2)
    late = t > 1.0  # e^(-50) of the start transient is left
    # F = 1/(tau s+1)^3 on a polynomial: y - 3 tau y' + 6 tau^2 y'' (series of F at s = 0).
    y, y1, y2 = 1 + 2 * t + 0.5 * t**2, 2 + t, 1.0
    # The first-order hold is exact on ramps; on y'' = 1 its interpolation error is at most
    # dt^2/8, a bound for the filtered error too (||h_F||_1 = 1).
    tol = 1e-3**2 / 8
    np.testing.assert_allclose(d[0][late], (y - 3 * tau * y1 + 6 * tau**2 * y2)[late], atol=tol)
    np.testing.assert_allclose(d[1][late], (y1 - 3 * tau * y2)[late], rtol=1e-9)
    np.testing.assert_allclose(d[2][late], y2, rtol=1e-6)  # hold error, O(dt^2)


def test_exact_on_sinusoid_after_transient():
    tau, n, w = 0.01, 2, 2 * np.pi * 3.0
    t = np.arange(4000) * 1e-3
    d = StateVariableFilter(tau, n).derivatives(t, np.sin(w * t), 1)
    Fjw = 1.0 / (1j * w * tau + 1) ** n
    late = t > 0.5
    for k in range(2):
        ref = np.imag((1j * w) ** k * Fjw * np.exp(1j * w * t))
        # First-order hold on a sinusoid: error of order (w dt)^2 / 12.
        np.testing.assert_allclose(d[k][late], ref[late], atol=(w * 1e-3) ** 2 * w**k)


def test_savitzky_golay_and_differences():
    t = np.arange(1000) * 1e-3
    y = 1.0 + t - 2.0 * t**2 + t**3
    d = SavitzkyGolay(31, 3).derivatives(t, y, 2)
    np.testing.assert_allclose(d[1], 1 - 4 * t + 3 * t**2, atol=1e-8)
    np.testing.assert_allclose(d[2], -4 + 6 * t, atol=1e-5)
    sg = SavitzkyGolay(31, 3)
    interior = np.sum(np.abs(scipy.signal.savgol_coeffs(31, 3, deriv=1, delta=1e-3)))
    assert sg.noise_gain(1, 1e-3) >= interior
    fd = FiniteDifference()
    assert fd.noise_gain(1, 1e-3) == pytest.approx(2.0 / 1e-3)
    np.testing.assert_allclose(fd.derivatives(t, 3 * t, 1)[1], 3.0, rtol=1e-9)
    for est in (StateVariableFilter(), sg, fd):
        assert isinstance(est, DerivativeEstimator)


def test_time_and_data_errors():
    f = StateVariableFilter()
    t = np.arange(10) * 1e-3
    with pytest.raises(DataError, match="not uniform at sample 4"):
        f.derivatives(np.r_[t[:4], t[4:] + 1e-4], np.ones(10), 1)
    with pytest.raises(DataError, match="not strictly increasing at sample 3"):
        f.derivatives(np.r_[t[:3], t[2], t[4:]], np.ones(10), 1)
    y = np.ones(10)
    y[6] = np.nan
    with pytest.raises(DataError, match=r"signal 'i' is not finite.*sample 6"):
        f.derivatives(t, y, 1, name="i")
    with pytest.raises(ExpressionError, match="order"):
        f.derivatives(t, np.ones(10), 2)
    x, dx = sp.symbols("x dx")
    es = ExpressionSet("s", {"r": dx}, {"x": [x, dx]})
    with pytest.raises(DataError, match="'x' is missing"):
        evaluate_filtered(es, t, {})


def test_filtered_residual_of_lti_relation_is_exact():
    """dx/dt + x/T = u holds; filtering every signal keeps it (F commutes with LTI)."""
    T = 0.3
    t = np.arange(3000) * 1e-3
    u = 1.0 + np.sin(5 * t)
    # Exact solution of x' = -x/T + u from x(0) = T (steady state on u(0) = 1).
    w = 5.0
    c = T / (1 + (w * T) ** 2)
    x = T + c * (np.sin(w * t) - w * T * np.cos(w * t)) + c * w * T * np.exp(-t / T)
    xs, dxs, us = sp.symbols("x dx u")
    es = ExpressionSet("lag", {"r": dxs + xs / T - us}, {"x": [xs, dxs], "u": [us]})
    r = evaluate_filtered(es, t, {"x": x, "u": u}, StateVariableFilter(0.01, 2))["r"]
    assert np.max(np.abs(r)) < 1e-4
