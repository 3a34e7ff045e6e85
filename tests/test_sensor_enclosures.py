"""The sensor part of every threshold holds with the sensor errors at their bounds.

For every model of tests/box_models.py with bounded sensors (``SENSOR_MODELS``): the true
system is simulated with its parameters at every vertex of the box, its exact signals are
corrupted by errors at the sensors' bounds, ``+zeta`` or ``-zeta`` on each sensor (every
combination of signs, so that each sample meets its worst sign), and the ARRs are evaluated
with method "exact" (the exact derivatives: the errors are on the signals only).  Healthy
data then satisfies ``r(theta_true, y_true) = 0`` and the evaluated residual is
``r(theta_n, y_true + e)``: max |r|/a <= 1 checks the sensor terms against the simulation,
independently of the derivation.  Errors 1 % beyond the bounds must alarm.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import sympy as sp
from box_models import SENSOR_MODELS, BoxModel

from bondgraph.arr import SensorBound
from bondgraph.elements import Sensor
from bondgraph.evaluation import ALARM_RTOL


def _bounded(model: BoxModel) -> dict[str, float]:
    return {s.name: s.bound for s in model.graph.of_type(Sensor) if s.bound}


def corrupted(model: BoxModel, points, signs_of, scale: float = 1.0):
    """Evaluate every ARR on the exact runs at ``points`` with errors ``sign * zeta``.

    ``signs_of(n)`` gives the sign patterns, each a dict sensor -> array of n signs.
    Returns (ratios, alarms, r, a) with ratios and alarms of shape (points, patterns, ARRs)
    and the residuals and thresholds per ARR as arrays (points, patterns, samples).
    """
    arrs = model.arrs
    bounds = _bounded(model)
    sim = model.simulator
    x0 = model.x0 or None
    runs = [
        sim.run(model.t_end, model.inputs, model.rate, params=p, seed=0, noise=False, x0=x0)
        for p in points
    ]
    n = len(runs[0].t)
    patterns = signs_of(n)
    data: dict[str, list] = {}
    ders: dict[str, list] = {}
    for run in runs:
        for pat in patterns:
            for name, v in {**run.inputs, **run.true}.items():
                err = scale * bounds[name] * pat[name] if name in bounds else 0.0
                data.setdefault(name, []).append(np.asarray(v, dtype=float) + err)
            for name, v in run.true_derivatives.items():
                ders.setdefault(name, []).append(np.asarray(v, dtype=float))
    m = len(runs) * len(patterns)
    flat = {k: np.concatenate(v) for k, v in data.items()}
    flat["t"] = np.arange(n * m) / model.rate
    ev = arrs.evaluate(
        flat, method="exact", derivatives={k: np.concatenate(v) for k, v in ders.items()}
    )
    shape = (len(runs), len(patterns), n)
    r = {a: ev.residuals[a].reshape(shape)[..., 1:] for a in arrs.names}
    a = {x: ev.thresholds[x].reshape(shape)[..., 1:] for x in arrs.names}
    ratios = np.stack(
        [np.max(np.abs(r[x]) / np.maximum(a[x], 1e-300), axis=-1) for x in arrs.names], -1
    )
    alarms = np.stack([ev.alarms[x].reshape(shape)[..., 1:].any(axis=-1) for x in arrs.names], -1)
    return ratios, alarms, r, a


def constant_signs(model: BoxModel):
    names = sorted(_bounded(model))

    def signs(n):
        return [
            {s: np.full(n, float(c)) for s, c in zip(names, combo, strict=True)}
            for combo in itertools.product((-1.0, 1.0), repeat=len(names))
        ]

    return signs


@pytest.fixture(scope="module", params=sorted(SENSOR_MODELS))
def sensor_sweep(request):
    model = SENSOR_MODELS[request.param]
    corners = model.corners()
    ratios, alarms, _, _ = corrupted(model, corners, constant_signs(model))
    return model, corners, ratios, alarms


def test_every_vertex_with_every_sign_of_the_sensor_errors(sensor_sweep):
    """Every sign pattern on every run: each sample sees its worst sign."""
    model, _, ratios, alarms = sensor_sweep
    for j, arr in enumerate(model.arrs):
        worst = ratios[..., j].max()
        assert worst <= 1.0 + ALARM_RTOL, (model.name, arr.name, worst)
        assert not alarms[..., j].any(), (model.name, arr.name, worst)


def test_random_signs_at_the_bound_per_sample(sensor_sweep):
    model, corners, _, _ = sensor_sweep
    names = sorted(_bounded(model))
    rng = np.random.default_rng(4)

    def signs(n):
        return [{s: rng.choice((-1.0, 1.0), n) for s in names} for _ in range(3)]

    ratios, alarms, _, _ = corrupted(model, corners[:: max(1, len(corners) // 8)], signs)
    assert ratios.max() <= 1.0 + ALARM_RTOL and not alarms.any(), (model.name, ratios.max())


def test_sensor_errors_one_percent_beyond_their_bounds_alarm(sensor_sweep):
    """At the worst vertex and sign pattern of each ARR whose bound the sweep attains.

    An ARR whose worst case needs signs that no sample of the run meets at once (the tanks'
    levels: p1 and p2 wrong in opposite directions while dp/dt has the worst sign) stays a
    little below its bound, and 1 % more sensor error need not reach it: those are left out.
    """
    model, corners, ratios, _ = sensor_sweep
    patterns = constant_signs(model)(1)
    checked = []
    for j, arr in enumerate(model.arrs):
        reads = any(
            isinstance(m, SensorBound) and m.order == 0 and arr.threshold.has(s)
            for s, m in arr.bounds.items()
        )
        if not reads or ratios[..., j].max() < 1.0 - 1e-6:
            continue
        k, p = np.unravel_index(np.argmax(ratios[..., j]), ratios[..., j].shape)
        pat = patterns[p]

        def one(n, pat=pat):
            return [{s: np.full(n, v[0]) for s, v in pat.items()}]

        _, alarms, _, _ = corrupted(model, [corners[k]], one, scale=1.01)
        assert alarms[0, 0, j], (model.name, arr.name, ratios[k, p, j])
        checked.append(arr.name)
    if model.name != "two_tanks_levels_sensors":
        assert checked, model.name  # every other model attains some sensor bound


def test_the_nominal_first_order_sensor_term_is_exceeded_where_the_new_one_holds():
    """DC motor: with zeta_i |dr/di| at the nominal Ra (the former term), the true Ra at its
    upper end and the current's error against the current's sign, a healthy system exceeds
    its threshold by Delta_Ra zeta_i at the samples where the parameter term is attained."""
    model = SENSOR_MODELS["dc_motor_sensors"]
    arr = model.arrs["ARR1"]
    corners = model.corners()
    ratios, _, r, a = corrupted(model, corners, constant_signs(model))
    # the former sensor term, built from the nominal derivatives dr/dy (ARR.measurement_terms)
    zeta = {"i": 0.02, "omega": 0.05}
    nums = {k: sp.Float(v) for k, v in arr.values.items()}
    old_meas = sum(
        zeta[s] * abs(float(g.xreplace(nums)))
        for (s, k), g in arr.measurement_terms.items()
        if k == 0
    )
    new_num = sum(
        zeta[m.sensor] * float(arr.threshold.coeff(s).xreplace(nums))
        for s, m in arr.bounds.items()
        if isinstance(m, SensorBound) and m.order == 0
    )
    # by hand: (Ra + Delta_Ra) zeta_i + (K + Delta_K) zeta_omega against Ra zeta_i + K zeta_omega
    assert new_num - old_meas == pytest.approx(0.5 * 0.02 + 0.004 * 0.05, rel=1e-12)
    j = model.arrs.names.index("ARR1")
    assert ratios[..., j].max() <= 1.0 + ALARM_RTOL
    old_a = a["ARR1"] - (new_num - old_meas)
    assert np.max(np.abs(r["ARR1"]) / old_a) > 1.0 + 1e-4


def test_the_scara_payload_in_a_sensor_term_takes_its_worst_value():
    """ARR12 (the quill): the speed's derivative error multiplies the reflected inertia
    Jm4 N4 S4 + (m_payload + 1)/(N4 S4); over the box, Jm4 at 0.06 and the payload at the
    top of its range, 1 kg (the former term took the nominal 0.03 and 0.5 kg)."""
    from robots.system import ScaraSystem

    arr = ScaraSystem("paper").arrs["ARR12"]
    (z,) = [
        s
        for s, m in arr.bounds.items()
        if isinstance(m, SensorBound) and (m.sensor, m.order) == ("omega4", 1)
    ]
    coeff = float(sp.expand(arr.threshold).coeff(z).xreplace(arr.values).xreplace(arr.values))
    N4, S4 = 30.0, 2 * np.pi / 0.2  # the gear and the screw's ratio (2 pi / lead, 0.2 m)
    assert coeff == pytest.approx(0.06 * N4 * S4 + (1.0 + 1.0) / (N4 * S4), rel=1e-12)
    nominal = 0.03 * N4 * S4 + (0.5 + 1.0) / (N4 * S4)
    assert abs(float(arr.measurement_terms[("omega4", 1)].xreplace(arr.values))) == (
        pytest.approx(nominal, rel=1e-12)
    )
