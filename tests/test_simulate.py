"""The simulator against analytic solutions, and fault injection."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER
from scipy.linalg import expm

from bondgraph import BondGraph, C, De, I, One, R, Se, SimulationError, Zero
from bondgraph.controllers import PI
from bondgraph.faults import ActuatorFault, ParameterChange, SensorBias
from bondgraph.simulate import Simulator, simulate


def _motor_matrices(p=PAPER):
    """The DC motor written out by hand: x = (i, w), L di = U - R i - K w, J dw = K i - f w."""
    J = p["Jm"] + p["Jz"] / p["N"] ** 2
    A = np.array([[-p["Ra"] / p["La"], -p["K"] / p["La"]], [p["K"] / J, -p["fm"] / J]])
    B = np.array([1 / p["La"], 0.0])
    return A, B


def test_dc_motor_step_response_matches_the_analytic_solution(dc_motor):
    run = simulate(dc_motor, t_end=1.0, inputs={"U": 24.0}, rate=1000.0, seed=0)
    A, B = _motor_matrices()
    # x(t) = A^-1 (e^{At} - I) B U for a step from rest
    for k in (10, 100, 500, 1000):
        x = np.linalg.solve(A, (expm(A * run.t[k]) - np.eye(2)) @ B * 24.0)
        assert run.true["i"][k] == pytest.approx(x[0], rel=1e-6, abs=1e-9)
        assert run.true["omega"][k] == pytest.approx(x[1], rel=1e-6, abs=1e-9)
    w_ss = PAPER["K"] * 24.0 / (PAPER["Ra"] * PAPER["fm"] + PAPER["K"] ** 2)
    long = simulate(dc_motor, t_end=3.0, inputs={"U": 24.0}, rate=10.0)
    assert long.true["omega"][-1] == pytest.approx(w_ss, rel=1e-7)


def test_exact_derivatives_of_the_outputs(dc_motor):
    run = simulate(dc_motor, t_end=0.5, inputs={"U": 24.0}, rate=1000.0)
    A, B = _motor_matrices()
    x = np.vstack([run.true["i"], run.true["omega"]])
    dx = A @ x + B[:, None] * 24.0
    assert np.allclose(run.true_derivatives["i"], dx[0], rtol=1e-9, atol=1e-9)
    assert np.allclose(run.true_derivatives["omega"], dx[1], rtol=1e-9, atol=1e-9)


def test_rlc_step_response_underdamped():
    bg = BondGraph("rlc")
    for el in (
        Se("V", 1.0),
        One("j"),
        R("R1", 0.5),
        I("L1", 1.0),
        Zero("n"),
        C("C1", 1.0),
        De("vc"),
    ):
        bg.add(el)
    for a, b in [("V", "j"), ("j", "R1"), ("j", "L1"), ("j", "n"), ("n", "C1"), ("n", "vc")]:
        bg.connect(a, b)
    run = simulate(bg, t_end=10.0, rate=100.0)
    alpha, w0 = 0.5 / 2.0, 1.0
    wd = np.sqrt(w0**2 - alpha**2)
    t = run.t
    vc = 1.0 - np.exp(-alpha * t) * (np.cos(wd * t) + alpha / wd * np.sin(wd * t))
    assert np.max(np.abs(run.true["vc"] - vc)) < 1e-6


def test_sensor_noise_is_bounded_and_seeded():
    from bondgraph.examples.dc_motor import dc_motor_joint

    g = dc_motor_joint(current_bound=0.005)
    run1 = simulate(g, t_end=0.5, inputs={"U": 24.0}, rate=1000.0, seed=3)
    run2 = simulate(g, t_end=0.5, inputs={"U": 24.0}, rate=1000.0, seed=3)
    err = run1.measured["i"] - run1.true["i"]
    assert np.max(np.abs(err)) <= 0.005 and np.max(np.abs(err)) > 0.004
    assert np.array_equal(run1.measured["i"], run2.measured["i"])
    assert np.array_equal(run1.measured["omega"], run1.true["omega"])  # no bound: exact


def test_sensor_bias_shows_only_in_measured(dc_motor):
    healthy = simulate(dc_motor, 2.0, {"U": 24.0}, 100.0)
    faulty = simulate(dc_motor, 2.0, {"U": 24.0}, 100.0, faults=[SensorBias("i", 0.6, at=1.0)])
    # the physics is untouched (integration restarts at 1 s: equal to the tolerances)
    assert np.allclose(healthy.true["i"], faulty.true["i"], rtol=1e-7, atol=1e-9)
    diff = faulty.measured["i"] - healthy.measured["i"]
    assert np.allclose(diff[faulty.t >= 1.0], 0.6) and np.allclose(diff[faulty.t < 1.0], 0.0)


def test_parameter_change_changes_the_physics(dc_motor):
    f = ParameterChange("Ra", delta=2.0, at=1.0)
    faulty = simulate(dc_motor, 3.0, {"U": 24.0}, 10.0, faults=[f])
    healthy = simulate(dc_motor, 3.0, {"U": 24.0}, 10.0)
    before = faulty.t < 1.0
    assert np.allclose(faulty.true["omega"][before], healthy.true["omega"][before])
    p = dict(PAPER, Ra=PAPER["Ra"] + 2.0)
    w_ss = p["K"] * 24.0 / (p["Ra"] * p["fm"] + p["K"] ** 2)
    assert faulty.true["omega"][-1] == pytest.approx(w_ss, rel=1e-6)


def test_actuator_fault(dc_motor):
    run = simulate(
        dc_motor, 3.0, {"U": 24.0}, 10.0, faults=[ActuatorFault("U", offset=-12.0, at=0.5)]
    )
    w_ss = PAPER["K"] * 12.0 / (PAPER["Ra"] * PAPER["fm"] + PAPER["K"] ** 2)
    assert run.true["omega"][-1] == pytest.approx(w_ss, rel=1e-6)
    # the plant received 24 - 12 V from 0.5 s on; the user commanded 24 V throughout
    assert run.applied["U"][-1] == 12.0 and run.applied["U"][0] == 24.0
    assert np.all(run.inputs["U"] == 24.0) and run.commanded is run.inputs
    assert np.all(run.signals()["U"] == 24.0)


def test_actuator_fault_is_seen_by_the_arrs(dc_motor):
    # the ARRs read the commanded voltage: a -12 V drive fault leaves ARR1 off by 12 V,
    # far outside its threshold (a few volts at most at these currents and speeds)
    run = simulate(
        dc_motor, 3.0, {"U": 24.0}, 1000.0, faults=[ActuatorFault("U", offset=-12.0, at=1.5)]
    )
    ev = dc_motor.arrs().evaluate(run)
    assert not ev.fired(end=1.5)["ARR1"]
    late = ev.window(start=2.0)
    assert np.allclose(ev.residuals["ARR1"][late], 12.0, atol=1e-6)
    assert ev.first_alarm("ARR1") == pytest.approx(1.5)


def test_pi_speed_control_with_saturation(dc_motor):
    pi = PI("omega", setpoint=0.2, kp=200.0, ki=400.0, limit=24.0)
    run = simulate(dc_motor, 6.0, {"U": pi}, 100.0)
    assert run.true["omega"][-1] == pytest.approx(0.2, abs=1e-4)  # integral action: no offset
    assert np.max(run.inputs["U"]) <= 24.0 + 1e-12
    assert run.inputs["U"][0] == 24.0  # saturated at start
    # steady voltage by hand: U = (Ra fm + K^2) w / K
    u_ss = (PAPER["Ra"] * PAPER["fm"] + PAPER["K"] ** 2) * 0.2 / PAPER["K"]
    assert run.inputs["U"][-1] == pytest.approx(u_ss, rel=1e-3)


def test_bias_on_the_controlled_sensor_moves_the_plant(dc_motor):
    pi = PI("omega", setpoint=0.2, kp=200.0, ki=400.0, limit=24.0)
    run = simulate(dc_motor, 8.0, {"U": pi}, 100.0, faults=[SensorBias("omega", 0.05, at=4.0)])
    assert run.true["omega"][-1] == pytest.approx(0.15, abs=1e-3)
    assert run.measured["omega"][-1] == pytest.approx(0.2, abs=1e-3)


def test_params_override_and_errors(dc_motor):
    sim = Simulator(dc_motor)
    run = sim.run(3.0, {"U": 24.0}, 10.0, params={"fm": 0.44})
    w_ss = PAPER["K"] * 24.0 / (PAPER["Ra"] * 0.44 + PAPER["K"] ** 2)
    assert run.true["omega"][-1] == pytest.approx(w_ss, rel=1e-6)
    with pytest.raises(SimulationError, match="unknown parameter 'Rb'"):
        sim.run(1.0, {"U": 1.0}, params={"Rb": 1.0})
    with pytest.raises(SimulationError, match="no value given for input"):
        sim.run(1.0, {})
    with pytest.raises(SimulationError, match="not an input"):
        sim.run(1.0, {"U": 1.0, "V": 2.0})
    with pytest.raises(SimulationError, match="unknown sensor 'x'"):
        sim.run(1.0, {"U": 1.0}, faults=[SensorBias("x", 1.0, at=0.5)])
    with pytest.raises(SimulationError, match="t_end"):
        sim.run(-1.0, {"U": 1.0})
    with pytest.raises(SimulationError, match="not a sensor"):
        sim.run(1.0, {"U": PI("theta", 1.0, 1.0)})


def test_input_as_function_and_expression(dc_motor):
    import sympy as sp

    from bondgraph import t

    a = simulate(dc_motor, 1.0, {"U": lambda tt: 24.0 * min(tt, 0.5)}, 100.0)
    b = simulate(dc_motor, 1.0, {"U": 24.0 * sp.Min(t, 0.5)}, 100.0)
    assert np.allclose(a.true["omega"], b.true["omega"], rtol=1e-6, atol=1e-9)


def test_encoder_resolution_quantises_within_its_bound():
    from bondgraph import Df, MSe, One, R

    bg = BondGraph("enc")
    for el in (
        MSe("T"),
        One("j"),
        R("b", 1.0),
        I("J", 1.0),
        Df("th", integral=True, resolution=0.01),
    ):
        bg.add(el)
    for a, b in [("T", "j"), ("j", "b"), ("j", "J"), ("j", "th")]:
        bg.connect(a, b)
    assert bg["th"].bound == 0.005  # half a step when no bound is given
    run = simulate(bg, 2.0, {"T": 1.0}, 100.0, seed=0)
    steps = run.measured["th"] / 0.01
    assert np.allclose(steps, np.round(steps))
    assert np.max(np.abs(run.measured["th"] - run.true["th"])) <= 0.005 + 1e-12
    # true angle of a first-order speed response: w = 1 - e^-t, th = t - 1 + e^-t
    t = run.t
    assert np.allclose(run.true["th"], t - 1 + np.exp(-t), atol=1e-7)


def test_piv_position_control_tracks_a_ramp(dc_motor):
    """Position loop with speed feedback: angle of the load tracks a ramp (type-2 loop)."""
    from bondgraph import Df
    from bondgraph.controllers import PIV

    dc_motor.add(Df("theta", integral=True))
    dc_motor.connect("jl", "theta")
    ramp = lambda tt: 0.002 * tt  # noqa: E731 - rad at the load, 0.06 rad/s at the motor
    ctrl = PIV(
        "theta",
        ramp,
        kp=2e4,
        ki=4e4,
        kv=300.0,
        rate_measure="omega",
        rate_setpoint=lambda tt: 0.002,
        rate_scale=1 / 30,
        limit=24.0,
    )
    run = simulate(dc_motor, 6.0, {"U": ctrl}, 50.0)
    assert abs(run.true["theta"][-1] - 0.012) < 1e-5
    assert np.max(np.abs(run.inputs["U"])) <= 24.0


def test_cubic_spring_conserves_energy():
    """Mass on a cubic spring, no damping: p^2 / 2m + k q^4 / 4 stays constant."""
    import sympy as sp

    from bondgraph import Df, displacement

    k = sp.Symbol("k")
    bg = BondGraph("duffing")
    for el in (
        One("j"),
        I("m", 2.0),
        C("spring", effort_law=k * displacement**3, params={"k": 50.0}),
        Df("v"),
    ):
        bg.add(el)
    for a, b in [("j", "m"), ("j", "spring"), ("j", "v")]:
        bg.connect(a, b)
    run = simulate(bg, 3.0, {}, 200.0, x0={"q_spring": 0.3}, rtol=1e-10, atol=1e-12)
    p, q = run.states["p_m"], run.states["q_spring"]
    energy = p**2 / (2 * 2.0) + 50.0 * q**4 / 4
    assert np.allclose(energy, 50.0 * 0.3**4 / 4, rtol=1e-7)
    assert q.min() < -0.29  # it oscillates through the other side


def test_coulomb_plus_viscous_friction_decelerates_as_by_hand():
    """A sliding block: m dv/dt = -Fc sign(v) - b v, so v(t) = (v0 + Fc/b) e^(-bt/m) - Fc/b."""
    import sympy as sp

    from bondgraph import Df, flow

    Fc, b = sp.symbols("Fc b")
    bg = BondGraph("slide")
    for el in (
        One("j"),
        I("m", 1.0),
        R("friction", effort_law=Fc * sp.sign(flow) + b * flow, params={"Fc": 0.5, "b": 0.2}),
        Df("v"),
    ):
        bg.add(el)
    for a, b_ in [("j", "m"), ("j", "friction"), ("j", "v")]:
        bg.connect(a, b_)
    run = simulate(bg, 1.5, {}, 100.0, x0={"p_m": 1.0}, rtol=1e-10, atol=1e-12)
    t = run.t
    hand = (1.0 + 0.5 / 0.2) * np.exp(-0.2 * t) - 0.5 / 0.2
    assert np.allclose(run.true["v"], hand, atol=1e-7)  # still sliding at 1.5 s
