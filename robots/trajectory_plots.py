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

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from robots.scara_trajectory import ScaraTrajectory

__all__ = [
    "PNG_COMPRESSION",
    "band_decimate",
    "columns_of",
    "peak_decimate",
    "peak_indices",
    "plot_cartesian_path",
    "plot_joints",
    "plot_positions",
    "save_png",
]


#: zlib level of the PNGs :func:`save_png` writes (lossless at any level; 1 is the fastest).
PNG_COMPRESSION = 1


def save_png(fig: Figure, path: str | Path, dpi: float) -> Path:
    """Write ``fig`` (on its Agg canvas) to ``path`` as PNG at ``dpi``, drawn once.

    A path that does not end in ``.png`` is written by ``Figure.savefig`` in its format.

    ``Figure.savefig`` draws a figure with a layout engine twice (once to lay it out,
    once to render it); drawing it once on its canvas lays it out and renders it in the
    same pass, and writes the same pixels with the same metadata
    (``matplotlib.image.imsave``, as the Agg backend's own PNG writer does) in less time.
    The PNG is compressed at zlib level 1 (:data:`PNG_COMPRESSION`) instead of PIL's 6:
    the same pixels, in files about 6 % larger, encoded in about two thirds of the time
    (the main job's 14 figures: 0.37 -> 0.25 s).

    Examples
    --------
    >>> import tempfile
    >>> fig = _figure((2.0, 1.5))
    >>> _ = fig.subplots().plot([0, 1], [1, 0])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = save_png(fig, Path(tmp) / "f.png", 100)
    ...     from matplotlib.image import imread
    ...     imread(out).shape
    (150, 200, 4)
    """
    from matplotlib.image import imsave

    out = Path(path)
    if out.suffix.lower() != ".png":  # another format: matplotlib's own writer
        fig.savefig(out, dpi=dpi)
        return out
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.dpi = dpi
    canvas.draw()
    imsave(out, np.asarray(canvas.buffer_rgba()), format="png", origin="upper", dpi=dpi,
           pil_kwargs={"compress_level": PNG_COMPRESSION})
    return out


def columns_of(fig: Figure, dpi: float) -> int:
    """How many pixel columns the figure has at ``dpi``: the bins of :func:`peak_decimate`.

    An axes is narrower than its figure, so a bin of the figure's width is narrower than a
    pixel column of any axes in it.

    Examples
    --------
    >>> columns_of(Figure(figsize=(8.0, 6.0)), 120)
    960
    """
    return max(1, math.ceil(fig.get_figwidth() * dpi))


def _bins(x: NDArray[np.float64], columns: int) -> NDArray[np.int64]:
    """The bin of each sample: ``columns`` bins of equal width over ``[x[0], x[-1]]``."""
    span = x[-1] - x[0]
    b = np.floor((x - x[0]) / span * columns).astype(np.int64)
    return np.clip(b, 0, columns - 1)


def _decimable(x: NDArray[np.float64], ys, columns: int) -> bool:
    return (
        len(x) > 2 * columns + 2
        and bool(np.all(np.diff(x) >= 0))
        and x[-1] > x[0]
        and all(bool(np.all(np.isfinite(y))) for y in ys)
    )


def peak_decimate(x, y, columns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The samples of a line plot that draw it at ``columns`` pixel columns: no peak lost.

    Splits ``[x[0], x[-1]]`` into ``columns`` bins of equal width and keeps, in each, the
    samples of its minimum and maximum of y, and the first and last sample of the series:
    every bin spans the same range of y as all its samples, so a line drawn through the
    kept samples covers the same pixels in each column.  A series that is short (at most
    ``2 columns + 2`` samples), not sorted in x, or holds a NaN or an infinity is returned
    as it is.

    Parameters
    ----------
    x, y : array_like
        The abscissae (non-decreasing) and the values, of the same length.
    columns : int
        Pixel columns of the drawing (:func:`columns_of`).

    Returns
    -------
    x, y : numpy.ndarray
        The kept samples, in their order.

    Examples
    --------
    >>> x = np.linspace(0.0, 1.0, 10001)
    >>> y = np.zeros_like(x)
    >>> y[5000] = 1.0  # a one-sample spike
    >>> xd, yd = peak_decimate(x, y, 100)
    >>> len(xd) < 300, float(yd.max()), float(xd[0]), float(xd[-1])
    (True, 1.0, 0.0, 1.0)
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    idx = peak_indices(x, y, columns)
    return x[idx], y[idx]


def peak_indices(x, y, columns: int, keep=(), *, edges: bool = False) -> NDArray[np.int64]:
    """The indices :func:`peak_decimate` keeps, and those of ``keep`` (markers), sorted.

    With ``edges``, also each bin's first and last sample (four per bin at most, the
    "M4" decimation): the line then leaves each pixel column and enters the next through
    the same segment as the full series, so that it inks the same top and bottom pixel in
    every column, not only reaches the same minimum and maximum.

    Examples
    --------
    >>> x = np.linspace(0.0, 1.0, 1001)
    >>> idx = peak_indices(x, x**2, 10, keep=[500])
    >>> 500 in idx, len(idx) <= 2 * 10 + 3
    (True, True)
    >>> len(peak_indices(x, np.sin(40 * x), 10, edges=True)) <= 4 * 10
    True
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if not _decimable(x, [y], columns):
        return np.arange(len(x))
    b = _bins(x, columns)
    order = np.lexsort((y, b))  # by bin, then by value: a bin's first is its minimum
    sb = b[order]
    first = np.flatnonzero(np.r_[True, sb[1:] != sb[:-1]])
    last = np.r_[first[1:] - 1, len(sb) - 1]
    extra = np.asarray(keep, dtype=np.int64)
    if edges:  # the samples are in time order: a bin's first and last by position
        starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        ends = np.r_[starts[1:] - 1, len(b) - 1]
        extra = np.r_[extra, starts, ends]
    return np.unique(np.r_[0, order[first], order[last], len(x) - 1, extra])


def band_decimate(
    x, low, high, columns: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A band ``low <= y <= high`` (``fill_between``) at ``columns`` pixel columns.

    In each bin of :func:`peak_decimate`, the band from the least ``low`` to the greatest
    ``high`` of its samples, drawn from the bin's first to its last sample: it covers the
    band of every sample.  Returned as it is where :func:`peak_decimate` would.

    Examples
    --------
    >>> x = np.linspace(0.0, 1.0, 10001)
    >>> xd, lo, hi = band_decimate(x, -np.ones_like(x), np.cos(x), 100)
    >>> len(xd) <= 200, float(lo.min()), float(hi.max())
    (True, -1.0, 1.0)
    """
    x = np.asarray(x, dtype=float)
    low = np.asarray(low, dtype=float)
    high = np.asarray(high, dtype=float)
    if not _decimable(x, [low, high], columns):
        return x, low, high
    b = _bins(x, columns)
    first = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    last = np.r_[first[1:] - 1, len(b) - 1]
    lo = np.minimum.reduceat(low, first)
    hi = np.maximum.reduceat(high, first)
    xs = np.column_stack([x[first], x[last]]).ravel()
    return xs, np.repeat(lo, 2), np.repeat(hi, 2)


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
    return save_png(fig, path, 120)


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
        ax.plot(*peak_decimate(t, values[:, k], columns_of(fig, 120)))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(title)
    return save_png(fig, path, 120)
