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

__all__ = ["DetectabilityMap", "DetectionOverlay", "detectability_map", "overlay_detections"]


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


def _after(t: np.ndarray, curve: np.ndarray, onset: np.ndarray) -> np.ndarray:
    """``min(curve[t >= onset])`` for each onset (inf past the last sample)."""
    tail = np.append(np.minimum.accumulate(curve[::-1])[::-1], np.inf)
    return tail[np.searchsorted(t, onset, side="left")]


@dataclass
class DetectionOverlay:
    """Measured detections against a detectability map's prediction.

    A fault of magnitude m starting at ``onset`` and persisting to the end of the run is
    predicted visible when m exceeds the map somewhere after its onset, i.e. when it lies
    above the curve ``m*(onset) = min over t >= onset of m(t)``.

    Attributes
    ----------
    onset, magnitude : ndarray
        The runs' fault onsets and magnitudes (in the curve's unit).
    detected : ndarray of bool
        Measured: the run alarmed.
    predicted : ndarray of bool
        The map's prediction: ``magnitude > m*(onset)``.
    bound : ndarray
        ``m*(onset)`` for each run.
    ax : matplotlib Axes or None
        Where it was drawn.

    Examples
    --------
    >>> o = overlay_detections([0.0, 1.0, 2.0], [np.inf, 1.0, np.inf], [0.5, 1.5],
    ...                        [2.0, 2.0], [True, False], plot=False)
    >>> o.predicted.tolist(), o.counts()["above, detected"], o.counts()["below, missed"]
    ([True, False], 1, 1)
    """

    onset: np.ndarray
    magnitude: np.ndarray
    detected: np.ndarray
    predicted: np.ndarray
    bound: np.ndarray
    ax: Any = None

    def counts(self) -> dict[str, int]:
        """Runs by prediction (above/below the curve) and outcome (detected/missed)."""
        p, d = self.predicted, self.detected
        return {
            "above, detected": int((p & d).sum()),
            "above, missed": int((p & ~d).sum()),
            "below, detected": int((~p & d).sum()),
            "below, missed": int((~p & ~d).sum()),
        }


def overlay_detections(
    t: Sequence[float],
    curve: Sequence[float],
    onset: Sequence[float],
    magnitude: Sequence[float],
    detected: Sequence[bool],
    *,
    ax: Any = None,
    plot: bool = True,
    label: str = "smallest detectable fault",
) -> DetectionOverlay:
    """Lay measured detections (onset, magnitude, detected) over a detectability curve.

    Parameters
    ----------
    t, curve : sequence of float
        A map's time and smallest detectable magnitude (``DetectabilityMap.minimum[f]``,
        scaled to the runs' unit; inf where nothing is visible), t increasing.
    onset, magnitude, detected : sequence
        One entry per run: its fault's onset time, magnitude (its absolute value is
        compared) and whether it was detected.
    ax : matplotlib Axes, optional
        Where to draw (a new pyplot figure when None and ``plot``).
    plot : bool
        Draw ``curve`` (thin), ``m*`` (the smallest fault visible after each onset,
        thick), and each run as a point, filled if detected, open if missed.
    label : str
        The curve's legend label.

    Returns
    -------
    DetectionOverlay
        The prediction and the counts (its ``ax`` the axes when drawn).

    Raises
    ------
    DataError
        Mismatched lengths, or a time axis that does not increase.

    Examples
    --------
    >>> o = overlay_detections([0.0, 1.0], [0.5, 0.5], [0.0], [1.0], [False], plot=False)
    >>> o.counts()["above, missed"]
    1
    """
    t_arr, m_arr = np.asarray(t, dtype=float), np.asarray(curve, dtype=float)
    on, mag = np.asarray(onset, dtype=float), np.abs(np.asarray(magnitude, dtype=float))
    det = np.asarray(detected, dtype=bool)
    if t_arr.shape != m_arr.shape or t_arr.ndim != 1:
        raise DataError(f"overlay_detections: t {t_arr.shape} and curve {m_arr.shape} differ")
    if not on.shape == mag.shape == det.shape:
        raise DataError(
            f"overlay_detections: onset {on.shape}, magnitude {mag.shape} and detected "
            f"{det.shape} differ"
        )
    if np.any(np.diff(t_arr) <= 0):
        raise DataError("overlay_detections: the curve's time does not increase")
    m_arr = np.where(np.isnan(m_arr), np.inf, m_arr)
    bound = _after(t_arr, m_arr, on)
    out = DetectionOverlay(on, mag, det, mag > bound, bound)
    if not plot:
        return out
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 3.5))
    finite = lambda y: np.where(np.isfinite(y), y, np.nan)  # noqa: E731
    ax.semilogy(t_arr, finite(m_arr), lw=0.8, color="0.55", label=label)
    star = np.minimum.accumulate(m_arr[::-1])[::-1]
    ax.semilogy(t_arr, finite(star), lw=1.8, color="C0",
                label="smallest fault visible after its onset")
    ax.scatter(on[det], mag[det], s=14, color="C3", zorder=3,
               label=f"detected ({int(det.sum())})")
    ax.scatter(on[~det], mag[~det], s=14, facecolors="none", edgecolors="C3", zorder=3,
               label=f"missed ({int((~det).sum())})")
    ax.set_xlabel("t (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    out.ax = ax
    return out
