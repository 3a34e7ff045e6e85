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

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from bondgraph.errors import SimulationError

__all__ = ["PI", "PIV", "Controller"]

Signal = float | Callable[[float], float]


def _value(spec: Signal, t):
    if callable(spec):
        return spec(t)
    return float(spec)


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
