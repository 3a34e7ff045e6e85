"""Figures of a SCARA trajectory (the paper's Figs. 4-6), drawn with matplotlib (Agg).

Each function samples the trajectory on a uniform grid and writes one PNG: the 3-D tool
path with the holes (:func:`plot_cartesian_path`), the tool positions against time
(:func:`plot_positions`) and the joint references (:func:`plot_joints`).

Examples
--------
>>> import tempfile
>>> from robots.drilling import drilling_task
>>> with tempfile.TemporaryDirectory() as tmp:
...     plot_joints(drilling_task(), Path(tmp) / "joints.png", samples=20).suffix
'.png'
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from robots.scara_trajectory import ScaraTrajectory

__all__ = ["plot_cartesian_path", "plot_joints", "plot_positions"]


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _times(traj: ScaraTrajectory, samples: int) -> NDArray[np.float64]:
    return np.linspace(traj.start, traj.end, samples)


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

    Examples
    --------
    >>> import tempfile
    >>> from robots.drilling import drilling_task
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     png = plot_cartesian_path(drilling_task(), Path(tmp) / "fig4.png", samples=50)
    ...     png.read_bytes()[:4]
    b'\x89PNG'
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

    Examples
    --------
    >>> import tempfile
    >>> from robots.drilling import drilling_task
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     plot_positions(drilling_task(), Path(tmp) / "fig5.png", samples=50).name
    'fig5.png'
    """
    t = _times(traj, samples)
    labels = ("px (m)", "py (m)", "pz (m)")
    return _stacked(t, traj.position(t), labels, "End-effector positions", 6.0, path)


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

    Examples
    --------
    >>> import tempfile
    >>> from robots.drilling import drilling_task
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     plot_joints(drilling_task(), Path(tmp) / "fig6.png", samples=50).name
    'fig6.png'
    """
    t = _times(traj, samples)
    labels = ("theta1 (rad)", "theta2 (rad)", "theta3 (rad)", "d4 (m)")
    return _stacked(t, traj.joints(t).q, labels, "Joint positions", 7.0, path)


def _stacked(
    t: NDArray[np.float64],
    values: NDArray[np.float64],
    labels: tuple[str, ...],
    title: str,
    height: float,
    path: str | Path,
) -> Path:
    """One panel per column of ``values`` against ``t``, stacked; saved as a PNG."""
    fig = _figure((7.0, height))
    axes = fig.subplots(len(labels), 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, labels, strict=True)):
        ax.plot(t, values[:, k])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(title)
    out = Path(path)
    fig.savefig(out, dpi=120)
    return out
