"""The monitor's events on simulated faults, against the batch diagnosis of the same data.

Each run carries one fault (a sensor bias, a parameter change, an actuator offset) on the
DC-motor joint and on the SCARA.  The monitor gets the run in blocks; its ``detected``
event must come at batch evaluation's first alarm, its last verdict must name the faults
batch ``diagnose`` (on the whole record) finds consistent, and its final estimate must be
the true magnitude (known from the simulation, not from either diagnosis).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from bondgraph import ActuatorFault, ParameterChange, SensorBias, simulate, t
from bondgraph.diagnosis import diagnose
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.monitor import Detected, Estimate, Monitor, Verdict

VERDICTS = ("isolated", "ambiguous", "unexplained")


def stream(mon, data, size):
    events = []
    for a in range(0, len(data["t"]), size):
        events += mon.update({k: v[a : a + size] for k, v in data.items()}).events
    return events


def first_alarm(ev):
    times = [ev.first_alarm(a) for a in ev.names]
    return min(x for x in times if x is not None)


def check_events(arrs, data, fault, events, *, rel):
    """The checks shared by both robots; returns the last verdict."""
    batch = diagnose(arrs, data, method="filter")
    ev = arrs.evaluate(data, method="filter")
    detected = [e for e in events if isinstance(e, Detected)]
    verdicts = [e for e in events if isinstance(e, Verdict)]
    estimates = [e for e in events if isinstance(e, Estimate)]
    assert len(detected) == 1 and detected[0].t == first_alarm(ev)
    assert detected[0].t >= fault.at
    assert verdicts and estimates and estimates[-1].final
    assert all(e.t > detected[0].t for e in verdicts + estimates)
    assert [e.t for e in estimates] == sorted(e.t for e in estimates)
    last = verdicts[-1]
    assert last.status in VERDICTS
    assert last.status == batch.status
    assert set(last.faults) == {c.fault for c in batch.consistent}
    # the true fault is the best candidate, its magnitude the simulated one
    assert estimates[-1].fault == batch.best.fault
    assert estimates[-1].estimate == pytest.approx(fault.magnitude, rel=rel)
    assert abs(last.onset_estimate - fault.at) <= 0.01
    for e in events:
        assert json.loads(json.dumps(e.to_json()))["event"] == e.kind
    return last, estimates[-1]


DC_FAULTS = [
    SensorBias("i", 0.5, at=1.5),
    ParameterChange("Ra", 3.0, at=1.5),
    ActuatorFault("U", offset=-6.0, at=1.5),
]


@pytest.mark.parametrize("fault", DC_FAULTS, ids=lambda f: type(f).__name__)
def test_dc_motor_events_match_batch_diagnosis(fault):
    bg = dc_motor_joint()
    u = {"U": 24.0 * (1 + sp.sin(3 * t) / 4)}
    run = simulate(bg, 3.0, u, 1000.0, faults=[fault], seed=1)
    data = {"t": run.t, **run.signals()}
    mon = Monitor(bg.arrs(), dt=1e-3)
    events = stream(mon, data, 37)
    last, est = check_events(bg.arrs(), data, fault, events, rel=1e-3)
    if last.status == "isolated":  # the guaranteed interval holds the true magnitude
        assert est.bound[0] <= fault.magnitude <= est.bound[1]
    # the window is bounded: the last diagnosis spans `window` seconds at most
    assert last.window[1] - last.window[0] <= mon.window + 1e-9


def test_no_event_on_a_healthy_run():
    bg = dc_motor_joint()
    run = simulate(bg, 2.0, {"U": 24.0 * (1 + sp.sin(3 * t) / 4)}, 1000.0, seed=1)
    data = {"t": run.t, **run.signals()}
    assert not bg.arrs().evaluate(data, method="filter").fired()["ARR1"]
    assert stream(Monitor(bg.arrs(), dt=1e-3), data, 100) == []


@pytest.fixture(scope="module")
def scara():
    from robots.system import ScaraSystem

    return ScaraSystem("paper")


SCARA_FAULTS = [
    # isolated in batch (tests/test_scara_diagnosis.py): the verdict and its interval
    (SensorBias("q2", 1e-3, at=6.0), True),
    (ActuatorFault("U2", offset=-3.0, at=6.0), True),
    # +50 % winding resistance of joint 2: a drive gain explains ARR2 as well (ambiguous)
    (ParameterChange("Ra2", 4.0, at=6.0), False),
]


@pytest.mark.parametrize(
    ("fault", "isolated"), SCARA_FAULTS, ids=[type(f).__name__ for f, _ in SCARA_FAULTS]
)
def test_scara_events_match_batch_diagnosis(scara, fault, isolated):
    run = scara.run([fault], seed=3, t_end=7.4)
    data = {"t": run.t, **run.signals()}
    mon = Monitor(scara.arrs, dt=1.0 / scara.rate, rerun=0.4)
    events = stream(mon, data, 250)
    last, est = check_events(scara.arrs, data, fault, events, rel=5e-3)
    assert (last.status == "isolated") == isolated
    if isolated:
        assert est.bound is not None and est.bound[0] <= fault.magnitude <= est.bound[1]
    assert np.isfinite(est.estimate)


def test_blocks_longer_than_the_window():
    """Blocks of 2000 samples, longer than the 1.31 s buffer: the diagnosis still reads the
    last samples in order (the buffer once wrote a long block at the wrong place)."""
    fault = DC_FAULTS[0]
    bg = dc_motor_joint()
    run = simulate(bg, 3.0, {"U": 24.0 * (1 + sp.sin(3 * t) / 4)}, 1000.0, faults=[fault],
                   seed=1)
    data = {"t": run.t, **run.signals()}
    mon = Monitor(bg.arrs(), dt=1e-3)
    assert mon.window * 1000 < 2000
    events = stream(mon, data, 2000)
    last, _ = check_events(bg.arrs(), data, fault, events, rel=1e-3)
    # the verdict's window starts `history` before the alarm (the onset inside it), and
    # the final estimate came at the end of the last block
    alarm = next(e.t for e in events if isinstance(e, Detected))
    assert last.window[0] == pytest.approx(alarm - mon.history, abs=1e-9)
    assert last.window[1] - last.window[0] <= mon.window + 1e-9
    assert [e.t for e in events if isinstance(e, Estimate)][-1] == data["t"][-1]
