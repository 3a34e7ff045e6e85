"""A simulator that always returns: non-physical values rejected up front, runs that
diverge, blow up or chatter ended by the evaluation budget with the culprit named.

Expected values come from hand derivations: 8.13 - 9 = -0.87 ohm for the SCARA's
resistance fault, the blow-up time of dv/dt = v^3, the sliding velocity of a mass with
Coulomb friction, the DC motor's exponential step response.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER
from scipy.linalg import expm

from bondgraph import C, Df, I, ModelError, One, R, Se, SimulationError, Uncertain, simulate
from bondgraph.controllers import PI
from bondgraph.elements import GY, TF, flow
from bondgraph.faults import ActuatorFault, ParameterChange, SensorBias
from bondgraph.model import BondGraph
from bondgraph.simulate import MIN_EVALUATIONS, Simulator

NAN, INF = float("nan"), float("inf")


def _mass_with_law(name: str, law: sp.Expr, params: dict, force: float) -> BondGraph:
    """A mass m = 1 pushed by a constant force through a resistive law: m dv/dt = F - e(v)."""
    bg = BondGraph(name)
    for el in (
        Se("F", force),
        One("j"),
        I("m", 1.0),
        R("d", effort_law=law, params=params),
        Df("v"),
    ):
        bg.add(el)
    for a, b in [("F", "j"), ("j", "m"), ("j", "d"), ("j", "v")]:
        bg.connect(a, b)
    return bg


def _coulomb(force: float) -> BondGraph:
    """The README's friction law, Fc sign(v) + b v, with Fc = 1 N and b = 0.01 N s/m."""
    Fc, b = sp.symbols("Fc b")
    return _mass_with_law("stick", Fc * sp.sign(flow) + b * flow, {"Fc": 1.0, "b": 0.01}, force)


# --- the hang reproducer of issue 11 -----------------------------------------------------------


@pytest.mark.timeout(10)
def test_scara_negative_resistance_ends_with_an_error_naming_the_fault():
    from robots.system import ScaraSystem

    fault = ParameterChange("Ra2", delta=-9, at=6.0)
    with pytest.raises(SimulationError) as err:
        ScaraSystem("paper").run([fault])
    msg = str(err.value)
    assert repr(fault) in msg and "R 'Ra2'" in msg and "t = 6 s" in msg
    # the paper's Ra = 8.13 ohm, minus 9: a negative resistance
    assert f"{8.13 - 9:.6g}" in msg and "resistance must be >= 0" in msg


@pytest.mark.timeout(30)
def test_scara_negative_resistance_without_the_upfront_check_ends_on_the_budget(monkeypatch):
    """The same run with the physical check switched off: the evaluation budget ends it."""
    from robots.system import ScaraSystem

    monkeypatch.setattr(Simulator, "_check_physical", lambda *args: None)
    fault = ParameterChange("Ra2", delta=-9, at=6.0)
    with pytest.raises(SimulationError) as err:
        ScaraSystem("paper").run([fault])
    msg = str(err.value)
    assert "on [6, 12] s" in msg and "evaluations of the right-hand side" in msg
    assert repr(fault) in msg and f"sets Ra2 = {8.13 - 9:.6g}" in msg and "R 'Ra2'" in msg
    # the healthy segment [0, 6] s reached its end: the failure is in the faulty one
    reached = float(re.search(r"reached only t = ([0-9.e+-]+) s", msg).group(1))
    assert 6.0 < reached < 12.0


def test_scara_zero_inertia_names_the_inertia_instead_of_dividing_by_zero():
    from robots.system import ScaraSystem

    with pytest.raises(SimulationError) as err:
        ScaraSystem("paper").run(params={"Jm2": 0})
    msg = str(err.value)
    assert "Jm2 = 0" in msg and "I 'Jm2'" in msg and "divide" in msg


# --- non-physical values up front ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "quantity"),
    [
        (lambda: R("R1", -1.0), "resistance"),
        (lambda: I("L1", -0.1), "inertia"),
        (lambda: C("C1", -2.0), "compliance"),
        (lambda: R("R1", Uncertain(-1.0, 0.1)), "resistance"),
        (lambda: I("L1", INF), "finite"),
    ],
)
def test_elements_reject_negative_or_non_finite_values_naming_themselves(make, quantity):
    with pytest.raises(ModelError, match=rf"'(R1|L1|C1)'.*{quantity}"):
        make()


def test_zero_and_negative_ratios_and_zero_resistance_are_admissible():
    # a frictionless bearing, a massless link, a reversing gear, a reversed motor
    assert R("fm", 0.0).value == 0.0
    assert I("Jm", 0.0).value == 0.0
    assert TF("N", -30.0).value == -30.0
    assert GY("K", -0.043).value == -0.043
    # a BG-LFT interval that reaches 0 is a statement about the bound, not the element
    assert I("Jm", Uncertain(0.03, 0.03)).value.lower == 0.0


