"""The main job, ``scara-fdi`` alone: where its time goes, stage by stage.

Runs ``python -m robots.cli --out <tmp>`` in a fresh process (as a user does), reads the
stage timings it prints on stderr (model, derivation, simulator compile, the three
scenarios, figures), and times the imports alone (``python -c "import robots.cli"``) and a
bare interpreter (``python -c pass``) in the same run, the baseline of process start-up.
Reports wall and CPU seconds of the whole job (CPU from ``resource``'s children usage: the
job's own process and the copy it forks to draw figures), min and median of ``--repeat``
runs, and the load average when the runs started.

With ``--baseline TREE`` (a checkout of an earlier commit, e.g. ``git archive`` unpacked)
the same job runs from that tree too, alternately with this one (``PYTHONPATH`` set to
each tree), so that both see the same machine in the same minutes: the table then has a
column for each and their ratio.

Usage::

    python benchmarks/bench_mainjob.py                     # print the figures
    python benchmarks/bench_mainjob.py --repeat 3 --baseline /tmp/before
    python benchmarks/bench_mainjob.py --write-docs        # and write them to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from doc_section import write_section

__all__ = ["Job", "job", "main", "run"]

SECTION = "## SCARA main job: where the time goes (issue 13)"
ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "benchmarks.md"
STAGE = re.compile(r"^\[\d+/\d+\] (.*?) \.\.\. ([0-9.]+) s$")


def run(cmd: list[str], tree: Path = ROOT) -> tuple[float, float, str]:
    """(wall s, CPU s, stderr) of one child process run with ``tree`` on ``PYTHONPATH``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=tree)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stderr


class Job:
    """The runs of the main job from one tree: wall, CPU and stage seconds of each."""

    def __init__(self, tree: Path) -> None:
        self.tree = tree
        self.walls: list[float] = []
        self.cpus: list[float] = []
        self.stages: list[dict[str, float]] = []

    def add(self) -> None:
        """One more run, in a fresh temporary folder."""
        with tempfile.TemporaryDirectory() as tmp:
            wall, cpu, err = run([sys.executable, "-m", "robots.cli", "--out", tmp], self.tree)
            stages = {}
            for m in map(STAGE.match, err.splitlines()):
                if m:
                    stages[m.group(1).replace(tmp, "OUT")] = float(m.group(2))
        self.walls.append(wall)
        self.cpus.append(cpu)
        self.stages.append(stages)

    def stage(self, name: str) -> float:
        """The median over the runs of a stage's seconds (nan where it is missing)."""
        return statistics.median(s.get(name, float("nan")) for s in self.stages)


def job(tree: Path, repeat: int) -> Job:
    """``repeat`` runs of the main job from ``tree`` (see :class:`Job`)."""
    out = Job(tree)
    for _ in range(repeat):
        out.add()
    return out


def _cell(values: list[float]) -> str:
    return f"{min(values):.1f} / {statistics.median(values):.1f}"


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="runs of the job (each tree)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a tree of an earlier commit, run alternately with this one")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    bare = run([sys.executable, "-c", "pass"])
    imports = run([sys.executable, "-c", "import robots.cli"])
    now = Job(ROOT)
    base = Job(args.baseline) if args.baseline is not None else None
    for _ in range(args.repeat):  # alternately: the same minutes for both
        if base is not None:
            base.add()
        now.add()
    load_end = os.getloadavg()[0]
    lines = [SECTION, ""]
    lines.append(
        "Measured by `python benchmarks/bench_mainjob.py --write-docs"
        + (f" --repeat {args.repeat}" if args.repeat > 1 else "")
        + (" --baseline BEFORE" if base is not None else "")
        + "`: `scara-fdi` (preset paper) in a fresh process, "
        + (f"{args.repeat} runs each, " if args.repeat > 1 else "")
        + (
            "alternately with the tree before issue 13 item 5's changes (BEFORE), "
            if base is not None
            else ""
        )
        + f"load average {load:.1f} at the start and {load_end:.1f} at the end on "
        f"{os.cpu_count()} cores (a busy machine when above the core count). Stage times "
        "are the job's own (wall, median of the runs); whole job: min / median, wall and "
        'CPU (the job and the copy it forks to draw); imports are a separate `python -c '
        '"import robots.cli"`.'
    )
    names = list(now.stages[0])
    if base is not None:
        names += [n for n in base.stages[0] if n not in names]
        lines += ["", "| stage | before s | after s | after / before |", "|---|---:|---:|---:|"]
        lines.append(f"| interpreter start-up (`python -c pass`) | | {bare[0]:.2f} | |")
        lines.append(f"| imports (`import robots.cli`) | | {imports[0]:.2f} | |")
        for n in names:
            b, a = base.stage(n), now.stage(n)
            lines.append(f"| {n} | {b:.1f} | {a:.1f} | {a / b:.2f} |")
        lines.append(
            f"| **whole job, wall** (min / median) | {_cell(base.walls)} | {_cell(now.walls)} "
            f"| {min(now.walls) / min(base.walls):.2f} |"
        )
        lines.append(
            f"| **whole job, CPU** (min / median) | {_cell(base.cpus)} | {_cell(now.cpus)} "
            f"| {min(now.cpus) / min(base.cpus):.2f} |"
        )
    else:
        lines += ["", "| stage | wall s |", "|---|---:|"]
        lines.append(f"| interpreter start-up (`python -c pass`) | {bare[0]:.2f} |")
        lines.append(f"| imports (`import robots.cli`) | {imports[0]:.2f} |")
        lines += [f"| {n} | {now.stage(n):.1f} |" for n in names]
        lines.append(
            f"| **whole job** (min / median) | **{_cell(now.walls)}** "
            f"(CPU {_cell(now.cpus)} s) |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write_docs:
        write_section(DOC, SECTION, text)
    return text


if __name__ == "__main__":
    main()
