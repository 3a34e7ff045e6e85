"""ARR derivation with thresholds: the SCARA's 12 ARRs and n independent DC-motor joints.

Times ``derive_arrs`` with a cold sympy cache (cleared before each repetition: a first
derivation in a process; the project's memos, :func:`bondgraph.symbols.memo`, are emptied
with it) and a warm one (the caches kept: a repeated derivation), as the
min and median of the repetitions, in CPU seconds of this process (``time.process_time``,
less sensitive to other work on a shared machine than wall time; wall time beside it).
Growth is reported as ratios measured in the same run: ``t(n) / (n t(1))`` and
``t(2n) / t(n)`` over the joints, cold and warm, the share of ``robust_arr`` (the
thresholds, :mod:`bondgraph.bounds`) in the SCARA's time, and the floor of a cold SCARA
derivation (:func:`floor`: the sympy operations no derivation avoids).  Each derivation is checked
(12 SCARA ARRs; 2n ARRs for n joints), so a broken derivation cannot look fast.

Usage::

    python benchmarks/bench_derivation.py               # print the figures
    python benchmarks/bench_derivation.py --write-docs  # and write them to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import sympy as sp
from sympy.core.cache import clear_cache

sys.path.insert(0, str(Path(__file__).resolve().parent))

from doc_section import write_section
from models import motor_chains

import bondgraph.arr as arr_module
from bondgraph.arr import derive_arrs

__all__ = ["floor", "main", "measure"]

SECTION = "## ARR derivation with thresholds (issue 13)"
DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
SIZES = (1, 2, 4, 8, 16, 32, 64)


def measure(build: Callable, count: int, repeat: int, warm: bool) -> tuple[float, float, float]:
    """(min, median) CPU seconds and the min wall seconds of ``derive_arrs(build())``."""
    cpu, wall = [], []
    if warm:
        derive_arrs(build())
    for _ in range(repeat):
        bg = build()
        if not warm:
            clear_cache()
        c0, w0 = time.process_time(), time.perf_counter()
        arrs = derive_arrs(bg)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        if len(arrs) != count:
            raise RuntimeError(f"{bg.name}: {len(arrs)} ARRs, expected {count}")
    return min(cpu), statistics.median(cpu), min(wall)


def _bounds_share(build: Callable) -> float:
    """The share of robust_arr (the thresholds) in one cold derivation, in CPU time."""
    spent = [0.0]
    inner = arr_module.robust_arr

    def timed(*args, **kw):
        c0 = time.process_time()
        try:
            return inner(*args, **kw)
        finally:
            spent[0] += time.process_time() - c0

    arr_module.robust_arr = timed
    try:
        bg = build()
        clear_cache()
        c0 = time.process_time()
        derive_arrs(bg)
        total = time.process_time() - c0
    finally:
        arr_module.robust_arr = inner
    return spent[0] / total


def floor(build: Callable, repeat: int) -> tuple[float, float]:
    """CPU seconds (min over ``repeat``, cold) of what no derivation of ``build()`` avoids.

    (1) The diagnostic causality and the residuals (``assign_causality`` and each redundant
    equation's residual), (2) the derivatives of each residual the thresholds are derived
    for (those ``robust_arr`` is called on, copies reused) by its uncertain parameters and
    its bounded signals, and its expansion: the sympy operations every threshold is made
    of, before any bound.  Returns (1) and (2).
    """
    from bondgraph.bounds import _parameter_derivatives
    from bondgraph.causality import assign_causality
    from bondgraph.elements import Sensor
    from bondgraph.symbols import real_gradient, signal_atoms

    derived: list = []
    inner = arr_module.robust_arr

    def record(name, junction, r, *args, **kw):
        derived.append(r)
        return inner(name, junction, r, *args, **kw)

    arr_module.robust_arr = record
    try:
        bg = build()
        derive_arrs(bg)
    finally:
        arr_module.robust_arr = inner
    params = bg.parameters()
    bounded = {x.name for x in bg.of_type(Sensor) if x.bound}
    first, second = [], []
    for _ in range(repeat):
        bg = build()
        clear_cache()
        c0 = time.process_time()
        prop = assign_causality(bg, "derivative").propagation
        for k in prop.redundant:
            prop.equations[k].residual(prop.values)
        c1 = time.process_time()
        for r in derived:
            _parameter_derivatives(r, params)
            real_gradient(r, [a for (n, _), a in signal_atoms(r).items() if n in bounded])
            sp.expand(r)
        c2 = time.process_time()
        first.append(c1 - c0)
        second.append(c2 - c1)
    return min(first), min(second)


def _scara(preset: str) -> Callable:
    from robots.scara import Scara, scara_bond_graph

    return lambda: scara_bond_graph(Scara(), preset)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    lines = [SECTION, ""]
    load_before = os.getloadavg()
    lines.append(
        "Measured by `python benchmarks/bench_derivation.py --write-docs`: CPU seconds of "
        f"the process (min / median of {args.repeat}; min wall time beside it, which on a "
        "shared machine includes waiting for a core). Cold: sympy's cache cleared before "
        "each derivation, and with it the project's memos (`bondgraph.symbols.memo`: `|e|` "
        "of each term, the gradients, the vertex substitutions, the renamed copies); warm: "
        "kept. Every derivation is checked (12 SCARA ARRs; 2n ARRs for n joints)."
    )
    lines += ["", "| model | cache | CPU s (min / median) | wall s (min) |", "|---|---|---:|---:|"]
    for preset in ("paper", "catalog"):
        for warm in (False, True):
            lo, med, w = measure(_scara(preset), 12, args.repeat, warm)
            cache = "warm" if warm else "cold"
            lines.append(f"| SCARA {preset}, 12 ARRs | {cache} | {lo:.3f} / {med:.3f} | {w:.3f} |")
    share = _bounds_share(_scara("paper"))
    floor_c, floor_d = floor(_scara("paper"), args.repeat)
    times: dict[tuple[int, bool], float] = {}
    for n in SIZES:
        for warm in (False, True):
            lo, med, w = measure(lambda n=n: motor_chains(n), 2 * n, args.repeat, warm)
            times[(n, warm)] = lo
            cache = "warm" if warm else "cold"
            lines.append(f"| {n} joints | {cache} | {lo:.3f} / {med:.3f} | {w:.3f} |")
    lines += [
        "",
        "| joints n | cold t(n)/(n t(1)) | cold t(n)/t(n/2) | warm t(n)/(n t(1)) "
        "| warm t(n)/t(n/2) |",
        "|---:|---:|---:|---:|---:|",
    ]
    for n in SIZES[1:]:
        row = [f"{n}"]
        for warm in (False, True):
            t1, tn, th = times[(1, warm)], times[(n, warm)], times[(n // 2, warm)]
            row += [f"{tn / (n * t1):.2f}", f"{tn / th:.2f}"]
        lines.append("| " + " | ".join(row) + " |")
    load_after = os.getloadavg()
    lines += [
        "",
        f"Thresholds (`robust_arr`) are {100 * share:.0f} % of the SCARA's cold "
        "derivation (CPU time). What no derivation of the SCARA (paper) avoids, cold, "
        f"CPU min of {args.repeat} (`floor` in the script): the diagnostic causality and "
        f"the twelve residuals {floor_c:.3f} s; the derivatives of the seven residuals "
        "whose thresholds are derived (the other five are copies) by their uncertain "
        f"parameters and bounded signals, and their expansion, {floor_d:.3f} s; together "
        f"{floor_c + floor_d:.3f} s, before any bound. Load average (1, 5, 15 min) on this "
        "2-core machine: "
        + "/".join(f"{x:.1f}" for x in load_before) + " before, "
        + "/".join(f"{x:.1f}" for x in load_after) + " after.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write_docs:
        write_section(DOC, SECTION, text)
    return text


if __name__ == "__main__":
    main()
