"""BG-LFT: the expanded graph, and its ARRs against arr.py (bounds="first-order") and by hand."""

from __future__ import annotations

import random

import pytest
import sympy as sp

from bondgraph import (
    GY,
    TF,
    BondGraph,
    C,
    De,
    Df,
    I,
    MSe,
    MSf,
    One,
    R,
    Se,
    Uncertain,
    Zero,
    t,
)
from bondgraph.errors import BondGraphError
from bondgraph.graph import Graph
from bondgraph.lft import LFTError, LFTGraph, lft, lft_arrs

i, om, U, v, p, Q = (sp.Function(n)(t) for n in ("i", "omega", "U", "v", "p", "Q"))
di, dom, dv, dp = (sp.diff(x, t) for x in (i, om, v, p))
Ra, La, K, Jm, fm, N, Jz = sp.symbols("Ra La K Jm fm N Jz")
D = {n: sp.Symbol(f"Delta_{n}") for n in ("Ra", "La", "K", "Jm", "fm", "Jz", "N")}


def motor(Jz_value=1.0, fm_value=None, N_value=30.0, sensors=("i", "omega")) -> BondGraph:
    """The DC-motor joint of examples/dc_motor.py, with the parameters to vary."""
    fm_value = Uncertain(0.4, 0.04) if fm_value is None else fm_value
    bg = BondGraph("joint")
    for el in (
        MSe("U"),
        One("je"),
        R("Ra", Uncertain(8.13, 0.5)),
        I("La", Uncertain(0.085, 0.005)),
        GY("K", Uncertain(0.043, 0.004)),
        One("jm"),
        I("Jm", Uncertain(0.03, 0.03)),
        R("fm", fm_value),
        TF("N", N_value),
        One("jl"),
        I("Jz", Jz_value),
    ):
        bg.add(el)
    pairs = [("U", "je"), ("je", "Ra"), ("je", "La"), ("je", "K"), ("K", "jm"), ("jm", "Jm")]
    pairs += [("jm", "fm"), ("jm", "N"), ("N", "jl"), ("jl", "Jz")]
    for s, j in (("i", "je"), ("omega", "jm")):
        if s in sensors:
            bg.add(Df(s))
            pairs.append((j, s))
    for a, b in pairs:
        bg.connect(a, b)
    return bg


POSITIVE = "Ra La K Jm fm N Jz R1 L1 C1 V Rl Ct Delta_Rl"


def _plain(expr: sp.Expr, params: dict) -> sp.Expr:
    """Signals (and their derivatives) as real symbols, positive parameters as positive ones."""
    rep = {}
    for d in sorted(expr.atoms(sp.Derivative), key=lambda d: -d.derivative_count):
        rep[d] = sp.Symbol(f"{d.expr.func.__name__}_d{d.derivative_count}", real=True)
    expr = expr.xreplace(rep)
    fns = {
        f: sp.Symbol(f.func.__name__, real=True) for f in expr.atoms(sp.Function) if f.args == (t,)
    }
    expr = expr.xreplace(fns)
    pos = {s: sp.Symbol(s.name, positive=True) for s in expr.free_symbols if s.name in params}
    return expr.xreplace(pos)


def same(a: sp.Expr, b: sp.Expr, values: dict | None = None) -> bool:
    """``sympy.simplify(a - b) == 0``, with positive parameters (and values if given)."""
    a, b = sp.sympify(a), sp.sympify(b)
    if values:
        a, b = a.subs(values), b.subs(values)
    names = {s.name for s in (values or {})} | set(POSITIVE.split())
    return sp.simplify(_plain(a, dict.fromkeys(names)) - _plain(b, dict.fromkeys(names))) == 0


def by_junction(arrs):
    return {a.junction: a for a in arrs}


# --- the DC-motor joint ------------------------------------------------------------------------


