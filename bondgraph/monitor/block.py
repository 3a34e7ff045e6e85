"""A monitor's output block and its alarm persistence rule.

Examples
--------
>>> Persistence(2, 3).n
3
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bondgraph.errors import DataError

__all__ = ["MonitorBlock", "Persistence"]

_KEYS = ("r", "lo", "hi", "a", "alarm", "raw")  # the row's columns after t, m each


@dataclass(frozen=True)
class Persistence:
    """Alarm persistence: an alarm needs ``k`` raw alarms among the last ``n`` samples.

    A trade of delay against false alarms: an isolated excursion (a noise spike beyond
    the bounds, one sample of a transient the model does not hold) is not reported, at
    the cost of up to ``k - 1`` samples of delay on a real fault (more when the fault's
    residual hovers at the bound).  ``Persistence(1, 1)`` is the raw rule.

    Examples
    --------
    >>> Persistence(3, 5).k
    3
    """

    k: int
    n: int

    def __post_init__(self) -> None:
        if not (isinstance(self.k, int) and isinstance(self.n, int) and 1 <= self.k <= self.n):
            raise DataError(f"persistence needs 1 <= k <= n, got k = {self.k}, n = {self.n}")


class MonitorBlock:
    """The monitor's output for the samples an update released.

    Attributes
    ----------
    names : tuple of str
        The ARRs.
    t : ndarray
    residuals, lower, upper, thresholds : dict of str to ndarray
    alarms : dict of str to ndarray of bool
        After persistence, when it is on (``raw_alarms``: the rule on each sample alone).
    events : list
        The events emitted during the update.

    Examples
    --------
    >>> b = MonitorBlock(("r",), [(0.0, 1.0, -2.0, 2.0, 2.0, False, False)], [])
    >>> len(b), b.residuals["r"].tolist()
    (1, [1.0])
    """

    def __init__(self, names: tuple[str, ...], rows, events: list, columns=None) -> None:
        self.names = names
        self.events = events
        self._rows = rows
        self._cols: dict[str, Any] | None = columns
        self._one: dict[str, Any] = {}

    def _columns(self) -> dict[str, Any]:
        if self._cols is None:
            m = len(self.names)
            arr = np.array(self._rows, dtype=float).reshape(len(self._rows), 1 + 6 * m)
            cols: dict[str, Any] = {"t": arr[:, 0]}
            for q, key in enumerate(_KEYS):
                part = arr[:, 1 + q * m : 1 + (q + 1) * m]
                if key in ("alarm", "raw"):
                    part = part.astype(bool)
                cols[key] = {n: part[:, j].copy() for j, n in enumerate(self.names)}
            self._cols = cols
        return self._cols

    def _column(self, key: str) -> Any:
        """One column (``"t"`` or a dict by ARR) of the block."""
        if self._cols is None and len(self._rows) == 1:
            # one sample (the 1-sample update's block): only the column asked for, without
            # the 2-D array, its slices and copies
            one = self._one
            if key not in one:
                row, m = self._rows[0], len(self.names)
                if key == "t":
                    one[key] = np.array([row[0]], dtype=float)
                else:
                    q = _KEYS.index(key)
                    kind = bool if q >= 4 else float
                    one[key] = {n: np.array([row[1 + q * m + j]], dtype=kind)
                                for j, n in enumerate(self.names)}
            return one[key]
        return self._columns()[key]

    def __len__(self) -> int:
        return len(self._rows) if self._cols is None else len(self._cols["t"])

    @property
    def t(self) -> np.ndarray:
        return self._column("t")

    @property
    def residuals(self) -> dict[str, np.ndarray]:
        return self._column("r")

    @property
    def lower(self) -> dict[str, np.ndarray]:
        return self._column("lo")

    @property
    def upper(self) -> dict[str, np.ndarray]:
        return self._column("hi")

    @property
    def thresholds(self) -> dict[str, np.ndarray]:
        return self._column("a")

    @property
    def alarms(self) -> dict[str, np.ndarray]:
        return self._column("alarm")

    @property
    def raw_alarms(self) -> dict[str, np.ndarray]:
        return self._column("raw")

    def __repr__(self) -> str:
        return f"MonitorBlock({len(self)} samples, {len(self.events)} event(s))"
