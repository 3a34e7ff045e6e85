"""Uncertain mechanics: a gear ratio, a screw lead and an I-field's mass in the thresholds.

A servo joint (``robots.parts.servo_joint``) with an uncertain torque constant, gear ratio
and screw lead drives a one-coordinate I-field whose mass (a carriage plus an uncertain
payload) is a declared ``Uncertain`` parameter.  The true plant is simulated at every vertex
of the box and at random draws (the simulator integrates the model in integral causality,
independently of the ARR derivation), and the ARRs are evaluated on the exact data:
max |r|/a <= 1 everywhere, = 1 at the worst vertex (the bound is exact), and one parameter
1 % of its bound beyond its worst vertex alarms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from box_models import BoxModel, box_check

from bondgraph import BondGraph, Uncertain, t
from bondgraph.elements import IField
from bondgraph.errors import ModelError
from robots.parts import MotorParams, servo_joint

LEAD = Uncertain(0.025, 0.0005)


def screw_axis() -> BondGraph:
    motor = MotorParams(K=Uncertain(0.043, 0.004), Ra=8.13, La=0.085, Jm=3e-5, fm=4e-4)
    bg = servo_joint(motor, Uncertain(2.0, 0.05), screw_lead=LEAD)
    m = sp.Symbol("mp")
    bg.add(IField("carriage", ("x",), sp.Matrix([[1 + m]]), params={"mp": Uncertain(0.5, 0.5)}))
    bg.connect("jl", "carriage")
    return bg


MODEL = BoxModel("screw_axis", screw_axis, {"U": 6.0 * sp.sin(2 * sp.pi * (1 + 8 * t) * t)},
                 0.3, 1000.0)  # fmt: skip


def test_the_screw_ratio_interval_by_hand():
    s = screw_axis()["S"].value
    assert s.nominal == pytest.approx(2 * math.pi / 0.025)
    assert (s.lower, s.upper) == pytest.approx((2 * math.pi / 0.0255, 2 * math.pi / 0.0245))
    with pytest.raises(ModelError, match="screw lead of 'S'"):
        servo_joint(MotorParams(0.043, 8.13, 0.085, 3e-5, 4e-4), 2.0, screw_lead=0.0)


@pytest.fixture(scope="module")
def sweep():
    corners = MODEL.corners()
    return corners, *box_check(MODEL, corners)


def test_every_uncertain_mechanical_parameter_is_in_the_thresholds():
    (mech,) = [a for a in MODEL.arrs if a.junction == "jl" and "i" in a.signals]
    names = {p for g in mech.groups for p in g.parameters}
    assert names == {"K", "N", "S", "mp"}
    assert MODEL.box.keys() == {"K", "N", "S", "mp"}


def test_no_alarm_at_any_vertex_and_the_worst_vertex_attains_the_bound(sweep):
    """The kinematic ARR's N S group is exact; the mechanical ARR's group (K, N, S, mp:
    ``a N + b / N`` is not monotone in N) is an enclosure, tight here: its worst vertex
    reaches the bound too."""
    corners, ratios, alarms = sweep
    assert len(corners) == 16
    methods = {a.name: a.bound_method for a in MODEL.arrs}
    assert methods == {"ARR1": "exact", "ARR2": "exact", "ARR3": "enclosure"}
    for j, arr in enumerate(MODEL.arrs):
        assert ratios[:, j].max() <= 1.0 + 1e-9, (arr.name, ratios[:, j].max())
        assert ratios[:, j].max() == pytest.approx(1.0, abs=1e-6), arr.name
    assert not alarms.any()


def test_no_alarm_on_random_draws():
    ratios, alarms = box_check(MODEL, MODEL.draws(24, seed=5))
    assert ratios.max() <= 1.0 and not alarms.any()


@pytest.mark.parametrize("name", ["N", "S", "mp"])
def test_one_percent_beyond_the_worst_vertex_alarms(sweep, name):
    corners, ratios, _ = sweep
    holding = [k for k, a in enumerate(MODEL.arrs) if any(name in g.parameters for g in a.groups)]
    u = MODEL.box[name]
    fired = []
    for j in holding:
        worst = dict(corners[int(np.argmax(ratios[:, j]))])
        worst[name] = u.nominal + 1.01 * (worst[name] - u.nominal)
        _, alarms = box_check(MODEL, [worst])
        fired.append(bool(alarms[0, j]))
    assert any(fired), (name, holding)
