"""Task trajectories: smooth point-to-point Cartesian paths and the paper's drilling task.

A path is a list of segments; each moves the tool in a straight line from one point to the
next with the quintic blend ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` (zero velocity and
acceleration at both ends), or holds it (a dwell).  Positions, velocities and
accelerations are analytic and vectorised over times; with a :class:`~robots.scara.Scara`
the joint references follow by inverse kinematics, and their rates through the Jacobian.

Examples
--------
>>> import numpy as np
>>> path = CartesianPath.from_waypoints(
...     [0.5, 0.0, 0.3], [Waypoint([0.5, 0.1, 0.3], 2.0, "move"), Waypoint([0.5, 0.1, 0.3], 1.0,
...     "dwell")])
>>> path.duration, path.position(1.0).round(6)
(3.0, array([0.5 , 0.05, 0.3 ]))
>>> task = drilling_task(preset="catalog")
>>> task.duration, task.segment_at(6.0).name, round(float(task.joints(6.0).qdot[1]), 3)
(12.0, 'transfer 1-2', -0.174)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.scara import Scara, Singular, Unreachable

__all__ = [
    "PRESETS",
    "CartesianPath",
    "DrillLayout",
    "DrillTiming",
    "JointReference",
    "ScaraTrajectory",
    "Segment",
    "TrajectoryError",
    "Waypoint",
    "drilling_task",
    "plot_cartesian_path",
    "plot_joints",
    "plot_positions",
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


def _point(p: ArrayLike, what: str) -> tuple[float, float, float]:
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
        object.__setattr__(self, "position", _point(self.position, f"waypoint {self.name!r}"))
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
        object.__setattr__(self, "p0", _point(self.p0, f"segment {self.name!r}"))
        object.__setattr__(self, "p1", _point(self.p1, f"segment {self.name!r}"))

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
        p = _point(start, "path start")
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
        >>> drilling_task().table()[0]
        ('approach 1', 0.0, 1.5)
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
        >>> drilling_task().segment_at(6.0).name
        'transfer 1-2'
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
        >>> drilling_task().position([0.0, 12.0]).shape
        (2, 3)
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
        >>> float(np.abs(drilling_task().velocity(2.5)).max())   # while drilling
        0.0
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
        >>> drilling_task().acceleration(0.0).tolist()
        [0.0, 0.0, 0.0]
        """
        return self._eval(t, 2)


class JointReference(NamedTuple):
    """Joint references ``q = (theta1, theta2, theta3, d4)`` and their two derivatives.

    Attributes
    ----------
    q : ndarray
        Joint positions (rad, rad, rad, m), shape ``(4,)`` or ``(n, 4)``.
    qdot : ndarray
        Joint rates, same shape.
    qddot : ndarray
        Joint accelerations, same shape.
    """

    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    qddot: NDArray[np.float64]


