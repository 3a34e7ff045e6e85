"""The numeric rigid-body path (Pinocchio inside the ARRs) against the symbolic one.

The same robot two ways: the symbolic I-field (the mass matrix from the links along the DH
chain, Lagrange's equations in sympy) and :class:`robots.rigid_body.NumericIField` (a
Pinocchio model built from the same DH rows and links, its port forces by RNEA on the
filtered samples).  Checks: M(q), C(q, qd) qd and g(q) agree at random poses; the residuals
agree on the same data (both as laws on the filtered signals); the thresholds agree where
the I-field's inputs carry no sensor error (in that form the numeric sensor part is first
order, the symbolic one adds second-order products); the payload's threshold term is
exactly the change of the torques between the payload's extremes (a second Pinocchio
model, not the regressor).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from bondgraph import BondGraph
from bondgraph.elements import Df
from bondgraph.evaluation import derived_signals, evaluate_expressions
from bondgraph.examples.planar_arm import LINKS, planar_arm
from robots.describe import with_numeric_arm
from robots.dh import Link
from robots.rigid_body import NumericIField, RigidBody
from robots.scara import ARM, GRAVITY, Scara, scara_bond_graph

PLANAR_ROWS = [(0.0, 0.0, LINKS["l1"], 0.0), (0.0, 0.0, LINKS["l2"], 0.0)]


def planar_body() -> RigidBody:
    L = LINKS
    links = [Link.rod(1, L["m1"], L["l1"]), Link.rod(2, L["m2"], L["l2"]),
             Link.point(2, L["m_payload"])]
    return RigidBody.from_dh(PLANAR_ROWS, links)


def scara_links(payload: float) -> list[Link]:
    """The SCARA's links on its DH chain (robots.scara.ARM), the payload last."""
    r = Scara()
    return [
        Link.rod(1, ARM["m1"], r.r1),
        Link.rod(2, ARM["m2"], r.r2),
        Link.point(2, ARM["m_wrist"]),
        Link.point(3, 0.0, ARM["I_tool"]),
        Link.point(4, ARM["m_quill"], ARM["I_quill"]),
        Link.point(4, payload),
    ]


def scara_body(gravity: bool) -> RigidBody:
    """The SCARA's rigid body; the payload (index 5) of 0.5 +- 0.5 kg."""
    return RigidBody.from_dh(Scara().chain, scara_links(0.5),
                             gravity=GRAVITY if gravity else None, uncertain={5: 0.5})


def exact_sensors(bg: BondGraph, drop=()) -> BondGraph:
    """A copy of ``bg`` with exact sensors and without the elements ``drop``."""
    new = BondGraph(bg.name + "_exact")
    for el in bg.elements.values():
        if el.name in drop:
            continue
        new.add(dataclasses.replace(el, bound=None, resolution=None) if isinstance(el, Df) else el)
    for b in bg.bonds:
        if b.tail not in drop and b.head not in drop:
            new.connect(b.tail, b.head)
    return new


