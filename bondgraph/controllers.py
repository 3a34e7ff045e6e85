"""Controller blocks with their own states, used as simulation inputs.

A controller reads the values its sensors *report* (true value plus any sensor-bias fault:
a biased sensor in the loop moves the plant, a biased sensor outside it does not) and
returns the input it drives.  Its methods work on scalars and on numpy arrays alike.

Examples
--------
>>> pi = PI(measure="theta", setpoint=1.0, kp=20.0, ki=5.0, limit=24.0)
>>> pi.output(error=0.5, integral=0.0)
10.0
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from bondgraph.errors import SimulationError

__all__ = ["PI", "PIV", "ControlLaw", "Controller", "Discrete"]

Signal = float | Callable[[float], float]


def _value(spec: Signal, t):
    if callable(spec):
        return spec(t)
    return float(spec)


@dataclass(frozen=True)
class ControlLaw:
    """A controller's law as sympy expressions, compiled by the simulator with the plant.

    Symbols stand for the reported sensor values and the controller's states (given to
    :meth:`Controller.law`), for its gains (``values``: one number each) and for its
    references (``signals``: a function of time each, evaluated once per time the solver
    asks for).  Expressions of the same structure share one compiled function: the
    numbers are arguments, not constants.  References that are entries of one vector
    signal (a callable with a ``source`` whose ``row(t)`` gives every entry as a list of
    floats at a scalar time, and its ``index`` in that list) cost one call per time for
    all of them.

    Attributes
    ----------
    output : sympy.Expr
        The output driving the plant's input.
    derivatives : tuple of sympy.Expr
        The derivatives of the controller's states.
    values : dict of sympy.Symbol to float
    signals : dict of sympy.Symbol to callable

    Examples
    --------
    >>> z, y = sp.symbols("z y")
    >>> law = PI("omega", setpoint=1.0, kp=2.0).law([z], {"omega": y}, "U")
    >>> float(law.output.subs(law.values).subs({y: 0.25, z: 0.0}))
    1.5
    """

    output: sp.Expr
    derivatives: tuple[sp.Expr, ...]
    values: dict[sp.Symbol, float]
    signals: dict[sp.Symbol, Callable[[float], float]]

    @property
    def structure(self) -> tuple[sp.Expr, ...]:
        """What decides the compiled code: the expressions, without the numbers."""
        return (self.output, *self.derivatives)


def _signal(spec: Signal, symbol: sp.Symbol, law_values: dict, law_signals: dict) -> sp.Symbol:
    """A reference as a symbol: a number joins the law's values, a function its signals."""
    if callable(spec):
        law_signals[symbol] = spec
    else:
        law_values[symbol] = float(spec)
    return symbol


def _limits(limit, who: str):
    if limit is None:
        return None
    lo, hi = (-abs(limit), abs(limit)) if np.isscalar(limit) else tuple(limit)
    if not lo < hi:
        raise SimulationError(f"controller on {who!r}: saturation {limit} is empty")
    return (float(lo), float(hi))


def _finite(value, who: str, label: str) -> float:
    """A gain as a float, or a SimulationError naming the controller and the gain."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SimulationError(
            f"controller on {who!r}: {label} must be a number, got {value!r}"
        ) from None
    if not np.isfinite(x):
        raise SimulationError(f"controller on {who!r}: {label} must be finite, got {x}")
    return x


class Controller(ABC):
    """Base class: states, their derivatives and the output, from reported sensor values."""

    n_states: int = 0

    @property
    @abstractmethod
    def measures(self) -> tuple[str, ...]:
        """The sensors the controller reads."""

    @abstractmethod
    def derivative(self, t, z, reported: Mapping[str, float]):
        """The derivative of the controller's states."""

    @abstractmethod
    def control(self, t, z, reported: Mapping[str, float]):
        """The output driving the plant's input."""

    def law(
        self, z: Sequence[sp.Symbol], reported: Mapping[str, sp.Expr], tag: str
    ) -> ControlLaw | None:
        """The law as sympy expressions of ``z`` and ``reported``, or None (the default).

        A controller that gives its law is compiled with the plant: no Python call per
        evaluation of the right-hand side.  One that does not is called as it is, through
        :meth:`derivative` and :meth:`control`.  ``tag`` (the driven input's name) makes
        the symbols of its gains and references unique in the run.
        """
        return None


