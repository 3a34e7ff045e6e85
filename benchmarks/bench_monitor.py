"""The online monitor's throughput and memory against batch evaluation, in one run.

On the DC-motor joint (``bondgraph.examples.dc_motor``, a 20 s run at 1 kHz with a varying
input), in one process:

- batch: ``arrs.evaluate(data, method="filter")`` on the whole record (median of 5);
- ``Monitor.update`` with one sample per call (a dict of floats) and with blocks of 1000
  samples, the diagnosis on (its ring buffer filled) as in use;
- memory over 10^7 samples: the record fed again and again (time stamps continuing) in
  blocks of 1000, tracemalloc's current and peak after 10^6 and after 10^7 samples, and
  the process' maximum resident size.

Each streamed result is checked against batch (residuals and bounds to 1e-12 of the
thresholds, alarms equal), so a broken monitor cannot look fast.  Targets (issue 12):
1-sample updates >= 50 k samples/s, blocks of 1000 >= 0.5x batch, memory flat.

Usage::

    python benchmarks/bench_monitor.py               # print the figures
    python benchmarks/bench_monitor.py --write-docs  # and write them to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import platform
import re
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import sympy as sp

from bondgraph import simulate, t
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.monitor import Monitor

__all__ = ["main", "run_all"]

SECTION = "## Online monitor"
DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
RECORD = 20.0  # seconds at 1 kHz
LONG = 10**7


def _check(out, ev) -> None:
    for a in ev.names:
        scale = 1e-12 * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        for q in ("residuals", "lower", "upper"):
            got = np.concatenate([getattr(b, q)[a] for b in out])
            assert np.max(np.abs(got - getattr(ev, q)[a])) <= scale, (a, q)
        got = np.concatenate([b.alarms[a] for b in out])
        assert np.array_equal(got, ev.alarms[a]), a


def _timed(mon: Monitor, feeds: list[dict], reps: int, ev) -> float:
    """Median time of streaming ``feeds`` from a reset; the last result checked."""
    times = []
    for _ in range(reps):
        mon.reset()
        t0 = time.perf_counter()
        out = [mon.update(b) for b in feeds]
        out.append(mon.flush())
        times.append(time.perf_counter() - t0)
    _check(out, ev)
    return statistics.median(times)


def run_all() -> list[str]:
    t_start = time.perf_counter()
    bg = dc_motor_joint()
    arrs = bg.arrs()
    run = simulate(bg, RECORD, {"U": 24.0 * (1 + sp.sin(3 * t) / 4)}, 1000.0)
    data = {"t": run.t, **run.signals()}
    n = len(run.t)
    ev = arrs.evaluate(data, method="filter")
    batch = []
    for _ in range(5):
        t0 = time.perf_counter()
        arrs.evaluate(data, method="filter")
        batch.append(time.perf_counter() - t0)
    tb = statistics.median(batch)

    mon = Monitor(arrs, dt=1e-3)
    rows = [{k: float(v[j]) for k, v in data.items()} for j in range(n)]
    t1 = _timed(mon, rows, 3, ev)
    blocks = [{k: v[a : a + 1000] for k, v in data.items()} for a in range(0, n, 1000)]
    tk = _timed(mon, blocks, 5, ev)

    # memory over 10^7 samples: the record again and again, time stamps continuing
    mon.reset()
    period = (n // 1000) * 1000
    base = {k: v[:period] for k, v in data.items() if k != "t"}
    marks = {}
    tracemalloc.start()
    fed = 0
    t0 = time.perf_counter()
    while fed < LONG:
        for a in range(0, period, 1000):
            k = fed + np.arange(1000)
            mon.update({"t": k * 1e-3, **{s: v[a : a + 1000] for s, v in base.items()}})
            fed += 1000
            if fed in (10**6, LONG):
                marks[fed] = tracemalloc.get_traced_memory()
            if fed >= LONG:
                break
    t_long = time.perf_counter() - t0
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    r1, rk, rb = n / t1, n / tk, n / tb
    (c6, p6), (c7, p7) = marks[10**6], marks[LONG]
    info = (
        f"Machine: {platform.processor() or platform.machine()}; Python "
        f"{platform.python_version()}, numpy {np.__version__}. Script run time "
        f"{time.perf_counter() - t_start:.0f} s."
    )
    return [
        SECTION,
        "",
        "Measured by `python benchmarks/bench_monitor.py --write-docs` in one process: the "
        "DC-motor joint (`bondgraph.examples.dc_motor`), a 20 s run at 1 kHz "
        f"({n} samples, U = 24 (1 + sin(3t)/4) V), method `filter`; the monitor with its "
        "diagnosis on. Every streamed result is checked against batch evaluation (1e-12 of "
        "the thresholds, alarms equal). Medians of the repetitions.",
        "",
        info,
        "",
        "| run | samples/s | x batch |",
        "|---|---:|---:|",
        f"| batch `arrs.evaluate` (whole record) | {rb:,.0f} | 1.00 |",
        f"| `Monitor.update`, 1 sample per call (dict of floats) | {r1:,.0f} | {r1 / rb:.2f} |",
        f"| `Monitor.update`, blocks of 1000 | {rk:,.0f} | {rk / rb:.2f} |",
        "",
        f"Memory over {LONG:.0e} samples (blocks of 1000, the record repeated; "
        f"{LONG / t_long:,.0f} samples/s with tracemalloc on): traced current / peak "
        f"{c6 / 1024:.0f} / {p6 / 1024:.0f} KiB after 1e6 samples, {c7 / 1024:.0f} / "
        f"{p7 / 1024:.0f} KiB after 1e7; maximum resident size of the process {rss:.0f} MiB.",
        "",
        f"Targets: 1-sample updates >= 50 k samples/s: {r1 / 1e3:.0f} k "
        f"({'met' if r1 >= 5e4 else 'NOT met'}); blocks of 1000 >= 0.5x batch: "
        f"{rk / rb:.2f}x ({'met' if rk >= 0.5 * rb else 'NOT met'}); memory flat: peak "
        f"{p7 / max(p6, 1):.2f}x from 1e6 to 1e7 samples "
        f"({'met' if p7 <= 1.1 * p6 + 65536 else 'NOT met'}).",
    ]


def write_docs(lines: list[str], path: Path = DOC) -> None:
    """Replace (or append) this section of ``path``, keeping the other sections intact."""
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    block = "\n".join(lines).rstrip() + "\n"
    pattern = re.compile(rf"^{re.escape(SECTION)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: block + "\n", text).rstrip() + "\n"
    else:
        text = text.rstrip() + "\n\n" + block
    path.write_text(text)
    print(f"wrote {SECTION!r} to {path}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; with ``--write-docs`` write its section of docs/benchmarks.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-docs", action="store_true", help=f"write {DOC}")
    args = parser.parse_args(argv)
    lines = run_all()
    print("\n".join(lines))
    if args.write_docs:
        write_docs(lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
