"""The paper's Figs. 4-12 (and one more) from the SCARA scenarios, as PNG files.

Every figure is a :class:`matplotlib.figure.Figure` drawn on the Agg canvas without pyplot,
so that nothing here touches global plotting state (safe in tests and in threads).  Each
carries the paper's number and caption as its title and a short note below saying what is
plotted, on which preset, and how it differs from the paper where it does:

=========  ==================================================================================
Fig. 4     the 3-D tool path of the healthy run (simulated motion; reference dashed)
Fig. 5     the tool position px, py, pz against time
Fig. 6     the joint positions theta1..theta3 and d4 against time
Fig. 7     joint 2's electrical and mechanical residuals with their thresholds, healthy
Fig. 8     the same with the 0.6 A current-sensor bias at t = 6 s (first alarms marked)
Fig. 9     the current-sensor fault estimate over a growing and a sliding window, with its
           guaranteed bound; below, the estimates minus the injected value, zoomed
Fig. 10    the tool path healthy against the Ra fault, and the deviation against time
Fig. 11    joint 2's residuals with the Ra fault
Fig. 12    the Ra fault estimate, drawn as Fig. 9; where the sliding window holds too
           little of the fault (its own bound wider than the plot: joint 2 resting, its
           current near the sensor noise) the time is shaded and the note says why
Fig. 13    beyond the paper: all ARRs normalised r/a on the healthy run, and beside them the
           paper's decoupled mechanical ARRs on the same data
map k      beyond the paper, one per joint k: the detectability map of the joint's motor
           faults (the smallest relative change of Ra, La, K, Jm, fm each ARR sees, along
           the healthy run; :mod:`bondgraph.detectability`)
=========  ==================================================================================

The running estimates of Figs. 9 and 12 use the least-squares estimator of
:mod:`bondgraph.estimation` on the window ``[start, T)`` for every ``T``: the fault enters
the ARRs linearly, so the sensitivity ``g = dr/db`` is the change of the residuals when the
data (sensor bias) or the parameter (parameter fault) is moved by one unit, and the
estimate ``b(T) = -sum g r / sum g^2`` and its guaranteed bound ``sum |g| a / sum g^2``
follow from cumulative sums.  At the end of the run they equal the batch estimate.
"""

from __future__ import annotations

import csv
import itertools
import os
import textwrap
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, NullLocator

from bondgraph.detectability import (
    DetectabilityMap,
    DetectionOverlay,
    detectability_map,
    overlay_detections,
)
from bondgraph.estimation import _B, _with_fault
from bondgraph.evaluation import evaluate_expressions
from robots.scenarios import ESTIMATION_DELAY, ScenarioResult
from robots.system import ScaraSystem
from robots.trajectory_plots import band_decimate, columns_of, peak_indices, save_png

__all__ = [
    "DETECTABILITY_FIGURES",
    "FIGURES",
    "RunningEstimate",
    "fig_campaign_resistance",
    "fig_cartesian_path",
    "fig_detectability",
    "fig_estimate",
    "fig_joint_positions",
    "fig_normalised_residuals",
    "fig_residuals",
    "fig_tool_path_fault",
    "fig_tool_position",
    "running_estimate",
    "write_figures",
]

#: The files :func:`write_figures` writes, by figure number.
FIGURES: dict[int, str] = {
    4: "fig04_cartesian_path.png",
    5: "fig05_tool_position.png",
    6: "fig06_joint_positions.png",
    7: "fig07_residuals_healthy.png",
    8: "fig08_residuals_current_sensor.png",
    9: "fig09_estimate_current_sensor.png",
    10: "fig10_tool_path_resistance.png",
    11: "fig11_residuals_resistance.png",
    12: "fig12_estimate_resistance.png",
    13: "fig13_normalised_residuals.png",
}

#: The detectability maps :func:`write_figures` writes, by joint.
DETECTABILITY_FIGURES: dict[int, str] = {k: f"detectability_joint{k}.png" for k in (1, 2, 3, 4)}

#: The motor faults of a joint drawn on its detectability map.
_MOTOR_FAULTS = ("Ra", "La", "K", "Jm", "fm")

_DPI = 120
_JOINT_LABELS = (r"$\theta_1$ (rad)", r"$\theta_2$ (rad)", r"$\theta_3$ (rad)", r"$d_4$ (mm)")
_FAULT_UNITS = {
    "i": "A",
    "omega": "rad/s",
    "q": "rad",
    "Ra": "Ω",
    "La": "H",
    "K": "N m/A",
    "Jm": "kg m²",
    "fm": "N m s/rad",
    "U": "V",
}
_RESIDUAL_UNITS = {"electrical": "V", "mechanical": "N m", "kinematic": "rad/s"}


@dataclass(frozen=True)
class _Margins:
    """A fixed layout of a figure's grid of axes, in inches: the space right of it and
    between its columns (what sits there does not depend on the data), and at least
    ``hgap`` between its rows; ``left`` and ``top`` are first guesses (the paper's).

    Left of the grid, above it, below it and between its rows, :func:`_note` measures what
    sits there: the y axes' tick labels and labels of the first column, what rises above
    the first row (legends, titles) and the title, what rises above and drops below the
    axes of the first column, the note below.  That is what matplotlib's
    constrained layout does for these figures (the same margins, checked on both
    presets), at a fraction of its cost: it measures every axes' tick labels, titles and
    legends twice before drawing, about half of a figure's drawing time.
    """

    right: float
    wgap: float = 0.0
    hgap: float = 0.0
    left: float = 0.7
    top: float = 0.3


#: Below the lowest axes, above the note: its tick labels and x label (in).
_XBAND = 0.475
#: The constrained layout's padding around the axes and the title (in).
_PAD = 0.04167


