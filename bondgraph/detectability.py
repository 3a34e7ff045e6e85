"""Detectability maps: the smallest fault each ARR can see, sample by sample, along a run.

A fault moves a residual by its sensitivity times the fault's size: a parameter theta
changed by the relative amount delta moves ARR k by about ``dr_k/dtheta * theta_n * delta``
(the healthy residual at the true parameters is zero), a sensor bias b by
``dr_k/dy * b``.  ARR k alarms when that exceeds its threshold ``a_k(t)``, so the smallest
detectable magnitude at time t is

    m_k(t) = a_k(t) / |dr_k/dtheta(t) theta_n|   (relative, for a parameter)
    m_k(t) = a_k(t) / |dr_k/dy(t)|               (absolute, for a sensor or an input)

and over the set ``m(t) = min_k m_k(t)`` (infinite where no ARR is sensitive at that
instant: a resistance whose current is zero, a joint at rest).  The sensitivities are
first order in the fault; the thresholds are the ARR set's own (``arrs.evaluate``).

Examples
--------
>>> import sympy as sp
>>> from bondgraph import Simulator, t
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> bg = dc_motor_joint()
>>> run = Simulator(bg).run(0.2, {"U": 12 * sp.sin(20 * t)}, 500.0, seed=0)
>>> m = detectability_map(bg.arrs(), run, faults=["Ra", "i"])
>>> m.units
{'Ra': 'relative', 'i': 'absolute'}
>>> bool((m.minimum["Ra"][1:] > 0).all())
True
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from bondgraph.arr import ARRSet
from bondgraph.elements import t as time_symbol
from bondgraph.errors import DataError, UnknownNameError
from bondgraph.symbols import real_gradient, signal_atoms

__all__ = ["DetectabilityMap", "detectability_map"]


@dataclass
class DetectabilityMap:
    """Smallest detectable fault magnitudes along a run.

    Attributes
    ----------
    t : ndarray
    faults : tuple of str
    units : dict of str to str
        ``"relative"`` (a parameter: a fraction of its nominal value) or ``"absolute"``
        (a sensor bias or an input offset, in the signal's unit).
    per_arr : dict of str to dict of str to ndarray
        ``per_arr[fault][arr]``: m_k(t) for every ARR sensitive to the fault.
    minimum : dict of str to ndarray
        m(t), the smallest over the ARRs (inf where none is sensitive).

    Examples
    --------
    >>> m = DetectabilityMap(np.arange(3.0), ("a",), {"a": "relative"}, {},
    ...                      {"a": np.array([np.inf, 0.5, 0.1])})
    >>> m.visible("a", 0.2).tolist()
    [False, False, True]
    """

    t: np.ndarray
    faults: tuple[str, ...]
    units: dict[str, str]
    per_arr: dict[str, dict[str, np.ndarray]]
    minimum: dict[str, np.ndarray]

    def visible(self, fault: str, magnitude: float) -> np.ndarray:
        """Where a fault of ``magnitude`` (in the fault's unit) exceeds some threshold."""
        if fault not in self.minimum:
            raise UnknownNameError(f"no fault {fault!r} in the map (have {', '.join(self.faults)})")
        return self.minimum[fault] < abs(magnitude)

    def plot(self, faults: Sequence[str] | None = None, ax: Any = None, title: str = ""):
        """m(t) of some faults on a log scale (matplotlib); returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 3.5))
        for f in faults or self.faults:
            y = np.where(np.isfinite(self.minimum[f]), self.minimum[f], np.nan)
            unit = "rel." if self.units[f] == "relative" else "abs."
            ax.semilogy(self.t, y, label=f"{f} ({unit})", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("smallest detectable fault")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        if title:
            ax.set_title(title)
        return ax


def _arrays(run: Any, derivatives: Mapping[str, np.ndarray] | None) -> dict:
    """(name, order) -> samples, from a Trajectory or a mapping of signals."""
    out: dict[tuple[str, int], np.ndarray] = {}
    if hasattr(run, "true"):
        signals = {**run.inputs, **run.true}
        ders = dict(run.true_derivatives)
    else:
        signals = {k: np.asarray(v, dtype=float) for k, v in run.items() if k != "t"}
        ders = {}
    ders.update(derivatives or {})
    for name, v in signals.items():
        out[(name, 0)] = np.asarray(v, dtype=float)
    for name, v in ders.items():
        out[(name, 1)] = np.asarray(v, dtype=float)
    return out


def _on_data(expr: sp.Expr, values: Mapping, arrays: Mapping, n: int, where: str) -> np.ndarray:
    expr = expr.xreplace({k: sp.Float(v) for k, v in values.items()})
    atoms = signal_atoms(expr)
    order = sorted(atoms, key=lambda key: -key[1])
    syms = []
    for k, key in enumerate(order):
        if key not in arrays:
            raise DataError(
                f"{where}: the data has no {'derivative ' + str(key[1]) + ' of ' if key[1] else ''}"
                f"signal {key[0]!r}"
            )
        s = sp.Dummy(f"y{k}")
        expr = expr.xreplace({atoms[key]: s})
        syms.append(s)
    f = sp.lambdify(syms, expr, "numpy")
    with np.errstate(all="ignore"):
        return np.broadcast_to(np.asarray(f(*[arrays[key] for key in order]), float), (n,))


def detectability_map(
    arrs: ARRSet,
    run: Any,
    faults: Sequence[str] | None = None,
    *,
    evaluation: Any = None,
    derivatives: Mapping[str, np.ndarray] | None = None,
) -> DetectabilityMap:
    """The smallest detectable magnitude of each fault along ``run``.

    Parameters
    ----------
    arrs : ARRSet
    run : Trajectory or mapping
        A healthy run (its true signals and exact first derivatives are used), or a
        mapping of signal arrays with ``t``.
    faults : sequence of str, optional
        Parameters, sensors and inputs (by default every one the ARRs are sensitive to).
    evaluation : Evaluation, optional
        ``arrs.evaluate(...)`` on the same samples, for the thresholds; by default the
        exact evaluation on the run's true signals and derivatives.
    derivatives : mapping of str to ndarray, optional
        First derivatives of signals the run does not carry (an input's).

    Returns
    -------
    DetectabilityMap

    Raises
    ------
    DataError
        A signal or a derivative the sensitivities need is missing (naming it).
    UnknownNameError
        A fault that no ARR of the set holds.
    """
    arrays = _arrays(run, derivatives)
    t_arr = np.asarray(run.t if hasattr(run, "t") else run["t"], dtype=float)
    n = len(t_arr)
    if evaluation is None:
        data = {"t": t_arr, **{k: v for (k, o), v in arrays.items() if o == 0}}
        ders = {k: v for (k, o), v in arrays.items() if o == 1}
        evaluation = arrs.evaluate(data, method="exact", derivatives=ders)
    sig = arrs.signature
    kinds = {f.name: f.kind for f in sig.faults}
    if faults is None:
        faults = [f for f in sig.fault_names if any(sig.column(f))]
    for f in faults:
        if f not in kinds:
            raise UnknownNameError(
                f"{arrs.model}: no fault candidate {f!r} (have {', '.join(sig.fault_names)})"
            )
    per_arr: dict[str, dict[str, np.ndarray]] = {}
    minimum: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for f in faults:
        per_arr[f] = {}
        units[f] = "relative" if kinds[f] == "parameter" else "absolute"
        best = np.full(n, np.inf)
        for a in arrs:
            if kinds[f] == "parameter":
                sym = sp.Symbol(f)
                if sym not in a.residual.free_symbols:
                    continue
                nominal = float(a.values.get(sym, np.nan))
                gain = sp.diff(a.residual, sym) * sp.Float(nominal)
            else:
                atom = sp.Function(f)(time_symbol)
                if (f, 0) not in signal_atoms(a.residual):
                    continue  # a constant bias moves the signal, not its derivatives
                gain = real_gradient(a.residual, [atom])[atom]
            s = _on_data(gain, a.values, arrays, n, f"{arrs.model}: {a.name}")
            thr = np.asarray(evaluation.thresholds[a.name], dtype=float)
            with np.errstate(divide="ignore", invalid="ignore"):
                m = np.where(np.abs(s) > 0, thr / np.abs(s), np.inf)
            per_arr[f][a.name] = m
            best = np.minimum(best, m)
        minimum[f] = best
    return DetectabilityMap(t_arr, tuple(faults), units, per_arr, minimum)
