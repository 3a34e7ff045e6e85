"""Sensor biases seen through a numeric rigid body (a derived signal) in the diagnosis.

The compiled sensitivities of a bias hypothesis differentiate the residual's own
expression; an encoder's bias also moves the rigid body's port force, a numeric term.
The diagnoser takes that path numerically (the ARRs evaluated again with the signal
moved).  Checked on a two-joint arm held still with its second joint's axis horizontal:
the arm-side ARR of joint 2 (torque sensor) is ``tau2 - tau_arm_q2(q)``, at rest
``tau_arm_q2 = g2(q)``, so its dr/db for a bias on q2 is ``dg2/dq2``, here from
Pinocchio's gravity at q2 +- h (a second computation, outside the ARRs and the filter).
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from bondgraph.diagnosis import Diagnoser
from robots import from_dh
from robots.describe import EXAMPLE_TABLE, point_link

if os.environ.get("CI") != "true":
    pytest.importorskip("pinocchio")

Q = (0.2, 0.7)  # the pose held


@pytest.fixture(scope="module")
def arm():
    table = json.loads(json.dumps(EXAMPLE_TABLE))
    table["sensors"].update(torque=0.1)
    return from_dh([(0.0, 0.0, 0.0, np.pi / 2), (0.0, 0.0, 0.4, 0.0)],
                   links=[point_link(1, 1.0), point_link(2, 2.0)], motors=table,
                   dynamics="numeric", gravity=9.81)


def _still(arm, n=400, dt=1e-3):
    import pinocchio as pin

    rb = arm.rigid_body
    g = pin.computeGeneralizedGravity(rb.model, rb._data, np.array(Q))
    data = {"t": np.arange(n) * dt}
    for k in (1, 2):
        for name, value in ((f"q{k}", Q[k - 1]), (f"omega{k}", 0.0), (f"tau{k}", g[k - 1]),
                            (f"i{k}", 0.0), (f"U{k}", 0.0)):
            data[name] = np.full(n, value)
    return data


def test_an_encoder_bias_reaches_the_rigid_body_term_numerically(arm):
    import pinocchio as pin

    arrs = arm.arrs()
    dg = Diagnoser(arrs, method="filter")
    assert "q2" in dg._numeric_gains  # q2 feeds the rigid body
    data = _still(arm)
    _ev, out, *_ = dg._evaluate(data)
    target, terms, _parts = dg._numeric_gains["q2"]
    assert target == "q2"
    arm_side = [a.name for a in arrs if "tau2" in a.signals and "tau_arm_q2" in a.signals]
    assert len(arm_side) == 1
    column = out[terms[arm_side[0]][0]]
    rb = arm.rigid_body
    h = 1e-6
    up = pin.computeGeneralizedGravity(rb.model, rb._data, np.array([Q[0], Q[1] + h]))[1]
    down = pin.computeGeneralizedGravity(rb.model, rb._data, np.array([Q[0], Q[1] - h]))[1]
    expected = (up - down) / (2 * h)  # r = tau2 - g2(q2 - b): dr/db = dg2/dq2
    assert abs(expected) > 1.0  # the pose gives the term a slope to see
    steady = column[200:]
    assert np.allclose(steady, expected, rtol=1e-4, atol=0.0)
    # without the numeric path the compiled sensitivity of that ARR to q2 is zero
    assert terms[arm_side[0]][1] is None


def test_no_guaranteed_bound_for_a_bias_through_the_rigid_body(arm):
    arrs = arm.arrs()
    dg = Diagnoser(arrs, method="filter")
    data = _still(arm, n=1200)
    data["q2"][600:] += 2e-3
    d = dg(data)
    assert d.status != "healthy"
    assert all(c.bound is None for c in d.candidates if c.fault == "q2")