def synthetic(arrs, seed: int, n: int = 600, rate: float = 1000.0):
    """Smooth random signals for every measured signal the ARRs read (any data will do:
    both paths evaluate the same relations on it)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    derived = {x for d in derived_signals(arrs) for x in d.names}
    data = {"t": t}
    for name in sorted({s for a in arrs for s in a.signals} - derived):
        f, ph, amp = rng.uniform(0.5, 3.0, 3), rng.uniform(0, 6, 3), rng.uniform(0.2, 1.0, 3)
        scale = 20.0 if name.startswith("omega") else 1.0
        y = scale * (amp[:, None] * np.sin(2 * np.pi * f[:, None] * t + ph[:, None])).sum(0)
        data[name] = y + (0.15 if name == "q4" else 0.0)
    return data


# -- the rigid body from the DH table against the symbolic I-field ----------------------


def _symbolic_parts(arm):
    n = len(arm.coordinates)
    q, v = sp.symbols(f"q1:{n + 1}"), sp.symbols(f"v1:{n + 1}")
    t = sp.Symbol("t")
    qf = [sp.Function(f"Q{k}")(t) for k in range(1, n + 1)]
    forces = arm.lagrange_forces([sp.diff(x, t) for x in qf], qf, t)
    back = {sp.diff(x, t, 2): 0 for x in qf}
    back.update({sp.diff(x, t): vs for x, vs in zip(qf, v, strict=True)})
    cor = [f.subs(back).subs(dict(zip(qf, q, strict=True))) for f in forces]
    nominal = {sp.Symbol(k): getattr(val, "nominal", val) for k, val in arm.params}
    f_M = sp.lambdify(q, arm.mass_matrix.xreplace(nominal), "numpy")
    f_C = sp.lambdify([*q, *v], [c.xreplace(nominal) for c in cor], "numpy")
    return f_M, f_C


@pytest.mark.parametrize("robot", ["planar", "scara"])
def test_mass_coriolis_gravity_from_dh_agree_with_the_symbolic_field(robot):
    if robot == "planar":
        arm, rb, gsrc = planar_arm()["arm"], planar_body(), None
    else:
        arm, rb = scara_bond_graph(preset="catalog")["arm"], scara_body(gravity=True)
        gsrc = (ARM["m_quill"] + 0.5) * GRAVITY  # the sources G4 + Gp4 on jl4
    f_M, f_C = _symbolic_parts(arm)
    model, data = rb.model, rb.model.createData()
    flat = pin.Model(model)
    flat.gravity.linear = np.zeros(3)
    fdata = flat.createData()
    rng = np.random.default_rng(5)
    n = rb.nv
    worst = {"M": 0.0, "C": 0.0, "g": 0.0}
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        if robot == "scara":
            q[3] = rng.uniform(0.0, 0.3)
        v = rng.uniform(-2.0, 2.0, n)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        worst["M"] = max(worst["M"], np.abs(M - np.asarray(f_M(*q), float)).max())
        C = pin.rnea(flat, fdata, q, v, np.zeros(n))
        worst["C"] = max(worst["C"], np.abs(C - np.asarray(f_C(*q, *v), float)).max())
        if gsrc is not None:
            g = pin.computeGeneralizedGravity(model, data, q)
            # the graph's sources push +m g on jl4; the rigid body's g(q) holds against it
            worst["g"] = max(worst["g"], np.abs(g - np.array([0, 0, 0, -gsrc])).max())
    assert max(worst.values()) < 1e-9, worst
    assert np.abs(f_C(*([0.3] * n), *([1.0] * n))).max() > 1e-2  # the check has teeth


# -- residuals and thresholds on the same data -------------------------------------------


@pytest.fixture(scope="module")
def planar_pair():
    bg = planar_arm()
    return bg.arrs(), with_numeric_arm(bg, planar_body()).arrs()


@pytest.fixture(scope="module")
def scara_pair():
    """The SCARA with exact sensors: symbolic, and numeric with gravity in the rigid body
    (the sources G4 and Gp4 dropped: the payload's weight enters through the regressor)."""
    bg = exact_sensors(scara_bond_graph(preset="catalog"))
    numeric = with_numeric_arm(exact_sensors(bg, drop=("G4", "Gp4")), scara_body(True))
    return bg.arrs(), numeric.arrs()


def _compare(pair, seed, **options):
    """Both sets on the same data in the form both have, the laws applied to the filtered
    signals (``commute=False``); the numeric path's default, the momentum form, is
    tests/test_momentum_form.py's."""
    sym, num = pair
    data = synthetic(sym, seed)
    options.setdefault("commute", False)
    _, a, _ = evaluate_expressions(sym, data, method="filter", **options)
    _, b, _ = evaluate_expressions(num, data, method="filter", **options)
    return a, b


@pytest.mark.parametrize("which", ["planar_pair", "scara_pair"])
def test_residuals_agree_on_the_same_data(which, request):
    pair = request.getfixturevalue(which)
    a, b = _compare(pair, 1)
    mech = [n for n in pair[1].names if any(s.startswith("tau_") for s in pair[1][n].signals)]
    assert mech, "the numeric set reads the rigid body"
    for n in pair[0].names:
        r, s = a[f"r_{n}"], b[f"r_{n}"]
        assert np.abs(r - s).max() <= 1e-9 * max(1.0, np.abs(r).max()), n
    assert max(np.abs(a[f"r_{n}"]).max() for n in mech) > 1e-2  # not trivially zero


def test_thresholds_agree_with_exact_sensors(scara_pair):
    """Exact sensors, the interpolation bound off: the only uncertainty of the rigid body
    is the payload, whose term |Y| dpi is exact and equals the symbolic |dr/dm| dm."""
    a, b = _compare(scara_pair, 2, sampling_bound=False)
    for n in scara_pair[0].names:
        for out in ("lo", "hi", "a"):
            x, y = a[f"{out}_{n}"], b[f"{out}_{n}"]
            assert np.abs(x - y).max() <= 1e-9 * max(1e-12, np.abs(x).max()), (out, n)
    assert max(a[f"a_{n}"].max() for n in scara_pair[0].names[8:]) > 0  # the payload counts


def test_numeric_sensor_part_is_close_to_the_symbolic_one(planar_pair):
    """With the planar arm's sensor bounds the numeric sensor terms are first order: the
    bounds differ from the symbolic ones by the second-order products only (small)."""
    a, b = _compare(planar_pair, 3)
    for n in ("ARR5", "ARR6"):
        x, y = a[f"a_{n}"], b[f"a_{n}"]
        rel = np.abs(x - y).max() / np.abs(x).max()
        print(f"{n}: max |a_num - a_sym| / max a_sym = {rel:.2e}")
        assert rel < 0.05


def test_the_payload_term_is_the_change_between_the_payloads_extremes():
    """|Y| dpi against two Pinocchio models with the payload at 0 and 1 kg."""
    rb = scara_body(gravity=True)
    rng = np.random.default_rng(9)
    vals = rng.uniform(-1, 1, (5, 12))
    vals[:, 3] = 0.1
    _, dev = rb.evaluate(vals, np.zeros_like(vals), mixed=False)
    ends = []
    for m in (0.0, 1.0):
        body = RigidBody.from_dh(Scara().chain, scara_links(m), gravity=GRAVITY)
        ends.append(body.torques(vals[:, :4], vals[:, 4:8], vals[:, 8:]))
    np.testing.assert_allclose(dev, np.abs(ends[1] - ends[0]) / 2, rtol=1e-12, atol=1e-12)


def test_exact_method_reads_the_derived_signals(planar_pair):
    """Method 'exact' computes the rigid body from the data's exact derivatives."""
    sym, num = planar_pair
    data = synthetic(sym, 4, n=50)
    t = data["t"]
    derivs = {k: np.gradient(v, t) for k, v in data.items() if k != "t"}
    _, a, _ = evaluate_expressions(sym, data, method="exact", derivatives=derivs)
    _, b, _ = evaluate_expressions(num, data, method="exact", derivatives=derivs)
    for n in sym.names:
        assert np.abs(a[f"r_{n}"] - b[f"r_{n}"]).max() <= 1e-9 * max(1, np.abs(a[f"r_{n}"]).max())


def test_a_numeric_field_needs_a_rigid_body_of_its_size():
    from bondgraph.errors import ModelError

    with pytest.raises(ModelError, match=r"'arm'.*3 coordinates"):
        NumericIField("arm", ("a", "b", "c"), dynamics=planar_body())


def test_code_from_the_set_alone_and_the_exact_monitor_refuse_a_numeric_field(planar_pair):
    """C, Octave and the online monitor's method 'exact' compile the ARR set alone: they
    cannot compute the rigid body, and say so (naming the signals and the field) instead
    of filtering a placeholder as if it were measured (the monitor's method 'filter'
    computes it: tests/test_monitor_numeric.py)."""
    from bondgraph.errors import DataError
    from bondgraph.evaluation import compile_arrs
    from bondgraph.monitor import Monitor

    _, num = planar_pair
    with pytest.raises(DataError, match=r"tau_arm_q1, tau_arm_q2\) that 'arm' computes"):
        compile_arrs(num)
    with pytest.raises(DataError, match="symbolic rigid body"):
        Monitor(num, dt=1e-3, method="exact")
    compile_arrs(planar_pair[0])  # the symbolic set compiles as before
