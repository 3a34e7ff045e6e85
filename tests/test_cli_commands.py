"""``scara-fdi``'s subcommands and the one error convention of both command lines.

The dispatch tests replace the jobs by recorders, so that they check which job runs with
which options without simulating; one real run checks the ``scenario`` subcommand end to
end against the paper's injected fault (a 0.6 A bias on i2).
"""

from __future__ import annotations

import json

import pytest

import robots.cli as cli
from bondgraph.cli import main as bondgraph_main
from bondgraph.faults import SensorBias


@pytest.fixture
def jobs(monkeypatch):
    """Record the job each command line would run instead of running it."""
    seen: list[tuple[str, dict]] = []

    def record(kind):
        def job(args, err, out):
            seen.append((kind, {k: v for k, v in vars(args).items() if k != "command"}))
            return 0

        return job

    monkeypatch.setattr(cli, "_run_one", record("one"))
    monkeypatch.setattr(cli, "_main_job", record("main"))
    return seen


def test_help_lists_every_subcommand(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: scara-fdi")
    for command in ("run", "scenario", "fault", "campaign"):
        assert f"\n    {command} " in out, command
    for command in ("run", "scenario", "fault", "campaign"):
        assert cli.main([command, "--help"]) == 0
        assert capsys.readouterr().out.startswith(f"usage: scara-fdi {command}")


def test_no_command_is_the_main_job_and_run_is_the_same(jobs):
    assert cli.main([]) == 0
    assert cli.main(["run"]) == 0
    assert cli.main(["--preset", "catalog", "--seed", "3", "--out", "d"]) == 0
    assert cli.main(["run", "--preset", "catalog", "--seed", "3", "--out", "d"]) == 0
    assert [kind for kind, _ in jobs] == ["main"] * 4
    assert jobs[0][1] == jobs[1][1]
    assert jobs[2][1] == jobs[3][1]
    assert jobs[2][1]["preset"] == "catalog" and jobs[2][1]["seed"] == 3


def test_scenario_and_fault_subcommands_equal_the_stable_forms(jobs):
    pairs = [
        (["--scenario", "resistance", "--preset", "catalog", "--json"],
         ["scenario", "resistance", "--preset", "catalog", "--json"]),
        (["--fault", "bias:q2:0.001@6", "--fault", "actuator:U2:-3@6", "--payload", "0.7",
          "--seed", "5", "--json", "-q"],
         ["fault", "bias:q2:0.001@6", "actuator:U2:-3@6", "--payload", "0.7", "--seed", "5",
          "--json", "-q"]),
    ]
    for stable, sub in pairs:
        assert cli.main(stable) == 0 and cli.main(sub) == 0
        assert jobs[-2] == jobs[-1]
    kind, opts = jobs[-1]
    assert kind == "one" and opts["payload"] == 0.7 and opts["seed"] == 5 and opts["quiet"]
    assert opts["fault"][0] == SensorBias("q2", 0.001, at=6.0)


def test_campaign_subcommand_passes_its_options(monkeypatch, capsys):
    calls = []

    def fake(runs, seed, preset, **options):
        calls.append((runs, seed, preset, options))
        return {"runs": runs}

    monkeypatch.setattr(cli, "run_default_campaign", fake)
    monkeypatch.setattr(cli, "run_honest_study", fake)
    argv = ["campaign", "--runs", "7", "--seed", "2", "--preset", "catalog", "--workers", "1",
            "--out", "x", "--json", "--quiet"]
    assert cli.main(argv) == 0
    assert json.loads(capsys.readouterr().out) == {"runs": 7}
    runs, seed, preset, options = calls[0]
    assert (runs, seed, preset) == (7, 2, "catalog")
    assert options == {"healthy": None, "out": "x", "fmt": "csv", "workers": 1,
                       "scheduler": None, "progress": False}
    assert cli.main([*argv, "--honest"]) == 0
    assert "healthy" not in calls[1][3]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["scenario", "flood"], "invalid choice: 'flood' (choose from 'healthy', "),
        (["fault"], "the following arguments are required: SPEC (see scara-fdi fault --help)"),
        (["fault", "bias:q2@6"], "bad fault SPEC 'bias:q2@6'"),
        (["run", "--json"], "unrecognized arguments: --json (see scara-fdi run --help)"),
        (["--preset", "catalog", "run"], "--preset: give the options after the command 'run'"),
        (["campaign", "--runs", "0"], "--runs must be >= 1, got 0"),
        (["campaign", "--bogus"], "(see scara-fdi campaign --help)"),
        (["--fault", "bias:q2:1@6", "--scenario", "healthy"], "--fault and --scenario exclude"),
    ],
)
def test_scara_fdi_errors_are_one_line_with_status_2(jobs, capsys, argv, message):
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and jobs == []
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("scara-fdi: error: ")
    assert message in lines[0]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["arrs"], "required: MODULE:FACTORY (see bondgraph arrs --help)"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        (["simulate", "x:y", "--t-end", "z"], "invalid float value: 'z'"),
    ],
)
def test_bondgraph_errors_follow_the_same_convention(capsys, argv, message):
    assert bondgraph_main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert captured.out == "" and len(lines) == 1
    assert lines[0].startswith("bondgraph: error: ") and message in lines[0]


def test_scenario_subcommand_end_to_end(capsys):
    assert cli.main(["scenario", "current-sensor", "--json", "-q"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert captured.err == ""
    assert doc["scenario"] == "current-sensor" and doc["preset"] == "paper"
    assert doc["isolated"] == ["i2"]
    # the injected bias is 0.6 A (the paper's): estimated within 1 %
    assert doc["estimate"]["value"] == pytest.approx(0.6, rel=0.01)
