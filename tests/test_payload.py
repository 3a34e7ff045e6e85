"""The SCARA's declared payload (0..1 kg at the quill's tip): model, bounds, runs, CLI.

* The mass matrix gains the payload's terms by hand: a point mass at the tool point
  p = (r1 c1 + r2 c12, r1 s1 + r2 s12, d1 - d4) adds m Jv^T Jv.
* Brute force over the box on exact data: every ARR holding the payload is evaluated at
  every vertex of its parameter box (it is affine in each parameter, so the vertices give
  the worst case) and at random interior points; |r(theta_n) - r(theta)| never exceeds the
  parameter part of the threshold, and reaches it at a vertex (the bound is exact).
* Healthy runs of the full task with noisy sensors at 0, 0.5 and 1 kg on both presets, at
  the nominal motors and at box corners: no alarm.  1.5 kg: an alarm, and the diagnosis
  finds the payload consistent with a change of +1.0 kg (the injected excess over the
  nominal 0.5 kg) or the equivalent gravity force on the quill.
"""

from __future__ import annotations

import io
import itertools

import numpy as np
import pytest
import sympy as sp

from bondgraph import Uncertain
from bondgraph.arr import SensorBound
from bondgraph.errors import BondGraphError, ModelError
from robots.cli import main
from robots.scara import ARM, GRAVITY, PAYLOAD, Scara, payload_parameter, scara_bond_graph
from robots.system import ScaraSystem

MP = sp.Symbol(PAYLOAD)


@pytest.fixture(scope="module", params=["paper", "catalog"])
def system(request):
    return ScaraSystem(request.param)


def test_the_payload_terms_of_the_mass_matrix_by_hand():
    robot = Scara()
    arm = scara_bond_graph(robot, "catalog")["arm"]
    q1, q2, q3, q4 = sp.symbols("q1:5")
    r1, r2 = sp.nsimplify(robot.r1), sp.nsimplify(robot.r2)
    c1, s1 = sp.cos(q1), sp.sin(q1)
    c12, s12 = sp.cos(q1 + q2), sp.sin(q1 + q2)
    p = sp.Matrix([r1 * c1 + r2 * c12, r1 * s1 + r2 * s12, sp.nsimplify(robot.d1) - q4])
    Jv = p.jacobian([q1, q2, q3, q4])
    by_hand = sp.simplify(Jv.T * Jv)
    dM = sp.diff(arm.mass_matrix, MP)
    assert sp.simplify(dM - by_hand) == sp.zeros(4, 4)
    assert sp.diff(arm.mass_matrix, MP, 2) == sp.zeros(4, 4)  # affine in the payload
    assert arm.parameters == {MP: Uncertain(0.5, 0.5)}
    # its weight: m g on the quill's junction, the same symbol
    bg = scara_bond_graph(robot, "paper")
    assert sp.simplify(bg["Gp4"].law - MP * GRAVITY) == 0
    assert float(bg["G4"].value) == pytest.approx(ARM["m_quill"] * GRAVITY)


def test_no_payload_range_gives_the_arm_without_payload():
    bg = scara_bond_graph(preset="paper", payload_range=None)
    assert bg["arm"].parameters == {}
    assert all(el.name != "Gp4" for el in bg)


@pytest.mark.parametrize(
    ("bad", "what"),
    [((1.0, 0.0), "0 <= low < high"), ((-1.0, 1.0), "0 <= low < high"), ("x", "two numbers")],
)
def test_bad_payload_ranges_are_errors_naming_the_parameter(bad, what):
    with pytest.raises(ModelError, match=PAYLOAD) as exc:
        payload_parameter(bad)
    assert what in str(exc.value)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "heavy"])
def test_bad_true_payloads_are_errors_naming_the_parameter(bad):
    with pytest.raises(ModelError, match=PAYLOAD):
        ScaraSystem("paper", payload=bad)
    with pytest.raises(BondGraphError, match=PAYLOAD):
        ScaraSystem("paper").run(params={PAYLOAD: bad}, t_end=0.01)


def test_cli_rejects_a_negative_payload_in_one_line():
    import sys

    err, old = io.StringIO(), sys.stderr
    sys.stderr = err
    try:
        status = main(["--scenario", "healthy", "--payload", "-1", "--json", "-q"])
    finally:
        sys.stderr = old
    assert status == 2
    assert PAYLOAD in err.getvalue() and ">= 0" in err.getvalue()


def _atoms(expr: sp.Expr) -> list[sp.Expr]:
    """Signal atoms, derivatives first (so that i(t) inside Derivative(i(t), t) stays)."""
    ders = sorted(expr.atoms(sp.Derivative), key=str)
    funcs = sorted(expr.atoms(sp.core.function.AppliedUndef), key=str)
    return [*ders, *funcs]


def _signal_values(run, atoms) -> list[np.ndarray]:
    out = []
    for a in atoms:
        if isinstance(a, sp.Derivative):
            assert a.derivative_count == 1, a
            out.append(run.true_derivatives[a.expr.func.__name__])
        else:
            out.append(run.true[a.func.__name__])
    return out


