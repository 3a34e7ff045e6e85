"""Running a campaign: every spec through a worker, in local processes or on a Dask cluster.

A worker is a picklable top-level callable ``worker(spec) -> dict`` of plain values; it
should build its compiled model once per process (a module-level cache).  A run whose
worker raises is a row of the table with its ``error``, not the end of the campaign.
:class:`Progress` draws a one-line progress bar on stderr.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import partial
from typing import Any, TextIO

from bondgraph.campaign.draws import RunSpec
from bondgraph.campaign.table import CampaignTable

__all__ = ["Progress", "run_campaign"]


class Progress:
    """A one-line progress bar (on stderr by default), redrawn at most every 0.2 s.

    Parameters
    ----------
    total : int
    stream : file, optional
    enabled : bool

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> bar = Progress(2, stream=out)
    >>> bar.update(); bar.update(); bar.close()
    >>> "2/2" in out.getvalue()
    True
    """

    def __init__(self, total: int, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.start = time.perf_counter()
        self._last = -1.0

    def update(self, failed: bool = False) -> None:
        """Count one finished run."""
        self.done += 1
        self.failed += int(failed)
        now = time.perf_counter()
        if self.enabled and (now - self._last >= 0.2 or self.done == self.total):
            self._last = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * round(width * frac) + "." * (width - round(width * frac))
        elapsed = now - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        fail = f", {self.failed} failed" if self.failed else ""
        self.stream.write(
            f"\r[{bar}] {self.done}/{self.total} runs, {rate:.2f} run/s, "
            f"elapsed {elapsed:.0f} s, eta {eta:.0f} s{fail} "
        )
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()


def _execute(worker: Callable[[RunSpec], Mapping[str, Any]], spec: RunSpec) -> dict[str, Any]:
    """One run: the spec's columns, the worker's, its wall time, or the error it raised."""
    t0, c0 = time.perf_counter(), time.process_time()
    row = spec.to_row()
    try:
        row.update(worker(spec))
        row["error"] = None
    except Exception as exc:  # a failed run is a row of the table, not the end of it
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["elapsed"] = time.perf_counter() - t0
    row["cpu_time"] = time.process_time() - c0
    return row


def run_campaign(
    specs: Sequence[RunSpec],
    worker: Callable[[RunSpec], Mapping[str, Any]],
    *,
    workers: int | None = None,
    scheduler=None,
    progress: bool = True,
    stream: TextIO | None = None,
) -> CampaignTable:
    """Run every spec through ``worker`` and collect the table (sorted by spec index).

    Parameters
    ----------
    specs : sequence of RunSpec
    worker : callable
        ``worker(spec) -> dict`` of plain values; a picklable top-level callable (a
        function or an instance of a top-level class) for processes and Dask.  An exception
        it raises becomes the run's ``error`` column.
    workers : int, optional
        Local processes (default ``os.cpu_count()``); 1 runs in this process.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or client: the runs go to that
        cluster instead (needs the ``dask`` extra).
    progress : bool
        Draw a progress bar on ``stream`` (stderr by default).
    stream : file, optional

    Returns
    -------
    CampaignTable
        With columns ``elapsed`` and ``cpu_time`` (the run's wall and CPU time in its
        worker, s; the CPU time of a Dask thread worker counts the whole process) and
        ``error``; the table's ``wall_time`` is the campaign's.

    Examples
    --------
    >>> specs = [RunSpec(i, seed=i) for i in range(3)]
    >>> table = run_campaign(specs, lambda s: {"odd": s.seed % 2 == 1}, workers=1,
    ...                      progress=False)
    >>> table.column("odd"), table.column("error")
    ([False, True, False], [None, None, None])
    """
    specs = list(specs)
    bar = Progress(len(specs), stream=stream, enabled=progress)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    task = partial(_execute, worker)
    if scheduler is not None:
        rows = _run_dask(specs, task, scheduler, bar)
    elif (workers or os.cpu_count() or 1) <= 1 or len(specs) <= 1:
        for spec in specs:
            rows.append(task(spec))
            bar.update(rows[-1]["error"] is not None)
    else:
        n = min(workers or os.cpu_count() or 1, len(specs))
        with ProcessPoolExecutor(max_workers=n) as pool:
            futures = [pool.submit(task, spec) for spec in specs]
            for fut in as_completed(futures):
                rows.append(fut.result())
                bar.update(rows[-1]["error"] is not None)
    bar.close()
    rows.sort(key=lambda r: r["index"])
    return CampaignTable(rows, wall_time=time.perf_counter() - t0)


def _run_dask(specs, task, scheduler, bar) -> list[dict[str, Any]]:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - the extra is in the test set
        raise ImportError(
            "a Dask scheduler needs dask.distributed: pip install 'bondgraph-fdi[dask]'"
        ) from exc
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = client.map(task, specs, pure=False)
        rows = []
        for fut in dask_completed(futures):
            rows.append(fut.result())
            bar.update(rows[-1]["error"] is not None)
        return rows
    finally:
        if own:
            client.close()
