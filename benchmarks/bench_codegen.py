"""Residual and threshold evaluation throughput of the codegen backends (plain script).

The DC-motor joint's two ARRs and their thresholds (r1, r2, a1, a2 over i, di, w, dw, U)
on 10^7 samples: Msamples/s of each backend, of plain ``sympy.lambdify`` without CSE, and
the memory-bandwidth limit measured in the same run (a streaming ``np.add`` over arrays of
the same size, converted with the bytes the ARR set moves per sample: 5 inputs read plus
4 outputs written, 72 bytes).

Usage::

    python benchmarks/bench_codegen.py [--samples N] [--repeat R] [--write docs/benchmarks.md]
"""

from __future__ import annotations

import argparse
import platform
import re
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import sympy as sp

from codegen import ExpressionSet, available_backends
from codegen.numeric import default_threads

__all__ = ["arr_set", "main", "measure"]

SECTION = "## Residual evaluation (codegen)"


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


def write_section(path: Path, section: str) -> None:
    """Replace (or append) this benchmark's section of *path*, leaving the rest alone."""
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    pattern = re.compile(re.escape(SECTION) + r"\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _m: section, text)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark, print the table, optionally write the markdown section."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=10**7)
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--write", type=Path, default=None, help="markdown file to update")
    args = p.parse_args(argv)
    res = measure(args.samples, args.repeat)
    section = table(res, args.samples)
    print(section)
    if args.write is not None:
        write_section(args.write, section)


if __name__ == "__main__":
    main()
