"""Residuals, thresholds and alarms of an ARR set on sampled data.

Every ARR's residual r and its bounds are compiled together (CSE across the whole set) by
:mod:`codegen`.  Derivatives of measured signals come from one of:

``"exact"``
    derivatives given with the data (a simulation's exact ones); the sensor noise bounds
    apply to the signals, the derivatives carry none.
``"filter"`` (default for noisy data)
    the derivative-free evaluation of docs/thresholds.md: every signal passes through the
    same causal filter F(s) = 1/(tau s + 1)^n and derivatives are s^k F(s) of the raw
    samples, so the filtered residual is exact for an LTI ARR and the thresholds, evaluated
    on the filtered signals, stay valid bounds; noise bounds are multiplied by the L1 norm
    of each filter's impulse response.
``"savgol"`` and ``"diff"``
    an offline Savitzky-Golay smoother, or plain differences (noise-free data only).

With the filter, the bounds also carry the filters' start-up transient and, for signals
without an error bound, their interpolation error between samples (:func:`sampling_bounds`);
the filter's time constant defaults to :data:`TAU_SAMPLES` sample periods.  Every compiled
bound carries the rounding bound of its residual (:data:`ROUNDING_RTOL`), and an alarm is a
residual outside its bounds by more than :data:`ALARM_RTOL` of them (:func:`exceeds`).

Signals that no sensor measures but an element of the graph computes numerically (a rigid
arm's port forces by Pinocchio, :class:`DerivedSignal`) are computed before the compiled
set runs, and their error bounds enter the ARRs' bounds: from terms computed on the raw
samples and filtered as signals (:class:`RawTerms`, the commuting form: a rigid arm's
momentum), or from the filtered signals.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> from bondgraph import simulate
>>> bg = dc_motor_joint()
>>> run = simulate(bg, t_end=1.0, inputs={"U": 24.0}, rate=1000.0)
>>> ev = bg.arrs().evaluate(run)
>>> ev.method, bool(ev.alarms["ARR1"].any())
('exact', False)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from bondgraph.bounds import (
    SensorBox,
    power_base,
    power_deviation,
    range_of,
    robust_arr,
)
from bondgraph.elements import t as t_sym
from bondgraph.errors import DataError
from bondgraph.symbols import (
    SensorBound,
    fresh_namer,
    graph_namer,
    positive_abs,
    positive_parameters,
    real_diff,
    signal_atoms,
)
from bondgraph.uncertainty import Uncertain
from codegen.errors import CodegenError
from codegen.expressions import ExpressionSet
from codegen.filters import (
    FiniteDifference,
    SavitzkyGolay,
    StateVariableFilter,
    check_time,
    filtered_signals,
)
from codegen.raw import compile_raw

if TYPE_CHECKING:  # the ARR layer sits above this one
    from bondgraph.arr import ARRSet

__all__ = [
    "ALARM_RTOL",
    "MIN_TAU_SAMPLES",
    "ROUNDING_RTOL",
    "TAU_SAMPLES",
    "DerivedSignal",
    "Evaluation",
    "RawTerms",
    "compile_arrs",
    "default_tau",
    "derivative_estimator",
    "derived_signals",
    "evaluate",
    "evaluate_expressions",
    "exceeds",
    "filter_plan",
    "raw_inputs",
    "sampling_bounds",
]

METHODS = ("exact", "filter", "savgol", "diff")

#: Relative tolerance of the alarm rule at r = a.  The residual and its bounds are sums of
#: terms computed in double precision; where a bound is attained (exact data at a vertex of
#: the parameter box) they agree to about 1e-14 of the bound (measured: at most 2e-14 on
#: the test models).  1e-9 leaves five orders of margin for rounding and hides no excess a
#: parameter can cause: a deviation 1e-9 beyond its bound is no physical fault.
ALARM_RTOL = 1e-9

#: The compiled bounds carry ``ROUNDING_RTOL * sum |terms of r|``, a bound on the rounding
#: of the residual itself (n u for a sum of n double terms, u = 1.1e-16: up to ~9000
#: terms).  It is what keeps a relation without uncertainty (a = 0: exact sensors, known
#: parameters) from alarming on rounding, and where signals start from rest it is larger
#: than ``ALARM_RTOL * a``.
ROUNDING_RTOL = 1e-12

#: The default filter time constant is this many sample periods (0.01 s at 1 kHz).
TAU_SAMPLES = 10

#: A filter time constant below this many sample periods is refused (a DataError): such a
#: filter does not filter, and its derivative-noise gain 2/(e tau) swamps the thresholds.
MIN_TAU_SAMPLES = 3

#: Safety factor on the interpolation error estimated from second differences.
SAMPLING_SAFETY = 2.0


def exceeds(
    r: np.ndarray, lower: np.ndarray, upper: np.ndarray, rtol: float = ALARM_RTOL
) -> np.ndarray:
    """The alarm rule: ``r`` outside ``[lower, upper]`` by more than rounding.

    ``r < lower - tol`` or ``r > upper + tol`` with ``tol = rtol * max(|lower|, |upper|)``
    (see :data:`ALARM_RTOL`), for the rounding in evaluating the bounds; the compiled
    bounds carry the residual's own rounding bound (:data:`ROUNDING_RTOL`).

    Examples
    --------
    >>> exceeds(np.array([1.0, 1.0 + 1e-12, 1.001]), -np.ones(3), np.ones(3))
    array([False, False,  True])
    """
    tol = rtol * np.maximum(np.abs(lower), np.abs(upper))
    return (r < lower - tol) | (r > upper + tol)


def default_tau(dt: float) -> float:
    """The derivative filter's default time constant: :data:`TAU_SAMPLES` sample periods.

    Examples
    --------
    >>> default_tau(1e-3), default_tau(0.1)
    (0.01, 1.0)
    """
    return TAU_SAMPLES * dt


@dataclass
class Evaluation:
    """Residuals, bounds and alarms per ARR on the samples ``t``.

    Attributes
    ----------
    t : ndarray
    residuals : dict of str to ndarray
    thresholds : dict of str to ndarray
        The symmetric bound a (for an asymmetric interval, the larger side).
    lower, upper : dict of str to ndarray
        The interval ``lower <= r <= upper`` that holds when healthy.
    alarms : dict of str to ndarray of bool
        ``r`` outside its interval by more than rounding (:func:`exceeds`).
    method : str
        How derivatives were obtained.

    Examples
    --------
    >>> ev = Evaluation(np.arange(3.0), {"r": np.array([0., 2., 0.])}, {"r": np.ones(3)},
    ...                 {"r": -np.ones(3)}, {"r": np.ones(3)}, "exact")
    >>> ev.first_alarm("r"), ev.max_ratio("r")
    (1.0, 2.0)
    """

    t: np.ndarray
    residuals: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]
    lower: dict[str, np.ndarray]
    upper: dict[str, np.ndarray]
    method: str
    alarms: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.alarms:
            self.alarms = {
                n: exceeds(r, self.lower[n], self.upper[n]) for n, r in self.residuals.items()
            }

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.residuals)

    def window(self, start: float | None = None, end: float | None = None) -> np.ndarray:
        """Boolean mask of the samples with ``start <= t < end``."""
        m = np.ones(self.t.shape, dtype=bool)
        if start is not None:
            m &= self.t >= start
        if end is not None:
            m &= self.t < end
        return m

    def first_alarm(self, name: str, after: float | None = None) -> float | None:
        """Time of the first alarm of ARR ``name`` (at or after ``after``), or None."""
        idx = np.flatnonzero(self.alarms[name] & self.window(after))
        return float(self.t[idx[0]]) if idx.size else None

    def fired(self, start: float | None = None, end: float | None = None) -> dict[str, bool]:
        """Which ARRs raised an alarm inside the window."""
        m = self.window(start, end)
        return {n: bool(a[m].any()) for n, a in self.alarms.items()}

    def max_ratio(self, name: str, start: float | None = None, end: float | None = None) -> float:
        """max |r| / a over the window (above ``1 + ALARM_RTOL``: an alarm)."""
        m = self.window(start, end)
        r, a = np.abs(self.residuals[name][m]), self.thresholds[name][m]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(a > 0, r / a, np.where(r > 0, np.inf, 0.0))
        return float(ratio.max()) if ratio.size else 0.0

    def __repr__(self) -> str:
        fired = [n for n, f in self.fired().items() if f]
        return (
            f"Evaluation({len(self.t)} samples, method {self.method!r}, "
            f"alarms: {', '.join(fired) or 'none'})"
        )


@dataclass(frozen=True)
class DerivedSignal:
    """Signals of the ARRs computed numerically from the filtered signals (the hook).

    An element of the graph may leave in its ARRs placeholder signals ``names`` (say the
    port forces of a rigid arm, :class:`robots.rigid_body.NumericIField`) that no sensor
    measures: the element's ``derived_signals()`` returns one of these per group.  Before
    the compiled residuals run, the evaluation computes the ``inputs`` (expressions of the
    measured signals and their derivatives, linear in them) on the filtered signals, with
    the same derivative estimator as the ARRs, and their error bounds ``zeta`` (the sensor
    bounds times the estimator's noise gains, plus the interpolation bounds of exact
    signals), then calls ``function(values, zetas)`` with two ``(n, len(inputs))`` arrays.
    It returns ``(value, deviation)``, two ``(n, len(names))`` arrays: the placeholders'
    samples and a bound of their error (uncertain parameters and sensors), which enters
    every bound of an ARR as ``|dr/d placeholder| deviation``.  The placeholders go to
    the compiled set as they are (not filtered again): the residual is the relation
    applied to the filtered signals, as for every ARR whose nonlinear terms hold
    derivatives.  With ``raw`` (:class:`RawTerms`) the evaluation uses the commuting form
    instead where it can (methods ``"filter"`` with ``commute``, ``"savgol"``, ``"diff"``),
    and this form otherwise.

    Examples
    --------
    >>> import numpy as np
    >>> x = sp.Function("x")(t_sym)
    >>> d = DerivedSignal(("y",), (x,), lambda v, z: (2 * v, 2 * z))
    >>> d.function(np.ones((3, 1)), np.zeros((3, 1)))[0].ravel().tolist()
    [2.0, 2.0, 2.0]
    """

    names: tuple[str, ...]
    inputs: tuple[sp.Expr, ...]
    function: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    owner: str = ""
    raw: RawTerms | None = field(default=None, compare=False)

    @property
    def deviations(self) -> tuple[str, ...]:
        """The raw inputs carrying the deviation bounds: ``<name>_dev``."""
        return tuple(f"{n}_dev" for n in self.names)


@dataclass(frozen=True)
class RawTerms:
    """A derived signal made of terms computed on the raw samples (the commuting form).

    Each placeholder ``names[i]`` of the :class:`DerivedSignal` is ``sum_k signs[k]
    d^orders[k]/dt^orders[k] x_ik`` with terms ``x_ik`` that are functions of the raw
    samples of derivative-free ``inputs`` (a rigid arm's momentum, ``tau = d/dt p - c +
    g``).  With method ``"filter"`` (``commute``), ``"savgol"`` and ``"diff"`` the
    evaluation computes the terms on the raw samples and filters them as signals of their
    own (the filter's order-k output for a term of order k): the relation is then linear
    in its signals and the filter commutes with it, as :func:`_lti_form` does for
    derivative-free nonlinear terms.

    ``function(values, zetas)`` takes the inputs' raw samples and their sensor bounds, two
    ``(n, len(inputs))`` arrays, and returns ``(value, dev, reg)``: ``value`` and ``dev``
    ``(K, n, len(names))`` (the terms and bounds of their raw sensor errors), ``reg`` ``(K,
    n, len(names), len(halfwidths))`` (the terms' derivative along each uncertain parameter
    direction, per unit).  In an ARR's bounds (``c = |dr/d placeholder|``): ``c (sum_k
    G_k[dev_ik] + sum_j halfwidths[j] |sum_k signs[k] d^k reg_ikj|)``, the regressor terms
    filtered like the terms and ``G_k`` the filter for order 0 (a positive impulse
    response) and, for order k > 0, the running maximum of ``dev`` times the L1 norm of
    the order-k impulse response (the noise gain).

    Examples
    --------
    >>> x = sp.Function("x")(t_sym)
    >>> raw = RawTerms(("p",), (1,), (1.0,), (x,), lambda v, z: (v.T[:, :, None] * 2,
    ...                0 * v.T[:, :, None], np.zeros((1, len(v), 1, 0))))
    >>> d = DerivedSignal(("y",), (x,), lambda v, z: (2 * v, 0 * z), raw=raw)
    >>> d.raw.orders
    (1,)
    """

    labels: tuple[str, ...]
    orders: tuple[int, ...]
    signs: tuple[float, ...]
    inputs: tuple[sp.Expr, ...]
    function: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    halfwidths: tuple[float, ...] = ()


def derived_signals(arrs: ARRSet) -> list[DerivedSignal]:
    """The derived signals the ARRs read, from the graph's elements' ``derived_signals()``.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> derived_signals(dc_motor_joint().arrs())
    []
    """
    read = {n for a in arrs for n in a.signals}
    out = []
    for el in arrs.graph.elements.values():
        hook = getattr(el, "derived_signals", None)
        if hook is None:
            continue
        out.extend(d for d in hook() if read & set(d.names))
    return out


def _derived_samples(
    arrs: ARRSet,
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    est,
    gains: Mapping[int, float],
    samp: Mapping[str, np.ndarray | float],
    derived: Sequence[DerivedSignal],
    exact: Mapping[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """The samples of the derived signals and of their deviation bounds (see DerivedSignal).

    ``est`` None: method ``"exact"``, the inputs from the data and its ``exact``
    derivatives.
    """
    bounds = {s.name: s.bound for s in arrs.graph.of_type(_sensor_type()) if s.bound}
    out: dict[str, np.ndarray] = {}
    n = t.shape[0]
    for d in derived:
        inputs, es_in = _derived_inputs(arrs, d)
        sigs = es_in.signals
        for sname in sigs:
            if sname not in signals:
                raise DataError(
                    f"{arrs.model}: signal {sname!r} (read by {d.owner or d.names[0]}) is "
                    "missing from the data"
                )
        raw = {s: signals[s] for s in sigs}
        if est is None:
            feed = {}
            for sname, syms in sigs.items():
                feed[syms[0].name] = raw[sname]
                for k, sym in enumerate(syms[1:], start=1):
                    if k > 1 or exact is None or sname not in exact:
                        raise DataError(
                            f"{arrs.model}: method 'exact' needs derivative {k} of {sname!r}"
                        )
                    feed[sym.name] = np.asarray(exact[sname], dtype=float)
        elif isinstance(est, StateVariableFilter):
            feed = compile_raw(es_in, est).filtered(check_time(t), raw)
        else:
            feed = filtered_signals(es_in, t, raw, est)
        coefs = _derived_coefficients(arrs, d, inputs)
        out.update(_derived_apply(d, coefs, es_in.compile()(feed), n, gains, samp, bounds))
    return out


def _derived_inputs(
    arrs: ARRSet, d: DerivedSignal, raw: bool = False
) -> tuple[list[sp.Expr], ExpressionSet]:
    """The inputs of ``d`` (``raw``: of its raw terms) with the nominal parameters in, and
    their set ``in<k>``."""
    values: dict[sp.Symbol, float] = {}
    for a in arrs:
        values.update(a.values)
    nums = {k: sp.Float(v) for k, v in values.items() if not isinstance(v, Uncertain)}
    inputs = [sp.sympify(e).xreplace(nums) for e in (d.raw.inputs if raw else d.inputs)]
    exprs = {f"in{k}": e for k, e in enumerate(inputs)}
    plain, sigs = _sampled_symbols(exprs, {str(s) for s in values})
    return inputs, ExpressionSet(f"{arrs.model}_derived", plain, sigs, {})


def _derived_coefficients(
    arrs: ARRSet, d: DerivedSignal, inputs: Sequence[sp.Expr]
) -> list[tuple[int, str, int, float]]:
    """``(input k, signal, derivative order, |d input / d signal|)`` of ``d``'s inputs."""
    out = []
    for k, e in enumerate(inputs):
        for (sig, order), atom in signal_atoms(e).items():
            c = real_diff(e, atom)
            if signal_atoms(c):
                raise DataError(
                    f"{arrs.model}: input {e} of derived signal {d.names[0]!r} is not "
                    f"linear in {sig!r}"
                )
            out.append((k, sig, order, abs(float(c))))
    return out


