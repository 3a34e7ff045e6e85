"""The SCARA arm's rigid-body dynamics against an independent library: Pinocchio.

The bond graph's I-field gets its mass matrix from ``robots.parts.dh_mass_matrix`` (sum of
m Jv^T Jv + Jw^T I Jw, symbolic) and its Coriolis and centrifugal forces from Lagrange's
equations (``IField.lagrange_forces``); gravity enters as the effort sources on the quill's
junction (``G4``, the quill's weight, and ``Gp4``, the payload's).  Pinocchio (``pin`` on
PyPI) computes the same quantities by its own recursive algorithms (CRBA for M(q), RNEA for
C(q, qd) qd and g(q)) from a kinematic tree built here from the same DH numbers and masses.
At 50 random poses, velocities and payloads they must agree to 1e-9.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from robots.scara import ARM, GRAVITY, PAYLOAD, Scara, scara_bond_graph


def _inertia(mass: float, com, izz: float, iyy: float = 0.0) -> pin.Inertia:
    return pin.Inertia(mass, np.asarray(com, dtype=float), np.diag([0.0, iyy, izz]))


def _pinocchio_scara(robot: Scara, payload: float) -> pin.Model:
    """The RRRP chain 0M4 = Rz(q1) Tz(d1) Tx(r1) . Rz(q2) Tx(r2) . Rz(q3) . Tz(-d4).

    A Pinocchio joint frame sits *before* the fixed part of its DH row, so each body is
    placed in its joint's frame: a rod of length L along the DH frame's -x axis ending at
    that frame's origin has its centre at +L/2 along x of the joint frame (before Tx(L)).
    """
    r1, r2, d1 = robot.r1, robot.r2, robot.d1
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "q1")
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([r1, 0, d1])), "q2")
    j3 = model.addJoint(j2, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([r2, 0, 0])), "q3")
    # d4 positive downwards: a prismatic joint along -z
    j4 = model.addJoint(
        j3, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.0, -1.0])), pin.SE3.Identity(), "q4"
    )
    m1, m2 = ARM["m1"], ARM["m2"]
    # link 1: a rod from the base axis to the elbow, at height d1 (inertia m L^2 / 12)
    model.appendBodyToJoint(
        j1, _inertia(m1, (r1 / 2, 0, d1), m1 * r1**2 / 12, m1 * r1**2 / 12), pin.SE3.Identity()
    )
    model.appendBodyToJoint(
        j2, _inertia(m2, (r2 / 2, 0, 0), m2 * r2**2 / 12, m2 * r2**2 / 12), pin.SE3.Identity()
    )
    model.appendBodyToJoint(j2, _inertia(ARM["m_wrist"], (r2, 0, 0), 0.0), pin.SE3.Identity())
    model.appendBodyToJoint(j3, _inertia(0.0, (0, 0, 0), ARM["I_tool"]), pin.SE3.Identity())
    model.appendBodyToJoint(
        j4, _inertia(ARM["m_quill"], (0, 0, 0), ARM["I_quill"]), pin.SE3.Identity()
    )
    model.appendBodyToJoint(j4, _inertia(payload, (0, 0, 0), 0.0), pin.SE3.Identity())
    return model


@pytest.fixture(scope="module")
def bond_graph_arm():
    """M(q), C(q, qd) qd from the I-field, compiled, and the graph's gravity on jl4."""
    bg = scara_bond_graph(preset="catalog")
    arm = bg["arm"]
    mp = sp.Symbol(PAYLOAD)
    q = sp.symbols("q1:5")
    v = sp.symbols("v1:5")
    t = sp.Symbol("t")
    qf = [sp.Function(f"Q{k}")(t) for k in range(1, 5)]
    forces = arm.lagrange_forces([sp.diff(x, t) for x in qf], qf, t)
    back = {sp.diff(x, t, 2): 0 for x in qf}  # qdd = 0 leaves the velocity terms: C(q, qd) qd
    back.update({sp.diff(x, t): vs for x, vs in zip(qf, v, strict=True)})
    cor = [sp.expand(f.subs(back).subs(dict(zip(qf, q, strict=True)))) for f in forces]
    f_M = sp.lambdify([*q, mp], arm.mass_matrix, "numpy")
    f_C = sp.lambdify([*q, *v, mp], cor, "numpy")
    weight = float(bg["G4"].value) + bg["Gp4"].law
    f_g = sp.lambdify([mp], weight, "numpy")
    return f_M, f_C, f_g


def test_the_payload_weight_acts_on_the_quill_only():
    bg = scara_bond_graph(preset="paper")
    assert [b.other("G4") for b in bg.bonds_of("G4")] == ["jl4"]
    assert [b.other("Gp4") for b in bg.bonds_of("Gp4")] == ["jl4"]


def test_mass_coriolis_gravity_agree_with_pinocchio_at_50_poses(bond_graph_arm):
    f_M, f_C, f_g = bond_graph_arm
    robot = Scara()
    rng = np.random.default_rng(11)
    worst = {"M": 0.0, "C": 0.0, "g": 0.0}
    for _ in range(50):
        q = np.array([*rng.uniform(-np.pi, np.pi, 3), rng.uniform(0.0, 0.3)])
        v = rng.uniform(-2.0, 2.0, 4)
        payload = float(rng.uniform(0.0, 1.5))
        model = _pinocchio_scara(robot, payload)
        data = model.createData()
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        g_pin = pin.computeGeneralizedGravity(model, data, q)
        model.gravity.linear = np.zeros(3)
        C_pin = pin.rnea(model, model.createData(), q, v, np.zeros(4))
        M_bg = np.asarray(f_M(*q, payload), dtype=float)
        C_bg = np.asarray(f_C(*q, *v, payload), dtype=float)
        # the graph's sources push +m g on jl4 (work done as d4 grows); Pinocchio's g(q) is
        # the torque that holds the arm against gravity, its opposite
        g_bg = np.array([0.0, 0.0, 0.0, float(f_g(payload))])
        worst["M"] = max(worst["M"], np.abs(M_bg - M_pin).max())
        worst["C"] = max(worst["C"], np.abs(C_bg - C_pin).max())
        worst["g"] = max(worst["g"], np.abs(g_bg + g_pin).max())
    print(f"worst |differences| over 50 poses: {worst}")
    assert worst["M"] < 1e-9, worst
    assert worst["C"] < 1e-9, worst
    assert worst["g"] < 1e-9, worst


def test_the_coriolis_vector_is_not_trivially_zero(bond_graph_arm):
    """The comparison has teeth: at a generic pose the velocity terms are of order 0.1."""
    _, f_C, _ = bond_graph_arm
    C = np.asarray(f_C(0.3, 1.1, -0.4, 0.1, 1.0, -1.5, 0.7, 0.2, 0.5), dtype=float)
    # by hand: joints 1 and 2 couple through h = (m2 r2/2 + (m_wrist + m_quill + mp) r2) r1
    r1, r2 = 0.4, 0.3
    h = (ARM["m2"] * r2 / 2 + (ARM["m_wrist"] + ARM["m_quill"] + 0.5) * r2) * r1
    s2 = np.sin(1.1)
    expected = [-h * s2 * (2 * 1.0 * -1.5 + 1.5**2), h * s2 * 1.0**2, 0.0, 0.0]
    np.testing.assert_allclose(C, expected, atol=1e-12)
