"""Diagnosis from the data alone (bondgraph.diagnosis): verdicts derived by hand.

The DC motor of ``tight_motor`` (every uncertain parameter known to 5 %, exact sensors, the
README's structure) has

    ARR1 = U - Ra i - La di/dt - K omega          sees U, Ra, La, K, i, omega
    ARR2 = K i - (Jm + Jz/N^2) domega/dt - fm omega   sees K, Jm, fm, N, Jz, i, omega

and runs under U = 12 + 12 sin(pi t), so that U, i, di/dt, omega and domega/dt are not
proportional to each other.  Each expected verdict below follows from the structure and
from comparing the fault's effect with the thresholds (0.41 |i| + ... on ARR1, i up to
about 3 A; 0.02 |omega| + ... on ARR2, omega up to about 0.6 rad/s); each magnitude is
chosen well clear of the edge.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnosis_models import flexible_shaft, sine_command, tight_motor

from bondgraph import ActuatorFault, ParameterChange, SensorBias, simulate
from bondgraph.diagnosis import Diagnoser, Hypothesis, diagnose, hypotheses
from bondgraph.errors import DataError, DerivationError

T_FAULT = 3.0
U_CMD = sine_command(12.0, 12.0, 0.5)


@pytest.fixture(scope="module")
def motor():
    bg = tight_motor()
    return bg, Diagnoser(bg.arrs(), method="exact")


def _run(bg, faults, **options):
    return simulate(bg, 6.0, {"U": U_CMD}, 1000.0, faults=faults, **options)


def _consistent(d):
    return sorted(c.fault for c in d.consistent)


def test_hypotheses_of_the_motor():
    arrs = tight_motor().arrs()
    hs = {h.name: h for h in hypotheses(arrs)}
    # a bias per sensor, a change per parameter, an offset and a gain on the input
    assert set(hs) == {"U", "U:gain", "Ra", "La", "K", "Jm", "fm", "N", "Jz", "i", "omega"}
    assert (hs["U:gain"].mode, hs["i"].mode, hs["Ra"].mode) == ("gain", "bias", "change")
    # a resistance stays positive: its change is above -8.13 ohm
    assert hs["Ra"].physical == (-8.13, math.inf)
    ranged = {h.name: h for h in hypotheses(arrs, ranges={"Ra": (5.0, 20.0)})}
    assert ranged["Ra"].physical == pytest.approx((5.0 - 8.13, 20.0 - 8.13))
    with pytest.raises(DerivationError, match="Rx"):
        hypotheses(arrs, ranges={"Rx": (0.0, 1.0)})
    with pytest.raises(DataError, match="max_violation"):
        Diagnoser(arrs, max_violation=1.5)


def test_hypothesis_compensation_by_hand():
    import sympy as sp

    from bondgraph.diagnosis import MAGNITUDE
    from bondgraph.elements import signal, t

    b = MAGNITUDE
    i, u = signal("i"), signal("U")
    r = u - 2 * i - 3 * sp.Derivative(i, t)
    # a bias b on i: i -> i - b, its derivative unchanged
    assert sp.expand(Hypothesis("i", "sensor", "i", "bias").faulty(r) - r) == 2 * b
    # a gain on U scales U (and would scale its derivatives)
    assert sp.expand(Hypothesis("U:gain", "actuator", "U", "gain").faulty(r) - r) == b * u


def test_healthy_runs_at_nominal_and_at_a_corner(motor):
    bg, dg = motor
    assert dg(_run(bg, [])).status == "healthy"
    corner = {"Ra": 8.13 * 1.05, "La": 0.085 * 0.95, "K": 0.043 * 1.05, "Jm": 0.03 * 0.95,
              "fm": 0.4 * 1.05}
    d = dg(_run(bg, [], params=corner))
    assert d.status == "healthy" and d.first_alarm_time is None and d.candidates == []


def test_actuator_offset_is_isolated(motor):
    # ARR1 (which reads the commanded U) is off by +3 V from the fault on; ARR2 is not.
    # Only ARR1 faults remain: a gain would give b U(t), a resistance b i(t), an inductance
    # b di/dt, none of them constant under the sine: the offset alone fits.
    bg, dg = motor
    d = dg(_run(bg, [ActuatorFault("U", offset=-3.0, at=T_FAULT)]))
    assert d.status == "isolated" and d.isolated == ["U"] and d.fired == ("ARR1",)
    best = d.best
    assert best.kind == "actuator" and best.estimate == pytest.approx(-3.0, abs=1e-6)
    assert best.bound[0] <= -3.0 <= best.bound[1]
    assert abs(d.onset_estimate - T_FAULT) <= 0.002  # the step time it fits
    assert d.first_alarm_time >= T_FAULT  # no alarm before the fault


def test_actuator_gain_is_isolated(motor):
    bg, dg = motor
    d = dg(_run(bg, [ActuatorFault("U", gain=0.8, at=T_FAULT)]))
    assert d.isolated == ["U:gain"]
    assert d.best.estimate == pytest.approx(-0.2, abs=1e-6)


def test_current_sensor_bias_is_isolated(motor):
    # i -> i + 1 A: ARR1 moves by Ra * 1 = 8.13 V, ARR2 by -K * 1 = -0.043 N m, twice its
    # threshold (about 0.002 |i| + 0.02 |omega| <= 0.02): both fire, and only a current
    # bias moves both by constants.
    bg, dg = motor
    d = dg(_run(bg, [SensorBias("i", 1.0, at=T_FAULT)]))
    assert d.isolated == ["i"] and set(d.fired) == {"ARR1", "ARR2"}
    assert d.best.estimate == pytest.approx(1.0, abs=1e-6)
    lo, hi = d.best.bound
    assert lo <= 1.0 <= hi
    # the guaranteed interval is the set-membership one: |r_k(b)| <= a_k on every sample
    # gives |b - 1| <= min over samples of a_1 / Ra: 0.05 Ra |i| / Ra at the smallest
    # current, here well under 0.1 A
    assert hi - lo < 0.2


def test_speed_sensor_bias_is_isolated(motor):
    # omega -> omega + 0.5: ARR2 moves by fm * 0.5 = 0.2 N m (10x its threshold), ARR1 by
    # K * 0.5 = 0.02 V (far inside); only a speed bias moves ARR2 by a constant and ARR1
    # by K/fm of it (fm: b omega is not constant; Jm, Jz, N: b domega/dt changes sign)
    bg, dg = motor
    d = dg(_run(bg, [SensorBias("omega", 0.5, at=T_FAULT)]))
    assert d.isolated == ["omega"]
    assert d.best.estimate == pytest.approx(0.5, abs=1e-6)


def test_resistance_change_is_isolated_and_estimated(motor):
    bg, dg = motor
    d = dg(_run(bg, [ParameterChange("Ra", factor=1.25, at=T_FAULT)]))
    assert d.isolated == ["Ra"] and d.best.kind == "parameter"
    assert d.best.estimate == pytest.approx(0.25 * 8.13, rel=1e-4)
    assert d.best.bound[0] <= 0.25 * 8.13 <= d.best.bound[1]


def test_two_faults_are_explained_as_a_pair(motor):
    # the offset explains ARR1, the speed bias ARR2 (and its K * 0.5 = 0.02 V on ARR1):
    # no single fault does, the pair U + omega does
    bg, dg = motor
    faults = [ActuatorFault("U", offset=-3.0, at=T_FAULT), SensorBias("omega", 0.5, at=T_FAULT)]
    d = dg(_run(bg, faults))
    assert not any(c.consistent and c.kind != "pair" for c in d.candidates)
    assert "U+omega" in _consistent(d) or "omega+U" in _consistent(d)
    pair = next(c for c in d.consistent if set(c.fault.split("+")) == {"U", "omega"})
    assert sorted(pair.estimates) == pytest.approx([-3.0, 0.5], abs=1e-3)
    assert all(c.bound is None for c in d.consistent)  # a pair's bound is never guaranteed


def test_an_unmodelled_disturbance_is_unexplained():
    # the plant has a 3 Hz load torque the model lacks: ARR2 oscillates at 3 Hz, which no
    # modelled fault (all constant, the command at 0.5 Hz) reproduces
    plant = tight_motor(load_torque=True)
    run = simulate(
        plant, 6.0,
        {"U": U_CMD, "Tl": lambda t: np.where(np.asarray(t) < T_FAULT, 0.0,
                                               0.3 * np.sin(6 * np.pi * np.asarray(t)))},
        1000.0,
    )
    data = {"t": run.t, "U": run.inputs["U"], "i": run.measured["i"],
            "omega": run.measured["omega"]}
    d = diagnose(tight_motor().arrs(), data, method="filter")
    assert d.status == "unexplained" and "ARR2" in d.fired
    assert d.isolated == [] and d.best is None


def test_an_effect_below_the_thresholds_is_not_reported(motor):
    # a stuck-at-zero-order question: the detector says nothing when nothing leaves a band
    bg, dg = motor
    d = dg(_run(bg, [ParameterChange("fm", factor=1.02, at=T_FAULT)]))
    assert d.status == "healthy"


def test_the_true_onset_is_never_read():
    # a run carries its faults; the same samples as a plain mapping do not: same verdict
    bg = flexible_shaft()
    run = _shaft_run(bg, [SensorBias("wl", 2.0, at=1.0)])
    data = {"t": run.t, "U": run.inputs["U"], **run.measured}
    dg = Diagnoser(bg.arrs(), method="filter")
    d_map, d_run = dg(data), dg(run)
    assert d_map.status == d_run.status == "isolated" and d_map.isolated == d_run.isolated
    assert d_map.best.estimate == d_run.best.estimate
    assert d_map.onset_estimate == d_run.onset_estimate


def test_non_physical_estimates_rule_a_hypothesis_out(motor):
    # a -3 V offset seen as a resistance change needs Ra + b with b = 3 / i: at small
    # currents that exceeds any physical Ra change; declared range 7-9 ohm rules Ra out
    bg, _ = motor
    dg = Diagnoser(bg.arrs(), method="exact", ranges={"Ra": (7.0, 9.0)})
    d = dg(_run(bg, [ActuatorFault("U", offset=-3.0, at=T_FAULT)]))
    ra = next(c for c in d.candidates if c.fault == "Ra")
    assert not ra.consistent


# ------------------------------------------------------------------ flexible shaft
@pytest.fixture(scope="module")
def shaft():
    bg = flexible_shaft()
    return bg, Diagnoser(bg.arrs(), method="filter")


def _shaft_run(bg, faults):
    return simulate(bg, 3.0, {"U": sine_command(6.0, 6.0, 1.0)}, 1000.0, faults=faults, seed=2)


def test_flexible_shaft_signature(shaft):
    # three ARRs: the mesh (ARR1), the shaft's compliance (ARR2: wm - wl - Cs d/dt of the
    # shaft torque), the two inertias together (ARR3); Cs is the only fault seen by ARR2
    # alone, so it is the only structurally isolable one
    _, dg = shaft
    sig = dg.arrs.signature
    assert sig.column("Cs") == (0, 1, 0) and sig.isolable["Cs"] == 1
    assert sig.column("wl") == (0, 1, 1)


@pytest.mark.parametrize(
    ("fault", "name", "value"),
    [
        # Cs doubled: only ARR2 sees Cs; the shaft torque's derivative varies under the sine
        (ParameterChange("Cs", factor=2.0, at=1.0), "Cs", 0.01),
        # the load-speed bias moves ARR2 by -2 (400x its bound 2e-3 + ...) and ARR3 by
        # fl * 2 = 0.004; the only (0, 1, 1) column is wl's
        (SensorBias("wl", 2.0, at=1.0), "wl", 2.0),
        # the drive delivers 1 V less: ARR1 only, a constant: the offset alone
        (ActuatorFault("U", offset=-1.0, at=1.0), "U", -1.0),
    ],
)
def test_flexible_shaft_faults_from_noisy_data(shaft, fault, name, value):
    bg, dg = shaft
    d = dg(_shaft_run(bg, [fault]))
    assert d.status == "isolated" and d.isolated == [name]
    # noisy data: the estimate within 1 %, the guaranteed interval holding the truth
    assert d.best.estimate == pytest.approx(value, rel=1e-2)
    assert d.best.bound[0] <= value <= d.best.bound[1]
    assert abs(d.onset_estimate - 1.0) <= 0.02