def test_payload_bounds_enclose_the_worst_case_by_brute_force(system):
    """Every ARR with the payload: the vertices of its whole box, on a run's exact signals."""
    run = system.simulator.run(
        2.0, system.controllers(), system.rate, params={PAYLOAD: 1.0}, seed=0,
        x0=system.initial_state(1.0), rtol=1e-7, atol=1e-9, noise=False,
    )  # fmt: skip
    box = {s: v for s, v in system.graph.parameters().items() if isinstance(v, Uncertain)}
    checked = []
    for arr in system.arrs:
        if MP not in arr.residual.free_symbols:
            continue
        checked.append(arr.name)
        unc = sorted((s for s in arr.residual.free_symbols if s in box), key=str)
        known = {s: v for s, v in arr.values.items() if s in arr.residual.free_symbols}
        atoms = _atoms(arr.residual)
        ys = [sp.Dummy() for _ in atoms]
        r = arr.residual
        for a, y in zip(atoms, ys, strict=True):
            r = r.xreplace({a: y})
        r = r.xreplace({s: v for s, v in known.items() if s not in unc})
        f_r = sp.lambdify([*unc, *ys], r, "numpy")
        # the threshold's parameter part: the sensor bounds set to zero (exact data)
        zero = {s: 0.0 for s, m in arr.bounds.items() if isinstance(m, SensorBound)}
        a_par = arr.threshold.xreplace(zero).xreplace(
            {k: v for k, v in arr.values.items() if k not in zero}
        )
        for a, y in zip(atoms, ys, strict=True):
            a_par = a_par.xreplace({a: y})
        f_a = sp.lambdify(ys, a_par, "numpy")
        y = _signal_values(run, atoms)
        nominal = [box[s].nominal for s in unc]
        r_n = f_r(*nominal, *y)
        bound = np.broadcast_to(np.asarray(f_a(*y), dtype=float), r_n.shape)
        worst = np.zeros_like(r_n)
        for c in itertools.product(*[(box[s].lower, box[s].upper) for s in unc]):
            worst = np.maximum(worst, np.abs(r_n - f_r(*c, *y)))
        rng = np.random.default_rng(3)
        for _ in range(200):  # interior points never beat the vertices (affine in each)
            p = [rng.uniform(box[s].lower, box[s].upper) for s in unc]
            assert np.all(np.abs(r_n - f_r(*p, *y)) <= worst * (1 + 1e-12) + 1e-15)
        assert np.all(worst <= bound * (1 + 1e-12) + 1e-15), arr.name
        # exact: the bound is the worst vertex, sample by sample
        np.testing.assert_allclose(bound, worst, rtol=1e-9, atol=1e-12 * bound.max())
    assert checked == ["ARR9", "ARR10", "ARR12"]


def _corner(system, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    out = {}
    for s, v in system.graph.parameters().items():
        if isinstance(v, Uncertain) and s != MP:
            lo = max(v.lower, v.nominal / 10)  # Jm = 0 (paper) is no plant
            out[s.name] = lo if rng.random() < 0.5 else v.upper
    return out


def test_no_false_alarm_anywhere_in_the_declared_range(system):
    """The full task, noisy sensors, the filter: 0, 0.5 and 1 kg, nominal motors and corners."""
    cases = [({PAYLOAD: m}, m) for m in (0.0, 0.5, 1.0)]
    cases += [
        ({**_corner(system, 1), PAYLOAD: 0.0}, 0.0),
        ({**_corner(system, 2), PAYLOAD: 1.0}, 1.0),
    ]
    worst = {}
    for params, m in cases:
        ev = system.evaluate(system.run(params=params, seed=int(10 * m)))
        fired = [n for n, f in ev.fired().items() if f]
        assert not fired, (system.preset.name, m, fired)
        for n in system.arrs.names:
            worst[n] = max(worst.get(n, 0.0), ev.max_ratio(n))
    print(system.preset.name, {k: round(v, 3) for k, v in worst.items()})
    assert max(worst.values()) < 1.0


#: A payload beyond the declared 0..1 kg.  On the paper preset the sensor terms, with Jm4 at
#: the top of its box (0.03 +- 0.03: the filtered speed derivative's error counts twice),
#: hold 1.5 kg inside ARR12's band (max |r|/a 0.87 measured): the first payload it sees is
#: about 1.7 kg (1.8 kg gives 1.09), so the paper case is tried at 2 kg.
HEAVY = {"paper": 2.0, "catalog": 1.5}


def test_a_payload_beyond_the_range_alarms_and_is_diagnosed_honestly(system):
    mass = HEAVY[system.preset.name]
    heavy = ScaraSystem(system.preset.name, payload=mass)
    heavy.__dict__["arrs"] = system.arrs  # the same model: share the compiled pieces
    heavy.__dict__["simulator"] = system.simulator
    run = heavy.run(seed=0)
    ev = heavy.evaluate(run)
    assert ev.fired()["ARR12"]  # the quill's mechanical ARR: the weight is outside its band
    d = heavy.diagnoser(run)  # from the data alone: the onset is never passed
    assert d.status in ("ambiguous", "isolated", "unexplained")
    consistent = {c.fault: c.estimate for c in d.consistent}
    # the excess over the nominal 0.5 kg, in kg, or as a force on the quill, in N
    excess = mass - 0.5  # over the nominal 0.5 kg
    assert consistent[PAYLOAD] == pytest.approx(excess, abs=0.01)
    assert consistent["G4"] == pytest.approx(excess * GRAVITY, rel=0.01)
    assert d.status != "isolated" or d.consistent[0].fault in (PAYLOAD, "G4")
