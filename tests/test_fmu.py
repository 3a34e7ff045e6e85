"""The FMUs of issue 15: the residual generator (Co-Simulation) gives, through fmpy, what
``evaluate`` gives on the same samples; the plant (Model Exchange) gives ``simulate``'s
trajectory; parameters set at initialisation act; a bad input is an error status.

Each FMU is built once per module (gcc, the FMI headers of the installed fmpy)."""

from __future__ import annotations

import os
import shutil
import zipfile

import numpy as np
import pytest

if os.environ.get("CI") == "true":
    import fmpy  # CI installs the test extra: the FMU tests must run there
else:
    fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from bondgraph import ParameterChange, SensorBias, simulate
from bondgraph.cli import main
from bondgraph.evaluation import (
    evaluate,
    evaluate_expressions,
    exceeds,
    raw_inputs,
)
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.fmi import sensor_bound_scaling, write_arrs_fmu, write_plant_fmu
from codegen import FmuError, write_fmu
from codegen._source import step_layout

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and os.environ.get("CI") != "true",
                                reason="gcc is needed to build an FMU")

RTOL = 1e-12


def scaled_bounds(arrs, es):
    present = {p.name for p in es.params}
    return {p: v for p, v in sensor_bound_scaling(arrs).items() if p in present}


def input_signal(es, dt, raw):
    """fmpy's input array: one row per sample at k dt, as fmpy steps (k * output_interval)."""
    n = len(next(iter(raw.values())))
    sig = np.zeros(n, dtype=[("time", float)] + [(s, float) for s in es.signals])
    sig["time"] = np.arange(n) * dt
    for s in es.signals:
        sig[s] = raw[s]
    return sig


def run_fmu(path, es, dt, raw, **kw):
    """simulate_fmu, one communication step per sample; the rows after each doStep."""
    sig = input_signal(es, dt, raw)
    res = fmpy.simulate_fmu(str(path), stop_time=len(sig) * dt, output_interval=dt, input=sig,
                            **kw)
    assert len(res) == len(sig) + 1
    # the row at the start time is the first sample's, taken at initialisation
    return res[1:], res[0]


def close(a, b):
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


def check_outputs(es, rows, full, alarms_of):
    """Residuals, lows, highs (and a_*) to 1e-12, the alarms and the verdict exactly."""
    for kind, name in step_layout(es):
        if kind == "output":
            close(rows[name], full[name])
    alarms = list(es.alarms)
    clear = np.ones(len(rows), dtype=bool)
    for a in alarms:
        r, lo, hi = (full[n] for n in es.alarms[a])
        margin = np.minimum(np.abs(r - lo), np.abs(r - hi))
        clear &= margin > 1e-9 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    for a in alarms:
        np.testing.assert_array_equal(rows[f"alarm_{a}"][clear], alarms_of[a][clear])
    # the verdict from evaluate's alarms: how many, and 1 + the index of the first
    stack = np.array([alarms_of[a] for a in alarms])
    count = stack.sum(axis=0)
    first = np.where(count > 0, np.argmax(stack, axis=0) + 1, 0)
    np.testing.assert_array_equal(rows["alarm_count"][clear], count[clear])
    np.testing.assert_array_equal(rows["first_alarm"][clear], first[clear])


# ------------------------------------------------------------------------------ models
@pytest.fixture(scope="module")
def motor(tmp_path_factory):
    """Bounded, noisy sensors; a current-sensor bias at 0.6 s fires ARR1."""
    bg = dc_motor_joint(0.005, 0.01)
    run = simulate(bg, t_end=1.0, inputs={"U": 24.0}, rate=1000.0, seed=2,
                   faults=[SensorBias("i", 0.6, at=0.6)])
    arrs = bg.arrs()
    dt, est, es, raw = raw_inputs(arrs, run)
    path = write_fmu(es, tmp_path_factory.mktemp("motor"), est, dt=dt,
                     scaled=scaled_bounds(arrs, es))
    return arrs, run, dt, es, raw, path


