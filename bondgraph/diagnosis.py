"""Diagnosis from the data alone: detection, onset, consistency-based isolation, estimation.

Nothing here is told when a fault started.  On a run (or any sampled data) the ARRs are
evaluated once; then:

1. **Detection**: the first sample at which some ARR leaves its band, ``t_alarm``.
2. **Onset estimate**: going back from ``t_alarm``, the last sample at which every ARR that
   fired was still well inside its band (``|r| / a <= 1/2``), then further back while that
   ratio keeps falling (the start of the rise, at most the filter's 90 % rise time).  For a
   sensor bias or an input offset the best hypothesis' own step time replaces it.
3. **Window**: isolation and estimation use the samples from ``t_alarm + settle`` on, where
   ``settle`` is the time the derivative filter needs to forget a step (its step response
   within 1e-3 of its final value).  Every sample of the window is then after the true onset,
   and a fault that steps at the onset looks constant to the filtered residuals there.
4. **Hypotheses**: every single fault of the signature matrix: a bias ``b`` on each sensor
   (``y -> y - b``), a change ``b`` of each parameter (``theta -> theta + b``), an offset
   ``b`` on each known input (``u -> u + b``: the plant received ``u + b``) and a gain
   (``u -> (1 + b) u``).  With the magnitude ``b`` in it, ARR k becomes ``r_k(b)``; the
   sensitivities ``g_k = dr_k/db`` (and ``dr_k^2/db^2`` where ``r_k`` is not affine in
   ``b``) are compiled with the ARRs, so one evaluation serves every hypothesis.
5. **Consistency** (set membership): hypothesis j is consistent when one magnitude ``b``
   puts *every* ARR inside its band on the window, ``lo_k <= r_k(b) <= hi_k`` on each
   sample, ARRs that did not fire included, and keeps the parameter physical.  Each sample
   of each ARR bounds ``b`` to an interval; the magnitude satisfying the most of them is
   found by a sweep over the sorted interval ends, and the hypothesis is consistent when the
   samples it leaves outside are at most a fraction ``max_violation`` of the window.  An ARR
   that is not sensitive to j and leaves its band on the window excludes j.
6. **Verdict**: no alarm: ``healthy``; one consistent hypothesis: ``isolated``; several:
   ``ambiguous``, ranked by their fit (mean ``(r/a)^2`` at the estimate); none: pairs of
   hypotheses whose ARRs cover the fired ones are fitted jointly (least squares) and kept
   when consistent; if still none, ``unexplained`` (a multiple or unmodelled fault).
7. **Estimate and bound**: the weighted least-squares magnitude (weights ``1/a``), moved
   into the consistent interval when it falls outside.  The interval of magnitudes that
   keep every sample of the window in its band is a guaranteed enclosure of the true
   magnitude *if* the hypothesis is the true fault and the model holds: it is reported as
   ``bound`` only when the verdict is ``isolated``, the window was settled, no sample was
   left outside and the hypothesis is affine in its magnitude; otherwise ``bound`` is None.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> from bondgraph import ActuatorFault, simulate
>>> bg = dc_motor_joint()
>>> run = simulate(bg, 3.0, {"U": 24.0}, 1000.0, faults=[ActuatorFault("U", offset=-6.0, at=1.5)],
...                seed=1)
>>> d = diagnose(bg.arrs(), run)
>>> d.status, sorted(c.fault for c in d.consistent)   # at constant speed, all three fit
('ambiguous', ['Ra', 'U', 'U:gain'])
>>> next(c for c in d.consistent if c.fault == "U").estimate   # doctest: +ELLIPSIS
-6.0...
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any

import numpy as np
import sympy as sp

from bondgraph import evaluation as _ev
from bondgraph.arr import ARRSet
from bondgraph.elements import GY, TF, C, I, R, Source, signal
from bondgraph.errors import DataError, DerivationError
from bondgraph.evaluation import Evaluation, derivative_estimator, evaluate_expressions
from codegen.errors import CodegenError
from codegen.filters import check_time
from codegen.raw import compile_raw

__all__ = [
    "Candidate",
    "Diagnoser",
    "Diagnosis",
    "Hypothesis",
    "diagnose",
    "hypotheses",
]

#: The magnitude symbol of a hypothesis inside the faulty residuals.
MAGNITUDE = sp.Symbol("fault_magnitude__")

#: Relative tolerance of the band test at r = a (floating-point rounding, not a margin).
BAND_TOLERANCE = 1e-9

#: How far inside its band an ARR must be for the onset estimate (|r|/a).
ONSET_RATIO = 0.5

#: The filters' step response must be this close to its final value for the window.
SETTLE_EPSILON = 1e-3

#: Fewest samples of a window that isolation works on.
MIN_WINDOW = 20


@dataclass(frozen=True)
class Hypothesis:
    """One single-fault hypothesis: what changes, and how its magnitude enters.

    Attributes
    ----------
    name : str
        ``"i2"`` (sensor bias), ``"Ra2"`` (parameter change), ``"U2"`` (input offset),
        ``"U2:gain"`` (input gain).
    kind : {"sensor", "parameter", "actuator"}
    target : str
        The sensor, parameter or input acted on.
    mode : {"bias", "change", "offset", "gain"}
    nominal : float or None
        The parameter's nominal value (parameter changes, constant sources).
    physical : (float, float)
        The magnitudes that keep the target physical (``(-inf, inf)`` if unrestricted).

    Examples
    --------
    >>> Hypothesis("Ra", "parameter", "Ra", "change", 8.13, (-8.13, math.inf)).label
    'Ra change'
    """

    name: str
    kind: str
    target: str
    mode: str
    nominal: float | None = None
    physical: tuple[float, float] = (-math.inf, math.inf)

    @property
    def label(self) -> str:
        """A short readable form: ``"i2 bias"``, ``"Ra2 change"``, ``"U2 gain"``."""
        return f"{self.target} {self.mode}"

    def faulty(self, expr: sp.Expr) -> sp.Expr:
        """``expr`` with this fault of magnitude :data:`MAGNITUDE` compensated in it."""
        b = MAGNITUDE
        if self.nominal is not None:  # a parameter, or the value of a constant source
            syms = [s for s in expr.free_symbols if s.name == self.target]
            return expr.xreplace({s: s + b for s in syms})
        y = signal(self.target)
        if self.mode == "bias":  # a constant bias: the derivatives are unchanged
            return _offset_signal(expr, y, -b)
        if self.mode == "offset":
            return _offset_signal(expr, y, b)
        return _scale_signal(expr, y, 1 + b)


def _offset_signal(expr: sp.Expr, y: sp.Expr, offset: sp.Expr) -> sp.Expr:
    """``y(t)`` replaced by ``y(t) + offset`` outside its derivatives (a constant offset)."""
    ders = {d: sp.Dummy() for d in expr.atoms(sp.Derivative) if d.expr == y}
    out = expr.xreplace(ders).xreplace({y: y + offset})
    return out.xreplace({v: d for d, v in ders.items()})


def _scale_signal(expr: sp.Expr, y: sp.Expr, gain: sp.Expr) -> sp.Expr:
    """``y(t)`` and its derivatives multiplied by ``gain``."""
    ders = {d: sp.Dummy() for d in expr.atoms(sp.Derivative) if d.expr == y}
    out = expr.xreplace(ders).xreplace({y: gain * y})
    return out.xreplace({v: gain * d for d, v in ders.items()})


def _physical_range(el: object, nominal: float) -> tuple[float, float]:
    """Magnitudes of a change that keep a parameter of ``el`` on its nominal's side of 0.

    Resistances, capacitances, inertias and the moduli of transformers and gyrators are
    positive quantities in a physical model: a change that makes one of them zero or of the
    other sign is not a fault of that component, it is a different model.
    """
    if isinstance(el, R | C | I | TF | GY) and nominal != 0.0:
        return (-nominal, math.inf) if nominal > 0 else (-math.inf, -nominal)
    return (-math.inf, math.inf)


def hypotheses(arrs: ARRSet, ranges: Mapping[str, tuple[float, float]] | None = None):
    """Every single-fault hypothesis of an ARR set's signature matrix.

    Parameters
    ----------
    arrs : ARRSet
    ranges : mapping of str to (float, float), optional
        Physical ranges of parameter values (the value itself, not the change), e.g.
        ``{"Ra2": (1.0, 50.0)}``; they tighten the default (positive where the element's
        quantity is positive).

    Returns
    -------
    list of Hypothesis

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> [h.name for h in hypotheses(dc_motor_joint().arrs())][:4]
    ['U', 'U:gain', 'Ra', 'La']
    """
    bg = arrs.graph
    values = {}
    for a in arrs:
        values.update({s.name: v for s, v in a.values.items()})
    used = {s.name for a in arrs for s in a.residual.free_symbols}
    out: list[Hypothesis] = []
    for f in arrs.signature.faults:
        el = bg[f.element]
        if f.kind == "sensor":
            out.append(Hypothesis(f.name, "sensor", f.name, "bias"))
        elif f.kind == "actuator" and isinstance(el, Source) and el.input_signal is not None:
            u = el.input_signal
            out.append(Hypothesis(f.name, "actuator", u, "offset"))
            out.append(Hypothesis(f"{f.name}:gain", "actuator", u, "gain"))
        elif f.name in used:  # a parameter, or the value of a constant source
            if f.name not in values:
                continue
            nominal = float(values[f.name])
            phys = _physical_range(el, nominal)
            if ranges and f.name in ranges:
                lo, hi = (float(x) - nominal for x in ranges[f.name])
                phys = (max(phys[0], lo), min(phys[1], hi))
            kind = "actuator" if f.kind == "actuator" else "parameter"
            mode = "offset" if kind == "actuator" else "change"
            out.append(Hypothesis(f.name, kind, f.name, mode, nominal, phys))
    if ranges:
        unknown = set(ranges) - {h.name for h in out}
        if unknown:
            raise DerivationError(
                f"{arrs.model}: ranges name unknown parameter(s) {', '.join(sorted(unknown))}"
            )
    return out


@dataclass(frozen=True)
class Candidate:
    """One hypothesis tested on the window.

    Attributes
    ----------
    fault : str
        The hypothesis name (``"i2"``, ``"Ra2"``, ``"U2"``, ``"U2:gain"``; a pair
        ``"i2+Ra2"``).
    kind : str
        ``"sensor"``, ``"parameter"``, ``"actuator"`` (``"pair"`` for two faults).
    estimate : float
        The magnitude (bias, change of the parameter in its unit, offset, gain - 1).
    bound : (float, float) or None
        A guaranteed enclosure of the true magnitude, only where its assumptions were
        checked (see the module docstring).
    consistent : bool
    fit : float
        Mean of (r/a)^2 over every ARR and sample of the window, at the estimate.
    violation : float
        Fraction of the window's samples (all ARRs) left outside their bands.
    interval : (float, float) or None
        The magnitudes that keep every sample in its band (None when no magnitude does).
    arrs : tuple of str
        The ARRs sensitive to the hypothesis.
    reason : str
        Why an inconsistent hypothesis was ruled out.
    nominal : float or None
    estimates : tuple of float
        For a pair: both magnitudes.
    onset : float or None
        For a sensor bias or an input offset: the sample time its step fits best.
    """

    fault: str
    kind: str
    estimate: float
    bound: tuple[float, float] | None
    consistent: bool
    fit: float
    violation: float
    interval: tuple[float, float] | None
    arrs: tuple[str, ...]
    reason: str = ""
    nominal: float | None = None
    estimates: tuple[float, ...] = ()
    onset: float | None = None

    @property
    def relative(self) -> float | None:
        """The change relative to the nominal value (parameter changes only)."""
        return None if not self.nominal else self.estimate / self.nominal

    def to_json(self) -> dict[str, Any]:
        """``{"fault", "kind", "estimate", "bound", "consistent", "fit"}`` plus details."""
        return {
            "fault": self.fault,
            "kind": self.kind,
            "estimate": _finite(self.estimate),
            "bound": None if self.bound is None else [float(x) for x in self.bound],
            "consistent": self.consistent,
            "fit": _finite(self.fit),
            "violation": _finite(self.violation),
            "reason": self.reason,
        }

    def __str__(self) -> str:
        state = "consistent" if self.consistent else f"ruled out ({self.reason})"
        bound = "" if self.bound is None else f", guaranteed in [{self.bound[0]:.4g}, "
        bound += "" if self.bound is None else f"{self.bound[1]:.4g}]"
        head = f"{self.fault} ({self.kind}): {self.estimate:.4g}{bound}"
        return f"{head}, fit {self.fit:.3g}, {state}"


def _close(a, b, rtol: float) -> bool:
    """Numbers (or tuples of them, or None) equal to ``rtol`` relative; NaN equals NaN."""
    if a is None or b is None:
        return a is b
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_close(x, y, rtol) for x, y in zip(a, b, strict=True))
    if not (math.isfinite(a) and math.isfinite(b)):
        return a == b or (math.isnan(a) and math.isnan(b))
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class Diagnosis:
    """The verdict on one run, from its data alone.

    Attributes
    ----------
    status : {"healthy", "isolated", "ambiguous", "unexplained"}
    first_alarm_time : float or None
    onset_estimate : float or None
    window : (float, float) or None
        The samples isolation used.
    settled : bool
        Whether the window starts after the filters forgot the onset.
    candidates : list of Candidate
        Consistent ones first, each group best (smallest fit) first.
    fired : tuple of str
        The ARRs that left their band on the window.
    evaluation : Evaluation
    """

    status: str
    first_alarm_time: float | None
    onset_estimate: float | None
    window: tuple[float, float] | None
    settled: bool
    candidates: list[Candidate]
    fired: tuple[str, ...]
    evaluation: Evaluation = field(repr=False)

    @property
    def consistent(self) -> list[Candidate]:
        """The consistent candidates, best first."""
        return [c for c in self.candidates if c.consistent]

    @property
    def isolated(self) -> list[str]:
        """The fault's name when the verdict is ``isolated``, else an empty list."""
        return [self.consistent[0].fault] if self.status == "isolated" else []

    @property
    def best(self) -> Candidate | None:
        """The best consistent candidate (None when there is none)."""
        return self.consistent[0] if self.consistent else None

    def differences(self, other: Diagnosis, rtol: float = 1e-9) -> list[str]:
        """What differs between this diagnosis and ``other`` (empty when nothing does).

        The verdict, first alarm, settling and fired ARRs exactly; the onset and the
        window, and each candidate's estimate, bound, interval, violation and fit to
        ``rtol`` relative; the candidates' order, consistency, step time and reason
        exactly.  For comparing a fast path with a reference one.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> from bondgraph import ParameterChange, simulate
        >>> bg = dc_motor_joint()
        >>> fault = ParameterChange("Ra", factor=1.5, at=1.0)
        >>> dg = Diagnoser(bg.arrs())
        >>> run = simulate(bg, 2.0, {"U": 24.0}, 1000.0, faults=[fault])
        >>> dg(run).differences(dg.as_reference()(run))
        []
        """
        out = [k for k in ("status", "first_alarm_time", "settled", "fired")
               if getattr(self, k) != getattr(other, k)]
        out += [k for k in ("onset_estimate", "window")
                if not _close(getattr(self, k), getattr(other, k), rtol)]
        if [c.fault for c in self.candidates] != [c.fault for c in other.candidates]:
            return [*out, "candidates"]
        for a, b in zip(self.candidates, other.candidates, strict=True):
            if (a.consistent, a.onset, a.reason) != (b.consistent, b.onset, b.reason):
                out.append(f"{a.fault}: consistent, onset or reason")
            out += [f"{a.fault}: {k}"
                    for k in ("estimate", "bound", "interval", "violation", "fit", "estimates")
                    if not _close(getattr(a, k), getattr(b, k), rtol)]
        return out

    def to_json(self) -> dict[str, Any]:
        """The ``"diagnosis"`` object of the command line's JSON."""
        return {
            "status": self.status,
            "first_alarm_time": self.first_alarm_time,
            "onset_estimate": self.onset_estimate,
            "window": None if self.window is None else list(self.window),
            "candidates": [c.to_json() for c in self.candidates],
        }

    def __str__(self) -> str:
        if self.status == "healthy":
            return "healthy: no alarm"
        head = (
            f"{self.status}: first alarm at t = {self.first_alarm_time:.4g} s, onset "
            f"estimated at {self.onset_estimate:.4g} s"
        )
        lines = [head] + [f"  {c}" for c in self.candidates if c.consistent]
        return "\n".join(lines)


