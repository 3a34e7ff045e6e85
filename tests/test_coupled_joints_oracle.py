"""Two coupled SCARA-like joints against faultdiagnosistoolbox (FDT), written by hand.

The bond graph is :func:`bondgraph.examples.planar_arm.planar_arm`: two servo joints (input
U, Ra, La, the gyrator K, Jm, fm, the gear N; current i, motor speed omega and encoder q
sensors) coupled through the 2-DOF arm's I-field (a 2x2 mass matrix M(q2)).  The same
system is written below as FDT equation models, once as the physics is usually written
(accelerations and the position as their own variables, linked by ``diff``) and once as
the bond graph's equations read it, to check the MSO count, the structural isolability
pair by pair, the bank's isolability and the sensor placement.
"""

from __future__ import annotations

import itertools
import os

import pytest

from bondgraph.bank import find_msos, structural_model
from bondgraph.examples.planar_arm import planar_arm
from bondgraph.isolability import isolability, structural_isolability
from bondgraph.placement import Candidate, place_sensors

if os.environ.get("CI") != "true":
    fdt = pytest.importorskip("faultdiagnosistoolbox")
else:
    import faultdiagnosistoolbox as fdt

__all__: list[str] = []


def coupled_joints(as_bond_graph: bool) -> tuple[list, list, list, list]:
    """The two joints and the arm as an FDT structure, by hand (not from the bond graph).

    Joint k: voltage balance U = uR + uL + uK, uR = Ra I, uL = La dI/dt, uK = K w, T = K I,
    the motor balance T = tJ + tf + tN with tJ = Jm dw/dt, tf = fm w, the gear w = N v,
    tl = N tN, the sensors yi = I, yw = w, yq = q.  The arm: tl1 and tl2 from
    M(q2) [dv1, dv2] + c(q2, v1, v2) (M of the planar arm depends on q2 only).

    With ``as_bond_graph`` the equations are those the diagnostic bond graph writes: the
    arm's port velocities va1, va2 are variables of their own (a 1-junction's common flow
    ties them to v1, v2), an acceleration is the derivative of its velocity (no variable
    of its own), the I-field's equations hold both displacements q1, q2, and the encoder
    gives the position (yq = q) and the velocity (dyq/dt = v) as two measurements.
    Otherwise: dv = d/dt v, v = d/dt q as ``diff`` relations, one encoder equation.
    """
    rels: list[list[str]] = []
    x: list[str] = []
    f: list[str] = []
    z: list[str] = []
    for k in "12":
        def s(*names: str, k: str = k) -> list[str]:
            return [n + k for n in names]

        rels += [
            s("uR", "uL", "uK", "U", "fU"), s("uR", "I", "fRa"), s("uL", "dI", "fLa"),
            [*s("dI", "I"), "diff"], s("uK", "w", "fK"), s("T", "I", "fK"),
            s("T", "tJ", "tf", "tN"), s("tJ", "dw", "fJm"), [*s("dw", "w"), "diff"],
            s("tf", "w", "ffm"), s("w", "v", "fN"), s("tN", "tl", "fN"),
            s("yi", "I", "fi"), s("yw", "w", "fomega"), s("yq", "q", "fq"),
        ]
        x += s("uR", "uL", "uK", "dI", "I", "T", "tJ", "tf", "tN", "dw", "w", "v", "tl", "q")
        f += s("fU", "fRa", "fLa", "fK", "fJm", "ffm", "fN", "fi", "fomega", "fq")
        z += s("U", "yi", "yw", "yq")
        if as_bond_graph:
            rels += [s("yq", "v", "fq"), s("v", "va")]
            x += s("va")
        else:
            rels += [[*s("dv", "v"), "diff"], [*s("v", "q"), "diff"]]
            x += s("dv")
    arm = ["va1", "va2", "q1", "q2"] if as_bond_graph else ["dv1", "dv2", "v1", "v2", "q2"]
    rels += [["tl1", *arm], ["tl2", *arm]]
    return rels, x, f, z


def fdt_model(as_bond_graph: bool):
    rels, x, f, z = coupled_joints(as_bond_graph)
    return fdt.DiagnosisModel({"type": "VarStruc", "rels": rels, "x": x, "f": f, "z": z})


def fdt_isolable(model) -> dict[tuple[str, str], bool]:
    """FDT's structural isolability: (a, b) -> a can be told from b."""
    im = model.IsolabilityAnalysis()
    names = [n[1:] for n in model.f]
    return {
        (a, b): not bool(im[i, j])
        for i, a in enumerate(names) for j, b in enumerate(names) if i != j
    }


@pytest.fixture(scope="module")
def structure():
    return structural_model(planar_arm())


@pytest.fixture(scope="module")
def bank():
    """The whole bank (every MSO set: the limit is raised past the 294 the arm has)."""
    return planar_arm().arr_bank(limit=400)


