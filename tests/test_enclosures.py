"""Thresholds hold over the whole parameter box, checked by brute force on simulated data.

For every ARR of every model of tests/box_models.py (and the SCARA): the true system is
simulated with its parameters at every vertex of the box and at random draws inside it, and
the ARRs are evaluated on the exact (noise-free) data with method "exact".  The simulator
integrates the model in integral causality, independently of the ARR derivation, so
max |r|/a <= 1 there is a check of the bound, and max |r|/a = 1 at the worst vertex a check
that it is exact.  One parameter moved 1 % of its bound beyond the worst vertex must alarm.
"""

from __future__ import annotations

import ctypes
import importlib.util
import itertools
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp
from box_models import MODELS, BoxModel, box_check, two_tanks

import codegen
from bondgraph import (
    GY,
    TF,
    BondGraph,
    De,
    DerivationError,
    Df,
    I,
    MSe,
    One,
    R,
    Uncertain,
    Zero,
    effort,
    flow,
    simulate,
    t,
)
from bondgraph.arr import ParameterBound, SensorBound, measure_conservativeness
from bondgraph.evaluation import (
    compile_arrs,
    evaluate_expressions,
    sampling_bounds,
    sampling_inputs,
)
from codegen.filters import StateVariableFilter

#: random draws per model (fewer for the crank, whose simulation is the slowest)
DRAWS = {"crank": 300}


@pytest.fixture(scope="module", params=sorted(MODELS))
def corner_sweep(request):
    model = MODELS[request.param]
    corners = model.corners()
    ratios, alarms = box_check(model, corners)
    return model, corners, ratios, alarms


def test_no_alarm_at_any_vertex_and_the_worst_vertex_attains_the_bound(corner_sweep):
    model, corners, ratios, alarms = corner_sweep
    assert len(corners) == 2 ** len(model.box)
    for j, arr in enumerate(model.arrs):
        assert ratios[:, j].max() <= 1.0, (model.name, arr.name, ratios[:, j].max())
        assert not alarms[:, j].any(), (model.name, arr.name)
        if arr.groups:  # exact: some vertex reaches the threshold (to rounding)
            assert arr.bound_method == "exact"
            assert ratios[:, j].max() == pytest.approx(1.0, abs=1e-9), (model.name, arr.name)


def test_no_alarm_on_random_draws_inside_the_box(corner_sweep):
    model = corner_sweep[0]
    n = DRAWS.get(model.name, 1000)
    ratios, alarms = box_check(model, model.draws(n, seed=1))
    assert ratios.max() <= 1.0, (model.name, ratios.max(axis=0))
    assert not alarms.any()


def test_one_parameter_one_percent_beyond_its_bound_alarms(corner_sweep):
    """From the worst vertex of each ARR, move each of its parameters 1 % of its bound out."""
    model, corners, ratios, _ = corner_sweep
    points, expect = [], []
    for j, arr in enumerate(model.arrs):
        for p in sorted({n for g in arr.groups for n in g.parameters}):
            u = model.box[p]
            # the worst vertex among those with p at an end the simulator can take
            ok = [k for k, c in enumerate(corners) if c[p] in (u.lower, u.upper)]
            k = max(ok, key=lambda k: ratios[k, j])
            out = dict(corners[k])
            out[p] = u.nominal + 1.01 * (out[p] - u.nominal)
            points.append(out)
            expect.append((j, arr.name, p))
    _, alarms = box_check(model, points)
    for row, (j, name, p) in enumerate(expect):
        assert alarms[row, j], (model.name, name, p)


