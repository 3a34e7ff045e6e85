"""The ARR bank, isolability and sensor placement: the SCARA and n independent joints.

Times, in CPU seconds of this process (``time.process_time``; wall time beside it), with
the sympy cache cleared before each repetition (a first derivation in a process):

* the SCARA's bank (``paper`` preset, 4 joints, 12 sensors), with the default ARRs it
  matches (``bg.arrs()`` is part of the bank's time) and, apart, the BG-LFT thresholds of
  every bank entry (bounded on first use);
* sensor placement on the SCARA: every motor fault of the four joints (Ra, La, K, Jm, fm)
  with 5 candidate sensors per joint (20), cheapest sets and every minimal set;
* the bank of n independent DC-motor joints with current, speed and position sensors
  (11 MSO sets each), n = 1 ... 16, and the growth ``t(n) / (n t(1))``;
* with ``--maps``: the detectability maps of the SCARA's motor faults along its healthy
  drilling task (12 ARRs, derivative-free filter), one figure per joint written to
  ``docs/figures/detectability_joint<k>.png``, and the map's own time.

Each result is checked (entry counts, the placement's cheapest cost), so that a broken
run cannot look fast.

Usage::

    python benchmarks/bench_bank.py               # print the figures
    python benchmarks/bench_bank.py --write-docs  # and write them to docs/benchmarks.md
    python benchmarks/bench_bank.py --maps        # only the SCARA's detectability maps
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from doc_section import write_section
from sympy.core.cache import clear_cache

from bondgraph import BondGraph
from bondgraph.bank import arr_bank
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.isolability import isolability, structural_isolability
from bondgraph.placement import Candidate, place_sensors, with_sensors

__all__ = ["joints", "main", "timed"]

SECTION = "## ARR bank, isolability and sensor placement (issue 14)"
DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
SIZES = (1, 2, 4, 8, 16)


def joints(n: int) -> BondGraph:
    """``n`` independent DC-motor joints with current, speed and load-position sensors."""
    one = with_sensors(dc_motor_joint(), [Candidate("q", "Df", junction="jl", integral=True)])
    bg = BondGraph(f"joints_{n}")
    for k in range(1, n + 1):
        bg.include(one, suffix=str(k))
    return bg


def timed(job: Callable[[], object], repeat: int) -> tuple[float, float, float, object]:
    """(min CPU, median CPU, min wall, last result) of ``job()`` on a cold sympy cache."""
    cpu, wall, out = [], [], None
    for _ in range(repeat):
        clear_cache()
        c0, w0 = time.process_time(), time.perf_counter()
        out = job()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), statistics.median(cpu), min(wall), out


def _scara():
    from robots.scara_kinematics import Scara
    from robots.scara_plant import scara_bond_graph

    return scara_bond_graph(Scara(), "paper")


def _candidates() -> list[Candidate]:
    out = []
    for k in (1, 2, 3, 4):
        out += [
            Candidate(f"uR{k}", "De", bond=(f"je{k}", f"Ra{k}"), cost=1.0),
            Candidate(f"uL{k}", "De", bond=(f"je{k}", f"La{k}"), cost=1.0),
            Candidate(f"tK{k}", "De", bond=(f"K{k}", f"jm{k}"), cost=3.0),
            Candidate(f"tJ{k}", "De", bond=(f"jm{k}", f"Jm{k}"), cost=2.0),
            Candidate(f"tf{k}", "De", bond=(f"jm{k}", f"fm{k}"), cost=2.0),
        ]
    return out


def maps(out: Path = DOC.parent / "figures") -> list[str]:
    """The SCARA's detectability maps: one figure per joint; returns report lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from bondgraph.detectability import detectability_map
    from robots.system import ScaraSystem

    system = ScaraSystem("paper")
    run = system.run(noise=False)
    ev = system.arrs.evaluate(run, method="filter")
    motor = ("Ra", "La", "K", "Jm", "fm")
    faults = [f"{x}{k}" for k in (1, 2, 3, 4) for x in (*motor, "i", "omega")]
    c0, w0 = time.process_time(), time.perf_counter()
    m = detectability_map(system.arrs, run, faults, evaluation=ev)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    lines = [f"Detectability maps of {len(faults)} faults along the 12-s healthy task: "
             f"{cpu:.2f} s CPU ({wall:.2f} s wall) for the map alone, after the evaluation.\n",
             "| fault | median while its joint moves | median while it rests | time at rest |",
             "| --- | ---: | ---: | ---: |"]
    for k in (1, 2, 3, 4):
        rest = np.abs(run.true[f"omega{k}"]) < 1e-3
        fig, ax = plt.subplots(figsize=(7, 3.5))
        m.plot([f"{x}{k}" for x in motor], ax=ax,
               title=f"SCARA joint {k}: smallest detectable relative change (healthy task)")
        ax.set_ylim(1e-3, 1e3)
        fig.tight_layout()
        fig.savefig(out / f"detectability_joint{k}.png", dpi=110)
        plt.close(fig)
        for x in ("Ra", "Jm"):
            v = m.minimum[f"{x}{k}"]
            moving = float(np.median(v[~rest])) if (~rest).any() else float("nan")
            still = float(np.median(v[rest])) if rest.any() else float("nan")
            lines.append(f"| {x}{k} | {moving:.3g} | {still:.3g} | {rest.mean():.0%} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--maps", action="store_true", help="only the detectability maps")
    args = ap.parse_args(argv)
    if args.maps:
        print("\n".join(maps()))
        return 0
    start = time.perf_counter()
    load0 = os.getloadavg()
    lines: list[str] = []
    say = lines.append

    bg = _scara()
    c, med, w, bank = timed(lambda: arr_bank(bg), args.repeat)
    if sorted(e.default for e in bank if e.default) != sorted(f"ARR{k}" for k in range(1, 13)):
        raise RuntimeError("the SCARA bank lost a default ARR")
    c_thr, _, w_thr, _ = timed(lambda: [e.arr for e in arr_bank(bg)], 1)
    iso_d = isolability(bg.arrs())
    iso_b = isolability(bank)
    iso_s = structural_isolability(bg)
    say("### The SCARA (`paper`, 4 joints, 12 sensors)\n")
    say("| job | min CPU (s) | median CPU (s) | min wall (s) |")
    say("| --- | ---: | ---: | ---: |")
    say(f"| bank: {len(bank)} MSO sets, {len(bank.realised)} ARRs (enumeration cut at "
        f"`{', '.join(bank.cut)}`), default ARRs included | {c:.2f} | {med:.2f} | {w:.2f} |")
    say(f"| bank and the thresholds of every entry | {c_thr:.2f} | | {w_thr:.2f} |")
    faults = [f"{x}{k}" for k in (1, 2, 3, 4) for x in ("Ra", "La", "K", "Jm", "fm")]
    cands = _candidates()
    c_p, med_p, w_p, p = timed(lambda: place_sensors(bg, cands, faults), args.repeat)
    if not p.complete or p.cost(p.cheapest[0]) != 24.0:
        raise RuntimeError(f"unexpected placement: {p}")
    c_a, _, w_a, pa = timed(
        lambda: place_sensors(bg, cands, faults, minimal="all", max_solutions=10_000), 1
    )
    say(f"| placement, {len(faults)} motor faults, {len(cands)} candidates, cheapest "
        f"({len(p.cheapest)} set(s) of cost {p.cost(p.cheapest[0]):g}, {p.evaluated} "
        f"subsets checked) | {c_p:.2f} | {med_p:.2f} | {w_p:.2f} |")
    say(f"| placement, every minimal set ({len(pa.solutions)} sets, {pa.evaluated} subsets "
        f"checked) | {c_a:.2f} | | {w_a:.2f} |")
    say("")
    say(f"Isolable faults (of {len(iso_d.faults)}): default ARRs {iso_d.n_isolable}, bank "
        f"{iso_b.n_isolable}, structure (with the arm, all 340 748 MSO sets) "
        f"{iso_s.n_isolable}.\n")

    say("### n independent joints (current, speed and position sensors)\n")
    say("| joints | bank entries | min CPU (s) | median CPU (s) | t(n) / (n t(1)) |")
    say("| ---: | ---: | ---: | ---: | ---: |")
    base = None
    for n in SIZES:
        g = joints(n)
        c, med, _, b = timed(lambda g=g: arr_bank(g), args.repeat if n <= 4 else 1)
        if len(b) != 11 * n:
            raise RuntimeError(f"{n} joints: {len(b)} bank entries, expected {11 * n}")
        base = c if base is None else base
        say(f"| {n} | {len(b)} | {c:.2f} | {med:.2f} | {c / (n * base):.2f} |")
    total = time.perf_counter() - start
    load1 = os.getloadavg()
    head = (
        f"Measured by `python benchmarks/bench_bank.py` on {platform.machine()} "
        f"({os.cpu_count()} cores, shared with other work: load average "
        f"{'/'.join(f'{x:.1f}' for x in load0)} before, "
        f"{'/'.join(f'{x:.1f}' for x in load1)} after), Python "
        f"{platform.python_version()}; {total:.0f} s in all.  CPU seconds of the process, "
        "sympy cache cleared before each repetition.\n"
    )
    text = "\n".join([SECTION, "", head, *lines, ""])
    print(text)
    if args.write_docs:
        write_section(DOC, SECTION, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
