"""Task trajectories of the SCARA, in one import: paths, the joint references, the task.

This module gathers, under the names used since the start, what lives in four modules:

* :mod:`robots.path`: the generic quintic point-to-point path (:class:`CartesianPath`,
  :class:`Segment`, :class:`Waypoint`, :func:`quintic`, :class:`TrajectoryError`), which
  knows no robot;
* :mod:`robots.scara_trajectory`: :class:`ScaraTrajectory`, a path checked for one SCARA
  with joint references by inverse kinematics (:class:`JointReference`);
* :mod:`robots.drilling`: the paper's drilling task (:func:`drilling_task`,
  :class:`DrillTiming`, :class:`DrillLayout`, :data:`PRESETS`);
* :mod:`robots.trajectory_plots`: Figs. 4-6 (:func:`plot_cartesian_path`,
  :func:`plot_positions`, :func:`plot_joints`).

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

from robots.drilling import PRESETS, DrillLayout, DrillTiming, drilling_task
from robots.path import CartesianPath, Segment, TrajectoryError, Waypoint, quintic
from robots.scara_trajectory import JointReference, ScaraTrajectory
from robots.trajectory_plots import plot_cartesian_path, plot_joints, plot_positions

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
