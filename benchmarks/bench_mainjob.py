"""The main job, ``scara-fdi`` alone: where its time goes, stage by stage.

Runs ``python -m robots.cli --out <tmp>`` in a fresh process (as a user does), reads the
stage timings it prints on stderr (model, derivation, simulator compile, the three
scenarios, figures), and times the imports alone (``python -c "import robots.cli"``) and a
bare interpreter (``python -c pass``) in the same run, the baseline of process start-up.
Reports wall and CPU seconds of the whole job (CPU from ``resource``'s children usage).

Usage::

    python benchmarks/bench_mainjob.py               # print the figures
    python benchmarks/bench_mainjob.py --write-docs  # and write them to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "run"]

SECTION = "## SCARA main job: where the time goes (issue 13)"
DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
STAGE = re.compile(r"^\[\d+/\d+\] (.*?) \.\.\. ([0-9.]+) s$")


def run(cmd: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s, stderr) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=os.environ)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stderr


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args(argv)
    bare = run([sys.executable, "-c", "pass"])
    imports = run([sys.executable, "-c", "import robots.cli"])
    with tempfile.TemporaryDirectory() as tmp:
        job = run([sys.executable, "-m", "robots.cli", "--out", tmp])
        stages = [
            (m.group(1).replace(tmp, "OUT"), m.group(2))
            for m in map(STAGE.match, job[2].splitlines())
            if m
        ]
    load = os.getloadavg()[0]
    lines = [SECTION, ""]
    lines.append(
        "Measured by `python benchmarks/bench_mainjob.py --write-docs`: `scara-fdi` (preset "
        f"paper) in a fresh process, load average {load:.1f} on {os.cpu_count()} cores "
        "when it ran (a busy machine when above the core count). Stage times are the job's "
        'own (wall); imports are a separate `python -c "import robots.cli"`.'
    )
    lines += ["", "| stage | wall s |", "|---|---:|"]
    lines.append(f"| interpreter start-up (`python -c pass`) | {bare[0]:.2f} |")
    lines.append(f"| imports (`import robots.cli`) | {imports[0]:.2f} |")
    lines += [f"| {name} | {float(s):.1f} |" for name, s in stages]
    lines.append(f"| **whole job** | **{job[0]:.1f}** (CPU {job[1]:.1f} s) |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write_docs:
        doc = DOC.read_text()
        pat = re.compile(re.escape(SECTION) + r"\n.*?(?=\n## |\Z)", re.S)
        if pat.search(doc):
            doc = pat.sub(lambda m: text.rstrip("\n") + "\n", doc)
        else:
            doc = doc.rstrip("\n") + "\n\n" + text
        DOC.write_text(doc)
    return text


if __name__ == "__main__":
    main()