@dataclass(frozen=True)
class ScaraTrajectory:
    """A Cartesian path for a given SCARA, with joint references by IK.

    On construction the whole path is checked: every segment must stay in the workspace
    (exactly: the horizontal reach along a straight segment is extreme at an end or at the
    foot of the perpendicular from the base axis), keep ``|sin theta2| >= min_sin`` and
    not cross the +-pi cut of theta1 or theta3 (sampled).

    Parameters
    ----------
    path : CartesianPath
        The tool path.
    scara : Scara
        The robot.
    phi : float
        Constant tool yaw ``theta1 + theta2 + theta3`` (rad).
    branch : {+1, -1}
        Elbow branch (sign of theta2).
    min_sin : float
        Least admissible ``|sin theta2|`` along the path.

    Raises
    ------
    Unreachable
        A segment leaves the workspace (named).
    Singular
        A segment comes closer than ``min_sin`` to a singularity (named).
    TrajectoryError
        The joint angles would jump across the +-pi cut.

    Examples
    --------
    >>> task = drilling_task(preset="paper")
    >>> bool(task.min_abs_sin_theta2 > 0.9)
    True
    """

    path: CartesianPath
    scara: Scara
    phi: float = 0.0
    branch: int = 1
    min_sin: float = 0.05

    def __post_init__(self) -> None:
        if self.branch not in (1, -1):
            raise ValueError(f"branch must be +1 or -1, got {self.branch!r}")
        object.__setattr__(self, "phi", float(self.phi))
        worst = math.inf
        for seg in self.path.segments:
            worst = min(worst, self._check_segment(seg))
        object.__setattr__(self, "_min_sin", worst)

    def _check_segment(self, seg: Segment) -> float:
        s = self.scara
        p0, dp = np.array(seg.p0), np.array(seg.p1) - np.array(seg.p0)
        rho_ends = [math.hypot(*seg.p0[:2]), math.hypot(*seg.p1[:2])]
        d2 = float(dp[:2] @ dp[:2])
        u = 0.0 if d2 == 0.0 else min(1.0, max(0.0, -float(p0[:2] @ dp[:2]) / d2))
        rho_min = min([*rho_ends, float(np.hypot(*(p0[:2] + u * dp[:2])))])
        rho_max = max(rho_ends)
        foot = p0 + u * dp  # nearest point to the base axis
        try:  # z is linear along the segment and the reach is extreme at these three points
            s.ik(np.array([seg.p0, seg.p1, foot]))
        except Unreachable as exc:
            raise Unreachable(f"segment {seg.name!r} leaves the workspace: {exc}") from None
        sins = []
        for rho in (rho_min, rho_max):
            D = (rho * rho - s.r1**2 - s.r2**2) / (2.0 * s.r1 * s.r2)
            sins.append(math.sqrt(max(0.0, 1.0 - D * D)))
        worst = min(sins)
        if worst < self.min_sin:
            raise Singular(
                f"segment {seg.name!r} comes too near a singularity: |sin theta2| = "
                f"{worst:.3g} < min_sin = {self.min_sin:g} (reach {rho_min:.4g}..{rho_max:.4g} m)"
            )
        tau = np.linspace(seg.start, seg.end, 65)
        q = s.ik(self.path.position(tau), phi=self.phi, branch=self.branch)
        if np.any(np.abs(np.diff(q[:, :3], axis=0)) > 1.0):
            raise TrajectoryError(
                f"segment {seg.name!r}: theta1 or theta3 crosses the +-pi cut; rotate the "
                "layout or change phi"
            )
        return worst

    # -- delegation to the path ---------------------------------------------------------

    @property
    def segments(self) -> tuple[Segment, ...]:
        """The path's segments."""
        return self.path.segments

    @property
    def duration(self) -> float:
        """Total duration (s)."""
        return self.path.duration

    @property
    def min_abs_sin_theta2(self) -> float:
        """Least ``|sin theta2|`` along the whole path (exact, from the reach range)."""
        return self._min_sin  # type: ignore[attr-defined,no-any-return]

    def table(self) -> list[tuple[str, float, float]]:
        """The segment table, ``(name, start, end)`` per segment (see :meth:`CartesianPath.table`).

        Returns
        -------
        list of tuple
        """
        return self.path.table()

    def segment_at(self, t: float) -> Segment:
        """The segment active at time ``t`` (see :meth:`CartesianPath.segment_at`).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        Segment
        """
        return self.path.segment_at(t)

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool position (m) at time(s) ``t``; see :meth:`CartesianPath.position`.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray
        """
        return self.path.position(t)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool velocity (m/s) at time(s) ``t``; see :meth:`CartesianPath.velocity`.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray
        """
        return self.path.velocity(t)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        """Tool acceleration (m/s^2) at time(s) ``t``; see :meth:`CartesianPath.acceleration`.

        Parameters
        ----------
        t : array_like
            Time(s) (s).

        Returns
        -------
        ndarray
        """
        return self.path.acceleration(t)

    def joints(self, t: ArrayLike) -> JointReference:
        """Joint references at time(s) ``t``: IK, ``J^-1 pdot`` and ``J^-1 (pddot - Jdot qdot)``.

        Parameters
        ----------
        t : array_like
            Time(s) (s), scalar or 1-D.

        Returns
        -------
        JointReference
            ``(q, qdot, qddot)``, each of shape ``(4,)`` for a scalar ``t`` or ``(n, 4)``.

        Examples
        --------
        >>> ref = drilling_task().joints(np.linspace(0.0, 12.0, 5))
        >>> ref.q.shape, ref.qdot.shape, ref.qddot.shape
        ((5, 4), (5, 4), (5, 4))
        """
        t = np.asarray(t, dtype=float)
        if t.ndim > 1:
            raise ValueError(f"joints: t must be a scalar or 1-D, got shape {t.shape}")
        p, v, a = self.position(t), self.velocity(t), self.acceleration(t)
        s = self.scara
        q = s.ik(p, phi=self.phi, branch=self.branch)
        qdot = s.joint_rates(q, v)
        qddot = s.joint_accelerations(q, qdot, a)
        return JointReference(q, qdot, qddot)

    def peak_joint_speeds(self, samples: int = 6001) -> NDArray[np.float64]:
        """Largest ``|qdot|`` of each joint on a uniform grid of ``samples`` times.

        Parameters
        ----------
        samples : int
            Grid size over ``[start, end]``.

        Returns
        -------
        ndarray
            Shape ``(4,)``: rad/s for the three revolute joints, m/s for d4.

        Examples
        --------
        >>> bool(np.all(drilling_task(preset="paper").peak_joint_speeds()[:3] < 0.01))
        True
        """
        t = np.linspace(self.path.start, self.path.end, samples)
        return np.abs(self.joints(t).qdot).max(axis=0)


