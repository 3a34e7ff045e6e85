"""Method "filter" on ARRs nonlinear in their signals: the two tanks through a flow reversal.

The filter commutes with an ARR linear time-invariant in its signals; the tanks' valve
terms (``Cd12 sign(p1 - p2) sqrt|p1 - p2|``, ``sign(Qo) Qo^2 / Cd2^2``) are not.  Filtering
the signals and applying the law to the filtered signals raised false alarms where the flow
reverses (max |r|/a 2.09, 629 samples of one run, outlet sensor set at 5 Hz); the
evaluation now filters each such term as a signal of its own.  Checked here on exact data at
every vertex of the box, on bounded sensors with noise at every vertex, and against a fault.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from box_models import SENSOR_MODELS, BoxModel, two_tanks

from bondgraph import ParameterChange, Simulator, t
from bondgraph.evaluation import _lti_form

#: tank 2 starts fuller than tank 1 while the pump fills tank 1: p1 - p2 changes sign
X0 = {"q_C1": 0.05 * 0.5, "q_C2": 0.05 * 1.5}
PUMP = {"Qp": 1.5e-4 * (1 + sp.sin(0.05 * t) / 2)}


def reversal_runs(bg, points, rate, noise=False, faults=()):
    sim = Simulator(bg)
    return [
        sim.run(200.0, PUMP, rate, params=p, seed=k, x0=X0, noise=noise, faults=faults)
        for k, p in enumerate(points)
    ]


def _corners(bg):
    m = BoxModel("box", lambda: bg, {}, 1.0, 1.0)
    m._cache["graph"] = bg
    return m.corners()


@pytest.mark.parametrize("outlet", [True, False], ids=["outlet", "levels"])
@pytest.mark.parametrize("rate", [5.0, 10.0])
def test_no_false_alarm_through_a_flow_reversal_at_any_vertex(outlet, rate):
    bg = two_tanks(outlet_sensor=outlet)
    arrs = bg.arrs()
    runs = reversal_runs(bg, [{}, *_corners(bg)], rate)
    p = runs[0].true
    assert np.any(p["p1"] - p["p2"] < 0) and np.any(p["p1"] - p["p2"] > 0)  # it reverses
    for run in runs:
        ev = arrs.evaluate(run, method="filter")
        for n in arrs.names:
            assert not ev.alarms[n].any(), (n, ev.max_ratio(n))
            assert ev.max_ratio(n) <= 1.0 + 1e-9


def test_the_valve_terms_are_filtered_as_signals():
    """Levels set: each ARR's valve term becomes c phi(t), phi = h(p) on the raw samples."""
    arrs = two_tanks(outlet_sensor=False).arrs()
    lti, phis = _lti_form(arrs)
    p1, p2 = sp.Function("p1")(t), sp.Function("p2")(t)
    valve12 = sp.sign(p1 - p2) * sp.sqrt(sp.Abs(p1 - p2))
    assert valve12 in phis.values() and sp.sign(p2) * sp.sqrt(sp.Abs(p2)) in phis.values()
    for a in lti:  # linear in the signals now, with constant coefficients
        atoms = a.residual.atoms(sp.Derivative) | a.residual.atoms(sp.core.function.AppliedUndef)
        for term in sp.Add.make_args(sp.expand(a.residual)):
            held = [
                x
                for x in atoms
                if term.has(x)
                and not any(
                    isinstance(d, sp.Derivative) and d.has(x) and d != x
                    for d in atoms
                    if term.has(d)
                )
            ]
            assert len(held) == 1 and sp.diff(term, held[0], 2) == 0, term
        assert set(a.signals) & set(phis)


def test_bounded_sensors_with_noise_at_every_vertex():
    """Levels and outlet flow measured with error bounds, uniform noise inside them."""
    model = SENSOR_MODELS["two_tanks_sensors"]
    arrs = model.arrs
    for run in reversal_runs(model.graph, [{}, *model.corners()], 5.0, noise=True):
        ev = arrs.evaluate(run, method="filter")
        assert not any(ev.fired().values()), {n: ev.max_ratio(n) for n in arrs.names}


def test_a_valve_fault_still_alarms():
    bg = two_tanks(outlet_sensor=False)
    arrs = bg.arrs()
    (run,) = reversal_runs(bg, [{}], 5.0, faults=[ParameterChange("Cd12", factor=0.7, at=100.0)])
    ev = arrs.evaluate(run, method="filter")
    assert ev.fired(end=100.0) == dict.fromkeys(arrs.names, False)
    assert all(ev.fired(start=100.0).values())


def test_a_coulomb_term_of_nominal_zero_is_evaluated_and_diagnosed():
    """A friction law ``fm w + Fc tanh(w / 0.05)`` with ``Fc = 0`` known: the bound of the
    nonlinear term's sensor error is a constant (no signal in it), which crashed the
    evaluation (IndexError); the Coulomb term is a hypothesis of its own, estimated near the
    injected 0.2 N m."""
    import sympy as sp

    from bondgraph import (
        GY,
        BondGraph,
        Df,
        I,
        MSe,
        One,
        ParameterChange,
        R,
        Uncertain,
        flow,
        simulate,
    )
    from bondgraph.diagnosis import diagnose

    def motor(name):
        bg = BondGraph(name)
        fm, fc = sp.symbols("fm Fc")
        els = [MSe("U"), One("je"), R("Ra", Uncertain(8.13, 0.5)),
               I("La", Uncertain(0.085, 0.005)), GY("K", Uncertain(0.043, 0.004)), One("jm"),
               I("Jm", Uncertain(0.03, 0.03)),
               R("fric", effort_law=fm * flow + fc * sp.tanh(flow / 0.05),
                 params={"fm": Uncertain(0.4, 0.04), "Fc": 0.0}),
               Df("i", 0.01), Df("omega", 0.01)]
        for el in els:
            bg.add(el)
        for a, b in [("U", "je"), ("je", "Ra"), ("je", "La"), ("je", "K"), ("K", "jm"),
                     ("jm", "Jm"), ("jm", "fric"), ("je", "i"), ("jm", "omega")]:
            bg.connect(a, b)
        return bg

    run = simulate(motor("plant"), 4.0, {"U": lambda t: 12.0 * np.sin(2 * t)}, 1000.0,
                   faults=[ParameterChange("Fc", delta=0.2, at=2.0)], seed=1)
    arrs = motor("model").arrs()
    ev = arrs.evaluate(run)
    assert all(np.isfinite(ev.thresholds[a]).all() for a in ev.names)
    d = diagnose(arrs, run)
    fc = [c for c in d.consistent if c.fault == "Fc"]
    assert fc and abs(fc[0].estimate - 0.2) < 0.01
