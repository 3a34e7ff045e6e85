"""Honest plants: a discrete controller (zero-order hold, one sample of delay, a quantised
ADC) and sensor noise with tails beyond the declared bound, against hand derivations.

The DC motor is linear, x = (i, omega), x' = A x + B U: under a held input the state at
the next sample instant is exactly x_{k+1} = e^{AT} x_k + A^{-1} (e^{AT} - I) B u_k, which
gives the closed loop sample by sample without the simulator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER
from scipy.linalg import expm
from scipy.stats import norm

from bondgraph import SimulationError, simulate
from bondgraph.controllers import PI, Discrete
from bondgraph.faults import SensorBias

T = 0.01  # the controller's period (s)
RATE = 1000.0  # sensor samples: ten per controller period


def _motor(p=PAPER):
    J = p["Jm"] + p["Jz"] / p["N"] ** 2
    A = np.array([[-p["Ra"] / p["La"], -p["K"] / p["La"]], [p["K"] / J, -p["fm"] / J]])
    return A, np.array([1 / p["La"], 0.0])


def _by_hand(n, kp, ki, setpoint, adc, delay, bias=0.0, limit=None):
    """The sampled closed loop: omega at t_k and the voltage held on [t_k, t_{k+1})."""
    A, B = _motor()
    Phi = expm(A * T)
    Gam = np.linalg.solve(A, (Phi - np.eye(2)) @ B)
    x, z = np.zeros(2), 0.0
    pending = [0.0] * delay
    omegas, held = [], []
    for _ in range(n):
        omegas.append(x[1])
        w = round((x[1] + bias) / adc) * adc  # what the ADC reads
        e = setpoint - w
        c = kp * e + ki * z
        if limit is not None:
            c = min(max(c, -limit), limit)
        z += T * e  # forward Euler of the integrator (no saturation: no anti-windup)
        pending.append(c)
        u = pending.pop(0)
        held.append(u)
        x = Phi @ x + Gam * u
    return np.array(omegas), np.array(held)


def test_zoh_p_control_holds_the_voltage_and_lags_one_sample(dc_motor):
    ctrl = Discrete(PI("omega", setpoint=10.0, kp=2.0, limit=24.0), period=T, delay=1)
    run = simulate(dc_motor, 0.3, {"U": ctrl}, rate=RATE, noise=False)
    U = run.inputs["U"]
    # piecewise constant, changing only at the controller's sample instants
    changes = run.t[1:][np.diff(U) != 0]
    assert len(changes) > 5
    assert np.allclose(changes / T, np.round(changes / T), atol=1e-9)
    # one sample of delay: nothing on [0, T) (the initial output), then kp * (r - omega(0))
    assert np.all(U[run.t < T - 1e-12] == 0.0)
    assert U[int(T * RATE)] == pytest.approx(2.0 * 10.0)
    # each held value is the P law of the speed one controller period earlier
    k = np.arange(1, 30)
    idx, prev = np.rint(k * T * RATE).astype(int), np.rint((k - 1) * T * RATE).astype(int)
    expected = np.clip(2.0 * (10.0 - run.true["omega"][prev]), -24.0, 24.0)
    assert np.allclose(U[idx], expected, rtol=1e-9)
    # and the plant received just that (no actuator fault)
    assert np.array_equal(run.applied["U"], U)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_sampled_pi_loop_matches_the_exact_discretisation(dc_motor, delay):
    n = 60
    ctrl = Discrete(PI("omega", setpoint=5.0, kp=3.0, ki=20.0), period=T, delay=delay, adc=0.05)
    run = simulate(dc_motor, n * T, {"U": ctrl}, rate=RATE, noise=False)
    omegas, held = _by_hand(n, 3.0, 20.0, 5.0, 0.05, delay)
    at = np.rint(np.arange(n) * T * RATE).astype(int)
    assert np.allclose(run.true["omega"][at], omegas, rtol=1e-6, atol=1e-9)
    assert np.allclose(run.inputs["U"][at], held, rtol=1e-9, atol=1e-12)
    # the controller's integrator, recorded like a continuous controller's state
    assert run.states["z_U_0"].shape == run.t.shape


def test_the_adc_reads_the_biased_sensor(dc_motor):
    """A bias on the sensor in the loop moves the plant: the ADC reads omega + 1."""
    n = 40
    ctrl = Discrete(PI("omega", setpoint=5.0, kp=3.0, ki=20.0), period=T, adc=0.05)
    run = simulate(
        dc_motor,
        n * T,
        {"U": ctrl},
        rate=RATE,
        noise=False,
        faults=[SensorBias("omega", 1.0, at=0.0)],
    )
    omegas, _ = _by_hand(n, 3.0, 20.0, 5.0, 0.05, 1, bias=1.0)
    at = np.rint(np.arange(n) * T * RATE).astype(int)
    assert np.allclose(run.true["omega"][at], omegas, rtol=1e-6, atol=1e-9)


def test_discrete_controller_arguments_are_checked():
    pi = PI("omega", setpoint=1.0, kp=1.0)
    for kwargs, pattern in [
        ({"period": 0.0}, "period must be > 0"),
        ({"period": math.nan}, "period must be finite"),
        ({"period": T, "delay": -1}, "delay must be a whole number"),
        ({"period": T, "delay": 0.5}, "delay must be a whole number"),
        ({"period": T, "adc": {"theta": 0.1}}, "does not read"),
        ({"period": T, "adc": -0.1}, "adc step of 'omega' must be > 0"),
    ]:
        with pytest.raises(SimulationError, match=pattern):
            Discrete(pi, **kwargs)
    with pytest.raises(SimulationError, match="continuous Controller"):
        Discrete(Discrete(pi, period=T), period=T)


# --- noise with tails beyond the bound ---------------------------------------------------


@pytest.mark.parametrize(
    ("model", "beyond"),
    [
        ("uniform", 0.0),
        ("gaussian", 2 * norm.sf(2.0)),  # sigma = b/2: P(|x| > b) = 2 (1 - Phi(2))
        ("laplace", math.exp(-3.0)),  # scale b/3: P(|x| > b) = exp(-3)
    ],
)
def test_noise_models_exceed_the_bound_as_often_as_derived(model, beyond):
    from bondgraph.examples.dc_motor import dc_motor_joint

    bound = 0.01
    run = simulate(
        dc_motor_joint(current_bound=bound), 4.0, {"U": 24.0}, rate=10_000.0, seed=1, noise=model
    )
    err = run.measured["i"] - run.true["i"]
    n = err.size
    share = np.mean(np.abs(err) > bound)
    assert abs(share - beyond) <= 4 * math.sqrt(max(beyond, 1 / n) * (1 - beyond) / n)
    if model == "uniform":
        assert np.max(np.abs(err)) <= bound
    if model == "gaussian":
        assert np.std(err) == pytest.approx(bound / 2, rel=0.02)


def test_an_unknown_noise_model_is_named(dc_motor):
    with pytest.raises(SimulationError, match="noise must be True, False or one of"):
        simulate(dc_motor, 0.1, {"U": 24.0}, noise="pink")


# --- joint compliance: a spring and damper between joint 2's gear and its link -------------


@pytest.fixture(scope="module")
def compliant():
    from robots.campaign import COMPLIANCE_DAMPING, _compliant_plant, scara_system

    system = scara_system("paper")
    plant = _compliant_plant(system)
    c = 1e-3

    def run(compliance=c, t_end=4.0):
        params = {"Kc2": compliance, "Dc2": COMPLIANCE_DAMPING / compliance, "m_payload": 0.5}
        return system.run(seed=0, t_end=t_end, params=params, plant=plant, noise=False)

    return system, plant, run


def test_the_spring_sits_between_the_gear_and_the_link(compliant):
    """The gear's output speed omega2/N2 minus the link's q2' is the spring's deflection rate
    (the simulator's state q_Kc2, differentiated here), and the spring and damper carry the
    torque (q/c + d (omega2/N2 - q2')) that the link receives."""
    system, _, run = compliant
    r = run(t_end=4.0)
    N2 = float(system.graph.parameters()[sp.Symbol("N2")])
    rel = r.true["omega2"] / N2 - r.true_derivatives["q2"]
    defl = r.states["q_Kc2"]
    rate = np.gradient(defl, r.t)
    inner = slice(5, -5)
    assert np.max(np.abs(rel[inner] - rate[inner])) <= 1e-3 * np.max(np.abs(rel)) + 1e-9
    assert np.max(np.abs(defl)) > 0  # joint 2 moves: the spring deflects


def test_a_stiff_gear_is_the_rigid_joint_and_a_soft_one_is_seen_on_joint_2(compliant):
    """At 1e-5 rad/(N m) the link follows the gear to the spring's deflection; at 1e-2 the
    kinematic ARR of joint 2 (omega2/N2 - q2', the deflection rate) alarms, joint 1's not."""
    system, _, run = compliant
    stiff = run(1e-5)
    rigid = system.run(seed=0, t_end=4.0, params={"m_payload": 0.5}, noise=False)
    defl = stiff.states["q_Kc2"]
    assert np.max(np.abs(stiff.true["q2"] - rigid.true["q2"])) <= 10 * np.max(np.abs(defl))
    soft = run(1e-2)
    ev = system.evaluate(soft)
    fired = ev.fired()
    arr6 = [a.name for a in system.arrs if set(a.signals) == {"omega2", "q2"}]
    assert len(arr6) == 1 and fired[arr6[0]]
    arr5 = next(a.name for a in system.arrs if set(a.signals) == {"omega1", "q1"})
    assert not fired[arr5]


def test_compliance_is_an_effect_of_the_honest_study():
    from robots.campaign import EFFECTS, honest_specs

    assert EFFECTS["compliance"] == tuple(sorted(EFFECTS["compliance"]))
    specs = honest_specs(1, effects={"compliance": (1e-5, 1e-2)})
    assert [(s.effect, s.level, s.to_row()["inside"]) for s in specs] == [
        ("none", None, True),
        ("compliance", 1e-5, False),
        ("compliance", 1e-2, False),
    ]
