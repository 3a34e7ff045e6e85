"""Evaluation on data (filtered, exact, bad data) and fault estimation."""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph import DataError, DerivationError, ParameterChange, SensorBias, simulate
from bondgraph.estimation import estimate


@pytest.fixture(scope="module")
def noisy():
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint(current_bound=0.005, speed_bound=0.01)
    return bg, bg.arrs()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filtered_residuals_stay_inside_on_healthy_noisy_runs(noisy, seed):
    bg, arrs = noisy
    run = simulate(bg, 8.0, {"U": 24.0}, 1000.0, seed=seed)
    ev = arrs.evaluate(run)  # noisy data: the derivative-free filter by default
    assert ev.method == "filter"
    for name in arrs.names:
        assert ev.max_ratio(name) < 1.0
        assert not ev.alarms[name].any()


def test_raw_differences_amplify_noise_the_filter_does_not(noisy):
    """Erratum 14 (docs/scara.md): differences of noisy samples blow up the residual; the
    filter does not."""
    bg, arrs = noisy
    run = simulate(bg, 4.0, {"U": 24.0}, 1000.0, seed=0)
    d = {k: np.gradient(v, run.t) for k, v in run.measured.items()}
    raw = arrs.evaluate(run, method="exact", derivatives=d)
    filt = arrs.evaluate(run, method="filter")
    late = run.t > 2.0  # steady state: what remains is noise
    for name in arrs.names:
        assert np.std(raw.residuals[name][late]) > 10 * np.std(filt.residuals[name][late])
    # honest differences carry the 2/dt noise gain of the one-sided end differences
    # ((La + Delta_La) zeta_i 2/dt = 0.9 V here, the inductance at its worst over its
    # interval, against (La + Delta_La) zeta_i 2/(e tau) = 0.033 V for the filter):
    # their thresholds lose sensitivity
    diff = arrs.evaluate(run, method="diff")
    gap = np.median(diff.thresholds["ARR1"][late] - filt.thresholds["ARR1"][late])
    assert gap == pytest.approx(
        (0.085 + 0.005) * 0.005 * (2000.0 - 2 / (np.e * 0.01)), rel=0.05
    )


def test_current_bias_detected_within_half_a_second(noisy):
    bg, arrs = noisy
    run = simulate(bg, 8.0, {"U": 24.0}, 1000.0, seed=4, faults=[SensorBias("i", 0.6, at=6.0)])
    ev = arrs.evaluate(run)
    assert not ev.fired(end=6.0)["ARR1"]
    first = ev.first_alarm("ARR1", after=6.0)
    assert first is not None and first - 6.0 < 0.5


def test_exact_method_needs_derivatives():
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint()
    arrs = bg.arrs()
    run = simulate(bg, 1.0, {"U": 24.0}, 100.0)
    data = {"t": run.t, **run.signals()}
    with pytest.raises(DataError, match="needs derivative 1 of 'i'"):
        arrs.evaluate(data, method="exact")
    ev = arrs.evaluate(data, method="exact", derivatives=run.true_derivatives)
    assert np.max(np.abs(ev.residuals["ARR1"])) < 1e-6


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("omega"), "signal 'omega' is missing"),
        (
            lambda d: d.__setitem__("i", np.where(np.arange(d["i"].size) == 7, np.nan, d["i"])),
            "'i'.*sample 7",
        ),
        (lambda d: d.__setitem__("omega", d["omega"][:-3]), "omega"),
        (
            lambda d: d.__setitem__("t", np.concatenate([d["t"][:5], d["t"][4:-1]])),
            "not strictly increasing at sample 5",
        ),
        (
            lambda d: d.__setitem__("t", np.concatenate([d["t"][:50], d["t"][50:] + 0.5])),
            "not uniform at sample 50",
        ),
        (lambda d: d.pop("t"), "no time stamps"),
    ],
)
def test_bad_data_is_flagged(noisy, mutate, message):
    bg, arrs = noisy
    run = simulate(bg, 1.0, {"U": 24.0}, 100.0, seed=0)
    data = {"t": run.t.copy(), **{k: v.copy() for k, v in run.signals().items()}}
    mutate(data)
    with pytest.raises(DataError, match=message):
        arrs.evaluate(data, method="filter")


def test_estimates_of_the_papers_faults(noisy):
    bg, arrs = noisy
    run = simulate(bg, 10.0, {"U": 24.0}, 1000.0, seed=2, faults=[SensorBias("i", 0.6, at=6.0)])
    est = estimate(arrs, run, "i", start=6.2)
    # 0.1 % (was 1 %, which a 1 % regression passes): the noise-limited 4 sigma is 3e-4
    # (4 zeta_i / sqrt(3 N) over N = 3801 samples); measured 2.9e-5
    assert est.value == pytest.approx(0.6, rel=1e-3)
    assert abs(est.value - 0.6) <= est.bound  # the guaranteed bound holds
    assert est.arrs == ("ARR1", "ARR2") and est.kind == "sensor"
    run = simulate(
        bg, 10.0, {"U": 24.0}, 1000.0, seed=2, faults=[ParameterChange("Ra", 2.0, at=6.0)]
    )
    est = estimate(arrs, run, "Ra", start=6.2)
    # 4 sigma of Ra zeta_i / sqrt(3 sum i^2) is 2.6e-4 of the 2 ohm; measured 3.8e-5
    assert est.value == pytest.approx(2.0, rel=1e-3) and est.nominal == 8.13
    assert est.relative == pytest.approx(2.0 / 8.13, rel=1e-3)
    assert "Ra (parameter)" in str(est)


def test_estimation_errors(noisy):
    bg, arrs = noisy
    run = simulate(bg, 2.0, {"U": 24.0}, 100.0, seed=0)
    with pytest.raises(DerivationError, match="no fault candidate 'Rx'"):
        estimate(arrs, run, "Rx", start=1.0)
    with pytest.raises(DataError, match="holds 0 sample"):
        estimate(arrs, run, "Ra", start=5.0)
    zero = simulate(bg, 2.0, {"U": 0.0}, 100.0, seed=0, noise=False)
    with pytest.raises(DataError, match="leaves no trace"):
        estimate(arrs, zero, "Ra", start=1.0, method="exact")
