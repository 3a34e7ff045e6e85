"""overlay_detections on a hand-made curve: which runs lie above it, and the counts."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure

from bondgraph.detectability import overlay_detections
from bondgraph.errors import DataError

# m(t) = 1 on [0, 4), inf (nothing visible) on [4, 8), 3 on [8, 10]; by hand the smallest
# fault visible after an onset tau is m*(tau) = 1 for tau <= 3.9, 3 for 3.9 < tau <= 10.
T = np.round(np.arange(0.0, 10.01, 0.1), 10)
CURVE = np.where(T < 4.0, 1.0, np.where(T < 8.0, np.inf, 3.0))
RUNS = [  # onset, magnitude, detected, above m* (by hand)
    (2.0, 1.5, True, True),
    (2.0, 0.5, False, False),
    (5.0, 2.0, False, False),  # m(5) is inf, but m* = 3 from 8 s on: 2 < 3
    (5.0, 4.0, True, True),  # invisible at its onset, visible from 8 s
    (9.0, 2.0, True, False),  # detected below the curve: a disagreement
    (9.0, -5.0, False, True),  # above (|magnitude| counts) yet missed
]


def test_points_above_and_below_a_known_curve():
    on, mag, det, above = (np.array(c) for c in zip(*RUNS, strict=True))
    o = overlay_detections(T, CURVE, on, mag, det, plot=False)
    assert o.predicted.tolist() == above.astype(bool).tolist()
    assert o.bound.tolist() == [1.0, 1.0, 3.0, 3.0, 3.0, 3.0]
    assert o.counts() == {"above, detected": 2, "above, missed": 1,
                          "below, detected": 1, "below, missed": 2}
    # an onset after the last sample sees nothing
    assert overlay_detections(T, CURVE, [11.0], [1e9], [False], plot=False).bound[0] == np.inf


def test_the_plot_draws_filled_detected_and_open_missed_points():
    on, mag, det, _ = zip(*RUNS, strict=True)
    ax = Figure().subplots()
    o = overlay_detections(T, CURVE, on, mag, det, ax=ax)
    assert o.ax is ax and ax.get_yscale() == "log"
    filled, hollow = ax.collections
    assert len(filled.get_offsets()) == 3 and len(hollow.get_offsets()) == 3
    assert filled.get_facecolors()[0][3] == 1.0 and hollow.get_facecolors().size == 0


def test_mismatched_inputs_are_refused():
    with pytest.raises(DataError, match="onset"):
        overlay_detections(T, CURVE, [1.0, 2.0], [1.0], [True], plot=False)
    with pytest.raises(DataError, match="curve"):
        overlay_detections(T, CURVE[:-1], [1.0], [1.0], [True], plot=False)
