"""The ``scara-fdi`` command: JSON schema and outcomes of the paper's scenarios, the
console script as a subprocess, the main job's figures, and one-line errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from estimate_bounds import bias_tolerance, resistance_tolerance

from robots.cli import main
from robots.figures import DETECTABILITY_FIGURES, FIGURES
from robots.scenarios import SCENARIOS
from robots.system import ScaraSystem

TOP_KEYS = {"scenario", "preset", "fault", "residuals", "isolated", "estimate"}
EXTRA_TOP = {"candidates", "path_deviation", "faults", "diagnosis"}
DIAGNOSIS_KEYS = {"status", "first_alarm_time", "onset_estimate", "candidates"}
CANDIDATE_KEYS = {"fault", "kind", "estimate", "bound", "consistent", "fit"}
FAULT_KEYS = {"kind", "target", "magnitude", "time"}
RESIDUAL_KEYS = {"name", "joint", "max_ratio_before_fault", "alarm", "first_alarm_time"}
ESTIMATE_KEYS = {"fault", "value"}


def _run_json(capsys, scenario: str) -> dict:
    assert main(["--scenario", scenario, "--json"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert len(lines) == 1, "exactly one JSON object on stdout"
    return json.loads(lines[0])


def _check_schema(doc: dict, scenario: str) -> None:
    assert TOP_KEYS <= set(doc) <= TOP_KEYS | EXTRA_TOP
    assert doc["scenario"] == scenario
    assert doc["preset"] == "paper"
    if scenario == "healthy":
        assert doc["fault"] is None
        assert doc["estimate"] is None
    else:
        assert set(doc["fault"]) == FAULT_KEYS
        assert isinstance(doc["fault"]["kind"], str)
        assert isinstance(doc["fault"]["target"], str)
        assert isinstance(doc["fault"]["magnitude"], float)
        assert isinstance(doc["fault"]["time"], float)
        assert ESTIMATE_KEYS <= set(doc["estimate"]) <= ESTIMATE_KEYS | {"guaranteed"}
        assert isinstance(doc["estimate"]["fault"], str)
        assert isinstance(doc["estimate"]["value"], float)
    d = doc["diagnosis"]
    assert DIAGNOSIS_KEYS <= set(d) <= DIAGNOSIS_KEYS | {"window"}
    assert d["status"] in ("healthy", "isolated", "ambiguous", "unexplained")
    flags = [c["consistent"] for c in d["candidates"]]
    assert flags == sorted(flags, reverse=True)  # consistent candidates first
    for c in d["candidates"]:
        assert set(c) >= CANDIDATE_KEYS
        assert c["kind"] in ("sensor", "parameter", "actuator", "pair")
        assert c["bound"] is None or (len(c["bound"]) == 2 and c["bound"][0] <= c["bound"][1])
    if d["status"] == "isolated":
        assert doc["isolated"] == [d["candidates"][0]["fault"]]
    assert isinstance(doc["isolated"], list)
    assert all(isinstance(x, str) for x in doc["isolated"])
    assert len(doc["residuals"]) == 12
    for row in doc["residuals"]:
        assert RESIDUAL_KEYS <= set(row) <= RESIDUAL_KEYS | {"kind"}
        assert isinstance(row["name"], str)
        assert type(row["joint"]) is int and 1 <= row["joint"] <= 4
        assert isinstance(row["max_ratio_before_fault"], float)
        assert type(row["alarm"]) is bool
        assert row["first_alarm_time"] is None or isinstance(row["first_alarm_time"], float)
        assert (row["first_alarm_time"] is not None) == row["alarm"]
    assert sorted({r["joint"] for r in doc["residuals"]}) == [1, 2, 3, 4]


def _joint2(doc: dict) -> dict[str, dict]:
    return {r["kind"]: r for r in doc["residuals"] if r["joint"] == 2}


def test_healthy_json(capsys):
    doc = _run_json(capsys, "healthy")
    _check_schema(doc, "healthy")
    assert not any(r["alarm"] for r in doc["residuals"])
    assert all(r["max_ratio_before_fault"] < 1.0 for r in doc["residuals"])
    assert doc["isolated"] == []


def test_current_sensor_json(capsys):
    doc = _run_json(capsys, "current-sensor")
    _check_schema(doc, "current-sensor")
    assert doc["fault"] == {"kind": "sensor", "target": "i2", "magnitude": 0.6, "time": 6.0}
    j2 = _joint2(doc)
    for kind in ("electrical", "mechanical"):
        assert j2[kind]["alarm"], kind
        assert 6.0 <= j2[kind]["first_alarm_time"] <= 6.5, kind
    assert not any(r["alarm"] for r in doc["residuals"] if r["joint"] != 2)
    assert all(r["max_ratio_before_fault"] < 1.0 for r in doc["residuals"])
    assert doc["isolated"] == ["i2"]
    assert doc["estimate"]["fault"] == "i2"
    system = ScaraSystem("paper")  # the injected 0.6 A, to the noise-limited accuracy
    t = np.arange(round(system.trajectory.duration * system.rate) + 1) / system.rate
    tol = bias_tolerance(system.preset, t, 6.0, 0.6)
    assert tol < 0.01 and doc["estimate"]["value"] == pytest.approx(0.6, rel=tol)


def test_resistance_json(capsys):
    doc = _run_json(capsys, "resistance")
    _check_schema(doc, "resistance")
    assert doc["fault"] == {"kind": "parameter", "target": "Ra2", "magnitude": 2.0, "time": 6.0}
    j2 = _joint2(doc)
    assert j2["electrical"]["alarm"]
    assert 6.0 <= j2["electrical"]["first_alarm_time"] <= 6.5
    assert not j2["mechanical"]["alarm"]
    assert not any(r["alarm"] for r in doc["residuals"] if r["joint"] != 2)
    # Ra2 and a gain on U2 both fit (U2 is nearly proportional to i2 on this task)
    assert doc["diagnosis"]["status"] == "ambiguous" and doc["isolated"] == []
    assert doc["estimate"]["fault"] == "Ra2" and doc["estimate"]["guaranteed"] is None
    system = ScaraSystem("paper")  # the injected 2 ohm; the true current from the plant
    run = system.run([SCENARIOS["resistance"]])
    tol = resistance_tolerance(system.preset, run.t, run.true["i2"], 6.0, 2.0)
    assert tol < 0.01 and doc["estimate"]["value"] == pytest.approx(2.0, rel=tol)


def _console_script() -> list[str]:
    exe = shutil.which("scara-fdi") or str(Path(sys.executable).with_name("scara-fdi"))
    if not Path(exe).exists():
        pytest.skip("the scara-fdi console script is not installed (pip install -e .)")
    return [exe]


def test_console_script_json_on_stdout_only():
    proc = subprocess.run(
        [*_console_script(), "--scenario", "healthy", "--json"],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)  # the whole of stdout is one JSON document
    _check_schema(doc, "healthy")
    assert "[1/" not in proc.stdout and "error" not in proc.stdout
    assert "[1/" in proc.stderr  # the progress went to stderr


def _check_png(path: Path) -> None:
    import matplotlib.image

    assert path.stat().st_size > 10_000, path.name
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    assert np.ptp(img[..., :3]) > 0.5, f"{path.name} is blank"


def test_main_job_writes_the_figures(tmp_path, monkeypatch, capsys):
    out = tmp_path / "figs"
    assert main(["--out", str(out)]) == 0
    captured = capsys.readouterr()
    text = captured.out
    for piece in ("ARR10", "current-sensor", "resistance", "isolated:   i2",
                  "consistent: Ra2", "verdict:    ambiguous", "cries wolf", str(out.resolve())):
        assert piece in text, piece
    assert "[7/7]" in captured.err and "[7/7]" not in text
    for number in range(4, 14):
        _check_png(out / FIGURES[number])
    for joint in (1, 2, 3, 4):  # the detectability maps, listed in the report
        _check_png(out / DETECTABILITY_FIGURES[joint])
        assert DETECTABILITY_FIGURES[joint] in text
    # the default folder is ./scara-fdi-out/, created in the working directory
    monkeypatch.chdir(tmp_path)
    assert not (tmp_path / "scara-fdi-out").exists()
    assert main(["-q"]) == 0
    assert capsys.readouterr().err == ""
    for number in range(4, 14):
        assert (tmp_path / "scara-fdi-out" / FIGURES[number]).stat().st_size > 10_000
    for name in DETECTABILITY_FIGURES.values():
        assert (tmp_path / "scara-fdi-out" / name).stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "flood", "--json"], "invalid choice"),
        (["--preset", "toy"], "invalid choice"),
        (["--json"], "--json needs --scenario"),
        (["--scenario", "healthy", "--out", "x"], "--out applies to the main job"),
        (["--bogus"], "unrecognized arguments"),
    ],
)
def test_errors_are_one_line_with_status_2(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("scara-fdi: error: ")
    assert message in lines[0]


def test_library_error_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["-q", "--out", str(blocker / "sub")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("scara-fdi: error: ")


def test_fault_spec_encoder_bias_json(capsys):
    # a 1 mrad bias on joint 2's encoder: only the kinematic ARR6 fires (through the
    # filtered derivative of the step); the diagnosis isolates q2 from the data alone
    assert main(["--fault", "bias:q2:0.001@6", "--json", "-q"]) == 0
    doc = json.loads(capsys.readouterr().out)
    _check_schema(doc, "custom")
    assert doc["fault"] == {"kind": "sensor", "target": "q2", "magnitude": 0.001, "time": 6.0}
    d = doc["diagnosis"]
    assert d["status"] == "isolated" and doc["isolated"] == ["q2"]
    lo, hi = d["candidates"][0]["bound"]
    assert lo <= 0.001 <= hi
    assert abs(d["onset_estimate"] - 6.0) <= 0.02


def test_fault_spec_actuator_offset_json(capsys):
    # the drive of joint 2 delivers 3 V less than commanded: ARR2 (which reads the
    # commanded U2) is off by -3 V; the offset is isolated and estimated from the data
    assert main(["--fault", "actuator:U2:-3@6", "--json", "-q"]) == 0
    doc = json.loads(capsys.readouterr().out)
    _check_schema(doc, "custom")
    assert doc["isolated"] == ["U2"]
    assert doc["estimate"]["value"] == pytest.approx(-3.0, abs=0.05)
    lo, hi = doc["estimate"]["guaranteed"]
    assert lo <= -3.0 <= hi


@pytest.mark.parametrize(
    "spec",
    ["bias:q2@6", "bias:q2:x@6", "gain:U2:0.8@6", "bias:q2:0.001@-1", "bias:q2:nan@6",
     "factor:K1:0.8", "bias:nosuch:1@6"],
)
def test_bad_fault_spec_is_one_line_and_status_2(capsys, spec):
    assert main(["--fault", spec, "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("scara-fdi: error:")
    assert spec.split(":")[1].split("@")[0] in err[0] or spec in err[0]