def _derived_apply(
    d: DerivedSignal,
    coefficients: Sequence[tuple[int, str, int, float]],
    res: Mapping[str, Any],
    n: int,
    gains: Mapping[int, float],
    samp: Mapping[str, np.ndarray | float],
    bounds: Mapping[str, float],
) -> dict[str, np.ndarray]:
    """``d``'s samples and deviations from its inputs' values ``res`` (``in<k>``, n samples)."""
    vals = np.column_stack(
        [np.broadcast_to(np.asarray(res[f"in{k}"], float), (n,)) for k in range(len(d.inputs))]
    )
    # the inputs' error bounds: sum over their signals |coefficient| gain (bound + eps)
    zetas = np.zeros_like(vals)
    for k, sig, order, c in coefficients:
        gain = gains.get(order, 1.0 if order == 0 else 0.0)
        err = bounds.get(sig, 0.0) + np.asarray(samp.get(sig, 0.0), dtype=float)
        zetas[:, k] += c * gain * err
    value, dev = d.function(vals, zetas)
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(d.names):
        out[name] = np.ascontiguousarray(value[:, j], dtype=float)
        out[d.deviations[j]] = np.ascontiguousarray(dev[:, j], dtype=float)
    return out


def _derived_term(arrs: ARRSet, arr, derived: Mapping[str, str]):
    """``sum_d |dr/dd| dev_d(t)`` over the derived signals ``d`` the ARR reads."""
    params = arrs.graph.parameters()
    term = sp.S.Zero
    for (sig, k), atom in sorted(signal_atoms(arr.residual).items()):
        if sig not in derived:
            continue
        if k:
            raise DataError(f"{arrs.model}: {arr.name} reads a derivative of {sig!r}")
        coeff = _coefficient_bound(arrs, arr, real_diff(arr.residual, atom), params)
        term += sp.Function(derived[sig])(t_sym) * coeff
    return term


