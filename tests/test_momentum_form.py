"""The momentum form of the numeric rigid body: ``tau = d/dt p - c + g`` on raw samples.

Every check compares with a computation independent of the code under test:

* ``p = M(q) v`` against CRBA, ``c = dT/dq`` against central differences of the kinetic
  energy ``v^T M(q) v / 2`` (CRBA, no Coriolis matrix), and ``d/dt p - c + g`` against RNEA
  along a path (a finite difference in time);
* the sensor bound encloses the raw error of p, c and g at every sign pattern of the
  sensor box's corners (the UR5, 12 inputs), and with wide boxes the first-order term alone
  does not: the proven rest is needed;
* the premise of Bernstein's inequality the rest uses: M(q) has no harmonic above 2 in any
  joint angle and g(q) none above 1 (an FFT);
* the payload part of the bounds is exact: the residuals of two models whose payloads are
  the box's centre and corner differ by that part, on the same data;
* a noise-free UR5 run: the mechanical residuals are a small multiple of the interpolation
  bound (the filtered law left 3.2 % of the bounds, the commutation error).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import pytest
from test_numeric_dynamics import exact_sensors, scara_links, synthetic

from bondgraph.elements import Df
from bondgraph.errors import ModelError
from bondgraph.evaluation import evaluate_expressions
from robots.describe import with_numeric_arm
from robots.rigid_body import RigidBody
from robots.scara import GRAVITY, Scara, scara_bond_graph


@pytest.fixture(scope="module")
def ur5():
    from robots.six_axis import SixAxisArm

    return SixAxisArm()


def _mass(rb: RigidBody, q: np.ndarray) -> np.ndarray:
    fm, fd = rb._flat
    M = pin.crba(fm, fd, q)
    return np.triu(M) + np.triu(M, 1).T


def test_terms_against_crba_energy_differences_and_rnea(ur5):
    rb = ur5.robot.rigid_body
    rng = np.random.default_rng(1)
    q, v = rng.uniform(-3, 3, (4, 6)), rng.uniform(-2, 2, (4, 6))
    val, _, _ = rb.momentum_terms(q, v)
    worst = 0.0
    for s in range(4):
        assert np.allclose(val[0, s], _mass(rb, q[s]) @ v[s], rtol=0, atol=1e-12)
        h = 1e-5
        energy = [
            [0.5 * v[s] @ _mass(rb, q[s] + e * h * np.eye(6)[k]) @ v[s] for e in (1, -1)]
            for k in range(6)
        ]
        c_ref = np.array([(up - down) / (2 * h) for up, down in energy])
        worst = max(worst, np.abs(val[1, s] - c_ref).max())
        # along q(t) = q + t v (v constant): d/dt p = dM/dt v, so tau = RNEA(q, v, 0)
        dp = (_mass(rb, q[s] + h * v[s]) @ v[s] - _mass(rb, q[s] - h * v[s]) @ v[s]) / (2 * h)
        tau = pin.rnea(rb.model, rb._data, q[s], v[s], np.zeros(6))
        worst = max(worst, np.abs(dp - val[1, s] + val[2, s] - tau).max())
        assert np.allclose(val[2, s], pin.computeGeneralizedGravity(rb.model, rb._data, q[s]))
    assert worst < 1e-7, worst
    assert np.abs(val[1]).max() > 0.1 and np.abs(val[2]).max() > 1.0  # not trivially zero


@pytest.mark.parametrize(("zq", "zv"), [(math.pi / 2**18, 2e-3), (0.02, 0.05)])
def test_the_sensor_bound_encloses_every_corner_of_the_box(ur5, zq, zv):
    """UR5 zetas (encoder step, 0.2 rad/s motor speed behind 100:1) and a wide box."""
    rb = ur5.robot.rigid_body
    rng = np.random.default_rng(2)
    q, v = rng.uniform(-3, 3, (2, 6)), rng.uniform(-2, 2, (2, 6))
    Zq, Zv = np.full((2, 6), zq), np.full((2, 6), zv)
    val, dev, _ = rb.momentum_terms(q, v, Zq, Zv)
    first = dev - rb.remainder_bounds(v, Zq, Zv)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=12)))
    worst, beyond_first = 0.0, 0.0
    for s in range(2):
        qs = q[s] + signs[:, :6] * zq
        vs = v[s] + signs[:, 6:] * zv
        corner, _, _ = rb.momentum_terms(qs, vs)
        err = np.abs(corner - val[:, s : s + 1])  # (3, patterns, 6)
        worst = max(worst, float((err / dev[:, s : s + 1]).max()))
        beyond_first = max(beyond_first, float((err - first[:, s : s + 1]).max()))
    print(f"zeta_q {zq:.3g}, zeta_v {zv:.3g}: max error / bound {worst:.3f}")
    assert worst <= 1.0
    if zq > 1e-3:
        assert beyond_first > 0  # first order alone is exceeded: the rest has teeth


def test_bernsteins_premise_the_degrees_in_each_angle(ur5):
    rb = ur5.robot.rigid_body
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-3, 3, 6)
    grid = 2 * np.pi * np.arange(16) / 16
    for k in range(6):
        Ms, gs = [], []
        for a in grid:
            q = q0.copy()
            q[k] = a
            Ms.append(_mass(rb, q))
            gs.append(pin.computeGeneralizedGravity(rb.model, rb._data, q))
        fM = np.abs(np.fft.rfft(np.array(Ms), axis=0))
        fg = np.abs(np.fft.rfft(np.array(gs), axis=0))
        assert fM[3:].max() <= 1e-9 * fM.max(), k
        assert fg[2:].max() <= 1e-9 * fg.max(), k
    mb = rb._sup_mass
    for _ in range(20):
        assert np.all(np.abs(_mass(rb, rng.uniform(-3, 3, 6))) <= mb)


def test_a_prismatic_joint_with_sensor_bounds_is_refused_by_name():
    """The enclosure's proof is for revolute joints: the SCARA's quill (prismatic d4) with a
    sensor bound is refused, naming the joint; with exact sensors the terms are computed."""
    rb = RigidBody.from_dh(Scara().chain, scara_links(0.5), gravity=GRAVITY)
    q, v = np.full((1, 4), 0.1), np.full((1, 4), 0.2)
    with pytest.raises(ModelError, match=r"joint 'd4' is prismatic"):
        rb.momentum_terms(q, v, np.full((1, 4), 1e-4), np.zeros((1, 4)))
    assert np.isfinite(rb.momentum_terms(q, v)[0]).all()


def test_the_payload_part_is_the_change_of_the_residual_to_the_box_corner():
    """SCARA, exact sensors, no sampling or start-up term: with the payload 0.5 +- 0.5 kg
    the bound's payload part equals |r(0.5 kg model) - r(1 kg model)| on the same data."""
    bg = exact_sensors(scara_bond_graph(preset="catalog"), drop=("G4", "Gp4"))
    chain = Scara().chain

    def arrs(payload, uncertain):
        body = RigidBody.from_dh(chain, scara_links(payload), gravity=GRAVITY,
                                 uncertain={5: 0.5} if uncertain else None)
        return with_numeric_arm(bg, body).arrs()

    sets = {"box": arrs(0.5, True), "centre": arrs(0.5, False), "corner": arrs(1.0, False)}
    data = synthetic(sets["box"], 5, n=300)
    out = {k: evaluate_expressions(a, data, method="filter", sampling_bound=False,
                                   startup_bound=False)[1] for k, a in sets.items()}
    mech = [a.name for a in sets["box"] if any(s.startswith("tau_") for s in a.signals)]
    assert mech
    for n in mech:
        part = out["box"][f"a_{n}"] - out["centre"][f"a_{n}"]
        change = np.abs(out["centre"][f"r_{n}"] - out["corner"][f"r_{n}"])
        assert np.abs(part - change).max() <= 1e-9 * max(1.0, change.max()), n
    assert max(change.max() for n in mech) > 1e-3


