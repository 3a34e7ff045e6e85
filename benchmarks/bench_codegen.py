"""Residual and threshold evaluation throughput of the codegen backends (plain script).

The DC-motor joint's two ARRs and their thresholds (r1, r2, a1, a2 over i, di, w, dw, U)
on 10^7 samples: Msamples/s of each backend, of plain ``sympy.lambdify`` without CSE, and
the memory-bandwidth limit measured in the same run (a streaming ``np.add`` over arrays of
the same size, converted with the bytes the ARR set moves per sample: 5 inputs read plus
4 outputs written, 72 bytes).

A second section measures the raw path (``--raw``): raw samples of the DC-motor joint with
bounded sensors (``bondgraph.examples.dc_motor``) to residuals, bounds and alarm flags, one
thread, through :func:`codegen.compile_raw` (numpy, and the generated C), against what the
same work cost before (the filter signal by signal, the evaluator, the start-up term and the
alarm rule one after the other) and against the memory-bandwidth bound of the same bytes.

Usage::

    python benchmarks/bench_codegen.py [--samples N] [--repeat R] [--raw]
                                       [--write docs/benchmarks.md]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import sympy as sp
from doc_section import write_section

from codegen import ExpressionSet, available_backends
from codegen.numeric import default_threads

__all__ = ["arr_set", "main", "measure", "measure_raw"]

SECTION = "## Residual evaluation (codegen)"
RAW_SECTION = "## Raw samples to alarms (codegen.raw)"


def arr_set() -> ExpressionSet:
    """The DC-motor joint's ARRs and thresholds, noise terms for the default filter."""
    i, di, w, dw, U = sp.symbols("i di w dw U")
    Ra, La, K, fm, J = sp.symbols("Ra La K fm J")
    g1, zi, zw = 2 / (np.e * 0.01), 0.005, 0.01
    return ExpressionSet(
        "dc_motor",
        {
            "r1": U - La * di - Ra * i - K * w,
            "r2": K * i - fm * w - J * dw,
            "a1": 0.5 * abs(i) + 0.005 * abs(di) + 0.004 * abs(w)
            + (Ra * zi + La * g1 * zi + K * zw),
            "a2": 0.004 * abs(i) + 0.04 * abs(w) + 0.03 * abs(dw)
            + (K * zi + fm * zw + J * g1 * zw),
        },
        {"i": [i, di], "w": [w, dw], "U": [U]},
        {Ra: 8.13, La: 0.085, K: 0.043, fm: 0.4, J: 0.03 + 1 / 900},
    )


