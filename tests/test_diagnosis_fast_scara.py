"""The SCARA campaign's runs: the fast diagnosis and worker against the old paths.

A sample of the default campaign's specs (a healthy run, a current-sensor bias isolated
with its guaranteed interval, a resistance change left ambiguous), each diagnosed by the
default :class:`~bondgraph.diagnosis.Diagnoser` and by its ``as_reference()``, the
code the shortcuts replaced; and the worker's alarm columns, now from the diagnoser's one
evaluation, against :func:`~bondgraph.campaign.alarm_summary` of the ARRs evaluated on
their own as before.  (The fault-matrix and the larger sample are in
``benchmarks/bench_diagnosis.py --check-reference`` and
``benchmarks/bench_campaign.py --speed``.)
"""

from __future__ import annotations

import pytest
from test_diagnosis_fast import same_diagnosis

from bondgraph.campaign import alarm_summary
from robots.campaign import ScaraWorker, default_specs, scara_system

#: Indices in ``default_specs(1000, seed=0)``: healthy; i2 bias isolated; Ra2 ambiguous.
SAMPLE = (12, 238, 326)


@pytest.fixture(scope="module")
def paper():
    system = scara_system("paper")
    specs = {s.index: s for s in default_specs(1000, seed=0)}
    return system, [specs[k] for k in SAMPLE]


def test_campaign_sample_gives_the_reference_diagnoses(paper):
    system, specs = paper
    ref = system.diagnoser.as_reference()
    statuses = []
    for spec in specs:
        run = system.run(spec.faults, seed=spec.seed, params=spec.params)
        fast = system.diagnoser(run)
        assert same_diagnosis(fast, ref(run)) == [], spec.index
        statuses.append(fast.status)
    assert statuses == ["healthy", "isolated", "ambiguous"]


def test_worker_alarm_columns_are_those_of_the_arrs_alone(paper):
    system, specs = paper
    worker = ScaraWorker("paper")
    for spec in specs:
        row = worker(spec)
        run = system.run(spec.faults, seed=spec.seed, params=spec.params)
        onset = None if spec.fault is None else spec.fault.at
        want = alarm_summary(system.evaluate(run), onset)
        assert {k: row[k] for k in want} == want, spec.index
