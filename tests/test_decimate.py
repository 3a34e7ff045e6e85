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