@pytest.fixture(scope="module")
def oracles() -> dict[bool, dict[tuple[str, str], bool]]:
    return {b: fdt_isolable(fdt_model(b)) for b in (False, True)}


def test_mso_count(structure):
    """As the bond graph writes it, FDT finds as many MSO sets as our structure; the
    physical writing has more (its separate acceleration and position variables admit
    more minimal sets, e.g. an acceleration eliminated between the arm's two equations)."""
    ours = find_msos(dict(enumerate(structure.variables)))
    assert len(fdt_model(True).MSO()) == len(ours)
    assert len(fdt_model(False).MSO()) > len(ours)


@pytest.mark.parametrize("as_bond_graph", [False, True], ids=["physical", "as_bond_graph"])
def test_structural_isolability_equals_fdt(structure, oracles, as_bond_graph):
    oracle = oracles[as_bond_graph]
    faults = sorted({a for a, _ in oracle})
    structural = structural_isolability(structure, faults=faults)
    assert {p: structural.isolable_from(*p) for p in oracle} == oracle
    assert sum(oracle.values()) > 0


def test_bank_isolability_at_least_fdt_but_integral_msos(bank, oracles):
    """The bank's residuals tell apart every pair FDT does, except the pairs whose every
    separating MSO set (holding a, not b) needs an integration."""
    oracle = oracles[False]
    faults = sorted({a for a, _ in oracle})
    ours = isolability(bank, faults=faults)
    sm = bank.structure
    assert not bank.cut and len(bank) == len(find_msos(dict(enumerate(sm.variables))))

    def faults_of(entry) -> set[str]:
        return set().union(*(sm.faults[k] for k in entry.equations))

    support = [(faults_of(e), e.realised) for e in bank]
    only_integral = {
        (a, b) for (a, b), told in oracle.items()
        if told and not any(a in fs and b not in fs and real for fs, real in support)
    }
    missed = {(a, b) for (a, b), told in oracle.items() if told and not ours.isolable_from(a, b)}
    assert missed <= only_integral
    # the rest of those pairs the bank tells apart anyway: the I-field's equations hold q1
    # structurally, M(q2) does not, so q1 drops out of residuals whose MSO holds it
    assert only_integral - missed == {(g, "q1") for g in ("Jm1", "fm1", "Jm2", "fm2", "N1")}
    assert all(e.causality == "integral" for e in bank.unrealised)
    # the pairs as measured: the velocity of joint 2 from its encoder is needed wherever
    # the motor parameters are told from q2, and every such MSO integrates the arm
    assert missed == {("Jm1", "q2"), ("fm1", "q2"), ("Jm2", "q2"), ("fm2", "q2"), ("N2", "q2")}
    # the default bank, cut at the arm (more than 100 sets), isolates as much
    cut = planar_arm().arr_bank()
    assert cut.cut == ("arm",)
    assert isolability(cut, faults=faults).to_json()["matrix"] == ours.to_json()["matrix"]


def test_placement_against_fdt():
    """A few candidates (the voltage of Ra1, the torques of Jm2 and fm2), each costing 1.

    Ours: every minimal set reaching the isolability of all the candidates.  Checked
    against FDT's own isolability of the model with each subset added (AddSensors,
    IsolabilityAnalysis), a brute force over the 7 subsets.  FDT's
    SensorPlacementIsolability answers {uR1, tJ2} and {uR1, tf2} instead: by FDT's own
    isolability analysis these tell 358 ordered pairs and all three 360 (fm2 from K2 and
    from N2 need both torques), so its placement stops short on this model."""
    cands = [
        Candidate("uR1", "De", bond=("je1", "Ra1")),
        Candidate("tJ2", "De", bond=("jm2", "Jm2")),
        Candidate("tf2", "De", bond=("jm2", "fm2")),
    ]
    names = [c.name for c in cands]
    faults = [n[1:] for n in fdt_model(True).f]

    def told(sensors) -> set[tuple[str, str]]:
        model = fdt_model(True)
        model.AddSensors(list(sensors))
        return {p for p, v in fdt_isolable(model).items() if v}

    goal = told(names)
    reach = [
        set(s) for r in range(1, len(names) + 1)
        for s in itertools.combinations(names, r) if told(s) == goal
    ]
    minimal = sorted(sorted(s) for s in reach if not any(o < s for o in reach))
    ours = place_sensors(planar_arm(), cands, faults, minimal="all")
    assert sorted(sorted(s) for s in ours.solutions) == minimal == [["tJ2", "tf2", "uR1"]]
    model = fdt_model(True)
    model.PossibleSensorLocations(names)
    theirs, _ = model.SensorPlacementIsolability()
    assert sorted(sorted(str(v) for v in s) for s in theirs) == [["tJ2", "uR1"], ["tf2", "uR1"]]
