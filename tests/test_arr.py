"""ARR derivation and BG-LFT thresholds, each against a derivation written out by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER

from bondgraph import (
    MTF,
    TF,
    BondGraph,
    C,
    De,
    DerivationError,
    Df,
    I,
    MSe,
    MSf,
    One,
    R,
    Uncertain,
    Zero,
    effort,
    signal,
    simulate,
    t,
)

F = sp.Function


def y(name, order=0):
    f = F(name)(t)
    return f if order == 0 else sp.Derivative(f, (t, order))


def build(name, elements, bonds):
    bg = BondGraph(name)
    for el in elements:
        bg.add(el)
    for a, b in bonds:
        bg.connect(a, b)
    return bg


def same_up_to_sign(a, b):
    return sp.simplify(a - b) == 0 or sp.simplify(a + b) == 0


def numeric(expr, values):
    """Bounds substituted; derivative noise bounds 0 (exact derivatives)."""
    zeros = {z: 0 for z in expr.free_symbols if z.name.startswith("zeta_") and "_d" in z.name}
    return sp.simplify(expr.xreplace({k: sp.Float(v) for k, v in values.items()}).xreplace(zeros))


def close(a, b, rel=1e-12, trials=5):
    """a == b at random values of their signals and derivatives (a second, numeric check)."""
    rng = np.random.default_rng(0)
    both = sp.Add(a, b, evaluate=False)
    atoms = sorted(both.atoms(sp.Derivative), key=str)
    atoms += sorted(both.atoms(sp.core.function.AppliedUndef), key=str)
    for _ in range(trials):
        dummies = {x: sp.Dummy() for x in atoms}
        vals = {d: float(rng.uniform(0.1, 2.0)) for d in dummies.values()}
        fa = float(a.xreplace(dummies).subs(vals))
        fb = float(b.xreplace(dummies).subs(vals))
        if abs(fa - fb) > rel * max(abs(fa), abs(fb), 1e-300):
            return False
    return True


# --- the DC-motor joint (bondgraph.examples.dc_motor) -----------------------------------


def test_dc_motor_residuals_by_hand(dc_motor):
    arrs = dc_motor.arrs()
    assert len(arrs) == 2 and arrs.names == ("ARR1", "ARR2")
    _U, Ra, La, K, Jm, fm, N, Jz = sp.symbols("U Ra La K Jm fm N Jz")
    i, w = y("i"), y("omega")
    r1 = y("U") - La * y("i", 1) - Ra * i - K * w
    r2 = K * i - fm * w - (Jm + Jz / N**2) * y("omega", 1)
    assert arrs[0].junction == "je" and same_up_to_sign(arrs[0].residual, r1)
    assert arrs["ARR2"].junction == "jm" and same_up_to_sign(arrs["ARR2"].residual, r2)
    assert arrs[0].signals == ("U", "i", "omega")
    assert arrs[1].derivative_orders == {"i": 0, "omega": 1}


def test_dc_motor_thresholds_by_hand(dc_motor):
    arrs = dc_motor.arrs()
    i, w = y("i"), y("omega")
    # a1 = dRa |i| + dLa |di/dt| + dK |omega|; a2 = dK |i| + dfm |omega| + dJm |domega/dt|
    a1 = 0.5 * sp.Abs(i) + 0.005 * sp.Abs(y("i", 1)) + 0.004 * sp.Abs(w)
    a2 = 0.004 * sp.Abs(i) + 0.04 * sp.Abs(w) + 0.03 * sp.Abs(y("omega", 1))
    for arr, hand in zip(arrs, (a1, a2), strict=True):
        got = numeric(arr.threshold, arr.values)
        assert sp.simplify(got - hand) == 0, (got, hand)
        assert sp.simplify(numeric(arr.threshold_high, arr.values) - hand) == 0
        assert sp.simplify(numeric(arr.threshold_low, arr.values) + hand) == 0
        assert not arr.first_order


def test_dc_motor_measurement_terms():
    """Erratum 8 (docs/scara.md): Ra zeta_i + La zeta_di + K zeta_w and K zeta_i + fm zeta_w +
    J zeta_dw, each
    coefficient at its worst over the parameter box (the true Ra multiplies the current's
    error): (Ra + Delta_Ra) zeta_i, ... (docs/thresholds.md, section 3)."""
    from bondgraph.examples.dc_motor import dc_motor_joint

    arrs = dc_motor_joint(current_bound=0.005, speed_bound=0.01).arrs()
    Ra, La, K, Jm, fm, N, Jz = sp.symbols("Ra La K Jm fm N Jz")
    dRa, dLa, dK, dJm, dfm = sp.symbols("Delta_Ra Delta_La Delta_K Delta_Jm Delta_fm")
    zi, zdi, zw, zdw = sp.symbols("zeta_i zeta_i_d1 zeta_omega zeta_omega_d1")
    base = dc_motor_joint().arrs()
    extra1 = sp.expand(arrs[0].threshold - base[0].threshold)
    extra2 = sp.expand(arrs[1].threshold - base[1].threshold)
    hand1 = (Ra + dRa) * zi + (La + dLa) * zdi + (K + dK) * zw
    hand2 = (K + dK) * zi + (fm + dfm) * zw + (Jm + dJm + Jz / N**2) * zdw
    assert sp.simplify(extra1 - hand1) == 0
    assert sp.simplify(extra2 - hand2) == 0
    assert arrs[0].values[zi] == 0.005 and arrs[0].values[zw] == 0.01


def test_dc_motor_signature(dc_motor):
    sig = dc_motor.arrs().signature
    r1 = {"Ra", "La", "K", "i", "omega", "U"}
    r2 = {"K", "Jm", "fm", "i", "omega", "N", "Jz"}  # N and Jz too: they are in r2
    assert set(sig.sensitive_to("ARR1")) == r1
    assert set(sig.sensitive_to("ARR2")) == r2
    assert all(sig.detectable.values())
    # two ARRs only: pairs of faults share a signature (erratum 12, docs/scara.md): none isolable
    assert not any(sig.isolable.values())
    assert sig.isolate({"ARR1": True, "ARR2": True}) == ["K", "i", "omega"]
    assert sig.isolate(["ARR2"]) == ["Jm", "Jz", "N", "fm"]
    assert sig.isolate({"ARR1": False, "ARR2": False}) == []
    text = sig.table()
    assert text.splitlines()[0].split() == [
        "U",
        "Ra",
        "La",
        "K",
        "Jm",
        "fm",
        "N",
        "Jz",
        "i",
        "omega",
    ]
    assert sig.to_latex().startswith(r"\begin{array}")


def test_arrs_display(dc_motor):
    arrs = dc_motor.arrs()
    assert arrs[0]._repr_latex_().startswith("$\\displaystyle \\begin{aligned} r_")
    assert "\\frac{d}{d t} i{\\left(t \\right)}" in arrs[0].to_latex()
    assert "ARR1 (on je): r = " in str(arrs)
    with pytest.raises(KeyError, match="no ARR named 'ARR9'"):
        arrs["ARR9"]


# --- BG-LFT numerically: the bound holds inside the box, is reached at its corners ------


def _motor(params):
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint()
    return bg, simulate(bg, 1.5, {"U": 24.0}, 1000.0, params=params)


def test_bound_holds_for_parameters_drawn_inside_the_box():
    bg, _ = _motor({})
    arrs = bg.arrs()
    rng = np.random.default_rng(1)
    for _ in range(8):
        draw = {
            "Ra": rng.uniform(7.63, 8.63),
            "La": rng.uniform(0.080, 0.090),
            "K": rng.uniform(0.039, 0.047),
            "Jm": rng.uniform(0.005, 0.06),
            "fm": rng.uniform(0.36, 0.44),
        }
        run = simulate(bg, 1.5, {"U": 24.0}, 1000.0, params=draw)
        ev = arrs.evaluate(run, method="exact")
        for name in arrs.names:
            assert ev.max_ratio(name) <= 1.0 + 1e-9
            assert not ev.alarms[name][1:].any()


def test_bound_is_reached_at_the_corners_and_never_exceeded():
    bg, _ = _motor({})
    arrs = bg.arrs()
    worst1 = 0.0
    for dR, dL, dK in itertools.product((-1, 1), repeat=3):
        params = {"Ra": 8.13 + 0.5 * dR, "La": 0.085 + 0.005 * dL, "K": 0.043 + 0.004 * dK}
        ev = arrs.evaluate(simulate(bg, 1.5, {"U": 24.0}, 1000.0, params=params), method="exact")
        ratio = ev.max_ratio("ARR1", start=0.001)
        assert ratio <= 1.0 + 1e-7
        worst1 = max(worst1, ratio)
    assert worst1 == pytest.approx(1.0, abs=1e-7)
    worst2 = 0.0
    for dK, dJ, dF in itertools.product((-1, 1), repeat=3):
        params = {
            "K": 0.043 + 0.004 * dK,
            "Jm": 0.03 + 0.03 * (dJ + 1) / 2 + 0.03 * (dJ < 0) * -0.999,
            "fm": 0.4 + 0.04 * dF,
        }
        ev = arrs.evaluate(simulate(bg, 1.5, {"U": 24.0}, 1000.0, params=params), method="exact")
        ratio = ev.max_ratio("ARR2", start=0.001)
        assert ratio <= 1.0 + 1e-7
        worst2 = max(worst2, ratio)
    assert worst2 > 0.99


def test_parameter_outside_its_bound_fires_the_alarm():
    bg, _ = _motor({})
    arrs = bg.arrs()
    run = simulate(bg, 1.5, {"U": 24.0}, 1000.0, params={"Ra": 8.13 + 1.5})
    ev = arrs.evaluate(run, method="exact")
    assert ev.fired(start=0.01)["ARR1"]
    assert not ev.fired()["ARR2"]


# --- other graphs ----------------------------------------------------------------------


def test_two_tank_benchmark_by_hand():
    """Pump -> tank 1 -> valve V12 -> tank 2 -> outlet valve V2; level and flow sensors."""
    Cd12, Cd2 = sp.symbols("Cd12 Cd2")
    e = effort
    bg = build(
        "two_tank",
        [
            MSf("Qp"),
            Zero("t1"),
            C("C1", Uncertain(0.05, rel=0.05)),
            De("p1"),
            One("v12"),
            R(
                "V12",
                flow_law=Cd12 * sp.sign(e) * sp.sqrt(sp.Abs(e)),
                params={"Cd12": Uncertain(1e-4, rel=0.1)},
            ),
            Zero("t2"),
            C("C2", Uncertain(0.05, rel=0.05)),
            De("p2"),
            One("out"),
            R("V2", flow_law=Cd2 * sp.sqrt(e), params={"Cd2": Uncertain(8e-5, rel=0.1)}),
            Df("Qo"),
        ],
        [
            ("Qp", "t1"),
            ("t1", "C1"),
            ("t1", "p1"),
            ("t1", "v12"),
            ("v12", "V12"),
            ("v12", "t2"),
            ("t2", "C2"),
            ("t2", "p2"),
            ("t2", "out"),
            ("out", "V2"),
            ("out", "Qo"),
        ],
    )
    arrs = bg.arrs()
    C1, C2 = sp.symbols("C1 C2")
    p1, p2, Qo = y("p1"), y("p2"), y("Qo")
    q12 = Cd12 * sp.sign(p1 - p2) * sp.sqrt(sp.Abs(p1 - p2))
    hand = {
        "t1": y("Qp") - C1 * y("p1", 1) - q12,  # tank 1 mass balance
        "t2": q12 - C2 * y("p2", 1) - Qo,  # tank 2 mass balance, outflow measured
        "out": p2 - Qo**2 / Cd2**2,  # outlet valve law against the measured outflow
    }
    assert len(arrs) == 3
    for arr in arrs:
        assert same_up_to_sign(arr.residual, hand[arr.junction]), (arr.junction, arr.residual)
    out = next(a for a in arrs if a.junction == "out")
    # Cd2 enters as 1/Cd2^2, monotone: the exact bound sits at the low end Cd2 = 0.9 Cd2_n,
    # a_out = (1/(0.9 Cd2)^2 - 1/Cd2^2) Qo^2 (2.35 Delta/Cd2, not the first-order 2)
    assert not out.first_order and out.bound_method == "exact"
    got = numeric(out.threshold, out.values)
    assert close(got, (1 / 0.81 - 1) * Qo**2 / sp.Float(8e-5) ** 2)
    (fo,) = [a for a in bg.arrs(bounds="first-order") if a.junction == "out"]
    assert fo.first_order  # the linearised bound: Delta_Cd2 |d r / d Cd2| = 2 Delta Qo^2/Cd2^3
    assert close(numeric(fo.threshold, fo.values), 8e-6 * 2 * Qo**2 / sp.Float(8e-5) ** 3)
    # numerically on a healthy simulation: residuals vanish with exact derivatives
    run = simulate(bg, 200.0, {"Qp": 1e-4}, 5.0, x0={"q_C1": 0.05 * 2.0, "q_C2": 0.05 * 1.0})
    ev = arrs.evaluate(run, method="exact")
    for name in arrs.names:
        assert np.max(np.abs(ev.residuals[name])) < 1e-8 * max(1.0, np.max(ev.thresholds[name]))
        assert not ev.alarms[name].any()


def test_effort_sensor_on_a_zero_junction():
    bg = build(
        "rc",
        [
            MSe("U"),
            One("s"),
            R("R1", Uncertain(100.0, 5.0)),
            Zero("n"),
            C("C1", Uncertain(1e-3, rel=0.1)),
            R("R2", 200.0),
            De("v", bound=0.01),
        ],
        [("U", "s"), ("s", "R1"), ("s", "n"), ("n", "C1"), ("n", "R2"), ("n", "v")],
    )
    arrs = bg.arrs()
    R1, R2, C1 = sp.symbols("R1 R2 C1")
    v = y("v")
    hand = (y("U") - v) / R1 - C1 * y("v", 1) - v / R2
    assert len(arrs) == 1 and arrs[0].junction == "n"
    assert same_up_to_sign(arrs[0].residual, hand)
    # R1 in conductance causality: bounded exactly through the deviation of 1/R1, which lies
    # in [1/105 - 1/100, 1/95 - 1/100]; with g = U - v: r_n = -g d, so for U > v
    # r_n in [-(U - v)(1/95 - 1/100), (U - v)(1/100 - 1/105)], plus the C1 and sensor terms
    arr = arrs[0]
    assert not arr.first_order
    d_lo, d_hi = 1 / 105 - 1 / 100, 1 / 95 - 1 / 100
    g = y("U") - v
    # the sensor's coefficient 1/R1 + 1/R2 at its worst over R1's interval: 1/95 + 1/200
    meas = 0.01 * (1 / 95.0 + 1 / 200.0)
    # -max(g l, g u) and -min(g l, g u), written with |g|
    hand_hi = (-(d_hi + d_lo) * g + (d_hi - d_lo) * sp.Abs(g)) / 2 + 1e-4 * sp.Abs(y("v", 1)) + meas
    hand_lo = (-(d_hi + d_lo) * g - (d_hi - d_lo) * sp.Abs(g)) / 2 - 1e-4 * sp.Abs(y("v", 1)) - meas
    assert close(numeric(arr.threshold_low, arr.values), hand_lo)
    assert close(numeric(arr.threshold_high, arr.values), hand_hi)
    hand_a = d_hi * sp.Abs(g) + 1e-4 * sp.Abs(y("v", 1)) + meas
    assert close(numeric(arr.threshold, arr.values), hand_a)


def test_modulated_transformer_with_a_measured_modulus():
    rc = sp.Symbol("rc")
    theta = signal("theta")
    bg = build(
        "crank",
        [
            MSe("T"),
            One("jm"),
            I("Jm", 0.01),
            Df("omega"),
            Df("theta", integral=True),
            MTF("crank", modulus_law=rc * sp.cos(theta), params={"rc": 0.05}),
            One("jl"),
            I("M", 2.0),
            R("b", 0.3),
            Df("v"),
        ],
        [
            ("T", "jm"),
            ("jm", "Jm"),
            ("jm", "omega"),
            ("jm", "theta"),
            ("jm", "crank"),
            ("crank", "jl"),
            ("jl", "M"),
            ("jl", "b"),
            ("jl", "v"),
        ],
    )
    arrs = bg.arrs()
    Jm, M, b = sp.symbols("Jm M b")
    m = rc * sp.cos(theta)
    w, v = y("omega"), y("v")
    assert len(arrs) == 3
    by = {a.junction: a.residual for a in arrs}
    assert same_up_to_sign(by["jm"], y("theta", 1) - w)  # encoder against tachometer
    assert arrs.signature.column("theta") == (1, 1, 1)  # the encoder feeds the modulus too
    assert same_up_to_sign(by["crank"], w - m * v)  # the MTF's flow relation, all measured
    # the torque balance through the crank: m (T - Jm dw/dt) = M dv/dt + b v
    mech = m * (y("T") - Jm * y("omega", 1)) - M * y("v", 1) - b * v
    assert same_up_to_sign(by["jl"], mech) or same_up_to_sign(by["jl"] * m, mech)


def test_gear_with_uncertain_load_inertia_enters_with_one_over_n():
    bg = build(
        "gear",
        [
            MSe("T"),
            One("jm"),
            I("Jm", 0.01),
            Df("omega"),
            TF("N", 10.0),
            One("jl"),
            I("Jz", Uncertain(1.0, 0.2)),
        ],
        [("T", "jm"), ("jm", "Jm"), ("jm", "omega"), ("jm", "N"), ("N", "jl"), ("jl", "Jz")],
    )
    (arr,) = bg.arrs()
    Jm, Jz, N = sp.symbols("Jm Jz N")
    assert same_up_to_sign(arr.residual, y("T") - (Jm + Jz / N**2) * y("omega", 1))
    a = numeric(arr.threshold, arr.values)
    assert close(a, 0.2 / 100.0 * sp.Abs(y("omega", 1)))


def test_two_sensors_on_one_junction_give_two_arrs():
    bg = build(
        "dup",
        [MSe("U"), One("j"), R("R1", 2.0), Df("i1"), Df("i2")],
        [("U", "j"), ("j", "R1"), ("j", "i1"), ("j", "i2")],
    )
    arrs = bg.arrs()
    res = sorted(str(a.junction) for a in arrs)
    assert res == ["j", "j"]
    forms = [a.residual for a in arrs]
    assert any(same_up_to_sign(r, y("i1") - y("i2")) for r in forms)
    R1 = sp.Symbol("R1")
    assert any(
        same_up_to_sign(r, y("U") - R1 * y("i1")) or same_up_to_sign(r, y("U") - R1 * y("i2"))
        for r in forms
    )


# --- error paths ----------------------------------------------------------------------------


def test_no_sensor():
    bg = build("nos", [MSe("U"), One("j"), R("R1", 1.0)], [("U", "j"), ("j", "R1")])
    with pytest.raises(DerivationError, match="no sensor"):
        bg.arrs()


def test_sensor_that_adds_no_redundancy():
    """Current sensed, speed not, unknown load torque: the current is needed to compute it."""
    bg = build(
        "blind",
        [
            MSe("U"),
            One("je"),
            R("Ra", 8.13),
            I("La", 0.085),
            Df("i"),
            MSe("TL", known=False),
            One("jm"),
            I("Jm", 0.03),
            R("fm", 0.4),
            __import__("bondgraph").GY("K", 0.043),
        ],
        [
            ("U", "je"),
            ("je", "Ra"),
            ("je", "La"),
            ("je", "i"),
            ("je", "K"),
            ("K", "jm"),
            ("jm", "Jm"),
            ("jm", "fm"),
            ("TL", "jm"),
        ],
    )
    with pytest.raises(DerivationError, match=r"sensors i add no redundancy"):
        bg.arrs()


def test_law_that_cannot_be_inverted_names_the_element():
    e = effort
    bg = build(
        "valve",
        [
            MSe("U"),
            One("j"),
            R(
                "V",
                flow_law=sp.Symbol("Cv") * sp.sign(e) * sp.sqrt(sp.Abs(e)) + sp.Symbol("g") * e**3,
                params={"Cv": 1.0, "g": 0.1},
            ),
            Df("q"),
        ],
        [("U", "j"), ("j", "V"), ("j", "q")],
    )
    with pytest.raises(DerivationError, match="R 'V'"):
        bg.arrs()


def test_unmonitored_parts_are_reported():
    """A second, unsensed circuit in the same graph: no ARR monitors it."""
    bg = build(
        "half",
        [MSe("U"), One("j"), R("R1", 1.0), Df("i"), MSe("V"), One("k"), R("R2", 1.0), I("L2", 1.0)],
        [("U", "j"), ("j", "R1"), ("j", "i"), ("V", "k"), ("k", "R2"), ("k", "L2")],
    )
    arrs = bg.arrs()
    assert len(arrs) == 1
    assert set(arrs.unmonitored) == {"V", "k", "R2", "L2"}
    _ = PAPER