def test_a_noise_free_ur5_run_leaves_a_small_multiple_of_the_interpolation_bound(ur5):
    """Exact sensors, nominal plant: the true residuals are zero, the filtered ones are
    the filtered interpolation (and integration) error.  The bound's interpolation part
    is the difference of the bounds with and without it."""
    graph = exact_sensors(ur5.robot.graph)
    arrs = graph.arrs()
    run = ur5.run(seed=None)
    data = {"t": run.t, **run.signals()}
    _, on, _ = evaluate_expressions(arrs, data, method="filter")
    _, off, _ = evaluate_expressions(arrs, data, method="filter", sampling_bound=False)
    late = run.t >= 0.05
    mech = [a.name for a in arrs if any(s.startswith("tau_") for s in a.signals)]
    worst = 0.0
    for n in mech:
        interp = (on[f"a_{n}"] - off[f"a_{n}"])[late]
        r = np.abs(on[f"r_{n}"][late])
        worst = max(worst, float(r.max() / interp.max()))
        assert np.all(r <= on[f"a_{n}"][late])
    print(f"UR5 noise-free: max |r| / max interpolation bound = {worst:.3g}")
    assert worst < 2.0


@pytest.mark.parametrize("payload", [0.0, 1.0])
def test_payload_corners_with_sensor_errors_at_the_bounds_raise_no_alarm(ur5, payload):
    """The plant's payload at an end of its box (0 or 1 kg, the ARRs at 0.5), the first
    move of the task without noise, every sensor off by its full bound, in two sign
    patterns (all +, and alternating by joint and sensor): the mechanical ARRs hold."""
    run = ur5.run(seed=None, params={**ur5.nominal_params(), "m_payload": payload},
                  t_end=0.5)
    bounds = {s.name: float(s.bound) for s in ur5.robot.graph.of_type(Df) if s.bound}
    mech = [a.name for a in ur5.arrs if any(s.startswith("tau_") for s in a.signals)]
    clean = ur5.arrs.evaluate({"t": run.t, **run.signals()}, method="filter")
    alone = max(clean.max_ratio(n) for n in mech)  # the payload's corner alone
    worst = 0.0
    for pattern in ("plus", "alternating"):
        data = {"t": run.t, **run.signals()}
        for k, (name, b) in enumerate(sorted(bounds.items())):
            sign = 1.0 if pattern == "plus" else (-1.0) ** k
            data[name] = data[name] + sign * b
        ev = ur5.arrs.evaluate(data, method="filter")
        worst = max(worst, max(ev.max_ratio(n) for n in mech))
        assert not any(ev.alarms[n].any() for n in mech), pattern
    print(f"payload {payload} kg: max |r|/a = {alone:.3f}, sensors at +-bound {worst:.3f}")
    assert alone > 0.01  # the corner shows