@dataclass(frozen=True)
class PI(Controller):
    """PI controller with output saturation and back-calculation anti-windup.

    ``u = sat(kp e + ki z)`` with ``e = r - y``, and ``dz/dt = e + kaw (u - v) / ki`` where
    ``v`` is the unsaturated output: when the output saturates the integral is pulled back
    so that it does not wind up.

    Parameters
    ----------
    measure : str
        The sensor whose *reported* value the controller reads.
    setpoint : float or callable
        The reference r, constant or a function of time (vectorised or not).
    kp, ki : float
        Proportional and integral gains.
    limit : float or (float, float), optional
        Output saturation: symmetric ``+-limit`` or ``(low, high)``.
    kaw : float
        Anti-windup (back-calculation) gain; 1/s.

    Examples
    --------
    >>> PI("omega", setpoint=10.0, kp=2.0, ki=1.0, limit=(0.0, 12.0)).output(10.0, 0.0)
    12.0
    """

    measure: str
    setpoint: Signal
    kp: float
    ki: float = 0.0
    limit: float | tuple[float, float] | None = None
    kaw: float = 10.0
    n_states: int = 1

    def __post_init__(self) -> None:
        for label in ("kp", "ki", "kaw"):
            object.__setattr__(self, label, _finite(getattr(self, label), self.measure, label))
        if not callable(self.setpoint):
            object.__setattr__(self, "setpoint", _finite(self.setpoint, self.measure, "setpoint"))
        object.__setattr__(self, "limit", _limits(self.limit, self.measure))

    @property
    def measures(self) -> tuple[str, ...]:
        return (self.measure,)

    def reference(self, t):
        """The setpoint at time ``t``."""
        return _value(self.setpoint, t)

    def _unsaturated(self, t, z, reported):
        return self.kp * (self.reference(t) - reported[self.measure]) + self.ki * z[0]

    def _saturate(self, v):
        if self.limit is None:
            return v
        lo, hi = self.limit
        if np.ndim(v) == 0:  # the ODE's scalar calls: plain floats are ten times faster
            return min(max(float(v), lo), hi)
        return np.clip(v, lo, hi)

    def output(self, error: float, integral: float) -> float:
        """The saturated output for a control error and an integrator state."""
        return float(self._saturate(self.kp * error + self.ki * integral))

    def derivative(self, t, z, reported):
        e = self.reference(t) - reported[self.measure]
        v = self._unsaturated(t, z, reported)
        aw = self.kaw * (self._saturate(v) - v) / self.ki if self.ki else 0.0
        return [e + aw]

    def control(self, t, z, reported):
        return self._saturate(self._unsaturated(t, z, reported))

    def _unsaturated_law(self, z, reported, tag, values, signals):
        kp, ki = sp.Symbol(f"kp_{tag}"), sp.Symbol(f"ki_{tag}")
        values.update({kp: self.kp, ki: self.ki})
        r = _signal(self.setpoint, sp.Symbol(f"r_{tag}"), values, signals)
        return kp * (r - reported[self.measure]) + ki * z[0]

    def law(self, z, reported, tag):
        """The law of :meth:`derivative` and :meth:`control` as sympy expressions.

        Examples
        --------
        >>> z, y = sp.symbols("z y")
        >>> law = PI("y", setpoint=1.0, kp=2.0, ki=1.0, limit=1.0).law([z], {"y": y}, "U")
        >>> law.output
        Min(hi_U, Max(lo_U, ki_U*z + kp_U*(r_U - y)))
        """
        values: dict[sp.Symbol, float] = {}
        signals: dict[sp.Symbol, Callable[[float], float]] = {}
        v = self._unsaturated_law(z, reported, tag, values, signals)
        u = v
        if self.limit is not None:
            lo, hi = sp.Symbol(f"lo_{tag}"), sp.Symbol(f"hi_{tag}")
            values.update({lo: self.limit[0], hi: self.limit[1]})
            # unevaluated: sympy's simplification of Min/Max costs ~10 ms a controller
            u = sp.Min(sp.Max(v, lo, evaluate=False), hi, evaluate=False)
        e = sp.Symbol(f"r_{tag}") - reported[self.measure]
        dz = e
        if self.ki:
            kaw = sp.Symbol(f"kaw_{tag}")
            values[kaw] = self.kaw
            dz = e + kaw * (u - v) / sp.Symbol(f"ki_{tag}")
        return ControlLaw(u, (dz,), values, signals)


@dataclass(frozen=True)
class PIV(PI):
    """PI position control with velocity feedback (a P-D term on a measured rate).

    ``u = sat(kp (r - y) + ki z + kv (r_dot - scale * y_rate))``: the position loop of a
    servo joint whose speed is measured (``rate_measure``, e.g. the motor speed, with
    ``scale = 1/N`` to turn it into the joint rate).  Anti-windup as :class:`PI`.

    Examples
    --------
    >>> c = PIV("q", setpoint=1.0, kp=10.0, ki=0.0, kv=2.0, rate_measure="w",
    ...         rate_setpoint=0.0, rate_scale=0.5)
    >>> float(c.control(0.0, [0.0], {"q": 0.5, "w": 2.0}))
    3.0
    """

    kv: float = 0.0
    rate_measure: str = ""
    rate_setpoint: Signal = 0.0
    rate_scale: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for label in ("kv", "rate_scale"):
            object.__setattr__(self, label, _finite(getattr(self, label), self.measure, label))
        if not self.rate_measure:
            raise SimulationError(f"PIV on {self.measure!r} needs a rate_measure sensor")

    @property
    def measures(self) -> tuple[str, ...]:
        return (self.measure, self.rate_measure)

    def _unsaturated(self, t, z, reported):
        rate_error = _value(self.rate_setpoint, t) - self.rate_scale * reported[self.rate_measure]
        return super()._unsaturated(t, z, reported) + self.kv * rate_error

    def _unsaturated_law(self, z, reported, tag, values, signals):
        kv, scale = sp.Symbol(f"kv_{tag}"), sp.Symbol(f"scale_{tag}")
        values.update({kv: self.kv, scale: self.rate_scale})
        rd = _signal(self.rate_setpoint, sp.Symbol(f"rd_{tag}"), values, signals)
        rate_error = rd - scale * reported[self.rate_measure]
        return super()._unsaturated_law(z, reported, tag, values, signals) + kv * rate_error