# -- the drilling task ------------------------------------------------------------------


@dataclass(frozen=True)
class DrillTiming:
    """Durations (s) of the phases of the drilling task.

    The sequence is: approach hole 1 from home; for each hole descend, drill (dwell),
    retract; between holes a transfer at the approach height; then an optional return
    home.  The defaults total 12 s, with the long first transfer (3.5 s to 6.5 s) so that
    the paper's fault time t = 6 s falls while the arm, joint 2 included, is still moving
    (ERRATA 11).

    Parameters
    ----------
    approach, descend, drill, retract : float
        Phase durations (s), positive.
    transfers : tuple of float
        One duration per move between consecutive holes.
    home_return : float
        Duration of the move back home after the last hole; 0 for none.

    Examples
    --------
    >>> DrillTiming().total(3)
    12.0
    """

    approach: float = 1.5
    descend: float = 0.5
    drill: float = 1.0
    retract: float = 0.5
    transfers: tuple[float, ...] = (3.0, 1.5)
    home_return: float = 0.0

    def total(self, holes: int) -> float:
        """Task duration for ``holes`` holes (s).

        Parameters
        ----------
        holes : int
            Number of holes.

        Returns
        -------
        float
        """
        hole = self.descend + self.drill + self.retract
        return self.approach + holes * hole + sum(self.transfers[: holes - 1]) + self.home_return


@dataclass(frozen=True)
class DrillLayout:
    """Where the drilling happens: home, hole bottoms, descent depth.

    Parameters
    ----------
    home : tuple of float
        Tool position at the start (m).
    holes : tuple of tuple of float
        Bottom of each drilled hole (m); the tool travels ``descent`` above them.
    descent : float
        Vertical stroke of each descend / retract (m).
    note : str
        Why the layout is what it is.

    Examples
    --------
    >>> len(PRESETS["paper"].holes)
    3
    """

    home: tuple[float, float, float]
    holes: tuple[tuple[float, float, float], ...]
    descent: float
    note: str = ""


