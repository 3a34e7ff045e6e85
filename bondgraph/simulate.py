"""The built-in simulator: state equations compiled with :mod:`codegen`, integrated by scipy.

``simulate(bg, t_end, inputs=..., rate=..., faults=..., params=..., seed=...)`` integrates
the integral-causality state equations with a stiff-capable method (LSODA by default),
restarting at every fault time so that no discontinuity is stepped over, then samples the
sensors at ``rate`` with bounded uniform noise inside each sensor's stated error bound.

A run always returns or raises :class:`~bondgraph.errors.SimulationError` within its
budget: non-physical parameter values are rejected before integrating, and each segment
between fault times may spend at most ``max_evaluations`` evaluations of the right-hand
side (ten per sample by default); a run that diverges, blows up or chatters ends there,
the message naming the fault active in the segment, the parameters it changed, and any
non-finite input or discontinuous law.

By default PI/PIV controllers are compiled with the plant into one right-hand side and
LSODA steps in Fortran (``engine="compiled"``); ``engine="reference"`` keeps every
controller a Python call and scipy's step loop (:data:`ENGINES`).

Examples
--------
>>> from bondgraph import BondGraph, Se, One, R, I, Df
>>> bg = BondGraph("rl")
>>> for el in (Se("V", 1.0), One("j"), R("R1", 2.0), I("L1", 0.1), Df("i")):
...     _ = bg.add(el)
>>> for a, b in [("V", "j"), ("j", "R1"), ("j", "L1"), ("j", "i")]:
...     _ = bg.connect(a, b)
>>> run = simulate(bg, t_end=1.0, rate=100.0)
>>> round(float(run.true["i"][-1]), 6)   # V / R1 once settled
0.5
"""

from __future__ import annotations

import bisect
import itertools
import math
import numbers
import time
import types
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from bondgraph.controllers import ControlLaw, Controller, Discrete
from bondgraph.elements import Element, Sensor, Source, ValuedElement, t
from bondgraph.equations import StateEquations, state_equations
from bondgraph.errors import DerivationError, SimulationError
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from bondgraph.graph import Graph
from bondgraph.uncertainty import Uncertain
from codegen import compile_expressions, compile_scalar

if TYPE_CHECKING:  # scipy.integrate is imported when a run needs it (~0.4 s at start-up)
    from scipy.integrate import OdeSolver

__all__ = [
    "ENGINES",
    "EVALUATIONS_PER_SAMPLE",
    "MIN_EVALUATIONS",
    "NOISE_MODELS",
    "RESTART_EVALUATIONS",
    "Simulator",
    "Trajectory",
    "simulate",
]

InputSpec = float | Callable[[float], float] | sp.Expr | Controller

#: Default budget of right-hand-side evaluations per sample of an integration segment
#: (``max_evaluations``): about ten times what the test suite's heaviest run needs (SCARA,
#: catalog preset, parameters at corners: 0.6-0.95 per sample at 1 kHz).
EVALUATIONS_PER_SAMPLE = 10
#: The default budget of a segment with few samples is never below this.
MIN_EVALUATIONS = 20_000
#: Added to the default budget for each restart at a discrete controller's sample instant
#: (LSODA restarts at order 1: the SCARA under 500 Hz controllers needs 25-27 a restart).
RESTART_EVALUATIONS = 100

#: The simulator's engines (``run(engine=...)``).
ENGINES = {
    "compiled": (
        "the default: PI/PIV controllers compiled with the plant into one right-hand side, "
        "each reference evaluated once per time the solver asks for (one call for the "
        "references that share a source), and LSODA stepped in Fortran (scipy's odeint) "
        "between the sample times, its stiff steps given a Jacobian by grouped differences "
        "(one call); any failure is re-run with scipy's step loop, so that the error "
        "message is the reference engine's"
    ),
    "reference": (
        "the plant compiled alone, every controller called in Python at every evaluation, "
        "scipy's OdeSolver stepped in Python and sampled by its dense output: the engine "
        "the compiled one is tested against"
    ),
}

#: scipy.integrate's solvers by name (looked up in scipy.integrate when a run needs one)
_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")
# functions whose laws jump or kink: where a run stalls, they are the usual suspects
_DISCONTINUOUS = (sp.sign, sp.Abs, sp.Heaviside, sp.Piecewise, sp.Min, sp.Max, sp.floor, sp.ceiling)


@dataclass
class Trajectory:
    """The result of a simulation, sampled at the sensor rate.

    Attributes
    ----------
    t : ndarray
        Sample times.
    states : dict of str to ndarray
        Every state (the plant's and the controllers').
    inputs : dict of str to ndarray
        The inputs as commanded: what the controller or the user sent, which is what a
        diagnosis reads (as on a real robot, where the drive's output is not measured).
    measured : dict of str to ndarray
        What the sensors report: true value + bias faults + bounded noise.
    true : dict of str to ndarray
        The physical values the sensors look at.
    true_derivatives : dict of str to ndarray
        Exact time derivatives of the true values, from the state equations.
    faults : tuple of Fault
    params : dict of str to float
        The healthy parameter values of the run.
    sensor_bounds : dict of str to float
        Each sensor's error bound (0 when exact).
    applied : dict of str to ndarray
        The inputs as the plant received them: ``inputs`` with the actuator faults applied
        (empty when given by hand: then the same as ``inputs``).

    Examples
    --------
    >>> run = Trajectory(np.zeros(1), {}, {}, {"y": np.ones(1)}, {"y": np.ones(1)}, {})
    >>> run.signals()["y"]
    array([1.])
    """

    t: np.ndarray
    states: dict[str, np.ndarray]
    inputs: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]
    true: dict[str, np.ndarray]
    true_derivatives: dict[str, np.ndarray]
    faults: tuple[Fault, ...] = ()
    params: dict[str, float] = field(default_factory=dict)
    sensor_bounds: dict[str, float] = field(default_factory=dict)
    model: str = ""
    applied: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.applied:
            self.applied = dict(self.inputs)

    @property
    def commanded(self) -> dict[str, np.ndarray]:
        """The inputs as commanded (the same arrays as :attr:`inputs`)."""
        return self.inputs

    def signals(self, which: str = "measured") -> dict[str, np.ndarray]:
        """The known signals of the run: the commanded inputs plus the sensors (their
        ``"measured"`` or ``"true"`` values)."""
        if which not in ("measured", "true"):
            raise SimulationError(f"signals(): which must be 'measured' or 'true', not {which!r}")
        out = dict(self.inputs)
        out.update(self.measured if which == "measured" else self.true)
        return out

    def derivatives(self) -> dict[str, np.ndarray]:
        """Exact first derivatives of the sensors' reported values (biases are constant)."""
        return dict(self.true_derivatives)

    def __repr__(self) -> str:
        return (
            f"Trajectory({self.model!r}: {len(self.t)} samples over "
            f"[{self.t[0]:g}, {self.t[-1]:g}] s, sensors {sorted(self.measured)})"
        )