def test_the_scara_over_its_motor_parameter_box():
    """SCARA: the 64 vertices of the five motor parameters, taken by all four joints at once
    (each ARR reads one joint's), and of the payload, and 16 random draws; 0.2 s of the
    task."""
    from robots.system import ScaraSystem

    system = ScaraSystem("paper")
    arrs = system.arrs
    box = {s.name: v for s, v in system.graph.parameters().items() if isinstance(v, Uncertain)}
    # exact data: the sensor error terms set to zero so that the parameter part is checked
    zeros = {str(s): 0.0 for a in arrs for s, m in a.bounds.items() if isinstance(m, SensorBound)}

    def check(points):
        ratios = np.zeros((len(points), len(arrs)))
        fired = np.zeros((len(points), len(arrs)), dtype=bool)
        for k, p in enumerate(points):
            run = system.simulator.run(
                0.2, system.controllers(), system.rate, params=p, seed=0,
                x0=system.initial_state(), rtol=1e-7, atol=1e-9, noise=False,
            )  # fmt: skip
            # exact data means the true signals: the encoders quantise even without noise
            # (3e-6 rad), which the zeroed sensor terms would not cover
            data = {"t": run.t, **run.inputs, **run.true}
            ev = arrs.evaluate(
                data, method="exact", params=zeros, derivatives=run.true_derivatives
            )
            ratios[k] = [ev.max_ratio(n) for n in arrs.names]
            fired[k] = [ev.fired()[n] for n in arrs.names]
        return ratios, fired

    names = ("Jm", "K", "La", "Ra", "fm")
    corners = []
    for *c, heavy in itertools.product((0, 1), repeat=len(names) + 1):
        # the arm's declared payload range is a sixth side of the box (0 or 1 kg)
        point = {"m_payload": box["m_payload"].upper if heavy else box["m_payload"].lower}
        for k in (1, 2, 3, 4):
            for n, side in zip(names, c, strict=True):
                u = box[f"{n}{k}"]
                point[f"{n}{k}"] = u.upper if side else max(u.lower, 1e-4)  # Jm > 0
        corners.append(point)
    # On the true signals the plant satisfies its ARRs to rounding (|r| ~ 1e-15 at nominal):
    # the bound is attained at a vertex and never exceeded beyond the alarm tolerance
    mismatch = 1e-9
    ratios, fired = check(corners)
    worst = ratios.max(axis=0)
    mech = [j for j, a in enumerate(arrs) if a.groups]
    assert worst.max() <= 1.0 + mismatch, worst
    assert np.allclose(worst[mech], 1.0, atol=1e-6), worst  # exact at a vertex
    assert not fired.any(), worst
    # one parameter of joint 2, 1 % of its bound beyond the worst vertex of its ARRs
    for arr_name, p in (("ARR2", "Ra2"), ("ARR2", "La2"), ("ARR10", "fm2"), ("ARR10", "Jm2")):
        j = arrs.names.index(arr_name)
        u = box[p]
        ok = [k for k, c in enumerate(corners) if c[p] in (u.lower, u.upper)]
        out = dict(corners[max(ok, key=lambda k: ratios[k, j])])
        out[p] = u.nominal + 1.01 * (out[p] - u.nominal)
        assert check([out])[1][0, j], (arr_name, p)
    rng = np.random.default_rng(0)
    draws = [
        {n: float(rng.uniform(max(u.lower, 1e-4), u.upper)) for n, u in box.items()}
        for _ in range(16)
    ]
    ratios, fired = check(draws)
    assert ratios.max() <= 1.0 and not fired.any()  # inside the box the margin covers it


# --- the two tanks: the exact bound against the first-order one -------------------------------


def test_two_tanks_first_order_bound_is_exceeded_where_the_exact_one_holds():
    """The outlet ARR p2 - sign(Q) Q^2/Cd2^2: d r/d Cd2 linearised gives 2 Delta/Cd2, the
    exact deviation of 1/Cd2^2 over Cd2 in [0.95, 1.05] Cd2_n is (1/0.95^2 - 1)/Cd2_n^2."""
    model = MODELS["two_tanks"]
    (out,) = [a for a in model.arrs if a.junction == "out"]
    Cd2, Qo = sp.Symbol("Cd2"), sp.Function("Qo")(t)
    factor = 1 / 0.95**2 - 1  # 0.1080: 2.16 Delta_rel, not 2
    a = out.numeric().subs(Qo, 1.0)
    assert float(a) == pytest.approx(factor / 8e-5**2, rel=1e-12)
    fo = BoxModel("fo", two_tanks, model.inputs, model.t_end, model.rate, model.x0)
    fo._cache["arrs"] = two_tanks().arrs(bounds="first-order")
    j = [a.junction for a in fo.arrs].index("out")
    ratios, alarms = box_check(fo, fo.corners())
    assert fo.arrs[j].first_order and fo.arrs[j].bound_method == "first-order"
    # the first-order bound is exceeded at the low vertex of Cd2 by the ratio of the factors
    assert ratios[:, j].max() == pytest.approx(factor / (2 * 0.05), rel=1e-6)  # 1.080
    assert alarms[:, j].any()
    assert float(sp.diff(out.residual, Cd2).subs({Cd2: 8e-5, Qo: 1.0})) > 0


