"""The two-link planar arm of examples/planar_arm.py: a second robot from the reusable parts."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from bondgraph import ParameterChange, Simulator
from bondgraph.examples.planar_arm import (
    FAULT_TIME,
    LINKS,
    MOTOR,
    arm_field,
    diagnose,
    planar_arm,
    simulate_move,
)


@pytest.fixture(scope="module")
def model():
    bg = planar_arm()
    return bg, Simulator(bg)


@pytest.fixture(scope="module")
def healthy(model):
    bg, sim = model
    return diagnose(bg, simulate_move(simulator=sim))


@pytest.fixture(scope="module")
def friction(model):
    bg, sim = model
    fault = ParameterChange("fm2", factor=3.0, at=FAULT_TIME)
    run = simulate_move((fault,), simulator=sim)
    return fault, diagnose(bg, run, after=FAULT_TIME)


def test_mass_matrix_is_the_hand_written_two_link_one():
    L = LINKS
    l1, l2, m1, m2, mp = L["l1"], L["l2"], L["m1"], L["m2"], L["m_payload"]
    lc1, lc2 = l1 / 2, l2 / 2
    I1, I2 = m1 * l1**2 / 12, m2 * l2**2 / 12
    a = I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2) + mp * (l1**2 + l2**2)
    b = m2 * l1 * lc2 + mp * l1 * l2
    c = I2 + m2 * lc2**2 + mp * l2**2
    q2 = sp.Symbol("q2")
    hand = sp.Matrix([[a + 2 * b * sp.cos(q2), c + b * sp.cos(q2)], [c + b * sp.cos(q2), c]])
    M = arm_field().mass_matrix
    assert M.free_symbols <= {q2}
    for x in np.linspace(-3.0, 3.0, 13):
        diff = (M - hand).xreplace({q2: x}).evalf()
        assert max(abs(float(v)) for v in diff) < 1e-12


def test_six_arrs_and_the_signature_of_the_friction_fault(model):
    bg, _ = model
    arrs = bg.arrs()
    assert len(arrs) == 6
    sig = arrs.signature
    seen = [a for a, hit in zip(arrs.names, sig.column("fm2"), strict=True) if hit]
    assert len(seen) == 1
    (mech2,) = seen
    assert arrs[mech2].junction == "jl2"
    # the I-field couples joint 1's motion into joint 2's mechanical ARR
    assert {"omega1", "q2", "i2"} <= set(arrs[mech2].signals)


def test_healthy_move_raises_no_alarm(healthy):
    assert not any(healthy.fired.values())
    for name in healthy.evaluation.names:
        assert healthy.evaluation.max_ratio(name) < 1.0


def test_friction_fault_detected_by_the_arrs_of_its_signature(model, friction):
    bg, _ = model
    _fault, d = friction
    sig = bg.arrs().signature
    expected = dict(zip(sig.arrs, map(bool, sig.column("fm2")), strict=True))
    assert d.fired == expected
    assert "fm2" in d.candidates
    assert d.isolated == "fm2"


def test_friction_fault_estimated_within_half_a_percent(friction):
    fault, d = friction
    est = d.estimates["fm2"]
    true_delta = fault.applied_to(float(MOTOR.fm.nominal)) - float(MOTOR.fm.nominal)
    # 0.5 % (was 10 %): a 1 % regression fails; measured 6.6e-4 (the guaranteed bound
    # below is wider, 23 % of the change)
    assert est.value == pytest.approx(true_delta, rel=5e-3)
    assert abs(est.value - true_delta) <= est.bound
