"""Smooth point-to-point Cartesian paths, for any robot: straight quintic moves and dwells.

A path is a list of segments; each moves the tool in a straight line from one point to the
next with the quintic blend ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` (zero velocity and
acceleration at both ends), or holds it (a dwell).  Positions, velocities and
accelerations are analytic and vectorised over times.  Nothing here knows a robot: a
robot's trajectory (e.g. :class:`robots.scara_trajectory.ScaraTrajectory`) adds the joint
references.

Examples
--------
>>> path = CartesianPath.from_waypoints(
...     [0.5, 0.0, 0.3], [Waypoint([0.5, 0.1, 0.3], 2.0, "move"), Waypoint([0.5, 0.1, 0.3], 1.0,
...     "dwell")])
>>> path.duration, path.position(1.0).round(6)
(3.0, array([0.5 , 0.05, 0.3 ]))
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CartesianPath",
    "Segment",
    "TrajectoryError",
    "Waypoint",
    "as_position",
    "quintic",
]

_JOIN_TOL = 1e-9


class TrajectoryError(ValueError):
    """A path is malformed (bad duration, gap between segments, a branch-cut crossing)."""


def quintic(tau: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The quintic blend on ``[0, 1]`` and its first two derivatives with respect to tau.

    ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``; ``tau`` outside ``[0, 1]`` is clipped, so the
    blend holds its end values with zero derivatives there.

    Parameters
    ----------
    tau : array_like
        Normalised time.

    Returns
    -------
    s, ds, dds : ndarray
        Blend, ``ds/dtau`` (peak 15/8 at tau = 1/2) and ``d2s/dtau2``.

    Examples
    --------
    >>> [float(x) for x in quintic(0.5)]
    [0.5, 1.875, 0.0]
    """
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    x2 = x * x
    s = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    ds = 30.0 * x2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def as_position(p: ArrayLike, what: str) -> tuple[float, float, float]:
    """``p`` as a position: three finite floats, or a :class:`TrajectoryError` naming ``what``.

    Parameters
    ----------
    p : array_like
        Three numbers (m).
    what : str
        What the position is, for the message.

    Returns
    -------
    tuple of float

    Examples
    --------
    >>> as_position([1, 2, 3], "hole 1")
    (1.0, 2.0, 3.0)
    >>> as_position([1, 2], "hole 1")
    Traceback (most recent call last):
    ...
    robots.path.TrajectoryError: hole 1: a position must be 3 finite numbers, got [1, 2]
    """
    arr = np.asarray(p, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"{what}: a position must be 3 finite numbers, got {p!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


@dataclass(frozen=True)
class Waypoint:
    """Go to ``position`` in ``duration`` seconds; the segment is called ``name``.

    A waypoint at the previous position is a dwell.

    Parameters
    ----------
    position : array_like
        Target tool position (m), 3 numbers.
    duration : float
        Time to reach it from the previous waypoint (s), positive.
    name : str
        Segment name in the table.

    Examples
    --------
    >>> Waypoint([0.5, 0.0, 0.3], 1.5, "approach").duration
    1.5
    """

    position: tuple[float, float, float]
    duration: float
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", as_position(self.position, f"waypoint {self.name!r}"))
        d = float(self.duration)
        if not (math.isfinite(d) and d > 0.0):
            raise TrajectoryError(f"waypoint {self.name!r}: duration must be positive, got {d}")
        object.__setattr__(self, "duration", d)


@dataclass(frozen=True)
class Segment:
    """A straight quintic move (or a dwell if ``p0 == p1``) over ``[start, end]``.

    Parameters
    ----------
    name : str
        Label in the segment table.
    start, end : float
        Times (s), ``start < end``.
    p0, p1 : array_like
        Positions at ``start`` and ``end`` (m).

    Examples
    --------
    >>> Segment("drill", 2.0, 3.0, [0.5, 0, 0.3], [0.5, 0, 0.3]).is_dwell
    True
    """

    name: str
    start: float
    end: float
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]

    def __post_init__(self) -> None:
        start, end = float(self.start), float(self.end)
        if not (math.isfinite(start) and math.isfinite(end) and end > start):
            raise TrajectoryError(f"segment {self.name!r}: needs start < end, got [{start}, {end}]")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "p0", as_position(self.p0, f"segment {self.name!r}"))
        object.__setattr__(self, "p1", as_position(self.p1, f"segment {self.name!r}"))

    @property
    def duration(self) -> float:
        """``end - start`` (s)."""
        return self.end - self.start

    @property
    def is_dwell(self) -> bool:
        """True when the tool holds still over the segment."""
        return self.p0 == self.p1

    @property
    def length(self) -> float:
        """Straight-line distance travelled (m)."""
        return math.dist(self.p0, self.p1)

    @property
    def peak_speed(self) -> float:
        """Peak tool speed over the segment, ``15/8 length / duration`` (m/s)."""
        return 1.875 * self.length / self.duration


