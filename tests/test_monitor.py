"""The online monitor against batch evaluation: the same residuals, bounds and alarms.

The batch side is ``arrs.evaluate(data, method="filter")`` on the whole record, a second
implementation (numpy over the record, scipy's lfilter from the first sample); the monitor
runs its recurrences sample by sample or block by block, the blocks cut at random
(hypothesis).  "Equal" is to 1e-12 of the ARR's largest threshold over the run (plus 1e-12
absolute), alarms exactly.
"""

from __future__ import annotations

import itertools
import json
import tracemalloc

import numpy as np
import pytest
import sympy as sp
from box_models import two_tanks
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bondgraph import DataError, Simulator, simulate, t
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.monitor import Detected, Estimate, Monitor, Persistence, Verdict

TOL = 1e-12


def _record(run):
    return {"t": run.t, **run.signals()}


def _case_dc_motor():
    bg = dc_motor_joint()
    run = simulate(bg, 0.6, {"U": 24.0 * (1 + sp.sin(20 * t) / 4)}, 1000.0)
    return bg.arrs(), _record(run), 1e-3


def _case_dc_fault():
    from bondgraph import SensorBias

    bg = dc_motor_joint()
    run = simulate(bg, 0.6, {"U": 24.0}, 1000.0, faults=[SensorBias("i", 0.5, at=0.3)])
    return bg.arrs(), _record(run), 1e-3


def _case_bounded():
    bg = dc_motor_joint(current_bound=0.005, speed_bound=0.01)
    run = simulate(bg, 0.6, {"U": 24.0}, 1000.0, seed=4)
    return bg.arrs(), _record(run), 1e-3


def _case_tanks():
    bg = two_tanks(outlet_sensor=False)
    pump = {"Qp": 1.5e-4 * (1 + sp.sin(0.05 * t) / 2)}
    run = Simulator(bg).run(60.0, pump, 10.0, x0={"q_C1": 0.025, "q_C2": 0.075})
    return bg.arrs(), _record(run), 0.1


def _case_scara():
    from robots.system import ScaraSystem

    system = ScaraSystem("paper")
    run = system.run(t_end=0.4, seed=1)
    return system.arrs, _record(run), 1.0 / system.rate


CASES = {
    "dc_motor": _case_dc_motor,
    "dc_fault": _case_dc_fault,  # alarms from 0.3 s on: the alarm rule compared too
    "bounded": _case_bounded,
    "tanks": _case_tanks,
    "scara": _case_scara,
}
_CACHE: dict = {}


def case(name):
    """(arrs, record, dt, batch evaluation, monitor) of one model, built once."""
    if name not in _CACHE:
        arrs, data, dt = CASES[name]()
        ev = arrs.evaluate(data, method="filter")
        _CACHE[name] = (arrs, data, dt, ev, Monitor(arrs, dt=dt, diagnose=False))
    return _CACHE[name]


def run_blocks(mon, data, cuts):
    """The monitor over the record cut at ``cuts``; its outputs joined."""
    mon.reset()
    n = len(data["t"])
    edges = [0, *sorted(set(c for c in cuts if 0 < c < n)), n]
    parts = []
    for a, b in itertools.pairwise(edges):
        if b - a == 1 and a % 2:  # single samples as floats too (update's fast path)
            parts.append(mon.update({k: float(v[a]) for k, v in data.items()}))
        else:
            parts.append(mon.update({k: v[a:b] for k, v in data.items()}))
    parts.append(mon.flush())
    return {
        "t": np.concatenate([p.t for p in parts]),
        **{
            q: {a: np.concatenate([getattr(p, q)[a] for p in parts]) for a in mon.names}
            for q in ("residuals", "lower", "upper", "thresholds", "alarms")
        },
        "events": [e for p in parts for e in p.events],
    }


def assert_equal_to_batch(out, ev):
    np.testing.assert_array_equal(out["t"], ev.t)
    for a in ev.names:
        scale = TOL * (1.0 + float(np.max(np.abs(ev.thresholds[a]))))
        for q in ("residuals", "lower", "upper", "thresholds"):
            err = np.max(np.abs(out[q][a] - getattr(ev, q)[a]))
            assert err <= scale, (a, q, err, scale)
        np.testing.assert_array_equal(out["alarms"][a], ev.alarms[a])


@pytest.mark.parametrize("name", list(CASES))
def test_sample_by_sample_equals_batch(name):
    _arrs, data, _dt, ev, mon = case(name)
    assert any(ev.alarms[a].any() for a in ev.names) == (name == "dc_fault")
    n = len(data["t"])
    out = run_blocks(mon, data, range(n))
    assert_equal_to_batch(out, ev)


@pytest.mark.parametrize("name", list(CASES))
def test_one_block_equals_batch(name):
    _arrs, data, _dt, ev, mon = case(name)
    assert_equal_to_batch(run_blocks(mon, data, []), ev)


@pytest.mark.parametrize("name", list(CASES))
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cuts=st.lists(st.integers(min_value=1, max_value=600), max_size=25))
def test_random_block_splits_equal_batch(name, cuts):
    _arrs, data, _dt, ev, mon = case(name)
    n = len(data["t"])
    out = run_blocks(mon, data, [int(c * n / 601) for c in cuts])
    assert_equal_to_batch(out, ev)


def test_the_held_sample_and_a_record_of_two():
    """Sample 1 comes out with sample 2 (batch gives it the first interval's bound); a
    record that ends there gets it from flush, as batch without a sampling bound."""
    arrs, data, _dt, _ev, mon = case("dc_motor")
    mon.reset()
    first = mon.update({k: v[:2] for k, v in data.items()})
    assert first.t.tolist() == [0.0]
    assert mon.update({k: v[2:3] for k, v in data.items()}).t.tolist() == data["t"][1:3].tolist()
    mon.reset()
    mon.update({k: v[:2] for k, v in data.items()})
    last = mon.flush()
    two = arrs.evaluate({k: v[:2] for k, v in data.items()}, method="filter")
    for a in arrs.names:
        assert abs(last.upper[a][0] - two.upper[a][1]) <= TOL * (1 + abs(two.upper[a][1]))


