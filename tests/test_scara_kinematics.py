"""SCARA and DH kinematics against values computed independently in this file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.dh import DHChain, DHError, DHJoint, KinematicsError, prismatic, revolute
from robots.scara import BOUNDARY_TOL, Scara, Singular, Unreachable

R1, R2, D1 = 0.4, 0.3, 0.5
ROBOT = Scara(r1=R1, r2=R2, d1=D1, d4_min=0.0, d4_max=0.3)


def fk_by_hand(q: np.ndarray, r1: float = R1, r2: float = R2, d1: float = D1) -> np.ndarray:
    """0M4 written out by trigonometry (errata 1-3, docs/scara.md), not via robots.dh."""
    th1, th2, th3, d4 = q
    yaw = th1 + th2 + th3
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [c, -s, 0.0, r1 * math.cos(th1) + r2 * math.cos(th1 + th2)],
            [s, c, 0.0, r1 * math.sin(th1) + r2 * math.sin(th1 + th2)],
            [0.0, 0.0, 1.0, d1 - d4],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def jacobian_by_hand(q: np.ndarray) -> np.ndarray:
    th1, th2 = q[0], q[1]
    s1, c1, s12, c12 = math.sin(th1), math.cos(th1), math.sin(th1 + th2), math.cos(th1 + th2)
    return np.array(
        [
            [-R1 * s1 - R2 * s12, -R2 * s12, 0.0],
            [R1 * c1 + R2 * c12, R2 * c12, 0.0],
            [0.0, 0.0, -1.0],
        ]
    )


def random_q(rng: np.random.Generator, n: int, branch: int = 1) -> np.ndarray:
    th2 = branch * rng.uniform(0.05, math.pi - 0.05, n)
    return np.column_stack(
        [
            rng.uniform(-math.pi, math.pi, n),
            th2,
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(0.0, 0.3, n),
        ]
    )


def wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(a)))


# --- DH chain -------------------------------------------------------------------------


def test_dh_single_row_matches_the_standard_matrix():
    th, d, a, al = 0.3, 0.2, 0.5, 0.7
    ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
    expected = np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )
    assert np.allclose(DHJoint(d=d, a=a, alpha=al).transform(th), expected, atol=1e-15)
    assert np.allclose(
        DHJoint(theta=th, a=a, alpha=al, kind="prismatic").transform(d), expected, atol=1e-15
    )


def test_dh_offsets_and_sign():
    j = revolute(offset=0.5, sign=-1.0)
    assert np.allclose(j.transform(0.2), DHJoint().transform(0.3))
    p = prismatic(offset=0.1, sign=-1.0)
    assert p.transform(0.4)[2, 3] == pytest.approx(-0.3)
    assert p.offset == 0.1 and j.offset == 0.5


def test_dh_validation_names_the_row():
    with pytest.raises(DHError, match="row 1"):
        DHChain([revolute(a=1.0), (0.0, 0.0, math.inf, 0.0)])
    with pytest.raises(DHError, match=r"'elbow'.*kind"):
        DHJoint(kind="spherical", name="elbow")  # type: ignore[arg-type]
    with pytest.raises(DHError, match="sign"):
        revolute(sign=2.0)
    with pytest.raises(DHError, match="row 0"):
        DHChain(["not a row"])  # type: ignore[list-item]
    with pytest.raises(DHError, match="at least one"):
        DHChain([])
    assert issubclass(DHError, KinematicsError) and issubclass(DHError, ValueError)


def test_dh_is_immutable_and_checks_q():
    chain = DHChain([revolute(a=1.0)])
    with pytest.raises(AttributeError):
        chain.joints = ()  # type: ignore[misc]
    with pytest.raises(AttributeError):
        chain.joints[0].a = 2.0  # type: ignore[misc]
    with pytest.raises(DHError, match="shape"):
        chain.fk([0.0, 1.0])
    with pytest.raises(DHError, match="non-finite"):
        chain.fk([math.nan])


def test_dh_jacobian_matches_finite_differences_for_a_general_arm():
    # A spatial arm with twists and both joint kinds, so every term of the formula matters.
    chain = DHChain(
        [
            revolute(d=0.3, a=0.1, alpha=math.pi / 2),
            revolute(a=0.4, alpha=0.3),
            prismatic(theta=0.2, a=0.05, alpha=-math.pi / 2),
            revolute(d=0.1, a=0.2, sign=-1.0),
        ]
    )
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2, 2, (20, 4)):
        h = 1e-6
        fd = np.column_stack(
            [(chain.fk(q + h * e)[:3, 3] - chain.fk(q - h * e)[:3, 3]) / (2 * h) for e in np.eye(4)]
        )
        assert np.allclose(chain.jacobian(q), fd, atol=1e-8)


# --- SCARA forward kinematics ---------------------------------------------------------


def test_fk_matches_trigonometry_and_is_vectorised():
    rng = np.random.default_rng(2)
    Q = random_q(rng, 500) * np.array([1, rng.choice([-1, 1]), 1, 1])
    T = ROBOT.fk(Q)
    assert T.shape == (500, 4, 4)
    for q, t in zip(Q[:50], T[:50], strict=True):
        assert np.allclose(t, fk_by_hand(q), atol=1e-14)
        assert np.allclose(ROBOT.fk(q), t, atol=0)
    assert ROBOT.fk(Q[0]).shape == (4, 4)
    assert ROBOT.position(Q).shape == (500, 3)


def test_fk_rotation_includes_theta3_errata_2():
    T = ROBOT.fk([0.1, 0.2, 0.3, 0.0])
    assert math.atan2(T[1, 0], T[0, 0]) == pytest.approx(0.6)


def test_scara_validation():
    for kwargs in (
        {"r1": 0.0},
        {"r2": -0.1},
        {"d1": math.nan},
        {"d4_min": 0.3, "d4_max": 0.3},
        {"r1": "long"},
    ):
        with pytest.raises(ValueError, match="Scara"):
            Scara(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(AttributeError):
        ROBOT.r1 = 1.0  # type: ignore[misc]


# --- inverse kinematics ---------------------------------------------------------------


@pytest.mark.parametrize("branch", [1, -1])
def test_fk_ik_round_trip_thousands_of_points(branch):
    rng = np.random.default_rng(3 + branch)
    n = 5000
    rho = np.sqrt(rng.uniform(0.1**2, 0.7**2, n))
    ang = rng.uniform(-math.pi, math.pi, n)
    P = np.column_stack([rho * np.cos(ang), rho * np.sin(ang), rng.uniform(0.2, 0.5, n)])
    phi = rng.uniform(-4, 4, n)
    Q = ROBOT.ik(P, phi=phi, branch=branch)
    assert Q.shape == (n, 4)
    assert np.all(branch * Q[:, 1] >= 0)
    assert np.all((Q[:, 2] > -math.pi) & (Q[:, 2] <= math.pi))
    assert np.all((Q[:, 0] > -math.pi - 1e-15) & (Q[:, 0] <= math.pi))
    P_back = np.array([fk_by_hand(q)[:3, 3] for q in Q])
    assert np.max(np.abs(P_back - P)) < 1e-9
    assert np.max(np.abs(wrap(Q[:, 0] + Q[:, 1] + Q[:, 2] - phi))) < 1e-9


def test_ik_recovers_joints_on_the_right_branch():
    rng = np.random.default_rng(5)
    for branch in (1, -1):
        Q = random_q(rng, 1000, branch)
        P = ROBOT.position(Q)
        Qi = ROBOT.ik(P, phi=Q[:, 0] + Q[:, 1] + Q[:, 2], branch=branch)
        assert np.max(np.abs(wrap(Qi - Q)[:, :3])) < 1e-7
        assert np.max(np.abs(Qi[:, 3] - Q[:, 3])) < 1e-12


def test_ik_scalar_shape_and_bad_arguments():
    q = ROBOT.ik([0.5, 0.1, 0.3])
    assert q.shape == (4,)
    with pytest.raises(ValueError, match="branch"):
        ROBOT.ik([0.5, 0.1, 0.3], branch=0)
    with pytest.raises(ValueError, match="shape"):
        ROBOT.ik([0.5, 0.1])
    with pytest.raises(ValueError, match="phi"):
        ROBOT.ik([[0.5, 0.1, 0.3]] * 2, phi=[0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="not finite"):
        ROBOT.ik([0.5, math.nan, 0.3])


@pytest.mark.parametrize(
    ("p", "match"),
    [
        ([0.05, 0.0, 0.3], r"inside the inner radius \|r1 - r2\| = 0.1 m"),
        ([0.0, 0.0, 0.3], "inside the inner radius"),
        ([0.5, 0.6, 0.3], r"outside the outer radius r1 \+ r2 = 0.7 m"),
        ([0.5, 0.0, 0.55], r"d4 = d1 - pz = -0.05 m is below the stroke .*too high"),
        ([0.5, 0.0, 0.1], r"d4 = d1 - pz = 0.4 m is beyond the stroke .*too low"),
    ],
)
def test_unreachable_cases_say_why(p, match):
    with pytest.raises(Unreachable, match=match):
        ROBOT.ik(p)
    assert not ROBOT.is_reachable(p)


def test_unreachable_in_a_stack_names_the_index():
    P = np.array([[0.5, 0.0, 0.3]] * 4)
    P[2] = [0.9, 0.0, 0.3]
    with pytest.raises(Unreachable, match=r"point 2 .*outside the outer radius"):
        ROBOT.ik(P)
    assert list(ROBOT.is_reachable(P)) == [True, True, False, True]
    assert issubclass(Unreachable, ValueError)


def test_exact_boundary_is_reachable():
    for ang in np.linspace(-math.pi, math.pi, 37):
        for rho, th2 in ((R1 + R2, 0.0), (R1 - R2, math.pi)):
            p = [rho * math.cos(ang), rho * math.sin(ang), D1 - 0.3]
            q = ROBOT.ik(p)
            assert abs(q[1]) == pytest.approx(th2, abs=1e-6)
            assert np.allclose(fk_by_hand(q)[:3, 3], p, atol=1e-9)
    # both stroke ends
    assert ROBOT.ik([0.5, 0.0, D1])[3] == 0.0
    assert ROBOT.ik([0.5, 0.0, D1 - 0.3])[3] == pytest.approx(0.3, abs=1e-15)
    # just beyond the tolerance is not
    eps = 1e-9
    with pytest.raises(Unreachable):
        ROBOT.ik([R1 + R2 + eps, 0.0, 0.3])
    with pytest.raises(Unreachable):
        ROBOT.ik([0.5, 0.0, D1 + eps])
    assert BOUNDARY_TOL == 1e-12


# --- Jacobian and rates ---------------------------------------------------------------


def test_jacobian_against_hand_formula_finite_differences_and_determinant():
    rng = np.random.default_rng(6)
    Q = np.vstack([random_q(rng, 100, 1), random_q(rng, 100, -1)])
    J = ROBOT.jacobian(Q)
    assert J.shape == (200, 3, 3)
    assert ROBOT.jacobian(Q[0]).shape == (3, 3)
    h = 1e-6
    for q, j in zip(Q, J, strict=True):
        assert np.allclose(j, jacobian_by_hand(q), atol=1e-14)
        fd = []
        for k in (0, 1, 3):
            e = np.zeros(4)
            e[k] = h
            fd.append((fk_by_hand(q + e)[:3, 3] - fk_by_hand(q - e)[:3, 3]) / (2 * h))
        assert np.allclose(j, np.column_stack(fd), atol=1e-9)
        assert j[2, 2] == -1.0  # the paper's erratum 4 (docs/scara.md)
        assert np.linalg.det(j) == pytest.approx(-R1 * R2 * math.sin(q[1]), abs=1e-14)


def test_joint_rates_invert_the_jacobian():
    rng = np.random.default_rng(7)
    Q = random_q(rng, 300, 1)
    V = rng.normal(size=(300, 3))
    phidot = rng.normal(size=300)
    W = ROBOT.joint_rates(Q, V, phidot)
    assert W.shape == (300, 4)
    J = ROBOT.jacobian(Q)
    assert np.allclose(np.einsum("nij,nj->ni", J, W[:, [0, 1, 3]]), V, atol=1e-10)
    assert np.allclose(W[:, 0] + W[:, 1] + W[:, 2], phidot, atol=1e-12)
    assert np.allclose(ROBOT.joint_rates(Q[0], V[0], phidot[0]), W[0])


def test_joint_accelerations_against_finite_differences_of_a_joint_motion():
    # q(t) = q0 + w t + a t^2 / 2: the tool acceleration at t = 0 by differences of fk.
    q0, w, a = (
        np.array([0.3, 1.2, -0.4, 0.1]),
        np.array([0.5, -0.7, 0.2, 0.05]),
        np.array([1.0, 2.0, -1.0, 0.3]),
    )
    h = 1e-4

    def p(t):
        return fk_by_hand(q0 + w * t + 0.5 * a * t * t)[:3, 3]

    pdd = (p(h) - 2 * p(0.0) + p(-h)) / h**2
    qdd = ROBOT.joint_accelerations(q0, w, pdd, phiddot=a[0] + a[1] + a[2])
    assert np.allclose(qdd, a, atol=1e-5)


@pytest.mark.parametrize("th2", [0.0, math.pi, 1e-9, -math.pi + 1e-8])
def test_singular(th2):
    q = [0.4, th2, 0.0, 0.1]
    with pytest.raises(Singular, match="singular"):
        ROBOT.joint_rates(q, [0.1, 0.0, 0.0])
    with pytest.raises(Singular):
        ROBOT.joint_accelerations(q, [0.0] * 4, [0.1, 0.0, 0.0])


def test_singular_tolerance_and_index():
    Q = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 1e-3, 0.0, 0.0]])
    ROBOT.joint_rates(Q, np.zeros((2, 3)))  # 1e-3 > default tolerance
    with pytest.raises(Singular, match="sample 1"):
        ROBOT.joint_rates(Q, np.zeros((2, 3)), tol=1e-2)
    assert issubclass(Singular, ValueError)
