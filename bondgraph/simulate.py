"""The built-in simulator: state equations compiled with :mod:`codegen`, integrated by scipy.

``simulate(bg, t_end, inputs=..., rate=..., faults=..., params=..., seed=...)`` integrates
the integral-causality state equations with a stiff-capable method (LSODA by default),
restarting at every fault time so that no discontinuity is stepped over, then samples the
sensors at ``rate`` with bounded uniform noise inside each sensor's stated error bound.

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

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from bondgraph.controllers import Controller
from bondgraph.elements import Sensor, t
from bondgraph.equations import StateEquations, state_equations
from bondgraph.errors import DerivationError, SimulationError
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from bondgraph.model import BondGraph
from bondgraph.uncertainty import Uncertain
from codegen.numeric import compile_expressions, compile_scalar

__all__ = ["Simulator", "Trajectory", "simulate"]

InputSpec = float | Callable[[float], float] | sp.Expr | Controller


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
        return lambda _t: val
    if isinstance(spec, sp.Expr):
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
    bg : BondGraph

    Examples
    --------
    >>> import sys; sys.path.insert(0, "examples")
    >>> from dc_motor import dc_motor_joint
    >>> sim = Simulator(dc_motor_joint())
    >>> run = sim.run(t_end=2.0, inputs={"U": 24.0}, rate=100.0)
    >>> run.true["omega"].shape
    (201,)
    """

    def __init__(self, bg: BondGraph) -> None:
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
        noise: bool = True,
        method: str = "LSODA",
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step: float | None = None,
    ) -> Trajectory:
        """Simulate from t = 0 to ``t_end``; see :func:`simulate` for the parameters."""
        se, name = self.equations, self.graph.name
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

        controllers: list[tuple[int, Controller, int]] = []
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
                controllers.append((k, spec, offset))
                offset += spec.n_states
            else:
                open_loop[k] = _as_time_function(u, spec)
        ctrl_inputs = {se.input_symbols[self.input_names[k]] for k, _, _ in controllers}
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
        for key, v in (x0 or {}).items():
            if key not in slots:
                raise SimulationError(
                    f"{name}: x0 names unknown state {key!r} (states: {', '.join(slots)})"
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

        def rhs(tt, X, pvals, bias, act):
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
        Xs = np.empty((offset, n_samples))
        seg_params = []
        X = X0
        for a, b in itertools.pairwise(cuts):
            pvals, bias, act = self._active(faults, a, healthy)
            sol = solve_ivp(
                rhs,
                (a, b),
                X,
                method=method,
                rtol=rtol,
                atol=atol,
                dense_output=True,
                args=(pvals, bias, act),
                max_step=max_step if max_step else 10.0 / rate,
            )
            if not sol.success:
                raise SimulationError(f"{name}: integration failed on [{a}, {b}]: {sol.message}")
            last = b == cuts[-1]
            mask = (ts >= a) & ((ts <= b) if last else (ts < b))
            if mask.any():
                Xs[:, mask] = sol.sol(ts[mask])
            seg_params.append((mask, pvals, bias, act))
            X = sol.y[:, -1]
            if not np.all(np.isfinite(X)):
                raise SimulationError(f"{name}: the state became non-finite at t = {b}")
        return self._sample_run(
            ts, Xs, seg_params, controllers, open_loop, healthy, faults, noise, seed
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
        for f in faults:
            if f.at > at:
                continue
            if isinstance(f, ParameterChange):
                values[f.parameter] = f.applied_to(values[f.parameter])
            elif isinstance(f, SensorBias):
                bias[f.sensor] = bias.get(f.sensor, 0.0) + f.bias
            else:
                act[self.input_names.index(f.input)] = f
        return [values[s.name] for s in self.param_symbols], bias, act

    def _sample_run(
        self, ts, Xs, seg_params, controllers, open_loop, healthy, faults, noise, seed
    ) -> Trajectory:
        n = len(ts)
        n_x = len(self.states)
        U = np.zeros((len(self.input_names), n))
        for k, fn in open_loop.items():
            U[k] = _vectorised(fn, ts)
        P = np.zeros((len(self.param_symbols), n))
        B = {s: np.zeros(n) for s in self.output_names}
        for mask, pvals, bias, _act in seg_params:
            P[:, mask] = np.asarray(pvals, dtype=float)[:, None]
            for s, b in bias.items():
                B[s][mask] = b
        data = {str(s): Xs[i] for i, s in enumerate(self._args[1 : 1 + n_x])}
        data["t"] = ts
        pdata = {s.name: P[i] for i, s in enumerate(self.param_symbols)}
        if controllers:
            zero_u = {u: np.zeros(n) for u in self.input_names}
            y0 = self._sample({**data, **zero_u, **pdata}, check=False) if self._sample else {}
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
        for mask, _p, _b, act in seg_params:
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
                rest = bound - q / 2
                noise_s = rng.uniform(-rest, rest, n) if (noise and rest > 0) else 0.0
                measured[s] = np.round((true[s] + noise_s) / q) * q + B[s]
            else:
                noise_s = rng.uniform(-bound, bound, n) if (noise and bound > 0) else 0.0
                measured[s] = true[s] + B[s] + noise_s
        states = {s: Xs[i] for i, s in enumerate(self.states)}
        for k, ctrl, off in controllers:
            for j in range(ctrl.n_states):
                states[f"z_{self.input_names[k]}_{j}"] = Xs[off + j]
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


def simulate(
    bg: BondGraph,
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
    bg : BondGraph
    t_end : float
        End time (s); the run starts at 0 from ``x0`` (zero by default).
    inputs : mapping
        A value for each known input: a number, a function of time, a sympy expression of
        ``t``, or a :class:`~bondgraph.controllers.Controller` (e.g. a PI).
    rate : float
        Sensor sampling rate (Hz).
    faults : sequence of Fault
        :class:`SensorBias`, :class:`ParameterChange`, :class:`ActuatorFault`.
    params : mapping, optional
        Parameter values overriding the nominal ones (e.g. drawn inside their bounds).
    seed : int, optional
        Seed of the sensor noise (uniform inside each sensor's bound).
    **options
        ``x0``, ``noise``, ``method`` (a scipy ``solve_ivp`` method, default LSODA),
        ``rtol``, ``atol``, ``max_step`` (default ten sample periods, so that the solver
        cannot step over an input that only starts moving later while the state rests).

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> import sys; sys.path.insert(0, "examples")
    >>> from dc_motor import dc_motor_joint
    >>> run = simulate(dc_motor_joint(), t_end=1.0, inputs={"U": 24.0}, rate=10.0, seed=0)
    >>> sorted(run.measured)
    ['i', 'omega']
    """
    return Simulator(bg).run(t_end, inputs, rate, faults, params, seed, **options)