def test_a_negative_value_from_params_or_a_fault_is_rejected_before_integrating(
    dc_motor, monkeypatch
):
    calls = []
    sim = Simulator(dc_motor)
    monkeypatch.setattr(sim, "_integrate", lambda *a, **k: calls.append(a))
    with pytest.raises(SimulationError, match=r"params=\{'fm': -0\.1\} makes R 'fm'"):
        sim.run(1.0, {"U": 24.0}, params={"fm": -0.1})
    fault = ParameterChange("La", factor=-1.0, at=0.5)
    with pytest.raises(SimulationError) as err:
        sim.run(1.0, {"U": 24.0}, faults=[fault])
    assert repr(fault) in str(err.value) and "I 'La'" in str(err.value)
    assert "t = 0.5 s" in str(err.value) and f"{-PAPER['La']:.6g}" in str(err.value)
    assert calls == []  # nothing was integrated, not even the healthy segment


def test_a_zero_inertia_that_is_divided_by_is_named_at_the_fault_time(dc_motor):
    fault = ParameterChange("La", factor=0.0, at=0.3)
    with pytest.raises(SimulationError) as err:
        simulate(dc_motor, 1.0, {"U": 24.0}, faults=[fault])
    msg = str(err.value)
    assert "on [0.3, 1] s" in msg and repr(fault) in msg and "I 'La'" in msg
    assert "divide" in msg


def test_a_zero_resistance_in_resistance_causality_simulates(dc_motor):
    """fm = 0 (e = fm f, no division): the motor without friction, x' = A x + B U."""
    run = simulate(dc_motor, 0.5, {"U": 24.0}, rate=100.0, params={"fm": 0.0})
    p = dict(PAPER, fm=0.0)
    J = p["Jm"] + p["Jz"] / p["N"] ** 2
    A = np.array([[-p["Ra"] / p["La"], -p["K"] / p["La"]], [p["K"] / J, 0.0]])
    B = np.array([1 / p["La"], 0.0]) * 24.0
    x = np.linalg.solve(A, (expm(A * 0.5) - np.eye(2)) @ B)
    assert run.true["i"][-1] == pytest.approx(x[0], rel=1e-6)
    assert run.true["omega"][-1] == pytest.approx(x[1], rel=1e-6)


# --- faults: finite numbers and times >= 0 at construction --------------------------------------


@pytest.mark.parametrize(
    ("make", "pattern"),
    [
        (lambda: SensorBias("i", 0.6, at=-1), r"bias on 'i'.*time must be >= 0"),
        (lambda: SensorBias("i", NAN), r"bias on 'i'.*bias must be finite"),
        (lambda: SensorBias("i", 0.6, at=NAN), r"bias on 'i'.*time must be finite"),
        (lambda: ParameterChange("Ra", delta=NAN), r"change of 'Ra'.*delta must be finite"),
        (lambda: ParameterChange("Ra", factor=INF), r"change of 'Ra'.*factor must be finite"),
        (lambda: ParameterChange("Ra", 1.0, at=-0.5), r"change of 'Ra'.*>= 0"),
        (lambda: ActuatorFault("U", offset=NAN), r"input 'U'.*offset must be finite"),
        (lambda: ActuatorFault("U", gain=-INF), r"input 'U'.*gain must be finite"),
        (lambda: ActuatorFault("U", offset="x"), r"input 'U'.*offset must be a number"),
    ],
)
def test_faults_reject_non_finite_numbers_and_negative_times(make, pattern):
    with pytest.raises(SimulationError, match=pattern):
        make()


def test_controllers_reject_non_finite_gains():
    with pytest.raises(SimulationError, match=r"'omega'.*kp must be finite"):
        PI("omega", 10.0, NAN, 1.0)
    with pytest.raises(SimulationError, match=r"'omega'.*setpoint must be finite"):
        PI("omega", INF, 1.0, 1.0)


# --- non-finite inputs ------------------------------------------------------------------------


@pytest.mark.parametrize("value", [NAN, INF, sp.nan, sp.oo])
def test_a_non_finite_constant_input_is_named(dc_motor, value):
    with pytest.raises(SimulationError, match=r"input 'U' is not finite"):
        simulate(dc_motor, 1.0, {"U": value})


def test_an_input_that_turns_nan_is_named_with_the_time(dc_motor):
    with pytest.raises(SimulationError) as err:
        simulate(dc_motor, 1.0, {"U": lambda t: 24.0 if t < 0.5 else NAN})
    msg = str(err.value)
    assert "input 'U' is nan" in msg
    when = float(re.search(r"non-finite at t = ([0-9.e+-]+) s", msg).group(1))
    assert 0.5 <= when < 0.52  # one step (at most 10 samples) past the switch, not t_end


# --- divergence and chattering end on the budget -------------------------------------------------


