"""Decimation for display keeps every pixel column's minimum and maximum (no peak lost).

The reference is computed here by a plain loop over the columns of the samples, not by the
helpers' sorting and ``reduceat``.
"""

from __future__ import annotations

import numpy as np
import pytest

from robots.trajectory_plots import band_decimate, peak_decimate, peak_indices


def _columns(x, columns):
    """The samples of each column, by a loop: column k holds x in [x0 + k w, x0 + (k+1) w)."""
    w = (x[-1] - x[0]) / columns
    out = [[] for _ in range(columns)]
    for i, xi in enumerate(x):
        out[min(int((xi - x[0]) // w), columns - 1)].append(i)
    return out


def _series(seed):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0.0, 12.0, 12001))
    x[0], x[-1] = 0.0, 12.0
    y = np.sin(x) + 0.05 * rng.standard_normal(x.size)
    spikes = np.arange(17, x.size, 1500)  # one-sample peaks, columns apart
    y[spikes] += rng.choice([-3.0, 3.0], spikes.size)
    return x, y, spikes


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("columns", [97, 960])
def test_every_column_keeps_its_min_and_max(seed, columns):
    x, y, spikes = _series(seed)
    xd, yd = peak_decimate(x, y, columns)
    assert len(xd) <= 2 * columns + 2 < len(x)
    assert np.all(np.diff(xd) >= 0)
    assert xd[0] == x[0] and xd[-1] == x[-1]
    kept = set(zip(xd.tolist(), yd.tolist(), strict=True))
    assert kept <= set(zip(x.tolist(), y.tolist(), strict=True))  # original samples only
    for idx in _columns(x, columns):
        if not idx:
            continue
        seg = y[idx]
        mine = [v for u, v in zip(xd, yd, strict=True) if x[idx[0]] <= u <= x[idx[-1]]]
        assert min(mine) == seg.min() and max(mine) == seg.max()
    assert set(y[spikes]) <= set(yd)  # no peak lost


def test_markers_kept_and_short_or_nan_series_unchanged():
    x, y, _ = _series(3)
    idx = peak_indices(x, y, 100, keep=range(0, len(x), 500))
    assert set(range(0, len(x), 500)) <= set(idx.tolist())
    short = np.arange(50.0)
    assert np.array_equal(peak_decimate(short, short**2, 100)[1], short**2)
    y[10] = np.nan
    assert len(peak_decimate(x, y, 100)[0]) == len(x)


@pytest.mark.parametrize("columns", [50, 960])
def test_band_covers_every_sample(columns):
    x, y, _ = _series(4)
    low, high = y - 0.1 - np.abs(y), y + 0.1
    xd, lo, hi = band_decimate(x, low, high, columns)
    assert len(xd) <= 2 * columns < len(x)
    # each sample's band lies inside the decimated band at its time (a bin's band is
    # constant from its first to its last sample)
    for idx in _columns(x, columns):
        if not idx:
            continue
        inside = (xd >= x[idx[0]]) & (xd <= x[idx[-1]])
        assert lo[inside].min() == low[idx].min() and hi[inside].max() == high[idx].max()


def _path_envelope(x, y, columns):
    """The least and greatest value of the polyline through (x, y) over each of
    ``columns`` equal x-intervals: its vertices inside, and where it crosses the edges
    (a by-hand loop over the columns)."""
    edges = np.linspace(x[0], x[-1], columns + 1)
    at_edges = np.interp(edges, x, y)
    low, high = np.empty(columns), np.empty(columns)
    for k in range(columns):
        inside = y[(x >= edges[k]) & (x <= edges[k + 1])]
        values = np.r_[inside, at_edges[k], at_edges[k + 1]]
        low[k], high[k] = values.min(), values.max()
    return low, high


def _drawn_envelope(x, y, width_px=400, height_px=200, dpi=100):
    """The topmost and bottommost inked row of each pixel column of the line drawn over the
    whole axes (Agg, no antialiasing, no path simplification): what the eye sees of the
    series."""
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with rc_context({"path.simplify": False}):
        fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        ax.plot(x, y, color="k", lw=1.0, antialiased=False, solid_joinstyle="round")
        ax.set_xlim(x[0], x[-1])
        ax.set_ylim(y.min() - 0.1, y.max() + 0.1)
        canvas.draw()
    ink = np.asarray(canvas.buffer_rgba())[..., 0] < 128
    rows = np.arange(ink.shape[0])[:, None]
    top = np.where(ink, rows, ink.shape[0]).min(axis=0)
    bottom = np.where(ink, rows, -1).max(axis=0)
    return top, bottom


@pytest.mark.parametrize("seed", [5, 6])
def test_drawn_envelope_equals_the_raw_one(seed):
    """Decimated with each column's first and last sample too (edges, as the figures draw
    it), the line spans exactly the raw line's range of values over every pixel column
    (it enters and leaves each column through the raw line's own segments), spikes
    included.  Rasterised at 400 pixel columns (no antialiasing), its top and bottom
    pixels are the raw line's in most columns and within one pixel in nearly all: Agg
    covers a steep stroke's pixels by their centres, and the raw line's many short
    segments next to a spike are not the decimated line's one long one."""
    x, y, spikes = _series(seed)
    idx = peak_indices(x, y, 400, edges=True)
    xd, yd = x[idx], y[idx]
    assert len(xd) <= 4 * 400 < len(x) / 7
    assert set(y[spikes]) <= set(yd)
    raw_low, raw_high = _path_envelope(x, y, 400)
    low, high = _path_envelope(xd, yd, 400)
    assert np.array_equal(low, raw_low) and np.array_equal(high, raw_high)
    raw_top, raw_bottom = _drawn_envelope(x, y)
    top, bottom = _drawn_envelope(xd, yd)
    assert top.min() == raw_top.min() and bottom.max() == raw_bottom.max()  # the spikes
    assert np.mean(top == raw_top) > 0.9 and np.mean(bottom == raw_bottom) > 0.9
    assert np.mean(np.abs(top - raw_top) <= 1) > 0.98
    assert np.mean(np.abs(bottom - raw_bottom) <= 1) > 0.98


def test_min_max_alone_misses_the_edges():
    """Without the edges the line can cross a column's edge elsewhere than the raw line:
    its range over some column then differs (why the figures keep the edges)."""
    x, y, _ = _series(5)
    idx = peak_indices(x, y, 400)
    raw = _path_envelope(x, y, 400)
    got = _path_envelope(x[idx], y[idx], 400)
    assert not (np.array_equal(got[0], raw[0]) and np.array_equal(got[1], raw[1]))