class _FilterPlan:
    """:func:`~bondgraph.evaluation.evaluate_expressions` with method ``"filter"`` of one ARR
    set and its extra expressions, the compiled set and raw evaluator kept between runs.

    ``evaluate_expressions`` builds its cache key from the expressions on every call (for
    the SCARA's 143 sensitivities ~40 ms of sympy printing, twice the evaluation itself):
    here the set compiled by the first call of a sample time and sampled signals is
    reused.  The raw inputs are those of ``evaluate_expressions`` (the interpolation bounds
    ``eps_<signal>`` of :func:`~bondgraph.evaluation.sampling_bounds`, the signals as
    sampled), the outputs the same bits (``tests/test_diagnosis_fast.py``).  Sets that
    need more (derivative-free nonlinear terms filtered as signals, derived signals) are
    left to ``evaluate_expressions`` (``ok`` is False for them).
    """

    def __init__(self, arrs: ARRSet, tau, params, extra, bounds: list | None = None) -> None:
        self.arrs, self.tau, self.params, self.extra = arrs, tau, params, extra
        self.max_order = _ev._max_order(arrs, (extra or {}).values())
        _, phis = _ev._lti_form(arrs)
        self.ok = not phis and not _ev.derived_signals(arrs)
        self._sets: dict[tuple, tuple] = {}
        # the signals sampling_bounds reads (those without a sensor bound): equal samples
        # give the same bounds (the rebanded data of a sensor bias changes a sensor only)
        bounded = {x.name for x in arrs.graph.of_type(_ev._sensor_type()) if x.bound}
        self._read = sorted({n for a in arrs for n in a.signals} - bounded)
        # the last sampling bounds, [(samples, bounds)] (shared by the plans of one set)
        self._bounds = [None] if bounds is None else bounds

    def _sampling(self, t: np.ndarray, signals) -> dict:
        """:func:`~bondgraph.evaluation.sampling_bounds` (those that enter), kept for the
        next call on equal samples (a function of the values alone)."""
        key = (t, *(signals.get(n) for n in self._read))
        last = self._bounds[0]
        if last is not None and len(last[0]) == len(key) and all(
            (x is None and y is None) or (
                x is not None and y is not None and np.array_equal(x, y)
            )
            for x, y in zip(last[0], key, strict=True)
        ):
            return last[1]
        samp = _ev.sampling_bounds(self.arrs, t, signals, causal=True)
        samp = {k: v for k, v in samp.items() if _ev._needs_sampling(k, {}, self.arrs)}
        self._bounds[0] = (key, samp)
        return samp

    def __call__(self, t: np.ndarray, signals) -> dict[str, np.ndarray]:
        arrs = self.arrs
        dt = check_time(t)
        samp = self._sampling(t, signals)
        key = (dt, tuple(samp))
        if key not in self._sets:
            _, est, es, _ = _ev._raw_inputs(
                arrs, t, signals, "filter", self.tau, None, self.max_order, self.params,
                self.extra, True,
            )
            self._sets[key] = (es, compile_raw(es, est), _ev.sampling_inputs(arrs, list(samp)))
        es, kernel, eps = self._sets[key]
        raw = {eps[s]: np.full(t.shape, v) for s, v in samp.items()}
        for sname in es.signals:
            if sname not in signals and sname not in raw:
                raise DataError(f"{arrs.model}: signal {sname!r} is missing from the data")
            raw.setdefault(sname, signals.get(sname))
        out, _ = kernel(dt, raw, startup=True, alarms=False)
        n = len(t)
        return {
            k: (np.broadcast_to(v, (n,)).copy() if np.shape(v) != (n,) else np.asarray(v))
            for k, v in out.items()
        }