@pytest.fixture(scope="module")
def motor3(motor, tmp_path_factory):
    """The same residual generator as an FMI 3.0 FMU (the same model C)."""
    arrs, _run, dt, es, _raw, _ = motor
    return write_fmu(es, tmp_path_factory.mktemp("motor3"), dt=dt, fmi=3,
                     scaled=scaled_bounds(arrs, es),
                     estimator=raw_inputs(arrs, motor[1])[1])


@pytest.fixture(scope="module")
def scara(tmp_path_factory):
    from robots.campaign import scara_system

    system = scara_system("paper")  # a robots.system.ScaraSystem, built once per process
    run = system.run([ParameterChange("Ra2", delta=2.0, at=0.5)], seed=1, t_end=1.0)
    dt, est, es, raw = raw_inputs(system.arrs, run)
    path = write_fmu(es, tmp_path_factory.mktemp("scara"), est, dt=dt,
                     scaled=scaled_bounds(system.arrs, es))
    return system.arrs, run, dt, es, raw, path


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    bg = dc_motor_joint(0.005, 0.01)
    return bg, write_plant_fmu(bg, tmp_path_factory.mktemp("plant"))


# ----------------------------------------------------------------- residual generator
def test_fmus_validate(motor, plant):
    assert validate_fmu(str(motor[-1])) == []
    assert validate_fmu(str(plant[1])) == []
    with zipfile.ZipFile(motor[-1]) as zf:
        names = set(zf.namelist())
    es = motor[3]
    assert {"modelDescription.xml", f"binaries/linux64/{es.name}.so",
            f"sources/{es.name}.c", f"sources/fmu_{es.name}.c", "sources/fmi2Functions.h",
            "sources/LICENSE-fmpy.txt"} <= names


def test_model_description(motor):
    es, path = motor[3], motor[-1]
    md = fmpy.read_model_description(str(path))
    by = {v.name: v for v in md.modelVariables}
    assert len({v.valueReference for v in md.modelVariables}) == len(md.modelVariables)
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(es.signals)
    for p in ("Ra", "Delta_Ra", "tau", "dt", "bound_i", "bound_omega"):
        assert (by[p].causality, by[p].variability) == ("parameter", "fixed")
    assert float(by["Ra"].start) == es.params[next(s for s in es.params if s.name == "Ra")]
    assert by["tau"].unit == "s" and float(by["dt"].start) == motor[2]
    assert by["zeta_i_d1"].causality == "calculatedParameter"
    assert by["alarm_ARR1"].type == "Boolean" and by["first_alarm"].type == "Integer"
    assert md.coSimulation is not None and md.defaultExperiment.stepSize == str(motor[2])


def test_motor_residuals_are_evaluate(motor):
    arrs, run, dt, es, raw, path = motor
    rows, first = run_fmu(path, es, dt, raw)
    _, full, _ = evaluate_expressions(arrs, run, method="filter", sampling="causal")
    ev = evaluate(arrs, run, method="filter", sampling="causal")
    check_outputs(es, rows, full, ev.alarms)
    assert rows["alarm_ARR1"][650:].any() and not rows["alarm_ARR1"][:600].any()
    for name in es.names:  # the start time's row: the first sample, the state not advanced
        assert first[name] == rows[name][0]


def test_parameters_at_initialisation(motor):
    arrs, run, dt, es, raw, path = motor
    # tau, a nominal value, and a sensor bound (its derivative bound follows, via tau)
    start = {"tau": 0.02, "Ra": 8.5, "bound_i": 0.008}
    rows, _ = run_fmu(path, es, dt, raw, start_values=start)
    bg2 = dc_motor_joint(0.008, 0.01)
    arrs2 = bg2.arrs()
    options = {"method": "filter", "tau": 0.02, "params": {"Ra": 8.5}}
    _, full, _ = evaluate_expressions(arrs2, run, **options)
    check_outputs(es, rows, full, evaluate(arrs2, run, **options).alarms)
    _, nominal, _ = evaluate_expressions(arrs, run, method="filter")
    assert np.max(np.abs(rows["lo_ARR1"] - nominal["lo_ARR1"])) > 1e-3  # it did change


