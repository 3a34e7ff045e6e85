"""The thread pool the evaluators split long inputs over.

Chunks of samples are independent, and numpy's ufuncs, BLAS and ctypes calls release the
GIL, so :func:`spread` cuts the samples into one chunk-aligned span per thread and runs
them on one pool shared by every evaluator of the process (rebuilt in a forked child).

Examples
--------
>>> def span(ins, ps, outs, blocks, lo, hi, chunk, check):
...     return [(lo, hi)]
>>> spread(span, threads=1, serial_chunk=8, parallel_chunk=8)([], [], [], None, 20, True)
[(0, 20)]
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from codegen.errors import CodegenError

__all__ = [
    "MIN_CHUNKS_PER_THREAD",
    "THREADS_ENV",
    "Run",
    "Span",
    "default_threads",
    "idle_cpus",
    "spread",
]

#: Environment variable overriding the default number of evaluation threads.
THREADS_ENV = "BONDGRAPH_FDI_THREADS"

#: Chunks a thread takes at least: below this, the hand-off costs more than it saves.
MIN_CHUNKS_PER_THREAD = 4

_POOL: tuple[ThreadPoolExecutor, int] | None = None  # the shared pool and its size
_POOL_LOCK = threading.Lock()

#: ``span(ins, ps, outs, blocks, lo, hi, chunk, check) -> flagged chunks``: samples
#: ``lo:hi`` of one evaluator, by chunks of *chunk*.
Span = Callable[[list, list, list, Any, int, int, int, bool], list[tuple[int, int]]]

#: ``run(ins, ps, outs, blocks, n, check) -> flagged chunks``: samples ``0:n``.
Run = Callable[..., list[tuple[int, int]]]


def idle_cpus(cpus: int, load: float | None = None) -> int:
    """Threads that have a CPU to run on: *cpus* less the load, plus the caller's own.

    ``min(cpus, max(1, round(cpus - load) + 1))`` with *load* the one-minute load average
    (:func:`os.getloadavg`; ``None`` reads it, and where it cannot be read all *cpus*
    count as idle).  A second thread only pays when a CPU is free for it: on a machine
    whose CPUs are busy with other work, two threads of a memory-bound evaluation ran
    ~20 % slower than one (48.5 against 61.1 Msamples/s); on an idle one they ran ~1.5x
    faster.

    Examples
    --------
    >>> idle_cpus(2, 0.0), idle_cpus(2, 1.0), idle_cpus(2, 2.0), idle_cpus(2, 4.5)
    (2, 2, 1, 1)
    """
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):  # not on this platform
            return cpus
    return min(cpus, max(1, round(cpus - load) + 1))


def default_threads() -> int:
    """Threads an evaluator uses unless told otherwise.

    The value of the ``BONDGRAPH_FDI_THREADS`` environment variable if set, else the CPUs
    this process may run on, at most 8 (more rarely pays: the evaluation is memory-bound),
    and no more than have a CPU free (:func:`idle_cpus`, read when an evaluator is
    compiled); inputs shorter than :data:`MIN_CHUNKS_PER_THREAD` chunks per thread run
    on one thread whatever the count (:func:`spread`).  So the default is never more
    threads than the machine can run at once, where more was measured slower than one.

    Returns
    -------
    int

    Raises
    ------
    CodegenError
        ``BONDGRAPH_FDI_THREADS`` is set to something other than a positive integer.

    Examples
    --------
    >>> default_threads() >= 1
    True
    """
    env = os.environ.get(THREADS_ENV)
    if env:
        try:
            value = int(env)
        except ValueError:
            value = 0
        if value < 1:
            raise CodegenError(f"{THREADS_ENV}={env!r} is not a positive integer")
        return value
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return idle_cpus(max(1, min(cpus, 8)))


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None or _POOL[1] < workers:
            _POOL = (ThreadPoolExecutor(workers, thread_name_prefix="codegen"), workers)
        return _POOL[0]


def _forget_pool() -> None:
    # A forked child (a process-pool worker) inherits the pool but not its threads, and
    # perhaps the lock held.
    global _POOL, _POOL_LOCK
    _POOL = None
    _POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def spread(span: Span, threads: int, serial_chunk: int, parallel_chunk: int) -> Run:
    """``run(ins, ps, outs, blocks, n, check)``: *span* on chunk-aligned parts of ``0:n``.

    Parameters
    ----------
    span : callable
        ``span(ins, ps, outs, blocks, lo, hi, chunk, check)`` evaluates samples ``lo:hi``
        and returns its flagged ``(lo, hi)`` chunks.
    threads : int
        The most parts to run at once.
    serial_chunk, parallel_chunk : int
        The chunk of a run on one thread, and of the parts of a split run (each at least
        :data:`MIN_CHUNKS_PER_THREAD` chunks long).

    Returns
    -------
    callable
        The flagged chunks of all parts, in sample order.

    Examples
    --------
    >>> def span(ins, ps, outs, blocks, lo, hi, chunk, check):
    ...     return [(lo, hi)]
    >>> spread(span, 2, 4, 4)([], [], [], None, 64, True)
    [(0, 32), (32, 64)]
    """

    def run(
        ins: list[np.ndarray],
        ps: list[float],
        outs: list[np.ndarray],
        blocks: list[np.ndarray] | None,
        n: int,
        check: bool,
    ) -> list[tuple[int, int]]:
        parts = min(threads, n // (MIN_CHUNKS_PER_THREAD * parallel_chunk))
        if parts <= 1:
            return span(ins, ps, outs, blocks, 0, n, min(serial_chunk, n), check)
        step = -(-n // (parts * parallel_chunk)) * parallel_chunk
        pool = _pool(parts)
        futures = [
            pool.submit(span, ins, ps, outs, blocks, lo, min(lo + step, n), parallel_chunk, check)
            for lo in range(0, n, step)
        ]
        return [bad for f in futures for bad in f.result()]

    return run
