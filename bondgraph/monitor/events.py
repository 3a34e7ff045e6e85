"""The events of an online :class:`~bondgraph.monitor.Monitor`, as JSON-ready dataclasses.

``detected``
    The first (persistent) alarm: its time and the ARRs alarming at that sample.
``isolated``, ``ambiguous``, ``unexplained``
    A verdict of the diagnosis run on the monitor's window of recent samples
    (:class:`Verdict`), with the onset estimate and the consistent candidates.
``estimate``
    The best candidate's magnitude after a verdict, each time the diagnosis reruns
    (:class:`Estimate`); ``final`` on the last rerun of the window.

Every event carries ``t``, the time stamp of the sample at which it was emitted (a verdict
needs samples after the alarm: its ``t`` is later than ``first_alarm_time``).

Examples
--------
>>> Detected(t=1.5, arrs=("ARR1",)).to_json()
{'event': 'detected', 't': 1.5, 'arrs': ['ARR1']}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["Detected", "Estimate", "MonitorEvent", "Verdict"]


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class Detected:
    """The first alarm (after persistence, when it is on).

    Examples
    --------
    >>> Detected(0.25, ("ARR2",)).kind
    'detected'
    """

    t: float
    arrs: tuple[str, ...]

    @property
    def kind(self) -> str:
        return "detected"

    def to_json(self) -> dict[str, Any]:
        """A JSON object: ``event``, ``t`` and the alarming ``arrs``."""
        return {"event": self.kind, "t": float(self.t), "arrs": list(self.arrs)}


@dataclass(frozen=True)
class Verdict:
    """A diagnosis of the monitor's window: ``isolated``, ``ambiguous`` or ``unexplained``.

    Attributes
    ----------
    status : str
    t : float
        When it was emitted (the window's last sample).
    first_alarm_time, onset_estimate : float or None
        From the diagnosis of the window.
    window : (float, float)
        The first and last time stamps of the samples diagnosed.
    candidates : tuple of dict
        The consistent candidates, best first (``fault``, ``estimate``, ``bound``).

    Examples
    --------
    >>> v = Verdict("isolated", 2.0, 1.5, 1.49, (0.5, 2.0), ({"fault": "i"},))
    >>> v.to_json()["event"], v.faults
    ('isolated', ('i',))
    """

    status: str
    t: float
    first_alarm_time: float | None
    onset_estimate: float | None
    window: tuple[float, float]
    candidates: tuple[dict[str, Any], ...]

    @property
    def kind(self) -> str:
        return self.status

    @property
    def faults(self) -> tuple[str, ...]:
        """The consistent candidates' names, best first."""
        return tuple(str(c["fault"]) for c in self.candidates)

    def to_json(self) -> dict[str, Any]:
        """A JSON object: ``event`` (the status), ``t``, the diagnosis' times, candidates."""
        return {
            "event": self.status,
            "t": float(self.t),
            "first_alarm_time": _num(self.first_alarm_time),
            "onset_estimate": _num(self.onset_estimate),
            "window": [float(self.window[0]), float(self.window[1])],
            "candidates": [dict(c) for c in self.candidates],
        }


@dataclass(frozen=True)
class Estimate:
    """The best candidate's magnitude from one run of the diagnosis.

    Examples
    --------
    >>> Estimate(2.0, "i", 0.5, (0.49, 0.51), False).to_json()["bound"]
    [0.49, 0.51]
    """

    t: float
    fault: str
    estimate: float | None
    bound: tuple[float, float] | None
    final: bool

    @property
    def kind(self) -> str:
        return "estimate"

    def to_json(self) -> dict[str, Any]:
        """A JSON object: ``event``, ``t``, ``fault``, ``estimate``, ``bound``, ``final``."""
        return {
            "event": self.kind,
            "t": float(self.t),
            "fault": self.fault,
            "estimate": _num(self.estimate),
            "bound": None if self.bound is None else [_num(b) for b in self.bound],
            "final": self.final,
        }


#: Any event of the monitor.
MonitorEvent = Detected | Verdict | Estimate