# --- enclosures: measured conservativeness ----------------------------------------------------


def speed_only_motor() -> BondGraph:
    """The DC motor with its speed sensor alone: K enters as K and as 1/K (not monotone)."""
    bg = BondGraph("speed_only")
    for el in (
        MSe("U"),
        One("je"),
        R("Ra", Uncertain(8.13, 0.5)),
        I("La", Uncertain(0.085, 0.005)),
        GY("K", Uncertain(0.043, 0.004)),
        One("jm"),
        I("Jm", Uncertain(0.03, 0.003)),
        R("fm", Uncertain(0.4, 0.04)),
        TF("N", 30.0),
        One("jl"),
        I("Jz", 1.0),
        Df("omega"),
    ):
        bg.add(el)
    for a, b in [
        ("U", "je"), ("je", "Ra"), ("je", "La"), ("je", "K"), ("K", "jm"), ("jm", "Jm"),
        ("jm", "fm"), ("jm", "N"), ("N", "jl"), ("jl", "Jz"), ("jm", "omega"),
    ]:  # fmt: skip
        bg.connect(a, b)
    return bg


def test_enclosure_is_never_below_the_worst_case_and_its_ratio_is_reported():
    (arr,) = speed_only_motor().arrs()
    (group,) = arr.groups
    assert group.method == "enclosure" and arr.bound_method == "enclosure"
    assert set(group.parameters) == {"K", "Ra", "La", "Jm", "fm"}
    # brute force, independently of measure_conservativeness: random signal points, the
    # 3^5 grid of the box; the enclosure must lie above every grid value of |r_n - r|
    r = arr.residual.xreplace({k: v for k, v in arr.values.items() if k.name in ("N", "Jz")})
    atoms = sorted(r.atoms(sp.Derivative), key=str) + [sp.Function(n)(t) for n in ("U", "omega")]
    ys = [sp.Dummy() for _ in atoms]

    def plain(e):  # derivatives first, so that omega(t) inside them is not replaced alone
        e = e.xreplace(dict(zip(atoms[:-2], ys[:-2], strict=True)))
        return e.xreplace(dict(zip(atoms[-2:], ys[-2:], strict=True)))

    names = [n for n, *_ in group.box]
    f = sp.lambdify([sp.Symbol(n) for n in names] + ys, plain(r))
    a_f = sp.lambdify(ys, plain(arr.numeric(group.threshold)))
    grid = np.meshgrid(*[np.linspace(lo, hi, 3) for _, _, lo, hi in group.box], indexing="ij")
    grid = [g.reshape(-1, 1) for g in grid]
    nominal = [np.full((1, 1), nom) for _, nom, _, _ in group.box]
    rng = np.random.default_rng(3)
    pts = [rng.uniform(-2, 2, (1, 20)) for _ in ys]
    worst = np.max(np.abs(f(*nominal, *pts) - f(*grid, *pts)), axis=0)
    a = np.asarray(a_f(*[p.ravel() for p in pts]), dtype=float)
    assert np.all(a >= worst * (1 - 1e-12))
    ratios = a / worst
    measured = arr.conservativeness
    assert measured >= 1.0
    assert max(ratios) < 1.01 and measured < 1.01  # tight: K alone loses its correlation


def test_exact_groups_measure_one():
    arr = MODELS["rlc"].arrs[0]
    for g in arr.groups:
        assert measure_conservativeness(arr, g) == pytest.approx(1.0, abs=1e-9)
    assert arr.conservativeness == 1.0


def test_first_order_stays_available():
    bg = MODELS["dc_motor"].graph
    exact, first = bg.arrs(), bg.arrs(bounds="first-order")
    for a, b in zip(exact, first, strict=True):  # linear in every parameter: the same
        assert a.threshold == b.threshold and a.threshold_low == b.threshold_low
    with pytest.raises(DerivationError, match="bounds must be one of"):
        bg.arrs(bounds="second-order")


