"""Monte-Carlo campaigns: draws, reproducibility across workers and Dask, table, statistics.

The generic machinery runs on the DC-motor joint of ``examples/dc_motor.py`` with noisy
sensors (a run costs a few milliseconds); the SCARA only in a 2-run campaign through the
``scara-fdi campaign`` entry points.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from scipy.stats import beta

from bondgraph import BondGraphError, Simulator, Uncertain
from bondgraph.campaign import (
    CampaignTable,
    FaultFamily,
    RunSpec,
    alarm_summary,
    clopper_pearson,
    draw_runs,
    run_campaign,
    save_figures,
)
from bondgraph.estimation import estimate

FAMILIES = [
    FaultFamily("current-bias", "sensor", "i", 0.6),
    FaultFamily("resistance", "parameter", "Ra", 2.0),
]
LIMITS = {"Jm": (0.003, 0.06)}  # Jm = 0.03 +- 0.03 reaches a plant without inertia

_MODEL: dict[str, tuple] = {}


def _model():
    """The noisy DC-motor joint, its simulator and ARRs: once per process."""
    if "dc" not in _MODEL:
        from bondgraph.examples.dc_motor import dc_motor_joint

        bg = dc_motor_joint(current_bound=0.005, speed_bound=0.01)
        _MODEL["dc"] = (bg, Simulator(bg), bg.arrs())
    return _MODEL["dc"]


def dc_worker(spec: RunSpec) -> dict:
    """One DC-motor run: 24 V from rest for 3 s, alarms, best-fit isolation and estimate."""
    _bg, sim, arrs = _model()
    run = sim.run(3.0, {"U": 24.0}, 500.0, faults=spec.faults, params=spec.params, seed=spec.seed)
    ev = arrs.evaluate(run)
    f = spec.fault
    row = alarm_summary(ev, None if f is None else f.at)
    row.update(isolated=None, estimate_error=None)
    if f is not None and row["detected"]:
        fits = {}
        for cand in arrs.signature.isolate(ev.fired(start=f.at)):
            try:
                fits[cand] = estimate(arrs, run, cand, start=row["first_alarm_time"] + 0.2)
            except BondGraphError:
                continue
        if fits:
            best = min(fits.values(), key=lambda e: e.fit)
            row["isolated"] = best.fault
            if best.fault == f.target:
                row["estimate_error"] = (best.value - f.magnitude) / f.magnitude
    return row


def failing_worker(spec: RunSpec) -> dict:
    if spec.index == 1:
        raise RuntimeError("boom")
    return {"false_alarm": False}


@pytest.fixture(scope="module")
def graph():
    return _model()[0]


@pytest.fixture(scope="module")
def specs(graph):
    return draw_runs(
        graph,
        healthy=3,
        faulty=4,
        families=FAMILIES,
        magnitudes=[0.5, 1.0],
        onset=(1.0, 2.0),
        limits=LIMITS,
        seed=11,
    )


@pytest.fixture(scope="module")
def table(specs):
    return run_campaign(specs, dc_worker, workers=1, progress=False)


def test_uniform_draws_inside_the_bounds(graph):
    specs = draw_runs(graph, healthy=50, draw="uniform", limits=LIMITS, seed=3)
    unc = {str(k): v for k, v in graph.parameters().items() if isinstance(v, Uncertain)}
    assert set(specs[0].params) == set(unc)  # N and Jz are not uncertain: not drawn
    for s in specs:
        assert s.draw == "uniform" and s.fault is None
        for name, v in s.params.items():
            lo, hi = LIMITS.get(name, unc[name].interval)
            assert lo <= v <= hi
    ra = np.array([s.params["Ra"] for s in specs])
    assert ra.min() < 8.0 < ra.max()  # spread over the interval, not stuck at nominal


def test_corner_draws_exactly_on_the_bounds(graph):
    specs = draw_runs(graph, healthy=40, draw="corner", limits=LIMITS, seed=5)
    unc = {str(k): v for k, v in graph.parameters().items() if isinstance(v, Uncertain)}
    seen = set()
    for s in specs:
        assert s.draw == "corner"
        for name, v in s.params.items():
            lo, hi = LIMITS.get(name, unc[name].interval)
            assert v in (lo, hi)
            seen.add((name, v == hi))
    assert len(seen) == 2 * len(unc)  # both corners of every parameter occur


def test_mixed_draws_and_the_fault_sweep(graph):
    specs = draw_runs(
        graph,
        healthy=2,
        faulty=9,
        families=FAMILIES,
        magnitudes=[0.1, 1, 3],
        onset=(1.0, 2.0),
        limits=LIMITS,
        seed=0,
        corner_fraction=0.5,
    )
    assert [s.index for s in specs] == list(range(11))
    assert [s.fault for s in specs[:2]] == [None, None]
    cells = [(s.fault.family, s.fault.relative) for s in specs[2:]]
    assert cells[:6] == [
        ("current-bias", 0.1),
        ("resistance", 0.1),
        ("current-bias", 1.0),
        ("resistance", 1.0),
        ("current-bias", 3.0),
        ("resistance", 3.0),
    ]
    for s in specs[2:]:
        assert 1.0 <= s.fault.at <= 2.0
        ref = 0.6 if s.fault.family == "current-bias" else 2.0
        assert s.fault.magnitude == pytest.approx(s.fault.relative * ref)
    assert {s.draw for s in specs} <= {"uniform", "corner"}
    f = specs[3].faults[0]
    assert (f.kind, f.target, f.magnitude, f.at) == ("parameter", "Ra", 0.2, specs[3].fault.at)


def test_same_seed_same_specs_other_seed_other_draws(graph):
    a = draw_runs(
        graph, healthy=3, faulty=3, families=FAMILIES, onset=(1, 2), seed=7, limits=LIMITS
    )
    b = draw_runs(
        graph, healthy=3, faulty=3, families=FAMILIES, onset=(1, 2), seed=7, limits=LIMITS
    )
    c = draw_runs(
        graph, healthy=3, faulty=3, families=FAMILIES, onset=(1, 2), seed=8, limits=LIMITS
    )
    assert a == b
    assert [s.seed for s in a] != [s.seed for s in c]


def test_bad_draw_arguments(graph):
    with pytest.raises(BondGraphError, match="limits of 'Ra'"):
        draw_runs(graph, healthy=1, limits={"Ra": (0.0, 9.0)})
    with pytest.raises(BondGraphError, match="fault family"):
        draw_runs(graph, healthy=0, faulty=2)
    with pytest.raises(BondGraphError, match="draw must be"):
        draw_runs(graph, healthy=1, draw="sobol")


def test_the_dc_motor_campaign_is_diagnosed(table):
    assert len(table) == 7 and not any(table.column("error"))
    s = table.statistics()
    assert s["healthy"]["false_alarms"] == 0  # guaranteed thresholds on drawn plants
    assert s["pre_fault"]["false_alarms"] == 0
    for name in ("current-bias", "resistance"):
        fam = s["families"][name]
        assert fam["runs"] == 2
    full = [r for r in table.rows if r["relative"] == 1.0]
    assert all(r["detected"] for r in full)
    assert all(r["detection_delay"] >= 0 for r in table.rows if r.get("detected"))


def test_same_table_with_one_and_two_workers(specs, table):
    two = run_campaign(specs, dc_worker, workers=2, progress=False)
    assert two.without("elapsed", "cpu_time").rows == table.without("elapsed", "cpu_time").rows
    assert two.wall_time > 0


def test_dask_local_cluster_gives_the_local_table(specs, table):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        got = run_campaign(specs, dc_worker, scheduler=c.scheduler_address, progress=False)
    assert got.without("elapsed", "cpu_time").rows == table.without("elapsed", "cpu_time").rows


def test_csv_round_trip(table, tmp_path):
    path = table.to_csv(tmp_path / "campaign.csv")
    back = CampaignTable.from_csv(path)
    assert back.rows == [{c: r.get(c) for c in table.columns} for r in table.rows]
    assert back.statistics() == table.statistics()
    assert table.save(tmp_path / "t.csv").read_text() == path.read_text()


def test_parquet_needs_pyarrow_or_round_trips(table, tmp_path):
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pyarrow"):
            table.save(tmp_path / "t.parquet")
        return
    back = CampaignTable.from_parquet(table.save(tmp_path / "t.parquet"))
    assert back.statistics() == table.statistics()


def test_a_failing_run_is_a_row_with_its_error(specs):
    tab = run_campaign(specs[:3], failing_worker, workers=1, progress=False)
    assert [r["error"] for r in tab.rows] == [None, "RuntimeError: boom", None]
    assert tab.statistics()["errors"] == 1
    assert tab.statistics()["healthy"]["runs"] == 2


def _row(i, family=None, **kw):
    base = {"index": i, "family": family, "false_alarm": False, "error": None}
    if family:
        base.update(
            fault_target="x",
            detected=False,
            detection_delay=None,
            isolated=None,
            estimate_error=None,
        )
    base.update(kw)
    return base


def test_statistics_of_a_hand_made_table():
    rows = [
        _row(0),
        _row(1, false_alarm=True, false_alarm_arrs="ARR2"),
        _row(2),
        _row(
            3,
            "f",
            relative=0.5,
            magnitude=1.0,
            detected=True,
            detection_delay=0.4,
            isolated="x",
            estimate_error=-0.1,
        ),
        _row(4, "f", relative=0.5, magnitude=1.0),
        _row(
            5,
            "f",
            relative=1.0,
            magnitude=2.0,
            detected=True,
            detection_delay=0.1,
            isolated="x",
            estimate_error=0.02,
        ),
        _row(
            6,
            "f",
            relative=1.0,
            magnitude=2.0,
            detected=True,
            detection_delay=0.3,
            isolated="y",
            false_alarm=True,
        ),
    ]
    s = CampaignTable(rows).statistics()
    h = s["healthy"]
    assert (h["runs"], h["false_alarms"], h["arrs"]) == (3, 1, {"ARR2": 1})
    assert h["false_alarm_rate"] == pytest.approx(1 / 3)
    lo, hi = beta.ppf(0.025, 1, 3), beta.ppf(0.975, 2, 2)  # Clopper-Pearson, k=1, n=3
    assert h["ci95"] == pytest.approx([lo, hi])
    assert s["pre_fault"]["false_alarms"] == 1 and s["pre_fault"]["runs"] == 4
    f = s["families"]["f"]
    assert (f["runs"], f["detected"]) == (4, 3)
    assert f["missed_detection_rate"] == pytest.approx(0.25)
    assert f["missed_ci95"] == pytest.approx([1 - beta.ppf(0.975, 4, 1), 1 - beta.ppf(0.025, 3, 2)])
    assert f["median_delay"] == pytest.approx(0.3)
    assert f["p90_delay"] == pytest.approx(np.percentile([0.1, 0.3, 0.4], 90))
    assert f["isolation_accuracy"] == pytest.approx(2 / 3)
    assert f["estimation_error_median"] == pytest.approx(0.06)
    half, full = f["by_magnitude"]
    assert (half["relative"], half["detection_rate"], full["detection_rate"]) == (0.5, 0.5, 1.0)
    assert full["detection_ci95"] == pytest.approx([(0.025) ** 0.5, 1.0])
    # P = 0.5 at 0.5x and 1.0 at 1x: 0.95 is crossed at 0.5 + 0.45 / 0.5 * 0.5 = 0.95x
    mdm = f["minimum_detectable"]
    assert mdm["relative"] == pytest.approx(0.95) and mdm["magnitude"] == pytest.approx(1.9)
    assert mdm["below_sweep"] is False


def test_minimum_detectable_below_and_beyond_the_sweep():
    always = [_row(0, "f", relative=0.2, magnitude=0.2, detected=True, detection_delay=0.1)]
    never = [_row(0, "g", relative=0.2, magnitude=0.2)]
    s = CampaignTable(always + never).statistics()
    assert s["families"]["f"]["minimum_detectable"]["below_sweep"] is True
    assert s["families"]["g"]["minimum_detectable"] is None


def test_clopper_pearson_edges():
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    assert clopper_pearson(0, 10)[1] == pytest.approx(1 - 0.025 ** (1 / 10))


def test_figures_are_written(table, tmp_path):
    paths = save_figures(table, tmp_path / "fig", dpi=60)
    assert [p.name for p in paths] == [
        "detection_probability.png",
        "delays.png",
        "estimation_error.png",
    ]
    assert all(p.stat().st_size > 1000 for p in paths)


# -- the SCARA --------------------------------------------------------------------------


def test_scara_campaign_cli_json(tmp_path, capsys):
    from robots.cli import add_campaign_arguments, campaign_main

    parser = add_campaign_arguments(argparse.ArgumentParser())
    args = parser.parse_args(
        [
            "--runs",
            "2",
            "--seed",
            "3",
            "--out",
            str(tmp_path),
            "--json",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    assert campaign_main(args) == 0
    report = json.loads(capsys.readouterr().out)
    for key in (
        "runs",
        "false_alarm_rate",
        "missed_detection_rate",
        "median_detection_delay",
        "table",
        "figures",
        "minimum_detectable",
        "at_reference",
        "statistics",
    ):
        assert key in report
    assert report["runs"] == 2 and report["healthy_runs"] == 1 and report["errors"] == 0
    assert report["false_alarm_rate"] == 0.0
    assert set(report["missed_detection_rate"]) == {"current-sensor"}
    tab = CampaignTable.from_csv(report["table"])
    assert [r["family"] for r in tab.rows] == [None, "current-sensor"]
    assert tab.rows[1]["relative"] == 0.1 and 4.0 <= tab.rows[1]["onset"] <= 8.0
    assert all(p.endswith(".png") for p in report["figures"]) and len(report["figures"]) == 3


def test_scara_campaign_cli_errors(tmp_path, capsys):
    from robots.cli import add_campaign_arguments, campaign_main

    parser = add_campaign_arguments(argparse.ArgumentParser())
    assert campaign_main(parser.parse_args(["--runs", "0", "--out", str(tmp_path)])) == 2
    assert "--runs must be >= 1" in capsys.readouterr().err


def test_the_summary_says_when_no_run_was_at_the_papers_magnitude():
    from robots.campaign import _text

    def report(at_reference):
        return {
            "preset": "paper", "runs": 10, "seed": 1, "wall_time": 2.0, "errors": 0,
            "statistics": {"healthy": {"false_alarms": 0}}, "healthy_runs": 5,
            "false_alarm_rate": 0.0, "false_alarm_ci95": [0.0, 0.52],
            "missed_detection_rate": {"resistance": 0.2},
            "at_reference": {"resistance": at_reference},
            "minimum_detectable": {"resistance": None},
            "median_detection_delay": {"resistance": None},
            "isolation_accuracy": {"resistance": None},
            "table": "t.csv", "figures": [],
        }

    assert "resistance: no run at the paper's magnitude; over the sweep" in _text(report(None))
    text = _text(report({"runs": 4, "detected": 3, "median_delay": 0.5}))
    assert "resistance: at the paper's magnitude 3/4 detected, median delay 0.5 s" in text