def _coefficient_bound(arrs: ARRSet, arr, g: sp.Expr, params) -> sp.Expr:
    """``sup |g|``: over the parameter box when ``g`` is free of signals, else ``|g|``."""
    if signal_atoms(g):
        return positive_abs(g, _POSITIVE)
    unc = sorted((s for s in g.free_symbols if isinstance(params.get(s), Uncertain)), key=str)
    fixed = {s: sp.Float(arr.values[s]) for s in g.free_symbols - set(unc)}
    box = {s: params[s].interval for s in unc}
    lo, hi, _ = range_of(g.xreplace(fixed), unc, box, f"{arrs.model}: {arr.name}")
    return sp.Float(max(abs(lo), abs(hi)))


@dataclass(frozen=True)
class _RawPlan:
    """The signals of one derived signal's raw terms in the commuting form (_raw_form)."""

    derived: DerivedSignal
    terms: Mapping[tuple[int, int], str]  # (placeholder i, term k) -> signal x_ik
    devs: Mapping[tuple[int, int], str]  # its sensor bound (order 0) or bound's sup (k > 0)
    regs: Mapping[tuple[int, int, int], str]  # (i, k, direction j) -> regressor signal
    sampled: frozenset  # the terms reading a signal without an error bound

    @property
    def unfiltered(self) -> tuple[str, ...]:
        """The sup signals of the terms of order > 0: bounds the compiled set takes as
        they are (the running maximum times the noise gain)."""
        orders = self.derived.raw.orders
        return tuple(n for (i, k), n in self.devs.items() if orders[k] > 0)


def _raw_form(arrs: ARRSet):
    """The ARR set with the placeholders of raw-form derived signals as their terms.

    Each placeholder ``y_i`` (:class:`RawTerms`) becomes ``sum_k s_k d^k x_ik`` in the
    residual and the thresholds, and every bound of an ARR reading it gets ``c (sum_k
    dev_ik + sum_j delta_j |sum_k s_k d^k reg_ikj|)`` with ``c`` the bound of ``|dr/d
    y_i|`` (see RawTerms).  Returns ``(arrs_r, plans, swap)``: the set, one
    :class:`_RawPlan` per derived signal, the substitution (for extra expressions).
    """
    cache = arrs.cache.setdefault("raw", {})
    if "form" in cache:
        return cache["form"]
    raws = [d for d in derived_signals(arrs) if d.raw is not None]
    if not raws:
        cache["form"] = (arrs, (), {})
        return cache["form"]
    bg = arrs.graph
    params = bg.parameters()
    bounded = {x.name for x in bg.of_type(_sensor_type()) if x.bound}
    new_name = _fresh_names(arrs)
    plans, swap, index = [], {}, {}
    for d in raws:
        R = d.raw
        ins = {n for e in R.inputs for n, _ in signal_atoms(sp.sympify(e))}
        unbounded = bool(ins - bounded)
        terms, devs, regs = {}, {}, {}
        for i, base in enumerate(d.names):
            combo = sp.S.Zero
            for k, (lab, order, sign) in enumerate(zip(R.labels, R.orders, R.signs, strict=True)):
                nm = new_name(f"{base}_{lab}")
                terms[i, k] = nm
                devs[i, k] = new_name(f"{nm}_dev" if order == 0 else f"{nm}_sup")
                for j in range(len(R.halfwidths)):
                    regs[i, k, j] = new_name(f"{nm}_u{j + 1}")
                combo += sp.Float(sign) * _dt(sp.Function(nm)(t_sym), order)
            swap[sp.Function(base)(t_sym)] = combo
            index[base] = (len(plans), i)
        sampled = frozenset(terms.values()) if unbounded else frozenset()
        plans.append(_RawPlan(d, terms, devs, regs, sampled))
    out = []
    for a in arrs:
        read = [(sig, k, atom) for (sig, k), atom in sorted(signal_atoms(a.residual).items())
                if sig in index]
        if not read:
            out.append(a)
            continue
        extra = sp.S.Zero
        for sig, k, atom in read:
            if k:
                raise DataError(f"{arrs.model}: {a.name} reads a derivative of {sig!r}")
            p, i = index[sig]
            plan, R = plans[p], plans[p].derived.raw
            part = sp.Add(*[sp.Function(plan.devs[i, kk])(t_sym) for kk in range(len(R.labels))])
            for j, h in enumerate(R.halfwidths):
                if h:
                    lin = sp.Add(*[sp.Float(s) * _dt(sp.Function(plan.regs[i, kk, j])(t_sym), o)
                                   for kk, (o, s) in enumerate(zip(R.orders, R.signs,
                                                                   strict=True))])
                    part += sp.Float(abs(h)) * sp.Abs(lin)
            extra += _coefficient_bound(arrs, a, real_diff(a.residual, atom), params) * part
        out.append(
            dataclasses.replace(
                a,
                residual=a.residual.xreplace(swap),
                threshold=a.threshold.xreplace(swap) + extra,
                threshold_low=a.threshold_low.xreplace(swap) - extra,
                threshold_high=a.threshold_high.xreplace(swap) + extra,
            )
        )
    form = (dataclasses.replace(arrs, arrs=out), tuple(plans), swap)
    cache["form"] = form
    return form


def _fresh_names(arrs: ARRSet) -> Callable[[str], str]:
    """A namer of new signals: ``base``, else ``base_2``, ``base_3``... not yet taken by an
    element, a parameter, a signal of ``arrs`` or an earlier call."""
    bg = arrs.graph
    taken = set(bg.elements) | {x.name for x in bg.parameters()}
    taken |= {n for a in arrs for n in a.signals}
    return fresh_namer(taken)


def _dt(f: sp.Expr, order: int) -> sp.Expr:
    return sp.Derivative(f, (t_sym, order)) if order else f