# --- structure: meaning carried by the bound symbols, relations without measurements -------


def test_sensors_named_i_and_i_d1_keep_their_own_bounds():
    """Two current sensors on one mesh, i (bound 0.01) and i_d1 (bound 0.2)."""
    bg = BondGraph("names")
    for el in (
        MSe("U"), One("j"), R("R1", Uncertain(2.0, 0.1)), I("L1", 0.5),
        Df("i", 0.01), Df("i_d1", 0.2),
    ):  # fmt: skip
        bg.add(el)
    for a, b in [("U", "j"), ("j", "R1"), ("j", "L1"), ("j", "i"), ("j", "i_d1")]:
        bg.connect(a, b)
    arrs = bg.arrs()
    meanings = {m: s for a in arrs for s, m in a.bounds.items()}
    z_i, z_i_d1 = meanings[SensorBound("i", 0)], meanings[SensorBound("i_d1", 0)]
    assert z_i.name == "zeta_i" and z_i_d1.name == "zeta_i_d1"
    for a in arrs:
        for s, m in a.bounds.items():
            if isinstance(m, SensorBound) and m.order == 0:
                assert a.values[s] == {"i": 0.01, "i_d1": 0.2}[m.sensor]
            if isinstance(m, SensorBound) and m.order == 1:
                assert s != z_i_d1
    assert meanings[ParameterBound(("R1",), sp.Symbol("R1"))].name == "Delta_R1"
    # numerically, by hand, with the filter's gain g1 = 2/(e tau) on derivative noise:
    # U - R1 i - L1 di/dt has a = 0.1 |F i| + 0.01 (R1 + 0.1) + 0.01 g1 L1 (the current's
    # error multiplied by the true R1, at worst 2.1); i - i_d1 has 0.01 + 0.2
    run = simulate(bg, 0.5, {"U": 2.0 * sp.sin(10 * t)}, 1000.0, seed=0)
    _, out, _ = evaluate_expressions(
        arrs, run, method="filter", tau=0.01, startup_bound=False, sampling_bound=False
    )
    g1 = 2 / (np.e * 0.01)
    filt_i = StateVariableFilter(0.01, 2).derivatives(run.t, run.measured["i"], 0)[0]
    hand = {
        frozenset({"U", "i"}): 0.1 * np.abs(filt_i) + 0.01 * (2.0 + 0.1) + 0.01 * g1 * 0.5,
        frozenset({"i", "i_d1"}): np.full(run.t.shape, 0.21),
    }
    assert {frozenset(a.signals) for a in arrs} == set(hand)
    for a in arrs:
        # the compiled bounds add only the residual's rounding bound, 1e-12 of its terms
        np.testing.assert_allclose(out[f"a_{a.name}"], hand[frozenset(a.signals)], rtol=1e-9)


def test_a_relation_between_inputs_alone_is_an_error_naming_them():
    """Two effort sources on one 0-junction with an effort sensor: E2 - E1 = 0."""
    bg = BondGraph("two_sources")
    for el in (MSe("E1"), MSe("E2"), Zero("n"), R("R1", 1.0), De("v")):
        bg.add(el)
    for a, b in [("E1", "n"), ("E2", "n"), ("n", "R1"), ("n", "v")]:
        bg.connect(a, b)
    with pytest.raises(DerivationError, match=r"inputs E1, E2 alone"):
        bg.arrs()


