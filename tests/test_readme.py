"""The README's claims, as behaviour: its first example gives the relations, thresholds,
signature and run that a hand derivation gives, and its commands run and succeed."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import bondgraph.cli
import robots.cli
from bondgraph import t as time_symbol

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: Table 2 of the paper, as the README example types it in.
RA, LA, K, JM, FM, N, JZ = 8.13, 0.085, 0.043, 0.03, 0.4, 30.0, 1.0
BOUNDS = {"Ra": 0.5, "La": 0.005, "K": 0.004, "Jm": 0.03, "fm": 0.04}


def _blocks(kind: str, text: str | None = None) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", text or README.read_text(), flags=re.S)


def _section(title: str) -> str:
    return README.read_text().split(f"## {title}", 1)[1].split("\n## ", 1)[0]


@pytest.fixture(scope="module")
def example():
    """The README's first example, run as written: its namespace and what it printed."""
    code = _blocks("python")[0]
    out = io.StringIO()
    namespace: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), namespace)
    return namespace, out.getvalue()


def test_the_example_prints_what_the_readme_shows(example):
    _, printed = example
    assert printed.strip().splitlines() == _blocks("text")[0].strip().splitlines()


def test_the_arrs_are_the_hand_written_balances(example):
    """ARR1: the mesh's voltages; ARR2: the motor shaft's torques, the load seen through
    the gear as Jz / N^2 (the load speed is omega / N, its torque N times smaller)."""
    ns, _ = example
    arrs = ns["arrs"]
    U, i, w = (sp.Function(n)(time_symbol) for n in ("U", "i", "omega"))
    Ra, La, Kk, Jm, fm, Nn, Jz = sp.symbols("Ra La K Jm fm N Jz")
    di, dw = i.diff(time_symbol), w.diff(time_symbol)
    d = {n: sp.Symbol(f"Delta_{n}") for n in BOUNDS}
    hand = {
        "je": (
            U - Ra * i - La * di - Kk * w,
            d["Ra"] * abs(i) + d["La"] * abs(di) + d["K"] * abs(w),
        ),
        "jm": (
            Kk * i - fm * w - (Jm + Jz / Nn**2) * dw,
            d["Jm"] * abs(dw) + d["K"] * abs(i) + d["fm"] * abs(w),
        ),
    }
    assert sorted(a.junction for a in arrs) == ["je", "jm"]
    for arr in arrs:
        residual, threshold = hand[arr.junction]
        assert sp.simplify(arr.residual - residual) == 0, arr.name
        assert sp.simplify(arr.threshold - threshold) == 0, arr.name
    # the bounds the thresholds carry are the Uncertain() deviations typed in the example
    for arr in arrs:
        for name, bound in BOUNDS.items():
            if d[name] in arr.threshold.free_symbols:
                assert float(arr.values[d[name]]) == pytest.approx(bound, rel=1e-15)


def test_the_signature_is_the_one_read_off_the_relations(example):
    ns, _ = example
    sig = ns["arrs"].signature
    by_arr = {a.junction: a.name for a in ns["arrs"]}
    seen = {  # which parameters and signals each relation contains
        by_arr["je"]: {"U", "Ra", "La", "K", "i", "omega"},
        by_arr["jm"]: {"K", "Jm", "fm", "N", "Jz", "i", "omega"},
    }
    columns = ["U", "Ra", "La", "K", "Jm", "fm", "N", "Jz", "i", "omega"]
    for c in columns:
        column = dict(zip(sig.arrs, map(bool, sig.column(c)), strict=True))
        assert column == {a: c in s for a, s in seen.items()}, c
    # every fault is seen by some ARR (Mb = 1); none has a column of its own (Ib = 0):
    # Ra, La, U share [1, 0], Jm, fm, N, Jz share [0, 1], K, i, omega share [1, 1]
    printed = str(sig).splitlines()
    assert printed[-2].split() == ["Mb"] + ["1"] * len(columns)
    assert printed[-1].split() == ["Ib"] + ["0"] * len(columns)


def test_the_run_reaches_the_hand_computed_steady_state(example):
    """At rest in current and speed: U = Ra i + K omega and K i = fm omega, so
    omega = K U / (Ra fm + K^2); the slowest time constant, (Jm + Jz/N^2) / fm ~ 0.08 s,
    is long past at 5 s.  The healthy run raises no alarm."""
    ns, _ = example
    run, ev, arrs = ns["run"], ns["ev"], ns["arrs"]
    omega = K * 24.0 / (RA * FM + K**2)
    assert run.true["omega"][-1] == pytest.approx(omega, rel=1e-6)
    assert run.true["i"][-1] == pytest.approx(FM * omega / K, rel=1e-6)
    assert run.t[0] == 0.0 and run.t[-1] == pytest.approx(5.0) and len(run.t) == 5001
    for a in arrs:
        assert not np.any(ev.alarms[a.name]), a.name
        assert np.all(np.abs(ev.residuals[a.name]) <= ev.thresholds[a.name])


# --- the commands -------------------------------------------------------------------------


def test_the_quick_start_commands_install_what_they_run():
    """``pip install -e X && Y``: X's extra exists in pyproject.toml and Y is one of its
    console scripts (or pytest, which the extra installs)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    (block,) = _blocks("bash", _section("Quick start"))
    commands = [c for c in block.splitlines() if c.strip() and not c.startswith("#")]
    assert commands
    for command in commands:
        install, _, run = command.partition(" && ")
        target = shlex.split(install)[-1]
        extras = re.fullmatch(r"\.(?:\[(\w+)\])?", target)
        assert install.startswith("pip install -e ") and extras, command
        name = shlex.split(run)[0]
        if extras.group(1):
            assert extras.group(1) in project["optional-dependencies"], command
            deps = project["optional-dependencies"][extras.group(1)]
            assert name in project["scripts"] or any(d.startswith(name) for d in deps)
        else:
            assert name in project["scripts"], command


def _command_lines() -> list[list[str]]:
    (block,) = _blocks("bash", _section("Command line"))
    lines = [shlex.split(line, comments=True) for line in block.splitlines()]
    return [words for words in lines if words]


def _cheap(words: list[str]) -> list[str]:
    """The command with a Monte-Carlo campaign cut to 4 runs (1000 take 20 min)."""
    words = list(words)
    if "--runs" in words:
        words[words.index("--runs") + 1] = "4"
    return words


@pytest.mark.parametrize("words", _command_lines(), ids=" ".join)
def test_every_command_line_of_the_readme_succeeds(words, tmp_path, monkeypatch, capsys):
    """Each command runs (from a scratch folder holding the repository's examples/) and
    exits 0; with --json its output is one JSON document."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    words = _cheap(words)
    if words[:3] == ["python", "-m", "bondgraph"]:
        program, argv = bondgraph.cli.main, words[3:]
    else:
        program, argv = (
            {"bondgraph": bondgraph.cli.main, "scara-fdi": robots.cli.main}[words[0]],
            words[1:],
        )
    try:
        status = program(argv)
    except SystemExit as exc:  # --help
        status = exc.code
    captured = capsys.readouterr()
    assert status in (0, None), captured.err
    if "--json" in argv:
        json.loads(captured.out)
    if "--out" in argv:
        assert any((tmp_path / argv[argv.index("--out") + 1]).iterdir())
    if "--help" in argv:
        assert "usage:" in captured.out