def _raw_terms(arrs: ARRSet, plan: _RawPlan, signals: Mapping[str, np.ndarray]):
    """``(value, dev, reg)`` of a plan's raw terms on the raw samples ``signals``."""
    d = plan.derived
    prep = arrs.cache.setdefault("raw_prep", {})
    if d.names not in prep:
        inputs, es_in = _derived_inputs(arrs, d, raw=True)
        bounds = {s.name: s.bound for s in arrs.graph.of_type(_sensor_type()) if s.bound}
        coefs = [(k, c * bounds.get(sig, 0.0))
                 for k, sig, _order, c in _derived_coefficients(arrs, d, inputs)]
        prep[d.names] = (len(inputs), es_in.signals, es_in.compile(), coefs)
    count, sigs, compiled, coefs = prep[d.names]
    feed = {}
    n = 0
    for sname, syms in sigs.items():
        if sname not in signals:
            raise DataError(
                f"{arrs.model}: signal {sname!r} (read by {d.owner or d.names[0]}) is "
                "missing from the data"
            )
        feed[syms[0].name] = y = np.atleast_1d(np.asarray(signals[sname], dtype=float))
        n = y.shape[0]
    res = compiled(feed)
    vals = np.column_stack(
        [np.broadcast_to(np.asarray(res[f"in{k}"], float), (n,)) for k in range(count)]
    )
    zetas = np.zeros_like(vals)
    for k, z in coefs:
        zetas[:, k] += z
    return d.raw.function(vals, zetas)


def _raw_outputs(
    plan: _RawPlan, value, dev, reg, gains: Mapping[int, float], sup=None, causal=True
) -> dict[str, np.ndarray]:
    """The plan's signals from its raw terms; ``sup`` (a dict, updated) carries the
    running maxima of the order > 0 bounds from earlier samples (the online monitor)."""
    R = plan.derived.raw
    out: dict[str, np.ndarray] = {}
    for (i, k), name in plan.terms.items():
        out[name] = np.ascontiguousarray(value[k, :, i], dtype=float)
        e = np.ascontiguousarray(dev[k, :, i], dtype=float)
        dname = plan.devs[i, k]
        if R.orders[k] == 0:
            out[dname] = e
            continue
        top = e.max() if e.size else 0.0
        run = np.maximum.accumulate(e) if causal else np.full_like(e, top)
        if sup is not None:
            run = np.maximum(run, sup.get(dname, 0.0))
            if run.size:
                sup[dname] = float(run[-1])
        out[dname] = gains.get(R.orders[k], 0.0) * run
    for (i, k, j), name in plan.regs.items():
        out[name] = np.ascontiguousarray(reg[k, :, i, j], dtype=float)
    return out


def derivative_estimator(
    method: str, tau: float | None, window: int | None, max_order: int, dt: float, model: str
) -> StateVariableFilter | SavitzkyGolay | FiniteDifference:
    """The derivative estimator of an evaluation method for data sampled every ``dt``.

    ``"filter"``: the derivative-free state-variable filter of time constant ``tau``
    (default :func:`default_tau`; below ``MIN_TAU_SAMPLES dt`` a :class:`DataError` naming
    the model) and order ``max(2, max_order + 1)``; ``"savgol"``: a Savitzky-Golay window
    (default 51 samples); otherwise finite differences.

    Examples
    --------
    >>> derivative_estimator("filter", None, None, 1, 1e-3, "m").tau
    0.01
    """
    if method == "filter":
        if tau is None:
            tau = default_tau(dt)
        elif tau < MIN_TAU_SAMPLES * dt:
            raise DataError(
                f"{model}: filter time constant tau = {tau:g} s is {tau / dt:.3g} sample "
                f"periods (dt = {dt:g} s, {1 / dt:g} Hz); below {MIN_TAU_SAMPLES} the filter "
                f"does not filter and derivative noise swamps the thresholds: use tau >= "
                f"{MIN_TAU_SAMPLES * dt:g} s (the default is {TAU_SAMPLES} dt = "
                f"{default_tau(dt):g} s)"
            )
        return StateVariableFilter(tau=tau, order=max(2, max_order + 1))
    if method == "savgol":
        w = window or 51
        return SavitzkyGolay(w, max(3, max_order + 1))
    return FiniteDifference()


def compile_arrs(
    arrs: ARRSet,
    zeta_gains: Mapping[int, float] | None = None,
    params: Mapping[str, float] | None = None,
    extra: Mapping[str, sp.Expr] | None = None,
    sampling: Sequence[str] | None = None,
    derived: Mapping[str, str] | None = None,
    unfiltered: Sequence[str] = (),
) -> ExpressionSet:
    """The ARR set as one :class:`codegen.expressions.ExpressionSet`.

    Outputs are ``r_<name>``, ``lo_<name>``, ``hi_<name>`` and ``a_<name>`` for each ARR, then
    the ``extra`` expressions; the noise bounds of derivative order k are ``zeta_gains[k]``
    times the sensor bound (order 0: ``zeta_gains.get(0, 1)``).  Every bound is widened by
    the rounding bound of its residual, ``ROUNDING_RTOL * sum |terms of r|``.

    ``sampling`` names signals whose interpolation error bound enters the thresholds: each
    adds a raw input ``eps_<signal>`` (see :func:`sampling_bounds`, named by
    :func:`sampling_inputs`) and the term ``eps sum_k zeta_gains[k] max|dr/dy^(k)|`` to every
    ARR that reads the signal.

    ``derived`` maps each derived signal (:class:`DerivedSignal`) to the raw input of its
    deviation bound: both are taken unfiltered and every ARR reading one gets the term
    ``|dr/d signal| deviation`` in its bounds.  ``unfiltered`` names more signals the
    compiled set takes as they are (the bounds of raw terms of order > 0, :class:`RawTerms`).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> es = compile_arrs(dc_motor_joint().arrs())
    >>> list(es.expressions)[:2], sorted(es.signals)
    (['r_ARR1', 'lo_ARR1'], ['U', 'i', 'omega'])
    """
    if derived is None and (pending := derived_signals(arrs)):
        names = ", ".join(n for d in pending for n in d.names)
        owners = ", ".join(sorted({repr(d.owner) for d in pending}))
        raise DataError(
            f"{arrs.model}: the ARRs read derived signals ({names}) that {owners} computes "
            "numerically from the filtered samples: evaluate(), raw_inputs() and the online "
            "monitor (method 'filter') compute them, but code generated from the ARR set "
            "alone (C, Octave) and the monitor's method 'exact' cannot; use the symbolic "
            "rigid body there (robots.from_dh(..., "
            "dynamics='symbolic'), or feed the signals from raw_inputs()"
        )
    gains = dict(zeta_gains or {})
    values: dict[sp.Symbol, float] = {}
    bounds = {s.name: s.bound for s in arrs.graph.of_type(_sensor_type()) if s.bound}
    for a in arrs:
        values.update(a.values)
        # the sensor bounds by what each symbol stands for, never by its name
        for sym, meaning in a.bounds.items():
            if isinstance(meaning, SensorBound):
                gain = gains.get(meaning.order, 1.0 if meaning.order == 0 else 0.0)
                values[sym] = gain * bounds[meaning.sensor]
    samp = sampling_inputs(arrs, sampling or ())
    derived = dict(derived or {})
    exprs = dict(_bound_expressions(arrs, samp, gains, derived))
    exprs.update(extra or {})
    for name, v in (params or {}).items():
        sym = sp.Symbol(name)
        if sym not in values and not any(sym in e.free_symbols for e in exprs.values()):
            raise DataError(f"{arrs.model}: params names unknown parameter {name!r}")
        values[sym] = float(v)
    missing = sorted(
        {str(s) for e in exprs.values() for s in e.free_symbols} - {str(s) for s in values} - {"t"}
    )
    if missing:
        raise DataError(f"{arrs.model}: parameter(s) {', '.join(missing)} have no value")
    # the same set compiles once: evaluations and estimations of one ARR set repeat it
    key = (
        tuple(sorted(values.items(), key=lambda kv: str(kv[0]))),
        tuple((n, sp.srepr(e)) for n, e in (extra or {}).items()),
        tuple(samp.items()),
        tuple(sorted(gains.items())) if samp else (),
        tuple(sorted(derived.items())),
        tuple(unfiltered),
    )
    cache = arrs.cache.setdefault("exprsets", {})
    if key not in cache:
        try:
            # the filters' start-up transient (evaluate() and the generated code alike): the
            # filters start in steady state on the first samples, as if every signal had been
            # constant before t[0]; for an LTI ARR the filtered residual then carries the
            # residual of that fictitious history, r_static(y(t0)), times the filters' free
            # response phi(t) = 1 - F[step](t), and the true system's static residual lies
            # within |r_n,static| + a_static: that times phi widens the bounds
            startup = {}
            for a in arrs:
                res, thr = f"r_{a.name}", f"a_{a.name}"
                startup[f"hi_{a.name}"] = (res, thr, 1)
                startup[f"lo_{a.name}"] = (res, thr, -1)
                startup[thr] = (res, thr, 1)
            plain, signals = _sampled_symbols(exprs, {s.name for s in values})
            # the alarm rule of exceeds(), for the generated state machines' alarm flags
            alarms = {a.name: (f"r_{a.name}", f"lo_{a.name}", f"hi_{a.name}") for a in arrs}
            # the interpolation bounds are raw inputs the raw path takes unfiltered
            cache[key] = ExpressionSet(
                arrs.model, plain, signals, values, startup=startup, alarms=alarms,
                alarm_rtol=ALARM_RTOL,
                unfiltered=tuple(
                    n for n in (*samp.values(), *derived, *derived.values(), *unfiltered)
                    if n in signals
                ),
            )
        except CodegenError as exc:
            raise DataError(f"{arrs.model}: {exc}") from exc
        if len(cache) > 32:  # keep the cache small (estimations vary their extras)
            cache.pop(next(iter(cache)))
    return cache[key]