PRESETS: dict[str, DrillLayout] = {
    # The paper's motors turn 0.013 rad/s per volt (k = 0.043, fm = 0.4; ERRATA 10), i.e.
    # 0.01 rad/s at a joint with N = 30 and 24 V.  In 12 s with quintic moves that allows
    # joint excursions of about 0.015 rad per move: holes millimetres apart.  The move from
    # hole 1 to hole 2 runs along the direction that keeps theta1 + theta2 (hence theta3)
    # constant, so that joints 1 and 2 can both use the budget.
    "paper": DrillLayout(
        home=(0.5, -0.003, 0.306),
        holes=((0.5, 0.0, 0.3), (0.503, 0.004, 0.3), (0.503, 0.007, 0.3)),
        descent=0.002,
        note="small moves the paper's motor parameters can follow (revolute joints "
        "below 0.01 rad/s)",
    ),
    # A full-size drilling cell: holes some 0.3 m apart, peak tool speed about 0.5 m/s.
    "catalog": DrillLayout(
        home=(0.05, -0.5, 0.35),
        holes=((0.35, -0.25, 0.25), (0.55, 0.0, 0.25), (0.35, 0.25, 0.25)),
        descent=0.05,
        note="full-size task for catalogue-like motors",
    ),
}


def drilling_task(
    scara: Scara | None = None,
    holes: Sequence[ArrayLike] | None = None,
    preset: str = "paper",
    *,
    home: ArrayLike | None = None,
    descent: float | None = None,
    timing: DrillTiming | None = None,
    phi: float = 0.0,
    branch: int = 1,
    min_sin: float = 0.05,
) -> ScaraTrajectory:
    """The paper's drilling task: three holes, each approached, drilled and left.

    For each hole the tool moves (at ``descent`` above it) over it, descends, dwells while
    drilling, retracts and moves on to the next; see :class:`DrillTiming` for the phases.

    Parameters
    ----------
    scara : Scara, optional
        The robot; ``Scara()`` by default.
    holes : sequence of array_like, optional
        Hole bottoms (m); the preset's by default.
    preset : {"paper", "catalog"}
        Layout supplying the defaults (see :data:`PRESETS`).
    home : array_like, optional
        Start position; the preset's home if ``holes`` is not given, else ``descent``
        above the approach point of the first hole.
    descent : float, optional
        Depth of each descend / retract (m), positive; the preset's by default.
    timing : DrillTiming, optional
        Phase durations; ``DrillTiming()`` (12 s for three holes) by default.
    phi : float
        Constant tool yaw (rad).
    branch : {+1, -1}
        Elbow branch.
    min_sin : float
        Least admissible ``|sin theta2|`` along the path.

    Returns
    -------
    ScaraTrajectory

    Raises
    ------
    ValueError
        Unknown preset, too few transfer durations, non-positive descent.
    Unreachable, Singular, TrajectoryError
        The resulting path is not feasible for the robot (see :class:`ScaraTrajectory`).

    Examples
    --------
    >>> task = drilling_task(preset="paper")
    >>> task.table()[4]
    ('transfer 1-2', 3.5, 6.5)
    >>> drilling_task(preset="lab")
    Traceback (most recent call last):
    ...
    ValueError: unknown preset 'lab'; choose one of 'paper', 'catalog'
    """
    if preset not in PRESETS:
        raise ValueError(
            f"unknown preset {preset!r}; choose one of " + ", ".join(repr(k) for k in PRESETS)
        )
    layout = PRESETS[preset]
    scara = Scara() if scara is None else scara
    timing = DrillTiming() if timing is None else timing
    depth = layout.descent if descent is None else float(descent)
    if not (math.isfinite(depth) and depth > 0.0):
        raise ValueError(f"descent must be positive, got {depth}")
    if holes is None:
        bottoms = [np.array(h) for h in layout.holes]
        start = np.array(layout.home if home is None else home, dtype=float)
    else:
        bottoms = [np.array(_point(h, f"hole {i + 1}")) for i, h in enumerate(holes)]
        if not bottoms:
            raise ValueError("drilling_task needs at least one hole")
        start = (
            bottoms[0] + [0.0, 0.0, 2.0 * depth] if home is None else np.asarray(home, dtype=float)
        )
    if len(timing.transfers) < len(bottoms) - 1:
        raise ValueError(
            f"timing has {len(timing.transfers)} transfer durations for {len(bottoms)} holes"
        )
    up = np.array([0.0, 0.0, depth])
    wps: list[Waypoint] = []
    for k, bottom in enumerate(bottoms, start=1):
        above = bottom + up
        if k == 1:
            wps.append(Waypoint(above, timing.approach, "approach 1"))
        else:
            wps.append(Waypoint(above, timing.transfers[k - 2], f"transfer {k - 1}-{k}"))
        wps += [
            Waypoint(bottom, timing.descend, f"descend {k}"),
            Waypoint(bottom, timing.drill, f"drill {k}"),
            Waypoint(above, timing.retract, f"retract {k}"),
        ]
    if timing.home_return > 0.0:
        wps.append(Waypoint(start, timing.home_return, "return home"))
    path = CartesianPath.from_waypoints(start, wps)
    return ScaraTrajectory(path, scara, phi=phi, branch=branch, min_sin=min_sin)


