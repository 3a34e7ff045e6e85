"""Faults to inject into a simulation: sensor bias, parameter change, actuator fault.

Each fault acts from its time ``at`` on; the simulator restarts integration there so that
no discontinuity is stepped over.  Every number of a fault must be finite and its time
``>= 0`` (a :class:`~bondgraph.errors.SimulationError` naming the fault otherwise); whether
a parameter change leaves the element physical (a resistance >= 0, ...) depends on the
parameter's value, so the simulator checks it before integrating.

A fault's :attr:`~Fault.magnitude` is in one of two units, said by :attr:`~Fault.is_relative`:
the target's own unit (a bias in A, a resistance change in ohm, an input offset in V) when
``is_relative`` is False, a fraction of the healthy value (``factor - 1``, ``gain - 1``)
when it is True; :meth:`~Fault.absolute_magnitude` gives the change in the target's unit either way.

Examples
--------
>>> SensorBias("i", 0.6, at=6.0)
SensorBias(sensor='i', bias=0.6, at=6.0)
>>> ParameterChange("Ra", delta=2.0, at=6.0).applied_to(8.13)
10.13
>>> f = ParameterChange("Ra", factor=1.25, at=6.0)
>>> f.magnitude, f.is_relative, f.absolute_magnitude(8.0)
(0.25, True, 2.0)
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
    ``"parameter"`` or ``"actuator"``), its ``magnitude`` and whether that magnitude
    ``is_relative`` (a fraction of the healthy value) or in the target's own unit.

    Examples
    --------
    >>> [(f.magnitude, f.is_relative) for f in (SensorBias("i", 0.6), ActuatorFault("U", gain=0.8))]
    [(0.6, False), (-0.19999999999999996, True)]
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
        """The size of the fault: in the target's own unit, or relative (``is_relative``)."""

    @property
    def is_relative(self) -> bool:
        """True when :attr:`magnitude` is a fraction of the healthy value, not in its unit."""
        return False

    def absolute_magnitude(self, healthy: float) -> float:
        """The fault's change in the target's own unit, where its healthy value is ``healthy``.

        Examples
        --------
        >>> ActuatorFault("U", gain=0.5).absolute_magnitude(24.0)
        -12.0
        """
        return self.applied_to(healthy) - healthy

    @abstractmethod
    def applied_to(self, value: float) -> float:
        """The faulty value of a target whose healthy value is ``value``."""


def _one_unit(fault: Fault, name: str, absolute: float, scale: float) -> float:
    """The magnitude of a fault set by an additive ``absolute`` or a multiplicative ``scale``."""
    if scale == 1.0:
        return absolute
    if absolute != 0.0:
        raise SimulationError(
            f"{fault.kind} fault on {fault.target!r}: both {name} = {absolute:g} and a "
            f"relative change of {scale - 1.0:g}, so its magnitude has no single unit; "
            "use absolute_magnitude(healthy value)"
        )
    return scale - 1.0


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

    def applied_to(self, value: float) -> float:
        """What the sensor reports when the true value is ``value``."""
        return value + self.bias

    target = property(lambda self: self.sensor)
    kind = property(lambda self: "sensor")
    magnitude = property(lambda self: self.bias)


@dataclass(frozen=True)
class ParameterChange(Fault):
    """A parameter leaves its value at ``at``: ``value + delta`` or ``value * factor``.

    Its :attr:`magnitude` is ``delta`` (in the parameter's unit) or, for a ``factor``,
    ``factor - 1`` (relative, :attr:`is_relative` True); with both set it has no single unit
    and :attr:`magnitude` raises (:meth:`absolute_magnitude` still answers).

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
    magnitude = property(lambda self: _one_unit(self, "delta", self.delta, self.factor))
    is_relative = property(lambda self: self.factor != 1.0)


@dataclass(frozen=True)
class ActuatorFault(Fault):
    """A fault on a known input from ``at``: the plant receives ``gain * u + offset``.

    Its :attr:`magnitude` is ``offset`` (in the input's unit) or, for a ``gain``,
    ``gain - 1`` (relative, :attr:`is_relative` True).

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
    magnitude = property(lambda self: _one_unit(self, "offset", self.offset, self.gain))
    is_relative = property(lambda self: self.gain != 1.0)