_POSITIVE: dict = {}  # |term| with real signals; the parameters' signs are in the numbers


def _bound_expressions(
    arrs: ARRSet,
    samp: Mapping[str, str],
    gains: Mapping[int, float],
    derived: Mapping[str, str] | None = None,
):
    """r, lo, hi and a of every ARR with the rounding, sampling and derived terms (cached)."""
    derived = dict(derived or {})
    key = (
        tuple(samp.items()),
        tuple(sorted(gains.items())) if samp else (),
        tuple(sorted(derived.items())),
    )
    cache = arrs.cache.setdefault("bound_exprs", {})
    if key in cache:
        return cache[key]
    exprs: dict[str, sp.Expr] = {}
    for a in arrs:
        # the rounding of r itself: a sum of double terms is exact to n u sum |terms|
        terms = sp.Add.make_args(_expanded(a))
        extra = sp.Float(ROUNDING_RTOL) * sp.Add(*[positive_abs(x, _POSITIVE) for x in terms])
        if samp:
            extra += _sampling_term(arrs, a, samp, gains)
        if derived:
            extra += _derived_term(arrs, a, derived)
        exprs[f"r_{a.name}"] = a.residual
        exprs[f"lo_{a.name}"] = a.threshold_low - extra
        exprs[f"hi_{a.name}"] = a.threshold_high + extra
        exprs[f"a_{a.name}"] = a.threshold + extra
    if len(cache) > 32:
        cache.pop(next(iter(cache)))
    cache[key] = exprs
    return exprs


def _expanded(arr) -> sp.Expr:
    """The residual expanded into its terms (cached on the ARR: expand is not free)."""
    cache = arr.cache.setdefault("expanded", {})
    if "r" not in cache:
        cache["r"] = sp.expand(arr.residual)
    return cache["r"]


def sampling_inputs(arrs: ARRSet, signals: Sequence[str]) -> dict[str, str]:
    """The raw input carrying each signal's interpolation error bound: ``eps_<signal>``.

    A name already taken by an element, a parameter or a signal gets a numeric suffix.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sampling_inputs(dc_motor_joint().arrs(), ["U"])
    {'U': 'eps_U'}
    """
    taken = set(arrs.graph.elements) | {s.name for s in arrs.graph.parameters()}
    taken |= {n for a in arrs for n in a.signals}
    out = {}
    for sig in sorted(set(signals)):
        name, k = f"eps_{sig}", 2
        while name in taken:
            name, k = f"eps_{sig}_{k}", k + 1
        taken.add(name)
        out[sig] = name
    return out


def _sampling_term(arrs: ARRSet, arr, samp: Mapping[str, str], gains: Mapping[int, float]):
    """``sum_y eps_y(t) sum_k gain_k max|dr/dy^(k)|`` for the sampled signals arr reads.

    The coefficient is bounded over the parameter box when it is free of signals (the
    true system's coefficients are what multiply the interpolation error), and taken at
    the nominal parameters otherwise.
    """
    params = arrs.graph.parameters()
    term = sp.S.Zero
    for (sig, k), atom in sorted(signal_atoms(arr.residual).items()):
        if sig not in samp:
            continue
        g = real_diff(arr.residual, atom)
        gain = gains.get(k, 1.0 if k == 0 else 0.0)
        if g == 0 or gain == 0:
            continue
        if signal_atoms(g):
            coeff = positive_abs(g, _POSITIVE)
        else:
            unc = [s for s in g.free_symbols if isinstance(params.get(s), Uncertain)]
            unc.sort(key=str)
            fixed = {s: sp.Float(arr.values[s]) for s in g.free_symbols - set(unc)}
            box = {s: params[s].interval for s in unc}
            lo, hi, _ = range_of(g.xreplace(fixed), unc, box, f"{arrs.model}: {arr.name}")
            coeff = sp.Float(max(abs(lo), abs(hi)))
        term += sp.Function(samp[sig])(t_sym) * sp.Float(gain) * coeff
    return term


def sampling_bounds(
    arrs: ARRSet,
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    *,
    causal: bool = True,
) -> dict:
    """Interpolation error bounds of the exact signals' samples, from their second differences.

    The derivative filter acts on the piecewise-linear interpolation of the samples; a
    signal y differs from it by at most ``dt**2 / 8 max|y''|`` between samples.  With exact
    sensors nothing else covers that error, and where a run starts from rest it is as
    large as the thresholds themselves.  ``max|y''| dt**2`` is estimated from second
    differences of the samples, times :data:`SAMPLING_SAFETY`: an estimate from the data,
    not a guarantee.  Sensors with an error bound get none: their declared bound must cover
    it.

    ``causal=True`` (the default): at sample n, the largest *backward* second difference
    ``y[m] - 2 y[m-1] + y[m-2]`` over ``2 <= m <= n``.  Each is ``dt**2 y''`` somewhere in
    its two intervals, the last of which ends at sample m; the assumption is that y''
    changes by less than the factor :data:`SAMPLING_SAFETY` over two samples.  The running
    maximum covers every past interval, which the filtered residual at n still remembers.
    At sample 0 the filters are in their steady start and no interval has entered (0); the
    first interval's bound is the first second difference, known one sample late (at
    sample 2).  ``causal=False``: the offline estimate, one number per signal from the
    largest centred second difference over the whole record (it reads samples after n).

    Returns
    -------
    dict of str to ndarray or float
        The bound per signal (inputs and exact sensors that the ARRs read), zeros left out:
        an array of one bound per sample (causal) or one float (offline).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> tt = np.arange(5) * 0.1
    >>> arrs = dc_motor_joint().arrs()
    >>> b = sampling_bounds(arrs, tt, {"U": tt**2, "i": 0 * tt, "omega": tt})
    >>> {k: np.round(v, 6).tolist() for k, v in b.items()}
    {'U': [0.0, 0.005, 0.005, 0.005, 0.005]}
    >>> b = sampling_bounds(arrs, tt, {"U": tt**2, "i": 0 * tt, "omega": tt}, causal=False)
    >>> {k: round(v, 6) for k, v in b.items()}
    {'U': 0.005}
    """
    bounded = {s.name for s in arrs.graph.of_type(_sensor_type()) if s.bound}
    read = sorted({n for a in arrs for n in a.signals} - bounded)
    out = {}
    for name in read:
        y = np.asarray(signals.get(name, 0.0), dtype=float)
        if y.ndim == 0 or y.shape[0] < 3:
            continue
        floor = 64 * np.finfo(float).eps * float(np.max(np.abs(y)))  # rounding
        if causal:
            d2 = np.zeros_like(y)
            d2[2:] = np.abs(y[2:] - 2 * y[1:-1] + y[:-2])  # backward: samples m-2, m-1, m
            d2[1] = d2[2]  # the first interval: known one sample late (docstring)
            eps = SAMPLING_SAFETY * np.maximum.accumulate(d2) / 8.0
            if eps[-1] > floor:
                out[name] = np.where(eps > floor, eps, 0.0)
            continue
        eps = SAMPLING_SAFETY * float(np.max(np.abs(np.diff(y, 2)))) / 8.0
        if eps > floor:
            out[name] = eps
    return out


