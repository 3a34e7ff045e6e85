"""The SCARA's faults beyond the paper's two, diagnosed from the data alone.

Each expected verdict follows from the ARRs' structure (docs/scara.md, "The 12 ARRs"):
an encoder bias enters only the kinematic ARR of its joint through the derivative of a
step (and the arm's mass matrix, weakly); a speed-sensor bias enters the kinematic and the
mechanical ARR of its joint; a drive offset enters only the electrical ARR, as a constant
once its transient has passed.
"""

from __future__ import annotations

import numpy as np
import pytest
from estimate_bounds import bias_tolerance

from bondgraph import ActuatorFault, ParameterChange, SensorBias
from robots.system import ScaraSystem


@pytest.fixture(scope="module")
def paper():
    return ScaraSystem("paper")


def _diagnose(system, fault):
    run = system.run([fault], seed=3)
    return system.diagnoser(run)


@pytest.mark.parametrize(
    ("fault", "name"),
    [
        # only ARR6 = dq2/dt - omega2/N2 reads q2's derivative: the step's filtered
        # derivative is its signature, and no other hypothesis makes it
        (SensorBias("q2", 1e-3, at=6.0), "q2"),
        (SensorBias("q2", 1e-4, at=6.0), "q2"),
        # likewise ARR5 = dq1/dt - omega1/N1 alone (80 alarm samples, measured); the
        # controller's jump with the biased encoder stays inside ARR1's band
        (SensorBias("q1", 1e-3, at=3.0), "q1"),
        # omega2 enters ARR6 (-b/N2) and ARR10 (through fm2 and the Coriolis terms)
        (SensorBias("omega2", 0.05, at=6.0), "omega2"),
        # the drive delivers 3 V less than commanded: ARR2 moves by +3 V, nothing else
        (ActuatorFault("U2", offset=-3.0, at=6.0), "U2"),
    ],
)
def test_isolated_with_a_guaranteed_interval(paper, fault, name):
    d = _diagnose(paper, fault)
    assert d.status == "isolated" and d.isolated == [name]
    lo, hi = d.best.bound
    assert lo <= fault.magnitude <= hi
    # 0.5 % (was 2 %): a 1 % regression fails; measured 7e-5 to 2.8e-3 (the 1e-4 rad
    # encoder bias is about 17 counts of the encoder: its quantisation is the worst case)
    assert d.best.estimate == pytest.approx(fault.magnitude, rel=5e-3)
    assert abs(d.onset_estimate - fault.at) <= 0.01
    assert d.first_alarm_time >= fault.at


def test_a_small_current_bias_is_ambiguous_not_wrong(paper):
    # 0.02 A on i2: ARR2 moves by Ra2 * 0.02 = 0.16 V, ARR10 by K2 * 0.02, inside its band;
    # an offset of 0.16 V on U2 explains ARR2 as well: two candidates, i2 the better fit
    d = _diagnose(paper, SensorBias("i2", 0.02, at=6.0))
    assert d.status == "ambiguous"
    names = [c.fault for c in d.consistent]
    assert names[0] == "i2" and "U2" in names
    assert all(c.bound is None for c in d.consistent)
    # the current noise's mean over the window bounds the error (estimate_bounds.py)
    t = np.arange(round(paper.trajectory.duration * paper.rate) + 1) / paper.rate
    tol = bias_tolerance(paper.preset, t, 6.0, 0.02)
    assert tol < 0.01 and d.best.estimate == pytest.approx(0.02, rel=tol)


def test_a_weaker_motor_constant_is_not_misnamed(paper):
    # K1 -25 % at 3 s, joint 1 at rest: it shows when joint 1 moves (onset estimated then);
    # K1 i1 in ARR9 and fm1 omega1 are close to proportional there: ambiguous, K1 first.
    # (-20 % stays inside ARR9's band, max |r|/a 0.95, since the sensor terms take Jm1 at
    # the top of its box: the filtered speed derivative's error counts twice there.)
    d = _diagnose(paper, ParameterChange("K1", factor=0.75, at=3.0))
    names = [c.fault for c in d.consistent]
    assert d.status in ("isolated", "ambiguous") and "K1" in names
    if d.status == "isolated":
        assert d.isolated == ["K1"]
    best = next(c for c in d.consistent if c.fault == "K1")
    assert best.estimate == pytest.approx(-0.25 * 0.043, rel=5e-3)
    assert d.onset_estimate >= 3.0  # dated when visible, never before the fault


def test_a_digital_controller_plant(paper):
    # data the ARRs were not derived for: each joint under a 1 kHz computer (zero-order
    # hold, one sample of delay); the commanded voltage is piecewise constant between the
    # samples. Healthy: no alarm. An encoder bias: still isolated, its interval holding it.
    from bondgraph.controllers import Discrete

    ctrl = {k: Discrete(c, period=1e-3, delay=1) for k, c in paper.controllers().items()}

    def run(faults):
        return paper.simulator.run(
            paper.trajectory.duration, ctrl, paper.rate, faults=faults, seed=0,
            x0=paper.initial_state(), rtol=1e-7, atol=1e-9,
        )

    assert paper.diagnoser(run([])).status == "healthy"
    d = paper.diagnoser(run([SensorBias("q2", 1e-3, at=6.0)]))
    assert d.isolated == ["q2"] and d.best.bound[0] <= 1e-3 <= d.best.bound[1]
