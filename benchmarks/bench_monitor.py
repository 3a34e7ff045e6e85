"""The online monitor's throughput and memory against batch evaluation, in one run.

On the DC-motor joint (``bondgraph.examples.dc_motor``, a 20 s run at 1 kHz with a varying
input), in one process:

- batch: ``arrs.evaluate(data, method="filter")`` on the whole record (median of 5);
- ``Monitor.update`` with one sample per call (a dict of floats) and with blocks of 1000
  samples, the diagnosis on (its ring buffer filled) as in use;
- memory over 10^7 samples: the record fed again and again (time stamps continuing) in
  blocks of 1000, tracemalloc's current and peak after 10^6 and after 10^7 samples, and
  the process' maximum resident size;
- the generated C ``<name>_step`` (``codegen.c``, ``gcc -O2``): a small C driver calls
  ``_init`` once and ``_step`` in a loop over the record preloaded in memory, the record
  repeated to 10^7 steps, timed inside the driver (``clock_gettime``).

Each streamed result is checked against batch (residuals and bounds to 1e-12 of the
thresholds, alarms equal), the C step's first pass over the record too, so a broken
monitor cannot look fast.  Targets (issue 12): 1-sample updates >= 50 k samples/s, blocks
of 1000 >= 0.5x batch, memory flat, C ``_step`` >= 10 M samples/s.

Usage::

    python benchmarks/bench_monitor.py               # print the figures
    python benchmarks/bench_monitor.py --write-docs  # and write them to docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import sympy as sp
from doc_section import write_section

from bondgraph import simulate, t
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.monitor import Monitor

__all__ = ["main", "run_all"]

SECTION = "## Online monitor"
DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
RECORD = 20.0  # seconds at 1 kHz
LONG = 10**7
C_STEPS = 10**7

# init on the first sample, one pass of step over the record (written out for the check),
# then the timed loop: the record again and again, C_STEPS steps in all
C_DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@name@.h"
int main(int argc, char **argv) {
    if (argc != 4) return 90;
    size_t n = (size_t)atol(argv[2]), steps = (size_t)atol(argv[3]);
    double dt;
    FILE *f = fopen(argv[1], "rb");
    double *raw = malloc(n * @P@_N_RAW * sizeof(double));
    if (!f || !raw || fread(&dt, sizeof dt, 1, f) != 1
        || fread(raw, sizeof(double), n * @P@_N_RAW, f) != n * @P@_N_RAW) return 91;
    fclose(f);
    @name@_state s;
    double out[@P@_N_OUT], sum = 0.0;
    if (@name@_init(&s, dt, raw) != 0) return 92;
    for (size_t k = 0; k < n; ++k) {
        if (@name@_step(&s, raw + k * @P@_N_RAW, out) != 0) return 93;
        fwrite(out, sizeof(double), @P@_N_OUT, stdout);
    }
    if (@name@_init(&s, dt, raw) != 0) return 94;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    size_t k = 0;
    for (size_t j = 0; j < steps; ++j) {
        if (@name@_step(&s, raw + k * @P@_N_RAW, out) != 0) return 95;
        sum += out[0];
        if (++k == n) k = 0;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    double t_step = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    /* _run over the record's columns, again and again (the state carried on) */
    double *col = malloc(n * @P@_N_RAW * sizeof(double));
    double *res = malloc(n * @P@_N_OUTPUTS * sizeof(double));
    unsigned char *fl = malloc(n * (@P@_N_ALARMS + 1));
    if (!col || !res || !fl) return 96;
    for (size_t q = 0; q < n; ++q)
        for (size_t j = 0; j < @P@_N_RAW; ++j) col[j * n + q] = raw[q * @P@_N_RAW + j];
    if (@name@_init(&s, dt, raw) != 0) return 97;
    size_t done = 0;
    clock_gettime(CLOCK_MONOTONIC, &a);
    while (done < steps) {
        if (@name@_run(&s, n, @cols@, @res@@flags@) != 0) return 98;
        sum += res[n - 1];
        done += n;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    double t_run = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    fprintf(stderr, "%.9f %.9f %zu %.17g\n", t_step, t_run, done, sum);
    free(raw); free(col); free(res); free(fl);
    return 0;
}
"""


