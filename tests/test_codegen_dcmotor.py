"""A DC motor, simulated independently of bond graphs: residuals through the filter raise no
false alarm, raw differences do, and a current-sensor bias is detected."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from codegen import (
    ExpressionSet,
    FiniteDifference,
    StateVariableFilter,
    evaluate_filtered,
)

Ra, La, K, Jm, fm, N, Jz = 8.13, 0.085, 0.043, 0.03, 0.4, 30.0, 1.0
J = Jm + Jz / N**2
U0 = 24.0
ZI, ZW = 0.005, 0.01  # noise bounds on i (A) and omega (rad/s)
RATE, T_END = 1000.0, 12.0


def voltage(t):
    """The 24 V step, rising over the first sample interval.

    The filter's first-order hold takes each signal as linear between samples; a jump
    strictly between two samples would break that for one interval (a transient of about
    0.4 V on r1), so the applied voltage is the one its samples describe.
    """
    return U0 * np.minimum(np.asarray(t) * RATE, 1.0)


def simulate() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The motor from rest under :func:`voltage`."""

    def rhs(t: float, x: np.ndarray) -> list[float]:
        i, w = x
        return [(voltage(t) - Ra * i - K * w) / La, (K * i - fm * w) / J]

    t = np.arange(int(T_END * RATE) + 1) / RATE
    # Two pieces, so that the integrator does not step across the corner at t = 1 ms.
    t1 = 1.0 / RATE
    s1 = solve_ivp(rhs, (0.0, t1), [0.0, 0.0], method="Radau", rtol=1e-10, atol=1e-12,
                   dense_output=True)
    s2 = solve_ivp(rhs, (t1, T_END), s1.y[:, -1], method="Radau", rtol=1e-10, atol=1e-12,
                   dense_output=True)
    i, w = np.where(t <= t1, s1.sol(np.minimum(t, t1)), s2.sol(np.maximum(t, t1)))
    return t, i, w


@pytest.fixture(scope="module")
def motor():
    return simulate()


def arr_set(est) -> ExpressionSet:
    i, di, w, dw, U = sp.symbols("i i_d1 omega omega_d1 U")
    g0, g1 = est.noise_gain(0, 1.0 / RATE), est.noise_gain(1, 1.0 / RATE)
    return ExpressionSet(
        "dc_motor",
        {
            "r1": U - La * di - Ra * i - K * w,
            "r2": K * i - fm * w - J * dw,
            "a1": 0.5 * abs(i) + 0.005 * abs(di) + 0.004 * abs(w)
            + (Ra * g0 * ZI + La * g1 * ZI + K * g0 * ZW),
            "a2": 0.004 * abs(i) + 0.04 * abs(w) + 0.03 * abs(dw)
            + (K * g0 * ZI + fm * g0 * ZW + J * g1 * ZW),
        },
        {"i": [i, di], "omega": [w, dw], "U": [U]},
    )


def measured(t, i, w, seed, bias=0.0):
    rng = np.random.default_rng(seed)
    im = i + rng.uniform(-ZI, ZI, t.size) + np.where(t >= 6.0, bias, 0.0)
    wm = w + rng.uniform(-ZW, ZW, t.size)
    U = voltage(t)  # the known input, not measured
    return {"i": im, "omega": wm, "U": U}


def ratios(out):
    return (max(np.max(np.abs(out["r1"]) / out["a1"]), np.max(np.abs(out["r2"]) / out["a2"])))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_no_false_alarm_through_the_filter(motor, seed):
    t, i, w = motor
    est = StateVariableFilter()
    out = evaluate_filtered(arr_set(est), t, measured(t, i, w, seed), est)
    assert ratios(out) < 1.0


def test_raw_differences_give_false_alarms(motor):
    """With the thresholds designed for the filter, raw differences alarm (ratio >> 1).

    With their own worst-case noise gains (2/dt) in the thresholds they alarm only at the
    first samples (truncation error at the start), but the thresholds are far wider.
    """
    t, i, w = motor
    data = measured(t, i, w, 0)
    svf = StateVariableFilter()
    fd = FiniteDifference()
    naive = evaluate_filtered(arr_set(svf), t, data, fd)
    ratio = ratios(naive)
    later = np.abs(naive["r2"][50:]) / naive["a2"][50:]
    print(f"raw differences, filter thresholds: max |r|/a = {ratio:.2f}, "
          f"r2 after 50 ms {later.max():.2f} ({int((later > 1).sum())} alarms)")
    assert ratio > 3.0
    assert later.max() > 1.2
    honest = evaluate_filtered(arr_set(fd), t, data, fd)
    filt = evaluate_filtered(arr_set(svf), t, data, svf)
    widen = np.median(honest["a2"] / filt["a2"])
    print(f"raw differences, own gains: max |r|/a = {ratios(honest):.2f}, a2 wider x{widen:.1f}")
    assert widen > 3.0


def test_current_sensor_bias_detected(motor):
    t, i, w = motor
    est = StateVariableFilter()
    out = evaluate_filtered(arr_set(est), t, measured(t, i, w, 0, bias=0.6), est)
    alarm = np.abs(out["r1"]) > out["a1"]
    assert not alarm[t < 6.0].any()
    first = t[np.flatnonzero(alarm)[0]]
    print(f"bias detected at t = {first:.3f} s")
    assert 6.0 <= first <= 6.5
