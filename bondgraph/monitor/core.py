"""The online monitor: residuals, bounds and alarms of an ARR set, block by block.

:class:`Monitor` carries what batch :func:`bondgraph.evaluation.evaluate` (method
``"filter"``) computes over a whole record as a state that is updated sample by sample:

* the state-variable filters' states (every signal through ``F(s) = 1/(tau s + 1)^n``,
  started at steady state on the first sample), and the filter's free response ``phi``
  that carries the start-up bound;
* per exact signal, the causal sampling bound ``eps``: the running maximum of backward
  second differences (its last two samples, the maximum so far);
* the static residual and threshold on the first samples (the start-up term).

Memory is fixed: the states, a ring buffer of the last samples for the diagnosis, and the
persistence counters; nothing grows with the length of the run.

Equality with batch evaluation.  The monitor's residuals and bounds are those of
``arrs.evaluate(data, method="filter")`` (``sampling="causal"``, the default) on the
concatenated blocks.  Two details of batch evaluation read later samples; the monitor
handles them so:

* the first interval's sampling bound is known at sample 2 and batch assigns it to sample
  1 already: the monitor holds sample 1 back until sample 2 arrives (an update with sample
  1 as its last sample returns one sample fewer, the next returns it first; :meth:`flush`
  gives it out at the end of a record), so the output stays exactly batch's;
* batch drops a sampling bound below the rounding floor ``64 eps max|y|`` of the whole
  record; the monitor uses the maximum so far.  The two differ only where the bound is
  below 1.5e-14 of the signal's magnitude (a rounding-level term of the thresholds).

ARR sets with derived signals (:class:`~bondgraph.evaluation.DerivedSignal`, a numeric
rigid body) run too: with raw terms (:class:`~bondgraph.evaluation.RawTerms`, the rigid
body's momentum form, with ``commute``) the monitor computes them per block from the raw
samples and filters them on channels of its own like signals, the running maxima of
their order > 0 bounds carried between blocks; otherwise it filters the signals their
inputs read on channels of their own, calls the derived signal's function and feeds its
values and ``<name>_dev`` to the compiled set unfiltered; both as batch does.  Such sets
take the general path for single samples (no generated one-sample function).

Methods ``"savgol"`` and ``"diff"`` read samples after each one (a centred window, central
differences): the monitor refuses them.  Method ``"exact"`` takes the derivatives with
each block (``update(block, derivatives=...)``).

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> from bondgraph import simulate
>>> bg = dc_motor_joint()
>>> run = simulate(bg, 0.2, {"U": 24.0}, 1000.0)
>>> mon = Monitor(bg.arrs(), dt=1e-3, diagnose=False)
>>> out = mon.update({"t": run.t[:50], **{k: v[:50] for k, v in run.signals().items()}})
>>> len(out), bool(out.alarms["ARR1"].any())
(50, False)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp
from scipy.signal import lfilter

from bondgraph.arr import ARRSet
from bondgraph.elements import t as time_symbol
from bondgraph.errors import DataError
from bondgraph.evaluation import (
    ALARM_RTOL,
    SAMPLING_SAFETY,
    Evaluation,
    _derived_apply,
    _derived_coefficients,
    _derived_inputs,
    _raw_outputs,
    _raw_terms,
    _sensor_type,
    compile_arrs,
    filter_plan,
)
from bondgraph.monitor.block import MonitorBlock, Persistence
from bondgraph.monitor.events import Detected, Estimate, Verdict
from bondgraph.monitor.ring import SampleRing
from bondgraph.monitor.scalar import FLOOR, generate_filter_step, generate_sample, phi_function
from codegen.filters import UNIFORM_RTOL, svf_output_weights
from codegen.numeric import compile_scalar

__all__ = ["Monitor", "MonitorBlock", "Persistence"]

_VECTOR_MIN = 8  # shorter blocks go sample by sample


class Monitor:
    """Residuals, bounds, alarms and diagnosis of an ARR set, fed block by block.

    Parameters
    ----------
    arrs : ARRSet
    dt : float
        The sample time (s); blocks must be uniform at it (relative tolerance
        :data:`codegen.filters.UNIFORM_RTOL`) and continue each other.
    tau : float, optional
        The derivative filter's time constant, as for :func:`~bondgraph.evaluation.evaluate`
        (default :data:`~bondgraph.evaluation.TAU_SAMPLES` sample periods).
    params : mapping, optional
        Parameter values overriding the nominal ones.
    method : {"filter", "auto", "exact"}
        ``"auto"`` is ``"filter"``; ``"exact"`` needs the first derivatives with each block.
        ``"savgol"`` and ``"diff"`` read future samples and are refused.
    commute : bool
        As for :func:`~bondgraph.evaluation.evaluate` (method ``"filter"``).
    persistence : Persistence or (int, int), optional
        k alarms in n samples (off by default: every raw alarm is an alarm).
    diagnose : bool
        Run the diagnosis on detection and emit verdicts and estimates (default True).
    history, horizon, window, rerun : float, optional
        The diagnosis window (seconds): ``history`` before the first alarm is kept (default
        5 settling times of the filter, at least 0.2 s); the first verdict comes
        ``horizon`` after the alarm (default 2 settling times plus the diagnosis' minimum
        window); it reruns every ``rerun`` (default one settling time) on all samples since
        ``alarm - history`` until they span ``window`` (default ``history + 4 horizon``),
        whose last run is final.  The buffer holds ``window`` of samples: fixed memory.
    diagnoser_options : mapping, optional
        Passed to :class:`~bondgraph.diagnosis.Diagnoser` (``ranges``, ``max_violation``,
        ``pairs``).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
    >>> out = mon.update({"t": 0.0, "U": 24.0, "i": 0.0, "omega": 0.0})
    >>> out.residuals["ARR1"].tolist(), out.alarms["ARR1"].tolist()  # the start-up bound
    ([24.0], [False])
    """

    def __init__(
        self,
        arrs: ARRSet,
        dt: float,
        *,
        tau: float | None = None,
        params: Mapping[str, float] | None = None,
        method: str = "filter",
        commute: bool = True,
        persistence: Persistence | tuple[int, int] | None = None,
        diagnose: bool = True,
        history: float | None = None,
        horizon: float | None = None,
        window: float | None = None,
        rerun: float | None = None,
        diagnoser_options: Mapping[str, Any] | None = None,
    ) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise DataError(f"{arrs.model}: the sample time dt must be positive, got {dt!r}")
        if method == "auto":
            method = "filter"
        if method in ("savgol", "diff"):
            raise DataError(
                f"{arrs.model}: method {method!r} reads samples after each one (a centred "
                "window or central differences) and cannot run online: use 'filter'"
            )
        if method not in ("filter", "exact"):
            raise DataError(f"{arrs.model}: unknown monitor method {method!r}: use 'filter'")
        if isinstance(persistence, tuple):
            persistence = Persistence(*persistence)
        self.arrs = arrs
        self.dt = float(dt)
        self.method = method
        self.params = dict(params or {})
        self.persistence = persistence
        self.names = tuple(arrs.names)
        self._build(tau, commute)
        self._init_diagnosis(diagnose, history, horizon, window, rerun, diagnoser_options)
        self.reset()

    # ------------------------------------------------------------------ compilation
    def _build(self, tau: float | None, commute: bool) -> None:
        arrs = self.arrs
        if self.method == "exact":
            # zero noise gains on derivatives: the exact ones carry no sensor error
            es = compile_arrs(arrs, dict.fromkeys(range(1, 9), 0.0), self.params)
            if es.max_order > 1:
                raise DataError(f"{arrs.model}: method 'exact' takes first derivatives only")
            self.tau = None
            self._es, self._phis, self._samp, self._eps = es, {}, [], {}
            self._est = None
            self._plan = None
            self._derived: tuple = ()
            self._raw: tuple = ()
        else:
            plan = filter_plan(
                arrs, self.dt, tau=tau, params=self.params, commute=commute, derived=True
            )
            self._plan = plan
            self._es, self._est, self._phis = plan.exprset, plan.estimator, plan.phis
            self._samp, self._eps = list(plan.sampled), plan.eps
            self.tau = plan.estimator.tau
            self._derived = plan.derived
            self._raw = plan.raw
        es = self._es
        eps_names = set(self._eps.values())
        # the derived signals and their bounds: computed here, fed unfiltered (as batch)
        self._dnames = [n for d in self._derived for n in (*d.names, *d.deviations)]
        eps_names |= set(self._dnames)
        # raw terms (RawTerms): computed from the raw samples per block, then filtered as
        # channels; the sup bounds of their order > 0 terms fed unfiltered (as batch)
        self._unames = [n for p in self._raw for n in p.unfiltered]
        eps_names |= set(self._unames)
        computed = {n for p in self._raw
                    for n in (*p.terms.values(), *p.devs.values(), *p.regs.values())}
        # the signals every block must carry: the raw ones, and those the new signals read
        needed = {n for n in es.signals
                  if n not in eps_names and n not in self._phis and n not in computed}
        for p in self._raw:
            _, es_in = _derived_inputs(self._plan.arrs, p.derived, raw=True)
            needed |= set(es_in.signals)
        self._build_derived(needed)
        for expr in self._phis.values():
            needed |= {str(f.func) for f in expr.atoms(sp.Function) if f.args == (time_symbol,)}
        #: the signals every block must carry
        self.signals = tuple(sorted(needed))
        # raw channels: every signal of the set but the sampling bounds, in the set's order
        self._channels = [n for n in es.signals if n not in eps_names]
        self._syms = [s for n in self._channels for s in es.signals[n]]
        self._eps_syms = [es.signals[self._eps[s]][0] for s in self._samp]
        self._exprs = list(es.expressions)
        self._vector = es.compile()
        subs = {k: sp.Float(v) for k, v in es.params.items()}
        self._dsyms = [es.signals[n][0] for n in self._dnames]
        self._usyms = [es.signals[n][0] for n in self._unames]
        self._scalar = compile_scalar(
            [es.expressions[n].xreplace(subs) for n in self._exprs],
            [*self._syms, *self._eps_syms, *self._dsyms, *self._usyms],
        )
        self._phi_scalar = {
            name: phi_function(expr) for name, expr in self._phis.items()
        }
        if self._est is not None:
            Ad, b0, b1 = self._est.coefficients(self.dt)
            self._coef = (Ad, b0, b1)
            self._order = int(self._est.order)
            self._weights = [
                [float(w) for w in svf_output_weights(self._order, k)]
                for k in range(self._order)
            ]
            self._step = generate_filter_step(
                len(self._channels) + 1, Ad, b0, b1, self._est.tau,
                [len(es.signals[n]) - 1 for n in self._channels] + [0],
            )
        m = len(self.names)
        self._alarm_cols = (1 + 4 * m, 1 + 5 * m)  # the alarms' columns in a row
        idx = {n: i for i, n in enumerate(self._exprs)}
        self._iout = [
            (idx[f"r_{a}"], idx[f"lo_{a}"], idx[f"hi_{a}"], idx[f"a_{a}"]) for a in self.names
        ]
        # a set with derived signals takes the general path sample by sample (no _fast)
        general = self._est is None or bool(self._derived) or bool(self._raw)
        self._fast = None if general else generate_sample(self, subs)

    def _build_derived(self, needed: set[str]) -> None:
        """The derived signals' inputs (their sets, filtered channels); adds their signals."""
        self._dsets = []
        orders: dict[str, int] = {}
        for d in self._derived:
            inputs, es_in = _derived_inputs(self._plan.arrs, d)
            coefs = _derived_coefficients(self._plan.arrs, d, inputs)
            self._dsets.append((d, coefs, es_in.signals, es_in.compile()))
            for name, syms in es_in.signals.items():
                orders[name] = max(orders.get(name, 0), len(syms) - 1)
        needed |= set(orders)
        #: the signals the derived signals' inputs read, filtered on their own channels
        self._dchannels = sorted(orders)
        self._dbounds = {
            s.name: s.bound for s in self.arrs.graph.of_type(_sensor_type()) if s.bound
        }

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every sample: the next one starts the filters again (start-up bound).

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
        >>> mon.reset(); mon.samples
        0
        """
        #: the number of samples received since the start (or the last reset)
        self.samples = 0
        self._t_last: float | None = None
        self._state: list[float] = []
        self._static: list[float] = []
        # per sampled signal: the samples two and one before, max |2nd difference|, max |y|
        self._eps_state = [0.0] * (4 * len(self._samp))
        self._pending: tuple | None = None
        self._dstate: np.ndarray | None = None  # the derived inputs' filter states
        self._rsup: dict[str, float] = {}  # the raw terms' running maxima of their bounds
        self._pers = [deque(maxlen=self.persistence.n) for _ in self.names] \
            if self.persistence else []
        self._pers_count = [0] * len(self.names)
        self._reset_diagnosis()

    # ------------------------------------------------------------------ input
    def _block_arrays(self, block: Mapping[str, Any], derivatives):
        model = self.arrs.model
        if not isinstance(block, Mapping):
            raise DataError(f"{model}: a block is a mapping of signal arrays with 't'")
        if "t" not in block:
            raise DataError(f"{model}: the block has no time stamps 't'")
        t = np.atleast_1d(np.asarray(block["t"], dtype=float))
        if t.ndim != 1:
            raise DataError(f"{model}: time stamps 't' must be 1-D, got shape {t.shape}")
        n = t.shape[0]
        k0 = self.samples
        bad = ~np.isfinite(t)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DataError(f"{model}: time stamp 't' is not finite at sample {k0 + k}")
        prev = np.concatenate([[self._t_last], t]) if self._t_last is not None else t
        off = 1 if self._t_last is not None else 0
        if prev.shape[0] > 1:
            d = np.diff(prev)
            wrong = np.abs(d - self.dt) > UNIFORM_RTOL * self.dt
            if wrong.any():
                j = int(np.flatnonzero(wrong)[0])
                k = k0 + j + 1 - off
                what = "decreasing" if d[j] < 0 else "not uniform"
                raise DataError(
                    f"{model}: time stamps 't' are {what} at sample {k}: t = "
                    f"{float(prev[j + 1])!r} after {float(prev[j])!r}, the sample time is "
                    f"{self.dt!r}"
                )
        vals = {}
        for name in self.signals:
            if name not in block:
                raise DataError(f"{model}: signal {name!r} is missing from the block")
            y = np.asarray(block[name], dtype=float)
            y = np.full(n, float(y)) if y.ndim == 0 else y
            if y.shape != (n,):
                raise DataError(
                    f"{model}: signal {name!r} has {y.shape[0]} samples, 't' has {n}"
                )
            bad = ~np.isfinite(y)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DataError(
                    f"{model}: signal {name!r} is not finite ({y[k]}) at sample {k0 + k}"
                )
            vals[name] = y
        if self.method == "exact":
            ders = dict(derivatives or {})
            for name in self.signals:
                if len(self._es.signals[name]) > 1:
                    if name not in ders:
                        raise DataError(
                            f"{model}: method 'exact' needs the derivative of {name!r} "
                            "with each block (derivatives=)"
                        )
                    vals[f"{name}'"] = np.broadcast_to(
                        np.asarray(ders[name], dtype=float), (n,)
                    )
        return t, vals

    def update(
        self, block: Mapping[str, Any], derivatives: Mapping[str, Any] | None = None
    ) -> MonitorBlock:
        """Feed the next samples: a mapping of ``"t"`` and one value or array per signal.

        Sample 1 is released with sample 2 (its sampling bound is known then, see the
        module docstring): an update ending at sample 1 returns one sample fewer.

        Parameters
        ----------
        block : mapping
            ``"t"`` (a float or an array) and every signal in :attr:`signals` (floats or
            arrays of the same length); other keys are ignored.
        derivatives : mapping, optional
            Method ``"exact"``: the first derivative of every signal the ARRs differentiate.

        Returns
        -------
        MonitorBlock
            The samples released (see the module docstring for sample 1) and the events.

        Raises
        ------
        DataError
            A missing signal, a NaN or inf, time stamps that do not continue the previous
            block at the sample time (naming the signal and the sample, counted from the
            start).

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
        >>> mon.update({"t": [0.0, 1e-3], "U": 24.0, "i": [0.0, 0.0], "omega": 0.0}).t
        array([0.])
        """
        t0 = block.get("t") if type(block) is dict or isinstance(block, Mapping) else None
        scalar = type(t0) is float or (isinstance(t0, (int, float)) and not isinstance(t0, bool))
        if derivatives is None and scalar:
            return self.step(t0, block)  # one sample as floats: the fast path
        return self._update(block, derivatives)

    def _update(self, block: Mapping[str, Any], derivatives=None) -> MonitorBlock:
        t, vals = self._block_arrays(block, derivatives)
        n = t.shape[0]
        if n == 0:
            return MonitorBlock(self.names, [], [])
        self._record(t, vals)
        if self.method == "exact":
            return self._finish(t, self._exact_block(t, vals), [])
        # the derived signals' inputs: their filters run over the whole block at once
        dout = self._dfilter(vals, n) if self._derived else None
        if self._raw:  # the raw terms over the whole block at once (before filtering)
            vals = {**vals, **self._raw_block(vals)}
        rows: list[tuple] = []
        start = 0
        # the first samples one by one (the start, the held sample 1), short blocks too
        while start < n and (self.samples < 3 or n - start < _VECTOR_MIN):
            one = {k: float(v[start]) for k, v in vals.items()}
            dcol = None if dout is None else dout[:, :, start : start + 1]
            if self._raw:
                dcol = (dcol, [one[u] for u in self._unames])
            rows.extend(self._sample(float(t[start]), one, dcol))
            start += 1
        if start < n:
            sub = {k: v[start:] for k, v in vals.items()}
            dsub = None if dout is None else dout[:, :, start:]
            return self._finish(t[start:], self._vector_block(t[start:], sub, dsub), rows)
        return self._emit(rows)

    def step(self, t: float, values: Mapping[str, float]) -> MonitorBlock:
        """One sample given as floats: the fast path of :meth:`update` (no arrays).

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
        >>> mon.step(0.0, {"U": 24.0, "i": 0.0, "omega": 0.0}).alarms
        {'ARR1': array([False]), 'ARR2': array([False])}
        """
        if self._fast is None or self.samples < 3 or self._pending is not None:
            return self._update({**values, "t": t})
        if not abs(t - self._t_last - self.dt) <= UNIFORM_RTOL * self.dt:
            return self._update({**values, "t": t})  # the checks and their messages
        try:
            vals = {name: values[name] for name in self.signals}
        except (KeyError, TypeError):
            return self._update({**values, "t": t})
        for name, y in vals.items():
            # y - y is 0.0 for a finite float only (inf - inf and nan - nan are nan)
            if type(y) is not float or y - y != 0.0:
                if not isinstance(y, (int, float, np.floating)) or isinstance(y, bool):
                    return self._update({**values, "t": t})
                y = float(y)
                if not math.isfinite(y):
                    return self._update({**values, "t": t})
                vals[name] = y
        if self.diagnose:
            self._ring.put_one((t, *vals.values()))
        # the generated straight-line sample (as _sample's first branch), inlined
        for name, f in self._phi_scalar.items():
            vals[name] = f(vals)
        self.samples += 1
        self._t_last = t
        row = self._fast(self._state, self._eps_state, self._static, t,
                         *[vals[c] for c in self._channels])
        if self.persistence:
            row = self._persisted(row)
        out = MonitorBlock(self.names, [row], [])
        if self._detected is None:
            lo, hi = self._alarm_cols
            if True in row[lo:hi]:
                self._events_of(out)
        elif self.diagnose and not self._final and self.samples - 1 >= self._next_run:
            self._events_of(out)
        return out

    def flush(self) -> MonitorBlock:
        """The held sample, if any (a record that ends at sample 1).

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
        >>> _ = mon.update({"t": [0.0, 1e-3], "U": 24.0, "i": 0.0, "omega": 0.0})
        >>> mon.flush().t
        array([0.001])
        """
        rows: list[tuple] = []
        if self._pending is not None:
            rows.append(self._row(*self._pending[:2], [0.0] * len(self._samp), self._pending[2]))
            self._pending = None
        return self._emit(rows)

    # ------------------------------------------------------------------ scalar path
    def _sample(self, t: float, vals: dict[str, float], dcol=None) -> list[tuple]:
        """One sample through the generated scalar recurrences: the rows it releases.

        ``dcol``: the derived signals' filtered inputs at this sample (see _dfilter).
        """
        for name, f in self._phi_scalar.items():
            vals[name] = f(vals)
        raw = [vals[c] for c in self._channels]
        k = self.samples
        if k >= 2 and self._pending is None and self._fast is not None:
            self.samples = k + 1
            self._t_last = t
            row = self._fast(self._state, self._eps_state, self._static, t, *raw)
            return [self._persisted(row) if self.persistence else row]
        feed = self._start(raw, dcol) if k == 0 else self._step(self._state, raw)
        self.samples = k + 1
        self._t_last = t
        eps = self._eps_update(vals, k) if self._samp else []
        if self._samp and k == 1:
            self._pending = (t, feed, dcol)  # its sampling bound is known at sample 2
            return []
        if self._pending is not None:
            held = self._row(*self._pending[:2], eps, self._pending[2])
            self._pending = None
            return [held, self._row(t, feed, eps, dcol)]
        return [self._row(t, feed, eps, dcol)]

    def _start(self, raw: list[float], dcol=None) -> list[float]:
        """Steady state on the first sample, the static residuals of the start-up term;
        returns the first sample's filter outputs (the sample itself, zero derivatives)."""
        m = self._order
        state: list[float] = []
        feed: list[float] = []
        for name, y in zip(self._channels, raw, strict=True):
            state.extend([y] * m + [y])
            feed.extend([y] + [0.0] * (len(self._es.signals[name]) - 1))
        state.extend([0.0] * m + [0.0])  # the unit step behind phi: 0 at sample 0
        feed.append(0.0)
        self._state[:] = state
        first = {s.name: v for s, v in zip(self._syms, feed, strict=False)}
        for s in self._eps_syms:
            first[s.name] = 0.0
        dcol, ucol = dcol if self._raw else (dcol, [])
        if self._derived:
            dv = self._derived_values(dcol, {})
            for name, s in zip(self._dnames, self._dsyms, strict=True):
                first[s.name] = float(dv[name][0])
        for s, u in zip(self._usyms, ucol, strict=True):
            first[s.name] = u
        static = self._vector(first)
        self._static = [
            abs(float(static[f"r_{a}"])) + float(static[f"a_{a}"]) for a in self.names
        ]
        return feed

    def _eps_update(self, vals: dict[str, float], k: int) -> list[float]:
        """The causal sampling bounds at sample k (running max of backward 2nd differences)."""
        out = []
        st = self._eps_state
        for i, name in enumerate(self._samp):
            b = 4 * i
            y = vals[name]
            if k >= 2:
                d2 = abs(y - 2 * st[b + 1] + st[b])
                if d2 > st[b + 2]:
                    st[b + 2] = d2
            st[b], st[b + 1] = st[b + 1], y
            ay = abs(y)
            if ay > st[b + 3]:
                st[b + 3] = ay
            eps = SAMPLING_SAFETY * st[b + 2] / 8.0
            out.append(eps if eps > FLOOR * st[b + 3] else 0.0)
        return out

    def _row(self, t: float, feed: list[float], eps: list[float], dcol=None) -> tuple:
        """(t, r..., lo..., hi..., a..., alarm..., raw alarm...) of one sample."""
        dv: list[float] = []
        dcol, ucol = dcol if self._raw else (dcol, [])
        if self._derived:
            got = self._derived_values(dcol, dict(zip(self._samp, eps, strict=True)))
            dv = [float(got[name][0]) for name in self._dnames]
        v = self._scalar(*feed[:-1], *eps, *dv, *ucol)
        phi = 1.0 - feed[-1]
        r_, lo_, hi_, a_, al_, raw_ = [], [], [], [], [], []
        for j, (ir, ilo, ihi, ia) in enumerate(self._iout):
            r = v[ir]
            extra = self._static[j] * phi
            lo, hi, a = v[ilo] - extra, v[ihi] + extra, v[ia] + extra
            tol = ALARM_RTOL * max(abs(lo), abs(hi))
            alarm = r < lo - tol or r > hi + tol
            r_.append(r)
            lo_.append(lo)
            hi_.append(hi)
            a_.append(a)
            raw_.append(alarm)
            al_.append(self._persist(j, alarm) if self.persistence else alarm)
        return (t, *r_, *lo_, *hi_, *a_, *al_, *raw_)

    def _persisted(self, row: tuple) -> tuple:
        m = len(self.names)
        lo = 1 + 4 * m
        alarms = tuple(self._persist(j, row[1 + 5 * m + j]) for j in range(m))
        return (*row[:lo], *alarms, *row[lo + m :])

    def _persist(self, j: int, alarm: bool) -> bool:
        p = self.persistence
        if p is None:
            return alarm
        q = self._pers[j]
        if len(q) == p.n and q[0]:
            self._pers_count[j] -= 1
        q.append(alarm)
        if alarm:
            self._pers_count[j] += 1
        return self._pers_count[j] >= p.k

    # ------------------------------------------------------------------ vector path
    def _svf(self, s0: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The filters' states (m, channels, n) after each of ``y``'s samples (rows).

        Every channel at once (one row each): the batch filter's arithmetic element by
        element, one lfilter per lag over all rows; ``s0`` (channels, m + 1: the states
        and the last input) is updated in place.
        """
        m = self._order
        Ad, b0, b1 = self._coef
        p = Ad[0, 0]
        nc, n = y.shape
        y_ext = np.empty((nc, n + 1))
        y_ext[:, 0] = s0[:, m]
        y_ext[:, 1:] = y
        x = np.empty((m, nc, n + 1))
        x[:, :, 0] = s0[:, :m].T
        for j in range(m):
            f = b0[j] * y_ext[:, :-1] + b1[j] * y_ext[:, 1:]
            for q in range(j):
                f += Ad[j, q] * x[q, :, :-1]
            x[j, :, 1:] = lfilter([1.0], [1.0, -p], f, axis=1, zi=p * x[j, :, :1])[0]
        s0[:, :m] = x[:, :, -1].T
        s0[:, m] = y_ext[:, -1]
        return x[:, :, 1:]

    def _output(self, xs: np.ndarray, c: int, k: int) -> np.ndarray:
        """Derivative k of channel c from the filters' states ``xs``."""
        w = self._weights[k]
        acc = np.zeros(xs.shape[2])
        for j in range(self._order):
            if w[j] != 0.0:
                acc += w[j] * xs[j, c]
        return acc * (1.0 / self._est.tau**k) if k else acc

    def _dfilter(self, vals: dict[str, np.ndarray], n: int) -> np.ndarray:
        """The derived signals' input channels filtered: (channels, filter order, n).

        Their own filters, started in steady state on the first sample (as batch
        evaluation filters the inputs of a derived signal on their own).
        """
        m = self._order
        ys = np.array([vals[c] for c in self._dchannels], dtype=float).reshape(-1, n)
        out = np.zeros((ys.shape[0], m, n))
        i0 = 0
        if self._dstate is None:
            self._dstate = np.repeat(ys[:, :1], m + 1, axis=1)
            out[:, 0, 0] = ys[:, 0]  # the first sample: itself, zero derivatives
            i0 = 1
        if n > i0:
            xs = self._svf(self._dstate, ys[:, i0:])
            for c in range(ys.shape[0]):
                for k in range(m):
                    out[c, k, i0:] = self._output(xs, c, k)
        return out

    def _raw_block(self, vals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The raw terms of a block (RawTerms) and their bounds, the running maxima of the
        order > 0 bounds carried over from the earlier blocks (batch's _raw_outputs)."""
        out: dict[str, np.ndarray] = {}
        for plan in self._raw:
            value, dev, reg = _raw_terms(self._plan.arrs, plan, vals)
            out.update(_raw_outputs(plan, value, dev, reg, self._plan.gains, self._rsup))
        return out

    def _derived_values(self, dout: np.ndarray, eps: Mapping[str, Any]) -> dict[str, Any]:
        """The derived signals and their ``_dev`` from their filtered inputs ``dout`` and
        the sampling bounds ``eps`` by signal: batch's ``_derived_samples`` arithmetic."""
        n = dout.shape[2]
        out: dict[str, np.ndarray] = {}
        for d, coefs, sigs, f in self._dsets:
            feed = {}
            for name, syms in sigs.items():
                c = self._dchannels.index(name)
                for k, sym in enumerate(syms):
                    feed[sym.name] = dout[c, k]
            out.update(_derived_apply(d, coefs, f(feed), n, self._plan.gains, eps,
                                      self._dbounds))
        return out

    def _vector_block(
        self, t: np.ndarray, vals: dict[str, np.ndarray], dout: np.ndarray | None = None
    ) -> dict[str, Any]:
        """A block of samples (the filters started, sample 2 passed) in numpy."""
        n = t.shape[0]
        if self._phis:
            plain = {k: v for k, v in vals.items() if k not in self._phis}
            vals = {**vals, **self._plan.phi_samples(plain)}
        m = self._order
        feed: dict[str, np.ndarray] = {}
        # every channel at once, the unit step last
        nc = len(self._channels) + 1
        s0 = np.array(self._state).reshape(nc, m + 1)
        y = np.empty((nc, n))
        for c, name in enumerate(self._channels):
            y[c] = vals[name]
        y[-1] = 1.0
        xs = self._svf(s0, y)
        self._state[:] = s0.ravel().tolist()
        phi = 1.0 - xs[m - 1, -1]
        for c, name in enumerate(self._channels):
            for k, sym in enumerate(self._es.signals[name]):
                feed[sym.name] = self._output(xs, c, k)
        k0 = self.samples
        ne = len(self._samp)
        if ne:
            st = np.array(self._eps_state).reshape(ne, 4)
            y_ext = np.empty((ne, n + 2))
            y_ext[:, :2] = st[:, :2]
            for i, name in enumerate(self._samp):
                y_ext[i, 2:] = vals[name]
            d2 = np.abs(y_ext[:, 2:] - 2 * y_ext[:, 1:-1] + y_ext[:, :-2])
            mx = np.maximum.accumulate(np.concatenate([st[:, 2:3], d2], axis=1), axis=1)[:, 1:]
            ay = np.abs(y_ext[:, 2:])
            ay[:, 0] = np.maximum(ay[:, 0], st[:, 3])
            ay = np.maximum.accumulate(ay, axis=1)
            eps = SAMPLING_SAFETY * mx / 8.0
            eps = np.where(eps > FLOOR * ay, eps, 0.0)
            for i, sym in enumerate(self._eps_syms):
                feed[sym.name] = eps[i]
            st = np.column_stack([y_ext[:, -2], y_ext[:, -1], mx[:, -1], ay[:, -1]])
            self._eps_state[:] = st.ravel().tolist()
        if self._derived:
            epsd = {name: eps[i] for i, name in enumerate(self._samp)} if ne else {}
            got = self._derived_values(dout, epsd)
            for name, sym in zip(self._dnames, self._dsyms, strict=True):
                feed[sym.name] = got[name]
        for name, sym in zip(self._unames, self._usyms, strict=True):
            feed[sym.name] = vals[name]
        self.samples = k0 + n
        self._t_last = float(t[-1])
        out = self._vector(feed)
        cols = {}
        for j, a in enumerate(self.names):
            r = np.broadcast_to(np.asarray(out[f"r_{a}"], dtype=float), (n,))
            lo = np.broadcast_to(np.asarray(out[f"lo_{a}"], dtype=float), (n,))
            hi = np.broadcast_to(np.asarray(out[f"hi_{a}"], dtype=float), (n,))
            th = np.broadcast_to(np.asarray(out[f"a_{a}"], dtype=float), (n,))
            extra = self._static[j] * phi
            cols[a] = (r.copy(), lo - extra, hi + extra, th + extra)
        return cols

    def _exact_block(self, t: np.ndarray, vals: dict[str, np.ndarray]) -> dict[str, Any]:
        feed = {}
        for name, syms in self._es.signals.items():
            feed[syms[0].name] = vals[name]
            if len(syms) > 1:
                feed[syms[1].name] = vals[f"{name}'"]
        self.samples += t.shape[0]
        self._t_last = float(t[-1])
        out = self._vector(feed)
        n = t.shape[0]
        return {
            a: tuple(
                np.broadcast_to(np.asarray(out[f"{q}_{a}"], dtype=float), (n,)).copy()
                for q in ("r", "lo", "hi", "a")
            )
            for a in self.names
        }

    def _finish(self, t: np.ndarray, cols, rows: list[tuple]) -> MonitorBlock:
        """Alarms (with persistence) of a vector block, after the rows released before it."""
        alarms, raw = {}, {}
        for j, a in enumerate(self.names):
            r, lo, hi, _ = cols[a]
            tol = ALARM_RTOL * np.maximum(np.abs(lo), np.abs(hi))
            raw[a] = (r < lo - tol) | (r > hi + tol)
            if self.persistence is None:
                alarms[a] = raw[a]
            else:
                alarms[a] = np.array([self._persist(j, bool(x)) for x in raw[a]], dtype=bool)
        head = MonitorBlock(self.names, rows, [])._columns() if rows else None
        parts = {"r": 0, "lo": 1, "hi": 2, "a": 3}
        columns: dict[str, Any] = {"t": t if head is None else np.concatenate([head["t"], t])}
        for key in ("r", "lo", "hi", "a", "alarm", "raw"):
            this = {
                a: (alarms[a] if key == "alarm" else raw[a] if key == "raw"
                    else cols[a][parts[key]])
                for a in self.names
            }
            columns[key] = this if head is None else {
                a: np.concatenate([head[key][a], this[a]]) for a in self.names
            }
        out = MonitorBlock(self.names, rows, [], columns)
        self._events_of(out)
        return out

    def _emit(self, rows: list[tuple]) -> MonitorBlock:
        out = MonitorBlock(self.names, rows, [])
        if not rows:
            return out
        if self._detected is None:
            lo, hi = self._alarm_cols
            if any(any(row[lo:hi]) for row in rows):
                self._events_of(out)
        elif self.diagnose and not self._final and self.samples - 1 >= self._next_run:
            self._events_of(out)
        return out

    # ------------------------------------------------------------------ diagnosis
    def _init_diagnosis(self, diagnose, history, horizon, window, rerun, options) -> None:
        from bondgraph.diagnosis import MIN_WINDOW

        self.diagnose = bool(diagnose)
        self._diag_options = dict(options or {})
        self._diagnoser = None
        settle = self._settle_time()
        #: seconds of samples kept before the first alarm for the diagnosis
        self.history = float(history if history is not None else max(0.2, 5 * settle))
        #: seconds after the first alarm before the first verdict
        self.horizon = float(
            horizon if horizon is not None else 2 * settle + (MIN_WINDOW + 5) * self.dt
        )
        #: the longest span of samples diagnosed (seconds): the ring buffer's length
        self.window = float(window if window is not None else self.history + 4 * self.horizon)
        #: seconds between reruns of the diagnosis
        self.rerun = float(rerun if rerun is not None else max(settle, 10 * self.dt))
        for name in ("history", "horizon", "window", "rerun"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DataError(f"{self.arrs.model}: the diagnosis {name} must be positive")
        if self.window < self.history + self.horizon:
            raise DataError(
                f"{self.arrs.model}: the diagnosis window ({self.window:g} s) must hold the "
                f"history ({self.history:g} s) and the horizon ({self.horizon:g} s)"
            )
        self._buf_len = round(self.window / self.dt) + 1

    def _settle_time(self) -> float:
        """Time for the filter's step response to come within 1e-3 of 1."""
        if self._est is None:
            return 10 * self.dt
        tt = np.arange(4000) * self.dt
        step = np.ones(4000)
        step[0] = 0.0
        y = self._est.derivatives(tt, step, 0, name="step")[0]
        off = np.flatnonzero(np.abs(y - 1.0) > 1e-3)
        return float((off[-1] + 1) * self.dt) if off.size else self.dt

    def _reset_diagnosis(self) -> None:
        self._ring = SampleRing(self._buf_len)
        self._detected: float | None = None
        self._k_alarm = -1
        self._next_run = -1
        self._final = False
        self._verdict: Verdict | None = None

    def _record(self, t: np.ndarray, vals: dict[str, np.ndarray]) -> None:
        """Keep the block's samples in the ring buffer (for the diagnosis only)."""
        if self.diagnose:
            self._ring.put(t, [vals[s] for s in self.signals])

    def _record_one(self, t: float, vals: dict[str, float]) -> None:
        self._ring.put_one((t, *[vals[s] for s in self.signals]))

    def _first_alarm(self, block: MonitorBlock) -> int | None:
        if block._cols is None:
            m = len(self.names)
            lo, hi = 1 + 4 * m, 1 + 5 * m
            for i, row in enumerate(block._rows):
                if any(row[lo:hi]):
                    return i
            return None
        hits = [int(np.argmax(al)) for al in block.alarms.values() if al.any()]
        return min(hits) if hits else None

    def _events_of(self, block: MonitorBlock) -> None:
        """Detection on the released samples; the diagnosis when its samples are in."""
        if self._detected is None:
            hit = self._first_alarm(block)
            if hit is None:
                return
            t_alarm = float(block.t[hit])
            self._detected = t_alarm
            fired = tuple(a for a in self.names if block.alarms[a][hit])
            block.events.append(Detected(t_alarm, fired))
            if not self.diagnose:
                return
            # the index of the alarm among the samples received (one may be held)
            held = 1 if self._pending is not None else 0
            self._k_alarm = self.samples - held - len(block) + hit
            self._next_run = self._k_alarm + round(self.horizon / self.dt)
        if self.diagnose and not self._final and self.samples - 1 >= self._next_run:
            self._run_diagnosis(block)  # once per update: later runs see the same samples

    def _run_diagnosis(self, block: MonitorBlock) -> None:
        """The diagnosis of the samples since ``alarm - history`` (at most ``window``)."""
        from bondgraph.diagnosis import Diagnoser

        if self._diagnoser is None:
            self._diagnoser = Diagnoser(
                self.arrs, method=self.method, tau=self.tau, params=self.params,
                **self._diag_options,
            )
        first = max(0, self._k_alarm - round(self.history / self.dt))
        # the window from alarm - history on, at most `window` long (it may end inside the
        # block just received: the ring holds the samples of that block too)
        stop = min(self.samples, first + self._buf_len)
        self._final = self.samples - first >= self._buf_len
        rows = self._ring.slice(first, stop)
        data = {"t": rows[:, 0], **{s: rows[:, j + 1] for j, s in enumerate(self.signals)}}
        d = self._diagnoser(data)
        t_now = float(block.t[-1]) if len(block) else float(rows[-1, 0])
        cands = tuple(c.to_json() for c in d.consistent)
        status = "unexplained" if d.status == "healthy" else d.status
        new = self._verdict is None or (self._verdict.status, self._verdict.faults) != (
            status, tuple(c["fault"] for c in cands)
        )
        if new:
            self._verdict = Verdict(
                status, t_now, d.first_alarm_time, d.onset_estimate,
                (float(rows[0, 0]), float(rows[-1, 0])), cands,
            )
            block.events.append(self._verdict)
        best = d.best
        if best is not None:
            bound = None if best.bound is None else (float(best.bound[0]), float(best.bound[1]))
            block.events.append(Estimate(t_now, best.fault, best.estimate, bound, self._final))
        step = max(1, round(self.rerun / self.dt))
        while self._next_run <= self.samples - 1:
            self._next_run += step

    @property
    def verdict(self) -> Verdict | None:
        """The last verdict (None before the first diagnosis)."""
        return self._verdict

    # ------------------------------------------------------------------ batch view
    def evaluation(self, block: MonitorBlock) -> Evaluation:
        """A block as an :class:`~bondgraph.evaluation.Evaluation` (method ``"filter"``).

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
        >>> mon.evaluation(mon.update({"t": 0.0, "U": 1.0, "i": 0.0, "omega": 0.0}))
        Evaluation(1 samples, method 'filter', alarms: none)
        """
        return Evaluation(
            t=block.t, residuals=block.residuals, thresholds=block.thresholds,
            lower=block.lower, upper=block.upper, method=self.method, alarms=block.alarms,
        )

    def __repr__(self) -> str:
        return (
            f"Monitor({self.arrs.model}, {len(self.names)} ARR(s), dt = {self.dt:g} s, "
            f"method {self.method!r}, {self.samples} samples)"
        )
