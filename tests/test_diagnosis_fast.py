"""The fast diagnosis path against the old one kept as ``Diagnoser(reference=True)``.

Every shortcut of the default path must give what the reference gives: the same verdict,
the same consistent candidates, estimates and guaranteed intervals (to 1e-9 relative; they
are in fact the same bits).  The reference is the code the shortcuts replaced, kept
callable, so each comparison here is against a second, independent computation of the
same quantity, never against stored outputs.  Small models only (the SCARA's sample is in
``test_diagnosis_fast_scara.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnosis_models import flexible_shaft, sine_command, tight_motor

from bondgraph import ActuatorFault, ParameterChange, SensorBias, simulate
from bondgraph.diagnosis import Diagnoser, _max_consensus, _sweep_count
from bondgraph.evaluation import evaluate_expressions


def same_diagnosis(fast, ref) -> list[str]:
    """What differs between two diagnoses (an empty list when nothing does)."""
    return fast.differences(ref, rtol=1e-9)


@pytest.fixture(scope="module")
def shaft():
    bg = flexible_shaft()
    arrs = bg.arrs()
    dg = Diagnoser(arrs, method="filter")
    # built on its own (not as_reference): the reference derives its sensitivities too
    return bg, dg, Diagnoser(arrs, method="filter", reference=True)


@pytest.fixture(scope="module")
def motor():
    bg = tight_motor()
    arrs = bg.arrs()
    return bg, Diagnoser(arrs, method="exact"), Diagnoser(arrs, method="exact", reference=True)


def _shaft_run(bg, faults, seed=2):
    return simulate(bg, 3.0, {"U": sine_command(6.0, 6.0, 1.0)}, 1000.0, faults=faults,
                    seed=seed)


def test_the_kept_filter_plan_gives_the_bits_of_evaluate_expressions(shaft):
    bg, dg, _ = shaft
    for faults in ([], [SensorBias("wl", 2.0, at=1.0)]):
        run = _shaft_run(bg, faults)
        for extra in (dg._extra, None):
            t, want, method = evaluate_expressions(dg.arrs, run, method="filter", extra=extra)
            for _ in range(2):  # compiled on the first call, kept for the second
                t2, got, m2 = dg._outputs(run, extra, "filter")
                assert (m2, set(got)) == (method, set(want))
                assert np.array_equal(t2, t)
                assert all(np.array_equal(got[k], want[k]) for k in want)


@pytest.mark.parametrize(
    "fault",
    [
        None,
        # isolated, with a guaranteed interval: the step-time hull runs
        SensorBias("wl", 2.0, at=1.0),
        ParameterChange("Cs", factor=2.0, at=1.0),
        # an input offset: four sub-sample step shapes
        ActuatorFault("U", offset=-1.0, at=1.0),
        SensorBias("wm", 0.05, at=1.5),
    ],
)
def test_fast_path_gives_the_reference_diagnosis_noisy_data(shaft, fault):
    bg, dg, ref = shaft
    run = _shaft_run(bg, [] if fault is None else [fault])
    fast, slow = dg(run), ref(run)
    assert same_diagnosis(fast, slow) == []
    if fault is not None:
        assert fast.status != "healthy"


@pytest.mark.parametrize(
    "faults",
    [
        [SensorBias("i", 1.0, at=3.0)],
        [SensorBias("omega", 0.5, at=3.0)],
        [ActuatorFault("U", gain=0.8, at=3.0)],
        [ParameterChange("Ra", factor=1.25, at=3.0)],
        # no single fault explains two: the pairs
        [ParameterChange("Ra", factor=1.3, at=3.0), SensorBias("omega", 0.5, at=3.0)],
    ],
)
def test_fast_path_gives_the_reference_diagnosis_exact_data(motor, faults):
    bg, dg, ref = motor
    run = simulate(bg, 6.0, {"U": sine_command(12.0, 12.0, 0.5)}, 1000.0, faults=faults)
    fast, slow = dg(run), ref(run)
    assert same_diagnosis(fast, slow) == []
    assert fast.status != "healthy"


def test_evaluate_then_diagnose_evaluates_once(shaft):
    bg, dg, _ = shaft
    run = _shaft_run(bg, [SensorBias("wl", 2.0, at=1.0)])
    ev = dg.evaluate(run)
    d = dg(run, evaluation=ev)
    assert d.evaluation is ev
    assert same_diagnosis(d, dg(run)) == []
    # an evaluation not just made by evaluate() is not taken: the data is evaluated
    assert dg(run, evaluation=ev).evaluation is not ev
    # nor one made for other data
    other = _shaft_run(bg, [])
    ev = dg.evaluate(run)
    assert dg(other, evaluation=ev).status == "healthy"


def test_sweep_count_is_the_sweeps_count():
    # the count of _max_consensus' sweep (the reference) on random intervals with many
    # ties and touching ends, clipped to random physical ranges
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        n = int(rng.integers(1, 25))
        lows = rng.integers(-5, 5, n).astype(float)
        highs = lows + rng.integers(0, 4, n)
        lo_p, hi_p = sorted(rng.integers(-6, 6, 2).astype(float))
        if rng.random() < 0.2:
            lo_p = -math.inf
        _, count, feas = _max_consensus(lows, highs, lo_p, hi_p)
        if feas is None:
            checked += 1
            assert _sweep_count(lows, highs, lo_p, hi_p) == count
            assert _max_consensus(lows, highs, lo_p, hi_p, point=False)[1] == count
    assert checked > 100
    # by hand: [0, 1], [1, 2], [3, 4]: at 1 two intervals meet; [0, 1] and [2, 3] never do
    assert _sweep_count(np.array([0.0, 1, 3]), np.array([1.0, 2, 4]), -9, 9) == 2
    assert _sweep_count(np.array([0.0, 2.0]), np.array([1.0, 3.0]), -9, 9) == 1


def test_trial_interval_is_the_interval_of_a_violation_free_single(shaft):
    # the hull's shortcut on windows before and after a resistance-like change (Cs
    # doubled at 1 s): consistent hypotheses with an interval, and ruled-out ones
    bg, dg, _ = shaft
    seen = {True: 0, False: 0}
    for faults in ([ParameterChange("Cs", factor=2.0, at=1.0)], [SensorBias("wl", 2.0, at=1.0)]):
        ev, out, _, _ = dg._evaluate(_shaft_run(bg, faults))
        tol = {a: 1e-9 * (np.abs(ev.lower[a]) + np.abs(ev.upper[a]) + 1e-300) for a in ev.names}
        for h in dg.hypotheses:
            if h.name in dg._partials or not dg._affine[h.name]:
                continue
            for k0 in (900, 1200, 1500, 2000):
                w = np.zeros(len(ev.t), dtype=bool)
                w[k0:] = True
                c = dg._single(h, ev, out, w, tol, True)
                given = {a: out[key][w] for a, (key, _) in dg._terms[h.name].items()}
                got = dg._trial_interval(h, ev, out, w, tol, given)
                assert got == (None if c.violation > 0.0 else c.interval)
                seen[got is None] += 1
    assert seen[True] and seen[False]


def test_screened_costs_and_boxes_hold_the_exact_ones(shaft):
    # the two pruning shortcuts' premises, trial by trial against the exact computation:
    # the search's screened cost is within its margin of the exact cost (and the margin is
    # far below the costs' differences), the hull's box holds the exact interval
    from bondgraph.diagnosis import _CostOf, _stepped_sensitivity, _TrialScreen, _weights_scale

    bg, dg, _ = shaft
    run = _shaft_run(bg, [SensorBias("wl", 2.0, at=1.0)])
    ev, out, _, (steps, raw) = dg._evaluate(run)
    h = next(x for x in dg.hypotheses if x.name == "wl")
    k0, stop = 950, 1400
    local = slice(k0, stop)
    cost_of = _CostOf({a: ev.residuals[a][local] for a in ev.names},
                      {a: _weights_scale(ev.thresholds[a][local]) for a in ev.names})
    jump = np.asarray(steps[0.0][0]) - np.asarray(steps["data"][0])
    ms = list(range(k0, 1100))
    screen = _TrialScreen(dg, h, out, k0, stop, cost_of, raw, jump)
    cost, margin, cost2, margin2 = screen.costs(steps["data"], ms)
    parts = dg._partials[h.name]
    shifted = 0
    exacts = []
    for i, m in enumerate(ms):
        g = {a: _stepped_sensitivity(keys, out, steps["data"], m, k0, stop)
             for a, keys in parts.items()}
        exact = cost_of(g, None)
        exacts.append(exact)
        assert abs(cost[i] - exact) <= margin[i]
        shift = dg._input_jumps(out, raw, jump, m, k0, stop)
        if shift and np.isfinite(cost2[i]):
            shifted += 1
            assert abs(cost2[i] - cost_of(g, shift)) <= margin2[i]
    assert shifted > 0
    # a rounding margin, far below the trials' differences: it separates them
    assert np.max(margin) < 1e-6 * (max(exacts) - min(exacts))
    # the hull's boxes on its window around the onset
    tol = {a: 1e-9 * (np.abs(ev.lower[a]) + np.abs(ev.upper[a]) + 1e-300) for a in ev.names}
    near = np.zeros(len(ev.t), dtype=bool)
    near[k0:stop] = True
    boxes = dg._hull_boxes(h, ev, out, near, tol, steps["data"], ms, k0, stop, raw, jump)
    inside = 0
    for i, m in enumerate(ms):
        g = {a: _stepped_sensitivity(keys, out, steps["data"], m, k0, stop)
             for a, keys in parts.items()}
        shift = dg._input_jumps(out, raw, jump, m, k0, stop) if m >= 2 else None
        for which, sh in ((0, None), (1, shift)):
            iv = dg._trial_interval(h, ev, out, near, tol, g, sh)
            low, high = boxes[which][0][i], boxes[which][1][i]
            if iv is not None:  # (an empty box: no interval; the converse need not hold)
                inside += 1
                assert low <= iv[0] and iv[1] <= high
    assert inside > 0
