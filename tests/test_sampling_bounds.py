"""The causal interpolation bound of exact signals against an analytic signal.

``sampling_bounds(..., causal=True)`` estimates at each sample the error between a signal
and the piecewise-linear interpolation of its samples, from backward second differences.
For ``y = A sin(w t)`` the error over each interval is known independently: the largest gap
between y and its chord, found here on a fine grid of each interval.
"""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph import BondGraph, Df, MSe, One, R
from bondgraph.evaluation import SAMPLING_SAFETY, sampling_bounds


def _resistor() -> BondGraph:
    """U - R i = 0 with the voltage a known input (exact): U gets a sampling bound."""
    bg = BondGraph("resistor")
    for el in (MSe("U"), One("j"), R("R1", 2.0), Df("i", 0.01)):
        bg.add(el)
    for a, b in [("U", "j"), ("j", "R1"), ("j", "i")]:
        bg.connect(a, b)
    return bg


def chord_errors(amplitude: float, w: float, t: np.ndarray) -> np.ndarray:
    """max |y - chord| on each interval [t[n-1], t[n]] (index n; 0 for n = 0)."""
    out = np.zeros_like(t)
    s = np.linspace(0.0, 1.0, 201)
    for n in range(1, len(t)):
        a, b = t[n - 1], t[n]
        x = a + (b - a) * s
        y = amplitude * np.sin(w * x)
        chord = amplitude * ((1 - s) * np.sin(w * a) + s * np.sin(w * b))
        out[n] = np.max(np.abs(y - chord))
    return out


@pytest.mark.parametrize("rate", [50.0, 200.0, 1000.0])
def test_causal_bound_covers_the_chord_error_of_a_sine(rate):
    arrs = _resistor().arrs()
    A, w = 3.0, 2 * np.pi * 2.0
    t = np.arange(0.0, 2.0, 1.0 / rate)
    y = A * np.sin(w * t)
    eps = sampling_bounds(arrs, t, {"U": y, "i": y / 2})["U"]
    err = chord_errors(A, w, t)
    past = np.maximum.accumulate(err)  # what the filtered residual at n has seen
    assert np.all(eps[1:] >= past[1:])
    # and not far above it: the chord error of a sine is dt^2/8 A w^2 where |sin| = 1
    dt = 1.0 / rate
    assert eps.max() <= SAMPLING_SAFETY * dt**2 / 8 * A * w**2 * (1 + 1e-9)
    assert eps.max() >= 0.9 * SAMPLING_SAFETY * dt**2 / 8 * A * w**2


def test_causal_bound_reads_no_later_sample():
    arrs = _resistor().arrs()
    t = np.arange(0.0, 1.0, 0.01)
    y = np.sin(2 * np.pi * t)
    eps = sampling_bounds(arrs, t, {"U": y, "i": y})["U"]
    for n in (2, 10, 50, 98):
        z = y.copy()
        z[n + 1 :] = 5.0 * np.cos(7 * t[n + 1 :])  # any future
        got = sampling_bounds(arrs, t, {"U": z, "i": z})["U"]
        assert np.array_equal(got[: n + 1], eps[: n + 1])
    # sample 1 waits for sample 2 (the first interval's second difference)
    assert eps[0] == 0.0 and eps[1] == eps[2]


def test_offline_bound_is_the_largest_centred_difference():
    arrs = _resistor().arrs()
    t = np.arange(0.0, 1.0, 0.01)
    y = np.sin(2 * np.pi * t) + t**3
    off = sampling_bounds(arrs, t, {"U": y, "i": y}, causal=False)["U"]
    on = sampling_bounds(arrs, t, {"U": y, "i": y})["U"]
    d2 = np.abs(y[2:] - 2 * y[1:-1] + y[:-2])
    assert off == pytest.approx(SAMPLING_SAFETY * d2.max() / 8, rel=1e-12)
    assert on[-1] == pytest.approx(off, rel=1e-12)  # the running max ends at the same
    assert np.all(on <= off * (1 + 1e-12))