@dataclass(frozen=True)
class Discrete(Controller):
    """Any controller run by a computer: sampled, delayed, quantised, its output held.

    Every ``period`` seconds (from t = 0) the ADC samples the reported sensor values
    (true value plus any sensor-bias fault), rounds each to its ``adc`` step, and the inner
    ``controller`` computes its output from them; its states advance by one forward-Euler
    step of ``period``.  The output reaches the plant ``delay`` samples later and is held
    constant until the next one arrives (zero-order hold); before the first one, the plant
    receives ``initial``.  The simulator restarts integration at every sample instant, so
    that no change of the held output is stepped over.

    Parameters
    ----------
    controller : Controller
        The control law (a :class:`PI`, :class:`PIV`, ...).
    period : float
        The sampling period (s).
    delay : int
        Whole sample periods between a measurement and the output it produces (1: the
        output computed at t_k is applied on [t_{k+1}, t_{k+2})).
    adc : float or mapping of str to float, optional
        The ADC's quantisation step, for every measured sensor or per sensor name.
    initial : float
        The held output before the first computed one arrives.

    Examples
    --------
    >>> c = Discrete(PI("omega", setpoint=10.0, kp=2.0), period=0.01, adc=0.5)
    >>> c.quantised({"omega": 3.3})
    {'omega': 3.5}
    >>> c.sample(0.0, [0.0], {"omega": 3.3})   # output 2 (10 - 3.5), integrator + 0.065
    (13.0, [0.065])
    """

    controller: Controller
    period: float
    delay: int = 1
    adc: float | Mapping[str, float] | None = None
    initial: float = 0.0
    n_states: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        who = ",".join(self.controller.measures) if isinstance(self.controller, Controller) else ""
        if not isinstance(self.controller, Controller) or isinstance(self.controller, Discrete):
            raise SimulationError(
                f"Discrete needs a continuous Controller, got {self.controller!r}"
            )
        period = _finite(self.period, who, "period")
        if period <= 0:
            raise SimulationError(f"controller on {who!r}: period must be > 0, got {period}")
        object.__setattr__(self, "period", period)
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise SimulationError(
                f"controller on {who!r}: delay must be a whole number of samples >= 0, "
                f"got {self.delay!r}"
            )
        object.__setattr__(self, "initial", _finite(self.initial, who, "initial"))
        steps = (
            self.adc
            if isinstance(self.adc, Mapping)
            else dict.fromkeys(self.controller.measures, self.adc)
        )
        unknown = set(steps) - set(self.controller.measures)
        if unknown:
            raise SimulationError(
                f"controller on {who!r}: adc names {sorted(unknown)}, which it does not read"
            )
        checked = {}
        for m, q in steps.items():
            if q is None:
                continue
            q = _finite(q, who, f"adc step of {m!r}")
            if q <= 0:
                raise SimulationError(f"controller on {who!r}: adc step of {m!r} must be > 0")
            checked[m] = q
        object.__setattr__(self, "adc", checked)

    @property
    def measures(self) -> tuple[str, ...]:
        return self.controller.measures

    @property
    def inner_states(self) -> int:
        """The number of states of the inner controller (advanced once per sample)."""
        return self.controller.n_states

    def quantised(self, reported: Mapping[str, float]) -> dict[str, float]:
        """What the ADC reads: each reported value rounded to its step."""
        out = {}
        for m, v in reported.items():
            q = self.adc.get(m)
            out[m] = float(round(v / q) * q) if q else float(v)
        return out

    def sample(self, t: float, z, reported: Mapping[str, float]) -> tuple[float, list[float]]:
        """One sample at time ``t``: the output computed, and the inner states after it."""
        y = self.quantised(reported)
        u = float(self.controller.control(t, z, y))
        dz = self.controller.derivative(t, z, y)
        return u, [float(zi + self.period * d) for zi, d in zip(z, dz, strict=True)]

    def derivative(self, t, z, reported):
        """No continuous states: the inner states advance at the sample instants."""
        return []

    def control(self, t, z, reported):
        raise SimulationError(
            "a Discrete controller has no continuous output: the simulator samples it"
        )

    def instants(self, t_end: float) -> list[float]:
        """The sample instants ``k * period`` in ``[0, t_end)``."""
        n = math.ceil(t_end / self.period - 1e-9)
        return [k * self.period for k in range(n)]
