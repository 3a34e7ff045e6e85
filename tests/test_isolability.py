"""Isolability: faultdiagnosistoolbox as an oracle on hand-written equation models, and the
two-tank benchmark's isolability derived by hand."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from box_models import two_tanks
from diagnosis_models import flexible_shaft

from bondgraph.bank import ARRBank
from bondgraph.cli import main
from bondgraph.errors import UnknownNameError
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.isolability import Isolability, isolability, structural_isolability
from bondgraph.placement import Candidate, with_sensors

if os.environ.get("CI") != "true":
    fdt = pytest.importorskip("faultdiagnosistoolbox")
else:
    import faultdiagnosistoolbox as fdt


def _diff(dx: str, x: str) -> list:
    return [dx, x, "diff"]


def motor_equations(position: bool, k_fault: bool) -> tuple[list, list, list, list]:
    """The DC-motor joint written by hand (not from the bond graph).

    Voltage balance U = uR + uL + uK, uR = Ra I, uL = La dI/dt, back-emf uK = K w, motor
    torque T = K I balanced by Jm dw/dt, fm w and the load Jz dwl/dt / N through the gear
    w = N wl; sensors of I, w (and the load position q, dq/dt = wl).  Returns (rels, x, f, z)
    with the faults named as the bond graph's fault candidates.
    """
    kf = ["K"] if k_fault else []
    rels = [
        ["uR", "uL", "uK", "U", "fU"],
        ["uR", "I", "fRa"],
        ["uL", "dI", "fLa"],
        _diff("dI", "I"),
        ["uK", "w", *(["fK"] if k_fault else [])],
        ["T", "I", *(["fK"] if k_fault else [])],
        ["T", "tJ", "tf", "tl"],
        ["tJ", "dw", "fJm"],
        _diff("dw", "w"),
        ["tf", "w", "ffm"],
        ["tl", "dwl", "fJz"],
        _diff("dwl", "wl"),
        ["w", "wl"],
        ["yi", "I", "fi"],
        ["yw", "w", "fomega"],
    ]
    x = ["I", "dI", "w", "dw", "wl", "dwl", "uR", "uL", "uK", "T", "tJ", "tf", "tl"]
    z = ["U", "yi", "yw"]
    if position:
        rels += [["yq", "q", "fq"], _diff("wl", "q")]
        x.append("q")
        z.append("yq")
    f = ["fU", "fRa", "fLa", *(["f" + k for k in kf]), "fJm", "ffm", "fJz", "fi", "fomega"]
    if position:
        f.append("fq")
    return rels, x, f, z


def shaft_equations(k_fault: bool = True) -> tuple[list, list, list, list]:
    """The DC motor with a flexible shaft, by hand: motor, shaft compliance Cs
    (d ts/dt = (wm - wl) / Cs), load inertia Jl and friction fl; sensors i, wm, wl."""
    rels = [
        ["uR", "uL", "uK", "U", "fU"],
        ["uR", "I", "fRa"],
        ["uL", "dI", "fLa"],
        _diff("dI", "I"),
        ["uK", "wm", *(["fK"] if k_fault else [])],
        ["T", "I", *(["fK"] if k_fault else [])],
        ["T", "tJm", "tfm", "ts"],
        ["tJm", "dwm", "fJm"],
        _diff("dwm", "wm"),
        ["tfm", "wm", "ffm"],
        ["dts", "wm", "wl", "fCs"],
        _diff("dts", "ts"),
        ["ts", "tJl", "tfl"],
        ["tJl", "dwl", "fJl"],
        _diff("dwl", "wl"),
        ["tfl", "wl", "ffl"],
        ["yi", "I", "fi"],
        ["ywm", "wm", "fwm"],
        ["ywl", "wl", "fwl"],
    ]
    x = ["I", "dI", "wm", "dwm", "wl", "dwl", "uR", "uL", "uK", "T", "tJm", "tfm", "ts",
         "dts", "tJl", "tfl"]
    f = ["fU", "fRa", "fLa", *(["fK"] if k_fault else []), "fJm", "ffm", "fCs", "fJl", "ffl",
         "fi", "fwm", "fwl"]
    return rels, x, f, ["U", "yi", "ywm", "ywl"]


def fdt_model(rels, x, f, z):
    return fdt.DiagnosisModel({"type": "VarStruc", "rels": rels, "x": x, "f": f, "z": z})


def fdt_isolable(model) -> dict[tuple[str, str], bool]:
    """FDT's structural isolability: (fi, fj) -> fi can be told from fj (im = 0)."""
    im = model.IsolabilityAnalysis()
    names = [n[1:] for n in model.f]
    return {
        (a, b): not bool(im[i, j]) for i, a in enumerate(names) for j, b in enumerate(names)
        if i != j
    }


def motor(position: bool):
    bg = dc_motor_joint()
    if position:
        bg = with_sensors(bg, [Candidate("q", "Df", junction="jl", integral=True)])
    return bg


@pytest.fixture(scope="module")
def banks() -> dict[str, ARRBank]:
    return {
        "motor2": motor(False).arr_bank(),
        "motor3": motor(True).arr_bank(),
        "shaft": flexible_shaft().arr_bank(),
    }


CASES = [
    ("motor2", lambda: motor_equations(False, True)),
    ("motor2", lambda: motor_equations(False, False)),
    ("motor3", lambda: motor_equations(True, True)),
    ("motor3", lambda: motor_equations(True, False)),
    ("shaft", shaft_equations),
]