# --- the new threshold forms (Max/Min over vertices) in generated code -----------------------


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed for the C target")
def test_vertex_thresholds_in_generated_c_and_python(tmp_path):
    """The crank's torque ARR is a Max/Min over 8 vertices; with exact sensors its signals
    carry interpolation bounds: the C and Python targets give evaluate()'s bounds."""
    model = MODELS["crank"]
    arrs = model.arrs
    assert any(a.threshold.has(sp.Max) and a.threshold_low.has(sp.Min) for a in arrs)
    run = model.simulator.run(model.t_end, model.inputs, model.rate, seed=0)
    est = StateVariableFilter(0.025, 2)  # 10 sample periods at 400 Hz, the default
    # generated code filters its raw inputs: it takes a constant bound (the offline one)
    samp = sampling_bounds(arrs, run.t, run.signals(), causal=False)
    es = compile_arrs(arrs, {k: est.noise_gain(k) for k in range(2)}, sampling=list(samp))
    eps = sampling_inputs(arrs, list(samp))
    raw = {**run.signals(), **{eps[s]: np.full(run.t.shape, v) for s, v in samp.items()}}
    ins = [np.ascontiguousarray(raw[s], dtype=float) for s in es.signals]
    # generated code applies the laws to the filtered signals: evaluate() the same way
    ev = arrs.evaluate(run, method="filter", sampling="offline", commute=False)
    dt = 1.0 / model.rate

    (path,) = codegen.write_target("python", es, tmp_path, estimator=est)
    spec = importlib.util.spec_from_file_location("crank_py", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    got_py = module.evaluate_raw(dt, *ins)

    paths = codegen.write_target("c", es, tmp_path, estimator=est)
    (cfile,) = [p for p in paths if p.suffix == ".c"]
    lib = tmp_path / "libcrank.so"
    cmd = ["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-shared", "-fPIC", str(cfile)]
    subprocess.run([*cmd, "-o", str(lib), "-lm"], check=True)
    fn = getattr(ctypes.CDLL(str(lib)), f"{es.name}_eval_raw")
    fn.restype = ctypes.c_int
    n = len(run.t)
    got_c = {o: np.zeros(n) for o in es.names}
    ptr = ctypes.POINTER(ctypes.c_double)
    rc = fn(
        ctypes.c_size_t(n),
        ctypes.c_double(dt),
        *[a.ctypes.data_as(ptr) for a in ins],
        *[got_c[o].ctypes.data_as(ptr) for o in es.names],
    )
    assert rc == 0
    for got in (got_py, got_c):
        for a in arrs.names:
            np.testing.assert_allclose(got[f"hi_{a}"], ev.upper[a], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(got[f"lo_{a}"], ev.lower[a], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(got[f"r_{a}"], ev.residuals[a], rtol=1e-9, atol=1e-12)


# --- parameters inside functions of a law -------------------------------------------------


def _one_valve(name, **law):
    bg = BondGraph(name)
    for el in (MSe("U"), One("j"), R("V", **law), Df("q")):
        bg.add(el)
    for a, b in [("U", "j"), ("j", "V"), ("j", "q")]:
        bg.connect(a, b)
    return bg


K, N = sp.symbols("k N")
LAWS = {
    "exp": ({"effort_law": sp.exp(K * flow) - 1}, Uncertain(0.5, 0.4), "exact"),
    "sqrt": ({"flow_law": sp.sqrt(K * N) * effort}, Uncertain(0.5, 0.4), "exact"),  # N known
    "cos": ({"effort_law": sp.cos(K) * flow}, Uncertain(0.5, 0.4), "enclosure"),
    "square": (
        {"effort_law": flow / (1 + K**2)},
        Uncertain(0.1, lower=-0.3, upper=0.5),
        "enclosure",
    ),
}


@pytest.mark.parametrize("case", sorted(LAWS))
def test_law_parameters_against_a_grid(case):
    """A parameter k inside a law (monotone: exact at the ends; cos k, and k^2 over an
    interval across 0: interval arithmetic): the threshold against the worst of 2001 values
    of k at random flows, by brute force."""
    law, box, method = LAWS[case]
    params = {"k": box, "N": 3.0} if case == "sqrt" else {"k": box}
    (arr,) = _one_valve("valve", **law, params=params).arrs()
    assert arr.bound_method == method
    q, U = sp.Function("q")(t), sp.Function("U")(t)
    f = sp.lambdify((K, q, U), arr.residual.xreplace({N: 3.0}))
    a = sp.lambdify((q, U), arr.numeric())
    grid = np.linspace(box.lower, box.upper, 2001)
    for qv in np.random.default_rng(2).uniform(0.05, 3.0, 20):
        worst = np.max(np.abs(f(box.nominal, qv, 1.0) - f(grid, qv, 1.0)))
        bound = float(a(qv, 1.0))
        assert bound >= worst * (1 - 1e-12)
        if method == "exact":
            assert bound == pytest.approx(worst, rel=1e-9)
        else:
            assert bound <= 1.01 * worst  # the subdivided interval enclosure is tight
