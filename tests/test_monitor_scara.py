"""``scara-fdi monitor``: a simulated SCARA fault run replayed through the monitor, headless.

The events it prints are checked against the batch evaluation and diagnosis of the same
simulated run (same preset, seed and end time) and against the injected fault.
"""

from __future__ import annotations

import json

import pytest

from bondgraph import SensorBias
from bondgraph.diagnosis import diagnose
from robots.cli import main, parse_speed
from robots.system import ScaraSystem


def test_replay_headless_matches_batch(capsys):
    fault = SensorBias("q2", 1e-3, at=6.0)
    argv = ["monitor", "bias:q2:0.001@6", "--speed", "max", "--no-plot", "--t-end", "7.0",
            "--seed", "3", "-q"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    events = [json.loads(x) for x in captured.out.splitlines()]
    system = ScaraSystem("paper")
    run = system.run([fault], seed=3, t_end=7.0)
    ev = system.evaluate(run)
    first = min(x for x in (ev.first_alarm(a) for a in ev.names) if x is not None)
    assert events[0] == {"event": "detected", "t": first, "arrs": ["ARR6"]}
    batch = diagnose(system.arrs, {"t": run.t, **run.signals()}, method="filter")
    verdicts = [e for e in events if e["event"] in ("isolated", "ambiguous", "unexplained")]
    assert verdicts[-1]["event"] == batch.status == "isolated"
    assert [c["fault"] for c in verdicts[-1]["candidates"]] == batch.isolated == ["q2"]
    last = [e for e in events if e["event"] == "estimate"][-1]
    assert last["final"] and last["estimate"] == pytest.approx(1e-3, rel=5e-3)
    assert last["bound"][0] <= 1e-3 <= last["bound"][1]


def test_speed_and_errors(capsys):
    assert parse_speed("10x") == 10.0 and parse_speed("2.5") == 2.5
    assert parse_speed("max") is None and parse_speed("realtime") == 1.0
    assert main(["monitor", "--speed", "fast", "--no-plot"]) == 2
    assert "'fast' is not a speed" in capsys.readouterr().err
    assert main(["monitor", "--no-plot", "--t-end", "-1"]) == 2
    assert "--t-end must be positive" in capsys.readouterr().err