def test_dc_motor_structure(dc_motor):
    g = lft(dc_motor)
    assert isinstance(g, LFTGraph) and isinstance(g, Graph)  # the data, not the methods
    g.validate()
    names = [w.name for w in g.inputs]
    assert names == ["w_Ra", "w_La", "w_K_port1", "w_K_port2", "w_Jm", "w_fm"]
    for w in g.inputs:
        assert isinstance(g[w.name], MSe)
        assert isinstance(g[w.junction], One)
        assert g[w.name].known and g[w.name].input_signal == w.name
    assert g.causality_of == {"Ra": "resistance", "fm": "resistance"}
    # nominal elements keep names and symbols, with their nominal values
    assert g["Ra"] == R("Ra", 8.13) and g["K"] == GY("K", 0.043) and g["N"] == TF("N", 30.0)
    assert g.input("w_Ra").uncertain == Uncertain(8.13, 0.5)
    assert [w.name for w in g.inputs_of("K")] == ["w_K_port1", "w_K_port2"]
    # the junction sits between je and Ra, the source on the junction
    assert {b.other("lft_Ra") for b in g.bonds_of("lft_Ra")} == {"je", "Ra", "w_Ra"}
    assert dc_motor.lft().inputs == g.inputs  # BondGraph.lft() is this function
    text = str(g)
    assert "w_Ra = delta_Ra * (Ra*f3(t))" in text and "lft_K_port2" in text
    assert "resistance of Ra" in text and "Uncertain(0.043, 0.004)" in text


def test_dc_motor_against_arr_and_hand(dc_motor):
    A = by_junction(dc_motor.arrs())
    L = by_junction(lft_arrs(dc_motor))
    hand_r = {
        "je": U - La * di - Ra * i - K * om,
        "jm": K * i - fm * om - (Jm + Jz / N**2) * dom,
    }
    hand_a = {
        "je": D["Ra"] * abs(i) + D["La"] * abs(di) + D["K"] * abs(om),
        "jm": D["K"] * abs(i) + D["fm"] * abs(om) + D["Jm"] * abs(dom),
    }
    numbers = {D["Ra"]: 0.5, D["La"]: 0.005, D["K"]: 0.004, D["Jm"]: 0.03, D["fm"]: 0.04}
    for j in ("je", "jm"):
        lf, ar = L[j], A[j]
        assert sp.simplify(lf.residual - ar.residual) == 0
        assert sp.simplify(lf.residual - hand_r[j]) == 0
        assert sp.simplify(lf.threshold - ar.threshold) == 0
        assert sp.simplify(lf.threshold - hand_a[j]) == 0
        assert same(lf.threshold_low, ar.threshold_low) and same(lf.threshold_high, lf.threshold)
        for sym, val in numbers.items():
            if sym in lf.values:
                assert lf.values[sym] == pytest.approx(val)
        assert not lf.first_order
    # w enters the sensed junction directly: c = -1 (or +1 for the GY's torque)
    assert L["je"].coefficients == {"w_Ra": {0: -1}, "w_La": {0: -1}, "w_K_port1": {0: -1}}
    assert L["jm"].coefficients["w_K_port2"] == {0: 1}
    assert L["jm"].z["w_Jm"] == Jm * dom and L["je"].z["w_La"] == La * di
    out = str(L["je"])
    assert "c[w_Ra] = -1;  z = Ra*i(t)" in out and "a = " in out


def test_uncertain_load_behind_the_gear():
    bg = motor(Jz_value=Uncertain(1.0, 0.1))
    lf = by_junction(lft_arrs(bg))["jm"]
    ar = by_junction(bg.arrs())["jm"]
    assert lf.coefficients["w_Jz"] == {0: -1 / N}  # Jz behind the gear: c = -1/N
    assert sp.simplify(lf.z["w_Jz"] - Jz * dom / N) == 0
    hand = D["K"] * abs(i) + D["fm"] * abs(om) + D["Jm"] * abs(dom) + D["Jz"] * abs(dom) / N**2
    assert same(lf.threshold, hand) and same(lf.threshold, ar.threshold)
    assert sp.simplify(lf.residual - ar.residual) == 0
    assert lf.values[D["Jz"]] == pytest.approx(0.1)