def _sampled_symbols(
    exprs: Mapping[str, sp.Expr], taken: set[str]
) -> tuple[dict[str, sp.Expr], dict[str, list[sp.Symbol]]]:
    """Each signal ``x(t)`` as the symbol ``x``, its derivatives as ``x_d1``, ``x_d2``...

    A derivative symbol whose name is another signal's or a parameter's (sensors ``i`` and
    ``i_d1``) gets a numeric suffix instead, so that any sensor name works.
    """
    orders: dict[str, int] = {}
    for e in exprs.values():
        for name, k in signal_atoms(e):
            orders[name] = max(orders.get(name, 0), k)
    taken = set(taken) | set(orders)
    repl: dict[sp.Expr, sp.Symbol] = {}
    signals: dict[str, list[sp.Symbol]] = {}
    for name in sorted(orders):
        f = sp.Function(name)(t_sym)
        syms = [sp.Symbol(name)]
        for k in range(1, orders[name] + 1):
            cand, n = f"{name}_d{k}", 2
            while cand in taken:
                cand, n = f"{name}_d{k}_{n}", n + 1
            taken.add(cand)
            syms.append(sp.Symbol(cand))
            repl[sp.Derivative(f, (t_sym, k))] = syms[-1]
        signals[name] = syms
    funcs = {sp.Function(n)(t_sym): syms[0] for n, syms in signals.items()}
    # derivatives first, so that x(t) inside Derivative(x(t), t) is not replaced alone
    plain = {n: e.xreplace(repl).xreplace(funcs) for n, e in exprs.items()}
    for n, e in plain.items():
        left = e.atoms(sp.Derivative)
        if left:
            raise DataError(f"{n}: {next(iter(left))} is not a derivative of a sampled signal")
    return plain, signals


def _sensor_type():
    from bondgraph.elements import Sensor

    return Sensor


