"""What a campaign's worker reports about alarms: the alarm columns of one run.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

__all__ = ["alarm_summary"]


def alarm_summary(evaluation, onset: float | None, skip: Iterable[str] = ()) -> dict[str, Any]:
    """The alarm columns of one run from its :class:`~bondgraph.evaluation.Evaluation`.

    Parameters
    ----------
    evaluation : Evaluation
    onset : float or None
        The fault's onset time (None: a healthy run, every alarm is false).
    skip : iterable of str
        ARR names left out.

    Returns
    -------
    dict
        ``false_alarm`` (an alarm before the onset), ``false_alarm_arrs``, ``detected`` (an
        alarm at or after the onset; None for a healthy run), ``fired`` (the ARRs with an
        alarm after the onset), ``first_alarm_time`` and ``detection_delay`` (None when not
        detected); ARR lists ``;``-joined.

    Examples
    --------
    >>> import numpy as np
    >>> from bondgraph.evaluation import Evaluation
    >>> t = np.arange(5.0)
    >>> ev = Evaluation(t, {"r": np.array([0, 0, 0, 3, 3.])}, {"r": np.ones(5)},
    ...                 {"r": -np.ones(5)}, {"r": np.ones(5)}, "exact")
    >>> s = alarm_summary(ev, 2.0)
    >>> s["detected"], s["detection_delay"], s["false_alarm"]
    (True, 1.0, False)
    """
    skip = set(skip)
    names = [n for n in evaluation.names if n not in skip]
    before = evaluation.fired(end=onset)
    false = [n for n in names if before[n]]
    row: dict[str, Any] = {"false_alarm": bool(false), "false_alarm_arrs": _join(false)}
    if onset is None:
        row.update(detected=None, fired=None, first_alarm_time=None, detection_delay=None)
        return row
    after = evaluation.fired(start=onset)
    fired = [n for n in names if after[n]]
    times = [evaluation.first_alarm(n, after=onset) for n in fired]
    first = min(times) if times else None
    row.update(
        detected=bool(fired),
        fired=_join(fired),
        first_alarm_time=first,
        detection_delay=None if first is None else first - onset,
    )
    return row


def _join(names: Sequence[str]) -> str | None:
    return ";".join(names) or None
