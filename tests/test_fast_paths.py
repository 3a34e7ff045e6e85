"""The fast paths against the reference paths they replace (issue 13).

- The simulator's compiled engine (controllers compiled with the plant, LSODA stepped in
  Fortran) against ``engine="reference"`` (today's Python step loop and Python controllers),
  computed in the same test.  The two cannot agree bit for bit: any change of rounding in
  the right-hand side moves LSODA's step choices.  What they must agree to is the solver's
  own reproducibility, measured here on the reference itself: the reference run with
  ``rtol`` changed by one part in 10^12 moves the SCARA's states by as much (4e-7 of a
  state's range for the motor momenta, whose atol is 2e-7 of their range).  The joint
  positions, which the diagnosis reads through the encoders, agree at rtol 1e-7.
- The diagnosis' optimised step-time search against ``Diagnoser(reference=True)``: the
  same verdicts, candidates, estimates and intervals (to 1e-12, in fact to the bit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PAPER
from diagnosis_models import sine_command, tight_motor

from bondgraph import ActuatorFault, ParameterChange, SensorBias, SimulationError, simulate
from bondgraph.controllers import PI, Discrete
from bondgraph.diagnosis import Diagnoser
from bondgraph.simulate import ENGINES

RTOL = 1e-7


@pytest.fixture(scope="module")
def scara():
    from robots.system import ScaraSystem

    return ScaraSystem("paper")


class _Plant:
    """The SCARA's simulator with run options changed: ``ScaraSystem.run(plant=...)``."""

    def __init__(self, simulator, rtol_factor: float = 1.0, **options) -> None:
        self.simulator, self.rtol_factor, self.options = simulator, rtol_factor, options

    def run(self, *args, **kwargs):
        kwargs["rtol"] *= self.rtol_factor
        return self.simulator.run(*args, **kwargs, **self.options)


def _worst(a: dict, b: dict, rtol: float, atol_of_range: float) -> float:
    """The largest |a - b| / (rtol |b| + atol_of_range * range(b)) over every signal."""
    worst = 0.0
    for k, ref in b.items():
        span = float(np.max(np.abs(ref))) or 1.0
        err = np.abs(a[k] - ref) / (rtol * np.abs(ref) + atol_of_range * span + 1e-300)
        worst = max(worst, float(np.max(err)))
    return worst


def test_scara_task_compiled_engine_matches_the_reference(scara):
    fast = scara.run(seed=1)
    ref = scara.run(seed=1, plant=_Plant(scara.simulator, engine="reference"))
    # the reference against itself with rtol moved by 1e-12: its own reproducibility
    moved = scara.run(
        seed=1, plant=_Plant(scara.simulator, 1 + 1e-12, engine="reference")
    )
    assert fast.t.shape == ref.t.shape == (12001,)
    # joint positions (states and encoders' true values): rtol 1e-7, no absolute slack
    positions = [f"x_jl{k}" for k in (1, 2, 3, 4)]
    for k in positions:
        np.testing.assert_allclose(fast.states[k], ref.states[k], rtol=RTOL, atol=0.0)
    for k in (1, 2, 3, 4):
        np.testing.assert_allclose(fast.true[f"q{k}"], ref.true[f"q{k}"], rtol=RTOL, atol=0.0)
    # every state and sensor: rtol 1e-7 beyond the solver's reproducibility floor
    floor = max(
        _worst(moved.states, ref.states, 0.0, 1.0), _worst(moved.true, ref.true, 0.0, 1.0)
    )
    assert 0.0 < floor < 1e-6  # the floor is real, and small
    assert _worst(fast.states, ref.states, RTOL, 2 * floor) <= 1.0
    assert _worst(fast.true, ref.true, RTOL, 2 * floor) <= 1.0
    # the inputs the controllers commanded, recomputed from the samples: the same law
    assert _worst(fast.inputs, ref.inputs, RTOL, 2 * floor * 10) <= 1.0


def _pi_motor_run(dc_motor, controller, faults, **options):
    return simulate(
        dc_motor, 1.0, {"U": controller}, 1000.0, faults=faults, seed=3, rtol=1e-9,
        atol=1e-12, **options,
    )


@pytest.mark.parametrize(
    "controller",
    [
        PI("omega", setpoint=lambda t: 0.5 + 0.2 * np.sin(3 * t), kp=40.0, ki=80.0, limit=24.0),
        PI("omega", setpoint=0.4, kp=40.0, ki=0.0, limit=(-5.0, 24.0)),
        Discrete(PI("omega", setpoint=0.5, kp=40.0, ki=80.0, limit=24.0), 0.005, adc=1e-3),
    ],
    ids=["PI-sine", "P-constant", "discrete-PI"],
)
def test_dc_motor_under_control_with_faults_matches_the_reference(dc_motor, controller):
    """A bias on the sensor in the loop, an actuator fault on the controlled input and a
    parameter change, each at its own time: the compiled law sees them as the Python one."""
    faults = [
        SensorBias("omega", bias=0.05, at=0.3),
        ActuatorFault("U", gain=0.8, offset=-1.0, at=0.5),
        ParameterChange("fm", factor=1.5, at=0.7),
    ]
    fast = _pi_motor_run(dc_motor, controller, faults)
    ref = _pi_motor_run(dc_motor, controller, faults, engine="reference")
    # integrated at rtol 1e-9: rtol 1e-7, and 1e-9 of the range where a state is near 0
    assert _worst(fast.states, ref.states, RTOL, 1e-9) <= 1.0
    assert _worst(fast.true, ref.true, RTOL, 1e-9) <= 1.0
    # the same bias (and noise draw) on the sensors
    np.testing.assert_allclose(
        fast.measured["omega"] - fast.true["omega"],
        ref.measured["omega"] - ref.true["omega"],
        rtol=0.0,
        atol=1e-12,
    )


