"""SCAP causality and state equations, against derivations written out by hand."""

from __future__ import annotations

import pytest
import sympy as sp
from conftest import PAPER

from bondgraph import (
    GY,
    BondGraph,
    C,
    CausalityError,
    De,
    Df,
    I,
    MSe,
    One,
    R,
    Se,
    Sf,
    Zero,
    flow,
)

S = sp.symbols


def build(name, elements, bonds):
    bg = BondGraph(name)
    for el in elements:
        bg.add(el)
    for a, b in bonds:
        bg.connect(a, b)
    return bg


def test_dc_motor_state_equations_by_hand(dc_motor):
    se = dc_motor.state_equations()
    U, Ra, La, K, Jm, fm, N, Jz, pL, pJ = S("U Ra La K Jm fm N Jz p_La p_Jm")
    # Hand derivation: L di/dt = U - Ra i - K w, (Jm + Jz/N^2) dw/dt = K i - fm w,
    # with i = pL/La and w = pJ/Jm (pJ is the momentum of the motor inertia alone).
    i, w = pL / La, pJ / Jm
    J = Jm + Jz / N**2
    assert se.states == [pL, pJ]
    assert sp.simplify(se.rhs[0] - (U - Ra * i - K * w)) == 0
    assert sp.simplify(se.rhs[1] - Jm * (K * i - fm * w) / J) == 0
    assert sp.simplify(se.outputs["i"] - i) == 0 and sp.simplify(se.outputs["omega"] - w) == 0
    caus = se.causality
    assert caus.storage == {"La": "integral", "Jm": "integral", "Jz": "derivative"}
    assert caus.dependent == ["Jz"]


def test_dc_motor_linear_matrices_and_time_constants(dc_motor):
    A, B, _C, D = dc_motor.state_equations().linear_matrices()
    vals = {sp.Symbol(k): v for k, v in PAPER.items()}
    A = A.subs(vals)
    J = PAPER["Jm"] + PAPER["Jz"] / PAPER["N"] ** 2
    Ra, La, K, fm = PAPER["Ra"], PAPER["La"], PAPER["K"], PAPER["fm"]
    # characteristic polynomial of the motor, by hand: s^2 + (Ra/La + fm/J) s + (Ra fm + K^2)/(La J)
    s = sp.Symbol("s")
    char = sp.Poly(A.charpoly(s).as_expr(), s).all_coeffs()
    assert float(char[1]) == pytest.approx(Ra / La + fm / J, rel=1e-12)
    assert float(char[2]) == pytest.approx((Ra * fm + K**2) / (La * J), rel=1e-12)
    assert sp.Matrix([1, 0]) == B and sp.zeros(2, 1) == D
    eig = sorted(abs(complex(e)) for e in A.eigenvals())
    # electrical tau ~ La/Ra = 10.5 ms, mechanical ~ J/fm = 77.8 ms (weak coupling: K^2 small)
    assert 1 / eig[1] == pytest.approx(La / Ra, rel=0.01)
    assert 1 / eig[0] == pytest.approx(J / fm, rel=0.01)


def test_causality_strokes_are_inspectable(dc_motor):
    caus = dc_motor.causality()
    bonds = {(b.tail, b.head): b.index for b in dc_motor.bonds}
    assert caus.setter(bonds[("U", "je")]) == "U"  # a source imposes its effort
    assert caus.setter(bonds[("je", "La")]) == "je"  # integral I receives its effort
    assert caus.setter(bonds[("jl", "Jz")]) == "Jz"  # dependent inertia imposes effort
    assert caus.setter(bonds[("je", "Ra")]) == "Ra"  # resistance causality
    text = str(caus)
    assert "dependent storages: Jz" in text and "bond 1 U -> je: effort set by U" in text
    diag = dc_motor.causality("derivative")
    assert diag.storage == {"La": "derivative", "Jm": "derivative", "Jz": "derivative"}
    # the dualised current sensor imposes the flow: the junction sets its bond's effort
    assert diag.setter(bonds[("je", "i")]) == "je"


def test_gy_and_tf_sign_conventions(dc_motor):
    """A positive voltage turns the motor forward; the load turns N times slower."""
    bg = dc_motor
    bg.add(Df("omega_load"))
    bg.connect("jl", "omega_load")
    se = bg.state_equations()
    vals = {sp.Symbol(k): v for k, v in PAPER.items()}
    A, B, Cm, _ = se.linear_matrices()
    x_ss = -(A.subs(vals)).inv() * B * 24.0
    y = Cm.subs(vals) * x_ss
    w_ss = PAPER["K"] * 24.0 / (PAPER["Ra"] * PAPER["fm"] + PAPER["K"] ** 2)
    assert float(y[1]) == pytest.approx(w_ss, rel=1e-12)  # K U / (Ra fm + K^2) > 0
    assert float(y[2]) == pytest.approx(w_ss / PAPER["N"], rel=1e-12)
    assert float(y[0]) == pytest.approx(PAPER["fm"] * w_ss / PAPER["K"], rel=1e-12)


def test_reversed_bond_flips_sign_not_physics():
    """R wired R -> junction: power into R is -e f, and the law still dissipates."""
    bg = build("rl", [Se("V", 2.0), One("j"), R("R1", 4.0), I("L1", 1.0), Df("i")],
               [("V", "j"), ("R1", "j"), ("j", "L1"), ("j", "i")])
    se = bg.state_equations()
    V, R1, L1, p = S("V R1 L1 p_L1")
    assert sp.simplify(se.rhs[0] - (V - R1 * p / L1)) == 0


