"""Sensor placement: faultdiagnosistoolbox's SensorPlacementIsolability as an oracle, the
SCARA's motor faults, a goal no set reaches, the command line."""

from __future__ import annotations

import json

import pytest
from diagnosis_models import flexible_shaft
from test_isolability import fdt_model, motor_equations, shaft_equations

from bondgraph.cli import main
from bondgraph.errors import ModelError, UnknownNameError
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.isolability import structural_isolability
from bondgraph.placement import Candidate, load_candidates, place_sensors, with_sensors

#: candidate sensors of the motor, named as the variables they measure in the equations
MOTOR = [
    Candidate("uR", "De", bond=("je", "Ra")),
    Candidate("uL", "De", bond=("je", "La")),
    Candidate("tJ", "De", bond=("jm", "Jm")),
    Candidate("tf", "De", bond=("jm", "fm")),
    Candidate("wl", "Df", junction="jl"),
]
SHAFT = [
    Candidate("uR", "De", bond=("je", "Ra")),
    Candidate("uL", "De", bond=("je", "La")),
    Candidate("tJm", "De", bond=("jm", "Jm")),
    Candidate("tfm", "De", bond=("jm", "fm")),
    Candidate("ts", "De", junction="shaft"),
    Candidate("tJl", "De", bond=("jl", "Jl")),
    Candidate("tfl", "De", bond=("jl", "fl")),
]


@pytest.mark.parametrize(
    ("factory", "equations", "candidates"),
    [
        (dc_motor_joint, lambda: motor_equations(False, False), MOTOR),
        (flexible_shaft, lambda: shaft_equations(False), SHAFT),
    ],
    ids=["motor", "shaft"],
)
def test_placement_agrees_with_fdt(factory, equations, candidates):
    """FDT: every minimal set of added (fault-free) sensors that reaches the best
    isolability the locations allow; the same sets here, every candidate costing 1."""
    model = fdt_model(*equations())
    model.PossibleSensorLocations([c.name for c in candidates])
    theirs, _ = model.SensorPlacementIsolability()
    theirs = sorted(sorted(str(x) for x in s) for s in theirs)
    faults = [f[1:] for f in model.f]
    ours = place_sensors(factory(), candidates, faults, minimal="all")
    assert sorted(sorted(s) for s in ours.solutions) == theirs
    for s in ours.solutions:  # the graph with them isolates as the search said
        picked = [c for c in candidates if c.name in s]
        iso = structural_isolability(with_sensors(factory(), picked), faults)
        full = structural_isolability(with_sensors(factory(), candidates), faults)
        assert iso.at_least(full)


def test_cheapest_and_costs():
    costs = {"uR": 1.0, "uL": 1.0, "tJ": 3.0, "tf": 1.0, "wl": 0.5}
    cands = [Candidate(c.name, c.kind, c.junction, c.bond, costs[c.name]) for c in MOTOR]
    # Jm from fm: a torque sensor on either of them tells them apart (by hand: the motor
    # balance holds both; a sensor on fm's bond gives fm's law its own ARR, tf = fm omega,
    # and the balance without fm's equation then still holds Jm)
    p = place_sensors(dc_motor_joint(), cands, faults=["Jm", "fm"])
    assert p.complete and p.cheapest == [("tf",)] and p.cost(("tf",)) == 1.0
    p_all = place_sensors(dc_motor_joint(), cands, faults=["Jm", "fm"], minimal="all")
    assert p_all.solutions == [("tf",), ("tJ",)]
    assert p_all.to_json()["solutions"][1] == {"sensors": ["tJ"], "cost": 3.0}


def test_no_set_can():
    """U and K: the voltage balance is the only equation of U and it holds K's back-emf:
    no sensor on the graph's junctions separates them."""
    p = place_sensors(dc_motor_joint(), MOTOR, faults=["U", "K"])
    assert not p.complete
    assert ("U", "K") in p.unreachable
    assert "no set of the candidates isolates every fault" in str(p)


def test_scara_motor_faults_of_a_joint():
    from robots.scara_kinematics import Scara
    from robots.scara_plant import scara_bond_graph

    bg = scara_bond_graph(Scara(), "paper")
    faults = ["Ra2", "La2", "K2", "Jm2", "fm2"]
    cands = [
        Candidate("uR2", "De", bond=("je2", "Ra2"), cost=1.0),
        Candidate("uL2", "De", bond=("je2", "La2"), cost=1.0),
        Candidate("tK2", "De", bond=("K2", "jm2"), cost=3.0),
        Candidate("tJ2", "De", bond=("jm2", "Jm2"), cost=2.0),
        Candidate("tf2", "De", bond=("jm2", "fm2"), cost=2.0),
        Candidate("tN2", "De", bond=("jm2", "N2"), cost=3.0),
    ]
    p = place_sensors(bg, cands, faults, minimal="all")
    assert p.complete
    # by hand: the voltage balance holds Ra2, La2 and K2's back-emf, so telling each from
    # the others needs the voltages of Ra2 and La2 (uR2 = Ra2 i2, uL2 = La2 di2/dt); the
    # motor balance holds K2's torque, Jm2 and fm2: a torque sensor on Jm2 or fm2 gives
    # that law an ARR of its own, and one more of the three torques (tK2, tJ2, tf2) takes
    # the remaining one out of the balance; the shaft torque tN2 leaves all three in it
    assert p.solutions == [
        ("uR2", "uL2", "tJ2", "tf2"),
        ("uR2", "uL2", "tK2", "tJ2"),
        ("uR2", "uL2", "tK2", "tf2"),
    ]
    assert p.cheapest == [("uR2", "uL2", "tJ2", "tf2")] and p.cost(p.cheapest[0]) == 6.0


def test_candidates_file_and_cli(tmp_path, capsys):
    toml = tmp_path / "c.toml"
    toml.write_text(
        '[[candidates]]\nname = "tf"\ntype = "De"\nbond = ["jm", "fm"]\ncost = 2\n'
        '[[candidates]]\nname = "wl"\ntype = "Df"\njunction = "jl"\ncost = 1\n'
    )
    assert [c.name for c in load_candidates(toml)] == ["tf", "wl"]
    js = tmp_path / "c.json"
    js.write_text(json.dumps([{"name": "tf", "type": "De", "bond": ["jm", "fm"]}]))
    assert load_candidates(js)[0].bond == ("jm", "fm")
    assert main(["sensors", "examples/dc_motor.py:dc_motor_joint", "--candidates", str(toml),
                 "--faults", "Jm", "fm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["complete"] and out["solutions"] == [{"sensors": ["tf"], "cost": 2.0}]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"name": "x", "type": "Dx", "junction": "jl"}]))
    assert main(["sensors", "examples/dc_motor.py:dc_motor_joint", "--candidates",
                 str(bad)]) == 2
    assert "kind must be De or Df" in capsys.readouterr().err


def test_errors():
    with pytest.raises(ModelError, match="give a junction or a bond"):
        Candidate("x", "De")
    with pytest.raises(UnknownNameError, match="unknown junction 'nope'"):
        place_sensors(dc_motor_joint(), [Candidate("x", "Df", junction="nope")])
    with pytest.raises(UnknownNameError, match="does not hold"):
        place_sensors(dc_motor_joint(), [Candidate("x", "De", bond=("jl", "je"))])
    with pytest.raises(UnknownNameError, match="no fault candidate 'X'"):
        place_sensors(dc_motor_joint(), MOTOR, faults=["X"])
