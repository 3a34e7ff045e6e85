"""Elements, the graph and its validation: every ModelError path names what is at fault."""

from __future__ import annotations

import pytest
import sympy as sp

from bondgraph import (
    GY,
    TF,
    BondGraph,
    C,
    De,
    Df,
    I,
    ModelError,
    MSe,
    One,
    R,
    Se,
    Uncertain,
    Zero,
    flow,
)


def test_elements_are_values_with_equality_and_repr():
    assert R("Ra", 8.13) == R("Ra", 8.13)
    assert R("Ra", 8.13) != R("Ra", 8.2)
    assert hash(I("La", Uncertain(0.085, 0.005))) == hash(I("La", Uncertain(0.085, 0.005)))
    assert repr(R("Ra", 8.13)) == "R('Ra', 8.13)"
    assert repr(Uncertain(8.13, 0.5)) == "Uncertain(8.13, 0.5)"
    with pytest.raises(AttributeError):
        R("Ra", 1.0).value = 2.0  # frozen


def test_uncertain_forms():
    u = Uncertain(0.4, rel=0.1)
    assert u.interval == pytest.approx((0.36, 0.44))
    assert u.symmetric
    a = Uncertain(0.4, lower=0.38, upper=0.5)
    assert not a.symmetric
    assert a.delta_low == pytest.approx(-0.05) and a.delta_high == pytest.approx(0.25)
    for bad in (dict(), dict(bound=0.1, rel=0.1), dict(lower=0.5, upper=0.6)):
        with pytest.raises(ModelError):
            Uncertain(0.4, **bad)
    with pytest.raises(ModelError, match="non-zero"):
        Uncertain(0.0, 0.1)


def test_parameter_symbols_are_named_after_elements():
    assert R("Ra", 8.13).parameters == {sp.Symbol("Ra"): 8.13}
    law = R("fc", effort_law=sp.Symbol("Fc") * sp.sign(flow), params={"Fc": 0.3})
    assert law.parameters == {sp.Symbol("Fc"): 0.3}
    with pytest.raises(ModelError, match="declare them in params"):
        R("fc", effort_law=sp.Symbol("Fc") * sp.sign(flow))


def test_bad_names_and_values():
    with pytest.raises(ModelError, match="must start with a letter"):
        R("1x", 1.0)
    with pytest.raises(ModelError, match="reserved"):
        R("t", 1.0)
    with pytest.raises(ModelError, match="parameter of 'Ra'"):
        R("Ra", "eight")
    with pytest.raises(ModelError, match="finite"):
        R("Ra", float("nan"))


def _graph(*elements):
    bg = BondGraph("g")
    for el in elements:
        bg.add(el)
    return bg


def test_unknown_and_duplicate_names():
    bg = _graph(Se("V", 1.0), One("j"))
    with pytest.raises(ModelError, match="unknown element 'nope'"):
        bg.connect("V", "nope")
    with pytest.raises(ModelError, match="duplicate element name 'V'"):
        bg.add(Se("V", 2.0))
    with pytest.raises(ModelError, match="unknown element 'x'"):
        bg["x"]


def test_bond_to_itself():
    bg = _graph(One("j"))
    with pytest.raises(ModelError, match="bond from 'j' to itself"):
        bg.connect("j", "j")


def test_open_port_names_element():
    bg = _graph(Se("V", 1.0), One("j"), R("R1", 1.0), R("R2", 1.0))
    bg.connect("V", "j")
    bg.connect("j", "R1")
    with pytest.raises(ModelError, match="R 'R2' has an open port"):
        bg.validate()


def test_one_port_with_two_bonds():
    bg = _graph(Se("V", 1.0), One("j"), One("k"), R("R1", 1.0))
    for a, b in [("V", "j"), ("j", "R1"), ("k", "R1"), ("V", "k")]:
        bg.connect(a, b)
    with pytest.raises(ModelError, match="one-port Se 'V' has 2 bonds"):
        bg.validate()


def test_two_port_wrong_bonds():
    bg = _graph(Se("V", 1.0), TF("N", 2.0), One("j"), R("R1", 1.0))
    bg.connect("V", "N")
    bg.connect("j", "N")
    bg.connect("j", "R1")
    with pytest.raises(ModelError, match="TF 'N' needs one bond in"):
        bg.validate()


def test_junction_with_one_bond():
    bg = _graph(Se("V", 1.0), Zero("z"))
    bg.connect("V", "z")
    with pytest.raises(ModelError, match="0-junction 'z' has 1 bond"):
        bg.validate()


def test_sensor_must_sit_on_the_right_junction():
    bg = _graph(Se("V", 1.0), One("j"), R("R1", 1.0), Df("i"))
    for a, b in [("V", "j"), ("j", "R1"), ("R1", "i")]:
        bg.connect(a, b)
    with pytest.raises(ModelError):
        bg.validate()  # R1 has two bonds and i sits on R1
    bg = _graph(Se("V", 1.0), Zero("z"), R("R1", 1.0), Df("i"))
    for a, b in [("V", "z"), ("z", "R1"), ("z", "i")]:
        bg.connect(a, b)
    with pytest.raises(ModelError, match="Df sensor 'i' must sit on a 1-junction"):
        bg.validate()
    bg = _graph(Se("V", 1.0), One("j"), C("C1", 1.0), De("v"), GY("g", 1.0))
    for a, b in [("V", "j"), ("j", "C1"), ("j", "v")]:
        bg.connect(a, b)
    with pytest.raises(ModelError, match="De sensor 'v' must sit on a 0-junction"):
        bg.validate()


def test_composition_renames_parameters_and_signals():
    sub = BondGraph("joint")
    for el in (MSe("U"), One("je"), R("Ra", Uncertain(8.13, 0.5)), Df("i")):
        sub.add(el)
    for a, b in [("U", "je"), ("je", "Ra"), ("je", "i")]:
        sub.connect(a, b)
    big = BondGraph("robot")
    p1 = big.include(sub, suffix="1")
    p2 = big.include(sub, suffix="2")
    assert p1["Ra"].name == "Ra1" and p2["Ra"].name == "Ra2"
    assert p2["Ra"].parameters == {sp.Symbol("Ra2"): Uncertain(8.13, 0.5)}
    assert p1["i"].signal == sp.Function("i1")(sp.Symbol("t", real=True))
    assert len(big.bonds) == 6
    big.validate()
    with pytest.raises(ModelError, match="duplicate element name 'U1'"):
        big.include(sub, suffix="1")
    assert len(big) == 8  # nothing half-added


def test_modulated_elements_rename_their_law():
    import sympy as sp

    from bondgraph import MGY, MTF, signal

    r = sp.Symbol("r")
    m = MTF("crank", modulus_law=r * sp.cos(signal("theta")), params={"r": 0.05})
    assert m == MTF("crank", modulus_law=r * sp.cos(signal("theta")), params={"r": 0.05})
    m2 = m.renamed({"crank": "crank2", "theta": "theta2", "r": "r2"})
    assert m2.name == "crank2" and m2.parameters == {sp.Symbol("r2"): 0.05}
    assert m2.modulus == sp.Symbol("r2") * sp.cos(signal("theta2"))
    g = MGY("g", modulus_law=sp.Symbol("k0") * signal("x"), params={"k0": 2.0})
    assert g.renamed({"g": "g1", "x": "x1", "k0": "k01"}).modulus == sp.Symbol("k01") * signal("x1")
