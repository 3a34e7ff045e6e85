"""Figures of a campaign: detection probability, detection delays, estimation error."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bondgraph.campaign.stats import DETECTION_LEVEL
from bondgraph.campaign.table import CampaignTable

__all__ = [
    "plot_delay_histograms",
    "plot_detection_probability",
    "plot_estimation_error",
    "save_figures",
]


def _figure(n: int, width: float = 4.2, height: float = 3.2):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * max(1, n), height), layout="constrained")
    axes = fig.subplots(1, max(1, n), squeeze=False)[0]
    return fig, axes


def plot_detection_probability(stats: Mapping[str, Any], level: float = DETECTION_LEVEL):
    """Detection probability vs relative magnitude, one curve per fault family.

    Each point carries its Clopper-Pearson 95 % interval; the dashed line is ``level`` and
    the markers on it the minimum detectable magnitudes.  The magnitude axis is
    logarithmic when the sweep spans a decade (labelled at powers of ten), linear otherwise.

    Parameters
    ----------
    stats : dict
        :meth:`CampaignTable.statistics`.
    level : float

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "relative": 1.0, "magnitude": 1.0,
    ...          "detected": True, "detection_delay": 0.1}]
    >>> fig = plot_detection_probability(CampaignTable(rows).statistics())
    >>> fig.axes[0].get_xlabel()
    'magnitude / reference magnitude'
    """
    fig, (ax,) = _figure(1, 5.0, 3.4)
    swept = []
    for name, fam in stats["families"].items():
        g = fam["by_magnitude"]
        x = [e["relative"] for e in g]
        swept += x
        p = np.array([e["detection_rate"] for e in g])
        ci = np.array([e["detection_ci95"] for e in g])
        line = ax.errorbar(
            x,
            p,
            yerr=[p - ci[:, 0], ci[:, 1] - p],
            marker="o",
            capsize=3,
            label=f"{name} ({fam['target']})",
        )
        mdm = fam.get("minimum_detectable")
        if mdm:
            ax.plot([mdm["relative"]], [level], "v", color=line[0].get_color(), ms=8)
    ax.axhline(level, ls="--", color="0.5", lw=1)
    if swept:
        _magnitude_axis(ax, swept)
    ax.set_ylim(-0.03, 1.05)
    ax.set_xlabel("magnitude / reference magnitude")
    ax.set_ylabel("detection probability")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def plot_delay_histograms(table: CampaignTable, bins: int = 30):
    """Histograms of the detection delay, one panel per fault family.

    Delays spanning a decade or more go on a log axis labelled at powers of ten only (at
    most five labels); narrower ones (or any zero delay) on a linear axis with at most
    five ticks, so that tick labels never overlap.  Every detection is counted in a bin.

    Parameters
    ----------
    table : CampaignTable
    bins : int

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "detected": True, "detection_delay": 0.1}]
    >>> len(plot_delay_histograms(CampaignTable(rows)).axes)
    1
    """
    from matplotlib.ticker import MaxNLocator

    fams = [f for f in dict.fromkeys(table.column("family")) if f is not None]
    fig, axes = _figure(len(fams))
    for ax, name in zip(axes, fams, strict=False):
        d = [
            float(r["detection_delay"])
            for r in table.rows
            if r.get("family") == name
            and r.get("detection_delay") is not None
            and not r.get("error")
        ]
        if d and _spans_decades(d):
            ax.hist(d, bins=np.geomspace(min(d), max(d), bins + 1))
        elif d:
            lo, hi = min(d), max(d)
            pad = 0.0 if hi > lo else (0.1 * abs(lo) or 0.5)
            ax.hist(d, bins=bins, range=(max(lo - pad, min(lo, 0.0)), hi + pad))
        if d:
            _magnitude_axis(ax, d)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(f"{name}: {len(d)} detection{'' if len(d) == 1 else 's'}", fontsize="medium")
        ax.set_xlabel("detection delay (s)")
        ax.set_ylabel("runs")
    return fig


def _spans_decades(values) -> bool:
    """Positive values whose largest is at least ten times the smallest: a log axis."""
    return min(values) > 0 and max(values) >= 10 * min(values)


def _magnitude_axis(ax, values, labels: int = 5) -> None:
    """An x axis whose tick labels cannot overlap, for ``values``.

    Values spanning a decade or more: a log axis 10 % beyond them (widened to the nearer
    power of ten when one only lies inside), labelled at powers of ten only (every k-th
    one, at most ``labels``); others (narrower, or with a zero): a linear axis with at most
    ``labels`` ticks (matplotlib labels every minor tick of a log axis spanning less than a
    decade).
    """
    from matplotlib.ticker import (
        FixedLocator,
        LogFormatterSciNotation,
        LogLocator,
        MaxNLocator,
        NullFormatter,
    )

    if not _spans_decades(values):
        ax.xaxis.set_major_locator(MaxNLocator(nbins=labels - 1, min_n_ticks=2))
        return
    lo, hi = math.log10(min(values) / 1.1), math.log10(max(values) * 1.1)  # the view, log
    a, b = math.ceil(lo - 1e-9), math.floor(hi + 1e-9)  # the decades inside it
    if a == b:  # one: widen the view to the nearer decade outside, for a second label
        if lo - math.floor(lo) <= math.ceil(hi) - hi:
            lo = a = math.floor(lo)
        else:
            hi = b = math.ceil(hi)
    step = math.ceil((b - a + 1) / labels)
    ax.set_xscale("log")
    ax.set_xlim(10.0**lo, 10.0**hi)
    ax.xaxis.set_major_locator(FixedLocator([10.0**k for k in range(a, b + 1, step)]))
    ax.xaxis.set_major_formatter(LogFormatterSciNotation())
    ax.xaxis.set_minor_locator(LogLocator(subs=np.arange(2, 10), numticks=100))
    ax.xaxis.set_minor_formatter(NullFormatter())


def plot_estimation_error(table: CampaignTable):
    """Relative estimation error vs relative magnitude, one panel per fault family.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "relative": 1.0, "estimate_error": 0.01}]
    >>> len(plot_estimation_error(CampaignTable(rows)).axes)
    1
    """
    fams = [f for f in dict.fromkeys(table.column("family")) if f is not None]
    fig, axes = _figure(len(fams))
    for ax, name in zip(axes, fams, strict=False):
        pts = [
            (float(r["relative"]), float(r["estimate_error"]))
            for r in table.rows
            if r.get("family") == name and r.get("estimate_error") is not None
        ]
        if pts:
            x, y = np.array(pts).T
            jitter = np.exp(np.random.default_rng(0).uniform(-0.04, 0.04, x.size))
            ax.scatter(x * jitter, y, s=8, alpha=0.5)
            _magnitude_axis(ax, list(x))
        ax.axhline(0.0, color="0.5", lw=1)
        ax.set_title(name, fontsize="medium")
        ax.set_xlabel("magnitude / reference magnitude")
        ax.set_ylabel("(estimate - injected) / injected")
    return fig


def save_figures(
    table: CampaignTable,
    out: str | os.PathLike,
    *,
    dpi: int = 90,
    stats: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Write ``detection_probability.png``, ``delays.png`` and ``estimation_error.png``.

    Returns
    -------
    list of Path

    Examples
    --------
    >>> import tempfile
    >>> rows = [{"index": 0, "family": "f", "relative": 1.0, "magnitude": 1.0,
    ...          "detected": True, "detection_delay": 0.1, "estimate_error": 0.01}]
    >>> [p.name for p in save_figures(CampaignTable(rows), tempfile.mkdtemp(), dpi=40)]
    ['detection_probability.png', 'delays.png', 'estimation_error.png']
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stats = stats if stats is not None else table.statistics()
    paths = []
    for name, fig in (
        ("detection_probability", plot_detection_probability(stats)),
        ("delays", plot_delay_histograms(table)),
        ("estimation_error", plot_estimation_error(table)),
    ):
        p = out / f"{name}.png"
        fig.savefig(p, dpi=dpi)
        paths.append(p)
    return paths