def test_uncertain_gear_ratio_groups_both_relations():
    """N in both TF relations: w_N_flow enters through d/dt, first order, and they group."""
    bg = motor(N_value=Uncertain(30.0, 1.0))
    g = lft(bg)
    assert [w.name for w in g.inputs_of("N")] == ["w_N_flow", "w_N_effort"]
    assert isinstance(g["lft_N_flow"], Zero) and isinstance(g["w_N_flow"], MSf)
    assert isinstance(g["lft_N_effort"], One)
    lf = by_junction(lft_arrs(bg))["jm"]
    ar = by_junction(bg.arrs(bounds="first-order"))["jm"]
    assert lf.coefficients["w_N_flow"] == {1: -Jz / N**2}
    assert lf.coefficients["w_N_effort"] == {0: 1 / N}
    # by hand: r2 = ... - Jz domega/dt / N^2, dr/dN * N = 2 Jz domega/dt / N^2
    assert same(lf.terms[N], 2 * Jz * dom / N**2)
    assert same(lf.threshold - ar.threshold, 0)
    assert lf.first_order and ar.first_order


def test_gyrator_deviation_grouped_in_one_arr():
    """Speed sensor only: K enters the one ARR through both ports; group before |.|."""
    bg = motor(sensors=("omega",))
    (lf,) = lft_arrs(bg)
    (ar,) = bg.arrs(bounds="first-order")
    assert sp.simplify(lf.residual - ar.residual) == 0
    torque = Jm * dom + Jz * dom / N**2 + fm * om  # K i, from the mechanical side
    hand_gK = -K * om + (Ra * torque + La * sp.diff(torque, t)) / K
    assert same(lf.terms[K], hand_gK)
    assert same(lf.threshold, ar.threshold)
    # grouping is tighter than summing the two ports' terms separately
    vals = {**lf.values, om: 40.0, dom: 5.0, sp.diff(om, t, 2): -3.0}
    grouped = float(lf.threshold.subs(vals))
    port_terms = [
        sum(c * sp.diff(lf.z[w], t, k) for k, c in lf.coefficients[w].items())
        for w in ("w_K_port1", "w_K_port2")
    ]
    loose = lf.threshold - D["K"] / K * sp.Abs(lf.terms[K])
    loose += sum(D["K"] / K * sp.Abs(x) for x in port_terms)
    assert grouped < float(loose.subs(vals))
    assert lf.first_order  # the current is computed through K: z depends on w


def test_asymmetric_interval():
    bg = motor(fm_value=Uncertain(0.4, lower=0.38, upper=0.5))
    lf = by_junction(lft_arrs(bg))["jm"]
    ar = by_junction(bg.arrs())["jm"]
    assert same(lf.threshold_low, ar.threshold_low) and same(lf.threshold_high, ar.threshold_high)
    assert same(lf.threshold, ar.threshold)
    # by hand: r_n = -delta_fm * (-fm omega) with delta_fm in [-0.05, 0.25]
    vals = {**lf.values, i: 2.0, om: 10.0, dom: 0.0}
    lo, hi = float(lf.threshold_low.subs(vals)), float(lf.threshold_high.subs(vals))
    k_term = 0.004 * 2.0
    assert lo == pytest.approx(-0.02 * 10.0 - k_term)
    assert hi == pytest.approx(0.1 * 10.0 + k_term)
    assert float(lf.threshold.subs(vals)) == pytest.approx(0.1 * 10.0 + k_term)


# --- circuits ---------------------------------------------------------------------------------


def rlc() -> BondGraph:
    bg = BondGraph("rlc")
    for el in (
        Se("V", Uncertain(12.0, 0.1)),
        One("j1"),
        R("R1", Uncertain(10.0, 0.5)),
        I("L1", Uncertain(0.1, 0.01)),
        Zero("n1"),
        C("C1", Uncertain(1e-3, 1e-4)),
        De("v"),
    ):
        bg.add(el)
    for a, b in [("V", "j1"), ("j1", "R1"), ("j1", "L1"), ("j1", "n1"), ("n1", "C1"), ("n1", "v")]:
        bg.connect(a, b)
    return bg


