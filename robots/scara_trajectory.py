"""The SCARA's joint-space trajectory: a Cartesian path checked for the arm, with IK.

:class:`ScaraTrajectory` is a :class:`~robots.path.CartesianPath` that has been checked
against one :class:`~robots.scara_kinematics.Scara` (every segment inside the workspace, far
enough from the singularity, not crossing the +-pi cut) and gives the joint references by
inverse kinematics, their rates through the Jacobian.

Examples
--------
>>> from robots.path import Waypoint
>>> path = CartesianPath.from_waypoints([0.5, 0.0, 0.3], [Waypoint([0.5, 0.1, 0.3], 2.0)])
>>> traj = ScaraTrajectory(path, Scara())
>>> traj.duration, traj.joints(1.0).qdot.shape
(2.0, (4,))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.path import CartesianPath, Segment, TrajectoryError
from robots.scara_kinematics import Scara, Singular, Unreachable

__all__ = ["JointReference", "ScaraTrajectory"]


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


@dataclass(frozen=True, init=False)
class ScaraTrajectory(CartesianPath):
    """A Cartesian path checked for a given SCARA, with joint references by IK.

    It is the path itself (a :class:`CartesianPath`: segments, table, positions,
    velocities, accelerations) plus the robot.  On construction the whole path is checked:
    every segment must stay in the workspace (exactly: the horizontal reach along a straight
    segment is extreme at an end or at the foot of the perpendicular from the base axis),
    keep ``|sin theta2| >= min_sin`` and not cross the +-pi cut of theta1 or theta3
    (sampled).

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
    >>> from robots.drilling import drilling_task
    >>> task = drilling_task(preset="paper")
    >>> bool(task.min_abs_sin_theta2 > 0.9), task.segment_at(6.0).name
    (True, 'transfer 1-2')
    >>> from robots.path import Waypoint
    >>> path = CartesianPath.from_waypoints([0.5, 0.0, 0.3], [Waypoint([0.5, 0.1, 0.3], 2.0)])
    >>> ScaraTrajectory(path, Scara()).joints(2.0).q.round(4)
    array([-0.431 ,  1.5291, -1.0981,  0.2   ])
    """

    scara: Scara
    phi: float
    branch: int
    min_sin: float
    _path: CartesianPath = field(repr=False, compare=False)
    _min_sin: float = field(repr=False, compare=False)

    def __init__(
        self,
        path: CartesianPath,
        scara: Scara,
        phi: float = 0.0,
        branch: int = 1,
        min_sin: float = 0.05,
    ) -> None:
        if branch not in (1, -1):
            raise ValueError(f"branch must be +1 or -1, got {branch!r}")
        super().__init__(path.segments)
        for name, value in (
            ("_path", path),
            ("scara", scara),
            ("phi", float(phi)),
            ("branch", branch),
            ("min_sin", min_sin),
        ):
            object.__setattr__(self, name, value)
        worst = math.inf
        for seg in self.segments:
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
        q = s.ik(self.position(tau), phi=self.phi, branch=self.branch)
        if np.any(np.abs(np.diff(q[:, :3], axis=0)) > 1.0):
            raise TrajectoryError(
                f"segment {seg.name!r}: theta1 or theta3 crosses the +-pi cut; rotate the "
                "layout or change phi"
            )
        return worst

    @property
    def path(self) -> CartesianPath:
        """The tool path the trajectory was built from (a :class:`CartesianPath`)."""
        return self._path

    @property
    def min_abs_sin_theta2(self) -> float:
        """Least ``|sin theta2|`` along the whole path (exact, from the reach range)."""
        return self._min_sin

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
        >>> from robots.drilling import drilling_task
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
        >>> from robots.drilling import drilling_task
        >>> bool(np.all(drilling_task(preset="paper").peak_joint_speeds()[:3] < 0.01))
        True
        """
        t = np.linspace(self.start, self.end, samples)
        return np.abs(self.joints(t).qdot).max(axis=0)