@pytest.mark.parametrize(("key", "equations"), CASES)
def test_bank_isolability_at_least_fdt(banks, key, equations):
    model = fdt_model(*equations())
    oracle = fdt_isolable(model)
    faults = sorted({a for a, _ in oracle})
    ours = isolability(banks[key], faults=faults)
    structural = structural_isolability(banks[key].structure, faults=faults)
    for (a, b), told in oracle.items():
        if told:
            assert ours.isolable_from(a, b), (key, a, b)
            assert structural.isolable_from(a, b), (key, a, b)
    # and where FDT cannot, the structure of the bond graph cannot either (the same physics)
    for (a, b), told in oracle.items():
        assert structural.isolable_from(a, b) == told, (key, a, b)


@pytest.mark.parametrize("key", ["motor2", "motor3", "shaft"])
def test_bank_holds_fdt_msos(banks, key):
    """As many MSO sets as FDT finds on the hand-written equations, with the same faults.

    (The issue quotes 8 MSO sets for the joint with three sensors; the equations above,
    with the load written apart from the motor, have 11, and so has the bank.)"""
    equations = {"motor2": lambda: motor_equations(False, True),
                 "motor3": lambda: motor_equations(True, True), "shaft": shaft_equations}[key]
    model = fdt_model(*equations())
    names = [n[1:] for n in model.f]
    theirs = sorted(
        sorted({names[j] for e in mso for j in np.flatnonzero(model.F[e])})
        for mso in model.MSO()
    )
    bank = banks[key]
    assert len(bank) == len(theirs)
    ours = sorted(sorted(set(e.faults) & set(names)) for e in bank.realised)
    if not bank.unrealised:
        assert ours == theirs


def test_default_set_isolates_less_than_the_bank_on_the_shaft(banks):
    """The issue: with the default ARRs only Cs is isolable on the flexible shaft."""
    bg = flexible_shaft()
    default = isolability(bg.arrs())
    assert [f for f, v in default.isolable.items() if v] == ["Cs"]
    bank = isolability(banks["shaft"])
    assert bank.at_least(default) and not default.at_least(bank)
    # never told apart: a junction's equations that every ARR through it holds together
    assert {("U", "Ra", "La"), ("Jm", "fm"), ("Jl", "fl")} <= set(bank.classes)


def test_two_tanks_by_hand():
    """Levels p1, p2 only.  The MSO sets, by hand: tank 1 balance {Qp, C1, Cd12, p1, p2},
    tank 2 balance {Cd12, C2, Cd2, p1, p2}, both with the flow between them eliminated
    {Qp, C1, C2, Cd2, p1, p2}, and p2 (p1) recomputed from the valve V12
    {Qp, C1, Cd12, C2, Cd2, p1} ({Qp, C1, Cd12, C2, Cd2, p2})."""
    msos = [
        {"Qp", "C1", "Cd12", "p1", "p2"},
        {"Cd12", "C2", "Cd2", "p1", "p2"},
        {"Qp", "C1", "C2", "Cd2", "p1", "p2"},
        {"Qp", "C1", "Cd12", "C2", "Cd2", "p1"},
        {"Qp", "C1", "Cd12", "C2", "Cd2", "p2"},
    ]
    bg = two_tanks(outlet_sensor=False)
    bank = bg.arr_bank()
    iso = isolability(bank)
    for f in iso.faults:
        for g in iso.faults:
            if f != g:
                by_hand = any(f in m and g not in m for m in msos)
                assert iso.isolable_from(f, g) == by_hand, (f, g)
    assert {f for f, v in iso.isolable.items() if v} == {"Cd12", "p1", "p2"}
    assert sorted(map(sorted, iso.classes)) == [
        ["C1", "Qp"], ["C2", "Cd2"], ["Cd12"], ["p1"], ["p2"]
    ]
    assert sorted(sorted(e.faults) for e in bank) == sorted(sorted(m) for m in msos)


def test_formats(banks):
    iso = isolability(banks["motor2"], faults=["Ra", "K", "i"])
    assert iso.to_latex().startswith(r"\begin{array}{l|ccc|cc}")
    data = iso.to_json()
    assert data["faults"] == ["Ra", "K", "i"]
    # by hand, the four MSO sets: voltage {U Ra La K i omega}, torque {K Jm fm N Jz i omega},
    # both without i {U Ra La K Jm fm N Jz omega} and both without omega (with i): Ra is
    # never without K; i is never without K; K is without Ra (torque) and without i
    assert data["matrix"] == [[False, False, True], [True, False, True], [True, False, False]]
    assert "Ra" in iso.table()
    with pytest.raises(UnknownNameError, match="no fault 'X'"):
        iso.isolable_from("X", "Ra")
    with pytest.raises(UnknownNameError, match="no fault candidate 'X'"):
        isolability(banks["motor2"], faults=["X"])


def test_strongly_isolable_and_classes():
    m = ((False, True, True), (False, False, True), (False, False, False))
    iso = Isolability("m", "arrs", ("a", "b", "c"), {"a": True, "b": True, "c": False}, m)
    assert iso.isolable == {"a": True, "b": True, "c": False}
    assert iso.strongly_isolable == {"a": True, "b": False, "c": False}
    assert iso.n_isolable == 2


def test_cli_isolability(capsys):
    assert main(["isolability", "examples/dc_motor.py:dc_motor_joint", "--bank", "--json",
                 "--faults", "i", "omega"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["source"] == "bank" and data["isolable"] == {"i": True, "omega": True}
    assert main(["isolability", "examples/dc_motor.py:dc_motor_joint", "--faults", "i",
                 "omega"]) == 0
    out = capsys.readouterr().out
    assert "not told apart: {i, omega}" in out
    assert main(["isolability", "examples/dc_motor.py:dc_motor_joint", "--faults", "X"]) == 2
    assert "no fault candidate 'X'" in capsys.readouterr().err
