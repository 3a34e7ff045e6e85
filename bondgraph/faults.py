"""Faults to inject into a simulation: sensor bias, parameter change, actuator fault.

Each fault acts from its time ``at`` on; the simulator restarts integration there so that
no discontinuity is stepped over.  Every number of a fault must be finite and its time
``>= 0`` (a :class:`~bondgraph.errors.SimulationError` naming the fault otherwise); whether
a parameter change leaves the element physical (a resistance >= 0, ...) depends on the
parameter's value, so the simulator checks it before integrating.

Examples
--------
>>> SensorBias("i", 0.6, at=6.0)
SensorBias(sensor='i', bias=0.6, at=6.0)
>>> ParameterChange("Ra", delta=2.0, at=6.0).applied_to(8.13)
10.13
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from bondgraph.errors import SimulationError

__all__ = ["ActuatorFault", "Fault", "ParameterChange", "SensorBias"]


def _check_time(at: float, what: str) -> float:
    at = _check_number(at, what, "the fault time")
    if at < 0:
        raise SimulationError(f"{what}: the fault time must be >= 0 (runs start at 0), got {at}")
    return at


def _check_number(value: float, what: str, label: str) -> float:
    """``value`` as a float, or a SimulationError naming the fault and the field."""
    if isinstance(value, bool):
        raise SimulationError(f"{what}: {label} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SimulationError(f"{what}: {label} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise SimulationError(f"{what}: {label} must be finite, got {x}")
    return x


@dataclass(frozen=True)
class Fault(ABC):
    """Base class: a fault that starts at time ``at``.

    Subclasses say what it acts on (``target``), its ``kind`` (``"sensor"``,
    ``"parameter"`` or ``"actuator"``) and its ``magnitude`` in the target's own unit.
    """

    @property
    @abstractmethod
    def target(self) -> str:
        """The name of the sensor, parameter or input the fault acts on."""

    @property
    @abstractmethod
    def kind(self) -> str:
        """``"sensor"``, ``"parameter"`` or ``"actuator"``."""

    @property
    @abstractmethod
    def magnitude(self) -> float:
        """The size of the fault in the target's own unit."""


@dataclass(frozen=True)
class SensorBias(Fault):
    """An additive bias on a sensor's reported value from time ``at``.

    It changes only what the sensor reports (and what a controller reading it sees),
    not the physical system.

    Examples
    --------
    >>> SensorBias("omega", -0.1, at=2.0).kind
    'sensor'
    """

    sensor: str
    bias: float
    at: float = 0.0

    def __post_init__(self) -> None:
        what = f"bias on {self.sensor!r}"
        object.__setattr__(self, "at", _check_time(self.at, what))
        object.__setattr__(self, "bias", _check_number(self.bias, what, "the bias"))

    target = property(lambda self: self.sensor)
    kind = property(lambda self: "sensor")
    magnitude = property(lambda self: self.bias)


@dataclass(frozen=True)
class ParameterChange(Fault):
    """A parameter leaves its value at ``at``: ``value + delta`` or ``value * factor``.

    Examples
    --------
    >>> ParameterChange("fm", factor=1.5, at=1.0).applied_to(0.4)
    0.6000000000000001
    """

    parameter: str
    delta: float = 0.0
    at: float = 0.0
    factor: float = 1.0

    def __post_init__(self) -> None:
        what = f"change of {self.parameter!r}"
        object.__setattr__(self, "at", _check_time(self.at, what))
        object.__setattr__(self, "delta", _check_number(self.delta, what, "delta"))
        object.__setattr__(self, "factor", _check_number(self.factor, what, "factor"))
        if self.delta == 0.0 and self.factor == 1.0:
            raise SimulationError(f"change of {self.parameter!r} changes nothing")

    def applied_to(self, value: float) -> float:
        """The faulty value of a parameter whose healthy value is ``value``."""
        return value * self.factor + self.delta

    target = property(lambda self: self.parameter)
    kind = property(lambda self: "parameter")
    magnitude = property(lambda self: self.delta if self.factor == 1.0 else self.factor - 1.0)


@dataclass(frozen=True)
class ActuatorFault(Fault):
    """A fault on a known input from ``at``: the plant receives ``gain * u + offset``.

    Examples
    --------
    >>> ActuatorFault("U", offset=-3.0, at=1.0).applied_to(24.0)
    21.0
    """

    input: str
    offset: float = 0.0
    gain: float = 1.0
    at: float = 0.0

    def __post_init__(self) -> None:
        what = f"fault on input {self.input!r}"
        object.__setattr__(self, "at", _check_time(self.at, what))
        object.__setattr__(self, "offset", _check_number(self.offset, what, "offset"))
        object.__setattr__(self, "gain", _check_number(self.gain, what, "gain"))

    def applied_to(self, u: float) -> float:
        """What the plant receives when the controller or user sends ``u``."""
        return self.gain * u + self.offset

    target = property(lambda self: self.input)
    kind = property(lambda self: "actuator")
    magnitude = property(lambda self: self.offset if self.gain == 1.0 else self.gain - 1.0)