def c_step_rate(arrs, data, ev) -> tuple[float, float, str]:
    """Samples/s of the generated C ``_step`` and ``_run`` (gcc -O2); ``_step``'s first
    pass over the record checked against batch."""
    from bondgraph.evaluation import raw_inputs
    from codegen._source import step_layout
    from codegen.c import generate_c

    gcc = shutil.which("gcc")
    if gcc is None:
        return float("nan"), float("nan"), "gcc not found"
    dt, est, es, raw = raw_inputs(arrs, data)
    n = len(data["t"])
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for fname, text in generate_c(es, est).items():
            (d / fname).write_text(text)
        src = C_DRIVER.replace("@name@", es.name).replace("@P@", es.name.upper())
        src = src.replace("@cols@", ", ".join(f"col + {j} * n" for j in range(len(es.signals))))
        src = src.replace("@res@", ", ".join(f"res + {k} * n" for k in range(len(es.names))))
        src = src.replace("@flags@", "".join(f", fl + {k} * n" for k in range(len(es.alarms))))
        (d / "drive.c").write_text(src)
        cmd = [gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
               "-D_POSIX_C_SOURCE=199309L", "-o", str(d / "drive"), str(d / "drive.c"),
               str(d / f"{es.name}.c"), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        R = np.column_stack([np.asarray(raw[k], dtype=float) for k in es.signals])
        (d / "raw.bin").write_bytes(np.float64(dt).tobytes() + R.tobytes())
        res = subprocess.run([str(d / "drive"), str(d / "raw.bin"), str(n), str(C_STEPS)],
                             capture_output=True, check=True)
    layout = step_layout(es)
    out = np.frombuffer(res.stdout, dtype=np.float64).reshape(n, len(layout))
    col = {key: k for k, key in enumerate(layout)}
    for a in ev.names:
        scale = 1e-12 * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        for q, attr in (("r", "residuals"), ("lo", "lower"), ("hi", "upper")):
            got = out[:, col["output", f"{q}_{a}"]]
            assert np.max(np.abs(got - getattr(ev, attr)[a])) <= scale, (a, q)
    t_step, t_run, done = res.stderr.split()[:3]
    version = subprocess.run([gcc, "-dumpfullversion"], capture_output=True, text=True)
    return C_STEPS / float(t_step), int(done) / float(t_run), f"gcc {version.stdout.strip()} -O2"


def _check(out, ev) -> None:
    for a in ev.names:
        scale = 1e-12 * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        for q in ("residuals", "lower", "upper"):
            got = np.concatenate([getattr(b, q)[a] for b in out])
            assert np.max(np.abs(got - getattr(ev, q)[a])) <= scale, (a, q)
        got = np.concatenate([b.alarms[a] for b in out])
        assert np.array_equal(got, ev.alarms[a]), a


def _timed(mon: Monitor, feeds: list[dict], reps: int, ev) -> float:
    """Median time of streaming ``feeds`` from a reset, then an untimed pass checked.

    The timed passes handle each block as a consumer in a control room would (its alarms
    read) and keep none: keeping 20001 result objects alive makes the interpreter's
    garbage collector walk the whole heap (sympy's objects included) again and again,
    which the monitor does not cost.  The checked pass keeps them all.
    """
    times = []
    for _ in range(reps):
        mon.reset()
        t0 = time.perf_counter()
        for b in feeds:
            mon.update(b).alarms  # noqa: B018 - read, as a consumer would
        mon.flush()
        times.append(time.perf_counter() - t0)
    mon.reset()
    out = [mon.update(b) for b in feeds]
    out.append(mon.flush())
    _check(out, ev)
    return statistics.median(times)


def run_all() -> list[str]:
    t_start = time.perf_counter()
    load0 = os.getloadavg()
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
    rc, rr, compiler = c_step_rate(arrs, data, ev)

    r1, rk, rb = n / t1, n / tk, n / tb
    (c6, p6), (c7, p7) = marks[10**6], marks[LONG]
    info = (
        f"Machine: {platform.processor() or platform.machine()} ({os.cpu_count()} cores, "
        "load average over 1, 5, 15 min {:.1f}/{:.1f}/{:.1f} before, ".format(*load0)
        + "{:.1f}/{:.1f}/{:.1f} after); Python ".format(*os.getloadavg())
        + f"{platform.python_version()}, numpy {np.__version__}. Script run time "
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
        f"| generated C `_step`, 1 sample per call ({compiler}) | {rc:,.0f} | {rc / rb:.2f} |",
        f"| generated C `_run` over the record ({compiler}) | {rr:,.0f} | {rr / rb:.2f} |",
        "",
        f"The C `_step` is {rc / r1:,.0f} times the Python monitor's 1-sample `update` and "
        f"{rc / rb:.1f} times batch evaluation ({C_STEPS:.0e} steps over the record "
        "preloaded in memory, timed in the driver with `clock_gettime`; its first pass "
        "checked against batch to 1e-12 of the thresholds); `_run` over the whole record "
        f"(its columns, {len(data['t'])} samples a call, the state carried on) is "
        f"{rr / rc:.1f} times `_step`: `_step` is `_run` on one sample, and pays the "
        "block set-up (the state into locals and back) at every sample.",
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
        f"({'met' if p7 <= 1.1 * p6 + 65536 else 'NOT met'}); C `_step` >= 10 M samples/s: "
        f"{rc / 1e6:.1f} M ({'met' if rc >= 1e7 else 'NOT met'}).",
    ]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; with ``--write-docs`` write its section of docs/benchmarks.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-docs", action="store_true", help=f"write {DOC}")
    args = parser.parse_args(argv)
    lines = run_all()
    print("\n".join(lines))
    if args.write_docs:
        write_section(DOC, SECTION, "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
