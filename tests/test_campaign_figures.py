"""The campaign's figures: tick labels that do not overlap, every detection in a histogram.

Overlap is measured on the rendered figure (Agg renderer): the pixel boxes of the tick
labels that are drawn, pairwise.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from bondgraph.campaign import (
    CampaignTable,
    plot_delay_histograms,
    plot_detection_probability,
    plot_estimation_error,
)


def _drawn_tick_labels(ax, renderer):
    """The pixel boxes of the non-empty tick labels inside the axes' view, per axis."""
    out = []
    for axis, lim, coord in ((ax.xaxis, ax.get_xlim(), 0), (ax.yaxis, ax.get_ylim(), 1)):
        lo, hi = sorted(lim)
        boxes = []
        for label in axis.get_ticklabels(which="both"):
            pos = label.get_position()[coord]
            inside = lo * (1 - 1e-9) - 1e-12 <= pos <= hi * (1 + 1e-9) + 1e-12
            if label.get_visible() and label.get_text() and inside:
                boxes.append((label.get_text(), label.get_window_extent(renderer)))
        out.append(boxes)
    return out


def _overlaps(fig) -> list[tuple[str, str]]:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    bad = []
    for ax in fig.axes:
        for boxes in _drawn_tick_labels(ax, renderer):
            for (ta, a), (tb, b) in itertools.combinations(boxes, 2):
                if a.overlaps(b):
                    bad.append((ta, tb))
    return bad


def _rows(family: str, delays) -> list[dict]:
    return [
        {"index": i, "family": family, "detected": True, "detection_delay": float(d)}
        for i, d in enumerate(delays)
    ]


CASES = {
    # one detection: its log axis spanned a factor 1 + 1e-9 and every minor tick got a label
    "one detection": _rows("f", [0.0031786]),
    # less than a decade: minor ticks labelled 2e-2, 3e-2, ... on a log axis
    "within a decade": _rows("f", [0.021, 0.022, 0.03, 0.04, 0.05]),
    "two delays a factor 3 apart": _rows("f", [2e-3, 6e-3]),
    "eleven decades": _rows("f", np.geomspace(1e-9, 1e2, 40)),
    "zero delays": _rows("f", [0.0, 0.0, 0.0]),
    "zero and positive": _rows("f", [0.0, 1e-3, 0.2]),
    "four families": (
        _rows("a", [0.0031786])
        + _rows("b", np.geomspace(1e-6, 3.0, 50))
        + _rows("c", [0.5, 0.51])
        + _rows("d", [1e-4, 2e-3, 3e-2])
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_delay_histogram_tick_labels_do_not_overlap(case):
    fig = plot_delay_histograms(CampaignTable(CASES[case]), bins=30)
    assert _overlaps(fig) == []
    for ax in fig.axes:  # and the axis is labelled: at least two x tick labels drawn
        assert len(_drawn_tick_labels(ax, FigureCanvasAgg(fig).get_renderer())[0]) >= 2


@pytest.mark.parametrize("case", CASES)
def test_every_detection_is_in_a_bin(case):
    rows = CASES[case]
    fig = plot_delay_histograms(CampaignTable(rows))
    for ax in fig.axes:
        family = ax.get_title().split(":")[0]
        counted = sum(p.get_height() for p in ax.patches)
        assert counted == sum(r["family"] == family for r in rows)


def test_the_smallest_delays_are_not_dropped():
    # the bins started at 1e-4 s: 17 of the 400 current-sensor detections of the 1000-run
    # campaign (delays down to 5e-7 s) were in no bin while the title said 400
    rows = _rows("f", [5e-7, 3e-5, 8e-5, 1e-3, 2e-3, 1.8])
    (ax,) = plot_delay_histograms(CampaignTable(rows)).axes
    assert sum(p.get_height() for p in ax.patches) == 6
    assert ax.get_xlim()[0] <= 5e-7


SWEEPS = {
    "one magnitude": [1.0],
    "half and one": [0.5, 1.0],  # labels 7e-1, 8e-1, 9e-1 on a log axis overlapped
    "within ten percent": [0.9, 1.0, 1.1],
    "a usual sweep": [0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0],  # 2e-1, 3e-1, ... overlapped
    "six decades": [0.01, 0.1, 1.0, 10.0, 100.0, 1000.0, 1e4],
}


def _sweep_rows(magnitudes) -> list[dict]:
    return [
        {
            "index": i,
            "family": "f",
            "fault_target": "x",
            "relative": m,
            "magnitude": 2.0 * m,
            "detected": i % 2 == 0,
            "detection_delay": 0.1,
            "estimate_error": 0.01 * (i % 3 - 1),
        }
        for i, m in enumerate(list(magnitudes) * 3)
    ]


@pytest.mark.parametrize("sweep", SWEEPS)
def test_magnitude_axes_tick_labels_do_not_overlap(sweep):
    table = CampaignTable(_sweep_rows(SWEEPS[sweep]))
    for fig in (plot_detection_probability(table.statistics()), plot_estimation_error(table)):
        assert _overlaps(fig) == []
        (ax,) = fig.axes
        lo, hi = ax.get_xlim()
        assert lo < min(SWEEPS[sweep]) and max(SWEEPS[sweep]) < hi  # no point on the edge