# -- figures (matplotlib, Agg; imported lazily) ------------------------------------------


def _figure(size: tuple[float, float]):  # type: ignore[no-untyped-def]
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _times(traj: ScaraTrajectory, samples: int) -> NDArray[np.float64]:
    return np.linspace(traj.path.start, traj.path.end, samples)


def plot_cartesian_path(traj: ScaraTrajectory, path: str | Path, samples: int = 2001) -> Path:
    """Fig. 4: the 3-D tool path, holes marked; written as a PNG.

    Parameters
    ----------
    traj : ScaraTrajectory
        The task.
    path : str or Path
        Output file.
    samples : int
        Number of time samples.

    Returns
    -------
    Path
        The file written.
    """
    p = traj.position(_times(traj, samples))
    fig = _figure((6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.5)
    drills = [s.p0 for s in traj.segments if s.is_dwell]
    if drills:
        d = np.array(drills)
        ax.scatter(d[:, 0], d[:, 1], d[:, 2], color="C3", label="holes")
        ax.legend()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("End-effector Cartesian trajectory")
    out = Path(path)
    fig.savefig(out, dpi=120)
    return out


def plot_positions(traj: ScaraTrajectory, path: str | Path, samples: int = 2001) -> Path:
    """Fig. 5: tool positions px, py, pz against time; written as a PNG.

    Parameters
    ----------
    traj : ScaraTrajectory
        The task.
    path : str or Path
        Output file.
    samples : int
        Number of time samples.

    Returns
    -------
    Path
        The file written.
    """
    t = _times(traj, samples)
    p = traj.position(t)
    fig = _figure((7.0, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, ("px (m)", "py (m)", "pz (m)"), strict=True)):
        ax.plot(t, p[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title("End-effector positions")
    out = Path(path)
    fig.savefig(out, dpi=120)
    return out


def plot_joints(traj: ScaraTrajectory, path: str | Path, samples: int = 2001) -> Path:
    """Fig. 6: joint references theta1..theta3 (rad) and d4 (m) against time; a PNG.

    Parameters
    ----------
    traj : ScaraTrajectory
        The task.
    path : str or Path
        Output file.
    samples : int
        Number of time samples.

    Returns
    -------
    Path
        The file written.
    """
    t = _times(traj, samples)
    q = traj.joints(t).q
    labels = ("theta1 (rad)", "theta2 (rad)", "theta3 (rad)", "d4 (m)")
    fig = _figure((7.0, 7.0))
    axes = fig.subplots(4, 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, labels, strict=True)):
        ax.plot(t, q[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title("Joint positions")
    out = Path(path)
    fig.savefig(out, dpi=120)
    return out