def test_bad_input_and_step_are_error_status(motor, capfd):
    # fmpy's default logger prints the FMU's messages (its logger= argument is not used: the
    # callback it makes is freed after instantiation, fmpy 0.3.32 then crashes on a message)
    _, _, dt, es, raw, path = motor
    bad = {k: np.array(v, dtype=float) for k, v in raw.items()}
    bad["i"][300] = np.nan
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        run_fmu(path, es, dt, bad)
    assert "doStep: i is not finite (nan) at t = 0.3" in capfd.readouterr().out
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        fmpy.simulate_fmu(str(path), stop_time=0.01, output_interval=2 * dt,
                          input=input_signal(es, dt, raw)[:20])
    assert "is not the sample time" in capfd.readouterr().out
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        run_fmu(path, es, dt, {k: v[:5] for k, v in raw.items()},
                start_values={"Ra": float("nan")})
    # the process is intact and the FMU still runs on good samples
    rows, _ = run_fmu(path, es, dt, {k: v[:50] for k, v in raw.items()})
    assert np.isfinite(rows["r_ARR1"]).all()


def test_fixed_parameter_after_initialisation_is_refused(motor):
    from fmpy.fmi2 import FMU2Slave

    es, path = motor[3], motor[-1]
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[s] for s in es.signals], [1.0] * len(es.signals))
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException, match="fmi2SetReal"):
        fmu.setReal([vr["Ra"]], [9.0])
    fmu.setReal([vr["U"]], [2.0])  # an input may be set
    fmu.doStep(0.0, float(md.defaultExperiment.stepSize))
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)


def test_fmi3_is_fmi2(motor, motor3, capfd):
    arrs, run, dt, es, raw, _ = motor
    assert validate_fmu(str(motor3)) == []
    md = fmpy.read_model_description(str(motor3))
    assert md.fmiVersion == "3.0"
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(es.signals)
    start = {"tau": 0.02, "Ra": 8.5}
    rows, _ = run_fmu(motor3, es, dt, raw, start_values=start)
    options = {"method": "filter", "tau": 0.02, "params": {"Ra": 8.5}}
    _, full, _ = evaluate_expressions(arrs, run, **options)
    check_outputs(es, rows, full, evaluate(arrs, run, **options).alarms)
    bad = {k: np.array(v, dtype=float) for k, v in raw.items()}
    bad["omega"][10] = np.inf
    with pytest.raises(FMICallException, match="fmi3DoStep"):
        run_fmu(motor3, es, dt, bad)


def test_scara_residuals_are_evaluate(scara):
    arrs, run, dt, es, raw, path = scara
    assert validate_fmu(str(path)) == []
    rows, _ = run_fmu(path, es, dt, raw)
    _, full, _ = evaluate_expressions(arrs, run, method="filter", sampling="causal")
    check_outputs(es, rows, full,
                  evaluate(arrs, run, method="filter", sampling="causal").alarms)


