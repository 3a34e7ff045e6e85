"""The estimate figures' running estimates against a second method, Fig. 12's note, and
the detectability map's rest shading against the trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph.estimation import estimate
from robots.figures import (
    _spans,
    _uninformative,
    fig_detectability,
    fig_estimate,
    running_estimate,
)
from robots.scenarios import run_scenario
from robots.system import ScaraSystem


@pytest.fixture(scope="module")
def resistance():
    system = ScaraSystem("paper")
    return system, run_scenario(system, "resistance", decoupled=False)


def test_spans_by_hand():
    t = np.arange(8.0)
    mask = np.array([0, 1, 1, 0, 0, 1, 0, 1], dtype=bool)
    assert _spans(t, mask) == [(1.0, 2.0), (5.0, 5.0), (7.0, 7.0)]
    assert _spans(t, np.zeros(8, dtype=bool)) == []


def test_sliding_estimate_is_the_batch_estimator_on_its_window(resistance):
    """The sliding estimate and its bound at T, from cumulative sums, equal
    bondgraph.estimation.estimate on the window (T - 0.5 s, T] of the same data."""
    system, res = resistance
    run_est = running_estimate(system, res)
    data = {"t": res.run.t, **res.run.signals("measured")}
    dt = 1.0 / system.rate
    for end in (7.5, 9.0, 11.0):
        k = int(np.searchsorted(run_est.t, end))
        t_end = run_est.t[k]
        second = estimate(
            system.arrs, data, "Ra2", start=t_end - run_est.window + dt / 2, end=t_end + dt / 2
        )
        assert run_est.sliding[k] == pytest.approx(second.value, rel=1e-6, abs=1e-9)
        assert run_est.sliding_bound[k] == pytest.approx(second.bound, rel=1e-6)


def test_fig12_shades_where_joint_2_rests_and_says_why(resistance):
    """After 10 s joint 2 never moves again (the transfer to hole 3 ends): a 0.5 s window
    there sees a current near the sensor noise, so the last shaded span runs to the end
    and starts after 10 s; the note gives the reason."""
    system, res = resistance
    run_est = running_estimate(system, res)
    spans = _spans(run_est.t, _uninformative(run_est))
    assert spans and spans[-1][1] == pytest.approx(res.run.t[-1])
    assert 10.0 <= spans[-1][0] < 11.0
    moving = np.abs(system.trajectory.joints(np.linspace(10.0, 12.0, 201)).qdot[:, 1])
    assert np.all(moving < 1e-9)  # the reason the span exists, from the trajectory itself
    fig = fig_estimate(system, res, 12, "Estimated parameter fault magnitude.")
    note = " ".join(t.get_text() for t in fig.texts)
    assert "Joint 2 rests" in note and "sliding window" in note


def test_detectability_map_of_joint_2_shades_its_rest(resistance):
    """The main job's map of joint 2 (here on the resistance run, whose motion is the same
    task): its motor faults' curves, and the last shaded span (joint 2 at rest) from about
    10 s to the end, where the reference trajectory itself says joint 2 does not move."""
    system, res = resistance
    fig = fig_detectability(system, res, 2)
    ax = fig.axes[0]
    assert [line.get_label() for line in ax.get_lines()][:5] == ["Ra2", "La2", "K2", "Jm2", "fm2"]
    x0, x1 = ax.patches[-1].get_x(), ax.patches[-1].get_x() + ax.patches[-1].get_width()
    assert 9.9 <= x0 < 10.5 and x1 == pytest.approx(res.run.t[-1])
    still = system.trajectory.joints(np.linspace(x0 + 0.01, x1, 101)).qdot[:, 1]
    assert np.all(np.abs(still) < 1e-3)


def test_running_estimate_sensitivity_is_the_unit_change_of_the_residuals(resistance):
    """The growing-window estimate from the batch estimator's dr/dRa2 (the set the
    scenario compiled) equals the former computation: the residuals with Ra2 one ohm
    higher minus the scenario's own, the fault entering linearly."""
    system, res = resistance
    run_est = running_estimate(system, res)
    data = {"t": res.run.t, **res.run.signals("measured")}
    nominal = float(res.estimate.nominal)
    unit = system.arrs.evaluate(data, method="filter", params={"Ra2": nominal + 1.0})
    ev = res.evaluation
    m = ev.t >= run_est.start
    gr = gg = 0.0
    for name in res.estimate.arrs:
        g = unit.residuals[name][m] - ev.residuals[name][m]
        gr = gr + np.cumsum(g * ev.residuals[name][m])
        gg = gg + np.cumsum(g * g)
    np.testing.assert_allclose(run_est.value, -gr / gg, rtol=1e-9)


def test_forked_copy_reports_its_status(tmp_path):
    """write_figures' forked copy: its work done and status 0, or a failure seen (the
    caller then draws its figures itself)."""
    import multiprocessing

    from robots.figures import _failed, _forked

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("the platform does not fork")
    done = tmp_path / "done.txt"
    pid = _forked(lambda: done.write_text("drawn"))
    assert pid is not None and not _failed(pid)
    assert done.read_text() == "drawn"
    pid = _forked(lambda: 1 / 0)
    assert pid is not None and _failed(pid)