def test_rlc_zero_junction_effort_sensor():
    bg = build(
        "rlc",
        [Se("V", 1.0), One("j"), R("R1", 1.0), I("L1", 1.0), Zero("n"), C("C1", 1.0), De("vc")],
        [("V", "j"), ("j", "R1"), ("j", "L1"), ("j", "n"), ("n", "C1"), ("n", "vc")],
    )
    se = bg.state_equations()
    V, R1, L1, C1, p, q = S("V R1 L1 C1 p_L1 q_C1")
    assert se.states == [p, q]
    assert sp.simplify(se.rhs[0] - (V - R1 * p / L1 - q / C1)) == 0
    assert sp.simplify(se.rhs[1] - p / L1) == 0
    assert se.outputs["vc"] == q / C1


def test_causal_conflict_two_effort_sources_on_a_zero_junction():
    bg = build("bad", [Se("V1", 1.0), Se("V2", 2.0), Zero("n"), R("R1", 1.0)],
               [("V1", "n"), ("V2", "n"), ("n", "R1")])
    with pytest.raises(CausalityError, match=r"0-junction 'n'.*'V1'.*'V2'|0-junction 'n'"):
        bg.state_equations()


def test_causal_conflict_two_flow_sources_on_a_one_junction():
    bg = build("bad", [Sf("Q1", 1.0), Sf("Q2", 2.0), One("j"), R("R1", 1.0)],
               [("Q1", "j"), ("Q2", "j"), ("j", "R1")])
    with pytest.raises(CausalityError, match="1-junction 'j'"):
        bg.causality()


def test_source_against_storage_is_a_dependent_storage():
    """A flow source imposing an inertia's flow puts the inertia in derivative causality."""
    bg = build("forced", [Sf("Q", 1.0), One("j"), I("M", 2.0), R("b", 0.5)],
               [("Q", "j"), ("j", "M"), ("j", "b")])
    caus = bg.causality()
    assert caus.storage == {"M": "derivative"} and caus.dependent == ["M"]
    assert bg.state_equations().states == []


def test_linear_algebraic_loop_is_solved():
    bg = build(
        "loop",
        [MSe("U"), One("a"), R("R1", 1.0), Zero("b"), R("R2", 1.0), One("c"), R("R3", 1.0),
         I("L", 1.0), Df("iL")],
        [("U", "a"), ("a", "R1"), ("a", "b"), ("b", "R2"), ("b", "c"), ("c", "R3"),
         ("c", "L"), ("c", "iL")],
    )
    se = bg.state_equations()
    U, R1, R2, R3, L, p = S("U R1 R2 R3 L p_L")
    # Thevenin by hand: dp/dt = R2/(R1+R2) U - (R1 R2/(R1+R2) + R3) p/L
    hand = R2 / (R1 + R2) * U - (R1 * R2 / (R1 + R2) + R3) * p / L
    assert sp.simplify(se.rhs[0] - hand) == 0
    assert se.causality.loops and "R1" in se.causality.loops[0]


def test_nonlinear_algebraic_loop_names_its_elements():
    a = sp.Symbol("a")
    bg = build(
        "nlloop",
        [MSe("U"), One("a1"), R("R1", effort_law=a * flow**3, params={"a": 1.0}), Zero("b"),
         R("R2", 1.0), One("c"), I("L", 1.0)],
        [("U", "a1"), ("a1", "R1"), ("a1", "b"), ("b", "R2"), ("b", "c"), ("c", "L")],
    )
    with pytest.raises(CausalityError, match=r"nonlinear algebraic loop through .*R1"):
        bg.state_equations()


def test_gy_motor_with_gear_has_the_reflected_inertia_in_its_equation(dc_motor):
    """Jz behind the gear reaches the motor shaft as Jz / N^2."""
    se = dc_motor.state_equations()
    Jm, Jz, N, fm, pJ = S("Jm Jz N fm p_Jm")
    coeff = sp.diff(se.rhs[1], pJ)
    assert sp.simplify(coeff + fm / (Jm + Jz / N**2)) == 0


def test_state_equations_render_latex(dc_motor):
    se = dc_motor.state_equations()
    assert se._repr_latex_().startswith("$\\displaystyle \\begin{aligned}")
    assert "\\dot{p_{La}}" in se.to_latex()
    assert "dp_Jm/dt" in str(se)


def test_gy_without_gear_power_is_conserved():
    bg = build("gy", [MSe("U"), One("e"), GY("K", 2.0), One("m"), R("b", 1.0), I("J", 1.0),
                      R("Rw", 1.0), I("Lw", 1.0)],
               [("U", "e"), ("e", "K"), ("K", "m"), ("m", "b"), ("m", "J"), ("e", "Rw"),
                ("e", "Lw")])
    se = bg.state_equations()
    # power delivered by the GY at port 2 (K i w) equals the power taken at port 1 (K w i):
    U, K, J, Lw, b, Rw, pJ, pL = S("U K J Lw b Rw p_J p_Lw")
    rhs = dict(zip(se.states, se.rhs, strict=True))
    assert sp.simplify(rhs[pL] - (U - Rw * pL / Lw - K * pJ / J)) == 0
    assert sp.simplify(rhs[pJ] - (K * pL / Lw - b * pJ / J)) == 0


def test_state_derivatives_entering_nonlinearly_are_a_derivation_error():
    # dx/dt = sin(dx/dt) + u has no linear solution for dx/dt: a clear error naming the
    # state, not sympy's exception (which lives in sympy.solvers.solveset)
    from bondgraph.elements import t
    from bondgraph.equations import _solve_state_derivatives
    from bondgraph.errors import DerivationError

    x = sp.Function("p_J")(t)
    dx = {x: sp.sin(sp.Derivative(x, t)) + sp.Symbol("u")}
    with pytest.raises(DerivationError, match="p_J enter nonlinearly"):
        _solve_state_derivatives(dx, "g")
