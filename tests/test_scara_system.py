"""The SCARA end to end: its bond graph, ARRs, and the paper's scenarios on both presets."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from estimate_bounds import bias_tolerance, resistance_tolerance

from bondgraph import Df, t
from robots.scara import ARM, Scara, scara_bond_graph
from robots.scenarios import FAULT_TIME, run_scenario
from robots.system import ScaraSystem


@pytest.fixture(scope="module", params=["paper", "catalog"])
def outcome(request):
    system = ScaraSystem(request.param)
    healthy = run_scenario(system, "healthy")
    return {
        "system": system,
        "healthy": healthy,
        "current-sensor": run_scenario(
            system, "current-sensor", healthy=healthy.run, decoupled=False
        ),
        "resistance": run_scenario(system, "resistance", healthy=healthy.run, decoupled=False),
    }


def test_mass_matrix_of_the_arm_by_hand():
    """M(q) of the SCARA written out by hand from the link data of robots.scara.ARM."""
    robot = Scara()
    r1, r2 = robot.r1, robot.r2
    m1, m2, mw, mq = ARM["m1"], ARM["m2"], ARM["m_wrist"], ARM["m_quill"]
    It, Iq = ARM["I_tool"], ARM["I_quill"]
    arm = scara_bond_graph(robot, payload_range=None)["arm"]  # the payload: test_payload.py
    for q2 in (0.0, 0.7, -2.1):
        c2 = np.cos(q2)
        # rods about their ends: m L^2 / 3; link 2's centre at r2/2 from the elbow
        m11 = (
            m1 * r1**2 / 3
            + m2 * (r1**2 + r2**2 / 3 + r1 * r2 * c2)
            + (mw + mq) * (r1**2 + r2**2 + 2 * r1 * r2 * c2)
            + It
            + Iq
        )
        m12 = m2 * (r2**2 / 3 + r1 * r2 * c2 / 2) + (mw + mq) * (r2**2 + r1 * r2 * c2) + It + Iq
        m22 = m2 * r2**2 / 3 + (mw + mq) * r2**2 + It + Iq
        hand = np.array(
            [
                [m11, m12, It + Iq, 0],
                [m12, m22, It + Iq, 0],
                [It + Iq, It + Iq, It + Iq, 0],
                [0, 0, 0, mq],
            ]
        )
        got = np.array(arm.mass([0.3, q2, -0.4, 0.1]), dtype=float)
        assert np.allclose(got, hand, rtol=1e-12, atol=1e-15)


def test_twelve_arrs_with_the_coupling():
    bg = scara_bond_graph(preset="catalog")
    assert len(bg.of_type(Df)) == 12
    system = ScaraSystem("catalog")
    arrs = system.arrs
    assert len(arrs) == 12
    kinds = [system.kind_of[a.name] for a in arrs]
    assert kinds.count("electrical") == kinds.count("mechanical") == kinds.count("kinematic") == 4
    f = sp.Function
    for a in arrs:
        k = system.joint_of[a.name]
        if system.kind_of[a.name] == "electrical":  # U - La di/dt - Ra i - K omega, per joint
            Ra, La, K = sp.symbols(f"Ra{k} La{k} K{k}")
            i, w, U = (f(n)(t) for n in (f"i{k}", f"omega{k}", f"U{k}"))
            hand = U - La * sp.diff(i, t) - Ra * i - K * w
            assert sp.simplify(a.residual - hand) == 0 or sp.simplify(a.residual + hand) == 0
        elif system.kind_of[a.name] == "kinematic":  # encoder against tachometer
            assert set(a.signals) == {f"q{k}", f"omega{k}"}
    mech = {system.joint_of[a.name]: a for a in arrs if system.kind_of[a.name] == "mechanical"}
    # joints 1 and 2 feel the configuration (q2) and every rotary joint's speed
    for k in (1, 2):
        assert {"q2", "omega1", "omega2", "omega3", f"i{k}"} <= set(mech[k].signals)
    assert set(mech[4].signals) == {"i4", "omega4"}  # the quill moves alone (and gravity)
    assert sp.Symbol("G4") in mech[4].residual.free_symbols


def test_joint_2_moves_with_current_at_the_fault_time(outcome):
    run = outcome["healthy"].run
    k = int(np.searchsorted(run.t, FAULT_TIME))
    assert abs(run.true["omega2"][k]) > 1e-3
    assert abs(run.true["i2"][k]) > 0.1


def test_healthy_no_residual_leaves_its_threshold(outcome):
    res = outcome["healthy"]
    for r in res.residuals:
        assert r.max_ratio_before_fault < 1.0 and not r.alarm, r
    supply = outcome["system"].preset.supply
    assert max(np.max(np.abs(v)) for v in res.run.inputs.values()) <= supply + 1e-9


def _joint2(res, system):
    by = {(system.joint_of[r.name], system.kind_of[r.name]): r for r in res.residuals}
    others = [r for r in res.residuals if system.joint_of[r.name] != 2]
    return by, others


def test_current_sensor_fault(outcome):
    system, res = outcome["system"], outcome["current-sensor"]
    by, others = _joint2(res, system)
    for kind in ("electrical", "mechanical"):
        r = by[(2, kind)]
        assert r.alarm and FAULT_TIME <= r.first_alarm_time < FAULT_TIME + 0.5, r
    assert not any(r.alarm for r in others)
    assert res.path_deviation < 1e-5  # a sensor fault leaves the motion alone
    # K2 sees both ARRs too, but no single change of K2 fits both: i2 alone is consistent
    assert res.candidates == ["i2"] and res.isolated == ["i2"]
    assert res.diagnosis.status == "isolated"
    # the injected 0.6 A, to the noise-limited accuracy of a mean (estimate_bounds.py)
    tol = bias_tolerance(system.preset, res.run.t, FAULT_TIME, 0.6)
    assert tol < 0.01  # a 1 % regression of the estimate fails
    assert res.estimate.value == pytest.approx(0.6, rel=tol)
    lo, hi = res.diagnosis.best.bound  # a guaranteed interval: it holds the injected 0.6
    assert lo <= 0.6 <= hi and hi - lo < 0.1
    # the onset comes from the data: within the filter's delay of the true 6 s
    assert FAULT_TIME - 0.02 <= res.diagnosis.onset_estimate <= FAULT_TIME + 0.02


def test_resistance_fault(outcome):
    system, res = outcome["system"], outcome["resistance"]
    by, others = _joint2(res, system)
    assert by[(2, "electrical")].alarm
    assert by[(2, "electrical")].first_alarm_time < FAULT_TIME + 0.5
    assert not by[(2, "mechanical")].alarm
    assert not any(r.alarm for r in others)
    assert res.path_deviation > 5e-6  # the tool leaves its healthy path
    # Ra2 + 2 ohm moves ARR2 by -2 i2; a drive gain g on U2 moves it by g U2, and U2 is
    # nearly proportional to i2 (U = Ra i + La di/dt + K omega, the last two small): the
    # two hypotheses cannot be told apart on this task, so the verdict is ambiguous, with
    # Ra2 the better fit
    assert res.diagnosis.status == "ambiguous"
    assert res.candidates[0] == "Ra2" and set(res.candidates) <= {"Ra2", "U2:gain"}
    tol = resistance_tolerance(system.preset, res.run.t, res.run.true["i2"], FAULT_TIME, 2.0)
    assert tol < 0.01  # the injected 2 ohm: a 1 % regression of the estimate fails
    assert res.estimate.value == pytest.approx(2.0, rel=tol)
    assert res.isolated == [] and res.diagnosis.best.bound is None  # not called guaranteed


def test_the_papers_decoupled_arrs_cry_wolf(outcome):
    """Gravity on the quill is missing from the paper's ARR5: it fires on a healthy run."""
    res = outcome["healthy"]
    labels = res.decoupled_names
    ratios = {labels[n]: res.decoupled.max_ratio(n) for n in labels}
    assert ratios["mech 4"] > 1.0
    assert max(r.max_ratio_before_fault for r in res.residuals) < 1.0
