"""The I-field of coupled rigid bodies against a hand-derived two-link planar arm."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from bondgraph import GY, TF, BondGraph, Df, I, ModelError, MSe, One, R, simulate, t
from bondgraph.elements import IField

# two-link planar arm, horizontal (no gravity): M(q2) = [[a + 2 b cos q2, c + b cos q2], [., c]]
# with a = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2), b = m2 l1 lc2, c = I2 + m2 lc2^2
m1, m2, l1, lc1, lc2, I1, I2 = 1.2, 0.8, 0.4, 0.2, 0.15, 0.02, 0.01
A = I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2)
B = m2 * l1 * lc2
Cc = I2 + m2 * lc2**2


def arm_element(name="arm"):
    q2, a, b, c = sp.symbols("q2 a b c")
    M = sp.Matrix([[a + 2 * b * sp.cos(q2), c + b * sp.cos(q2)], [c + b * sp.cos(q2), c]])
    return IField(name, ("q1", "q2"), M, params={"a": A, "b": B, "c": Cc})


def hand_mass(q2):
    return np.array([[A + 2 * B * np.cos(q2), Cc + B * np.cos(q2)], [Cc + B * np.cos(q2), Cc]])


def hand_bias(q2, w1, w2):
    """Coriolis and centrifugal terms C(q, w) w of the two-link arm, by hand."""
    h = -B * np.sin(q2)
    return np.array([h * (2 * w1 * w2 + w2**2), -h * w1**2])


def direct_drive():
    bg = BondGraph("arm2")
    for el in (
        MSe("T1"),
        MSe("T2"),
        One("j1"),
        One("j2"),
        R("b1", 0.05),
        R("b2", 0.05),
        arm_element(),
        Df("w1"),
        Df("w2"),
        Df("th1", integral=True),
        Df("th2", integral=True),
    ):
        bg.add(el)
    for a, b_ in [
        ("T1", "j1"),
        ("T2", "j2"),
        ("j1", "b1"),
        ("j2", "b2"),
        ("j1", "arm"),
        ("j2", "arm"),
        ("j1", "w1"),
        ("j2", "w2"),
        ("j1", "th1"),
        ("j2", "th2"),
    ]:
        bg.connect(a, b_)
    return bg


def test_integral_causality_matches_the_hand_written_lagrangian():
    bg = direct_drive()
    caus = bg.causality()
    assert caus.storage == {"arm": "integral"}
    T1 = lambda tt: 0.3 * np.sin(2 * tt)  # noqa: E731
    T2 = lambda tt: 0.1 * np.cos(3 * tt)  # noqa: E731
    run = simulate(bg, 3.0, {"T1": T1, "T2": T2}, 100.0, x0={"x_j2": 0.5})

    def rhs(tt, x):
        _q1, q2, w1, w2 = x
        tau = np.array([T1(tt), T2(tt)]) - 0.05 * np.array([w1, w2])
        acc = np.linalg.solve(hand_mass(q2), tau - hand_bias(q2, w1, w2))
        return [w1, w2, *acc]

    ref = solve_ivp(rhs, (0, 3.0), [0.0, 0.5, 0.0, 0.0], t_eval=run.t, rtol=1e-10, atol=1e-12)
    assert np.allclose(run.true["th1"], ref.y[0], atol=1e-6)
    assert np.allclose(run.true["th2"], ref.y[1], atol=1e-6)
    assert np.allclose(run.true["w1"], ref.y[2], atol=1e-6)
    assert np.allclose(run.true["w2"], ref.y[3], atol=1e-6)


def test_derivative_causality_gives_lagranges_equations():
    bg = direct_drive()
    arrs = bg.arrs()
    assert len(arrs) == 4  # two balances, two encoder-tachometer relations
    a, b, c = sp.symbols("a b c")
    w1, w2, th2 = (sp.Function(n)(t) for n in ("w1", "w2", "th2"))
    dw1, dw2 = sp.diff(w1, t), sp.diff(w2, t)
    q2dot = sp.diff(th2, t)
    b1, b2 = sp.symbols("b1 b2")
    # Lagrange by hand: tau = M(q) w' + dM/dt w - 1/2 w^T dM/dq w
    e1 = (
        (a + 2 * b * sp.cos(th2)) * dw1
        + (c + b * sp.cos(th2)) * dw2
        - 2 * b * sp.sin(th2) * q2dot * w1
        - b * sp.sin(th2) * q2dot * w2
    )
    e2 = (
        (c + b * sp.cos(th2)) * dw1
        + c * dw2
        - b * sp.sin(th2) * q2dot * w1
        + b * sp.sin(th2) * (w1**2 + w1 * w2)
    )
    hand = {
        "j1": sp.Function("T1")(t) - b1 * w1 - e1,
        "j2": sp.Function("T2")(t) - b2 * w2 - e2,
    }
    balances = [
        arr
        for arr in arrs
        if arr.residual.has(sp.Function("T1")(t)) or arr.residual.has(sp.Function("T2")(t))
    ]
    assert len(balances) == 2
    for arr in balances:
        key = "j1" if arr.residual.has(sp.Function("T1")(t)) else "j2"
        diff = sp.expand(arr.residual - hand[key])
        # the two forms may differ only where th2' stands for w2: equal once they agree
        assert sp.simplify(diff.xreplace({q2dot: w2})) == 0, (key, diff)
    coupled = next(a_ for a_ in balances if a_.residual.has(sp.Function("T1")(t)))
    assert "th2" in coupled.signals and "w2" in coupled.signals  # the coupling is there


def test_healthy_run_satisfies_the_coupled_arrs():
    bg = direct_drive()
    T1 = lambda tt: 0.3 * np.sin(2 * tt)  # noqa: E731
    T2 = lambda tt: 0.1 * np.cos(3 * tt)  # noqa: E731
    run = simulate(bg, 2.0, {"T1": T1, "T2": T2}, 200.0, x0={"x_j2": 0.5})
    ev = bg.arrs().evaluate(run, method="exact")
    for name in ev.names:
        assert np.max(np.abs(ev.residuals[name])) < 1e-6


def test_dependent_arm_behind_gears_reflects_the_inertia():
    """Two DC motors drive the arm through gears N: the arm is a dependent I-field."""
    N, K, Ra, La, Jm, fm = 30.0, 0.043, 8.13, 0.085, 3e-5, 4e-4
    bg = BondGraph("geared")
    bg.add(arm_element())
    for k in (1, 2):
        for el in (
            MSe(f"U{k}"),
            One(f"je{k}"),
            R(f"Ra{k}", Ra),
            I(f"La{k}", La),
            GY(f"K{k}", K),
            One(f"jm{k}"),
            I(f"Jm{k}", Jm),
            R(f"fm{k}", fm),
            TF(f"N{k}", N),
            One(f"jl{k}"),
            Df(f"th{k}", integral=True),
        ):
            bg.add(el)
        for a, b_ in [
            (f"U{k}", f"je{k}"),
            (f"je{k}", f"Ra{k}"),
            (f"je{k}", f"La{k}"),
            (f"je{k}", f"K{k}"),
            (f"K{k}", f"jm{k}"),
            (f"jm{k}", f"Jm{k}"),
            (f"jm{k}", f"fm{k}"),
            (f"jm{k}", f"N{k}"),
            (f"N{k}", f"jl{k}"),
            (f"jl{k}", f"th{k}"),
        ]:
            bg.connect(a, b_)
    bg.connect("jl1", "arm")
    bg.connect("jl2", "arm")
    caus = bg.causality()
    assert caus.storage["arm"] == "derivative" and "arm" in caus.dependent
    U1 = lambda tt: 6.0 * np.sin(tt)  # noqa: E731
    U2 = lambda tt: -4.0  # noqa: E731
    run = simulate(bg, 2.0, {"U1": U1, "U2": U2}, 100.0)

    def rhs(tt, x):
        i1, i2, _q1, q2, w1, w2 = x  # joint-side speeds w = motor speed / N
        U = np.array([U1(tt), U2(tt)])
        i = np.array([i1, i2])
        w = np.array([w1, w2])
        di = (U - Ra * i - K * N * w) / La
        Mtot = hand_mass(q2) + N**2 * Jm * np.eye(2)
        acc = np.linalg.solve(Mtot, N * K * i - N**2 * fm * w - hand_bias(q2, w1, w2))
        return [*di, w1, w2, *acc]

    ref = solve_ivp(rhs, (0, 2.0), [0.0] * 6, t_eval=run.t, rtol=1e-10, atol=1e-12)
    assert np.allclose(run.true["th1"], ref.y[2], atol=1e-6)
    assert np.allclose(run.true["th2"], ref.y[3], atol=1e-6)


def test_ifield_validation():
    q = sp.Symbol("q1")
    with pytest.raises(ModelError, match="symmetric"):
        IField("x", ("q1", "q2"), sp.Matrix([[1, q], [0, 1]]))
    with pytest.raises(ModelError, match="2x2"):
        IField("x", ("q1", "q2"), sp.Matrix([[1]]))
    with pytest.raises(ModelError, match="declare them"):
        IField("x", ("q1",), sp.Matrix([[sp.Symbol("m")]]))
    bg = BondGraph("bad")
    bg.add(arm_element())
    bg.add(One("j1"))
    bg.add(MSe("T"))
    bg.connect("T", "j1")
    bg.connect("j1", "arm")
    with pytest.raises(ModelError, match="needs 2 bond"):
        bg.validate()
