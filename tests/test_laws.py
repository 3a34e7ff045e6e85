"""Laws in both directions: inverses of signed powers and monotone compositions checked
against hand-derived inverses, both laws on one element, and a two-tank model whose
valves are written either way (or both) giving the same simulation and the same residuals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from bondgraph import (
    C,
    De,
    DerivationError,
    Df,
    I,
    ModelError,
    One,
    R,
    Sf,
    Simulator,
    Uncertain,
    Zero,
    effort,
    flow,
)
from bondgraph.elements import diff_real, displacement, momentum, signal, t

POINTS = (-7.3, -1.1, -0.02, 0.02, 1.1, 7.3)
c, k, d, Cd = sp.symbols("c k d Cd")
VALUES = {"c": 2.5, "k": 0.8, "d": 0.3, "Cd": 1e-3}


def _sgn_pow(x: float, p: float) -> float:
    return math.copysign(abs(x) ** p, x)


def _at(expr: sp.Expr, var: sp.Symbol, x: float) -> float:
    subs = {sp.Symbol(n): v for n, v in VALUES.items()}
    value = complex(expr.xreplace({**subs, var: sp.Float(x)}).evalf())
    assert value.imag == 0, f"{expr} is not real at {x}"
    return value.real


# law (as written), and the hand-derived inverse as a function of the value y
R_EFFORT_LAWS = [
    (c * sp.sign(flow) * sp.Abs(flow) ** sp.Rational(3, 2), lambda y: _sgn_pow(y / 2.5, 2 / 3)),
    (c * flow * sp.sqrt(sp.Abs(flow)), lambda y: _sgn_pow(y / 2.5, 2 / 3)),  # c x |x|^(p-1)
    (c * flow * sp.Abs(flow), lambda y: _sgn_pow(y / 2.5, 0.5)),  # quadratic drag
    (sp.sign(flow) * flow**2 / Cd**2, lambda y: 1e-3 * _sgn_pow(y, 0.5)),  # a valve
    (c * flow**3 + d, lambda y: _sgn_pow((y - 0.3) / 2.5, 1 / 3)),
    (c * sp.tanh(k * flow * sp.Abs(flow)), lambda y: _sgn_pow(math.atanh(y / 2.5) / 0.8, 0.5)),
    (c * sp.atan(k * flow**3) + d, lambda y: _sgn_pow(math.tan((y - 0.3) / 2.5) / 0.8, 1 / 3)),
    (
        sp.sinh(c * sp.sign(flow) * sp.Abs(flow) ** 0.7),
        lambda y: _sgn_pow(math.asinh(y) / 2.5, 1 / 0.7),
    ),
]


def _r(**laws) -> R:
    return R("r", **laws, params={n: v for n, v in VALUES.items()})


@pytest.mark.parametrize(("law", "inverse"), R_EFFORT_LAWS)
def test_effort_laws_are_inverted_as_by_hand(law, inverse):
    el = _r(effort_law=law)
    e = sp.Symbol("e")
    g = el.flow_of(e)
    for x in POINTS:
        y = _at(law, flow, x)  # an effort the law can give
        if law.has(sp.tanh) and abs(y) >= 2.5 * (1 - 1e-12):
            continue  # a saturated tanh: no inverse in floats
        assert _at(g, e, y) == pytest.approx(inverse(y), rel=1e-9)
        assert _at(g, e, y) == pytest.approx(x, rel=1e-8)


def test_the_valve_flow_law_of_issue_11_is_inverted():
    """Q = Cd2 sign(dp) sqrt|dp| gives dp = sign(Q) Q^2 / Cd2^2, for either sign of Q."""
    Cd2 = sp.Symbol("Cd2")
    v2 = R("V2", flow_law=Cd2 * sp.sign(effort) * sp.sqrt(sp.Abs(effort)), params={"Cd2": 8e-4})
    q = sp.Symbol("q")
    assert sp.simplify(v2.effort_of(q) - sp.sign(q) * q**2 / Cd2**2) == 0
    for x in POINTS:
        assert _at(v2.effort_of(q).xreplace({Cd2: 8e-4}), q, x) == pytest.approx(
            math.copysign(x**2, x) / 8e-4**2, rel=1e-12
        )


def test_a_half_domain_inverse_from_sympy_is_not_used():
    """sympy inverts sign(Q) Q^2 / Cd^2 as Cd sqrt(dp), NaN for dp < 0; the valve flows back."""
    el = _r(effort_law=sp.sign(flow) * flow**2 / Cd**2)
    assert _at(el.flow_of(sp.Symbol("e")), sp.Symbol("e"), -4.0) == pytest.approx(-2e-3)


def test_storage_laws_are_inverted_as_by_hand():
    spring = C(
        "s", effort_law=c * sp.sign(displacement) * sp.Abs(displacement) ** 3, params={"c": 2.5}
    )
    mass = I("m", flow_law=sp.sinh(momentum / k), params={"k": 0.8})
    e, f = sp.Symbol("e"), sp.Symbol("f")
    for y in POINTS:
        assert _at(spring.displacement_of_effort(e), e, y) == pytest.approx(
            _sgn_pow(y / 2.5, 1 / 3), rel=1e-9
        )
        assert _at(mass.momentum_of_flow(f), f, y) == pytest.approx(0.8 * math.asinh(y), rel=1e-9)


@pytest.mark.parametrize(
    ("law", "why"),
    [(flow**2, "2 solutions"), (c * flow**2 * sp.Abs(flow), ""), (k * flow + c * flow**3, "")],
)
def test_laws_that_are_not_one_to_one_or_have_no_closed_inverse_name_the_element(law, why):
    with pytest.raises(DerivationError, match=rf"R 'r' for its flow: .*{why}.*both effort_law"):
        _r(effort_law=law).flow_of(sp.Symbol("e"))


# --- both laws on one element ------------------------------------------------------------


def test_an_element_carries_both_laws_and_uses_each_directly():
    el = _r(
        effort_law=sp.sign(flow) * flow**2 / Cd**2,
        flow_law=Cd * sp.sign(effort) * sp.sqrt(sp.Abs(effort)),
    )
    x = sp.Symbol("x")
    assert el.effort_of(x) == sp.sign(x) * x**2 / Cd**2
    assert el.flow_of(x) == Cd * sp.sign(x) * sp.sqrt(sp.Abs(x))
    assert "flow_law" in repr(el) and "effort_law" in repr(el)
    assert el.renamed({"r": "r2"}).flow_of(x) == el.flow_of(x)


@pytest.mark.parametrize(
    ("effort_law", "flow_law", "where"),
    [
        # no sign: the effort law is even, the flow law odd; they part for a negative flow
        (flow**2 / Cd**2, Cd * sp.sign(effort) * sp.sqrt(sp.Abs(effort)), "flow = -"),
        # a constant off by two
        (sp.sign(flow) * flow**2 / Cd**2, 2 * Cd * sp.sign(effort) * sp.sqrt(sp.Abs(effort)), ""),
        # linear laws with different resistances
        (c * flow, effort / k, ""),
    ],
)
def test_laws_that_disagree_are_a_model_error_naming_the_element(effort_law, flow_law, where):
    with pytest.raises(ModelError, match=rf"R 'r': effort_law and flow_law disagree: at {where}"):
        _r(effort_law=effort_law, flow_law=flow_law)


def test_diff_real_differentiates_signed_powers_as_by_hand():
    y = signal("y")
    # d/dt (c y |y|) = 2 c |y| y'; d/dt (sign(y) sqrt|y|) = y' / (2 sqrt|y|)
    assert sp.simplify(diff_real(c * y * sp.Abs(y), t) - 2 * c * sp.Abs(y) * y.diff(t)) == 0
    got = diff_real(sp.sign(y) * sp.sqrt(sp.Abs(y)), t)
    assert not got.has(sp.re, sp.im)
    assert sp.simplify(got - y.diff(t) / (2 * sp.sqrt(sp.Abs(y)))) == 0


# --- the two tanks, valves written either way ---------------------------------------------

C1, C2 = 0.01, 0.01  # tank areas (m^2): the effort is the level (m)
CD1, CD2 = 1e-3, 8e-4  # valve coefficients, m^2.5/s
QIN = 1e-3


def two_tanks(way: str, bounds: tuple = (None, None, None)) -> object:
    """Sf -> tank C1 -> valve V1 -> tank C2 -> outlet valve V2; levels and outlet flow sensed
    (exact, or with the error bounds of h1, h2, Q2)."""
    from bondgraph import BondGraph

    cd1, cd2 = sp.symbols("Cd1 Cd2")

    def valve(name, cd, value):
        laws = {
            "flow": {"flow_law": cd * sp.sign(effort) * sp.sqrt(sp.Abs(effort))},
            "effort": {"effort_law": sp.sign(flow) * flow**2 / cd**2},
        }
        given = {**laws["flow"], **laws["effort"]} if way == "both" else laws[way]
        return R(name, **given, params={cd.name: Uncertain(value, rel=0.05)})

    bg = BondGraph(f"two_tanks_{way}")
    elements = [
        Sf("Qin", QIN),
        Zero("t1"),
        C("C1", C1),
        De("h1", bounds[0]),
        One("v1"),
        valve("V1", cd1, CD1),
        Zero("t2"),
        C("C2", C2),
        De("h2", bounds[1]),
        One("out"),
        valve("V2", cd2, CD2),
        Df("Q2", bounds[2]),
    ]
    for el in elements:
        bg.add(el)
    for a, b in [
        ("Qin", "t1"),
        ("t1", "C1"),
        ("t1", "h1"),
        ("t1", "v1"),
        ("v1", "V1"),
        ("v1", "t2"),
        ("t2", "C2"),
        ("t2", "h2"),
        ("t2", "out"),
        ("out", "V2"),
        ("out", "Q2"),
    ]:
        bg.connect(a, b)
    return bg


WAYS = ("flow", "effort", "both")


@pytest.fixture(scope="module")
def runs():
    # tank 2 starts fuller than tank 1: the valve between them flows backwards at first
    x0 = {"q_C1": C1 * 0.2, "q_C2": C2 * 3.0}
    return {w: Simulator(two_tanks(w)).run(1200.0, rate=10.0, x0=x0, noise=False) for w in WAYS}


def test_the_two_tanks_simulate_the_same_whichever_way_the_valves_are_written(runs):
    ref = runs["flow"]
    for w in WAYS[1:]:
        for s in ("h1", "h2", "Q2"):
            assert np.allclose(runs[w].true[s], ref.true[s], rtol=1e-9, atol=1e-12)


def test_the_two_tanks_against_hand_derived_behaviour(runs):
    run = runs["effort"]
    # early on h2 > h1: V1 flows back into tank 1, which rises faster than Qin alone fills it
    dh1 = np.diff(run.true["h1"][:3]) / 0.1
    assert np.all(dh1 > QIN / C1)
    # volume balance: d(C1 h1 + C2 h2)/dt = Qin - Q2 (trapezoids over the sampled outflow)
    volume = C1 * run.true["h1"] + C2 * run.true["h2"]
    out = np.concatenate([[0.0], np.cumsum((run.true["Q2"][1:] + run.true["Q2"][:-1]) / 2 * 0.1)])
    assert np.allclose(volume - volume[0], QIN * run.t - out, rtol=0, atol=2e-7)
    # steady state: Qin = Cd2 sqrt(h2) = Cd1 sqrt(h1 - h2)
    h2 = (QIN / CD2) ** 2
    assert run.true["h2"][-1] == pytest.approx(h2, rel=1e-4)
    assert run.true["h1"][-1] == pytest.approx(h2 + (QIN / CD1) ** 2, rel=1e-4)


def test_the_two_tanks_arrs_agree_whichever_way_the_valves_are_written(runs):
    data = runs["flow"]
    evals = {}
    for w in WAYS:
        arrs = two_tanks(w).arrs()
        assert len(arrs) == 3
        evals[w] = {a.junction: arrs.evaluate(data, method="exact").residuals[a.name] for a in arrs}
    for w in WAYS[1:]:
        assert evals[w].keys() == evals["flow"].keys()
        for j, r in evals["flow"].items():
            assert np.allclose(evals[w][j], r, rtol=0, atol=1e-9)
    # and they hold on the healthy exact data: each residual is 0 up to integration error
    for j, r in evals["flow"].items():
        assert np.max(np.abs(r)) < 1e-6, j


def test_with_bounded_sensors_residuals_and_thresholds_agree_on_noisy_data():
    """The derivative-free filter on noisy levels and outflow: the same r and a either way."""
    bounds = (1e-3, 1e-3, 1e-6)
    x0 = {"q_C1": C1 * 0.2, "q_C2": C2 * 3.0}
    run = Simulator(two_tanks("flow", bounds)).run(300.0, rate=10.0, x0=x0, seed=0)
    out = {}
    for w in WAYS:
        arrs = two_tanks(w, bounds).arrs()
        ev = arrs.evaluate(run, method="filter", tau=0.5)
        out[w] = {a.junction: (ev.residuals[a.name], ev.thresholds[a.name]) for a in arrs}
    for w in WAYS[1:]:
        for j, (r, a) in out["flow"].items():
            assert np.allclose(out[w][j][0], r, rtol=0, atol=1e-9)
            assert np.allclose(out[w][j][1], a, rtol=1e-9, atol=1e-12)