class Diagnoser:
    """The diagnosis of an ARR set, compiled once, applied to many runs.

    Parameters
    ----------
    arrs : ARRSet
    method : str
        How derivatives are obtained (as for :meth:`ARRSet.evaluate`; default ``"auto"``).
    tau : float, optional
        The derivative filter's time constant.
    params : mapping, optional
        Parameter values overriding the nominal ones.
    ranges : mapping, optional
        Physical ranges of parameter values (see :func:`hypotheses`).
    max_violation : float
        Fraction of window samples a consistent hypothesis may leave outside the bands
        (default 0: every sample of every ARR inside its band, as the bounds promise).
    pairs : bool
        Try pairs of hypotheses when no single one is consistent.
    reference : bool
        Take the unoptimised search for a signal fault's step time (every trial's
        least-squares cost recomputed over every ARR), kept to test the default against:
        both give the same verdicts and intervals.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> dg = Diagnoser(dc_motor_joint().arrs())
    >>> len(dg.hypotheses)     # U offset and gain, 7 parameters, 2 sensor biases
    11
    """

    def __init__(
        self,
        arrs: ARRSet,
        *,
        method: str = "auto",
        tau: float | None = None,
        params: Mapping[str, float] | None = None,
        ranges: Mapping[str, tuple[float, float]] | None = None,
        max_violation: float = 0.0,
        pairs: bool = True,
        reference: bool = False,
    ) -> None:
        if not 0.0 <= max_violation < 1.0:
            raise DataError(f"max_violation must be in [0, 1), got {max_violation}")
        self.arrs = arrs
        self.method = method
        self.tau = tau
        self.params = dict(params or {})
        self.max_violation = float(max_violation)
        self.pairs = pairs
        self.reference = bool(reference)
        self.hypotheses = hypotheses(arrs, ranges)
        self._extra: dict[str, sp.Expr] = {}
        self._terms: dict[str, dict[str, tuple[str, str | None]]] = {}
        self._affine: dict[str, bool] = {}
        # signal faults (a sensor bias, an input offset): dr/dy^(k) per derivative order,
        # so that a step of the signal at a trial onset can be put through the filter
        self._partials: dict[str, dict[str, dict[int, str]]] = {}
        self._input_keys: dict[str, dict[str, str]] = {}
        self._estimator = None
        self._data = None
        self._steps: dict[tuple, dict] = {}
        self._window: tuple | None = None
        self._plans: dict[str, _FilterPlan] = {}
        #: Trials screened by the fast path and those computed exactly: the step-time
        #: search's costs (0, 1), the hull's intervals (2, 3).
        self.screened = [0, 0, 0, 0]
        self._evaluated: tuple | None = None
        for index, h in enumerate(self.hypotheses):
            if h.mode in ("bias", "offset") and h.nominal is None:
                sign = -1 if h.mode == "bias" else 1
                per_arr = {}
                for a in arrs:
                    parts = _partials(a.residual, h.target)
                    keys = {}
                    for k, expr in parts.items():
                        if expr != 0:
                            keys[k] = f"p{index}_{a.name}_{k}"
                            self._extra[keys[k]] = sign * expr
                    if keys:
                        per_arr[a.name] = keys
                self._partials[h.name] = per_arr
                if h.mode == "offset":
                    self._input_keys[h.target] = {a: k[0] for a, k in per_arr.items() if 0 in k}
            terms = {}
            affine = True
            for a in arrs:
                r = h.faulty(a.residual)
                if r == a.residual:
                    continue
                g = sp.diff(r, MAGNITUDE)
                gg = sp.diff(g, MAGNITUDE)
                g0 = g.xreplace({MAGNITUDE: 0})
                if g0 == 0:
                    continue
                key = f"g{index}_{a.name}"
                self._extra[key] = g0
                curv = None
                if gg != 0:
                    affine = False
                    curv = f"h{index}_{a.name}"
                    self._extra[curv] = gg.xreplace({MAGNITUDE: 0})
                terms[a.name] = (key, curv)
            if terms:
                self._terms[h.name] = terms
                self._affine[h.name] = affine
        self._numeric_gains = self._through_derived(arrs)
        self._by_name = {h.name: h for h in self.hypotheses}
        # parameter changes whose sensitivity is a sum of constant multiples of signals and
        # their derivatives: for a transient alarm their step goes through the filter too
        self._gated: dict[str, dict[str, list[tuple[str | None, int, float]]]] = {}
        values = {}
        for a in arrs:
            values.update(a.values)
        for h in self.hypotheses:
            if h.nominal is None or h.name not in self._terms or not self._affine.get(h.name):
                continue
            per_arr = {}
            for a in arrs:
                if a.name not in self._terms[h.name]:
                    continue
                terms = _linear_in_signals(self._extra[self._terms[h.name][a.name][0]], values)
                if terms is None:
                    per_arr = None
                    break
                per_arr[a.name] = terms
            if per_arr:
                self._gated[h.name] = per_arr
        # a hypothesis no ARR sees is not testable (a sensor seen only through its
        # derivative is: its step shows in the filtered derivative)
        self.hypotheses = [
            h for h in self.hypotheses if h.name in self._terms or self._partials.get(h.name)
        ]
        for h in self.hypotheses:
            self._terms.setdefault(h.name, {})
            self._affine.setdefault(h.name, True)

    def as_reference(self) -> Diagnoser:
        """This diagnoser on the reference path (``reference=True``), sharing what was
        derived and compiled (the hypotheses and their sensitivities), not the caches.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dg = Diagnoser(dc_motor_joint().arrs())
        >>> ref = dg.as_reference()
        >>> ref.reference, ref.hypotheses == dg.hypotheses
        (True, True)
        """
        ref = copy.copy(self)
        ref.reference = True
        ref._steps, ref._window, ref._plans, ref._evaluated = {}, None, {}, None
        ref._estimator = ref._data = None
        return ref

    # --------------------------------------------------------------------- evaluation
    def _outputs(self, data, extra, method, derivatives=None) -> tuple[np.ndarray, dict, str]:
        """``evaluate_expressions(self.arrs, data, ...)`` with ``extra``: through a kept
        :class:`_FilterPlan` where the method is the filter (not on the reference path)."""
        given = method
        if not self.reference and method in ("filter", "auto") and derivatives is None:
            from bondgraph.evaluation import _split_data

            t, signals, exact_d, run = _split_data(self.arrs, data)
            if method == "auto":
                noisy = run is None or any(b > 0 for b in run.sensor_bounds.values())
                method = "filter" if noisy or exact_d is None else "exact"
            key = "extra" if extra else "arrs"
            if method == "filter" and len(t) > 1:
                if key not in self._plans:
                    shared = next(iter(self._plans.values()))._bounds if self._plans else None
                    self._plans[key] = _FilterPlan(self.arrs, self.tau, self.params, extra,
                                                   shared)
                plan = self._plans[key]
                if plan.ok:
                    try:
                        return t, plan(t, signals), "filter"
                    except CodegenError as exc:
                        raise DataError(f"{self.arrs.model}: {exc}") from exc
        return evaluate_expressions(
            self.arrs, data, method=given, tau=self.tau, params=self.params, extra=extra,
            derivatives=derivatives,
        )

    def evaluate(self, data) -> Evaluation:
        """The ARRs on ``data``, as :meth:`__call__` evaluates them (the sensitivities too).

        Pass the result to :meth:`__call__` (``evaluation=``) with the same data to diagnose
        without evaluating again, e.g. when the alarms are also wanted on their own.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> from bondgraph import simulate
        >>> bg = dc_motor_joint()
        >>> run = simulate(bg, 1.0, {"U": 24.0}, 1000.0, seed=1)
        >>> dg = Diagnoser(bg.arrs())
        >>> ev = dg.evaluate(run)
        >>> dg(run, evaluation=ev).status
        'healthy'
        """
        found = self._evaluate(data)
        self._evaluated = (*found, data)
        return found[0]

    def _evaluate(self, data) -> tuple[Evaluation, dict[str, np.ndarray], float]:
        t, out, method = self._outputs(data, self._extra, self.method)
        names = self.arrs.names
        ev = Evaluation(
            t=t,
            residuals={a: out[f"r_{a}"] for a in names},
            thresholds={a: out[f"a_{a}"] for a in names},
            lower={a: out[f"lo_{a}"] for a in names},
            upper={a: out[f"hi_{a}"] for a in names},
            method=method,
        )
        est = None
        max_order = max((k for a in self.arrs for k in a.derivative_orders.values()), default=0)
        if method != "exact":
            dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
            est = derivative_estimator(method, self.tau, None, max_order, dt, self.arrs.model)
        # the filter's step responses depend on the method, tau, dt and the order only
        key = (method, self.tau, max_order, float(t[1] - t[0]) if len(t) > 1 else None, len(t) < 3)
        if self.reference or key not in self._steps:
            self._steps[key] = _step_responses(est, t, max_order)
        steps = self._steps[key]
        length = len(steps["data"][0])
        settle = float(t[min(len(t) - 1, length)] - t[0]) if est is not None else 0.0
        # the commanded inputs as sampled, for the jumps a controller makes at an onset
        signals = data.signals() if hasattr(data, "signals") else data
        wanted = set(self._input_keys) | {
            self._by_name[n].target for n in self._partials if self._by_name[n].mode == "bias"
        } | {
            y for per in self._gated.values() for terms in per.values() for y, _, _ in terms if y
        }
        raw = {u: np.asarray(signals[u], dtype=float) for u in wanted if u in signals}
        self._estimator = est
        self._data = (t, signals, getattr(data, "true_derivatives", None))
        if self._numeric_gains:
            self._fill_numeric_gains(out, ev.method)
        return ev, out, settle, (steps, raw)

    def _through_derived(self, arrs: ARRSet) -> dict[str, tuple[str, dict, dict]]:
        """Sensor biases that a derived signal reads (the encoders and motor speeds of a
        numeric rigid body): ``{hypothesis: (signal, terms, parts)}``.

        The compiled sensitivities differentiate the residual's own expression and cannot
        follow a bias through the numeric term (``tau_arm_q2`` depends on ``q2``).  For
        these hypotheses :meth:`_fill_numeric_gains` adds that path numerically, from the
        ARRs evaluated again with the signal moved: the whole ``dr/db`` of a constant bias
        for the settled window, and its part through the term (as a step seen through the
        filter's order-0 response) for a step at a trial onset.  The term is nonlinear in
        the signal and its transient is approximated, so such a hypothesis never gets a
        guaranteed bound.  ``terms`` and ``parts`` map each ARR to the keys of the new
        columns and to the compiled ones they add to.
        """
        from bondgraph.evaluation import derived_signals

        readers: dict[str, set[str]] = {}
        for d in derived_signals(arrs):
            exprs = [*d.inputs, *(getattr(getattr(d, "raw", None), "inputs", None) or ())]
            for x in exprs:
                for f in sp.sympify(x).atoms(sp.core.function.AppliedUndef):
                    readers.setdefault(f.func.__name__, set()).update(d.names)
        found: dict[str, tuple[str, dict, dict]] = {}
        for index, h in enumerate(self.hypotheses):
            if h.mode != "bias" or h.target not in readers:
                continue
            terms = self._terms.setdefault(h.name, {})
            parts = self._partials.setdefault(h.name, {})
            new_terms, new_parts = {}, {}
            for a in arrs:
                if not (a.name in terms or set(a.signals) & readers[h.target]):
                    continue
                old = terms[a.name][0] if a.name in terms else None
                terms[a.name] = (f"g{index}_{a.name}_n", None)
                new_terms[a.name] = (terms[a.name][0], old)
                keys = parts.setdefault(a.name, {})
                old0 = keys.get(0)
                keys[0] = f"p{index}_{a.name}_0n"
                new_parts[a.name] = (keys[0], old0, old)
            self._affine[h.name] = False
            found[h.name] = (h.target, new_terms, new_parts)
        return found

    #: Relative step of the numeric dr/db of a bias read by a derived signal.
    NUMERIC_STEP = 1e-6

    def _fill_numeric_gains(self, out: dict[str, np.ndarray], method: str) -> None:
        """The columns of :meth:`_through_derived`, by a one-sided difference: the ARRs
        evaluated with the signal moved by ``-step`` (``y -> y - b``)."""
        t, signals, derivatives = self._data
        base = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
        for target, terms, parts in self._numeric_gains.values():
            y = base[target]
            step = self.NUMERIC_STEP * max(1.0, float(np.max(np.abs(y))) if y.size else 1.0)
            moved = {"t": t, **base, target: y - step}
            _, o2, _ = evaluate_expressions(
                self.arrs, moved, method=method, tau=self.tau, params=self.params,
                derivatives=derivatives if method == "exact" else None,
            )
            zero = np.zeros(len(t))
            for a, (key, _old) in terms.items():
                out[key] = (np.asarray(o2[f"r_{a}"]) - np.asarray(out[f"r_{a}"])) / step
            for a, (key, old0, old) in parts.items():
                # the term's part: the whole dr/db less what the compiled one has of it
                through = out[terms[a][0]] - (out[old] if old else zero)
                out[key] = (out[old0] if old0 else zero) + through

    def _rebanded(self, h: Hypothesis, cand: Candidate, ev: Evaluation) -> Evaluation:
        """The bands of every ARR evaluated on the data with the bias taken out.

        A threshold depends on the signals (``Delta_Ra |i|``): for the true bias, the bands
        that hold are those of the true signal, ``y - b``, not of the biased one.  The
        residuals stay those of the data (the bias' effect on them is in the hypothesis).
        """
        t, signals, derivatives = self._data
        data = {"t": t}
        data.update({k: np.asarray(v, dtype=float) for k, v in signals.items()})
        m = int(np.searchsorted(t, cand.onset))
        y = data[h.target].copy()
        y[m:] -= cand.estimate
        data[h.target] = y
        _, out, method = self._outputs(
            data, None, ev.method, derivatives if ev.method == "exact" else None
        )
        names = ev.names
        return Evaluation(
            t=ev.t, residuals=ev.residuals,
            thresholds={a: out[f"a_{a}"] for a in names},
            lower={a: out[f"lo_{a}"] for a in names},
            upper={a: out[f"hi_{a}"] for a in names},
            method=method,
        )

    # ---------------------------------------------------------------------- diagnosis
    def __call__(
        self, data, *, start: float | None = None, evaluation: Evaluation | None = None
    ) -> Diagnosis:
        """Diagnose ``data`` (a Trajectory or a mapping of signals with ``"t"``).

        ``start``: ignore alarms before this time (e.g. a run-in the user trusts).
        ``evaluation``: what :meth:`evaluate` returned for the same ``data`` object just
        before (the data is then not evaluated again; otherwise it is).
        """
        last = self._evaluated
        self._evaluated = None
        if evaluation is not None and last is not None and last[0] is evaluation and (
            last[4] is data
        ):
            ev, out, settle, steps, _ = last
        else:
            ev, out, settle, steps = self._evaluate(data)
        t = ev.t
        names = ev.names
        tol = {a: BAND_TOLERANCE * (np.abs(ev.lower[a]) + np.abs(ev.upper[a]) + 1e-300)
               for a in names}
        outside = {
            a: (ev.residuals[a] < ev.lower[a] - tol[a]) | (ev.residuals[a] > ev.upper[a] + tol[a])
            for a in names
        }
        live = np.ones(t.shape, dtype=bool) if start is None else t >= start
        firsts = [int(np.flatnonzero(m & live)[0]) for m in outside.values() if (m & live).any()]
        if not firsts:
            return Diagnosis("healthy", None, None, None, True, [], (), ev)
        k_alarm = min(firsts)
        t_alarm = float(t[k_alarm])
        steps_data = steps[0]["data"][0]
        half_rise = int(np.argmax(steps_data >= 0.5)) if steps_data[-1] >= 0.5 else 0
        rise = int(np.argmax(steps_data >= 0.9)) if steps_data[-1] >= 0.9 else 0
        k_on = self._onset(ev, outside, k_alarm, settle, rise)
        onset = float(t[k_on])
        k0 = max(0, k_on - half_rise)  # steps are tried from a little before it
        k0_scan = max(0, k_on - rise)  # and for the bound, back to the 90 % rise
        w0 = t_alarm + settle
        window = t >= w0
        settled = int(window.sum()) >= MIN_WINDOW
        if not settled:
            window = t >= t_alarm
        span = (float(t[window][0]), float(t[-1])) if window.any() else (t_alarm, t_alarm)
        fired = tuple(a for a in names if (outside[a] & window).any())
        if not fired:
            # the alarm did not last into the settled window: look from the onset on
            window = t >= onset
            settled = False
            span = (onset, float(t[-1]))
            fired = tuple(a for a in names if (outside[a] & window).any())
        v0 = sum(int(np.count_nonzero(outside[a] & window)) for a in names)
        if v0 <= self.max_violation * int(window.sum()) * len(names):
            # no fault is needed to explain the window: a transient the models do not hold
            return Diagnosis("unexplained", t_alarm, onset, span, settled, [], fired, ev)
        transient = not settled
        cands = []
        for h in self.hypotheses:
            if h.name in self._partials:
                cands.append(self._stepped(h, ev, out, k0, k_alarm, tol, steps))
            elif transient and h.name in self._gated and self._estimator is not None:
                cands.append(self._gated_step(h, ev, out, k0, k_alarm, tol, steps))
            else:
                cands.append(self._single(h, ev, out, window, tol, settled))
        # a sensor bias' own bands: those of the signal with the bias taken out
        for i, (h, c) in enumerate(zip(self.hypotheses, cands, strict=True)):
            if h.mode == "bias" and c.onset is not None and (c.consistent or c.violation < 0.05):
                ev_b = self._rebanded(h, c, ev)
                tol_b = {
                    a: BAND_TOLERANCE * (np.abs(ev_b.lower[a]) + np.abs(ev_b.upper[a]) + 1e-300)
                    for a in names
                }
                cands[i] = self._stepped(h, ev_b, out, k0, k_alarm, tol_b, steps)
        consistent = sorted((c for c in cands if c.consistent), key=lambda c: c.fit)
        if not consistent and self.pairs:
            consistent = self._pairs(cands, ev, out, window, fired)
        others = sorted((c for c in cands if not c.consistent), key=lambda c: c.fit)
        if len(consistent) == 1:
            status = "isolated"
        elif consistent:
            status = "ambiguous"
        else:
            status = "unexplained"
        if status != "isolated":  # a bound is guaranteed only for an isolated fault
            consistent = [replace(c, bound=None) for c in consistent]
        elif consistent[0].bound is not None and consistent[0].fault in self._partials:
            # the step time is not known either: the bound is the hull over every trial
            # onset at which the step is consistent
            h = self._by_name[consistent[0].fault]
            consistent[0] = replace(
                consistent[0],
                bound=self._step_hull(h, ev, out, k0_scan, k_alarm, tol, steps,
                                      consistent[0].bound),
            )
        if consistent and consistent[0].onset is not None:
            onset = consistent[0].onset  # the best hypothesis' own step time
        return Diagnosis(
            status, t_alarm, onset, span, settled, consistent + others, fired, ev
        )

    def _onset(self, ev: Evaluation, outside, k_alarm: int, settle: float, back: int) -> int:
        """The sample where the rise to the alarm began: the last one before the alarm at
        which the ARRs firing then were inside half their band, then back along the rise
        while their ratio to the band keeps falling."""
        t = ev.t
        horizon = t <= t[k_alarm] + settle
        firing = [a for a, m in outside.items() if (m[k_alarm:] & horizon[k_alarm:]).any()]
        ratio = np.zeros(k_alarm + 1)
        for a in firing:
            r, lo, hi = (x[: k_alarm + 1] for x in (ev.residuals[a], ev.lower[a], ev.upper[a]))
            half = np.where(r >= 0, hi, -lo)
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(half > 0, np.abs(r) / half, np.where(r != 0, np.inf, 0.0))
            ratio = np.maximum(ratio, q)
        calm = np.flatnonzero(ratio <= ONSET_RATIO)
        k = int(calm[-1]) if calm.size else 0
        # then back along the rise: while the ratio keeps falling (at most `back` samples)
        stop = max(0, k - back)
        while k > stop and ratio[k - 1] < ratio[k]:
            k -= 1
        return k

    def _step_hull(self, h, ev, out, k0, k_alarm, tol, steps, found):
        """The hull of the consistent magnitudes over every trial step time and shape.

        Past the samples around the onset every trial's model is the same: the interval
        there is computed once and intersected with each trial's interval near the onset.
        """
        steps_, raw = steps
        parts = self._partials[h.name]
        shapes = ["data"] if h.mode == "bias" else list(SUBSAMPLE)
        jump = np.asarray(steps_[0.0][0]) - np.asarray(steps_["data"][0])
        n_all = len(ev.t)
        span = len(steps_["data"][0])
        stop = min(n_all, k_alarm + 2 * span + 2)
        lo, hi = found
        far_iv = (-math.inf, math.inf)
        if stop < n_all:
            far = np.zeros(n_all, dtype=bool)
            far[stop:] = True
            g = {a: _stepped_sensitivity(keys, out, steps_[shapes[0]], k_alarm, stop)
                 for a, keys in parts.items()}
            c = self._single(h, ev, out, far, tol, True, given=g)
            if c.interval is None or c.violation > 0.0:
                return found
            far_iv = c.interval
        near = np.zeros(n_all, dtype=bool)
        near[k0:stop] = True
        ms = list(range(max(k0, 1), k_alarm + 1))
        boxes = {}
        if not self.reference:
            for shape in shapes:
                boxes[shape] = self._hull_boxes(h, ev, out, near, tol, steps_[shape], ms, k0,
                                                stop, raw, jump)
        for i, m in enumerate(ms):
            for shape in shapes:
                shifted = h.mode == "bias" and m >= 2 and self._input_keys
                if boxes:
                    # the trial's interval lies in its box: skip it where the box, within
                    # the far part's interval, adds nothing to the hull (or is empty)
                    todo = []
                    for which in (0, 1) if shifted else (0,):
                        a_, b_ = boxes[shape][which][0][i], boxes[shape][which][1][i]
                        a_, b_ = max(a_, far_iv[0], h.physical[0]), min(b_, far_iv[1],
                                                                         h.physical[1])
                        if not (a_ > b_ or (lo <= a_ and b_ <= hi)):  # NaN: not skipped
                            todo.append(which)
                    self.screened[2] += 2 if shifted else 1
                    self.screened[3] += len(todo)
                    if not todo:
                        continue
                g = {a: _stepped_sensitivity(keys, out, steps_[shape], m, k0, stop)
                     for a, keys in parts.items()}
                shifts = [None]
                if shifted:
                    shifts.append(self._input_jumps(out, raw, jump, m, k0, stop))
                for which, shift in enumerate(shifts):
                    if boxes and which not in todo:
                        continue
                    if self.reference:
                        c = self._single(h, ev, out, near, tol, True, given=g, shift=shift)
                        found_iv = None if c.violation > 0.0 else c.interval
                    else:
                        found_iv = self._trial_interval(h, ev, out, near, tol, g, shift)
                    if found_iv is None:
                        continue
                    iv = (max(found_iv[0], far_iv[0]), min(found_iv[1], far_iv[1]))
                    if iv[0] <= iv[1]:
                        lo, hi = min(lo, iv[0]), max(hi, iv[1])
        return (lo, hi)

    #: Stride of the samples the hull's boxes are taken on (besides every other sample of
    #: each trial's response).
    HULL_STRIDE = 16

    def _hull_boxes(self, h, ev, out, near, tol, resp, ms, k0: int, stop: int, raw, jump):
        """Boxes ``(low, high)`` holding each trial's interval of :meth:`_step_hull`,
        without the inputs' jumps (``[0]``) and with them (``[1]``).

        On a subset of the window's samples (every other one of the trial's response,
        every :data:`HULL_STRIDE`-th of the rest): the trial's sensitivity and shifted
        residual (the same products and sums as :func:`_stepped_sensitivity` and
        :meth:`_input_jumps`: the same numbers), each sample's ends ``(lo - r) / g`` and
        ``(hi - r) / g``.  The exact interval's ends are the largest low and the smallest
        high end over *every* sample (a subset can only widen it), each computed as ``b +
        (lo - (r + g b)) / g`` at the least-squares b, which differs from ``(lo - r) / g``
        by rounding: at most a few eps times ``|b| + (|r| + |lo|) / |g| + |end|``, with
        ``|b| <= sqrt(sum r^2/s^2 / sum g^2/s^2)`` (Cauchy-Schwarz; the denominator summed
        over distinct samples of the subset is smaller, the numerator taken twice, with a
        bound of the jumps').  The box widens each end by 256 eps times that.  A sample with
        g = 0 outside its band leaves no magnitude (the exact test finds it too): the box
        is then empty.  NaN where a number is not finite (the trial is computed exactly).
        """
        parts = self._partials[h.name]
        r, lo, hi, scale = self._on_window(ev, near, tol)
        n = stop - k0
        ms = np.asarray(ms)
        st = ms - 1 - k0
        # per trial: every other sample of its response's span, every HULL_STRIDE-th
        # sample of the whole window
        span = max(len(x) for x in resp)
        near_step = st[:, None] + np.arange(0, 2 * span, 2)[None, :]
        every = np.arange(0, n, self.HULL_STRIDE)
        every = np.broadcast_to(every, (len(ms), len(every)))
        sub = np.clip(np.concatenate([near_step, every], axis=1), 0, n - 1)
        once = slice(near_step.shape[1], None)  # distinct samples: for the bound on |b|
        rel = sub - st[:, None]  # each sample's place in each trial's response
        eps = 64 * 4 * np.finfo(float).eps

        def placed(x: np.ndarray, tail: float) -> np.ndarray:
            """x placed at each trial's start: 0 before, ``tail`` after (the same values)."""
            v = x[np.clip(rel, 0, len(x) - 1)]
            return np.where(rel < 0, 0.0, np.where(rel < len(x), v, tail))

        g = {}
        for a, keys in parts.items():
            ga = np.zeros(sub.shape)
            for k, key in keys.items():
                rk = resp[k] if k < len(resp) else np.zeros(1)
                ga += out[key][k0:stop][sub] * placed(rk, 1.0 if k == 0 else 0.0)
            g[a] = ga
        total = sum(float(np.sum((r[a] / scale[a]) ** 2)) for a in parts)
        jr = placed(np.asarray(jump, dtype=float), 0.0)
        out_boxes = []
        for which in (0, 1):
            shift: dict[str, np.ndarray] = {}
            extra = np.zeros(len(ms))  # sum sh^2 / s^2 over the jumps' support (bounds b)
            if which:
                if not (h.mode == "bias" and self._input_keys):
                    out_boxes.append(None)
                    continue
                mm = np.maximum(ms, 2)
                for u, keys in self._input_keys.items():
                    y = raw.get(u)
                    if y is None:
                        continue
                    step = (y[mm] - y[mm - 1]) - (y[mm - 1] - y[mm - 2])
                    for a, key in keys.items():
                        add = out[key][k0:stop][sub] * step[:, None] * jr
                        shift[a] = shift[a] + add if a in shift else 0.0 + add
                        peak = np.abs(out[key][k0:stop]).max() / max(float(scale[a].min()),
                                                                     1e-300)
                        extra += (np.abs(step) * peak) ** 2 * float(np.sum(np.square(jump)))
                extra *= len(self._input_keys) + 1
            low_end = np.full(len(ms), -np.inf)
            high_end = np.full(len(ms), np.inf)
            den = np.zeros(len(ms))
            empty = np.zeros(len(ms), dtype=bool)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                for a in parts:
                    ra = r[a][sub] + shift[a] if a in shift else r[a][sub]
                    den += np.sum((g[a] ** 2 / scale[a][sub] ** 2)[:, once], axis=1)
                    zero = g[a] == 0
                    outside = (ra < lo[a][sub]) | (ra > hi[a][sub])
                    empty |= np.any(zero & outside, axis=1)
                    e1 = (lo[a][sub] - ra) / g[a]
                    e2 = (hi[a][sub] - ra) / g[a]
                    size = (np.abs(ra) + np.abs(lo[a][sub]) + np.abs(hi[a][sub])) / np.abs(g[a])
                    b_max = 2 * np.sqrt(2 * (total + extra) / den)
                    d = eps * (b_max[:, None] + size + np.abs(e1) + np.abs(e2))
                    low = np.where(zero, -np.inf, np.minimum(e1, e2) - d)
                    high = np.where(zero, np.inf, np.maximum(e1, e2) + d)
                    low_end = np.maximum(low_end, np.max(low, axis=1))
                    high_end = np.minimum(high_end, np.min(high, axis=1))
                b_max = 2 * np.sqrt(2 * (total + extra) / den)
            unsure = ~np.isfinite(b_max) | np.isnan(low_end) | np.isnan(high_end)
            low_end = np.where(empty, np.inf, low_end)
            high_end = np.where(empty, -np.inf, high_end)
            low_end[unsure & ~empty] = np.nan
            high_end[unsure & ~empty] = np.nan
            out_boxes.append((low_end, high_end))
        return out_boxes

    def _stepped(self, h: Hypothesis, ev, out, k0: int, k_alarm: int, tol, steps) -> Candidate:
        """A signal fault stepping at a trial onset between ``k0`` and the alarm.

        The step goes through the same filter as the data, so the window can start at the
        onset estimate: the filter's transient is part of the model, not skipped.
        """
        steps, raw = steps
        parts = self._partials[h.name]
        # a bias is in the samples; an input offset is a step the plant itself undergoes
        shapes = ["data"] if h.mode == "bias" else list(SUBSAMPLE)
        jump = [a - b for a, b in zip(steps[0.0][0], steps["data"][0], strict=True)]
        t = ev.t
        names = ev.names
        n_all = len(t)
        window = np.zeros(n_all, dtype=bool)
        window[k0:] = True
        # the step time and shape are chosen on the samples around the onset (the rest of
        # the window is the same for every trial), coarse first, then every sample near
        # the best coarse one
        span = len(steps["data"][0])
        local = slice(k0, min(n_all, k_alarm + 2 * span))
        scale = {a: _weights_scale(ev.thresholds[a][local]) for a in names}
        res = {a: ev.residuals[a][local] for a in names}
        cost_of = _CostOf(res, scale)
        jump_a = np.asarray(jump)
        tried: dict = {}

        def trial(m: int, shape):
            if not self.reference and (m, shape) in tried:  # the fine pass repeats three
                return tried[(m, shape)]
            g = {
                a: _stepped_sensitivity(keys, out, steps[shape], m, k0, local.stop)
                for a, keys in parts.items()
            }
            shifts = [None]
            if h.mode == "bias" and m >= 2 and self._input_keys:
                shifts.append(self._input_jumps(out, raw, jump_a, m, k0, local.stop))
            found = None
            for shift in shifts:
                if self.reference:
                    r = res if shift is None else {a: res[a] + shift.get(a, 0.0) for a in names}
                    cost = _least_squares_cost(g, r, scale)
                else:
                    cost = cost_of(g, shift)
                if cost is None:
                    continue
                if found is None or cost < found[0]:
                    found = (cost, m, shape, shift)
            tried[(m, shape)] = found
            return found

        screen = None
        if not self.reference:
            screen = _TrialScreen(self, h, out, k0, local.stop, cost_of, raw, jump_a)

        def chosen(ms) -> set | None:
            """The trials of ``ms`` the search may take (all on the reference path): not
            those that cost more than another one for sure (:class:`_TrialScreen`)."""
            if screen is None:
                return None
            found = {}
            for shape in shapes:
                costs = screen.costs(steps[shape], list(ms))
                for i, m in enumerate(ms):
                    found[(m, shape)] = [(costs[0][i], costs[1][i]), (costs[2][i], costs[3][i])]
            tau = min((c + e for items in found.values() for c, e in items
                       if math.isfinite(c)), default=math.inf)
            keep = {key for key, items in found.items()
                    if any(math.isnan(c) or c - e <= tau for c, e in items[:1])
                    or (math.isfinite(items[1][0]) and items[1][0] - items[1][1] <= tau)}
            self.screened[0] += len(found)
            self.screened[1] += len(keep)
            return keep

        step = max(1, (k_alarm - k0) // 12)
        coarse = range(k0, k_alarm + 1, step)
        kept = chosen(coarse)
        best = None
        for m in coarse:
            for shape in shapes:
                if kept is not None and (m, shape) not in kept:
                    continue
                found = trial(m, shape)
                if found is not None and (best is None or found[0] < best[0]):
                    best = found
        if best is not None and step > 1:
            fine = range(max(k0, best[1] - step), min(k_alarm, best[1] + step) + 1)
            kept = chosen(fine)
            for m in fine:
                for shape in shapes:
                    if kept is not None and (m, shape) not in kept:
                        continue
                    found = trial(m, shape)
                    if found is not None and found[0] < best[0]:
                        best = found
        if best is not None:  # the whole window for the chosen step
            _, m, shape, shift = best
            g = {
                a: _stepped_sensitivity(keys, out, steps[shape], m, k0)
                for a, keys in parts.items()
            }
            if shift is not None:
                shift = self._input_jumps(out, raw, np.asarray(jump), m, k0)
            best = (best[0], m, g, shift)
        if best is None:
            return Candidate(h.name, h.kind, 0.0, None, False, math.inf, 1.0, None,
                             tuple(parts), "no trace on the window", h.nominal)
        _, m, g, shift = best
        cand = self._single(h, ev, out, window, tol, True, given=g, shift=shift)
        note = f"step at t = {t[m]:.4g} s" + (", inputs stepped with it" if shift else "")
        return replace(cand, reason=cand.reason or note, onset=float(t[m]))

    def _gated_step(
        self, h: Hypothesis, ev, out, k0: int, k_alarm: int, tol, steps
    ) -> Candidate:
        """A parameter that steps at a trial onset, for an alarm that is only a transient.

        With ``theta -> theta_n + b H(t - t_s)`` in an ARR whose theta-part is
        ``theta sum c_jm y_j^(m)``, the filtered residual moves by
        ``b sum c_jm s^m F[H y_j]``: each signal gated at the trial onset goes through the
        filter (``s^m`` of the gated signal reads a storage element's law as
        d(theta y)/dt, its state continuous across the change, as the plant's is).
        """
        _, raw = steps
        t = ev.t
        n_all = len(t)
        est = self._estimator
        per_arr = self._gated[h.name]
        order = max(m for terms in per_arr.values() for _, m, _ in terms)
        near = {y for a in self.arrs if a.name in per_arr for y in a.signals}
        names = ev.names

        def sensitivity(m: int, stop: int) -> dict[str, np.ndarray]:
            lo = max(0, m - 1)
            cache: dict[str | None, list[np.ndarray]] = {}
            g = {}
            for a, terms in per_arr.items():
                out = np.zeros(stop - k0)
                for y, k, c in terms:
                    if y not in cache:
                        base = np.ones(stop - lo) if y is None else raw[y][lo:stop].copy()
                        base[: m - lo] = 0.0
                        cache[y] = est.derivatives(t[lo:stop], base, order, name=str(y))
                    seg = cache[y][k][max(0, k0 - lo) :]
                    out[max(0, lo - k0) :] += c * seg
                g[a] = out
            return g

        span = len(steps[0]["data"][0])
        stop = min(n_all, k_alarm + 2 * span)
        scale = {a: _weights_scale(ev.thresholds[a][k0:stop]) for a in names}
        res = {a: ev.residuals[a][k0:stop] for a in names}
        best = None
        step = max(1, (k_alarm - k0) // 12)
        tried: set[int] = set()

        def consider(m: int):
            nonlocal best
            if m in tried or m < 1:
                return
            tried.add(m)
            g = sensitivity(m, stop)
            for theta in (None, *SUBSAMPLE):
                shift = (
                    None if theta is None
                    else self._signal_jumps(out, raw, steps[0], theta, m, k0, stop, near)
                )
                r = res if not shift else {a: res[a] + shift.get(a, 0.0) for a in names}
                cost = _least_squares_cost(g, r, scale)
                if cost is None:
                    continue
                if best is None or cost < best[0]:
                    best = (cost, m, theta)

        for m in range(k0, k_alarm + 1, step):
            consider(m)
        if best is not None and step > 1:
            for m in range(max(k0, best[1] - step), min(k_alarm, best[1] + step) + 1):
                consider(m)
        if best is None:
            return Candidate(h.name, h.kind, 0.0, None, False, math.inf, 1.0, None,
                             tuple(per_arr), "no trace on the window", h.nominal)
        _, m, theta = best
        g = sensitivity(m, n_all)
        shift = (
            None if theta is None
            else self._signal_jumps(out, raw, steps[0], theta, m, k0, n_all, near)
        )
        window = np.zeros(n_all, dtype=bool)
        window[k0:] = True
        cand = self._single(h, ev, None, window, tol, False, given=g, shift=shift)
        note = f"step at t = {t[m]:.4g} s through the filter" + (
            ", signals jumping with it" if shift else ""
        )
        return replace(cand, reason=cand.reason or note, onset=float(t[m]))

    def _input_jumps(
        self, out, raw, jump, m: int, k0: int, stop: int | None = None
    ) -> dict[str, np.ndarray]:
        """How the residuals move if every commanded input's jump at sample m was a step
        at t_m (a controller reacting to the sensor's step) rather than the ramp between
        samples that the filter assumes."""
        shift: dict[str, np.ndarray] = {}
        stop = len(next(iter(out.values()))) if stop is None else stop
        n = stop - k0
        start = m - 1 - k0
        for u, keys in self._input_keys.items():
            y = raw.get(u)
            if y is None:
                continue
            step = (y[m] - y[m - 1]) - (y[m - 1] - y[m - 2])  # beyond the local trend
            if step == 0.0:
                continue
            resp = np.zeros(n)
            lo = max(0, start)
            seg = min(len(jump) - (lo - start), n - lo)
            if seg <= 0:
                continue
            resp[lo : lo + seg] = jump[lo - start : lo - start + seg]
            for a, key in keys.items():
                shift[a] = shift.get(a, 0.0) + out[key][k0:stop] * step * resp
        return shift

    def _signal_jumps(
        self, out, raw, steps, theta: float, m: int, k0: int, stop: int, only: set[str]
    ) -> dict[str, np.ndarray]:
        """How the residuals move if the measured signals (and the commanded inputs) that
        jump at sample m jumped physically at ``t_m - theta dt`` rather than along the ramp
        between samples that the filter assumes: a storage element's flow or effort jumps
        when its parameter steps with its state continuous.  Only the signals in ``only``
        (those of the ARRs the parameter is in) may jump: a change elsewhere cannot make
        them jump."""
        jumps = [np.asarray(a - b) for a, b in zip(steps[theta], steps["data"], strict=True)]
        shift = self._input_jumps(out, raw, jumps[0], m, k0, stop)
        n = stop - k0
        start = m - 1 - k0
        for name, per_arr in self._partials.items():
            h = self._by_name[name]
            y = raw.get(h.target) if h.mode == "bias" and h.target in only else None
            if y is None or m < 2:
                continue
            step = (y[m] - y[m - 1]) - (y[m - 1] - y[m - 2])
            if step == 0.0:
                continue
            for a, keys in per_arr.items():
                for k, key in keys.items():
                    resp = np.zeros(n)
                    lo = max(0, start)
                    seg = min(len(jumps[k]) - (lo - start), n - lo)
                    if seg <= 0:
                        continue
                    resp[lo : lo + seg] = jumps[k][lo - start : lo - start + seg]
                    # the bias keys hold -dr/dy^(k)
                    shift[a] = shift.get(a, 0.0) - out[key][k0:stop] * step * resp
        return shift

    def _on_window(self, ev: Evaluation, w: np.ndarray, tol) -> tuple[dict, dict, dict, dict]:
        """The residuals, the bands widened by ``tol`` and the least-squares scales on the
        window ``w``: kept for the next call on the same (unchanged) objects, as every
        hypothesis is tried on one window and every trial step of a hull on another."""
        last, last_w = self._window, w
        if not self.reference and last is not None and last[0] is ev and last[1] is w and (
            last[2] is tol
        ):
            return last[3]
        names = ev.names
        w = w if self.reference else _as_slice(w)
        found = (
            {a: ev.residuals[a][w] for a in names},
            {a: ev.lower[a][w] - tol[a][w] for a in names},
            {a: ev.upper[a][w] + tol[a][w] for a in names},
            {a: _weights_scale(ev.thresholds[a][w]) for a in names},
        )
        # per ARR, on the unshifted residuals: samples outside the band, sum of (r/s)^2
        self._window = (ev, last_w, tol, found, w, {})
        return found

    def _setup(self, h: Hypothesis, ev, out, window, tol, given=None, shift=None):
        """(r, lo, hi, scale, terms, g, c2, b) of hypothesis h on the window: the data, the
        bands, the sensitivities and the weighted least-squares magnitude."""
        names = ev.names
        w = window
        r, lo, hi, scale = self._on_window(ev, w, tol)
        if shift and self.reference:
            r = {a: r[a] + shift.get(a, 0.0) for a in names}
        elif shift:  # r + 0.0 is r (but for the sign of a zero, which no test reads)
            r = {a: r[a] + shift[a] if a in shift else r[a] for a in names}
        if given is not None:
            terms = {a: (None, None) for a in given}
            g = given
            c2 = {a: None for a in given}
        else:
            w = w if self.reference else self._window[4]  # the slice _on_window took
            terms = self._terms[h.name]
            g = {a: out[k][w] for a, (k, _) in terms.items()}
            c2 = {a: (0.5 * out[c][w] if c else None) for a, (_, c) in terms.items()}
        # weighted least squares, refined by Newton steps where r is not affine in b
        b = 0.0
        affine = given is not None or self._affine[h.name]
        for _ in range(1 if affine else 6):
            num = den = 0.0
            for a in terms:
                ga = g[a] + (2 * c2[a] * b if c2[a] is not None else 0.0)
                ra = r[a] + g[a] * b + (c2[a] * b * b if c2[a] is not None else 0.0)
                num += float(np.sum(ga * ra / scale[a] ** 2))
                den += float(np.sum(ga * ga / scale[a] ** 2))
            if den == 0.0 or not math.isfinite(den):
                break
            step = -num / den
            b += step
            if abs(step) <= 1e-12 * max(1.0, abs(b)):
                break
        return r, lo, hi, scale, terms, g, c2, b

    def _trial_interval(self, h: Hypothesis, ev, out, window, tol, given, shift=None):
        """``c.interval`` of ``c = self._single(...)`` when ``c.violation`` is 0, else None.

        The same magnitude and sample bounds as :meth:`_single` (:func:`_arr_bounds`), to
        the bit, without what only an inconsistent or reported candidate needs (the sweep
        for the most samples, the fit, the worst ARR); it stops at the first ARR that leaves
        no magnitude (the bounds met so far already exclude each other, or a sample no
        magnitude brings inside): :meth:`_single` finds no interval there either.
        """
        r, lo, hi, _, terms, g, c2, b = self._setup(h, ev, out, window, tol, given, shift)
        top, bottom = [], []
        for a in ev.names:
            if a not in terms:
                if np.any((r[a] < lo[a]) | (r[a] > hi[a])):
                    return None
                continue
            low, high, fixed = _arr_bounds(g[a], c2[a], r[a], lo[a], hi[a], b)
            if fixed:
                return None
            if low.size:
                top.append(np.max(low))
                bottom.append(np.min(high))
                if top[-1] > bottom[-1] or max(top) > min(bottom):
                    return None
        lo_p, hi_p = h.physical
        if not top:
            return (max(lo_p, -math.inf), min(hi_p, math.inf))
        return _feasible(float(np.max(top)), float(np.min(bottom)), lo_p, hi_p)

    def _single(
        self, h: Hypothesis, ev, out, window, tol, settled: bool, given=None, shift=None
    ) -> Candidate:
        names = ev.names
        n = int(window.sum())
        r, lo, hi, scale, terms, g, c2, b = self._setup(h, ev, out, window, tol, given, shift)
        affine = given is not None or self._affine[h.name]
        # set membership: each sample bounds b (linearised at b where not affine)
        fixed_out = 0  # samples outside their band whatever b is
        lows, highs = [], []
        # the ARRs the hypothesis leaves alone give the same numbers to every hypothesis
        # on this window (without a shift): counted once
        alone = self._window[5] if not (shift or self.reference) else None
        for a in names:
            if a not in terms:
                fixed_out += _alone(alone, a, r, lo, hi, scale)[0]
                continue
            low, high, fixed = _arr_bounds(g[a], c2[a], r[a], lo[a], hi[a], b)
            fixed_out += fixed
            lows.append(low)
            highs.append(high)
        lows_a = np.concatenate(lows) if lows else np.zeros(0)
        highs_a = np.concatenate(highs) if highs else np.zeros(0)
        total = n * len(names)
        lo_p, hi_p = h.physical
        # the magnitude itself is needed only where it may become the estimate
        point = self.reference or self.max_violation > 0.0
        best_b, best_in, feas = _max_consensus(lows_a, highs_a, lo_p, hi_p, point)
        # outside: the sample intervals the best magnitude misses, and the samples no
        # magnitude brings inside (insensitive ARRs outside their band, g = 0 outside)
        violation = max(0.0, (lows_a.size - best_in + fixed_out) / total)
        estimate = b
        interval = feas
        if interval is not None:
            estimate = min(max(b, interval[0]), interval[1])
        elif best_b is not None and violation <= self.max_violation:
            estimate = best_b
        reason = ""
        physical_ok = lo_p < estimate < hi_p or (lo_p == -math.inf and hi_p == math.inf)
        if not (lo_p < estimate < hi_p):
            physical_ok = False
        consistent = violation <= self.max_violation and physical_ok
        if not physical_ok:
            value = (h.nominal or 0.0) + estimate
            reason = f"{h.target} would be {value:.4g}: not physical"
        elif not consistent:
            worst = _worst_arr(names, terms, r, lo, hi, g, c2, estimate, alone, scale)
            reason = f"{100 * violation:.2g} % of the samples outside, most in {worst}"
        fit = _fit(names, terms, r, scale, g, c2, estimate, alone, lo, hi)
        bound = None
        if consistent and settled and interval is not None and affine and (
            fixed_out == 0 and violation == 0.0
        ) and h.name not in self._numeric_gains:
            bound = interval
        return Candidate(
            h.name, h.kind, float(estimate), bound, bool(consistent), fit, float(violation),
            interval, tuple(terms), reason, h.nominal,
        )

    def _pairs(self, cands, ev, out, window, fired) -> list[Candidate]:
        """Pairs of hypotheses fitted jointly, kept when consistent (least-squares test)."""
        names = ev.names
        w = window
        n = int(w.sum())
        by_name = {h.name: h for h in self.hypotheses}
        fired_set = set(fired)
        # a pair must cover the ARRs that fired; each member must touch one of them
        useful = [c for c in cands if set(c.arrs) & fired_set]
        useful.sort(key=lambda c: c.fit)
        useful = useful[:16]
        out_c = []
        r = {a: ev.residuals[a][w] for a in names}
        scale = {a: _weights_scale(ev.thresholds[a][w]) for a in names}
        for c1, c2 in combinations(useful, 2):
            if by_name[c1.fault].target == by_name[c2.fault].target:
                continue
            if not fired_set <= set(c1.arrs) | set(c2.arrs):
                continue
            t1, t2 = self._terms[c1.fault], self._terms[c2.fault]
            A = np.zeros((2, 2))
            y = np.zeros(2)
            for a in set(t1) | set(t2):
                g1 = out[t1[a][0]][w] if a in t1 else np.zeros(n)
                g2 = out[t2[a][0]][w] if a in t2 else np.zeros(n)
                s2 = scale[a] ** 2
                A += [[np.sum(g1 * g1 / s2), np.sum(g1 * g2 / s2)],
                      [np.sum(g1 * g2 / s2), np.sum(g2 * g2 / s2)]]
                y -= [np.sum(g1 * r[a] / s2), np.sum(g2 * r[a] / s2)]
            try:
                b1, b2 = np.linalg.solve(A, y)
            except np.linalg.LinAlgError:
                continue
            h1, h2 = by_name[c1.fault], by_name[c2.fault]
            if not (h1.physical[0] < b1 < h1.physical[1] and h2.physical[0] < b2 < h2.physical[1]):
                continue
            bad = 0
            fit = 0.0
            for a in names:
                ra = r[a].copy()
                if a in t1:
                    ra += b1 * out[t1[a][0]][w]
                if a in t2:
                    ra += b2 * out[t2[a][0]][w]
                lo, hi = ev.lower[a][w], ev.upper[a][w]
                bad += int(np.count_nonzero((ra < lo) | (ra > hi)))
                fit += float(np.sum((ra / scale[a]) ** 2))
            violation = bad / (n * len(names))
            if violation <= self.max_violation:
                out_c.append(
                    Candidate(
                        f"{c1.fault}+{c2.fault}", "pair", float(b1), None, True,
                        fit / (n * len(names)), violation, None,
                        tuple(sorted(set(t1) | set(t2))), "", None, (float(b1), float(b2)),
                    )
                )
        return sorted(out_c, key=lambda c: c.fit)


def _linear_in_signals(expr: sp.Expr, values) -> list[tuple[str | None, int, float]] | None:
    """``expr`` as ``sum c_jm y_j^(m)`` (+ a constant, signal None) with numeric c, or None
    when it is not linear in the signals with constant coefficients."""
    e = expr.xreplace({k: sp.Float(v) for k, v in values.items()})
    atoms = []
    for d in e.atoms(sp.Derivative):
        f = d.expr
        if isinstance(f, sp.core.function.AppliedUndef):
            atoms.append((f.func.__name__, int(d.derivative_count), d))
    for f in e.atoms(sp.core.function.AppliedUndef):
        atoms.append((f.func.__name__, 0, f))
    dummies = {atom: sp.Dummy() for _, _, atom in atoms}
    # derivatives first, so that y(t) inside Derivative(y(t), t) is not replaced alone
    ders = {a: d for a, d in dummies.items() if isinstance(a, sp.Derivative)}
    plain = {a: d for a, d in dummies.items() if not isinstance(a, sp.Derivative)}
    e = e.xreplace(ders).xreplace(plain)
    out: list[tuple[str | None, int, float]] = []
    rest = e
    for name, m, atom in atoms:
        c = sp.diff(e, dummies[atom])
        if c.free_symbols:
            return None
        try:
            out.append((name, m, float(c)))
        except TypeError:
            return None
        rest = rest - c * dummies[atom]
    rest = sp.expand(rest)
    if rest.free_symbols:
        return None
    if rest != 0:
        try:
            out.append((None, 0, float(rest)))
        except TypeError:
            return None
    return out


def _least_squares_cost(g, r, scale) -> float | None:
    """sum over every ARR of ((r + b g) / scale)^2 at the weighted least-squares b (ARRs
    without g keep r); None when g leaves no trace."""
    num = sum(float(np.sum(g[a] * r[a] / scale[a] ** 2)) for a in g)
    den = sum(float(np.sum(g[a] ** 2 / scale[a] ** 2)) for a in g)
    if den <= 0.0 or not math.isfinite(den):
        return None
    b = -num / den
    return sum(
        float(np.sum(((r[a] + (b * g[a] if a in g else 0.0)) / scale[a]) ** 2)) for a in r
    )


class _TrialScreen:
    """Every trial step time's least-squares cost at once, with a bound on its error, to
    leave out of :meth:`Diagnoser._stepped`'s search the trials that cannot be chosen.

    A trial's cost is ``sum_a sum_j ((r_j + sh_j + b g_j) / s_j)^2`` at its least-squares
    ``b``, that is ``R - num^2 / den`` with ``R = sum (r + sh)^2 / s^2``, ``num = sum g (r +
    sh) / s^2``, ``den = sum g^2 / s^2``.  Past each trial's response (a filter's step
    response of ``span`` samples, then 1 or 0) these sums are suffix sums, before it the
    terms are 0, and on it they are products with the response: so each is one short dot
    product per trial instead of a pass over the window.  The value differs from the exact
    cost (:class:`_CostOf`, a pass over the window) by rounding only: both are within
    ``n eps (R + num^2 / den)`` times a small factor of the true one (n samples; the sums
    of products bounded by Cauchy-Schwarz, ``|num| <= sqrt(R den)``), and :data:`margin`
    takes 64 times that.  A trial whose cost minus its margin exceeds some trial's cost
    plus its margin costs more than that trial exactly, so the search, which takes the
    first trial of least cost, never takes it: only the others are costed exactly.
    """

    #: Factor on n eps in the margin (the rounding above is a few n eps at most).
    SAFETY = 64.0

    def __init__(self, dg: Diagnoser, h: Hypothesis, out, k0: int, stop: int, cost_of,
                 raw, jump) -> None:
        self.parts = dg._partials[h.name]
        self.k0, self.n = k0, stop - k0
        self.cost_of, self.raw = cost_of, raw
        self.jump = np.asarray(jump, dtype=float)
        self.out = {key: out[key][k0:stop] for keys in self.parts.values()
                    for key in keys.values()}
        self.inputs = {}
        if h.mode == "bias" and dg._input_keys:
            self.inputs = {u: keys for u, keys in dg._input_keys.items() if raw.get(u) is not None}
            for keys in self.inputs.values():
                self.out.update({key: out[key][k0:stop] for key in keys.values()})
        self.eps = self.SAFETY * max(self.n, 1) * np.finfo(float).eps

    def _dots(self, x: np.ndarray, starts: np.ndarray, weights: np.ndarray):
        """``sum_i x[st + i] weights[i]`` for each start st >= -1 (x is 0 outside), and
        the same of the absolute values (for the margin)."""
        m = len(weights)
        pad = np.concatenate([np.zeros(1), x, np.zeros(m)])
        win = np.lib.stride_tricks.sliding_window_view(pad, m)[starts + 1]
        return win @ weights, np.abs(win) @ np.abs(weights)

    @staticmethod
    def _suffix(x: np.ndarray, at: np.ndarray):
        """``sum_{j >= at} x[j]`` for each at (clipped to the samples), and of |x|."""
        out = []
        for v in (x, np.abs(x)):
            suf = np.concatenate([np.cumsum(v[::-1])[::-1], np.zeros(1)])
            out.append(suf[np.clip(at, 0, len(x))])
        return out

    def _sum(self, x, st, weights, tail, at):
        """dot over the response plus ``tail`` times the suffix sum, and its magnitude."""
        d, dm = self._dots(x, st, weights)
        if tail:
            sv, sm = self._suffix(x, at)
            return d + tail * sv, dm + abs(tail) * sm
        return d, dm

    def costs(self, resp, ms) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(cost, margin, cost with the inputs' jumps, its margin)`` per step time.

        NaN where a cost may not be defined (its ``den`` not clear of its rounding): such
        a trial is costed exactly; the jumps' cost is +inf where no input jumps (the trial
        is then costed as without: never taken), NaN without inputs to jump.
        """
        ms = np.asarray(ms)
        st = ms - 1 - self.k0
        res, scale2, alone = self.cost_of.res, self.cost_of.scale2, self.cost_of.alone
        orders = {k for keys in self.parts.values() for k in keys}
        length = max([len(resp[k]) if k < len(resp) else 1 for k in orders]
                     + [len(self.jump)])
        ext = {}  # each order's response over [0, length) (its tail after it), the tail
        for k in orders:
            r = resp[k] if k < len(resp) else np.zeros(1)
            tail = 1.0 if k == 0 else 0.0
            ext[k] = (np.concatenate([r, np.full(length - len(r), tail)]), tail)
        jump = np.concatenate([self.jump, np.zeros(length - len(self.jump))])
        after = st + length
        zeros = np.zeros(len(ms))
        num, num_m, den, den_m = zeros.copy(), zeros.copy(), zeros.copy(), zeros.copy()
        total = sum(alone.values())  # sum (r/s)^2 over every ARR: those of the exact cost
        cross = {}  # per ARR in g and input u: sum g o_u J / s^2
        for a, keys in self.parts.items():
            w = res[a] / scale2[a]
            for k, key in keys.items():
                o = self.out[key]
                sk, tk = ext[k]
                v, vm = self._sum(o * w, st, sk, tk, after)
                num, num_m = num + v, num_m + vm
                for k2, key2 in keys.items():
                    sl, tl = ext[k2]
                    v, vm = self._sum(o * self.out[key2] / scale2[a], st, sk * sl, tk * tl,
                                      after)
                    den, den_m = den + v, den_m + vm
            for u, ukeys in self.inputs.items():
                if a in ukeys:
                    ou = self.out[ukeys[a]] / scale2[a]
                    parts = [self._dots(self.out[key] * ou, st, ext[k][0] * jump)
                             for k, key in keys.items()]
                    cross[(a, u)] = (sum(x for x, _ in parts), sum(x for _, x in parts))
        eps = self.eps
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ok = np.isfinite(den) & (den > 2 * eps * den_m)
            cost, margin = self._cost(total, total, num, num_m, den, den_m, ok)
        if not self.inputs:
            nan = np.full(len(ms), np.nan)
            return cost, margin, nan, nan
        # the inputs' jumps: sh = sum_u c_u o_u J(j - st), c_u the jump beyond the trend
        mm = np.maximum(ms, 2)
        c = {}
        for u in self.inputs:
            y = self.raw[u]
            c[u] = np.where(ms >= 2, (y[mm] - y[mm - 1]) - (y[mm - 1] - y[mm - 2]), 0.0)
        moved = np.zeros(len(ms), dtype=bool)
        for cu in c.values():
            moved |= cu != 0.0
        total2, total2_m = np.full(len(ms), total), np.full(len(ms), total)
        num2, num2_m = num.copy(), num_m.copy()
        for a in {a for keys in self.inputs.values() for a in keys}:
            us = [u for u, keys in self.inputs.items() if a in keys]
            w = res[a] / scale2[a]
            for u in us:
                ou = self.out[self.inputs[u][a]]
                x, xm = self._dots(ou * w, st, jump)
                total2, total2_m = total2 + 2 * c[u] * x, total2_m + 2 * np.abs(c[u]) * xm
                for v in us:
                    ov = self.out[self.inputs[v][a]]
                    y2, ym = self._dots(ou * ov / scale2[a], st, jump * jump)
                    total2 = total2 + c[u] * c[v] * y2
                    total2_m = total2_m + np.abs(c[u] * c[v]) * ym
                if (a, u) in cross:
                    z, zm = cross[(a, u)]
                    num2, num2_m = num2 + c[u] * z, num2_m + np.abs(c[u]) * zm
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            cost2, margin2 = self._cost(total2, total2_m, num2, num2_m, den, den_m, ok)
        cost2[~moved] = np.inf
        return cost, margin, cost2, margin2

    def _cost(self, total, total_m, num, num_m, den, den_m, ok):
        """``total - num^2 / den`` and its margin: 64 n eps times the magnitudes summed,
        carried through the quotient (first order, ``den`` clear of its own error)."""
        eps = self.eps
        fit = num * num / den
        cost = total - fit
        d_low = den - eps * den_m  # > den / 2 where ok
        err_fit = (2 * np.abs(num) * eps * num_m + fit * eps * den_m) / d_low
        margin = eps * (total_m + np.abs(fit)) + 2 * err_fit + 1e-300
        bad = ~ok | ~np.isfinite(cost) | ~np.isfinite(margin)
        return np.where(bad, np.nan, cost), np.where(bad, np.nan, margin)


class _CostOf:
    """:func:`_least_squares_cost` of many trials on the same residuals and scales, to the
    bit: the terms of the ARRs a trial leaves alone (no sensitivity, no shift) are summed
    once, and every term keeps the reference's operations and summation order."""

    def __init__(self, res: dict[str, np.ndarray], scale: dict[str, np.ndarray]) -> None:
        self.res, self.scale = res, scale
        self.scale2 = {a: s**2 for a, s in scale.items()}
        # ((r + 0.0) / scale)^2 summed: what the reference computes for an ARR without g
        self.alone = {a: float(np.sum(((r + 0.0) / scale[a]) ** 2)) for a, r in res.items()}

    def __call__(self, g: dict[str, np.ndarray], shift=None) -> float | None:
        res, scale, scale2 = self.res, self.scale, self.scale2
        r = res if not shift else {a: res[a] + shift[a] if a in shift else res[a] for a in res}
        num = sum(float((g[a] * r[a] / scale2[a]).sum()) for a in g)
        den = sum(float((g[a] ** 2 / scale2[a]).sum()) for a in g)
        if den <= 0.0 or not math.isfinite(den):
            return None
        b = -num / den
        alone, moved = self.alone, shift or {}
        return sum(
            float((((r[a] + b * g[a]) / scale[a]) ** 2).sum())
            if a in g
            else (float(((r[a] / scale[a]) ** 2).sum()) if a in moved else alone[a])
            for a in r
        )


def _weights_scale(a: np.ndarray) -> np.ndarray:
    """The thresholds as least-squares scales, floored at 1e-6 of their largest value so
    that a zero threshold (exact sensors, signals at rest) does not divide by zero."""
    top = float(np.max(a)) if a.size else 0.0
    return np.maximum(a, max(1e-6 * top, 1e-150))


def _partials(expr: sp.Expr, name: str) -> dict[int, sp.Expr]:
    """``dr/dy^(k)`` of signal ``name`` for every derivative order k it appears with."""
    y = signal(name)
    atoms = {0: y}
    for d in expr.atoms(sp.Derivative):
        if d.expr == y:
            atoms[int(d.derivative_count)] = d
    dummies = {k: sp.Dummy(f"y{k}") for k in atoms}
    # derivatives first, so that y(t) inside Derivative(y(t), t) is not replaced alone
    e = expr.xreplace({atoms[k]: dummies[k] for k in atoms if k > 0})
    e = e.xreplace({y: dummies[0]})
    back = {dummies[k]: atoms[k] for k in atoms}
    return {k: sp.diff(e, dummies[k]).xreplace(back) for k in atoms if e.has(dummies[k])}


#: Where inside the sample interval before t_m a physical step may fall (fractions of dt
#: before t_m), for faults the plant itself undergoes (input offsets).
SUBSAMPLE = (0.0, 0.25, 0.5, 0.75)


def _step_responses(estimator, t: np.ndarray, max_order: int) -> dict:
    """The estimator's outputs (orders 0..max_order) for unit steps, from sample t_(m-1) on.

    ``"data"``: the step is in the samples (0 up to t_(m-1), 1 from t_m: a sensor's bias),
    which the filter reads as a ramp over the interval; ``theta``: a step of a physical
    signal at ``t_m - theta dt`` (the plant's input), resolved on a grid 64 times finer.
    Each response runs until every output is settled (order 0 within 1e-3 of 1, the
    derivatives within 1e-6 / dt); past that, order 0 is 1 and the others 0.
    """
    if estimator is None or len(t) < 3:
        unit = [np.array([0.0, 1.0])] + [np.zeros(2) for _ in range(max_order)]
        return {"data": unit, **{th: unit for th in SUBSAMPLE}}
    dt = float(t[1] - t[0])
    n = 4000
    step = np.ones(n)
    step[0] = 0.0
    out = {"data": estimator.derivatives(np.arange(n) * dt, step, max_order, name="step")}
    fine = 64
    tf = np.arange(n * fine) * dt / fine
    for th in SUBSAMPLE:
        y = (tf > dt - th * dt - 1e-12 * dt).astype(float)
        ys = estimator.derivatives(tf, y, max_order, name="step")
        out[th] = [v[::fine] for v in ys]
    last = 1
    for ys in out.values():
        off = np.abs(ys[0] - 1.0) > SETTLE_EPSILON
        for y in ys[1:]:
            off |= np.abs(y) * dt > SETTLE_EPSILON * 1e-3
        if off.any():
            last = max(last, int(np.flatnonzero(off)[-1]) + 1)
    return {key: [y[: last + 1] for y in ys] for key, ys in out.items()}


def _stepped_sensitivity(
    keys: dict[int, str], out, resp, m: int, k0: int, stop: int | None = None
) -> np.ndarray:
    """sum_k dr/dy^(k) S_k on the samples from k0 (to ``stop``), S_k the step responses
    ``resp`` (which start at sample m - 1)."""
    stop = len(next(iter(out.values()))) if stop is None else stop
    n = stop - k0
    g = np.zeros(n)
    start = m - 1 - k0
    for k, key in keys.items():
        r = resp[k] if k < len(resp) else np.zeros(1)
        s = np.zeros(n)
        lo = max(0, start)
        seg = min(len(r) - (lo - start), n - lo)
        if seg > 0:
            s[lo : lo + seg] = r[lo - start : lo - start + seg]
        if k == 0 and lo + max(seg, 0) < n:
            s[lo + max(seg, 0) :] = 1.0
        g += out[key][k0:stop] * s
    return g


def _as_slice(w: np.ndarray):
    """The boolean mask ``w`` as a slice where its samples are contiguous (a view of the
    arrays, not a copy: the same values), else ``w`` itself."""
    k = np.flatnonzero(w)
    if k.size and k[-1] - k[0] + 1 == k.size:
        return slice(int(k[0]), int(k[-1]) + 1)
    return w


def _arr_bounds(g, c2, r, lo, hi, b: float) -> tuple[np.ndarray, np.ndarray, int]:
    """One ARR's sample bounds on the magnitude: ``lo <= r(x) <= hi`` linearised at ``b``
    (exact where r is affine in x), as the low and high ends of every sample with a
    nonzero sensitivity, and the count of samples with none that are outside their band."""
    ga = g + (2 * c2 * b if c2 is not None else 0.0)
    ra = r + g * b + (c2 * b * b if c2 is not None else 0.0)
    # lo <= ra + ga (x - b) <= hi
    with np.errstate(divide="ignore", invalid="ignore"):
        e1 = b + (lo - ra) / ga
        e2 = b + (hi - ra) / ga
    zero = ga == 0
    inside0 = (ra >= lo) & (ra <= hi)
    fixed = int(np.count_nonzero(zero & ~inside0))
    nz = ~zero
    return np.minimum(e1, e2)[nz], np.maximum(e1, e2)[nz], fixed


def _feasible(a: float, b: float, lo_p: float, hi_p: float) -> tuple[float, float] | None:
    """The magnitudes in every sample interval, ``[a, b]`` (the largest low end, the
    smallest high end) within the physical range, or None when empty."""
    lo_all, hi_all = max(a, lo_p), min(b, hi_p)
    return (lo_all, hi_all) if lo_all <= hi_all else None


def _max_consensus(lows, highs, lo_p, hi_p, point: bool = True):
    """The magnitude inside (lo_p, hi_p) that most sample intervals contain.

    Returns (that magnitude, how many intervals contain it, the interval of magnitudes
    contained in all of them (within the physical range) or None).  With ``point`` False
    and no magnitude in all of them, the count alone (the magnitude is None): the same
    count as the sweep's, from the sorted ends (:func:`_sweep_count`).
    """
    if lows.size == 0:
        mid = 0.0 if lo_p < 0.0 < hi_p else (lo_p + hi_p) / 2
        return mid, 0, (max(lo_p, -math.inf), min(hi_p, math.inf))
    feas = _feasible(float(np.max(lows)), float(np.min(highs)), lo_p, hi_p)
    if feas is not None:
        return (feas[0] + feas[1]) / 2, lows.size, feas
    if not point:
        return None, _sweep_count(lows, highs, lo_p, hi_p), None
    # sweep: +1 at each low end, -1 after each high end; clip to the physical range
    ends = np.concatenate([lows, highs])
    kinds = np.concatenate([np.ones(lows.size), -np.ones(highs.size)])
    order = np.lexsort((-kinds, ends))  # at a tie, open before close
    counts = np.cumsum(kinds[order])
    xs = ends[order]
    ok = (xs >= lo_p) & (xs <= hi_p)
    if not ok.any():
        return None, 0, None
    k = int(np.argmax(np.where(ok, counts, -1)))
    return float(xs[k]), int(counts[k]), None


def _sweep_count(lows, highs, lo_p, hi_p) -> int:
    """The largest running count of :func:`_max_consensus`' sweep over the ends in
    [lo_p, hi_p], without the sweep.

    The sweep adds 1 at each low end and takes 1 at each high end, the low ends of a tie
    first.  Its count at the last low end at x is ``L(x) - H(x)`` (L: low ends <= x, H:
    high ends < x, i.e. the intervals containing x), at the first high end at x one less;
    the other ends of a tie count less.  So its maximum over the ends in range is the
    larger of those two over the low and the high ends in range (0 when none is).
    """
    ls, hs = np.sort(lows), np.sort(highs)
    best = 0
    for ends, less in ((ls, 0), (hs, 1)):  # sorted queries: searchsorted runs in order
        x = ends[(ends >= lo_p) & (ends <= hi_p)]
        if x.size:
            c = np.searchsorted(ls, x, "right") - np.searchsorted(hs, x, "left") - less
            best = max(best, int(c.max()))
    return best


def _compensated(a, terms, r, g, c2, b):
    if a not in terms:
        return r[a]
    out = r[a] + g[a] * b
    if c2[a] is not None:
        out = out + c2[a] * b * b
    return out


def _alone(known: dict | None, a: str, r, lo, hi, scale) -> tuple[int, float]:
    """(samples of ARR a outside its band, sum of (r/scale)^2), kept in ``known`` (None:
    computed each time): what every hypothesis that leaves ARR a alone computes."""
    if known is not None and a in known:
        return known[a]
    found = (int(np.count_nonzero((r[a] < lo[a]) | (r[a] > hi[a]))),
             float(np.sum((r[a] / scale[a]) ** 2)))
    if known is not None:
        known[a] = found
    return found


def _fit(names, terms, r, scale, g, c2, b, known=None, lo=None, hi=None) -> float:
    total = 0.0
    count = 0
    for a in names:
        if known is not None and a not in terms:
            total += _alone(known, a, r, lo, hi, scale)[1]
            count += r[a].size
            continue
        ra = _compensated(a, terms, r, g, c2, b)
        total += float(np.sum((ra / scale[a]) ** 2))
        count += ra.size
    return total / max(1, count)


def _worst_arr(names, terms, r, lo, hi, g, c2, b, known=None, scale=None) -> str:
    worst, most = names[0], -1
    for a in names:
        if known is not None and a not in terms:
            k = _alone(known, a, r, lo, hi, scale)[0]
        else:
            ra = _compensated(a, terms, r, g, c2, b)
            k = int(np.count_nonzero((ra < lo[a]) | (ra > hi[a])))
        if k > most:
            worst, most = a, k
    return worst


def diagnose(arrs: ARRSet, data, **options) -> Diagnosis:
    """Detect, date, isolate and estimate a fault from ``data`` alone.

    Parameters
    ----------
    arrs : ARRSet
    data : Trajectory or mapping
        As for :meth:`ARRSet.evaluate`; a run's true fault is never read.
    **options
        Those of :class:`Diagnoser` (``method``, ``tau``, ``params``, ``ranges``,
        ``max_violation``, ``pairs``) and ``start``.

    Returns
    -------
    Diagnosis

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> from bondgraph import SensorBias, simulate
    >>> bg = dc_motor_joint()
    >>> run = simulate(bg, 3.0, {"U": 24.0}, 1000.0, faults=[SensorBias("i", 0.5, at=1.0)])
    >>> d = diagnose(bg.arrs(), run)
    >>> d.status, d.first_alarm_time >= 1.0, d.best.fault, round(d.best.estimate, 3)
    ('ambiguous', True, 'i', 0.5)
    """
    start = options.pop("start", None)
    return Diagnoser(arrs, **options)(data, start=start)

