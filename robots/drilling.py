"""The paper's drilling task: three holes, each approached, drilled and left.

The task is a :class:`~robots.path.CartesianPath` of quintic moves and dwells (approach,
descend, drill, retract, transfer), checked for the SCARA as a
:class:`~robots.scara_trajectory.ScaraTrajectory`.  :data:`PRESETS` holds the two layouts
(the paper's millimetre moves and a full-size cell); :class:`DrillTiming` the phases.

Examples
--------
>>> task = drilling_task(preset="catalog")
>>> task.duration, task.segment_at(6.0).name, round(float(task.joints(6.0).qdot[1]), 3)
(12.0, 'transfer 1-2', -0.174)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robots.path import CartesianPath, Waypoint, as_position
from robots.scara_kinematics import Scara
from robots.scara_trajectory import ScaraTrajectory

__all__ = ["PRESETS", "DrillLayout", "DrillTiming", "drilling_task"]


@dataclass(frozen=True)
class DrillTiming:
    """Durations (s) of the phases of the drilling task.

    The sequence is: approach hole 1 from home; for each hole descend, drill (dwell),
    retract; between holes a transfer at the approach height; then an optional return
    home.  The defaults total 12 s, with the long first transfer (3.5 s to 6.5 s) so that
    the paper's fault time t = 6 s falls while the arm, joint 2 included, is still moving
    (the paper's claims about its faults need current to flow at the fault time: a
    resistance fault is invisible whenever the current is zero).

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
    # The paper's motors turn 0.013 rad/s per volt (k = 0.043, fm = 0.4: K / (Ra fm + K^2)), i.e.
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
        bottoms = [np.array(as_position(h, f"hole {i + 1}")) for i, h in enumerate(holes)]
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
