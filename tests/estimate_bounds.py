"""Noise-limited tolerances for the SCARA fault estimates, derived without the estimator.

The simulated current sensor adds noise uniform on ``[-b, b]`` (``b`` the preset's
``current_bound``), independent from sample to sample: standard deviation ``b / sqrt(3)``.
A least-squares estimate of a constant from ``N`` such samples has standard deviation
``b / sqrt(3 N)`` (a bias on ``i2``), and a change ``dRa`` read through ``Ra i2`` in the
electrical ARR, ``Ra (b / sqrt(3)) / sqrt(sum i2^2)`` over the window.  The tests allow
:data:`SIGMAS` of those standard deviations around the injected magnitude, and check that
the tolerance is below 1 % so that a 1 % regression of the estimate fails.
"""

from __future__ import annotations

import numpy as np

from bondgraph.uncertainty import nominal_value

__all__ = ["SETTLE", "SIGMAS", "bias_tolerance", "resistance_tolerance"]

#: Standard deviations allowed (a 4-sigma miss of a Gaussian mean: 6e-5).
SIGMAS = 4.0
#: Time after the onset left out of the window (the filter's settling time, ~0.1 s).
SETTLE = 0.1


def _window(t: np.ndarray, onset: float) -> np.ndarray:
    return np.asarray(t) >= onset + SETTLE


def bias_tolerance(preset, t: np.ndarray, onset: float, magnitude: float) -> float:
    """Relative tolerance of the estimate of a bias ``magnitude`` on the current sensor.

    >>> from types import SimpleNamespace
    >>> p = SimpleNamespace(current_bound=0.03)
    >>> round(float(bias_tolerance(p, np.arange(301.0), 0, 1)), 6)
    0.004
    """
    n = int(np.count_nonzero(_window(t, onset)))
    return SIGMAS * preset.current_bound / np.sqrt(3 * n) / abs(magnitude)


def resistance_tolerance(
    preset, t: np.ndarray, i_true: np.ndarray, onset: float, magnitude: float
) -> float:
    """Relative tolerance of the estimate of a change ``magnitude`` of ``Ra`` (ohm).

    ``i_true`` is the plant's true current of the faulty joint along the run.

    >>> from types import SimpleNamespace
    >>> p = SimpleNamespace(current_bound=np.sqrt(3), motor=SimpleNamespace(Ra=2.0))
    >>> float(resistance_tolerance(p, np.arange(4.0), np.ones(4), 0.0, 4.0))
    1.1547005383792517
    """
    m = _window(t, onset)
    ra = float(nominal_value(preset.motor.Ra))
    sigma = ra * preset.current_bound / np.sqrt(3) / np.sqrt(np.sum(np.asarray(i_true)[m] ** 2))
    return SIGMAS * sigma / abs(magnitude)