def _figure(size: tuple[float, float], fixed: bool = False) -> Figure:
    """A figure on its own Agg canvas: constrained layout, or none when ``fixed`` (its
    :class:`_Margins` then given to :func:`_caption`)."""
    # a fixed layout is measured at the dpi it is drawn at
    fig = Figure(figsize=size, dpi=_DPI) if fixed else Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _line(ax, x, y, *fmt, **style):
    """``ax.plot`` of a long series, decimated for display with no peak lost.

    The samples kept are each pixel column's minimum and maximum and its first and last
    sample (:func:`robots.trajectory_plots.peak_indices` with ``edges``: the line spans
    the same values over every column as the full series) and, for a ``markevery=k``
    style, every k-th sample, where its markers sit.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    every = style.get("markevery")
    marks = np.arange(0, len(x), every) if isinstance(every, int) else ()
    idx = peak_indices(x, y, columns_of(ax.get_figure(), _DPI), keep=marks, edges=True)
    if len(marks):
        style["markevery"] = list(np.searchsorted(idx, marks))
    return ax.plot(x[idx], y[idx], *fmt, **style)


def _band(ax, x, low, high, **style):
    """``ax.fill_between`` of a long band, decimated like :func:`_line`."""
    return ax.fill_between(*band_decimate(x, low, high, columns_of(ax.get_figure(), _DPI)), **style)


def _caption(
    fig: Figure, number: int, caption: str, note: str, margins: _Margins | None = None
) -> None:
    title = textwrap.fill(f"Fig. {number}. {caption}", width=int(9 * fig.get_figwidth()))
    where = {}
    if margins is not None:  # where the constrained layout puts it: its padding below the top
        where["y"] = 1.0 - _PAD / fig.get_figheight()
    fig.suptitle(title, fontsize=12, fontweight="bold", **where)
    _note(fig, note, margins)


def _note(fig: Figure, note: str, margins: _Margins | None = None) -> None:
    """The small grey note below a figure, with room made for it; with ``margins``, the
    axes grid laid out by them (the figure has no layout engine)."""
    lines = textwrap.wrap(note, width=int(15.5 * fig.get_figwidth()))
    fig.text(0.5, 0.006, "\n".join(lines), ha="center", va="bottom", fontsize=8, color="0.25")
    bottom = 0.16 * len(lines) + 0.06
    width, height = fig.get_size_inches()
    if margins is None:
        fig.get_layout_engine().set(rect=(0.0, bottom / height, 1.0, 1.0 - bottom / height))
        return
    grid = fig.axes[0].get_subplotspec().get_gridspec()
    rows, cols = grid.get_geometry()
    low = bottom + _XBAND

    def place(left: float, top: float, hgap: float) -> None:
        inner_h = height - low - top
        inner_w = width - left - margins.right
        fig.subplots_adjust(
            left=left / width,
            right=1.0 - margins.right / width,
            bottom=low / height,
            top=1.0 - top / height,
            hspace=hgap / ((inner_h - (rows - 1) * hgap) / rows),
            wspace=margins.wgap / ((inner_w - (cols - 1) * margins.wgap) / cols),
        )

    # a first guess (the y ticks, and so the tick labels' width, depend on the axes' size)
    place(margins.left, margins.top, max(0.132, margins.hgap))
    renderer = fig.canvas.get_renderer()
    dpi = fig.dpi
    grid_axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    first_col = [ax for ax in grid_axes if ax.get_subplotspec().colspan.start == 0]
    first_row = [ax for ax in grid_axes if ax.get_subplotspec().rowspan.start == 0]
    # left of the first column: its tick labels and labels; what rises above an axes (a
    # title, a legend above it, a top tick label) and drops below it (tick marks, a
    # text): above the first row it goes below the title; between two rows (of the first
    # column) it makes the gap
    measured = {*first_row, *first_col}
    boxes = {ax: ax.get_tightbbox(renderer, for_layout_only=True) for ax in measured}
    left = max(ax.bbox.x0 - boxes[ax].x0 for ax in first_col) / dpi
    rise = max(boxes[ax].y1 - ax.bbox.y1 for ax in first_row) / dpi
    column = sorted(first_col, key=lambda ax: ax.get_subplotspec().rowspan.start)
    gaps = [
        max(upper.bbox.y0 - boxes[upper].y0, 0.0) + max(boxes[lower].y1 - lower.bbox.y1, 0.0)
        for upper, lower in itertools.pairwise(column)
    ]
    title = fig._suptitle.get_window_extent(renderer).height / dpi if fig._suptitle else 0.0
    hgap = max(max(gaps, default=0.0) / dpi + 2 * _PAD, margins.hgap)
    place(left + _PAD, max(rise, 0.0) + title + 3 * _PAD, hgap)


def _unit(name: str) -> str:
    base = name.rstrip("0123456789")
    return _FAULT_UNITS.get(base, "")


def _joint_arr(system: ScaraSystem, joint: int, kind: str) -> str:
    for name in system.arrs.names:
        if system.joint_of[name] == joint and system.kind_of[name] == kind:
            return name
    raise ValueError(f"no {kind} ARR for joint {joint}")


def _reference(system: ScaraSystem, t: np.ndarray):
    return system.trajectory.position(t), system.trajectory.joints(t).q


def _joints(run) -> np.ndarray:
    return np.column_stack([run.states[f"x_jl{k}"] for k in (1, 2, 3, 4)])


def _preset_note(system: ScaraSystem) -> str:
    return f"preset '{system.preset.name}'"


def _length_scale(span: float) -> tuple[float, str]:
    """A unit for lengths of this span: m, mm or µm."""
    if span < 1e-3:
        return 1e6, "µm"
    if span < 0.05:
        return 1e3, "mm"
    return 1.0, "m"


def fig_cartesian_path(system: ScaraSystem, healthy: ScenarioResult) -> Figure:
    """Fig. 4: the 3-D tool path of the healthy run, reference dashed, holes marked.

    Parameters
    ----------
    system : ScaraSystem
    healthy : ScenarioResult
        The healthy scenario.

    Returns
    -------
    Figure
    """
    p = healthy.tool_path
    ref, _ = _reference(system, healthy.run.t)
    fig = _figure((7.0, 6.0))
    ax = fig.add_subplot(projection="3d")
    ax.plot(
        p[:, 0] * 1e3, p[:, 1] * 1e3, p[:, 2] * 1e3, lw=1.8, color="C3", label="simulated tool path"
    )
    ax.plot(ref[:, 0] * 1e3, ref[:, 1] * 1e3, ref[:, 2] * 1e3, "k--", lw=0.9, label="reference")
    holes = np.array([s.p0 for s in system.trajectory.segments if s.is_dwell])
    if holes.size:
        ax.scatter(
            holes[:, 0] * 1e3,
            holes[:, 1] * 1e3,
            holes[:, 2] * 1e3,
            color="C0",
            s=30,
            depthshade=False,
            label="holes (drilling)",
        )
    ax.scatter(*(p[0] * 1e3), color="k", marker="^", s=30, depthshade=False, label="start")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.get_major_formatter().set_useOffset(False)
    ax.set_xlabel("x (mm)", labelpad=10)
    ax.set_ylabel("y (mm)", labelpad=10)
    ax.set_zlabel("z (mm)", labelpad=10)
    ax.legend(loc="upper left", fontsize=8)
    _caption(
        fig,
        4,
        "SCARA robot end effector Cartesian trajectory when subjected to healthy conditions.",
        f"Drilling three holes; healthy run, {_preset_note(system)}: true end-effector "
        "position from the simulated joints (forward kinematics), the task's reference "
        "dashed.",
    )
    return fig


def fig_tool_position(system: ScaraSystem, healthy: ScenarioResult) -> Figure:
    """Fig. 5: the tool position px, py, pz against time (simulated; reference dashed).

    Parameters
    ----------
    system : ScaraSystem
    healthy : ScenarioResult

    Returns
    -------
    Figure
    """
    t = healthy.run.t
    p = healthy.tool_path
    ref, _ = _reference(system, t)
    fig = _figure((7.5, 6.5), fixed=True)
    axes = fig.subplots(3, 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, ("$p_x$", "$p_y$", "$p_z$"), strict=True)):
        _line(ax, t, p[:, k] * 1e3, color="C3", lw=1.6, label="simulated")
        _line(ax, t, ref[:, k] * 1e3, "k--", lw=0.9, label="reference")
        ax.set_ylabel(f"{label} (mm)")
        ax.yaxis.get_major_formatter().set_useOffset(False)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    _caption(
        fig,
        5,
        "End effector trajectory positions according to time.",
        f"Healthy run, {_preset_note(system)}: tool position from the simulated joints, "
        "the reference dashed.",
        _Margins(right=0.042),
    )
    return fig


def fig_joint_positions(system: ScaraSystem, healthy: ScenarioResult) -> Figure:
    """Fig. 6: the joint positions against time (simulated; reference dashed).

    Parameters
    ----------
    system : ScaraSystem
    healthy : ScenarioResult

    Returns
    -------
    Figure
    """
    t = healthy.run.t
    q = _joints(healthy.run)
    _, qref = _reference(system, t)
    scale = (1.0, 1.0, 1.0, 1e3)
    fig = _figure((7.5, 7.5), fixed=True)
    axes = fig.subplots(4, 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, _JOINT_LABELS, strict=True)):
        _line(ax, t, q[:, k] * scale[k], color="C3", lw=1.6, label="simulated")
        _line(ax, t, qref[:, k] * scale[k], "k--", lw=0.9, label="reference")
        ax.set_ylabel(label)
        ax.yaxis.get_major_formatter().set_useOffset(False)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    _caption(
        fig,
        6,
        "Angular positions of the controlled joints.",
        f"Healthy run, {_preset_note(system)}: simulated joint positions (d4 is the "
        "quill's stroke, prismatic), the inverse-kinematics references dashed.",
        _Margins(right=0.042),
    )
    return fig


def fig_residuals(
    system: ScaraSystem, result: ScenarioResult, number: int, caption: str, joint: int = 2
) -> Figure:
    """Figs. 7, 8 and 11: one joint's electrical and mechanical residuals with thresholds.

    Parameters
    ----------
    system : ScaraSystem
    result : ScenarioResult
    number : int
        The figure's number.
    caption : str
        The paper's caption.
    joint : int
        The joint (the paper shows joint 2).

    Returns
    -------
    Figure
    """
    ev = result.evaluation
    t = ev.t
    fault = result.fault
    fig = _figure((8.0, 6.5), fixed=True)
    axes = fig.subplots(2, 1, sharex=True)
    for label, kind, ax in zip(("$r_1$", "$r_2$"), ("electrical", "mechanical"), axes, strict=True):
        name = _joint_arr(system, joint, kind)
        r, lo, hi = ev.residuals[name], ev.lower[name], ev.upper[name]
        _band(ax, t, lo, hi, color="C0", alpha=0.15, lw=0, label="healthy interval")
        _line(ax, t, hi, color="C0", lw=0.9, label=r"thresholds $\pm a$")
        _line(ax, t, lo, color="C0", lw=0.9)
        _line(ax, t, r, color="C3", lw=1.0, label=f"{label} ({name})")
        ax.set_ylabel(f"{label} = {name}, {kind} ({_RESIDUAL_UNITS[kind]})")
        ax.grid(True, alpha=0.3)
        if fault is not None:
            ax.axvline(fault.at, color="k", ls="--", lw=0.9, label=f"fault at t = {fault.at:g} s")
            first = ev.first_alarm(name, after=fault.at)
            if first is not None:
                ax.axvline(
                    first, color="C1", ls=":", lw=1.4, label=f"first alarm t = {first:.3f} s"
                )
            # the healthy part sets the scale: the faulty part can be far outside it
            pre = ev.window(end=fault.at) & (t > 0.5)
            span = max(np.max(np.abs(r[pre])), np.max(hi[pre]), np.max(-lo[pre]))
            post = ev.window(start=fault.at)
            top = max(span, np.max(np.abs(r[post])), np.max(hi[post]))
            ax.set_ylim(-1.15 * top, 1.6 * top)  # headroom for the legend
        else:
            steady = t > 0.5
            span = max(np.max(np.abs(r[steady])), np.max(hi[steady]), np.max(-lo[steady]))
            ax.set_ylim(-1.3 * span, 1.6 * span)
        ax.legend(loc="upper left", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t (s)")
    what = (
        "healthy run"
        if fault is None
        else (
            f"{fault.kind} fault on {fault.target} ({fault.magnitude:+g} {_unit(fault.target)}) "
            f"at t = {fault.at:g} s"
        )
    )
    _caption(
        fig,
        number,
        caption,
        f"Joint {joint}, {_preset_note(system)}, {what}. r1: the electrical ARR (paper's "
        "ARR2), r2: the mechanical ARR with the arm's coupling and gravity (paper's ARR7); "
        "thresholds from the BG-LFT bounds, derivatives by the derivative-free filter "
        "(the wide start is the filters' start-up bound).",
        _Margins(right=0.042),
    )
    return fig


@dataclass(frozen=True)
class RunningEstimate:
    """A fault's least-squares estimate over the growing windows ``[start, T)``.

    Attributes
    ----------
    fault : str
    start : float
        Where the windows open (the first alarm plus the settling delay).
    t : ndarray
        The window ends T.
    value, bound, std_error : ndarray
        The estimate, its guaranteed error bound and its standard error at each T.
    sliding : ndarray
        The estimate on the sliding window ``[T - window, T)`` alone: it follows a fault
        that changes, and is poorly conditioned where the fault leaves little trace (e.g. a
        resistance fault while little current flows).
    window : float
        The sliding window's length (s).
    sliding_bound : ndarray or None
        The guaranteed error bound of the sliding estimate, ``sum |g| a / sum g^2`` over
        the sliding window: where it is wide the window holds little of the fault and the
        sliding estimate says little (it is also biased there, see :func:`fig_estimate`).
    """

    fault: str
    start: float
    t: np.ndarray
    value: np.ndarray
    bound: np.ndarray
    std_error: np.ndarray
    sliding: np.ndarray
    window: float
    sliding_bound: np.ndarray | None = None


def running_estimate(
    system: ScaraSystem, result: ScenarioResult, window: float = 0.5
) -> RunningEstimate:
    """The isolated fault's estimate on every growing window after the alarm.

    Parameters
    ----------
    system : ScaraSystem
    result : ScenarioResult
        A faulty scenario with an estimate.
    window : float
        Length of the sliding window (s).

    Returns
    -------
    RunningEstimate
        At the last sample it equals ``result.estimate`` (the batch estimate).

    Raises
    ------
    ValueError
        When the scenario has no estimate.
    """
    est = result.estimate
    if est is None or result.fault is None:
        raise ValueError(f"scenario {result.scenario!r} has no fault estimate")
    ev = result.evaluation
    run = result.run
    if ev.method != "filter":
        raise ValueError(f"scenario {result.scenario!r} was not evaluated with the filter")
    # g = dr/db on the data, filtered: the expressions of the batch estimate at b = 0, so
    # that the set the scenario's estimate compiled is reused (equal to the residuals at
    # b = 1 minus those at b = 0, the fault entering linearly, to rounding)
    extra = _sensitivities(system, est.fault)
    data = {"t": run.t, **run.signals("measured")}
    _, out, _ = evaluate_expressions(system.arrs, data, method="filter", extra=extra)
    t_fault = result.fault.at
    first = [ev.first_alarm(n, after=t_fault) for n, f in ev.fired(start=t_fault).items() if f]
    start = (min(first) if first else t_fault) + ESTIMATION_DELAY  # as run_scenario does
    m = ev.t >= start
    gr = np.zeros(int(m.sum()))
    gg = np.zeros_like(gr)
    ga = np.zeros_like(gr)
    rr = np.zeros_like(gr)
    for name in est.arrs:
        r0 = ev.residuals[name][m]
        g = out[f"est_g_{name}"][m]
        gr += g * r0
        gg += g * g
        ga += np.abs(g) * ev.thresholds[name][m]
        rr += r0 * r0
    c_gr, c_gg, c_ga, c_rr = (np.cumsum(x) for x in (gr, gg, ga, rr))
    n = np.arange(1, gr.size + 1) * len(est.arrs)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = -c_gr / c_gg
        bound = c_ga / c_gg
        sse = np.maximum(c_rr - value**2 * c_gg, 0.0)
        std = np.sqrt(sse / np.maximum(n - 1, 1) / c_gg)
        w = max(1, round(window * system.rate))
        s_gr, s_gg, s_ga = (_sliding_sum(c, w) for c in (c_gr, c_gg, c_ga))
        sliding = np.where(s_gg > 0, -s_gr / s_gg, np.nan)
        sliding_bound = np.where(s_gg > 0, s_ga / s_gg, np.nan)
    sliding[: w - 1] = np.nan  # not a full window yet
    sliding_bound[: w - 1] = np.nan
    return RunningEstimate(
        est.fault, start, ev.t[m], value, bound, std, sliding, window, sliding_bound
    )


def _sensitivities(system: ScaraSystem, fault: str) -> dict[str, sp.Expr]:
    """The extra expressions :func:`bondgraph.estimation.estimate` evaluates at b = 0:
    ``est_r_<arr>`` and ``est_g_<arr>`` (dr/db) of every ARR the fault enters."""
    _, faulty, _ = _with_fault(system.arrs, fault)
    extra = {}
    for name, r in faulty.items():
        extra[f"est_r_{name}"] = r.xreplace({_B: sp.Float(0.0)})
        extra[f"est_g_{name}"] = sp.diff(r, _B).xreplace({_B: sp.Float(0.0)})
    return extra


def _sliding_sum(cumulative: np.ndarray, w: int) -> np.ndarray:
    """The sums over the last ``w`` samples from the cumulative sums."""
    return cumulative - np.concatenate([np.zeros(w), cumulative[:-w]])[: cumulative.size]


def _uninformative(run_est: RunningEstimate) -> np.ndarray:
    """Window ends where the sliding estimate says little: its own guaranteed bound is
    wider than the largest magnitude on the plot (the growing window's band, the value)."""
    b = run_est.sliding_bound
    if b is None:
        return np.zeros(run_est.t.shape, dtype=bool)
    limit = float(np.nanmax(np.abs(run_est.value) + run_est.bound))
    weak = ~(b <= limit)  # NaN (an empty window) counts as weak
    weak[np.isnan(run_est.sliding)] = False  # not a full window yet: nothing drawn
    return weak


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """The contiguous stretches of ``t`` where ``mask`` holds, as (start, end)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _rest_note(system: ScaraSystem, result: ScenarioResult, t_weak: np.ndarray) -> str:
    """Why a parameter fault's sliding window is weak at the window ends ``t_weak``: how
    much of that time its joint rests, and how small its current is then."""
    fault = result.fault
    joint = fault.target[-1:]
    if fault.kind != "parameter" or not joint.isdigit() or f"i{joint}" not in result.run.true:
        return ""
    j = int(joint)
    run = result.run
    # the samples the weak windows cover
    window = np.zeros(run.t.shape, dtype=bool)
    for end in t_weak:
        window |= (run.t > end - 0.5) & (run.t <= end)
    qdot = system.trajectory.joints(run.t[window]).qdot[:, j - 1]
    resting = float(np.mean(np.abs(qdot) < 1e-9))
    rms = float(np.sqrt(np.mean(run.true[f"i{j}"][window] ** 2)))
    text = (
        f" Joint {j} rests during {100 * resting:.0f} % of those windows; its current i{j} "
        f"is then {1e3 * rms:.2g} mA rms, near the current sensor's noise "
        f"(±{1e3 * system.preset.current_bound:g} mA)"
    )
    if fault.target.startswith("Ra"):
        text += (
            ", and a least-squares Ra estimate drifts towards -Ra there: the measured current,"
            " its regressor, carries the same noise as the residual"
        )
    return text + "."


def fig_estimate(system: ScaraSystem, result: ScenarioResult, number: int, caption: str) -> Figure:
    """Figs. 9 and 12: the running estimate of the isolated fault with its bound band.

    The upper panel shows the estimates against the guaranteed band; the lower one the
    same estimates minus the injected magnitude, zoomed so that the curves, which sit on
    top of each other above, can be told apart.  Where the sliding window holds little of
    the fault (a resistance fault while the joint rests and little current flows) its own
    guaranteed bound widens; the figure draws that bound and says so.

    Parameters
    ----------
    system : ScaraSystem
    result : ScenarioResult
    number : int
    caption : str

    Returns
    -------
    Figure
    """
    run_est = running_estimate(system, result)
    est, fault = result.estimate, result.fault
    unit = _unit(est.fault)
    t, v, b = run_est.t, run_est.value, run_est.bound
    fig = _figure((8.0, 7.0), fixed=True)
    ax, dev = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    every = max(1, round(0.5 * system.rate))  # a marker every 0.5 s
    styles = {
        "growing": dict(color="C0", ls="-", lw=2.0, marker="s", ms=4, markevery=every),
        "sliding": dict(color="C2", ls="-.", lw=1.0, marker="o", ms=3.5, markevery=every),
        "injected": dict(color="k", ls="--", lw=1.1),
        "batch": dict(color="C3", ls=":", lw=1.6),
    }
    _band(ax, t, v - b, v + b, color="C0", alpha=0.18, lw=0)
    sb = run_est.sliding_bound
    if sb is not None:
        for sign in (-1, 1):
            _line(ax, t, run_est.sliding + sign * sb, color="C2", lw=0.6, ls=":", alpha=0.8)
    _line(ax, t, run_est.sliding, **styles["sliding"])
    _line(ax, t, v, zorder=3, **styles["growing"])
    ax.axhline(fault.magnitude, zorder=4, **styles["injected"])
    ax.axhline(est.value, zorder=5, **styles["batch"])
    late = t >= run_est.start + 1.0  # the first samples of the window are ill-conditioned
    if not late.any():
        late = np.ones_like(t, dtype=bool)
    lo = min(0.0, np.min((v - b)[late]), fault.magnitude)
    hi = max(np.max((v + b)[late]), fault.magnitude)
    pad = 0.15 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel(f"estimated {est.fault} fault ({unit})")
    # the zoom: estimates minus the injected magnitude
    scale, zunit = (1e3, f"m{unit}") if unit in ("A", "Ω", "V") else (1.0, unit)
    d_grow = (v - fault.magnitude) * scale
    d_slide = (run_est.sliding - fault.magnitude) * scale
    _line(dev, t, d_slide, **styles["sliding"])
    _line(dev, t, d_grow, zorder=3, **styles["growing"])
    dev.axhline(0.0, zorder=4, **styles["injected"])
    dev.axhline((est.value - fault.magnitude) * scale, zorder=5, **styles["batch"])
    weak = _uninformative(run_est)
    steady = late & ~weak
    if not steady.any():
        steady = late
    span = np.nanmax(np.abs(np.concatenate([d_grow[late], d_slide[steady]])))
    span = max(span, abs(est.value - fault.magnitude) * scale, 1e-12)
    dev.set_ylim(-1.25 * span, 1.25 * span)
    dev.set_ylabel(f"estimate − injected ({zunit})")
    dev.set_xlabel("end of the estimation window t (s)")
    for a in (ax, dev):
        a.axvline(fault.at, color="0.4", ls="--", lw=0.8)
        a.grid(True, alpha=0.3)
    ax.set_xlim(fault.at - 0.5, t[-1])
    ax.text(
        fault.at,
        0.97,
        f" fault at {fault.at:g} s",
        transform=ax.get_xaxis_transform(),
        fontsize=8,
        color="0.2",
        va="top",
        bbox=dict(facecolor="white", edgecolor="none", alpha=0.85, pad=1.5),
    )
    note = ""
    spans = _spans(t, weak)
    if spans:
        for a in (ax, dev):
            for t0, t1 in spans:
                a.axvspan(t0, t1, color="0.5", alpha=0.12, lw=0)
        t0, t1 = max(spans, key=lambda span: span[1] - span[0])
        dev.text(
            0.5 * (t0 + t1),
            0.9,
            "sliding window\nuninformative",
            transform=dev.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=7.5,
            color="C2",
            bbox=dict(facecolor="white", edgecolor="none", alpha=0.85, pad=1.5),
        )
        where = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in spans)
        note = (
            f" Shaded ({where}): the {run_est.window:g} s sliding window holds too little of "
            "the fault for an estimate: its own bound (dotted) is wider than the plot, up to "
            f"±{np.nanmax(run_est.sliding_bound[weak]):.2g} {unit}."
            f"{_rest_note(system, result, t[weak])}"
        )
    labels = {
        "growing": f"estimate on the growing window [{run_est.start:.2f} s, t)",
        "sliding": f"estimate on a sliding {run_est.window:g} s window (its bound dotted)",
        "injected": f"injected {fault.magnitude:g} {unit}",
        "batch": f"batch estimate {est.value:.6g} ± {est.std_error:.1g} (1σ) {unit}",
    }
    handles = [Patch(color="C0", alpha=0.18, label="guaranteed bound (growing window)")]
    handles += [Line2D([], [], label=labels[k], **styles[k]) for k in labels]
    ax.legend(
        handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.01), ncol=2, fontsize=8
    )  # above the plot: it hides no curve and no label
    _caption(
        fig,
        number,
        caption,
        f"{_preset_note(system)}: least squares on {', '.join(est.arrs)} over the growing "
        f"window after the first alarm (+{ESTIMATION_DELAY:g} s settling); the band is the "
        "guaranteed error bound sum|g|a / sum g² that follows from |r| <= a when healthy. "
        "Lower panel: the same estimates minus the injected magnitude." + note,
        _Margins(right=0.133, top=0.93),
    )
    return fig


def fig_tool_path_fault(
    system: ScaraSystem, healthy: ScenarioResult, faulty: ScenarioResult
) -> Figure:
    """Fig. 10: the tool path healthy against faulty, and the deviation against time.

    Parameters
    ----------
    system : ScaraSystem
    healthy, faulty : ScenarioResult

    Returns
    -------
    Figure
    """
    ph, pf = healthy.tool_path, faulty.tool_path
    t = faulty.run.t
    dev = np.linalg.norm(pf - ph, axis=1)
    fig = _figure((11.0, 5.2))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(ph[:, 0] * 1e3, ph[:, 1] * 1e3, ph[:, 2] * 1e3, color="C3", lw=1.8, label="fault-free")
    ax3.plot(
        pf[:, 0] * 1e3,
        pf[:, 1] * 1e3,
        pf[:, 2] * 1e3,
        color="C0",
        ls="--",
        lw=1.4,
        label=f"{faulty.fault.target} fault",
    )
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.get_major_formatter().set_useOffset(False)
    ax3.set_xlabel("x (mm)", labelpad=8)
    ax3.set_ylabel("y (mm)", labelpad=8)
    ax3.set_zlabel("z (mm)", labelpad=8)
    ax3.legend(loc="upper left", fontsize=8)
    ax = fig.add_subplot(1, 2, 2)
    scale, unit = _length_scale(float(dev.max()) if dev.size else 0.0)
    _line(ax, t, dev * scale, color="C0")
    ax.axvline(
        faulty.fault.at, color="k", ls="--", lw=0.9, label=f"fault at t = {faulty.fault.at:g} s"
    )
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"tool-path deviation |p_fault - p_healthy| ({unit})")
    ax.set_title(f"max deviation {dev.max() * scale:.3g} {unit}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    _caption(
        fig,
        10,
        "SCARA robot end effector Cartesian trajectory when operating under "
        "normal and faulty conditions.",
        f"{_preset_note(system)}: {faulty.fault.target} {faulty.fault.magnitude:+g} "
        f"{_unit(faulty.fault.target)} at t = {faulty.fault.at:g} s, same sensor noise "
        "as the healthy run. The position loop compensates most of the fault, so the "
        "deviation is shown on its own scale at the right.",
    )
    return fig


def fig_normalised_residuals(system: ScaraSystem, healthy: ScenarioResult) -> Figure:
    """Fig. 13 (beyond the paper): every ARR's r/a on the healthy run, and the paper's.

    The first three columns are this tool's ARRs per joint (electrical, kinematic from
    the encoder, mechanical with coupling and gravity); the last is the paper's decoupled
    mechanical ARR of each joint (eqs. 24-27) on the same data.  |r/a| > 1 is an alarm.

    Parameters
    ----------
    system : ScaraSystem
    healthy : ScenarioResult

    Returns
    -------
    Figure
    """
    ev = healthy.evaluation
    dec = healthy.decoupled
    kinds = ("electrical", "kinematic", "mechanical")
    ncols = 4 if dec is not None else 3
    fig = _figure((13.0, 8.5), fixed=True)
    axes = fig.subplots(4, ncols, sharex=True, squeeze=False)
    by_label = {v: k for k, v in healthy.decoupled_names.items()}

    headers = (
        "electrical",
        "kinematic (encoder)",
        "mechanical (coupled, gravity)",
        "paper's decoupled mechanical",
    )

    def panel(ax, t, r, a, title, color):
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(a > 0, r / a, 0.0)
        ax.axhspan(-1, 1, color="C2", alpha=0.12, lw=0)
        ax.axhline(1, color="C2", lw=0.8)
        ax.axhline(-1, color="C2", lw=0.8)
        _line(ax, t, ratio, color=color, lw=0.8)
        peak = float(np.max(np.abs(ratio))) if ratio.size else 0.0
        lim = max(1.5, 1.1 * peak)
        ax.set_ylim(-lim, lim)
        verdict = "  FALSE ALARM" if peak > 1 else ""
        ax.set_title(
            f"{title}: max |r/a| {peak:.2f}{verdict}", fontsize=8, color="C3" if peak > 1 else "k"
        )
        ax.grid(True, alpha=0.3)

    for row, joint in enumerate((1, 2, 3, 4)):
        for col, kind in enumerate(kinds):
            name = _joint_arr(system, joint, kind)
            panel(axes[row, col], ev.t, ev.residuals[name], ev.thresholds[name], name, "C0")
        if dec is not None:
            dname = by_label.get(f"mech {joint}")
            ax = axes[row, 3]
            if dname is None:
                ax.set_axis_off()
            else:
                panel(ax, dec.t, dec.residuals[dname], dec.thresholds[dname], f"mech {joint}", "C1")
        axes[row, 0].set_ylabel(f"joint {joint}: r / a")
    for col in range(ncols):
        title = axes[0, col].get_title()
        axes[0, col].set_title(
            f"{headers[col]}\n{title}", fontsize=8, color=axes[0, col].title.get_color()
        )
    for col in range(ncols):
        axes[-1, col].set_xlabel("t (s)")
    _caption(
        fig,
        13,
        "All residuals normalised by their thresholds, healthy run (beyond the paper).",
        f"{_preset_note(system)}: the band |r/a| <= 1 is healthy. Right column: the paper's "
        "decoupled mechanical ARRs (constant inertia, no coupling, no gravity) on the same "
        "data: joint 4 ignores the quill's weight, and with a lighter motor (catalog) the "
        "arm's coupling dominates joints 1-2.",
        _Margins(right=0.179, wgap=0.526, hgap=0.307, left=0.544, top=0.618),
    )
    return fig


def fig_detectability(
    system: ScaraSystem, healthy: ScenarioResult, joint: int, dmap: DetectabilityMap | None = None
) -> Figure:
    """The detectability map of joint ``joint``'s motor faults along the healthy run.

    Parameters
    ----------
    system : ScaraSystem
    healthy : ScenarioResult
        The healthy scenario: its ``run`` and its ``evaluation``'s thresholds are used
        (nothing is simulated again).
    joint : int
        1 to 4.
    dmap : DetectabilityMap, optional
        A map holding the joint's faults (``Ra<k>``, ``La<k>``, ...), computed once for
        all joints by :func:`write_figures`; by default computed here.

    Returns
    -------
    Figure

    Examples
    --------
    A short noise-free run stands in for the healthy scenario here:

    >>> from types import SimpleNamespace
    >>> system = ScaraSystem("paper")
    >>> run = system.run(t_end=0.5, noise=False)
    >>> healthy = SimpleNamespace(run=run, evaluation=system.arrs.evaluate(run, method="filter"))
    >>> fig = fig_detectability(system, healthy, 2)
    >>> fig.axes[0].get_yscale(), len(fig.axes[0].get_lines())
    ('log', 5)
    """
    faults = [f"{x}{joint}" for x in _MOTOR_FAULTS]
    if dmap is None:
        dmap = detectability_map(system.arrs, healthy.run, faults, evaluation=healthy.evaluation)
    # fixed margins, no layout engine and no minor log ticks: the four maps are drawn in the
    # main job, where their time counts
    fig = Figure(figsize=(7.0, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.11, 0.25, 0.86, 0.66))
    ax.set_yscale("log")
    for f in faults:  # inf (nothing visible) drawn above the axes, off the plot
        _line(ax, dmap.t, np.minimum(dmap.minimum[f], 1e4), lw=1, label=f)
    ax.set_ylim(1e-3, 1e3)
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # no mathtext
    ax.set_xlabel("t (s)")
    ax.set_ylabel("min. detectable (relative)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=5, loc="upper left")
    rest = np.abs(healthy.run.true[f"omega{joint}"]) < 1e-3
    for a, b in _spans(healthy.run.t, rest):
        ax.axvspan(a, b, color="0.9", lw=0, zorder=0)
    ax.set_title(f"Detectability map, joint {joint} (healthy task)", fontsize=12,
                 fontweight="bold")
    note = (f"{_preset_note(system)}; first order in the fault, nominal parameters, "
            "thresholds of the healthy run's evaluation; a fault is visible where its "
            "relative size is above its curve; shaded: the joint at rest (|omega| < 1e-3 rad/s)")
    lines = textwrap.wrap(note, width=int(15.5 * fig.get_figwidth()))
    fig.text(0.5, 0.01, "\n".join(lines), ha="center", va="bottom", fontsize=8, color="0.25")
    return fig


def fig_campaign_resistance(
    dmap: DetectabilityMap, runs: str | Path, nominal: float, *, fault: str = "Ra2",
    note: str = "",
) -> tuple[Figure, dict[str, DetectionOverlay]]:
    """A resistance map in ohm with a campaign's resistance runs laid over it.

    Two panels: each run at (onset, injected ohm), and at (onset, injected ohm plus the
    drawn plant's offset ``param.<fault> - nominal``), the plant's actual deviation from the
    nominal value the map assumes.

    Parameters
    ----------
    dmap : DetectabilityMap
        A map holding ``fault`` (relative), e.g. of the healthy task at nominal parameters.
    runs : str or Path
        A campaign's per-run CSV (``scara-fdi campaign``): the rows of family
        ``resistance`` give ``onset``, ``magnitude`` (ohm), ``param.<fault>`` and
        ``detected``.
    nominal : float
        The fault's nominal value (ohm), converting the map's relative change to ohm.
    fault : str
    note : str
        Prefixed to the note below the figure (the preset, the run).

    Returns
    -------
    Figure
    dict of str to DetectionOverlay
        ``"injected"`` and ``"effective"``: the map's prediction against the measured
        detections (:func:`bondgraph.detectability.overlay_detections`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> t = np.linspace(0.0, 12.0, 121)
    >>> dmap = DetectabilityMap(t, ("Ra2",), {"Ra2": "relative"}, {},
    ...                         {"Ra2": np.where(t < 6.0, 0.1, np.inf)})
    >>> csv_path = pathlib.Path(tempfile.mkdtemp()) / "runs.csv"
    >>> _ = csv_path.write_text("family,onset,magnitude,param.Ra2,detected\\n"
    ...                         "resistance,5.0,2.0,8.0,True\\nresistance,7.0,2.0,8.0,False\\n")
    >>> fig, o = fig_campaign_resistance(dmap, csv_path, 8.0)
    >>> o["injected"].predicted.tolist(), o["injected"].detected.tolist()
    ([True, False], [True, False])
    """
    with open(runs, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["family"] == "resistance"]
    onset = [float(r["onset"]) for r in rows]
    injected = np.array([float(r["magnitude"]) for r in rows])
    offset = np.array([float(r[f"param.{fault}"]) for r in rows]) - nominal
    detected = [r["detected"] == "True" for r in rows]
    fig = _figure((7.5, 6.4))
    axes = fig.subplots(2, 1, sharex=True)
    out, counts = {}, []
    for ax, key, mag, what in (
        (axes[0], "injected", injected, f"injected {fault} fault (ohm)"),
        (axes[1], "effective", injected + offset, f"injected + plant's {fault} offset (ohm)"),
    ):
        out[key] = o = overlay_detections(
            dmap.t, dmap.minimum[fault] * nominal, onset, mag, detected, ax=ax,
            label=f"{fault} map x nominal {nominal:g} ohm",
        )
        ax.set_ylabel(what, fontsize=9)
        ax.set_ylim(1e-2, 1e2)
        c = o.counts()
        counts.append(f"{key}: above the thick curve {c['above, detected']} detected, "
                      f"{c['above, missed']} missed; below {c['below, missed']} missed, "
                      f"{c['below, detected']} detected")
    axes[0].set_xlabel("")
    fig.suptitle(f"{fault}'s smallest detectable change and the campaign's resistance runs",
                 fontsize=12, fontweight="bold")
    _note(fig, f"{note}{'; ' if note else ''}map first order in the fault, at nominal "
          "parameters; each point a campaign run at its onset, filled detected, open missed; "
          + "; ".join(counts))
    return fig, out


def write_figures(
    results: Mapping[str, ScenarioResult],
    system: ScaraSystem,
    out_dir: str | Path,
    *,
    processes: int | None = None,
) -> list[Path]:
    """Write Figs. 4-13 and the joints' detectability maps as PNG files into ``out_dir``.

    The folder is created if needed; the maps (:data:`DETECTABILITY_FIGURES`) come from
    the healthy scenario's run and evaluation.

    Drawing is matplotlib's work in one thread: with ``processes=2`` (the default where
    the platform forks and has two cores or more) a forked copy of this process draws
    about half of the figures (Fig. 13, the maps and Fig. 4) while this one draws the
    rest, from the same results in memory (nothing is pickled); each PNG is the one the
    serial path writes.  Should the copy fail, this process draws its figures too.

    Parameters
    ----------
    results : mapping of str to ScenarioResult
        The scenarios ``"healthy"``, ``"current-sensor"`` and ``"resistance"`` (the faulty
        ones with their estimates).
    system : ScaraSystem
    out_dir : str or Path
    processes : int, optional
        1: draw every figure here; 2: share them with a forked process (above).

    Returns
    -------
    list of Path
        The files written, in figure order, then the maps by joint.

    Raises
    ------
    KeyError
        When a scenario is missing.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    missing = [s for s in ("healthy", "current-sensor", "resistance") if s not in results]
    if missing:
        raise KeyError(f"write_figures needs the scenarios {', '.join(missing)}")
    h, cs, ra = results["healthy"], results["current-sensor"], results["resistance"]
    builders = {
        4: lambda: fig_cartesian_path(system, h),
        5: lambda: fig_tool_position(system, h),
        6: lambda: fig_joint_positions(system, h),
        7: lambda: fig_residuals(system, h, 7, "r1 and r2 in nominal conditions."),
        8: lambda: fig_residuals(system, cs, 8, "r1 and r2 in case of current sensor fault."),
        9: lambda: fig_estimate(system, cs, 9, "Estimated current sensor fault magnitude."),
        10: lambda: fig_tool_path_fault(system, h, ra),
        11: lambda: fig_residuals(system, ra, 11, "r1 and r2 in case of Ra parameter fault."),
        12: lambda: fig_estimate(system, ra, 12, "Estimated parameter fault magnitude."),
        13: lambda: fig_normalised_residuals(system, h),
    }
    paths = [out / FIGURES[number] for number in builders]
    maps = [out / name for name in DETECTABILITY_FIGURES.values()]

    def draw(numbers: tuple[int, ...], with_maps: bool) -> None:
        for number in numbers:
            save_png(builders[number](), out / FIGURES[number], _DPI)
        if with_maps:
            faults = [f"{x}{k}" for k in DETECTABILITY_FIGURES for x in _MOTOR_FAULTS]
            dmap = detectability_map(system.arrs, h.run, faults, evaluation=h.evaluation)
            for joint, name in DETECTABILITY_FIGURES.items():
                save_png(fig_detectability(system, h, joint, dmap), out / name, _DPI)

    if processes is None:
        processes = 2 if _can_fork() and (os.cpu_count() or 1) > 1 else 1
    if processes < 2 or not _can_fork():
        draw(tuple(builders), True)
        return paths + maps
    # about half of the drawing time each (Fig. 13 and the maps are the longest)
    theirs = (13, 4)
    ours = tuple(n for n in builders if n not in theirs)
    child = _forked(lambda: draw(theirs, True))
    draw(ours, False)
    if child is None or _failed(child):
        draw(theirs, True)
    return paths + maps


def _can_fork() -> bool:
    """The platform forks, and this process runs one thread (a fork copies no other)."""
    import multiprocessing
    import threading

    return "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1


def _forked(work: Callable[[], object]) -> int | None:
    """The pid of a forked copy of this process that runs ``work`` and exits (0 when it
    succeeded), or None when the fork fails."""
    try:
        pid = os.fork()
    except OSError:
        return None
    if pid == 0:  # the copy: never returns into the caller
        status = 1
        try:
            work()
            status = 0
        finally:
            os._exit(status)
    return pid


def _failed(pid: int) -> bool:
    """Wait for the forked copy ``pid``; True unless it exited with status 0."""
    _, status = os.waitpid(pid, 0)
    return not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0)
