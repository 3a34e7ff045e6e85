"""Fault estimation: the magnitude of an isolated fault from the data after the alarm.

For a candidate fault with magnitude ``b`` (a sensor bias, a parameter deviation, an
actuator offset), every ARR that sees it is written with the fault in it: the measured
signal ``y`` becomes ``y - b``, the parameter ``theta`` becomes ``theta_n + b``, the input
``u`` becomes ``u + b``.  Then ``r_k(b) = 0`` on the faulty data up to the healthy
uncertainty ``|r_k(b_true)| <= a_k``.  Least squares over a window gives ``b``:

    b = -sum_k,n g_k r_k(0) / sum_k,n g_k^2,  with  g_k = dr_k/db  at b = 0,

exact in one step for an ARR linear in ``b`` and refined by Gauss-Newton otherwise.  Two
confidence figures come with it: the statistical standard error from the fit's residual
scatter (optimistic, since filtered samples are correlated) and the guaranteed bound
``|b - b_true| <= sum |g_k| a_k / sum g_k^2`` that follows from ``|r_k(b_true)| <= a_k``.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> from bondgraph import simulate, SensorBias
>>> bg = dc_motor_joint()
>>> run = simulate(bg, 3.0, {"U": 24.0}, 1000.0, faults=[SensorBias("i", 0.6, at=1.0)])
>>> est = estimate(bg.arrs(), run, "i", start=1.0)
>>> round(est.value, 6)
0.6
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from bondgraph.arr import ARRSet
from bondgraph.elements import signal
from bondgraph.errors import DataError, DerivationError
from bondgraph.evaluation import evaluate_expressions

__all__ = ["Estimate", "estimate"]

_B = sp.Symbol("fault_magnitude__")


@dataclass(frozen=True)
class Estimate:
    """The estimated magnitude of one fault, with its confidence figures.

    Attributes
    ----------
    fault : str
    kind : str
        ``"sensor"``, ``"parameter"`` or ``"actuator"``.
    value : float
        The magnitude: bias (sensor units), parameter deviation (parameter units; the
        faulty value is ``nominal + value``) or input offset.
    std_error : float
        Standard error of the least-squares fit.
    bound : float
        Guaranteed bound on the error from the ARRs' thresholds (linear ARRs).
    n_samples : int
    arrs : tuple of str
        The ARRs used.
    nominal : float or None
        The parameter's nominal value (parameters only).
    fit : float
        Mean square of the fitted residuals relative to their thresholds, ``mean (r/a)^2``:
        small when the candidate explains the data (compare candidates with it).

    Examples
    --------
    >>> e = Estimate("Ra", "parameter", 2.0, 0.01, 0.3, 100, ("ARR1",), 8.13)
    >>> round(e.relative, 4), e.interval(2.0)
    (0.246, (1.98, 2.02))
    """

    fault: str
    kind: str
    value: float
    std_error: float
    bound: float
    n_samples: int
    arrs: tuple[str, ...]
    nominal: float | None = None
    fit: float = 0.0

    @property
    def relative(self) -> float | None:
        """The deviation relative to the nominal value (parameters only)."""
        return None if self.nominal in (None, 0.0) else self.value / self.nominal

    def interval(self, k: float = 1.96) -> tuple[float, float]:
        """``value -+ k std_error`` (k = 1.96: a nominal 95 % interval)."""
        return (self.value - k * self.std_error, self.value + k * self.std_error)

    def __str__(self) -> str:
        return (
            f"{self.fault} ({self.kind}): {self.value:.6g} +- {self.std_error:.2g} (1 sigma), "
            f"guaranteed within +-{self.bound:.3g}, from {', '.join(self.arrs)} over "
            f"{self.n_samples} samples"
        )


def _with_fault(arrs: ARRSet, name: str) -> tuple[str, dict[str, sp.Expr], float | None]:
    sig = arrs.signature
    kind = next((f.kind for f in sig.faults if f.name == name), None)
    if kind is None:
        raise DerivationError(
            f"{arrs.model}: no fault candidate {name!r} (have {', '.join(sig.fault_names)})"
        )
    nominal = None
    faulty: dict[str, sp.Expr] = {}
    for a in arrs:
        if name not in a.sensitive_to:
            continue
        r = a.residual
        if kind == "sensor":
            y = signal(name)
            r = _replace_signal(r, y, y - _B)  # a constant bias: derivatives unchanged
        elif kind == "actuator":
            el = arrs.graph[name]
            if el.input_signal is None:
                raise DerivationError(
                    f"{arrs.model}: source {name!r} has no input signal to offset"
                )
            r = _replace_signal(r, signal(name), signal(name) + _B)
        else:
            sym = sp.Symbol(name)
            nominal = a.values.get(sym)
            r = r.xreplace({sym: sym + _B})
        faulty[a.name] = r
    if not faulty:
        raise DerivationError(f"{arrs.model}: no ARR is sensitive to fault {name!r}")
    return kind, faulty, nominal


def _replace_signal(expr: sp.Expr, y: sp.Expr, new: sp.Expr) -> sp.Expr:
    """Replace the signal y(t) by ``new`` outside derivatives (a constant offset)."""
    ders = {d: sp.Dummy() for d in expr.atoms(sp.Derivative) if d.expr == y}
    return expr.xreplace(ders).xreplace({y: new}).xreplace({v: k for k, v in ders.items()})


def estimate(
    arrs: ARRSet,
    data,
    fault: str,
    *,
    start: float,
    end: float | None = None,
    iterations: int = 8,
    **options,
) -> Estimate:
    """Estimate the magnitude of fault ``fault`` from the samples in ``[start, end)``.

    Parameters
    ----------
    arrs : ARRSet
    data : Trajectory or mapping
        As for :meth:`ARRSet.evaluate`.
    fault : str
        A fault candidate of ``arrs.signature`` (sensor, parameter or input name).
    start, end : float
        The window after the alarm (``end`` defaults to the end of the data).
    iterations : int
        Gauss-Newton iterations at most (one is exact for ARRs linear in the fault).
    **options
        ``method``, ``tau``, ``window``, ``derivatives``, ``params`` as for evaluation.

    Returns
    -------
    Estimate
    """
    kind, faulty, nominal = _with_fault(arrs, fault)
    b = 0.0
    linear = all(sp.diff(r, _B, 2) == 0 for r in faulty.values())
    for _ in range(max(1, iterations)):
        extra = {}
        for name, r in faulty.items():
            at_b = r.xreplace({_B: sp.Float(b)})
            extra[f"est_r_{name}"] = at_b
            extra[f"est_g_{name}"] = sp.diff(r, _B).xreplace({_B: sp.Float(b)})
        ts, out, _method = evaluate_expressions(arrs, data, extra=extra, **options)
        window = ts >= start
        if end is not None:
            window &= ts < end
        n = int(window.sum())
        if n < 2:
            raise DataError(
                f"{arrs.model}: the estimation window [{start}, {end}) holds {n} sample(s)"
            )
        r_all = np.concatenate([out[f"est_r_{k}"][window] for k in faulty])
        g_all = np.concatenate([out[f"est_g_{k}"][window] for k in faulty])
        a_all = np.concatenate([out[f"a_{k}"][window] for k in faulty])
        gg = float(g_all @ g_all)
        if gg == 0.0 or not math.isfinite(gg):
            raise DataError(
                f"{arrs.model}: fault {fault!r} leaves no trace in {', '.join(faulty)} over "
                f"[{start}, {end}) (zero sensitivity: e.g. a resistance fault while i = 0)"
            )
        step = -float(g_all @ r_all) / gg
        b += step
        if linear or abs(step) <= 1e-12 * max(1.0, abs(b)):
            break  # one least-squares step is exact for ARRs linear in the fault
    resid = r_all + g_all * step  # the residuals at the estimate, to first order
    dof = max(1, resid.size - 1)
    std = math.sqrt(float(resid @ resid) / dof / gg)
    bound = float(np.abs(g_all) @ a_all) / gg
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(a_all > 0, resid / a_all, 0.0)
    fit = float(np.mean(rel**2))
    return Estimate(fault, kind, b, std, bound, n, tuple(faulty), nominal, fit)