def _param_values(se: StateEquations, overrides: Mapping[str, float] | None) -> dict[str, float]:
    values: dict[str, float] = {}
    for sym, v in se.parameters.items():
        if isinstance(v, Uncertain):
            values[sym.name] = v.nominal
        elif isinstance(v, float | int) or (isinstance(v, sp.Expr) and v.is_number):
            values[sym.name] = float(v)
    for name, v in (overrides or {}).items():
        if sp.Symbol(name) not in se.parameters:
            raise SimulationError(f"{se.graph_name}: params names unknown parameter {name!r}")
        v = float(v.nominal if isinstance(v, Uncertain) else v)
        if not math.isfinite(v):
            raise SimulationError(f"{se.graph_name}: parameter {name!r} is not finite ({v})")
        values[name] = v
    return values


def _as_time_function(name: str, spec: InputSpec) -> Callable[[float], float]:
    if isinstance(spec, int | float):
        val = float(spec)
        if not math.isfinite(val):
            raise SimulationError(f"input {name!r} is not finite ({val})")
        return lambda _t: val
    if isinstance(spec, sp.Expr):
        if spec.is_number and not spec.is_finite:
            raise SimulationError(f"input {name!r} is not finite ({spec})")
        extra = spec.free_symbols - {t}
        if extra:
            raise SimulationError(f"input {name!r} uses symbols {extra}; only t is allowed")
        fn = compile_scalar([spec], [t])
        return lambda tt: fn(tt)[0]
    if callable(spec):
        return spec
    raise SimulationError(
        f"input {name!r} must be a number, a function of time, a sympy expression of t "
        f"or a controller, got {spec!r}"
    )


def _vectorised(fn: Callable[[float], float], ts: np.ndarray) -> np.ndarray:
    try:
        out = np.asarray(fn(ts), dtype=float)
        if out.shape == ts.shape:
            return out
    except (TypeError, ValueError):
        pass
    return np.array([float(fn(x)) for x in ts])


