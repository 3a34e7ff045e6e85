"""The ARR bank: MSO enumeration, residuals that hold on healthy runs, selection rules."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from diagnosis_models import flexible_shaft

from bondgraph import Simulator, t
from bondgraph.bank import RULES, find_msos, overdetermined_part, structural_model
from bondgraph.errors import DerivationError, UnknownNameError
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.isolability import isolability
from bondgraph.symbols import signal_atoms
from bondgraph.uncertainty import nominal_value

#: the motor's command: every derivative of it is known in closed form
COMMAND = 5 + 3 * sp.sin(2 * sp.pi * 3 * t)


@pytest.fixture(scope="module")
def shaft():
    bg = flexible_shaft()
    return bg, bg.arr_bank()


@pytest.fixture(scope="module")
def motor():
    bg = dc_motor_joint()
    return bg, bg.arr_bank()


def test_find_msos_by_hand():
    # three measurements of one unknown: every pair is an MSO set
    assert sorted(map(sorted, find_msos({1: {"x"}, 2: {"x"}, 3: {"x"}}))) == [
        [1, 2], [1, 3], [2, 3]
    ]
    # x from 1 or 2, y from x by 3, y measured by 4: {1, 2} and {1, 3, 4}, {2, 3, 4}
    s = {1: {"x"}, 2: {"x"}, 3: {"x", "y"}, 4: {"y"}}
    assert sorted(map(sorted, find_msos(s))) == [[1, 2], [1, 3, 4], [2, 3, 4]]
    # a just-determined part is not overdetermined
    assert overdetermined_part({1: {"x"}, 2: {"x", "y"}}) == set()
    with pytest.raises(DerivationError, match="more than 1 MSO sets"):
        find_msos({1: {"x"}, 2: {"x"}, 3: {"x"}}, limit=1)


def _healthy_residuals(bg, bank, t_end=0.4, rate=500.0):
    """Each realised bank residual along a simulated healthy run, at nominal parameters.

    The derivatives of the measured signals are not estimated: they are the exact ones
    along the run, the Lie derivatives of the outputs of the integral-causality state
    equations (another reading of the graph than the bank's) at the simulated states,
    and those of the command in closed form.  Returns {entry: (max |r|, scale)}.
    """
    se = bg.state_equations()
    run = Simulator(bg).run(t_end, {"U": COMMAND}, rate, seed=0)
    nominal = {s: nominal_value(v) for s, v in se.parameters.items() if v is not None}
    top = max(e.order for e in bank.realised) + 1
    u = [sp.Symbol(f"U_d{k}") for k in range(top + 1)]

    def lie(expr):
        d = sum(sp.diff(expr, x) * f for x, f in zip(se.states, se.rhs, strict=True))
        d += sum(sp.diff(expr, u[k]) * u[k + 1] for k in range(top))
        return d

    rhs_u = {se.input_symbols["U"]: u[0]}
    se.rhs = [f.xreplace(rhs_u) for f in se.rhs]
    ders: dict[tuple[str, int], sp.Expr] = {}
    for name, h in se.outputs.items():
        h = h.xreplace(rhs_u)
        for k in range(top + 1):
            ders[(name, k)] = h
            h = lie(h)
    for k in range(top + 1):
        ders[("U", k)] = u[k]
    tt = run.t
    u_vals = [sp.lambdify(t, sp.diff(COMMAND, t, k), "numpy")(tt) * np.ones_like(tt)
              for k in range(top + 1)]
    x_vals = [run.states[str(x)] for x in se.states]
    out = {}
    for e in bank.realised:
        atoms = signal_atoms(e.residual)
        order = sorted(atoms, key=lambda key: -key[1])

        def along(expr, atoms=atoms, order=order):
            for key in order:
                expr = expr.xreplace({atoms[key]: ders[key]})
            return expr.xreplace(nominal)

        r = along(e.residual)
        # the residual's own terms set the scale, before they cancel each other
        terms = [along(term) for term in sp.Add.make_args(sp.expand(e.residual))]
        f = sp.lambdify([*se.states, *u], [r, *terms], "numpy")
        vals = [np.broadcast_to(v, tt.shape) for v in f(*x_vals, *u_vals)]
        scale = max(float(np.max(np.abs(v))) for v in vals[1:])
        out[e.name] = (float(np.max(np.abs(vals[0]))), scale)
    return out


@pytest.mark.parametrize("which", ["motor", "shaft"])
def test_every_bank_arr_holds_on_a_healthy_run(request, which):
    bg, bank = request.getfixturevalue(which)
    got = _healthy_residuals(bg, bank)
    assert set(got) == {e.name for e in bank.realised}
    for name, (worst, scale) in got.items():
        assert scale > 0, name
        assert worst <= 1e-9 * scale, (name, worst, scale)


def test_shaft_bank_holds_the_load_side_alternative(shaft):
    """The issue: the shaft torque from the load side, Cs (Jl wl'' + fl wl') = wm - wl."""
    _, bank = shaft
    # every default ARR is in the bank
    assert sorted(e.default for e in bank if e.default) == sorted(bank.defaults.names)
    Cs, Jl, fl = sp.symbols("Cs Jl fl")
    wm, wl = sp.Function("wm")(t), sp.Function("wl")(t)
    by_hand = Cs * (Jl * wl.diff(t, 2) + fl * wl.diff(t)) - wm + wl
    load_side = [
        e for e in bank.realised
        if sp.expand(e.residual + by_hand) == 0 or sp.expand(e.residual - by_hand) == 0
    ]
    assert len(load_side) == 1
    e = load_side[0]
    assert set(e.faults) == {"Cs", "Jl", "fl", "wm", "wl"}
    assert e.causality == "derivative" and e.order == 2 and e.default is None
    # 14 MSO sets, two of them only with an integration (the current from the voltage)
    assert len(bank) == 14 and len(bank.unrealised) == 2
    assert all(x.causality == "integral" and x.order == -1 for x in bank.unrealised)


def test_select_by_name_and_thresholds(motor):
    bg, bank = motor
    chosen = bank.select(["ARR1", "B3"])
    assert chosen.names == ("B1", "B3")
    # the same relation and the same BG-LFT bound as bg.arrs() gives for it
    default = bg.arrs()["ARR1"]
    assert sp.expand(chosen["B1"].residual - default.residual) == 0
    assert sp.expand(chosen["B1"].threshold - default.threshold) == 0
    # B3: the voltage balance with the current eliminated (no current sensor in it)
    assert "i" not in chosen["B3"].signals and chosen["B3"].derivative_orders["omega"] == 2
    assert chosen.signature.column("i") == (1, 0)
    with pytest.raises(UnknownNameError, match="no bank entry 'B99'"):
        bank.select(["B99"])
    with pytest.raises(DerivationError, match="either names or a rule"):
        bank.select()
    with pytest.raises(DerivationError, match="unknown selection rule"):
        bank.select(rule="cheapest")


@pytest.mark.parametrize("rule", RULES)
def test_selection_rules_keep_the_bank_isolability(shaft, rule):
    _, bank = shaft
    whole = isolability(bank)
    chosen = bank.choose(rule=rule)
    iso = isolability(bank.signature_of(chosen))
    assert iso.at_least(whole) and whole.at_least(iso)
    assert len(chosen) < len(bank.realised)


def test_isolability_rule_is_minimal(shaft):
    """No set with one ARR less keeps the bank's isolability (checked by brute force)."""
    import itertools

    _, bank = shaft
    whole = isolability(bank)
    chosen = bank.choose(rule="isolability")
    n = len(chosen)
    names = [e.name for e in bank.realised]
    for combo in itertools.combinations(names, n - 1):
        sig = bank.signature
        rows = [sig.arrs.index(c) for c in combo]
        cols = {f: tuple(sig.matrix[r][j] for r in rows) for j, f in enumerate(sig.fault_names)}
        told = all(
            any(a and not b for a, b in zip(cols[f], cols[g], strict=True))
            for f in whole.faults for g in whole.faults
            if f != g and whole.isolable_from(f, g)
        )
        assert not told, combo


def test_lowest_order_rule(shaft):
    _, bank = shaft
    low = bank.choose(rule="lowest_order")
    iso = bank.choose(rule="isolability")
    # highest derivative order read off the residuals
    highest = {e.name: max(k for _, k in signal_atoms(e.residual)) for e in [*low, *iso]}
    assert max(highest[e.name] for e in low) <= max(highest[e.name] for e in iso)
    # the isolability rule takes the fewest ARRs
    assert len(iso) <= len(low)


def test_structural_model_faults(motor):
    _, bank = motor
    sm = bank.structure
    assert sm.faults[sm.index("K", "port1")] == {"K"}
    assert sm.faults[sm.index("omega", "sensor")] == {"omega"}
    assert sm.faults[sm.index("je", "balance")] == frozenset()
    assert structural_model(dc_motor_joint()).redundancy == 2


def test_scara_bank_cuts_the_arm():
    """The coupled arm gives the SCARA 340 748 MSO sets (FDT's count): the bank is
    enumerated without the arm, keeps the default ARRs through it, and adds one MSO set
    through the arm for each isolation the structure allows and the rest misses."""
    from bondgraph.isolability import structural_isolability
    from robots.scara_kinematics import Scara
    from robots.scara_plant import scara_bond_graph

    bank = scara_bond_graph(Scara(), "paper").arr_bank()
    assert bank.cut == ("arm",)
    assert sorted(e.default for e in bank if e.default) == sorted(
        f"ARR{k}" for k in range(1, 13)
    )
    # one new local ARR per joint: the voltage balance with the speed from the encoder
    local = [e for e in bank.realised if not e.default and "arm" not in e.elements]
    assert sorted(e.junction for e in local) == ["je1", "je2", "je3", "je4"]
    for e in local:
        k = e.junction[-1]
        assert {f"q{k}", f"i{k}", f"U{k}"} <= set(e.faults) and f"omega{k}" not in e.faults
    # the structure (FDT's analysis gives the same matrix on small models) isolates 20
    # faults, the default ARRs 12; the bank reaches the structure's 20
    structural = structural_isolability(bank.structure)
    assert structural.n_isolable == 20
    assert isolability(bank.defaults).n_isolable == 12
    iso = isolability(bank)
    assert iso.isolable == structural.isolable
    assert structural.at_least(iso)


def test_detectability_map_matches_an_injected_fault():
    """The smallest detectable Ra change along a run: by hand a / (|i| Ra) on the voltage
    ARR (dr/dRa = -i).  With Ra 40 % up in the plant, r is linear in Ra, so on the exact
    faulty data r = 0.4 Ra i: ARR1 alarms exactly where the map is below 0.4."""
    from bondgraph.detectability import detectability_map
    from bondgraph.faults import ParameterChange

    bg = dc_motor_joint()
    arrs = bg.arrs()
    sim = Simulator(bg)
    run = sim.run(0.3, {"U": COMMAND}, 500.0, seed=0, faults=[ParameterChange("Ra", factor=1.4)])
    ev = arrs.evaluate({"t": run.t, **run.signals("true")}, method="exact",
                       derivatives=run.true_derivatives)
    m = detectability_map(arrs, run, faults=["Ra", "i"], evaluation=ev)
    assert set(m.per_arr["Ra"]) == {"ARR1"} and m.units == {"Ra": "relative", "i": "absolute"}
    moving = np.abs(run.true["i"]) > 1e-6
    by_hand = ev.thresholds["ARR1"][moving] / (np.abs(run.true["i"][moving]) * 8.13)
    assert np.allclose(m.minimum["Ra"][moving], by_hand, rtol=1e-9)
    clear = moving & (np.abs(m.minimum["Ra"] / 0.4 - 1) > 1e-6)
    assert clear.sum() > 100
    assert np.array_equal(ev.alarms["ARR1"][clear], m.minimum["Ra"][clear] < 0.4)
    # a bias of i moves both ARRs: the smaller of the two thresholds over |dr/di| wins
    assert np.all(m.minimum["i"] <= m.per_arr["i"]["ARR1"])