def test_a_finite_time_blow_up_is_stopped_at_the_blow_up_time_naming_the_fault():
    """m dv/dt = -b v^3, b = 1 then -1 from t = 0.2: v' = v^3 blows up at a known time.

    Before the fault v = 1 / sqrt(1 + 2 t), so v(0.2) = 1/sqrt(1.4); after it
    v = v0 / sqrt(1 - 2 v0^2 (t - 0.2)), infinite at t* = 0.2 + 1 / (2 v0^2) = 0.9 s.
    """
    b = sp.Symbol("b")
    bg = _mass_with_law("cubic", b * flow**3, {"b": 1.0}, 0.0)
    fault = ParameterChange("b", factor=-1.0, at=0.2)
    with pytest.raises(SimulationError) as err:
        simulate(bg, 2.0, rate=100.0, x0={"p_m": 1.0}, faults=[fault])
    msg = str(err.value)
    assert "on [0.2, 2] s" in msg and repr(fault) in msg and "R 'd'" in msg
    reached = float(re.search(r"t = ([0-9.e+-]+) s", msg.split("] s", 1)[1]).group(1))
    t_star = 0.2 + 1 / (2 * (1 / math.sqrt(1.4)) ** 2)
    assert reached == pytest.approx(t_star, abs=1e-3)


def test_coulomb_friction_chattering_at_rest_ends_on_the_budget_naming_the_law():
    """F = 0.5 N < Fc = 1 N: the mass sticks (v = 0) and the sign law makes LSODA chatter
    (about 1e-11 s steps: days of computing for the 10 s run)."""
    with pytest.raises(SimulationError) as err:
        simulate(_coulomb(0.5), 10.0, rate=100.0)
    msg = str(err.value)
    assert f"max_evaluations={MIN_EVALUATIONS}" in msg  # 1001 samples: the floor
    assert "discontinuous law(s) of R 'd'" in msg and "raise max_evaluations=" in msg
    with pytest.raises(SimulationError, match=r"max_evaluations=500\)"):
        simulate(_coulomb(0.5), 10.0, rate=100.0, max_evaluations=500)
    with pytest.raises(SimulationError, match=r"the timeout ran out"):
        simulate(_coulomb(0.5), 10.0, rate=100.0, max_evaluations=10**12, timeout=0.2)


def test_coulomb_friction_sliding_is_simulated_exactly():
    """F = 2 N > Fc: m v' = F - Fc - b v from rest, v = (F - Fc)/b (1 - exp(-b t / m))."""
    run = simulate(_coulomb(2.0), 10.0, rate=100.0)
    expected = (2.0 - 1.0) / 0.01 * (1 - np.exp(-0.01 * run.t[1:]))
    assert np.allclose(run.true["v"][1:], expected, rtol=1e-6)


@pytest.mark.parametrize("bad", [0, -5, 1.5j, "many", True])
def test_max_evaluations_and_method_are_checked(dc_motor, bad):
    with pytest.raises(SimulationError, match="max_evaluations"):
        simulate(dc_motor, 0.1, {"U": 24.0}, max_evaluations=bad)


def test_unknown_method_is_named(dc_motor):
    with pytest.raises(SimulationError, match="unknown integration method 'Euler'"):
        simulate(dc_motor, 0.1, {"U": 24.0}, method="Euler")


def test_the_step_loop_matches_solve_ivp(dc_motor):
    """The watched step loop samples exactly as solve_ivp's dense output would."""
    from scipy.integrate import solve_ivp

    run = simulate(dc_motor, 0.3, {"U": 24.0}, rate=1000.0, noise=False)
    A, B = _motor(PAPER)
    ref = solve_ivp(
        lambda _t, x: A @ x + B,
        (0.0, 0.3),
        [0.0, 0.0],
        method="LSODA",
        rtol=1e-8,
        atol=1e-10,
        max_step=0.01,
        dense_output=True,
    )
    x = ref.sol(run.t)
    assert np.allclose(run.true["i"], x[0], rtol=1e-6, atol=1e-9)
    assert np.allclose(run.true["omega"], x[1], rtol=1e-6, atol=1e-9)


def _motor(p):
    J = p["Jm"] + p["Jz"] / p["N"] ** 2
    A = np.array([[-p["Ra"] / p["La"], -p["K"] / p["La"]], [p["K"] / J, -p["fm"] / J]])
    return A, np.array([24.0 / p["La"], 0.0])


def test_two_actuator_faults_on_one_input_compose_in_time_order(dc_motor):
    """Offset -4 V from 0.2 s, then gain 0.5 from 0.4 s: the plant gets 0.5 (24 - 4) = 10 V."""
    faults = [ActuatorFault("U", gain=0.5, at=0.4), ActuatorFault("U", offset=-4.0, at=0.2)]
    run = simulate(dc_motor, 0.6, {"U": 24.0}, rate=100.0, faults=faults, noise=False)
    applied = run.applied["U"]
    assert np.all(applied[run.t < 0.2 - 1e-9] == 24.0)
    assert np.all(applied[(run.t >= 0.2) & (run.t < 0.4 - 1e-9)] == 20.0)
    assert np.all(applied[run.t >= 0.4] == 10.0)
    assert np.all(run.inputs["U"] == 24.0)  # what was commanded
