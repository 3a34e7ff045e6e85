"""The alarm rule at r = a, the filter's bounds with exact sensors, tau against the rate."""

from __future__ import annotations

import importlib.util
import itertools

import numpy as np
import pytest
import sympy as sp
from box_models import two_tanks

import codegen
from bondgraph import (
    BondGraph,
    C,
    DataError,
    De,
    Df,
    I,
    MSe,
    One,
    R,
    Simulator,
    Uncertain,
    Zero,
    simulate,
    t,
)
from bondgraph.evaluation import (
    ALARM_RTOL,
    compile_arrs,
    default_tau,
    evaluate_expressions,
    exceeds,
    sampling_bounds,
    sampling_inputs,
)
from codegen.filters import StateVariableFilter


def mass_spring_damper() -> BondGraph:
    """Force on a mass, a damper and a spring; velocity and spring force sensed exactly."""
    bg = BondGraph("msd")
    for el in (
        MSe("F"),
        One("j"),
        I("m", Uncertain(2.0, rel=0.1)),
        R("b", Uncertain(0.5, rel=0.1)),
        Zero("n"),
        C("k", Uncertain(0.01, rel=0.1)),
        Df("v"),
        De("fs"),
    ):
        bg.add(el)
    for a, b in [("F", "j"), ("j", "m"), ("j", "b"), ("j", "n"), ("n", "k"), ("j", "v")]:
        bg.connect(a, b)
    bg.connect("n", "fs")
    return bg


MSD = mass_spring_damper()
CORNERS = [
    {"m": 2.0 * (1 + sm * 0.1), "b": 0.5 * (1 + sb * 0.1), "k": 0.01 * (1 + sk * 0.1)}
    for sm, sb, sk in itertools.product((-1, 1), repeat=3)
]


def test_exceeds_by_hand():
    lo, hi = np.array([-2.0, -2.0, -2.0, 0.0]), np.array([1.0, 1.0, 1.0, 0.0])
    r = np.array([1.0 + 1e-12, 1.0 + 3e-9, -2.0 - 1e-10, 1e-300])
    # tolerance 1e-9 * max(|lo|, |hi|) = 2e-9: only the second exceeds; a zero bound has none
    assert exceeds(r, lo, hi).tolist() == [False, True, False, True]
    assert ALARM_RTOL == 1e-9


def test_exact_data_at_every_vertex_raise_no_alarm_and_attain_the_bound():
    """Method "exact" on the simulated MSD at its 8 vertices: |r|/a reaches 1 (to 1e-9)
    where the vertex is the worst case, and no sample alarms."""
    arrs = MSD.arrs()
    sim = Simulator(MSD)
    worst = dict.fromkeys(arrs.names, 0.0)
    for p in CORNERS:
        run = sim.run(3.0, {"F": sp.sin(2 * t)}, 1000.0, params=p)
        ev = arrs.evaluate(run, method="exact")
        for n in arrs.names:
            assert not ev.alarms[n].any(), (p, n)
            worst[n] = max(worst[n], ev.max_ratio(n))
    for n, w in worst.items():
        assert 1.0 - 1e-9 <= w <= 1.0, (n, w)


@pytest.mark.parametrize("params", [{}, *CORNERS], ids=["nominal"] + [f"v{k}" for k in range(8)])
def test_filter_with_exact_sensors_holds_from_the_first_sample(params):
    """The run starts from rest with a step of force: the start-up where exact sensors
    alarmed (|r|/a 3.2 on the spring ARR at 1 ms, nominal parameters)."""
    arrs = MSD.arrs()
    run = simulate(MSD, 1.0, {"F": 1.0}, 1000.0, params=params)
    ev = arrs.evaluate(run, method="filter")
    for n in arrs.names:
        assert not ev.alarms[n].any(), (n, ev.max_ratio(n))


def test_without_the_sampling_bound_the_start_up_alarms():
    arrs = MSD.arrs()
    run = simulate(MSD, 1.0, {"F": 1.0}, 1000.0)
    _, out, _ = evaluate_expressions(arrs, run, method="filter", sampling_bound=False)
    (spring,) = [a.name for a in arrs if "fs" in a.signals and "F" not in a.signals]
    r, a = out[f"r_{spring}"], out[f"a_{spring}"]
    assert np.max(np.abs(r[1:5]) / a[1:5]) > 2  # the interpolation error, uncovered
    # the bound: the second differences of fs (a parabola from rest: fs'' = F/(m k) dt^2)
    eps = sampling_bounds(arrs, run.t, run.signals(), causal=False)["fs"]
    assert eps == pytest.approx(2 * np.max(np.abs(np.diff(run.measured["fs"], 2))) / 8)


def test_default_tau_follows_the_rate_and_a_short_tau_is_refused():
    bg = two_tanks()
    arrs = bg.arrs()
    run = simulate(
        bg, 60.0, {"Qp": 1e-4}, 10.0, x0={"q_C1": 0.05 * 2.0, "q_C2": 0.05 * 1.0}, seed=0
    )
    assert default_tau(0.1) == pytest.approx(1.0)
    with pytest.raises(DataError, match=r"tau = 0.01 s is 0.1 sample periods.*10 Hz"):
        arrs.evaluate(run, method="filter", tau=0.01)
    a = arrs.evaluate(run, method="filter")
    b = arrs.evaluate(run, method="filter", tau=1.0)
    for n in arrs.names:
        np.testing.assert_array_equal(a.thresholds[n], b.thresholds[n])


def test_generated_code_carries_the_sampling_bound(tmp_path):
    """DC motor driven by a sweep: U's interpolation bound enters as the raw input eps_U,
    and the Python target gives evaluate()'s bounds."""
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint(current_bound=0.005, speed_bound=0.01)
    arrs = bg.arrs()
    run = simulate(bg, 0.5, {"U": 24 * sp.sin(2 * sp.pi * 5 * t)}, 1000.0, seed=0)
    # generated code filters its raw inputs: it takes a constant bound (the offline one)
    samp = sampling_bounds(arrs, run.t, run.signals(), causal=False)
    assert set(samp) == {"U"}  # the sensors carry bounds of their own
    est = StateVariableFilter(0.01, 2)
    es = compile_arrs(arrs, {k: est.noise_gain(k) for k in range(2)}, sampling=["U"])
    eps = sampling_inputs(arrs, ["U"])["U"]
    assert eps == "eps_U" and eps in es.signals
    raw = {**run.signals(), eps: np.full(run.t.shape, samp["U"])}
    (path,) = codegen.write_target("python", es, tmp_path, estimator=est)
    spec = importlib.util.spec_from_file_location("sampling_py", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    got = module.evaluate_raw(0.001, *[np.ascontiguousarray(raw[s]) for s in es.signals])
    ev = arrs.evaluate(run, method="filter", tau=0.01, sampling="offline")
    for n in arrs.names:
        np.testing.assert_allclose(got[f"hi_{n}"], ev.upper[n], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got[f"lo_{n}"], ev.lower[n], rtol=1e-9, atol=1e-12)