def test_the_compiled_engine_fails_as_the_reference_does():
    """A run ended by its budget gives the reference's message word for word: the
    compiled engine re-runs a failing piece with the step loop."""
    from test_simulator_guards import _coulomb

    messages = []
    for engine in ENGINES:
        with pytest.raises(SimulationError) as err:
            simulate(_coulomb(0.5), 10.0, rate=100.0, max_evaluations=500, engine=engine)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "max_evaluations=500)" in messages[0]


def test_an_unknown_engine_is_named(dc_motor):
    with pytest.raises(SimulationError, match="unknown engine 'fortran'"):
        simulate(dc_motor, 0.1, {"U": 24.0}, engine="fortran")


def test_compiled_engine_against_the_analytic_closed_loop(dc_motor):
    """P control of the motor's speed with La and fm neglected is first order; with them
    the exact solution is expm of the 2x2 closed loop: the compiled engine reproduces it."""
    from scipy.linalg import expm

    P = PAPER
    kp, r = 20.0, 0.5
    run = simulate(
        dc_motor, 0.5, {"U": PI("omega", setpoint=r, kp=kp)}, 1000.0, noise=False,
        rtol=1e-10, atol=1e-12,
    )
    J = P["Jm"] + P["Jz"] / P["N"] ** 2
    # x = (i, omega): La di/dt = U - Ra i - K omega, J domega/dt = K i - fm omega,
    # U = kp (r - omega)
    A = np.array(
        [[-P["Ra"] / P["La"], -(P["K"] + kp) / P["La"]], [P["K"] / J, -P["fm"] / J]]
    )
    b = np.array([kp * r / P["La"], 0.0])
    x_inf = -np.linalg.solve(A, b)
    expected = np.array([x_inf - expm(A * tk) @ x_inf for tk in run.t])
    np.testing.assert_allclose(run.true["i"], expected[:, 0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(run.true["omega"], expected[:, 1], rtol=1e-6, atol=1e-9)


# --------------------------------------------------------------------------- diagnosis


def _close(x, y) -> bool:
    if x is None or y is None:
        return x is y
    if isinstance(x, tuple):
        return len(x) == len(y) and all(_close(u, v) for u, v in zip(x, y, strict=True))
    return x == y or math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-300)


def _same_diagnosis(a, b) -> None:
    assert (a.status, a.fired, a.settled) == (b.status, b.fired, b.settled)
    for field in ("first_alarm_time", "onset_estimate", "window"):
        assert _close(getattr(a, field), getattr(b, field)), field
    assert [c.fault for c in a.candidates] == [c.fault for c in b.candidates]
    for x, y in zip(a.candidates, b.candidates, strict=True):
        assert (x.consistent, x.arrs, x.reason) == (y.consistent, y.arrs, y.reason), x.fault
        for field in ("estimate", "fit", "violation", "interval", "bound", "onset", "estimates"):
            assert _close(getattr(x, field), getattr(y, field)), (x.fault, field)


@pytest.mark.parametrize(
    "fault",
    [
        SensorBias("i", bias=0.3, at=3.0),
        SensorBias("omega", bias=0.03, at=2.5),
        ActuatorFault("U", offset=-2.0, at=3.0),
        ParameterChange("Ra", delta=3.0, at=3.0),
        None,
    ],
    ids=["bias-i", "bias-omega", "offset-U", "change-Ra", "healthy"],
)
def test_optimised_diagnosis_matches_the_reference_on_the_motor(fault):
    bg = tight_motor()
    arrs = bg.arrs()
    run = simulate(
        bg, 6.0, {"U": sine_command(12.0, 12.0, 0.5)}, 1000.0,
        faults=[fault] if fault else [], seed=5,
    )
    fast = Diagnoser(arrs, method="filter")(run)
    ref = Diagnoser(arrs, method="filter", reference=True)(run)
    _same_diagnosis(fast, ref)


def test_optimised_diagnosis_matches_the_reference_on_the_scara(scara):
    """A current-sensor bias, the campaign's commonest isolated fault: its step-time search
    and its hull over trial steps are the optimised loops."""
    run = scara.run([SensorBias("i2", bias=0.6, at=7.6)], seed=11)
    fast = Diagnoser(scara.arrs, method="filter")(run)
    ref = Diagnoser(scara.arrs, method="filter", reference=True)(run)
    assert fast.status == "isolated" and fast.isolated == ["i2"]
    _same_diagnosis(fast, ref)