def test_rlc_with_capacitor_and_voltage_sensor():
    bg = rlc()
    g = lft(bg)
    g.validate()
    assert isinstance(g["lft_C1"], Zero) and isinstance(g["w_C1"], MSf)
    assert isinstance(g["lft_V"], One) and isinstance(g["w_V"], MSe)
    (lf,) = lft_arrs(bg)
    (ar,) = bg.arrs(bounds="first-order")
    R1, L1, C1, V = sp.symbols("R1 L1 C1 V")
    ddv = sp.diff(v, t, 2)
    hand_r = V - v - R1 * C1 * dv - L1 * C1 * ddv
    assert sp.simplify(lf.residual - hand_r) == 0 and sp.simplify(ar.residual - hand_r) == 0
    DC, DR, DL, DV = (sp.Symbol(f"Delta_{n}") for n in ("C1", "R1", "L1", "V"))
    hand_a = DV + DR * C1 * abs(dv) + DL * C1 * abs(ddv) + DC * abs(R1 * dv + L1 * ddv)
    assert same(lf.threshold, hand_a) and same(lf.threshold, ar.threshold)
    assert same(lf.threshold_low, ar.threshold_low)
    assert lf.coefficients["w_C1"] == {0: R1, 1: L1}
    # R1 C1 and L1 C1 are products of uncertain parameters: the bound is first order
    assert lf.first_order


def tank(bound: float = 0.2) -> BondGraph:
    """A 0-junction whose effort is measured, with an outlet R in conductance causality."""
    bg = BondGraph("tank")
    for el in (MSf("Q"), Zero("n"), R("Rl", Uncertain(2.0, bound)), C("Ct", 0.5), De("p")):
        bg.add(el)
    for a, b in [("Q", "n"), ("n", "Rl"), ("n", "Ct"), ("n", "p")]:
        bg.connect(a, b)
    return bg


def test_conductance_causality_exact_and_first_order():
    bg = tank()
    g = lft(bg)
    assert g.causality_of == {"Rl": "conductance"}
    assert isinstance(g["lft_Rl"], Zero) and isinstance(g["w_Rl"], MSf)
    assert g.input("w_Rl").parametrisation == "1/theta"
    (lf,) = lft_arrs(bg)
    (ar,) = bg.arrs()
    Rl, Ct, DRl = sp.symbols("Rl Ct Delta_Rl")
    hand_r = Q - p / Rl - Ct * dp
    assert sp.simplify(lf.residual - hand_r) == 0 and sp.simplify(ar.residual - hand_r) == 0
    # exact: 1/R - 1/R_n lies in [-D/(R(R+D)), D/(R(R-D))], so |r_n| <= D |p| / (R (R - D))
    assert same(lf.threshold, DRl * abs(p) / (Rl * (Rl - DRl)))
    # r_n = delta_(1/R) p / R: the low end is -D p/(R(R+D)) for p > 0, D p/(R(R-D)) for p < 0
    low = -DRl * (abs(p) + p) / (2 * Rl * (Rl + DRl)) - DRl * (abs(p) - p) / (2 * Rl * (Rl - DRl))
    assert same(lf.threshold_low, low)
    assert not lf.first_order
    # arr.py bounds the deviation of 1/R exactly too: the same interval, numerically
    assert not ar.first_order
    for pv in (3.0, -3.0):
        at = {p: pv}
        lf_vals = {Rl: 2.0, DRl: 0.2, **at}
        for mine, theirs in [
            (ar.threshold, lf.threshold),
            (ar.threshold_low, lf.threshold_low),
            (ar.threshold_high, lf.threshold_high),
        ]:
            got = float(mine.xreplace({k: sp.Float(v) for k, v in ar.values.items()}).subs(at))
            assert got == pytest.approx(float(theirs.subs(lf_vals)), rel=1e-12)
    # the first-order form differentiates 1/R once: D |p| / R^2, smaller by (R - D)/R
    (lf1,) = lft_arrs(bg, conductance="first_order")
    assert same(lf1.threshold, DRl * abs(p) / Rl**2)
    # the exact bound is attained at the corner R = R_n - D of the box
    vals = {p: 3.0, Rl: 2.0, DRl: 0.2}
    r_at_corner = float((p / Rl - p / (Rl - DRl)).subs(vals))  # r_n when the true R is 1.8
    assert abs(r_at_corner) == pytest.approx(float(lf.threshold.subs(vals)))
    assert abs(r_at_corner) > float(lf1.threshold.subs(vals))