def test_cli_targets(tmp_path, capsys):
    out = tmp_path / "gen"
    model = "examples/dc_motor.py:dc_motor_joint"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = os.path.join(root, model)
    assert main(["codegen", spec, "--target", "fmu", "--out", str(out), "--dt", "0.002"]) == 0
    assert main(["codegen", spec, "--target", "fmu-plant", "--out", str(out)]) == 0
    assert (out / "dc_motor_joint.fmu").is_file() and (out / "dc_motor_joint_plant.fmu").is_file()
    out3 = tmp_path / "gen3"
    assert main(["codegen", spec, "--target", "fmu", "--fmi", "3", "--out", str(out3)]) == 0
    assert fmpy.read_model_description(str(out3 / "dc_motor_joint.fmu")).fmiVersion == "3.0"
    assert main(["codegen", spec, "--target", "fmu-plant", "--fmi", "3", "--out", str(out3)]) == 2
    assert "FMI 3.0 export is not implemented" in capsys.readouterr().err
    # the CLI's set: exact sensors, no sampling-bound inputs, the ARRs as derived; a
    # parameter change at 0.2 s raises alarms (evaluate's rule on evaluate's outputs)
    bg = dc_motor_joint()
    run = simulate(bg, t_end=0.3, inputs={"U": lambda t: 24.0 * (t > 0.1)}, rate=500.0,
                   faults=[ParameterChange("Ra", delta=4.0, at=0.2)])
    arrs = bg.arrs()
    # tau: the CLI's default, 0.01 s (evaluate's default follows dt: 0.02 s at 500 Hz)
    options = {"method": "filter", "commute": False, "sampling_bound": False, "tau": 0.01}
    dt, _, es, raw = raw_inputs(arrs, run, commute=False, sampling_bound=False, tau=0.01)
    rows, _ = run_fmu(out / "dc_motor_joint.fmu", es, dt, raw)
    _, full, _ = evaluate_expressions(arrs, run, **options)
    alarms = {a: exceeds(*(full[n] for n in es.alarms[a])) for a in es.alarms}
    assert alarms["ARR1"].any()
    check_outputs(es, rows, full, alarms)
    with pytest.raises(FmuError, match="FMI version"):
        write_arrs_fmu(arrs, es, tmp_path, fmi=4)


# ------------------------------------------------------------------------------ plant
def test_plant_trajectory_is_simulate(plant):
    bg, path = plant
    faults = [ParameterChange("Ra", delta=2.0, at=0.5005), SensorBias("omega", 0.1, at=0.7005)]
    run = simulate(bg, t_end=1.0, inputs={"U": 24.0}, rate=1000.0, faults=faults, noise=False)
    # the faults as inputs switched at their times (a repeated time stamp: an event)
    t = [0.0, 0.5005, 0.5005, 0.7005, 0.7005, 1.0]
    sig = np.zeros(len(t), dtype=[("time", float), ("U", float), ("delta_Ra", float),
                                  ("bias_omega", float)])
    sig["time"] = t
    sig["U"] = 24.0
    sig["delta_Ra"] = [0, 0, 2.0, 2.0, 2.0, 2.0]
    sig["bias_omega"] = [0, 0, 0, 0, 0.1, 0.1]
    res = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=1e-3, input=sig,
                            relative_tolerance=1e-10, output=["i", "omega"])
    # the rows at the sample times (the events add rows; after them fmpy's grid is off by
    # rounding), the last row of a time twice (after the event)
    k = np.rint(res["time"] * 1000.0)
    on_grid = np.abs(res["time"] * 1000.0 - k) < 1e-6
    res, k = res[on_grid], k[on_grid]
    last = np.r_[k[1:] != k[:-1], True]
    res = res[last]
    np.testing.assert_array_equal(np.rint(res["time"] * 1000.0), np.arange(len(run.t)))
    measured = run.signals("measured")
    for s in ("i", "omega"):
        # simulate's solver: rtol 1e-8, atol 1e-10; CVode at 1e-10
        err = np.max(np.abs(res[s] - measured[s]))
        assert err <= 1e-6 * np.max(np.abs(measured[s])), (s, err)
    assert abs(res["omega"][800] - run.true["omega"][800] - 0.1) < 1e-6  # the bias


