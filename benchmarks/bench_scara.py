"""SCARA benchmark: the stages of the main job and the simulator's speed against real time.

Run ``python benchmarks/bench_scara.py [--write-docs]``.  Stages are timed through the
library in one process (fresh objects, so nothing is reused across stages that the main
job would not reuse); the whole main job is timed as a subprocess ``scara-fdi --out DIR``,
as a user runs it.  With ``--write-docs`` the section ``## SCARA main job`` of
``docs/benchmarks.md`` is replaced.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import sympy as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from doc_section import write_section  # noqa: E402  (benchmarks/ is on the path)

from robots.scenarios import SCENARIOS, run_scenario  # noqa: E402
from robots.system import ScaraSystem  # noqa: E402


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def stages(preset: str) -> dict[str, float]:
    """Seconds per stage of one preset's diagnosis, in main-job order."""
    sp.core.cache.clear_cache()
    system, t_build = _timed(lambda: ScaraSystem(preset))
    _, t_arrs = _timed(lambda: system.arrs)
    _, t_compile = _timed(lambda: system.simulator)
    out = {"bond graph and task": t_build, "ARR derivation (12 ARRs)": t_arrs,
           "simulator compile": t_compile}
    healthy = None
    for name in SCENARIOS:
        res, dt = _timed(lambda name=name, h=healthy: run_scenario(system, name, healthy=h))
        healthy = healthy or res.run
        out[f"scenario {name} (simulate, evaluate, isolate, estimate)"] = dt
    runs = [_timed(lambda: system.run(seed=1))[1] for _ in range(3)]
    out["_run"] = min(runs)
    out["_duration"] = system.trajectory.duration
    evals = [_timed(lambda: system.evaluate(healthy))[1] for _ in range(3)]
    out["_evaluate"] = min(evals)
    return out


def main_job_seconds() -> float | None:
    """Wall time of ``scara-fdi --out DIR`` in a subprocess, or None if it is not installed."""
    exe = Path(sys.executable).with_name("scara-fdi")
    if not exe.exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([str(exe), "--out", tmp], check=True, capture_output=True)
        return time.perf_counter() - t0


def report() -> str:
    lines = ["## SCARA main job", ""]
    lines.append(
        "Measured by `python benchmarks/bench_scara.py --write-docs` on "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"sympy {sp.__version__}: stages through the library in one process, the whole "
        "job as the installed `scara-fdi` in a subprocess."
    )
    lines.append("")
    for preset in ("paper", "catalog"):
        st = stages(preset)
        run, dur, ev = st.pop("_run"), st.pop("_duration"), st.pop("_evaluate")
        lines += [f"### Preset `{preset}`", "", "| stage | seconds |", "| --- | ---: |"]
        lines += [f"| {k} | {v:.2f} |" for k, v in st.items()]
        lines.append(f"| total of the stages | {sum(st.values()):.2f} |")
        lines += [
            "",
            f"Simulating the {dur:g} s task (4 joints, 12 sensors at 1 kHz, 4 position "
            f"controllers) takes {run:.2f} s: {dur / run:.1f} times faster than real time. "
            f"Evaluating the 12 ARRs with the derivative filter on its 12001 samples takes "
            f"{ev:.2f} s once the ARR set is compiled (the first evaluation compiles it).",
            "",
        ]
    job = main_job_seconds()
    target = "met" if job is not None and job < 20 else "not met"
    lines.append(
        f"Whole main job (`scara-fdi`, preset `paper`, three scenarios and the figures, "
        f"install excluded): {job:.1f} s against the 20 s target ({target})."
        if job is not None
        else "Whole main job: `scara-fdi` is not installed in this environment."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args()
    section = report()
    print(section)
    if args.write_docs:
        write_section(ROOT / "docs" / "benchmarks.md", "## SCARA main job", section)