def _as_samples(model: str, name: str, value, n: int | None, what: str | None = None) -> np.ndarray:
    """``value`` as a 1-D float array of real, finite numbers (``n`` long), or DataError."""
    what = what or ("time stamps 't'" if name == "t" else f"signal {name!r}")
    if value is None:
        raise DataError(f"{model}: {what} is None")
    arr = np.asarray(value)
    if arr.dtype == bool or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise DataError(f"{model}: {what} must be real numbers, got dtype {arr.dtype}")
    arr = arr.astype(float)
    if arr.ndim != 1:
        raise DataError(f"{model}: {what} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise DataError(f"{model}: {what} has {arr.shape[0]} samples, 't' has {n}")
    bad = ~np.isfinite(arr)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataError(f"{model}: {what} is not finite ({arr[k]}) at sample {k}")
    return arr


def _split_data(arrs: ARRSet, data):
    """(t, signals, exact derivatives or None, the Trajectory or None), every array checked."""
    from bondgraph.simulate import Trajectory

    if isinstance(data, Trajectory):
        return data.t, data.signals("measured"), data.true_derivatives, data
    if not isinstance(data, Mapping):
        raise DataError(
            f"{arrs.model}: evaluate() takes a Trajectory or a mapping of signal arrays "
            f"with 't', got {type(data).__name__}"
        )
    if "t" not in data:
        raise DataError(f"{arrs.model}: the data has no time stamps 't'")
    t = _as_samples(arrs.model, "t", data["t"], None)
    if t.shape[0] == 0:
        raise DataError(f"{arrs.model}: the data holds no sample (time stamps 't' is empty)")
    d = np.diff(t)
    if (d <= 0).any():
        k = int(np.flatnonzero(d <= 0)[0]) + 1
        raise DataError(
            f"{arrs.model}: time stamps 't' are not strictly increasing at sample {k} "
            f"(t = {float(t[k])!r} after {float(t[k - 1])!r})"
        )
    signals = {}
    for k, v in data.items():
        if k == "t":
            continue
        # a scalar is a constant signal; anything else must have one value per time stamp
        signals[k] = (
            np.full(t.shape, float(_as_samples(arrs.model, k, [v], 1)[0]))
            if np.ndim(v) == 0 and v is not None and not isinstance(v, str)
            else _as_samples(arrs.model, k, v, t.shape[0])
        )
    return t, signals, None, None


def _lti_form(arrs: ARRSet):
    """The ARR set with the derivative-free nonlinear terms as signals of their own.

    The filter commutes with an ARR linear time-invariant in its signals.  A term ``c(theta)
    h(y)`` nonlinear in the signals but free of derivatives (the tanks' ``Cd12 sign(p1 -
    p2) sqrt|p1 - p2|``) becomes ``c(theta) phi(t)`` with ``phi = h(y)`` computed on the raw
    samples and then filtered like a signal: ``F[c h(y)] = c F[phi]`` exactly.  Where the
    ARR is then linear time-invariant, its bounds are derived again on the new residual
    (the parameter part with phi as a signal; the sensor part of h as the raw bound
    ``sup|c| |h(y_m) - h(y)|`` fed as a signal ``phi_dev``, whose filtered value bounds the
    filtered error since the filter's impulse response is positive).  Any other ARR (a
    nonlinear term holding a derivative: the SCARA's M(q) q'') is kept as it is
    (docs/thresholds.md, section 5).

    Returns ``(arrs_f, phis)``: the ARR set to compile and, per new signal, its expression
    in the original signals (numbers put in).
    """
    cache = arrs.cache.setdefault("lti", {})
    if "form" in cache:
        return cache["form"]
    bg = arrs.graph
    params = bg.parameters()
    positive = positive_parameters(params)
    sensors = bg.of_type(_sensor_type())
    bounded = {x.name: x.bound for x in sensors if x.bound}
    new_name = _fresh_names(arrs)
    namer = graph_namer(bg)
    phis: dict[str, sp.Expr] = {}
    out = []

    for a in arrs:
        split = []  # (c(theta), h(y)) per term of the expanded residual
        for term in sp.Add.make_args(sp.expand(a.residual)):
            atoms = list(signal_atoms(term).values())
            split.append(term.as_independent(*atoms, as_Add=False) if atoms else (term, 1))
        nonlinear = {h for _, h in split if h != 1 and h not in signal_atoms(h).values()}
        if not nonlinear or any(
            isinstance(x, sp.Derivative) for h in nonlinear for x in signal_atoms(h).values()
        ):
            out.append(a)  # LTI already, or a nonlinear term holds a derivative
            continue
        values = dict(a.values)
        zetas = {}
        for (sig, order), atom in signal_atoms(a.residual).items():
            if sig in bounded and order == 0:
                zetas[atom] = namer.zeta(sig, 0)
                values[zetas[atom]] = bounded[sig]
        box = SensorBox(params, positive, zetas, namer, values)
        nums = {k: sp.Float(v) for k, v in values.items()}
        swap, extra, mine = {}, sp.S.Zero, {}
        for h in sorted(nonlinear, key=sp.default_sort_key):
            name = new_name(f"phi{len(phis) + len(mine) + 1}")
            swap[h] = sp.Function(name)(t_sym)
            mine[name] = h
            if not any(x in zetas for x in signal_atoms(h).values()):
                continue
            shape = power_base(h)
            x = shape[0] if shape else None
            coeffs = {v: real_diff(x, v) for v in signal_atoms(x).values()} if shape else {}
            if shape and all(k.is_number for k in coeffs.values()):
                dev = power_deviation(x, shape[1], shape[2], box.spread(coeffs))
            else:
                dev = box.deviation(h)
            sup = box.sup(sp.Add(*[c for c, g in split if g == h]))
            if dev is None or sup is None:
                break
            dname = new_name(f"{name}_dev")
            mine[dname] = dev.xreplace(nums).xreplace(nums)
            extra += sup * sp.Function(dname)(t_sym)
        else:
            r2 = sp.Add(*[c * swap.get(h, h) for c, h in split])
            b = robust_arr(
                a.name, a.junction, r2, params, positive, bounded, set(a.support), namer, bg
            )
            values.update(b.values)
            out.append(
                dataclasses.replace(
                    b,
                    threshold=b.threshold + extra,
                    threshold_low=b.threshold_low - extra,
                    threshold_high=b.threshold_high + extra,
                    values=values,
                )
            )
            phis.update(mine)
            continue
        out.append(a)  # no bound of the sensor error of a nonlinear term: as it is
    if phis:
        lti = dataclasses.replace(arrs, arrs=out)  # the same set, these relations
        form = (lti, phis)
    else:
        form = (arrs, phis)
    cache["form"] = form
    return form


def _phi_samples(model: str, phis: Mapping[str, sp.Expr], signals) -> dict[str, np.ndarray]:
    """The raw samples of each new signal of :func:`_lti_form` from the data's signals."""
    out = {}
    for name, expr in phis.items():
        atoms = signal_atoms(expr)
        syms = {a: sp.Dummy(n) for (n, _), a in atoms.items()}
        missing = sorted(n for n, _ in atoms if n not in signals)
        if missing:
            raise DataError(f"{model}: signal {missing[0]!r} is missing from the data")
        f = sp.lambdify(list(syms.values()), expr.xreplace(syms), "numpy")
        args = [np.asarray(signals[n], dtype=float) for (n, _) in atoms]
        with np.errstate(all="ignore"):
            v = np.asarray(f(*args), dtype=float)
        # a term free of signals (a constant bound of a nonlinear term's sensor error)
        # has the length of the record
        shape = args[0].shape if args else np.shape(next(iter(signals.values())))
        out[name] = np.broadcast_to(v, shape).copy()
    return out


def _needs_sampling(
    name: str, phis: Mapping[str, sp.Expr], arrs: ARRSet, plans: Sequence[_RawPlan] = ()
) -> bool:
    """A signal's interpolation bound enters unless a sensor bound covers it.

    A new signal ``phi`` of :func:`_lti_form` needs one when it reads a signal without an
    error bound; its ``phi_dev`` (a bound, not a signal) never does; a raw term
    (:class:`RawTerms`) when its inputs read a signal without an error bound.
    """
    for plan in plans:
        if name in plan.terms.values():
            return name in plan.sampled
    if name not in phis:
        return True
    if any(name == f"{p}_dev" for p in phis):
        return False
    bounded = {x.name for x in arrs.graph.of_type(_sensor_type()) if x.bound}
    return any(n not in bounded for n, _ in signal_atoms(phis[name]))


@dataclass(frozen=True)
class FilterPlan:
    """What method ``"filter"`` compiles for one sample time (see :func:`filter_plan`)."""

    arrs: ARRSet
    exprset: ExpressionSet
    estimator: StateVariableFilter
    phis: Mapping[str, sp.Expr]
    sampled: tuple[str, ...]
    eps: Mapping[str, str]
    derived: tuple[DerivedSignal, ...] = ()
    gains: Mapping[int, float] = dataclasses.field(default_factory=dict)
    raw: tuple[_RawPlan, ...] = ()

    def phi_samples(self, signals: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The raw samples of the new signals ``phis`` from the data's signals."""
        return _phi_samples(self.arrs.model, self.phis, signals)


def filter_plan(
    arrs: ARRSet,
    dt: float,
    *,
    tau: float | None = None,
    params: Mapping[str, float] | None = None,
    commute: bool = True,
    derived: bool = False,
) -> FilterPlan:
    """The compiled set, filter and sampling inputs of method ``"filter"`` at sample time dt.

    For evaluation outside :func:`evaluate_expressions` (the online monitor): ``arrs`` the
    set compiled (with ``commute``, the derivative-free nonlinear terms as signals
    ``phis``), ``exprset`` compiled with the filter's noise gains and a sampling input
    ``eps[signal]`` for every signal in ``sampled`` (those :func:`sampling_bounds` may
    bound: without a sensor bound; the record decides which get a nonzero one).  With
    ``derived``, a set reading derived signals (:class:`DerivedSignal`) compiles with them
    and their ``<name>_dev`` as unfiltered inputs (``plan.derived``, the caller computes
    them); without, such a set raises :class:`DataError`.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> plan = filter_plan(dc_motor_joint().arrs(), 1e-3)
    >>> plan.estimator.tau, plan.sampled, plan.eps["U"]
    (0.01, ('U', 'i', 'omega'), 'eps_U')
    """
    max_order = _max_order(arrs)
    est = derivative_estimator("filter", tau, None, max_order, dt, arrs.model)
    gains = {k: est.noise_gain(k, dt) for k in range(0, max_order + 1)}
    phis: dict[str, sp.Expr] = {}
    plans: tuple[_RawPlan, ...] = ()
    if commute:
        arrs, phis = _lti_form(arrs)
        if derived:
            arrs, plans, _ = _raw_form(arrs)
    bounded = {s.name for s in arrs.graph.of_type(_sensor_type()) if s.bound}
    ds = tuple(derived_signals(arrs)) if derived else ()
    dnames = {n: dv for d in ds for n, dv in zip(d.names, d.deviations, strict=True)}
    read = sorted({n for a in arrs for n in a.signals} - bounded - set(dnames))
    sampled = tuple(n for n in read if _needs_sampling(n, phis, arrs, plans))
    es = compile_arrs(arrs, gains, params, None, sampling=list(sampled),
                      derived=dnames if ds else None,
                      unfiltered=[n for p in plans for n in p.unfiltered])
    return FilterPlan(arrs, es, est, phis, sampled, sampling_inputs(arrs, sampled), ds, gains,
                      plans)


def _raw_inputs(
    arrs, t, signals, method, tau, window, max_order, params, extra, sampling_bound,
    sampling="causal", commute=True,
):
    """(dt, estimator, ExpressionSet, raw inputs by signal) of a method other than exact.

    With the filter, the derivative-free nonlinear terms become signals of their own
    (``commute``, :func:`_lti_form`) and the interpolation bounds raw inputs ``eps_<signal>``
    that the raw path takes as they are (``ExpressionSet.unfiltered``): a bound is not a
    signal, the filter would delay a growing one.
    """
    dt = check_time(t)
    est = derivative_estimator(method, tau, window, max_order, dt, arrs.model)
    gains = {k: est.noise_gain(k, dt) for k in range(0, max_order + 1)}
    phis: dict[str, sp.Expr] = {}
    plans: tuple[_RawPlan, ...] = ()
    if method == "filter" and commute:
        # nonlinear terms free of derivatives are filtered as signals of their own
        arrs, phis = _lti_form(arrs)
        signals = {**signals, **_phi_samples(arrs.model, phis, signals)}
    if method != "filter" or commute:
        # derived signals of raw terms (a rigid arm's momentum form): the terms computed
        # on the raw samples, filtered as signals of their own
        arrs, plans, swap = _raw_form(arrs)
        if plans:
            extra = {k: sp.sympify(e).xreplace(swap) for k, e in (extra or {}).items()}
            causal = method == "filter" and sampling == "causal"
            for plan in plans:
                value, dev, reg = _raw_terms(arrs, plan, signals)
                signals = {**signals, **_raw_outputs(plan, value, dev, reg, gains,
                                                     causal=causal)}
    samp = {}
    if method == "filter" and sampling_bound:
        samp = sampling_bounds(arrs, t, signals, causal=sampling == "causal")
        samp = {k: v for k, v in samp.items() if _needs_sampling(k, phis, arrs, plans)}
    eps = sampling_inputs(arrs, list(samp))
    derived = derived_signals(arrs)
    dnames = {n: dv for d in derived for n, dv in zip(d.names, d.deviations, strict=True)}
    # the order-0 noise bounds scale by the estimator's own gain too (gains[0])
    es = compile_arrs(arrs, gains, params, extra or None, sampling=list(samp), derived=dnames,
                      unfiltered=[n for p in plans for n in p.unfiltered])
    raw = {eps[s]: np.full(t.shape, v) for s, v in samp.items()}
    if derived:
        raw.update(_derived_samples(arrs, t, signals, est, gains, samp, derived))
    for sname in es.signals:
        if sname not in signals and sname not in raw:
            raise DataError(f"{arrs.model}: signal {sname!r} is missing from the data")
        raw.setdefault(sname, signals.get(sname))
    return dt, est, es, raw




def raw_inputs(
    arrs: ARRSet,
    data,
    *,
    tau: float | None = None,
    params: Mapping[str, float] | None = None,
    sampling_bound: bool = True,
    sampling: str = "causal",
    commute: bool = True,
) -> tuple[float, StateVariableFilter, ExpressionSet, dict[str, np.ndarray]]:
    """What ``evaluate(arrs, data, method="filter", tau=tau, params=params)`` runs on.

    The options as for :func:`evaluate_expressions`; with ``commute`` the raw inputs
    include the derivative-free nonlinear terms computed from the samples (``phi<k>``),
    and always the derived signals and their bounds (:class:`DerivedSignal`: ``<name>``
    and ``<name>_dev``, which the set takes unfiltered).

    The sample time, the derivative filter, the compiled :class:`ExpressionSet` (generate
    C, Octave or Python from it: :func:`codegen.write_target`) and its raw inputs by
    signal, the interpolation bounds ``eps_<signal>`` included; fed sample by sample
    to the generated ``<name>_step`` (raw signals in ``exprset.signals`` order) they give
    the residuals, bounds and alarms of :func:`evaluate`.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> from bondgraph import simulate
    >>> bg = dc_motor_joint(0.005, 0.01)
    >>> run = simulate(bg, t_end=0.1, inputs={"U": 24.0}, rate=1000.0, seed=0)
    >>> dt, est, es, raw = raw_inputs(bg.arrs(), run)
    >>> dt, est.tau, list(es.signals)
    (0.001, 0.01, ['U', 'i', 'omega'])
    """
    t, signals, _, _ = _split_data(arrs, data)
    max_order = _max_order(arrs)
    try:
        return _raw_inputs(
            arrs, t, signals, "filter", tau, None, max_order, params, None, sampling_bound,
            sampling, commute,
        )
    except CodegenError as exc:
        raise DataError(f"{arrs.model}: {exc}") from exc


def evaluate_expressions(
    arrs: ARRSet,
    data,
    *,
    method: str = "auto",
    derivatives: Mapping[str, np.ndarray] | None = None,
    tau: float | None = None,
    window: int | None = None,
    params: Mapping[str, float] | None = None,
    extra: Mapping[str, sp.Expr] | None = None,
    startup_bound: bool = True,
    sampling_bound: bool = True,
    sampling: str = "causal",
    commute: bool = True,
) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """The compiled ARR set (and ``extra`` expressions of the same signals) on data.

    Returns the time stamps, every output by name (see :func:`compile_arrs`) as an array of
    the samples' length, and the method used.  Parameters as :func:`evaluate`;
    ``startup_bound`` and ``sampling_bound`` (method ``"filter"``) switch off the filters'
    start-up term and the exact signals' interpolation bound (:func:`sampling_bounds`), to
    see what they add; ``sampling`` is ``"causal"`` (the default: at each sample, from the
    samples up to it) or ``"offline"`` (one bound per signal from the whole record).
    ``commute`` (method ``"filter"``): filter each derivative-free nonlinear term of an ARR
    as a signal of its own, so that the filter commutes with the ARR (the default); False
    evaluates the ARRs as derived, the law applied to the filtered signals, as generated
    code does.
    """
    if sampling not in ("causal", "offline"):
        raise DataError(f"sampling must be 'causal' or 'offline', got {sampling!r}")
    if method not in (*METHODS, "auto"):
        raise DataError(f"unknown evaluation method {method!r}: use one of {METHODS}")
    t, signals, exact_d, run = _split_data(arrs, data)
    if derivatives is not None:
        exact_d = dict(derivatives)
    if method == "auto":
        noisy = run is None or any(b > 0 for b in run.sensor_bounds.values())
        method = "filter" if noisy or exact_d is None else "exact"
    max_order = _max_order(arrs, (extra or {}).values())
    try:
        if method == "exact":
            derived = derived_signals(arrs)
            dnames = {n: dv for d in derived for n, dv in zip(d.names, d.deviations, strict=True)}
            gains0 = {k: 0.0 for k in range(1, max_order + 1)}
            es = compile_arrs(arrs, gains0, params, extra, derived=dnames)
            if derived:
                signals = {
                    **signals,
                    **_derived_samples(arrs, t, signals, None, gains0, {}, derived, exact_d),
                }
            feed = {}
            for sname, syms in es.signals.items():
                if sname not in signals:
                    raise DataError(f"{arrs.model}: signal {sname!r} is missing from the data")
                feed[syms[0].name] = signals[sname]
                for k, s in enumerate(syms[1:], start=1):
                    if k > 1 or exact_d is None or sname not in exact_d:
                        raise DataError(
                            f"{arrs.model}: method 'exact' needs derivative {k} of {sname!r}; "
                            "pass derivatives= or use method='filter'"
                        )
                    feed[s.name] = _as_samples(
                        arrs.model,
                        sname,
                        exact_d[sname],
                        len(t),
                        what=f"the derivative of signal {sname!r}",
                    )
        else:
            dt, est, es, raw = _raw_inputs(
                arrs, t, signals, method, tau, window, max_order, params, extra,
                sampling_bound, sampling, commute,
            )
            if method == "filter":
                # the raw path: the filters of all signals at once (the bounds eps_ taken as
                # they are), the expressions and the start-up term (ExpressionSet.startup);
                # Evaluation makes the alarms
                out, _ = compile_raw(es, est)(dt, raw, startup=startup_bound, alarms=False)
            else:
                out = dict(es.compile()(filtered_signals(es, t, raw, est)))
        if method == "exact":
            out = dict(es.compile()(feed))
    except DataError:
        raise
    except CodegenError as exc:
        raise DataError(f"{arrs.model}: {exc}") from exc
    n = len(t)
    full = {}
    for k, v in out.items():
        v = np.asarray(v, dtype=float)
        full[k] = np.broadcast_to(v, (n,)).copy() if v.shape != (n,) else v
    return t, full, method


def _orders(expr: sp.Expr):
    return signal_atoms(expr)


def _max_order(arrs: ARRSet, extra=()) -> int:
    """The highest derivative the residuals, ``extra`` and the derived signals' inputs (and
    raw terms) read."""
    exprs = [a.residual for a in arrs] + list(extra)
    derived = derived_signals(arrs)
    exprs += [sp.sympify(e) for d in derived for e in d.inputs]
    raw = max((k for d in derived if d.raw is not None for k in d.raw.orders), default=0)
    return max(raw, max((k for e in exprs for (_, k) in _orders(e)), default=0))


def evaluate(
    arrs: ARRSet,
    data,
    *,
    method: str = "auto",
    derivatives: Mapping[str, np.ndarray] | None = None,
    tau: float | None = None,
    window: int | None = None,
    params: Mapping[str, float] | None = None,
    sampling: str = "causal",
    commute: bool = True,
) -> Evaluation:
    """Evaluate every ARR of ``arrs`` on sampled data.

    Parameters
    ----------
    arrs : ARRSet
    data : Trajectory or mapping
        A simulation result, or a mapping with ``"t"`` and one array per signal the ARRs
        read (sensor names and input names).
    method : {"auto", "exact", "filter", "savgol", "diff"}
        How derivatives of the signals are obtained (see the module docstring).  ``"auto"``
        is ``"exact"`` for a noise-free simulation and ``"filter"`` otherwise.
    derivatives : mapping, optional
        First derivatives of the signals, for ``"exact"`` on a mapping.
    tau : float, optional
        Time constant of the derivative filter (``"filter"``); default
        :data:`TAU_SAMPLES` sample periods (:func:`default_tau`), at least
        :data:`MIN_TAU_SAMPLES`.
    window : int, optional
        Window length of the Savitzky-Golay smoother (``"savgol"``).
    params : mapping, optional
        Parameter values overriding the nominal ones.
    sampling : {"causal", "offline"}
        How the interpolation bound of exact signals is estimated (``"filter"``, see
        :func:`sampling_bounds`): from the samples up to each one (the default, as online),
        or one number per signal from the whole record.
    commute : bool
        With ``"filter"``: filter every derivative-free nonlinear term of an ARR as a
        signal of its own, so that the filter commutes with the ARR (the default;
        docs/thresholds.md, section 5); False applies the laws to the filtered signals, as
        generated code does.

    Returns
    -------
    Evaluation

    Raises
    ------
    DataError
        Missing signals, unequal lengths, NaN or inf, non-increasing or non-uniform time
        stamps (naming the signal and the first bad sample).
    """
    t, out, method = evaluate_expressions(
        arrs,
        data,
        method=method,
        derivatives=derivatives,
        tau=tau,
        window=window,
        params=params,
        sampling=sampling,
        commute=commute,
    )
    names = arrs.names
    return Evaluation(
        t=t,
        residuals={a: out[f"r_{a}"] for a in names},
        thresholds={a: out[f"a_{a}"] for a in names},
        lower={a: out[f"lo_{a}"] for a in names},
        upper={a: out[f"hi_{a}"] for a in names},
        method=method,
    )