def best(f: Callable[[], object], repeat: int) -> float:
    """The shortest of *repeat* timings of ``f()``, in seconds."""
    f()  # warm up: compile, page in
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(n: int, repeat: int) -> dict[str, float]:
    """Msamples/s of every variant, and the bandwidth figures."""
    es = arr_set()
    rng = np.random.default_rng(0)
    data = {s.name: rng.uniform(-2.0, 2.0, n) for s in es.symbols}
    res: dict[str, float] = {}
    threads = default_threads()
    res["threads"] = threads
    a, b, c = np.ones(n), np.ones(n), np.empty(n)
    t = best(lambda: np.add(a, b, out=c), repeat)
    res["bandwidth_GBps"] = 24 * n / t / 1e9  # 2 arrays read, 1 written
    # The same add split over the evaluators' threads: what the memory gives them all.
    parts = [slice(k * n // threads, (k + 1) * n // threads) for k in range(threads)]
    with ThreadPoolExecutor(threads) as pool:
        def split_add() -> None:
            list(pool.map(lambda s: np.add(a[s], b[s], out=c[s]), parts))

        t = best(split_add, repeat)
    res["bandwidth_threads_GBps"] = 24 * n / t / 1e9
    bytes_per_sample = 8 * (len(es.symbols) + len(es.names))
    res["bytes_per_sample"] = bytes_per_sample
    res["limit"] = res["bandwidth_GBps"] * 1e3 / bytes_per_sample
    res["limit_threads"] = res["bandwidth_threads_GBps"] * 1e3 / bytes_per_sample
    plain = sp.lambdify(list(es.symbols), list(es.bound_expressions().values()), "numpy")
    args = [data[s.name] for s in es.symbols]
    res["sympy.lambdify (no CSE)"] = n / best(lambda: plain(*args), repeat) / 1e6
    outs = {k: np.empty(n) for k in es.names}
    for backend in available_backends():
        if backend == "lambdify":
            continue
        for th in dict.fromkeys([threads, 1]):
            ev = es.compile(backend=backend, threads=th)
            label = backend if th == threads else f"{backend}, 1 thread"
            res[label] = n / best(lambda ev=ev: ev(data), repeat) / 1e6
            res[f"{label}, out= reused"] = (
                n / best(lambda ev=ev: ev(data, out=outs), repeat) / 1e6
            )
    return res


def table(res: dict[str, float], n: int) -> str:
    """The markdown section with the figures of *res*."""
    lam = res["sympy.lambdify (no CSE)"]
    figures = ("bandwidth_GBps", "bandwidth_threads_GBps", "bytes_per_sample", "limit",
               "limit_threads", "threads")
    rows = [k for k in res if k not in figures]
    limit = max(res["limit"], res["limit_threads"])
    fastest = max(res[k] for k in rows)
    lines = [
        SECTION,
        "",
        f"`python benchmarks/bench_codegen.py`: the DC-motor joint's two ARRs and thresholds "
        f"(r1, r2, a1, a2 over i, di, w, dw, U), {n:.0e} samples, float64, on "
        f"{platform.machine()} ({platform.python_version()}, numpy {np.__version__}), "
        f"{res['threads']} thread(s) by default (`codegen.numeric.default_threads`: the CPUs "
        "this process may use) and on one thread. Plain lambdify runs on one thread: it has "
        "no other way. Best of several runs; input checks (NaN/inf) on. \"out= reused\" "
        "writes into preallocated output arrays; otherwise every call allocates its four "
        "outputs (fresh pages cost the kernel's zeroing).",
        "",
        f"| variant | Msamples/s | x lambdify | / bandwidth limit ({res['threads']} threads) |",
        "|---|---:|---:|---:|",
    ]
    for k in rows:
        lines.append(f"| {k} | {res[k]:.1f} | {res[k] / lam:.2f} | {res[k] / limit:.2f} |")
    lines += [
        f"| memory-bandwidth limit, 1 thread | {res['limit']:.1f} | {res['limit'] / lam:.2f} "
        f"| {res['limit'] / limit:.2f} |",
        f"| memory-bandwidth limit, {res['threads']} threads | {res['limit_threads']:.1f} | "
        f"{res['limit_threads'] / lam:.2f} | {res['limit_threads'] / limit:.2f} |",
        "",
        f"Bandwidth: a streaming `np.add(a, b, out=c)` over {n:.0e} doubles moved "
        f"{res['bandwidth_GBps']:.1f} GB/s on one thread and "
        f"{res['bandwidth_threads_GBps']:.1f} GB/s split over {res['threads']} threads "
        f"(24 bytes per element); the ARR set moves {res['bytes_per_sample']:.0f} bytes per "
        f"sample (5 inputs read, 4 outputs written), so the limit is {res['limit']:.1f} "
        f"and {res['limit_threads']:.1f} Msamples/s.",
        "",
        f"Targets: default (numpy) backend >= 3x plain lambdify: "
        f"{res['numpy'] / lam:.2f}x with fresh outputs, "
        f"{res['numpy, out= reused'] / lam:.2f}x with reused outputs"
        + (" (met)." if res["numpy"] / lam >= 3 else " (missed with fresh outputs)."
           if res["numpy, out= reused"] / lam >= 3 else " (missed).")
        + (f" On one thread: {res['numpy, 1 thread'] / lam:.2f}x and "
           f"{res['numpy, 1 thread, out= reused'] / lam:.2f}x." if res["threads"] > 1 else "")
        + f" Fastest backend within 2x of the bandwidth limit: {limit / fastest:.2f}x away"
        + (" (met)." if limit / fastest <= 2 else " (missed)."),
        "",
    ]
    return "\n".join(lines)


def raw_case(n: int):
    """The DC-motor joint's set, filter, sample time and n raw samples of U, i, omega."""
    from bondgraph import simulate
    from bondgraph.evaluation import raw_inputs
    from bondgraph.examples.dc_motor import dc_motor_joint

    bg = dc_motor_joint(0.005, 0.01)
    run = simulate(bg, t_end=0.5, inputs={"U": 24.0}, rate=1000.0, seed=0)
    arrs = bg.arrs()
    dt, est, es, _ = raw_inputs(arrs, run)
    rng = np.random.default_rng(1)
    t = np.arange(n) * dt
    raw = {
        "U": 24.0 + 0.5 * np.sin(2 * np.pi * t),
        "i": 0.5 + 0.1 * np.sin(2 * np.pi * t) + rng.uniform(-0.005, 0.005, n),
        "omega": 100.0 + rng.uniform(-0.01, 0.01, n),
    }
    return arrs, es, est, dt, t, raw


def before_raw_path(es, est, dt, t, raw) -> None:
    """The raw path as it ran before codegen.raw: each signal's filter, then the rest."""
    from bondgraph.evaluation import ALARM_RTOL, exceeds
    from codegen import evaluate_filtered

    out = dict(evaluate_filtered(es, t, raw, est))
    first = {}
    for sname, syms in es.signals.items():
        first[syms[0].name] = float(raw[sname][0])
        first.update({s.name: 0.0 for s in syms[1:]})
    static = es.evaluate(first)
    step = np.ones_like(t)
    step[0] = 0.0
    phi = 1.0 - est.derivatives(t, step, 0)[0]
    phi[0] = 1.0
    for bound, (r, a, side) in es.startup.items():
        out[bound] = out[bound] + side * (abs(float(static[r])) + float(static[a])) * phi
    for r, lo, hi in es.alarms.values():
        exceeds(out[r], out[lo], out[hi], ALARM_RTOL)


# What moving the raw path's bytes costs with nothing computed: 3 arrays read, 8 written
# (sums, so that nothing is elided) and 2 byte arrays, with plain and non-temporal stores.
STREAM_C = r"""
#include <stddef.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
int stream_plain(size_t n, const double *restrict a, const double *restrict b,
                 const double *restrict c, double *restrict o0, double *restrict o1,
                 double *restrict o2, double *restrict o3, double *restrict o4,
                 double *restrict o5, double *restrict o6, double *restrict o7,
                 unsigned char *restrict f0, unsigned char *restrict f1)
{
    for (size_t k = 0; k < n; ++k) {
        const double x = a[k], y = b[k], z = c[k];
        o0[k] = x; o1[k] = y; o2[k] = z; o3[k] = x + y;
        o4[k] = y + z; o5[k] = x + z; o6[k] = x - y; o7[k] = y - z;
        f0[k] = x > y; f1[k] = y > z;
    }
    return 0;
}
int stream_nt(size_t n, const double *restrict a, const double *restrict b,
              const double *restrict c, double *restrict o0, double *restrict o1,
              double *restrict o2, double *restrict o3, double *restrict o4,
              double *restrict o5, double *restrict o6, double *restrict o7,
              unsigned char *restrict f0, unsigned char *restrict f1)
{
    /* by tiles of 64 samples, like the fused kernel: each output's tile is 8 whole cache
       lines in a row, so the write-combining buffers fill before they are flushed */
    size_t k = 0;
#if defined(__SSE2__)
    double *const o[8] = {o0, o1, o2, o3, o4, o5, o6, o7};
    for (; k + 64 <= n; k += 64) {
        double t[8][64];
        for (size_t j = 0; j < 64; ++j) {
            const double x = a[k + j], y = b[k + j], z = c[k + j];
            t[0][j] = x; t[1][j] = y; t[2][j] = z; t[3][j] = x + y;
            t[4][j] = y + z; t[5][j] = x + z; t[6][j] = x - y; t[7][j] = y - z;
            f0[k + j] = x > y; f1[k + j] = y > z;
        }
        for (int m = 0; m < 8; ++m)
            for (size_t j = 0; j < 64; j += 2) _mm_stream_pd(o[m] + k + j, _mm_loadu_pd(t[m] + j));
    }
    _mm_sfence();
#endif
    return stream_plain(n - k, a + k, b + k, c + k, o0 + k, o1 + k, o2 + k, o3 + k, o4 + k,
                        o5 + k, o6 + k, o7 + k, f0 + k, f1 + k);
}
"""


def timed(f: Callable[[], object], repeat: int) -> tuple[float, float, float]:
    """``(min, median)`` wall seconds and min CPU seconds (``process_time``) of *repeat*
    calls of ``f()``, after one call to warm up."""
    f()
    wall, cpu = [], []
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        f()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), float(np.median(wall)), min(cpu)


def measure_raw(n: int, repeat: int) -> dict:
    """Msamples/s of the raw path's variants (min, median, CPU), the bounds, the threads.

    Every figure comes from this process and run: the bandwidth bound of the same bytes,
    a C kernel that only streams those bytes (plain and non-temporal stores), the path as
    it was before :mod:`codegen.raw` (the baseline), the previous C state machine
    (``<name>_run``) and the fused C kernel and blocked numpy path of today.
    """
    import os

    from codegen import compile_raw
    from codegen.cbuild import build_c
    from codegen.raw import RawEvaluator, _build_run_kernel
    from codegen.threads import idle_cpus

    res: dict = {"load": os.getloadavg()[0], "threads": default_threads()}
    _, es, est, dt, t, raw = raw_case(n)
    res["cpus"] = len(os.sched_getaffinity(0))
    res["idle"] = idle_cpus(res["cpus"])
    rows: dict[str, tuple[float, float, float]] = {}

    def rate(label: str, f: Callable[[], object], m: int = n, rep: int = repeat) -> None:
        wall, med, cpu = timed(f, rep)
        rows[label] = (m / wall / 1e6, m / med / 1e6, m / cpu / 1e6 if cpu > 0 else np.inf)

    a, b, c = np.ones(n), np.ones(n), np.empty(n)
    res["bandwidth_GBps"] = 24 * n / timed(lambda: np.add(a, b, out=c), repeat)[0] / 1e9
    res["copy_GBps"] = 16 * n / timed(lambda: np.copyto(c, a), repeat)[0] / 1e9
    # 3 raw signals read, r, lo, hi, a of two ARRs written (8 doubles), two bool flags
    res["bytes_per_sample"] = 8 * len(es.signals) + 8 * len(es.names) + len(es.alarms)
    bw = max(res["bandwidth_GBps"], res["copy_GBps"])
    res["limit"] = bw * 1e3 / res["bytes_per_sample"]
    ins = [np.ascontiguousarray(raw[s_]) for s_ in es.signals]
    outs = [np.empty(n) for _ in es.names] + [np.empty(n, np.uint8) for _ in es.alarms]
    ptrs = [x.ctypes.data for x in ins + outs]
    if "c" in available_backends():
        for kind in ("plain", "nt"):
            k = build_c(STREAM_C, f"stream_{kind}", 3, 0, 10)
            label = "streaming the same bytes in C, " + (
                "plain stores" if kind == "plain" else "non-temporal stores")
            rate(label, lambda k=k: k(n, *ptrs))
    m = min(n, 10**6)  # the old path is slow: timed on fewer samples
    tm, rawm = t[:m], {k: v[:m] for k, v in raw.items()}
    rate("baseline: before codegen.raw (filter per signal, evaluator, start-up, exceeds)",
         lambda: before_raw_path(es, est, dt, tm, rawm), m, max(1, repeat // 3))
    if "c" in available_backends():
        old = _build_run_kernel(es, est)
        rate("previous C: the state machine's _run (blocks of 128, plain stores), out= reused",
             lambda: old(n, *ptrs[:3], dt, *ptrs[3:]))
    for backend in ("numpy", "c"):
        if backend == "c" and "c" not in available_backends():
            continue
        ev = compile_raw(es, est, backend=backend)
        out = {o: np.empty(n) for o in es.names} | {f: np.empty(n, bool) for f in es.alarms}
        rate(f"codegen.raw, {backend}", lambda ev=ev: ev(dt, raw))
        rate(f"codegen.raw, {backend}, out= reused", lambda ev=ev, out=out: ev(dt, raw, out=out))
    ev2 = RawEvaluator(es, est, "numpy", threads=2)
    rate("codegen.raw, numpy, threads=2, out= reused", lambda: ev2(dt, raw, out=out))
    # where the numpy path's time goes: its filter alone, the evaluator alone
    ev1, ys = RawEvaluator(es, est, "numpy"), [np.ascontiguousarray(raw[s_]) for s_ in es.signals]

    def filter_only() -> None:
        for _ in ev1._filtered(dt, ys):
            pass

    rate("part of numpy: its filter alone (the chunks' matrix products)", filter_only)
    feed = ev1.filtered(dt, raw)
    evaluator = es.compile(threads=1)
    outs8 = {o: np.empty(n) for o in es.names}
    rate("part of numpy: the compiled evaluator alone (1 thread, out= reused)",
         lambda: evaluator(feed, check=False, out=outs8))
    res["rows"] = rows
    res["load_end"] = os.getloadavg()[0]
    return res


def raw_table(res: dict, n: int) -> str:
    """The markdown section of the raw path."""
    rows, limit = res["rows"], res["limit"]
    base = next(v[0] for k, v in rows.items() if k.startswith("baseline"))
    lines = [
        RAW_SECTION,
        "",
        f"`python benchmarks/bench_codegen.py --raw`: raw samples of the DC-motor joint with "
        f"bounded sensors (`bondgraph.examples.dc_motor`, 3 raw signals U, i, omega) to the "
        f"residuals, lower and upper bounds (the filters' start-up term included) and alarm "
        f"flags of its two ARRs, {n:.0e} samples, one thread, on {platform.machine()}, numpy "
        f"{np.__version__}; one-minute load average {res['load']:.1f} on {res['cpus']:.0f} "
        "CPUs when the run started (other work shares the machine: the figures are noisy, "
        "the ratios in one run less so). Msamples/s from the fastest of the repeats, from "
        "their median, and from the least CPU time (`time.process_time`); ratios from the "
        "fastest. The baseline is timed on 1e6 samples.",
        "",
        "`codegen.raw, c` is the fused kernel (`codegen.c.generate_fused_c`: the filters' "
        "recursion, expressions, start-up term and alarm rule in one pass by tiles of 64 "
        "samples, non-temporal stores on long records); `codegen.raw, numpy` filters every "
        "signal of a chunk of 2^15 samples with one matrix product per derivative order "
        "(`codegen.filters.svf_block_matrices`), then runs the evaluator, the start-up term "
        "and the alarm rule on the chunk. \"out= reused\" writes into preallocated arrays; "
        "otherwise every call allocates its outputs (fresh pages cost the kernel's zeroing).",
        "",
        "| variant | Msamples/s | median | CPU | / bandwidth bound | x baseline |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for k, (best_, med, cpu) in rows.items():
        lines.append(f"| {k} | {best_:.1f} | {med:.1f} | {cpu:.1f} | {best_ / limit:.2f} | "
                     f"{best_ / base:.1f} |")
    lines += [
        f"| memory-bandwidth bound of the same bytes | {limit:.1f} | | | 1.00 | "
        f"{limit / base:.1f} |",
        "",
        f"Bound: {res['bytes_per_sample']:.0f} bytes per sample (3 raw doubles read, 8 "
        f"output doubles and 2 flag bytes written) at the faster of a streaming "
        f"`np.add(a, b, out=c)` ({res['bandwidth_GBps']:.1f} GB/s) and `np.copyto` "
        f"({res['copy_GBps']:.1f} GB/s) over {n:.0e} doubles in the same run. Plain stores "
        "read every output line before writing it, so a kernel with plain stores moves "
        "more bytes than it writes; non-temporal stores do not, and can pass the bound.",
        "",
    ]
    c = rows.get("codegen.raw, c, out= reused")
    npy = rows["codegen.raw, numpy, out= reused"]
    nt = rows.get("streaming the same bytes in C, non-temporal stores")
    plain = rows.get("streaming the same bytes in C, plain stores")
    if c is not None and nt is not None and plain is not None:
        fast = c[0] >= 100
        near = limit / c[0] <= 2
        lines += [
            f"Targets (issue 13 item 1, one thread). C >= 100 Msamples/s: {c[0]:.1f}"
            + (" (met)" if fast else " (not met)")
            + f"; within 2x of the bound: {limit / c[0]:.2f}x"
            + (" (met)." if near else " (not met).")
            + f" The fused kernel runs at {c[0] / nt[0]:.2f} of a kernel that only streams "
            f"the same bytes with the same stores ({nt[0]:.1f} Msamples/s; "
            f"{plain[0]:.1f} with plain stores): the memory sets its pace. In CPU time "
            f"(memory stalls included) it does {c[2]:.1f} Msamples/s; the process held a CPU "
            f"for {c[0] / c[2]:.2f} of the wall time, the rest went to the other work on the "
            f"machine (load {res['load']:.1f} at the start, {res['load_end']:.1f} at the end, "
            f"on {res['cpus']:.0f} CPUs).",
            "",
        ]
    fl = rows["part of numpy: its filter alone (the chunks' matrix products)"]
    fe = rows["part of numpy: the compiled evaluator alone (1 thread, out= reused)"]
    lines += [
        f"numpy >= 30 Msamples/s: {npy[0]:.1f}"
        + (" (met)" if npy[0] >= 30 else " (not met)")
        + f"; within 6x of the bound: {limit / npy[0]:.2f}x"
        + (" (met)." if limit / npy[0] <= 6 else " (not met).")
        + f" Its filter alone runs at {fl[0]:.1f} and the evaluator alone (every output "
        f"written once, out of cache) at {fe[0]:.1f} Msamples/s: together at most "
        f"1/(1/{fl[0]:.1f} + 1/{fe[0]:.1f}) = {1 / (1 / fl[0] + 1 / fe[0]):.1f}, before the "
        "start-up term and the alarm rule; numpy has no non-temporal stores, so its ceiling "
        "is the plain-store streaming above.",
        "",
        f"Threads: the raw path runs on one thread (its chunks, at most 2^15 samples, are "
        f"below what the evaluator splits over threads), so `threads=2` (the same work) gives "
        f"{rows['codegen.raw, numpy, threads=2, out= reused'][0] / npy[0]:.2f}x one thread "
        f"here; the evaluator's default (`codegen.default_threads`) was {res['threads']:.0f} "
        f"of {res['cpus']:.0f} CPUs at this load (`idle_cpus`: {res['idle']:.0f}).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark, print the table, optionally write the markdown section."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=10**7)
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--raw", action="store_true", help="the raw path's section instead")
    p.add_argument("--write", type=Path, default=None, help="markdown file to update")
    args = p.parse_args(argv)
    if args.raw:
        res = measure_raw(args.samples, args.repeat)
        section, title = raw_table(res, args.samples), RAW_SECTION
    else:
        section, title = table(measure(args.samples, args.repeat), args.samples), SECTION
    print(section)
    if args.write is not None:
        write_section(args.write, title, section)


if __name__ == "__main__":
    main()
