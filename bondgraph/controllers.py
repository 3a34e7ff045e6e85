"""Controller blocks with their own states, used as simulation inputs.

Examples
--------
>>> pi = PI(measure="theta", setpoint=1.0, kp=20.0, ki=5.0, limit=24.0)
>>> pi.output(error=0.5, integral=0.0)
10.0
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bondgraph.errors import SimulationError

__all__ = ["PI", "Controller"]


class Controller:
    """Base class of controllers: a state vector, a derivative and an output."""

    measure: str
    n_states: int = 0

    def reference(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def derivative(self, t: float, z: np.ndarray, y: float) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def control(self, t: float, z: np.ndarray, y: float) -> float:  # pragma: no cover
        raise NotImplementedError


@dataclass(frozen=True)
class PI(Controller):
    """PI controller with output saturation and back-calculation anti-windup.

    ``u = sat(kp e + ki z)`` with ``e = r - y``, and ``dz/dt = e + kaw (u - v) / ki`` where
    ``v`` is the unsaturated output: when the output saturates the integral is pulled back
    so that it does not wind up.

    Parameters
    ----------
    measure : str
        The sensor whose *reported* value the controller reads (a bias on it affects control).
    setpoint : float or callable
        The reference r, constant or a function of time.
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
    setpoint: float | Callable[[float], float]
    kp: float
    ki: float = 0.0
    limit: float | tuple[float, float] | None = None
    kaw: float = 10.0
    n_states: int = 1

    def __post_init__(self) -> None:
        if self.limit is not None:
            lo, hi = (
                (-abs(self.limit), abs(self.limit))
                if np.isscalar(self.limit)
                else tuple(self.limit)
            )
            if not lo < hi:
                raise SimulationError(f"PI on {self.measure!r}: saturation {self.limit} is empty")
            object.__setattr__(self, "limit", (float(lo), float(hi)))

    def reference(self, t: float) -> float:
        """The setpoint at time ``t``."""
        return float(self.setpoint(t)) if callable(self.setpoint) else float(self.setpoint)

    def output(self, error: float, integral: float) -> float:
        """The saturated output for a control error and an integrator state."""
        v = self.kp * error + self.ki * integral
        if self.limit is not None:
            v = min(max(v, self.limit[0]), self.limit[1])
        return v

    def derivative(self, t: float, z: np.ndarray, y: float) -> np.ndarray:
        e = self.reference(t) - y
        v = self.kp * e + self.ki * z[0]
        u = self.output(e, z[0])
        aw = self.kaw * (u - v) / self.ki if self.ki else 0.0
        return np.array([e + aw])

    def control(self, t: float, z: np.ndarray, y: float) -> float:
        return self.output(self.reference(t) - y, z[0])