class Simulator:
    """A compiled simulator for one bond graph; reuse it for many runs.

    Parameters
    ----------
    bg : Graph

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sim = Simulator(dc_motor_joint())
    >>> run = sim.run(t_end=2.0, inputs={"U": 24.0}, rate=100.0)
    >>> run.true["omega"].shape
    (201,)
    """

    def __init__(self, bg: Graph) -> None:
        self.graph = bg
        self.equations = se = state_equations(bg)
        self.states = [str(x) for x in se.states]
        self.input_names = list(se.inputs)
        self.param_symbols = sorted(
            {s for e in [*se.rhs, *se.outputs.values()] for s in e.free_symbols}
            - set(se.states)
            - set(se.input_symbols.values())
            - {t},
            key=str,
        )
        args = [t, *se.states, *[se.input_symbols[u] for u in se.inputs], *self.param_symbols]
        self._args = args
        self._rhs = compile_scalar(se.rhs, args)
        self.output_names = list(se.outputs)
        self._out = compile_scalar(list(se.outputs.values()), args) if se.outputs else None
        derivs = {}
        for name in self.output_names:
            try:
                derivs[name] = se.output_derivative(name)
            except DerivationError:
                continue
        exprs = {f"y:{n}": h for n, h in se.outputs.items()}
        exprs.update({f"dy:{n}": d for n, d in derivs.items()})
        self._sample = compile_expressions(exprs, args[: len(args)]) if exprs else None
        self.sensors = {s.name: s for s in bg.of_type(Sensor)}
        # the element each parameter belongs to: its own value (checked against the
        # element's rule, e.g. a resistance >= 0) or a parameter of its law
        self._owner: dict[str, Element] = {}
        self._own_value: set[str] = set()
        for el in bg.elements.values():
            for sym in el.parameters:
                self._owner.setdefault(sym.name, el)
            if isinstance(el, ValuedElement) and el.uses_value:
                self._own_value.add(el.name)
        self._fused_cache: dict[tuple, _Fused] = {}
        self._outputs_only = None
        self._discontinuous = sorted(
            el.name
            for el in bg.elements.values()
            if any(
                isinstance(law, sp.Expr) and law.has(*_DISCONTINUOUS) for law in vars(el).values()
            )
        )

    def run(
        self,
        t_end: float,
        inputs: Mapping[str, InputSpec] | None = None,
        rate: float = 1000.0,
        faults: Sequence[Fault] = (),
        params: Mapping[str, float] | None = None,
        seed: int | None = None,
        *,
        x0: Mapping[str, float] | None = None,
        noise: bool | str = True,
        method: str = "LSODA",
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step: float | None = None,
        max_evaluations: int | None = None,
        timeout: float | None = None,
        engine: str = "compiled",
    ) -> Trajectory:
        """Simulate from t = 0 to ``t_end``; see :func:`simulate` for the parameters."""
        se, name = self.equations, self.graph.name
        if engine not in ENGINES:
            raise SimulationError(
                f"{name}: unknown engine {engine!r} (one of {', '.join(ENGINES)})"
            )
        if not (t_end > 0 and math.isfinite(t_end)):
            raise SimulationError(f"{name}: t_end must be a positive number, got {t_end}")
        if not (rate > 0 and math.isfinite(rate)):
            raise SimulationError(f"{name}: rate must be a positive number, got {rate}")
        inputs = dict(inputs or {})
        for key in inputs:
            if key not in self.input_names:
                raise SimulationError(
                    f"{name}: input {key!r} is not an input of the model "
                    f"(inputs: {', '.join(self.input_names) or 'none'})"
                )
        missing = [u for u in self.input_names if u not in inputs]
        if missing:
            raise SimulationError(f"{name}: no value given for input(s) {', '.join(missing)}")
        healthy = _param_values(se, params)
        absent = [s.name for s in self.param_symbols if s.name not in healthy]
        if absent:
            raise SimulationError(f"{name}: parameter(s) {', '.join(absent)} have no value")
        faults = tuple(faults)
        for f in faults:
            self._check_fault(f)
        noise = _noise_model(noise, name)

        controllers: list[tuple[int, Controller, int]] = []
        discrete: dict[int, Discrete] = {}
        held: dict[int, float] = {}  # the discrete outputs held on the current segment
        open_loop: dict[int, Callable[[float], float]] = {}
        n_x = len(self.states)
        offset = n_x
        for k, u in enumerate(self.input_names):
            spec = inputs[u]
            if isinstance(spec, Controller):
                for m in spec.measures:
                    if m not in self.output_names:
                        raise SimulationError(
                            f"{name}: controller of {u!r} measures {m!r}, not a sensor"
                        )
                if isinstance(spec, Discrete):
                    discrete[k] = spec
                    held[k] = spec.initial
                    open_loop[k] = lambda _t, k=k: held[k]
                else:
                    controllers.append((k, spec, offset))
                    offset += spec.n_states
            else:
                open_loop[k] = _as_time_function(u, spec)
        ctrl_inputs = {
            se.input_symbols[self.input_names[k]]
            for k in [*[k for k, _, _ in controllers], *discrete]
        }
        for out_name, h in se.outputs.items():
            if h.free_symbols & ctrl_inputs:
                raise SimulationError(
                    f"{name}: sensor {out_name!r} reads a controlled input directly "
                    "(an algebraic loop through the controller)"
                )
        X0 = np.zeros(offset)
        slots = {s: i for i, s in enumerate(self.states)}
        for k, ctrl, off in controllers:
            for j in range(ctrl.n_states):
                slots[f"z_{self.input_names[k]}_{j}"] = off + j
        # a discrete controller's inner states live outside the ODE, advanced per sample
        zd = {k: [0.0] * ctrl.inner_states for k, ctrl in discrete.items()}
        dslots = {
            f"z_{self.input_names[k]}_{j}": (k, j) for k, z in zd.items() for j in range(len(z))
        }
        for key, v in (x0 or {}).items():
            if key in dslots:
                zd[dslots[key][0]][dslots[key][1]] = float(v)
                continue
            if key not in slots:
                raise SimulationError(
                    f"{name}: x0 names unknown state {key!r} "
                    f"(states: {', '.join([*slots, *dslots])})"
                )
            X0[slots[key]] = float(v)
        out_index = {n: i for i, n in enumerate(self.output_names)}
        n_u = len(self.input_names)

        def input_values(tt, X, pvals, bias, act):
            u = [0.0] * n_u
            for k, fn in open_loop.items():
                u[k] = fn(tt)
            if controllers:
                y = self._out(tt, *X[:n_x], *u, *pvals)
                for k, ctrl, off in controllers:
                    reported = {m: y[out_index[m]] + bias.get(m, 0.0) for m in ctrl.measures}
                    u[k] = ctrl.control(tt, X[off : off + ctrl.n_states], reported)
            for k, f in act.items():
                u[k] = f.applied_to(u[k])
            return u

        calls = [0]  # right-hand-side evaluations, against the run's budget
        fused = None
        if engine == "compiled":
            fused = self._fused(controllers, offset) if controllers else self._fused([], n_x)

        def rhs(tt, X, pvals, bias, act):
            calls[0] += 1
            u = input_values(tt, X, pvals, bias, act)
            dx = self._rhs(tt, *X[:n_x], *u, *pvals)
            if not controllers:
                return dx
            y = self._out(tt, *X[:n_x], *u, *pvals)
            extra = []
            for _k, ctrl, off in controllers:
                reported = {m: y[out_index[m]] + bias.get(m, 0.0) for m in ctrl.measures}
                extra.extend(ctrl.derivative(tt, X[off : off + ctrl.n_states], reported))
            return [*dx, *extra]

        cuts = sorted({0.0, float(t_end), *[f.at for f in faults if 0.0 < f.at < t_end]})
        n_samples = math.floor(t_end * rate + 1e-9) + 1
        ts = np.arange(n_samples) / rate
        segments = [(a, b, *self._active(faults, a, healthy)) for a, b in itertools.pairwise(cuts)]
        for a, _b, pvals, _bias, _act in segments:  # before integrating anything
            self._check_physical(pvals, faults, a, params)
        from scipy.integrate import LSODA

        solver_cls = _solver_class(method, name)
        native = fused is not None and solver_cls is LSODA
        deadline = None
        if timeout is not None:
            if not (timeout > 0 and math.isfinite(timeout)):
                raise SimulationError(f"{name}: timeout must be a positive number, got {timeout}")
            deadline = time.perf_counter() + timeout
        options = {
            "rtol": rtol,
            "atol": atol,
            "max_step": max_step if max_step else 10.0 / rate,
        }
        names = [*self.states, *[None] * (offset - n_x)]
        for key, i in slots.items():
            names[i] = key

        # the discrete controllers' sample instants, snapped onto fault times they meet
        instants: dict[float, list[int]] = {}
        for k, ctrl in discrete.items():
            for tk in ctrl.instants(t_end):
                # on the sensors' grid when it falls there (0.01 * 57 != 57 / 1000 in
                # floating point): a sensor sample at t_k then sees the new held value
                j = round(tk * rate)
                tk = j / rate if abs(tk * rate - j) <= 1e-9 * max(1.0, j) else tk
                near = [c for c in cuts if abs(c - tk) <= 1e-9 * ctrl.period]
                instants.setdefault(near[0] if near else tk, []).append(k)
        pipeline = {k: [ctrl.initial] * ctrl.delay for k, ctrl in discrete.items()}

        def sample_discrete(tk, X, pvals, bias, act):
            # what each ADC reads at t_k (outputs of the plant as it is at t_k), then ZOH
            u = input_values(tk, X, pvals, bias, act)
            y = self._out(tk, *X[:n_x], *u, *pvals)
            for k in instants[tk]:
                ctrl = discrete[k]
                reported = {m: y[out_index[m]] + bias.get(m, 0.0) for m in ctrl.measures}
                out, zd[k] = ctrl.sample(tk, zd[k], reported)
                pipeline[k].append(out)
                held[k] = pipeline[k].pop(0)

        Xs = np.empty((offset, n_samples))
        Zs = {k: np.zeros((len(z), n_samples)) for k, z in zd.items()}
        last_step = None
        seg_params = []
        X = X0
        for a, b, pvals, bias, act in segments:
            last = b == cuts[-1]
            lo = int(np.searchsorted(ts, a, "left"))
            hi = int(np.searchsorted(ts, b, "right" if last else "left"))
            pieces = sorted({a, b, *[tk for tk in instants if a < tk < b]})
            budget = _budget(max_evaluations, hi - lo, name)
            if max_evaluations is None:
                budget += RESTART_EVALUATIONS * (len(pieces) - 2)
            calls[0] = 0
            for a2, b2 in itertools.pairwise(pieces):
                if a2 in instants:
                    sample_discrete(a2, X, pvals, bias, act)
                lo2 = int(np.searchsorted(ts, a2, "left"))
                hi2 = hi if b2 == b else int(np.searchsorted(ts, b2, "left"))
                culprit = _Culprit(
                    self,
                    faults,
                    (a2, b2),
                    pvals,
                    params,
                    input_values,
                    (pvals, bias, act),
                    names,
                    X,
                )
                if a2 == a:  # the parameters change only here
                    culprit.check_start(rhs)
                piece_options = options
                if a2 != a and last_step:
                    # a restart at a sample instant (the plant's laws unchanged): start
                    # from the step the solver had reached, not from a cautious guess
                    piece_options = {**options, "first_step": min(last_step, b2 - a2)}
                if fused is None:
                    fun = lambda tt, x, args=(pvals, bias, act): rhs(tt, x, *args)  # noqa: E731
                    watch = jac = None
                else:
                    scale = atol / rtol if rtol > 0 else 1.0
                    fun, watch, jac = fused.rhs(open_loop, pvals, bias, act, calls, scale)
                stepped = (
                    fun,
                    solver_cls,
                    (a2, b2),
                    X,
                    ts[lo2:hi2],
                    Xs[:, lo2:hi2],
                    piece_options,
                    calls,
                    budget,
                    deadline,
                    culprit,
                )
                if native:
                    X, last_step = self._integrate_native(*stepped, watch, jac)
                else:
                    X, last_step = self._integrate(*stepped)
                for k, z in zd.items():
                    Zs[k][:, lo2:hi2] = np.asarray(z, dtype=float)[:, None]
                # a slice, not a mask: a run may have thousands of pieces
                seg_params.append((slice(lo2, hi2), pvals, bias, act, dict(held)))
        return self._sample_run(
            ts,
            Xs,
            seg_params,
            controllers,
            open_loop,
            healthy,
            faults,
            noise,
            seed,
            discrete,
            Zs,
        )

    def _outputs(self, data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The sensors' true values on the samples (``y:<name>``), without their derivatives
        (which cost a whole right-hand side each): what the controllers read."""
        if self._outputs_only is None:
            exprs = {f"y:{n}": h for n, h in self.equations.outputs.items()}
            self._outputs_only = compile_expressions(exprs, self._args)
        return self._outputs_only(data, check=False)

    def _integrate(
        self, fun, solver_cls, span, X, ts, out, options, calls, budget, deadline, culprit
    ) -> tuple[np.ndarray, float | None]:
        """Step from span[0] to span[1], filling ``out`` at ``ts``; the end state and the
        last step size.

        The step loop of ``solve_ivp``, sampled as it goes (memory stays bounded) and
        watched: a run that exhausts its budget of evaluations or its time, whose state
        stops being finite, or whose solver gives up, ends with the likely culprit named.
        """
        a, b = span
        solver = solver_cls(fun, a, X, b, **options)
        step, times, j, n = solver.step, ts.tolist(), 0, len(ts)
        isfinite = math.isfinite
        try:
            while solver.status == "running":
                message = step()
                tt = solver.t
                if solver.status == "failed":
                    culprit.fail(f"the solver gave up at t = {tt:.6g} s ({message})", solver)
                if j < n and times[j] <= tt:
                    k = bisect.bisect_right(times, tt, j)
                    out[:, j:k] = solver.dense_output()(ts[j:k])
                    j = k
                # the sum is finite iff every state is (short of a 1e308 overflow: divergence)
                if not isfinite(solver.y.sum()):
                    culprit.fail(f"the state became non-finite at t = {tt:.6g} s", solver)
                if calls[0] > budget:
                    culprit.fail(
                        f"{calls[0]} evaluations of the right-hand side (the segment's budget, "
                        f"max_evaluations={budget}) reached only t = {tt:.6g} s",
                        solver,
                        hint="raise max_evaluations= if the run really needs that many",
                    )
                if deadline is not None and time.perf_counter() > deadline:
                    culprit.fail(f"the timeout ran out at t = {tt:.6g} s", solver)
        except (ArithmeticError, ValueError) as exc:
            # generated code divides by a parameter that is zero, or a law leaves its domain
            culprit.fail(f"evaluating the model raised {type(exc).__name__}: {exc}", solver)
        return solver.y, solver.step_size

    def _integrate_native(
        self,
        fun,
        solver_cls,
        span,
        X,
        ts,
        out,
        options,
        calls,
        budget,
        deadline,
        culprit,
        watch,
        jac=None,
    ) -> tuple[np.ndarray, float | None]:
        """:meth:`_integrate` with LSODA stepped in Fortran (scipy's odeint): the same
        Fortran code, tolerances, step bounds and critical time, sampled by LSODA's own
        interpolation, with no Python between the evaluations.  ``jac`` (the Jacobian of
        :meth:`_Fused.rhs`, one Python call instead of LSODA's one evaluation per state)
        serves LSODA's stiff steps.

        The right-hand side watches the budget, the timeout and the states' finiteness
        (``watch``); on any failure the piece is integrated again by :meth:`_integrate`,
        whose error message (or result) is the reference engine's.
        """
        from scipy.integrate import ODEintWarning, odeint

        a, b = span
        inner = ts[ts > a]
        tout = np.concatenate(([a], inner, [] if inner.size and inner[-1] == b else [b]))
        start = calls[0]
        watch.arm(budget, deadline)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ODEintWarning)
                sol, info = odeint(
                    fun,
                    X,
                    tout,
                    tfirst=True,
                    full_output=True,
                    rtol=options["rtol"],
                    atol=options["atol"],
                    tcrit=[b],
                    h0=options.get("first_step") or 0.0,
                    hmax=options["max_step"],
                    mxstep=int(min(budget, 2**31 - 1)),
                    Dfun=jac,
                    col_deriv=jac is not None,
                )
            ok = info["message"] == "Integration successful."
        except (_AbortError, ArithmeticError, ValueError):
            ok = False
        finally:
            watch.disarm()
        if not ok:
            if watch.y is not None and deadline is not None and time.perf_counter() > deadline:
                # stopped by the watch: where the run was when the time ran out
                where = types.SimpleNamespace(t=watch.t, y=watch.y, step_size=None)
                culprit.fail(f"the timeout ran out at t = {watch.t:.6g} s", where)
            calls[0] = start
            return self._integrate(
                fun, solver_cls, span, X, ts, out, options, calls, budget, deadline, culprit
            )
        m = inner.size
        out[:, out.shape[1] - m :] = sol[1 : 1 + m].T
        if out.shape[1] > m:  # a sample at the piece's start: its initial state
            out[:, 0] = sol[0]
        return sol[-1].copy(), float(info["hu"][-1])

    def _fused(self, controllers, n_states: int) -> _Fused | None:
        """The plant and the controllers' laws compiled together (cached by structure), or
        None when a controller gives no symbolic law (:meth:`Controller.law`): the run then
        takes the reference engine, calling the controllers in Python."""
        # the laws over plain symbols of the reported values (cheap to build for every run);
        # the outputs and biases replace them once, when the structure is compiled
        reported = {m: sp.Symbol(f"_y_{m}") for m in self.output_names}
        laws: dict[int, ControlLaw] = {}
        for k, ctrl, off in controllers:
            z = [sp.Symbol(f"_z{off + j}") for j in range(ctrl.n_states)]
            law = ctrl.law(z, {m: reported[m] for m in ctrl.measures}, self.input_names[k])
            if law is None:
                return None
            laws[k] = law
        key = tuple(
            (k, off, law.structure, tuple(law.values), tuple(law.signals))
            for (k, _c, off), law in zip(controllers, laws.values(), strict=True)
        )
        if key not in self._fused_cache:
            self._fused_cache[key] = _Fused.compile(self, controllers, laws, n_states)
        return self._fused_cache[key].bind(laws)

    def _check_physical(self, pvals, faults, at, overrides) -> None:
        """Reject parameter values that make an element non-physical, naming who set them."""
        for sym, v in zip(self.param_symbols, pvals, strict=True):
            el = self._owner.get(sym.name)
            if sym.name in self._own_value:
                problem = el.value_problem(v)
                what = f"{el.kind} {el.name!r}"
            else:
                problem = None if math.isfinite(v) else f"it must be finite, got {v}"
                what = f"parameter {sym.name!r}" + (f" of {el.kind} {el.name!r}" if el else "")
            if problem:
                raise SimulationError(
                    f"{self.graph.name}: {_set_by(sym.name, faults, at, overrides)} makes "
                    f"{what} non-physical from t = {at:g} s: {problem}"
                )

    def _check_fault(self, f: Fault) -> None:
        name = self.graph.name
        if isinstance(f, SensorBias) and f.sensor not in self.sensors:
            raise SimulationError(f"{name}: bias on unknown sensor {f.sensor!r}")
        if isinstance(f, ParameterChange) and sp.Symbol(f.parameter) not in self.param_symbols:
            raise SimulationError(f"{name}: change of unknown parameter {f.parameter!r}")
        if isinstance(f, ActuatorFault) and f.input not in self.input_names:
            raise SimulationError(f"{name}: fault on unknown input {f.input!r}")
        if not isinstance(f, SensorBias | ParameterChange | ActuatorFault):
            raise SimulationError(f"{name}: unknown fault {f!r}")

    def _active(self, faults, at, healthy):
        values = dict(healthy)
        bias: dict[str, float] = {}
        act: dict[int, ActuatorFault] = {}
        for f in sorted(faults, key=lambda f: f.at):  # stable: equal times keep their order
            if f.at > at:
                continue
            if isinstance(f, ParameterChange):
                values[f.parameter] = f.applied_to(values[f.parameter])
            elif isinstance(f, SensorBias):
                bias[f.sensor] = bias.get(f.sensor, 0.0) + f.bias
            else:
                k = self.input_names.index(f.input)
                # several faults on one input act one after the other, in time order
                act[k] = _Chained(act[k], f) if k in act else f
        return [values[s.name] for s in self.param_symbols], bias, act

    def _sample_run(
        self,
        ts,
        Xs,
        seg_params,
        controllers,
        open_loop,
        healthy,
        faults,
        noise,
        seed,
        discrete=None,
        Zs=None,
    ) -> Trajectory:
        n = len(ts)
        n_x = len(self.states)
        discrete = discrete or {}
        U = np.zeros((len(self.input_names), n))
        for k, fn in open_loop.items():
            if k not in discrete:
                U[k] = _vectorised(fn, ts)
        P = np.zeros((len(self.param_symbols), n))
        B = {s: np.zeros(n) for s in self.output_names}
        for mask, pvals, bias, _act, held in seg_params:
            P[:, mask] = np.asarray(pvals, dtype=float)[:, None]
            for s, b in bias.items():
                B[s][mask] = b
            for k, v in held.items():  # what the discrete controllers held on the piece
                U[k, mask] = v
        data = {str(s): Xs[i] for i, s in enumerate(self._args[1 : 1 + n_x])}
        data["t"] = ts
        pdata = {s.name: P[i] for i, s in enumerate(self.param_symbols)}
        if controllers:
            zero_u = {u: np.zeros(n) for u in self.input_names}
            y0 = self._outputs({**data, **zero_u, **pdata}) if self.output_names else {}
            for k, ctrl, off in controllers:
                reported = {m: y0[f"y:{m}"] + B[m] for m in ctrl.measures}
                try:
                    U[k] = ctrl.control(ts, Xs[off : off + ctrl.n_states], reported)
                except (TypeError, ValueError):  # a reference that does not vectorise
                    U[k] = [
                        ctrl.control(
                            tk,
                            Xs[off : off + ctrl.n_states, j],
                            {m: v[j] for m, v in reported.items()},
                        )
                        for j, tk in enumerate(ts)
                    ]
        commanded = {u: U[k].copy() for k, u in enumerate(self.input_names)}
        for mask, _p, _b, act, _h in seg_params:
            for k, f in act.items():
                U[k, mask] = f.applied_to(U[k, mask])
        udata = {u: U[k] for k, u in enumerate(self.input_names)}
        sampled = self._sample({**data, **udata, **pdata}, check=False) if self._sample else {}
        true = {s: sampled[f"y:{s}"] for s in self.output_names}
        dtrue = {s: sampled[f"dy:{s}"] for s in self.output_names if f"dy:{s}" in sampled}
        rng = np.random.default_rng(seed)
        measured = {}
        bounds = {}
        for s in self.output_names:
            sensor = self.sensors[s]
            bound = sensor.bound or 0.0
            bounds[s] = bound
            q = sensor.resolution
            if q:  # an encoder: quantised, with the rest of the bound as noise
                noise_s = _noise(rng, noise, bound - q / 2, n)
                measured[s] = np.round((true[s] + noise_s) / q) * q + B[s]
            else:
                measured[s] = true[s] + B[s] + _noise(rng, noise, bound, n)
        states = {s: Xs[i] for i, s in enumerate(self.states)}
        for k, ctrl, off in controllers:
            for j in range(ctrl.n_states):
                states[f"z_{self.input_names[k]}_{j}"] = Xs[off + j]
        for k, Z in (Zs or {}).items():
            for j, row in enumerate(Z):
                states[f"z_{self.input_names[k]}_{j}"] = row
        return Trajectory(
            t=ts,
            states=states,
            inputs=commanded,
            measured=measured,
            true=true,
            true_derivatives=dtrue,
            faults=tuple(faults),
            params=dict(healthy),
            sensor_bounds=bounds,
            model=self.graph.name,
            applied=udata,
        )


#: The sensor-noise models of ``simulate(noise=...)``: the spread of each relative to the
#: sensor's error bound b, and the share of samples beyond the bound.
NOISE_MODELS = {
    "uniform": "uniform on [-b, b]: never beyond the bound (the default, noise=True)",
    "gaussian": "normal with standard deviation b/2: 4.55 % of samples beyond the bound",
    "laplace": "Laplace with scale b/3: exp(-3) = 4.98 % of samples beyond the bound",
}


def _noise_model(noise, graph: str) -> str | None:
    if noise is False or noise is None:
        return None
    if noise is True:
        return "uniform"
    if isinstance(noise, str) and noise in NOISE_MODELS:
        return noise
    raise SimulationError(
        f"{graph}: noise must be True, False or one of {', '.join(NOISE_MODELS)}, got {noise!r}"
    )


def _noise(rng: np.random.Generator, model: str | None, bound: float, n: int):
    """``n`` noise samples of a sensor with error bound ``bound`` (0.0 when exact)."""
    if model is None or not bound > 0:
        return 0.0
    if model == "uniform":
        return rng.uniform(-bound, bound, n)
    if model == "gaussian":
        return rng.normal(0.0, bound / 2, n)
    return rng.laplace(0.0, bound / 3, n)


class _AbortError(Exception):
    """Raised by the compiled engine's right-hand side to stop odeint (budget, timeout,
    a non-finite state): the piece is then integrated again by the step loop."""


class _Watch:
    """What the compiled right-hand side checks at every evaluation while odeint runs."""

    def __init__(self) -> None:
        self.armed = False
        self.budget = 0
        self.deadline = math.inf
        self.t = 0.0
        self.y: np.ndarray | None = None

    def arm(self, budget: int, deadline: float | None) -> None:
        self.armed, self.budget = True, budget
        self.deadline = math.inf if deadline is None else deadline

    def disarm(self) -> None:
        self.armed = False


@dataclass(frozen=True)
class _Fused:
    """One compiled right-hand side: the plant with the controllers' laws substituted for
    the inputs they drive (``gain * u + offset`` for an actuator fault), the controllers'
    state derivatives after the plant's.

    Arguments of :attr:`fn`: t, the states (plant then controllers), the open-loop inputs,
    the controllers' references, the parameters, the controllers' gains, the biases of the
    sensors they read, and the actuator faults' gains and offsets of the inputs they drive.

    :attr:`groups` are the states grouped for the Jacobian by differences (Curtis, Powell
    and Reid): no two states of a group appear in one derivative, so one evaluation with
    every state of a group moved gives all their columns (the SCARA: 16 states, 51
    nonzeros, a handful of groups).  Each group is ``(columns, rows, cols)``: its states,
    and the Jacobian's nonzeros they own as row and column indices.
    """

    fn: Callable[..., list[float]]
    controlled: tuple[int, ...]
    open_inputs: tuple[int, ...]
    gains: tuple[sp.Symbol, ...]
    signals: tuple[sp.Symbol, ...]
    biased: tuple[str, ...]
    gain_values: tuple[float, ...] = ()
    signal_fns: tuple[Callable[[float], float], ...] = ()
    groups: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()

    @classmethod
    def compile(cls, sim: Simulator, controllers, laws: dict[int, ControlLaw], n_states: int):
        se = sim.equations
        n_x = len(sim.states)
        controlled = tuple(laws)
        open_inputs = tuple(k for k in range(len(sim.input_names)) if k not in laws)
        gains = tuple(s for law in laws.values() for s in law.values)
        signals = tuple(s for law in laws.values() for s in law.signals)
        biased = tuple(sorted({m for _k, c, _o in controllers for m in c.measures}))
        if not laws:  # the plant alone: the simulator's own compiled right-hand side
            groups = _column_groups(se.rhs, se.states)
            return cls(sim._rhs, (), open_inputs, (), (), (), groups=groups)
        gain_of = {k: sp.Symbol(f"_gain{k}") for k in controlled}
        offset_of = {k: sp.Symbol(f"_offset{k}") for k in controlled}
        reported = {
            sp.Symbol(f"_y_{m}"): h + sp.Symbol(f"_bias_{m}") for m, h in se.outputs.items()
        }
        applied = {
            se.input_symbols[sim.input_names[k]]: gain_of[k] * law.output.xreplace(reported)
            + offset_of[k]
            for k, law in laws.items()
        }
        exprs = [e.xreplace(applied) for e in se.rhs]
        exprs += [d.xreplace(reported) for law in laws.values() for d in law.derivatives]
        args = [
            t,
            *se.states,
            *[sp.Symbol(f"_z{i}") for i in range(n_x, n_states)],
            *[se.input_symbols[sim.input_names[k]] for k in open_inputs],
            *signals,
            *sim.param_symbols,
            *gains,
            *[sp.Symbol(f"_bias_{m}") for m in biased],
            *gain_of.values(),
            *offset_of.values(),
        ]
        groups = _column_groups(exprs, args[1 : 1 + n_states])
        fn = compile_scalar(exprs, args)
        return cls(fn, controlled, open_inputs, gains, signals, biased, groups=groups)

    def bind(self, laws: dict[int, ControlLaw]) -> _Fused:
        """The same code with one run's gains and references."""
        values = {s: v for law in laws.values() for s, v in law.values.items()}
        fns = {s: f for law in laws.values() for s, f in law.signals.items()}
        return _Fused(
            self.fn,
            self.controlled,
            self.open_inputs,
            self.gains,
            self.signals,
            self.biased,
            tuple(values[s] for s in self.gains),
            tuple(fns[s] for s in self.signals),
            self.groups,
        )

    def rhs(self, open_loop, pvals, bias, act, calls, scale: float = 1.0):
        """The right-hand side ``f(t, x)`` of one piece of a run, its watch, and its
        Jacobian ``jac(t, x)`` (transposed, for odeint's ``col_deriv``).

        The open-loop inputs and the references are evaluated once per time asked for
        (a solver evaluates several times at one time: corrector iterations, Jacobian).
        The Jacobian is by forward differences, one evaluation per group of
        :attr:`groups`, each state moved by ``sqrt(eps) max(|x|, scale)`` (``scale`` =
        atol / rtol: the size below which a state is noise to the solver).
        """
        factors, offsets = [], []
        for k in self.controlled:
            f = act.get(k)
            offset = f.applied_to(0.0) if f is not None else 0.0
            factors.append(f.applied_to(1.0) - offset if f is not None else 1.0)
            offsets.append(offset)
        tail = (
            *pvals,
            *self.gain_values,
            *[bias.get(m, 0.0) for m in self.biased],
            *factors,
            *offsets,
        )
        open_fns = [(open_loop[k], act.get(k)) for k in self.open_inputs]
        fn = self.fn
        rows, picks = _signal_rows(self.signal_fns)
        watch = _Watch()
        memo: list = [None, ()]
        isfinite, clock = math.isfinite, time.perf_counter

        def f(tt, X):
            calls[0] += 1
            xs = X.tolist()
            if watch.armed and (
                calls[0] > watch.budget or not isfinite(sum(xs)) or clock() > watch.deadline
            ):
                watch.t, watch.y = tt, np.array(X, dtype=float)
                raise _AbortError
            if tt != memo[0]:
                vals = [u(tt) if a is None else a.applied_to(u(tt)) for u, a in open_fns]
                got = [r(tt) for r in rows]
                vals.extend([got[a] if b is None else got[a][b] for a, b in picks])
                memo[0], memo[1] = tt, (*vals, *tail)  # every argument after the states
            return fn(tt, *xs, *memo[1])

        n = sum(len(cols) for cols, _r, _c in self.groups)
        groups = [(cols.tolist(), nz, cc) for cols, nz, cc in self.groups]
        root = math.sqrt(np.finfo(float).eps)
        steps = np.empty(n)
        zeros, asarray, fabs = np.zeros, np.asarray, math.fabs

        def jac(tt, X):
            # the evaluations of f that LSODA's own difference Jacobian would have spent
            calls[0] += 1 + len(groups)
            xs = X.tolist()
            if tt != memo[0]:
                f(tt, X)
                calls[0] -= 1
            rest = memo[1]
            f0 = asarray(fn(tt, *xs, *rest))
            out = zeros((n, n))  # out[j, i] = df_i / dx_j: the transpose, C order
            for cols, nz, cc in groups:
                moved = list(xs)
                for j in cols:
                    x = xs[j]
                    moved[j] = x + root * max(fabs(x), scale)
                    steps[j] = moved[j] - x  # the step as represented
                df = asarray(fn(tt, *moved, *rest)) - f0
                out[cc, nz] = df[nz] / steps[cc]
            return out

        return f, watch, jac


def _signal_rows(fns) -> tuple[list[Callable], list[tuple[int, int | None]]]:
    """The references evaluated once per time: a reference with a ``source`` whose
    ``row(t)`` gives several signals at once (and its ``index`` in it) shares that call
    with the others of its source; any other is called alone.  Returns the calls, and for
    each reference (call, index in its row or None)."""
    calls: list[Callable] = []
    where: dict[int, int] = {}
    picks: list[tuple[int, int | None]] = []
    for r in fns:
        source = getattr(r, "source", None)
        if callable(getattr(source, "row", None)) and isinstance(getattr(r, "index", None), int):
            if id(source) not in where:
                where[id(source)] = len(calls)
                calls.append(source.row)
            picks.append((where[id(source)], r.index))
        else:
            picks.append((len(calls), None))
            calls.append(r)
    return calls, picks


def _column_groups(exprs, states) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
    """The states grouped greedily so that no two of a group appear in one expression,
    with the nonzeros each group owns (see :class:`_Fused`)."""
    index = {s: j for j, s in enumerate(states)}
    rows_of: list[list[int]] = [[] for _ in states]
    for i, e in enumerate(exprs):
        for s in e.free_symbols:
            if s in index:
                rows_of[index[s]].append(i)
    groups: list[tuple[list[int], set[int]]] = []
    for j in range(len(states)):
        for cols, taken in groups:
            if taken.isdisjoint(rows_of[j]):
                cols.append(j)
                taken.update(rows_of[j])
                break
        else:
            groups.append(([j], set(rows_of[j])))
    out = []
    for cols, _taken in groups:
        rows = [i for j in cols for i in sorted(rows_of[j])]
        owner = [j for j in cols for _i in rows_of[j]]
        out.append((np.array(cols), np.array(rows, dtype=int), np.array(owner, dtype=int)))
    return tuple(out)


@dataclass(frozen=True)
class _Chained:
    """Two actuator faults on one input: the second acts on what the first lets through."""

    first: object
    second: ActuatorFault

    def applied_to(self, u):
        return self.second.applied_to(self.first.applied_to(u))


def _solver_class(method: str | type[OdeSolver], graph: str) -> type[OdeSolver]:
    import scipy.integrate

    if isinstance(method, type) and issubclass(method, scipy.integrate.OdeSolver):
        return method
    if isinstance(method, str) and method in _METHODS:
        return getattr(scipy.integrate, method)
    raise SimulationError(
        f"{graph}: unknown integration method {method!r} (one of {', '.join(_METHODS)})"
    )


def _budget(max_evaluations: int | None, n_samples: int, graph: str) -> int:
    """The budget of right-hand-side evaluations of a segment with ``n_samples`` samples."""
    if max_evaluations is None:
        return max(MIN_EVALUATIONS, EVALUATIONS_PER_SAMPLE * n_samples)
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int | float):
        raise SimulationError(f"{graph}: max_evaluations must be a number, got {max_evaluations!r}")
    if not max_evaluations >= 1:
        raise SimulationError(f"{graph}: max_evaluations must be >= 1, got {max_evaluations}")
    return int(min(max_evaluations, 2**62))


def _shown(value: object) -> str:
    """A value for a message: a real number (numpy's too) as a float, without np.float64()."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return repr(float(value))
    return repr(value)


def _set_by(param: str, faults: Sequence[Fault], at: float, overrides) -> str:
    """Who set a parameter's value in the segment starting at ``at``."""
    who = [
        repr(f)
        for f in faults
        if isinstance(f, ParameterChange) and f.parameter == param and f.at <= at
    ]
    if overrides and param in overrides:
        who.insert(0, f"params={{{param!r}: {_shown(overrides[param])}}}")
    return " with ".join(who) if who else "its declared value"


class _Culprit:
    """The suspects of one segment of a run, named when its integration goes wrong."""

    def __init__(self, sim, faults, span, pvals, overrides, input_values, args, names, X0):
        self.sim, self.faults, self.span = sim, faults, span
        self.pvals, self.overrides = pvals, overrides or {}
        self.input_values, self.args, self.names = input_values, args, names
        self.X0 = np.array(X0, dtype=float)

    def check_start(self, rhs) -> None:
        """One evaluation at the segment's start: a zero divisor or a NaN shows at once."""
        a = self.span[0]
        hint = (
            "the state equations divide by an inertia or a compliance in integral causality "
            "(f = p/I, e = q/C) and by a resistance in conductance causality (f = e/R)"
        )
        try:
            with np.errstate(all="ignore"):  # a division by zero is reported below
                dx = np.asarray(rhs(a, self.X0, *self.args), dtype=float)
        except (ArithmeticError, ValueError) as exc:
            self.fail(
                f"evaluating the model at t = {a:g} s raised {type(exc).__name__}: {exc}",
                hint=hint,
            )
        if not np.isfinite(dx).all():
            bad = [self.names[i] for i in np.flatnonzero(~np.isfinite(dx))]
            self.fail(f"the derivative of {', '.join(bad)} is not finite at t = {a:g} s", hint=hint)

    def fail(self, what: str, solver=None, hint: str | None = None):
        a, b = self.span
        sim = self.sim
        tt, X = (solver.t, solver.y) if solver is not None else (a, self.X0)
        where = ""
        if solver is not None:
            if solver.step_size:
                where = f"; the last step was {solver.step_size:.3g} s"
            growth = np.abs(X) / np.maximum(np.abs(self.X0), 1.0)
            k = int(np.nanargmax(np.where(np.isfinite(growth), growth, np.inf)))
            if not np.isfinite(X[k]) or growth[k] > 100.0:
                where += f"; state {self.names[k]} went from {self.X0[k]:.4g} to {X[k]:.4g}"
        suspects = self._suspects(tt, X, solver is not None)
        text = f"{sim.graph.name}: on [{a:g}, {b:g}] s {what}{where}. Likely culprit: {suspects}."
        if hint:
            text += f" ({hint})"
        raise SimulationError(text)

    def _role(self, param: str) -> str:
        el = self.sim._owner.get(param)
        if el is None:
            return ""
        if param in self.sim._own_value:
            return f" (the {el.quantity} of {el.kind} {el.name!r})"
        return f" (in the law of {el.kind} {el.name!r})"

    def _suspects(self, tt, X, stalled: bool) -> str:
        sim, a = self.sim, self.span[0]
        out = []
        try:
            with np.errstate(all="ignore"):
                u = self.input_values(tt, X, *self.args)
        except (ArithmeticError, ValueError):
            u = None
        for k, v in enumerate(u or ()):
            if not math.isfinite(v):
                out.append(f"input {sim.input_names[k]!r} is {v} at t = {tt:.6g} s")
        healthy = {s.name: v for s, v in zip(sim.param_symbols, self.pvals, strict=True)}
        active = [f for f in self.faults if f.at <= a]
        active.sort(key=lambda f: f.at != a)  # the fault that starts here first
        for f in active:
            text = f"the fault {f!r}" + (f" (from t = {f.at:g} s)" if f.at != a else "")
            if isinstance(f, ParameterChange):
                text += f", which sets {f.parameter} = {healthy[f.parameter]:.6g}"
                text += self._role(f.parameter)
            out.append(text)
        for p, v in self.overrides.items():
            out.append(f"params= sets {p} = {_shown(v)}{self._role(p)}")
        named = {f.parameter for f in active if isinstance(f, ParameterChange)}
        for p, v in healthy.items():
            el = sim._owner.get(p)
            own = p in sim._own_value and not isinstance(el, Source)  # a divisor, maybe
            if v == 0.0 and own and p not in self.overrides and p not in named:
                out.append(f"{p} = 0{self._role(p)}")
        if stalled and sim._discontinuous:
            laws = ", ".join(f"{sim.graph[n].kind} {n!r}" for n in sim._discontinuous)
            out.append(f"the discontinuous law(s) of {laws} (a solver chatters where a law jumps)")
        if not out:
            return (
                "no fault is active, no parameter was overridden and every input is finite: "
                "look at the model's laws, its initial state and the tolerances"
            )
        return "; ".join(out)


def simulate(
    bg: Graph,
    t_end: float,
    inputs: Mapping[str, InputSpec] | None = None,
    rate: float = 1000.0,
    faults: Sequence[Fault] = (),
    params: Mapping[str, float] | None = None,
    seed: int | None = None,
    **options,
) -> Trajectory:
    """Simulate a bond graph and sample its sensors.

    Parameters
    ----------
    bg : Graph
    t_end : float
        End time (s); the run starts at 0 from ``x0`` (zero by default).
    inputs : mapping
        A value for each known input: a number, a function of time, a sympy expression of
        ``t``, or a :class:`~bondgraph.controllers.Controller` (e.g. a PI; wrapped in
        :class:`~bondgraph.controllers.Discrete`, sampled with a zero-order hold, a delay
        and a quantised ADC, integration restarting at every sample instant).
    rate : float
        Sensor sampling rate (Hz).
    faults : sequence of Fault
        :class:`SensorBias`, :class:`ParameterChange`, :class:`ActuatorFault`.
    params : mapping, optional
        Parameter values overriding the nominal ones (e.g. drawn inside their bounds).
    seed : int, optional
        Seed of the sensor noise (uniform inside each sensor's bound).
    **options
        ``x0``, ``noise`` (True: uniform inside each sensor's bound; False: none;
        ``"gaussian"`` or ``"laplace"``: tails beyond the declared bound, for robustness
        studies outside the assumptions, see :data:`NOISE_MODELS`), ``method`` (a scipy
        ``solve_ivp`` method, default LSODA),
        ``rtol``, ``atol``, ``max_step`` (default ten sample periods, so that the solver
        cannot step over an input that only starts moving later while the state rests),
        ``max_evaluations`` (the budget of right-hand-side evaluations of each segment
        between fault times: by default :data:`EVALUATIONS_PER_SAMPLE` per sample, at
        least :data:`MIN_EVALUATIONS`, plus :data:`RESTART_EVALUATIONS` per restart at a
        discrete controller's sample instant), ``timeout`` (seconds of wall clock for the whole
        integration; none by default, so that a run is reproducible) and ``engine``
        (``"compiled"``, the default, or ``"reference"``, see :data:`ENGINES`: the two
        agree to the solver's tolerance, not bit for bit, as any change of rounding in
        the right-hand side moves LSODA's step choices).

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        Before integrating: unknown names, a non-finite input, parameter or fault, a
        parameter value that makes an element non-physical (a negative resistance,
        inertia or compliance, from ``params=`` or a :class:`ParameterChange`).  While
        integrating: a zero divisor, a state that stops being finite, a solver that gives
        up, a budget or timeout exhausted (divergence, chattering at a discontinuous law,
        a stiff blow-up); the message names the segment, the time reached and the likely
        culprit: the fault active in the segment and what it changed, ``params=``, a
        non-finite input, a discontinuous law.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> run = simulate(dc_motor_joint(), t_end=1.0, inputs={"U": 24.0}, rate=10.0, seed=0)
    >>> sorted(run.measured)
    ['i', 'omega']
    """
    return Simulator(bg).run(t_end, inputs, rate, faults, params, seed, **options)