@dataclass(frozen=True, init=False)
class CartesianPath:
    """A contiguous sequence of :class:`Segment`; the tool rests before and after it.

    Parameters
    ----------
    segments : iterable of Segment
        Each starting when and where the previous one ends.

    Raises
    ------
    TrajectoryError
        No segments, or a gap in time or position between two (named) segments.

    Examples
    --------
    >>> path = CartesianPath([Segment("a", 0, 1, [0, 0, 0], [1, 0, 0]),
    ...                       Segment("b", 1, 2, [1, 0, 0], [1, 0, 0])])
    >>> path.table()
    [('a', 0.0, 1.0), ('b', 1.0, 2.0)]
    """

    segments: tuple[Segment, ...]
    _starts: NDArray[np.float64] = field(repr=False, compare=False)
    _ends: NDArray[np.float64] = field(repr=False, compare=False)
    _p0: NDArray[np.float64] = field(repr=False, compare=False)
    _dp: NDArray[np.float64] = field(repr=False, compare=False)

    def __init__(self, segments: Iterable[Segment]) -> None:
        segs = tuple(segments)
        if not segs:
            raise TrajectoryError("a path needs at least one segment")
        for prev, nxt in itertools.pairwise(segs):
            if abs(nxt.start - prev.end) > _JOIN_TOL:
                raise TrajectoryError(
                    f"segment {nxt.name!r} starts at {nxt.start} s but {prev.name!r} ends at "
                    f"{prev.end} s"
                )
            if math.dist(prev.p1, nxt.p0) > _JOIN_TOL:
                raise TrajectoryError(
                    f"segment {nxt.name!r} starts at {nxt.p0} but {prev.name!r} ends at {prev.p1}"
                )
        object.__setattr__(self, "segments", segs)
        object.__setattr__(self, "_starts", np.array([s.start for s in segs]))
        object.__setattr__(self, "_ends", np.array([s.end for s in segs]))
        object.__setattr__(self, "_p0", np.array([s.p0 for s in segs]))
        object.__setattr__(self, "_dp", np.array([s.p1 for s in segs]) - self._p0)

    @classmethod
    def from_waypoints(
        cls, start: ArrayLike, waypoints: Iterable[Waypoint], t0: float = 0.0
    ) -> CartesianPath:
        """Build a path from a start position and a list of waypoints.

        Parameters
        ----------
        start : array_like
            Tool position at ``t0`` (m).
        waypoints : iterable of Waypoint
            Targets in order; each becomes one segment.
        t0 : float
            Start time (s).

        Returns
        -------
        CartesianPath

        Examples
        --------
        >>> CartesianPath.from_waypoints([0, 0, 0], [Waypoint([0, 0, 1], 2.0, "up")]).duration
        2.0
        """
        p = as_position(start, "path start")
        t = float(t0)
        segs = []
        for wp in waypoints:
            segs.append(Segment(wp.name, t, t + wp.duration, p, wp.position))
            p, t = wp.position, t + wp.duration
        return cls(segs)

    @property
    def start(self) -> float:
        """Start time (s)."""
        return self.segments[0].start

    @property
    def end(self) -> float:
        """End time (s)."""
        return self.segments[-1].end

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return self.end - self.start

    def table(self) -> list[tuple[str, float, float]]:
        """The segment table: ``(name, start, end)`` for each segment.

        Returns
        -------
        list of tuple

        Examples
        --------
        >>> _example().table()
        [('move', 0.0, 2.0), ('hold', 2.0, 3.0)]
        """
        return [(s.name, s.start, s.end) for s in self.segments]

    def segment_at(self, t: float) -> Segment:
        """The segment active at time ``t`` (the first or last one outside the path).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        Segment

        Examples
        --------
        >>> _example().segment_at(2.5).name
        'hold'
        """
        return self.segments[int(self._index(np.asarray(float(t))))]

    def _index(self, t: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.clip(np.searchsorted(self._ends, t, side="left"), 0, len(self.segments) - 1)

    def _eval(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        i = self._index(t)
        T = self._ends[i] - self._starts[i]
        blend = quintic((t - self._starts[i]) / T)[order]
        out = self._dp[i] * (blend / T**order)[..., None]
        return self._p0[i] + out if order == 0 else out + 0.0

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool position at time(s) ``t``: shape ``(3,)`` for a scalar, ``S + (3,)`` else.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray

        Examples
        --------
        >>> _example().position([0.0, 1.0, 3.0])[:, 0].tolist()    # halfway at t = 1 s
        [0.0, 0.5, 1.0]
        """
        return self._eval(t, 0)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool velocity (m/s) at time(s) ``t``, analytic; zero outside the path.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray

        Examples
        --------
        >>> _example().velocity([1.0, 2.5])[:, 0].tolist()   # peak 15/8 * 1 m / 2 s; holding
        [0.9375, 0.0]
        """
        return self._eval(t, 1)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool acceleration (m/s^2) at time(s) ``t``, analytic; zero outside the path.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray

        Examples
        --------
        >>> _example().acceleration(0.0).tolist()
        [0.0, 0.0, 0.0]
        """
        return self._eval(t, 2)


def _example() -> CartesianPath:
    """The doctests' path: 1 m along x in 2 s, then a 1 s hold."""
    end = [1.0, 0.0, 0.0]
    return CartesianPath.from_waypoints(
        [0.0, 0.0, 0.0], [Waypoint(end, 2.0, "move"), Waypoint(end, 1.0, "hold")]
    )