def splitmix(z):
    z = (z + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return z ^ (z >> 31)


def test_plant_noise_is_the_documented_stream(plant):
    path = plant[1]
    kw = {"stop_time": 0.2, "output_interval": 1e-3, "relative_tolerance": 1e-10,
          "output": ["i", "omega"]}
    clean = fmpy.simulate_fmu(str(path), start_values={"U": 24.0}, **kw)
    noisy = fmpy.simulate_fmu(str(path), start_values={"U": 24.0, "noise": True,
                                                       "noise_seed": 3}, **kw)
    again = fmpy.simulate_fmu(str(path), start_values={"U": 24.0, "noise": True,
                                                       "noise_seed": 3}, **kw)
    other = fmpy.simulate_fmu(str(path), start_values={"U": 24.0, "noise": True,
                                                       "noise_seed": 4}, **kw)
    np.testing.assert_array_equal(noisy["i"], again["i"])
    assert np.max(np.abs(noisy["i"] - other["i"])) > 1e-3
    # sample k of sensor j (i: 0, omega: 1): splitmix64(splitmix64(splitmix64(seed) ^ j) ^ k)
    for j, (s, bound) in enumerate((("i", 0.005), ("omega", 0.01))):
        k = np.rint(noisy["time"] / 1e-3).astype(int)
        z = [splitmix(splitmix(splitmix(3) ^ j) ^ int(kk)) for kk in k]
        expected = bound * (2.0 * np.array([(x >> 11) * 2.0**-53 for x in z]) - 1.0)
        np.testing.assert_allclose(noisy[s] - clean[s], expected, rtol=0, atol=1e-9)
        assert np.max(np.abs(noisy[s] - clean[s])) <= bound


def test_scara_plant_open_loop_is_simulate(tmp_path):
    from robots.campaign import scara_system

    sim = scara_system("paper").simulator  # the plant the campaign simulates (cached)
    path = write_plant_fmu(sim.graph, tmp_path)
    assert validate_fmu(str(path)) == []
    volts = {u: 1.0 for u in sim.input_names}  # open loop: the motor voltages held
    run = sim.run(t_end=0.2, inputs=volts, rate=1000.0, noise=False)
    res = fmpy.simulate_fmu(str(path), stop_time=0.2, output_interval=1e-3, start_values=volts,
                            relative_tolerance=1e-10, output=list(run.true))
    np.testing.assert_allclose(res["time"], run.t, rtol=0, atol=1e-12)
    for s, y in run.true.items():
        assert np.max(np.abs(res[s] - y)) <= 1e-6 * np.max(np.abs(y)), s


def test_write_target_fmu_and_the_square_by_hand(tmp_path):
    import sympy as sp

    from codegen import ExpressionSet, write_target

    x, k = sp.symbols("x k")
    es = ExpressionSet("sq", {"y": k * x**2}, {"x": [x]}, {k: 2.0})
    (path,) = write_target("fmu", es, tmp_path)
    assert path.name == "sq.fmu" and validate_fmu(str(path)) == []
    sig = np.zeros(4, dtype=[("time", float), ("x", float)])
    sig["time"] = np.arange(4) * 1e-3
    sig["x"] = 3.0  # a constant signal: the filter at steady state passes it as it is
    res = fmpy.simulate_fmu(str(path), stop_time=4e-3, output_interval=1e-3, input=sig,
                            start_values={"k": 0.5})
    np.testing.assert_allclose(res["y"], 0.5 * 9.0, rtol=1e-15)


def test_plant_equations_fmu_is_the_analytic_rl_circuit(tmp_path):
    import sympy as sp

    from codegen import PlantEquations
    from codegen import write_plant_fmu as write_equations_fmu

    # dx/dt = U - R x / L, i = x / L: i(t) = U/R (1 - exp(-R t / L)) from rest
    x, U, R, L = sp.symbols("x U R L")
    rl = PlantEquations("rl", [x], [U - R * x / L], {"i": x / L}, {"U": U},
                        {"R": 2.0, "L": 0.1}, {"i": 0.0})
    path = write_equations_fmu(rl, tmp_path)
    assert validate_fmu(str(path)) == []
    res = fmpy.simulate_fmu(str(path), stop_time=0.3, output_interval=1e-3,
                            start_values={"U": 5.0, "R": 4.0}, relative_tolerance=1e-10,
                            output=["i"])
    exact = 5.0 / 4.0 * (1.0 - np.exp(-4.0 * res["time"] / 0.1))
    np.testing.assert_allclose(res["i"], exact, rtol=0, atol=1e-7)