def test_full_residual_reproduces_the_uncertain_model():
    """Setting w_i = delta_i z_i in the expanded ARR gives the ARR with theta_n (1 + delta)."""
    bg = motor(Jz_value=Uncertain(1.0, 0.1))
    for lf, ar in zip(lft_arrs(bg), bg.arrs(), strict=True):
        deltas = {}
        rep = {}
        for name, z in lf.z.items():
            w = lft(bg).input(name)
            dsym = deltas.setdefault(w.parameter, sp.Symbol(f"delta_{w.parameter}"))
            rep[sp.Function(name)(t)] = dsym * z
        full = lf.full_residual.subs(rep).doit()
        true = ar.residual.subs({s: s * (1 + d) for s, d in deltas.items()})
        assert sp.simplify(full - true) == 0


# --- errors and corner cases ------------------------------------------------------------------


def test_no_uncertainty_is_its_own_nominal_graph():
    bg = BondGraph("plain")
    for el in (MSe("U"), One("j"), R("R1", 2.0), Df("i")):
        bg.add(el)
    for a, b in [("U", "j"), ("j", "R1"), ("j", "i")]:
        bg.connect(a, b)
    g = lft(bg)
    assert g.inputs == () and len(g.bonds) == 3 and "no uncertain parameter" in str(g)
    (a,) = lft_arrs(bg)
    assert a.threshold == 0 and a.terms == {}


def test_name_clash_gets_a_suffix():
    bg = BondGraph("clash")
    for el in (MSe("U"), One("j"), R("R1", Uncertain(2.0, 0.1)), Df("i"), R("w_R1", 1.0)):
        bg.add(el)
    for a, b in [("U", "j"), ("j", "R1"), ("j", "i"), ("j", "w_R1")]:
        bg.connect(a, b)
    g = lft(bg)
    assert [w.name for w in g.inputs] == ["w_R1_2"]
    g.validate()


def test_errors_name_the_element():
    with pytest.raises(LFTError, match=r"'Rl'.*unbounded"):
        lft_arrs(tank(bound=2.5))
    with pytest.raises(BondGraphError, match="conductance"):
        lft_arrs(tank(), conductance="maybe")


def test_sensor_bounds_as_in_arr_py():
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint(current_bound=0.01, speed_bound=0.1)
    for lf, ar in zip(lft_arrs(bg), bg.arrs(), strict=True):
        assert same(lf.threshold, ar.threshold)
        assert {k: v for k, v in lf.values.items() if k.name.startswith("zeta")} == {
            k: v for k, v in ar.values.items() if k.name.startswith("zeta")
        }


def test_numeric_agreement_at_random_points():
    bg = motor(Jz_value=Uncertain(1.0, 0.1), sensors=("omega",))
    (lf,) = lft_arrs(bg)
    (ar,) = bg.arrs(bounds="first-order")
    rng = random.Random(0)
    syms = [om, dom, sp.diff(om, t, 2), U]
    for _ in range(5):
        pt = {s: rng.uniform(-50, 50) for s in syms}
        a1 = float(lf.threshold.subs(lf.values).subs(pt))
        a2 = float(ar.threshold.subs(ar.values).subs(pt))
        assert a1 == pytest.approx(a2, rel=1e-12)