def test_data_errors_name_the_signal_and_the_sample():
    arrs, data, dt, _ev, mon = case("dc_motor")
    mon.reset()
    mon.update({k: v[:10] for k, v in data.items()})
    bad = {k: np.array(v[10:20]) for k, v in data.items()}
    bad["i"][3] = np.nan
    with pytest.raises(DataError, match=r"signal 'i' is not finite \(nan\) at sample 13"):
        mon.update(bad)
    with pytest.raises(DataError, match="'omega' is missing"):
        mon.update({"t": data["t"][10:12], "U": 1.0, "i": 0.0})
    skip = {k: v[11:15] for k, v in data.items()}  # sample 10 left out
    with pytest.raises(DataError, match="not uniform at sample 10"):
        mon.update(skip)
    back = {k: v[5:8] for k, v in data.items()}
    with pytest.raises(DataError, match="decreasing at sample 10"):
        mon.update(back)
    with pytest.raises(DataError, match="cannot run online"):
        Monitor(arrs, dt=dt, method="savgol")


def test_persistence_k_of_n_by_hand():
    """Persistence(2, 3) on a hand-made alarm sequence: the count of the last three."""
    arrs, _data, dt, _ev, _mon = case("dc_motor")
    p = Monitor(arrs, dt=dt, diagnose=False, persistence=(2, 3))
    raw = [True, False, False, True, False, True, True, False, False, False]
    # k of n by hand: at sample i, at least 2 of raw[i-2..i]
    want = [sum(raw[max(0, i - 2) : i + 1]) >= 2 for i in range(len(raw))]
    got = [p._persist(0, a) for a in raw]
    assert got == want == [False, False, False, False, False, True, True, True, False, False]
    with pytest.raises(DataError, match="1 <= k <= n"):
        Persistence(4, 3)


def test_persistence_delays_the_first_alarm():
    bg = dc_motor_joint()
    from bondgraph import SensorBias

    run = simulate(bg, 0.6, {"U": 24.0}, 1000.0, faults=[SensorBias("i", 0.5, at=0.3)])
    data = _record(run)
    ev = bg.arrs().evaluate(data, method="filter")
    k = min(int(np.argmax(a)) for a in ev.alarms.values() if a.any())
    mon = Monitor(bg.arrs(), dt=1e-3, diagnose=False, persistence=Persistence(5, 5))
    out = mon.update(data)
    # 5 in 5: the first alarm of a lasting fault comes 4 samples after the raw one
    k5 = min(int(np.argmax(a)) for a in out.alarms.values() if a.any())
    assert all(ev.alarms[a][k : k + 5].all() for a in ev.names if ev.alarms[a][k])
    assert k5 == k + 4
    assert out.events[0] == Detected(float(data["t"][k + 4]), out.events[0].arrs)


def test_memory_is_bounded_over_a_million_samples():
    """tracemalloc: the peak over 10^6 samples (in blocks) is that of the first 10^5."""
    bg = dc_motor_joint()
    mon = Monitor(bg.arrs(), dt=1e-3)  # diagnosis on: its ring buffer included
    n = 1000
    tt = np.arange(n) * 1e-3
    block = {"U": 24.0 + np.sin(tt), "i": 0.1 * np.cos(tt), "omega": np.sin(2 * tt)}

    def feed(blocks, start):
        for b in range(start, start + blocks):
            mon.update({"t": (b * n + np.arange(n)) * 1e-3, **block})

    feed(100, 0)  # warm up: caches, the buffer allocated
    tracemalloc.start()
    feed(100, 100)
    _, peak_1e5 = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    feed(800, 200)
    current, peak_1e6 = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert mon.samples == 1_000_000
    assert peak_1e6 <= 1.2 * peak_1e5 + 64 * 1024, (peak_1e5, peak_1e6)
    assert current <= peak_1e5 + 64 * 1024


def test_events_are_json():
    ev = Verdict("isolated", 2.0, 1.5, 1.49, (0.5, 2.0), ({"fault": "i", "estimate": 0.5},))
    for e in (Detected(1.0, ("ARR1",)), ev, Estimate(2.0, "i", 0.5, None, True)):
        back = json.loads(json.dumps(e.to_json()))
        assert back["event"] == e.kind and back["t"] == e.t


def test_method_exact_with_the_derivatives_equals_batch():
    bg = dc_motor_joint()
    run = simulate(bg, 0.5, {"U": 24.0 * (1 + sp.sin(20 * t) / 4)}, 1000.0)
    ev = bg.arrs().evaluate(run, method="exact")
    mon = Monitor(bg.arrs(), dt=1e-3, method="exact", diagnose=False)
    d = run.true_derivatives
    data = _record(run)
    parts = [
        mon.update({k: v[a : a + 97] for k, v in data.items()},
                   derivatives={s: d[s][a : a + 97] for s in ("i", "omega")})
        for a in range(0, len(run.t), 97)
    ]
    for a in ev.names:
        got = np.concatenate([p.residuals[a] for p in parts])
        assert np.max(np.abs(got - ev.residuals[a])) <= TOL * (1 + ev.thresholds[a].max())
        np.testing.assert_array_equal(np.concatenate([p.alarms[a] for p in parts]), ev.alarms[a])
    mon.reset()
    with pytest.raises(DataError, match="needs the derivative of 'i'"):
        mon.update({k: v[:3] for k, v in data.items()})
