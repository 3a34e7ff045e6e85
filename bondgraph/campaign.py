"""Monte-Carlo campaigns: many simulated runs of one model, their table and statistics.

A campaign is a list of :class:`RunSpec` (what one run draws: its noise seed, the true
parameter values, the injected fault), a worker that turns one spec into one row of plain
values (alarms, first alarm time, isolation, estimate), and the :class:`CampaignTable` of the
rows.  :func:`draw_runs` builds the specs from one seed: every :class:`Uncertain` parameter
of the model drawn uniformly inside its interval or at a random corner of the box, faults
of chosen families with swept magnitudes and onset times drawn in a window.
:func:`run_campaign` runs the specs in parallel over local processes, or on a Dask cluster
given its scheduler address, with a progress bar on stderr.  :meth:`CampaignTable.statistics`
gives the false-alarm rate on the healthy runs, the missed-detection rate and the detection
delays per fault family and magnitude, the minimum detectable magnitude, isolation and
estimation accuracy, with exact (Clopper-Pearson) 95 % intervals on the rates.

The module knows nothing of a particular model: the worker does.  A worker is a picklable
top-level callable ``worker(spec) -> dict``; it should build its compiled model once per
process (a module-level cache) and may use :func:`alarm_summary` for the alarm columns.

Examples
--------
>>> from bondgraph import Uncertain
>>> fam = FaultFamily("bias", "sensor", "i", 0.6)
>>> specs = draw_runs({"Ra": Uncertain(8.13, 0.5), "N": 30.0}, healthy=2, faulty=2,
...                   families=[fam], magnitudes=[0.5, 1.0], onset=(1.0, 2.0), seed=1)
>>> [(s.index, s.fault.relative if s.fault else None) for s in specs]
[(0, None), (1, None), (2, 0.5), (3, 1.0)]
>>> all(7.63 <= s.params["Ra"] <= 8.63 for s in specs)
True
>>> worker = lambda s: {"false_alarm": False, "detected": s.fault is not None}
>>> table = run_campaign(specs, worker, workers=1, progress=False)
>>> table.statistics()["healthy"]["false_alarm_rate"]
0.0
"""

from __future__ import annotations

import csv
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bondgraph.errors import DataError
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from bondgraph.uncertainty import Uncertain

__all__ = [
    "DETECTION_LEVEL",
    "CampaignTable",
    "FaultFamily",
    "FaultSpec",
    "Progress",
    "RunSpec",
    "alarm_summary",
    "clopper_pearson",
    "draw_runs",
    "plot_delay_histograms",
    "plot_detection_probability",
    "plot_estimation_error",
    "run_campaign",
    "save_figures",
]

#: Detection probability that defines the minimum detectable magnitude.
DETECTION_LEVEL = 0.95

_DRAWS = ("uniform", "corner", "mixed", "nominal")


# -- what a run draws -------------------------------------------------------------------


@dataclass(frozen=True)
class FaultFamily:
    """A family of faults: one kind on one target, with its reference magnitude.

    Parameters
    ----------
    name : str
        The family's label in the table and the statistics (``"current-sensor"``).
    kind : {"sensor", "parameter", "actuator"}
        A sensor bias, an additive parameter change, or an input offset.
    target : str
        The sensor, parameter or input name.
    reference : float
        The reference magnitude (the paper's): swept magnitudes are multiples of it.

    Examples
    --------
    >>> FaultFamily("resistance", "parameter", "Ra2", 2.0).fault(1.5, at=6.0)
    ParameterChange(parameter='Ra2', delta=3.0, at=6.0, factor=1.0)
    """

    name: str
    kind: str
    target: str
    reference: float

    def __post_init__(self) -> None:
        if self.kind not in ("sensor", "parameter", "actuator"):
            raise DataError(
                f"fault family {self.name!r}: kind must be sensor, parameter or actuator, "
                f"got {self.kind!r}"
            )
        if not (math.isfinite(self.reference) and self.reference != 0.0):
            raise DataError(f"fault family {self.name!r}: reference magnitude must be non-zero")

    def fault(self, relative: float, at: float) -> Fault:
        """The fault of ``relative`` times the reference magnitude, from time ``at``."""
        return FaultSpec(
            self.name, self.kind, self.target, relative * self.reference, relative, at
        ).to_fault()


@dataclass(frozen=True)
class FaultSpec:
    """The fault one run injects (plain values: it travels to worker processes).

    Attributes
    ----------
    family : str
    kind : str
    target : str
    magnitude : float
        In the target's own unit (A for a current bias, ohm for a resistance change).
    relative : float
        ``magnitude`` over the family's reference magnitude.
    at : float
        Onset time (s).

    Examples
    --------
    >>> FaultSpec("current-sensor", "sensor", "i2", 0.6, 1.0, 6.0).to_fault()
    SensorBias(sensor='i2', bias=0.6, at=6.0)
    """

    family: str
    kind: str
    target: str
    magnitude: float
    relative: float
    at: float

    def to_fault(self) -> Fault:
        """The :class:`~bondgraph.faults.Fault` to pass to the simulator."""
        if self.kind == "sensor":
            return SensorBias(self.target, self.magnitude, at=self.at)
        if self.kind == "parameter":
            return ParameterChange(self.target, delta=self.magnitude, at=self.at)
        return ActuatorFault(self.target, offset=self.magnitude, at=self.at)


@dataclass(frozen=True)
class RunSpec:
    """Everything one run draws: reproducible from these values alone.

    Attributes
    ----------
    index : int
        Position in the campaign (the table is sorted by it).
    seed : int
        Seed of the run's sensor noise.
    params : dict of str to float
        The true plant's parameter values (the drawn ones; others stay nominal).
    draw : str
        How they were drawn: ``"uniform"``, ``"corner"`` or ``"nominal"``.
    fault : FaultSpec or None

    Examples
    --------
    >>> RunSpec(0, 7, {"Ra": 8.0}, "uniform").to_row()
    {'index': 0, 'seed': 7, 'draw': 'uniform', 'family': None, 'fault_kind': None, \
'fault_target': None, 'magnitude': None, 'relative': None, 'onset': None, 'param.Ra': 8.0}
    """

    index: int
    seed: int
    params: dict[str, float] = field(default_factory=dict)
    draw: str = "nominal"
    fault: FaultSpec | None = None

    @property
    def faults(self) -> list[Fault]:
        """The fault list for the simulator (empty for a healthy run)."""
        return [] if self.fault is None else [self.fault.to_fault()]

    def to_row(self) -> dict[str, Any]:
        """The spec's columns of the table."""
        f = self.fault
        row: dict[str, Any] = {
            "index": self.index,
            "seed": self.seed,
            "draw": self.draw,
            "family": f.family if f else None,
            "fault_kind": f.kind if f else None,
            "fault_target": f.target if f else None,
            "magnitude": f.magnitude if f else None,
            "relative": f.relative if f else None,
            "onset": f.at if f else None,
        }
        row.update({f"param.{k}": v for k, v in self.params.items()})
        return row


def _uncertain_parameters(parameters) -> dict[str, Uncertain]:
    if hasattr(parameters, "parameters") and callable(parameters.parameters):
        parameters = parameters.parameters()
    out = {}
    for name, value in parameters.items():
        if isinstance(value, Uncertain) and value.lower != value.upper:
            out[str(name)] = value
    return dict(sorted(out.items()))


def _box(unc: Mapping[str, Uncertain], limits: Mapping[str, tuple[float, float]] | None):
    lo = np.array([u.lower for u in unc.values()])
    hi = np.array([u.upper for u in unc.values()])
    for name, (a, b) in (limits or {}).items():
        if name not in unc:
            raise DataError(f"limits name {name!r}, not an uncertain parameter of the model")
        k = list(unc).index(name)
        if not lo[k] <= float(a) <= float(b) <= hi[k]:
            raise DataError(
                f"limits of {name!r}: [{a}, {b}] must lie inside its interval [{lo[k]}, {hi[k]}]"
            )
        lo[k], hi[k] = float(a), float(b)
    return lo, hi


def _draw_params(rng: np.random.Generator, unc: Mapping[str, Uncertain], box, how: str):
    if how == "nominal" or not unc:
        return {}
    lo, hi = box
    if how == "corner":
        values = np.where(rng.random(len(unc)) < 0.5, lo, hi)
    else:
        values = rng.uniform(lo, hi)
    return {k: float(v) for k, v in zip(unc, values, strict=True)}


def draw_runs(
    parameters,
    *,
    healthy: int,
    faulty: int = 0,
    families: Sequence[FaultFamily] = (),
    magnitudes: Sequence[float] = (1.0,),
    onset: tuple[float, float] = (0.0, 0.0),
    draw: str = "mixed",
    corner_fraction: float = 0.5,
    limits: Mapping[str, tuple[float, float]] | None = None,
    seed: int = 0,
) -> list[RunSpec]:
    """The specs of a campaign, all drawn from ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    parameters : BondGraph or mapping
        The model (its :meth:`~bondgraph.model.BondGraph.parameters`) or a mapping of
        parameter names to values; every :class:`Uncertain` one is drawn.
    healthy : int
        Runs without a fault (first in the list).
    faulty : int
        Runs with one fault each, dealt round-robin over the cells family x magnitude
        (family fastest, magnitudes in the order given), so that every cell gets
        ``faulty // cells`` runs or one more.
    families : sequence of FaultFamily
    magnitudes : sequence of float
        Multiples of each family's reference magnitude.
    onset : (float, float)
        Window of the onset times, drawn uniformly.
    draw : {"mixed", "uniform", "corner", "nominal"}
        Parameter values uniform in ``[lower, upper]``, at a random corner of the box
        (each parameter at its lower or upper bound with probability 1/2), a mix (each run
        a corner with probability ``corner_fraction``), or all nominal.
    corner_fraction : float
    limits : mapping of str to (float, float), optional
        A narrower box for named parameters, inside their uncertainty interval: for a
        bound that reaches a physically impossible value (an inertia of 0, whose plant
        cannot be simulated), the draw's corner is then ``limits`` instead.
    seed : int

    Returns
    -------
    list of RunSpec

    Examples
    --------
    >>> from bondgraph import Uncertain
    >>> specs = draw_runs({"R": Uncertain(1.0, 0.1)}, healthy=3, draw="corner", seed=0)
    >>> sorted({round(s.params["R"], 12) for s in specs}) in ([0.9, 1.1], [0.9], [1.1])
    True
    """
    if draw not in _DRAWS:
        raise DataError(f"draw must be one of {', '.join(_DRAWS)}, got {draw!r}")
    if healthy < 0 or faulty < 0:
        raise DataError(f"run counts must be >= 0, got healthy={healthy}, faulty={faulty}")
    if faulty and not (families and magnitudes):
        raise DataError("faulty runs need at least one fault family and one magnitude")
    lo_t, hi_t = (float(x) for x in onset)
    if hi_t < lo_t:
        raise DataError(f"onset window [{lo_t}, {hi_t}] is empty")
    unc = _uncertain_parameters(parameters)
    box = _box(unc, limits)
    rng = np.random.default_rng(seed)
    cells = [(fam, float(m)) for m in magnitudes for fam in families]
    specs = []
    for index in range(healthy + faulty):
        run_seed = int(rng.integers(0, 2**31 - 1))
        how = draw
        if draw == "mixed":
            how = "corner" if rng.random() < corner_fraction else "uniform"
        params = _draw_params(rng, unc, box, how)
        fault = None
        if index >= healthy:
            fam, rel = cells[(index - healthy) % len(cells)]
            at = float(rng.uniform(lo_t, hi_t))
            fault = FaultSpec(fam.name, fam.kind, fam.target, rel * fam.reference, rel, at)
        specs.append(RunSpec(index, run_seed, params, how if unc else "nominal", fault))
    return specs


# -- what a worker reports ----------------------------------------------------------------


def alarm_summary(evaluation, onset: float | None, skip: Iterable[str] = ()) -> dict[str, Any]:
    """The alarm columns of one run from its :class:`~bondgraph.evaluation.Evaluation`.

    Parameters
    ----------
    evaluation : Evaluation
    onset : float or None
        The fault's onset time (None: a healthy run, every alarm is false).
    skip : iterable of str
        ARR names left out.

    Returns
    -------
    dict
        ``false_alarm`` (an alarm before the onset), ``false_alarm_arrs``, ``detected`` (an
        alarm at or after the onset; None for a healthy run), ``fired`` (the ARRs with an
        alarm after the onset), ``first_alarm_time`` and ``detection_delay`` (None when not
        detected); ARR lists ``;``-joined.

    Examples
    --------
    >>> from bondgraph.evaluation import Evaluation
    >>> t = np.arange(5.0)
    >>> ev = Evaluation(t, {"r": np.array([0, 0, 0, 3, 3.])}, {"r": np.ones(5)},
    ...                 {"r": -np.ones(5)}, {"r": np.ones(5)}, "exact")
    >>> s = alarm_summary(ev, 2.0)
    >>> s["detected"], s["detection_delay"], s["false_alarm"]
    (True, 1.0, False)
    """
    skip = set(skip)
    names = [n for n in evaluation.names if n not in skip]
    before = evaluation.fired(end=onset)
    false = [n for n in names if before[n]]
    row: dict[str, Any] = {"false_alarm": bool(false), "false_alarm_arrs": _join(false)}
    if onset is None:
        row.update(detected=None, fired=None, first_alarm_time=None, detection_delay=None)
        return row
    after = evaluation.fired(start=onset)
    fired = [n for n in names if after[n]]
    times = [evaluation.first_alarm(n, after=onset) for n in fired]
    first = min(times) if times else None
    row.update(
        detected=bool(fired),
        fired=_join(fired),
        first_alarm_time=first,
        detection_delay=None if first is None else first - onset,
    )
    return row


def _join(names: Sequence[str]) -> str | None:
    return ";".join(names) or None


# -- running ------------------------------------------------------------------------------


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


# -- the table ----------------------------------------------------------------------------


def _parse(cell: str):
    if cell == "":
        return None
    if cell in ("True", "False"):
        return cell == "True"
    try:
        return int(cell)
    except ValueError:
        pass
    try:
        return float(cell)
    except ValueError:
        return cell


def _format(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) confidence interval of a rate of k in n.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 200)
    >>> lo, round(hi, 4)
    (0.0, 0.0183)
    """
    from scipy.stats import beta

    if n <= 0:
        return (float("nan"), float("nan"))
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = clopper_pearson(k, n)
    return {"count": k, "runs": n, "rate": (k / n) if n else None, "ci95": [lo, hi] if n else None}


def _quantiles(values: Sequence[float]) -> tuple[float | None, float | None]:
    if not values:
        return (None, None)
    arr = np.asarray(values, dtype=float)
    return (float(np.median(arr)), float(np.percentile(arr, 90)))


def _minimum_detectable(curve: Sequence[tuple[float, float]], level: float):
    """Smallest magnitude with P(detect) >= level, linearly interpolated below it."""
    prev = None
    for m, p in curve:
        if p >= level:
            if prev is None:
                return m, True
            m0, p0 = prev
            return m0 + (level - p0) / (p - p0) * (m - m0), False
        prev = (m, p)
    return None, False


@dataclass
class CampaignTable:
    """The campaign's rows: one dict of plain values per run.

    Parameters
    ----------
    rows : list of dict
    wall_time : float, optional
        The campaign's wall time (s), when known.

    Examples
    --------
    >>> tab = CampaignTable([{"index": 0, "false_alarm": False, "family": None}])
    >>> tab.columns, len(tab)
    (['index', 'false_alarm', 'family'], 1)
    """

    rows: list[dict[str, Any]]
    wall_time: float | None = None

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def columns(self) -> list[str]:
        """Every column, in order of first appearance."""
        cols: dict[str, None] = {}
        for r in self.rows:
            cols.update(dict.fromkeys(r))
        return list(cols)

    def column(self, name: str) -> list[Any]:
        """One column's values (None where a row lacks it)."""
        return [r.get(name) for r in self.rows]

    def without(self, *columns: str) -> CampaignTable:
        """A copy without the given columns (the timings, to compare two tables)."""
        drop = set(columns)
        return CampaignTable(
            [{k: v for k, v in r.items() if k not in drop} for r in self.rows], self.wall_time
        )

    def __repr__(self) -> str:
        return f"CampaignTable({len(self.rows)} runs, {len(self.columns)} columns)"

    # -- files
    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the table as CSV (empty cell: None; floats written to round-trip exactly)."""
        path = Path(path)
        cols = self.columns
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for r in self.rows:
                w.writerow([_format(r.get(c)) for c in cols])
        return path

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> CampaignTable:
        """Read a table written by :meth:`to_csv` (cells back to None, bool, int, float, str).

        Examples
        --------
        >>> import tempfile, os
        >>> tab = CampaignTable([{"index": 0, "x": 0.1, "ok": True, "f": None, "s": "i2"}])
        >>> p = tab.to_csv(os.path.join(tempfile.mkdtemp(), "t.csv"))
        >>> CampaignTable.from_csv(p).rows == tab.rows
        True
        """
        with Path(path).open(newline="") as fh:
            reader = csv.reader(fh)
            try:
                cols = next(reader)
            except StopIteration:
                raise DataError(f"{path}: empty campaign table") from None
            rows = [dict(zip(cols, map(_parse, line), strict=True)) for line in reader]
        return cls(rows)

    def to_parquet(self, path: str | os.PathLike) -> Path:
        """Write the table as Parquet (needs pyarrow)."""
        pa, pq = _pyarrow()
        cols = self.columns
        table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in self.rows])
        pq.write_table(table, str(path))
        return Path(path)

    @classmethod
    def from_parquet(cls, path: str | os.PathLike) -> CampaignTable:
        """Read a Parquet table (needs pyarrow)."""
        _pa, pq = _pyarrow()
        return cls(pq.read_table(str(path)).to_pylist())

    def save(self, path: str | os.PathLike) -> Path:
        """:meth:`to_parquet` for a ``.parquet`` path, :meth:`to_csv` otherwise."""
        if str(path).endswith(".parquet"):
            return self.to_parquet(path)
        return self.to_csv(path)

    # -- statistics
    def statistics(self, level: float = DETECTION_LEVEL) -> dict[str, Any]:
        """The campaign's figures, as plain values (JSON-ready).

        Parameters
        ----------
        level : float
            Detection probability defining the minimum detectable magnitude.

        Returns
        -------
        dict
            ``runs``, ``errors`` (runs whose worker raised; left out of everything else),
            ``healthy``: the false-alarm rate on the healthy runs (``false_alarms``,
            ``false_alarm_rate``, ``ci95``, the ARRs that fired); ``pre_fault``: false
            alarms of the faulty runs before their onset; ``families``: per fault family,
            ``runs``, ``detection_rate`` and ``missed_detection_rate`` with their ``_ci95``,
            ``median_delay``, ``p90_delay``, ``minimum_detectable`` (relative and absolute
            magnitude with detection probability >= ``level``, interpolated linearly
            between swept magnitudes; ``below_sweep`` when the smallest magnitude already
            reaches it; None when none does), ``isolation_accuracy`` (isolated ==
            injected, over the detected runs, an unisolated one counting as wrong),
            ``wrong_isolated`` (runs where another fault was isolated),
            ``truth_consistent_rate`` (the injected fault among the ``candidates``, the
            consistent hypotheses, over the detected runs),
            estimation error relative to the injected magnitude (median and p90 of its
            absolute value), and ``by_magnitude``, the same per relative magnitude.
            Rates come with Clopper-Pearson 95 % intervals.

        Examples
        --------
        >>> rows = [{"index": i, "family": None, "false_alarm": i == 0, "error": None}
        ...         for i in range(3)]
        >>> s = CampaignTable(rows).statistics()["healthy"]
        >>> s["false_alarms"], round(s["false_alarm_rate"], 4), [round(x, 4) for x in s["ci95"]]
        (1, 0.3333, [0.0084, 0.9057])
        """
        ok = [r for r in self.rows if not r.get("error")]
        healthy = [r for r in ok if r.get("family") is None]
        faulty = [r for r in ok if r.get("family") is not None]
        fa = [r for r in healthy if r.get("false_alarm")]
        fired: dict[str, int] = {}
        for r in fa:
            for n in filter(None, str(r.get("false_alarm_arrs") or "").split(";")):
                fired[n] = fired.get(n, 0) + 1
        h = _rate(len(fa), len(healthy))
        out: dict[str, Any] = {
            "runs": len(self.rows),
            "errors": len(self.rows) - len(ok),
            "healthy": {
                "runs": len(healthy),
                "false_alarms": len(fa),
                "false_alarm_rate": h["rate"],
                "ci95": h["ci95"],
                "arrs": fired,
            },
        }
        pre = _rate(sum(bool(r.get("false_alarm")) for r in faulty), len(faulty))
        out["pre_fault"] = {
            "runs": len(faulty),
            "false_alarms": pre["count"],
            "rate": pre["rate"],
            "ci95": pre["ci95"],
        }
        families: dict[str, Any] = {}
        for name in dict.fromkeys(r["family"] for r in faulty):
            rows = [r for r in faulty if r["family"] == name]
            fam = self._group(rows)
            by_mag = []
            for rel in sorted({float(r["relative"]) for r in rows}):
                sub = [r for r in rows if float(r["relative"]) == rel]
                g = self._group(sub)
                g = {"relative": rel, "magnitude": float(sub[0]["magnitude"]), **g}
                by_mag.append(g)
            curve = [(g["relative"], g["detection_rate"]) for g in by_mag]
            mdm, below = _minimum_detectable(curve, level)
            ref = by_mag[0]["magnitude"] / by_mag[0]["relative"] if by_mag else None
            fam["minimum_detectable"] = (
                None
                if mdm is None
                else {
                    "relative": mdm,
                    "magnitude": mdm * ref,
                    "below_sweep": below,
                    "level": level,
                }
            )
            fam["target"] = rows[0].get("fault_target")
            fam["by_magnitude"] = by_mag
            families[name] = fam
        out["families"] = families
        return out

    @staticmethod
    def _group(rows: list[dict[str, Any]]) -> dict[str, Any]:
        n = len(rows)
        det = [r for r in rows if r.get("detected")]
        d = _rate(len(det), n)
        lo, hi = d["ci95"] or (None, None)
        med, p90 = _quantiles(
            [float(r["detection_delay"]) for r in det if r.get("detection_delay") is not None]
        )
        iso = [r for r in det if r.get("isolated") is not None]
        iso_ok = [r for r in iso if r.get("isolated") == r.get("fault_target")]
        i = _rate(len(iso_ok), len(det))  # a detection left unisolated counts as a miss
        wrong = [r for r in iso if r.get("isolated") != r.get("fault_target")]
        among = [
            r for r in det
            if r.get("fault_target") in str(r.get("candidates") or "").split(";")
        ]
        c = _rate(len(among), len(det))
        errs = [abs(float(r["estimate_error"])) for r in det if r.get("estimate_error") is not None]
        e_med, e_p90 = _quantiles(errs)
        return {
            "runs": n,
            "detected": len(det),
            "detection_rate": d["rate"],
            "detection_ci95": d["ci95"],
            "missed_detection_rate": None if d["rate"] is None else 1.0 - d["rate"],
            "missed_ci95": None if lo is None else [1.0 - hi, 1.0 - lo],
            "median_delay": med,
            "p90_delay": p90,
            "isolated_runs": len(iso),
            "isolation_accuracy": i["rate"],
            "isolation_ci95": i["ci95"],
            "wrong_isolated": len(wrong),
            "truth_consistent_rate": c["rate"],
            "truth_consistent_ci95": c["ci95"],
            "estimated_runs": len(errs),
            "estimation_error_median": e_med,
            "estimation_error_p90": e_p90,
        }


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError(
            "Parquet tables need pyarrow (pip install pyarrow); use a .csv path otherwise"
        ) from exc
    return pa, pq


# -- figures ------------------------------------------------------------------------------


def _figure(n: int, width: float = 4.2, height: float = 3.2):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * max(1, n), height), layout="constrained")
    axes = fig.subplots(1, max(1, n), squeeze=False)[0]
    return fig, axes


def plot_detection_probability(stats: Mapping[str, Any], level: float = DETECTION_LEVEL):
    """Detection probability vs relative magnitude, one curve per fault family.

    Each point carries its Clopper-Pearson 95 % interval; the dashed line is ``level`` and
    the markers on it the minimum detectable magnitudes.

    Parameters
    ----------
    stats : dict
        :meth:`CampaignTable.statistics`.
    level : float

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "relative": 1.0, "magnitude": 1.0,
    ...          "detected": True, "detection_delay": 0.1}]
    >>> fig = plot_detection_probability(CampaignTable(rows).statistics())
    >>> fig.axes[0].get_xlabel()
    'magnitude / reference magnitude'
    """
    fig, (ax,) = _figure(1, 5.0, 3.4)
    for name, fam in stats["families"].items():
        g = fam["by_magnitude"]
        x = [e["relative"] for e in g]
        p = np.array([e["detection_rate"] for e in g])
        ci = np.array([e["detection_ci95"] for e in g])
        line = ax.errorbar(
            x,
            p,
            yerr=[p - ci[:, 0], ci[:, 1] - p],
            marker="o",
            capsize=3,
            label=f"{name} ({fam['target']})",
        )
        mdm = fam.get("minimum_detectable")
        if mdm:
            ax.plot([mdm["relative"]], [level], "v", color=line[0].get_color(), ms=8)
    ax.axhline(level, ls="--", color="0.5", lw=1)
    ax.set_xscale("log")
    ax.set_ylim(-0.03, 1.05)
    ax.set_xlabel("magnitude / reference magnitude")
    ax.set_ylabel("detection probability")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def plot_delay_histograms(table: CampaignTable, bins: int = 30):
    """Histograms of the detection delay, one panel per fault family.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "detected": True, "detection_delay": 0.1}]
    >>> len(plot_delay_histograms(CampaignTable(rows)).axes)
    1
    """
    fams = [f for f in dict.fromkeys(table.column("family")) if f is not None]
    fig, axes = _figure(len(fams))
    for ax, name in zip(axes, fams, strict=False):
        d = [
            float(r["detection_delay"])
            for r in table.rows
            if r.get("family") == name
            and r.get("detection_delay") is not None
            and not r.get("error")
        ]
        if d and max(d) > 0:
            edges = (
                np.logspace(
                    np.log10(max(min(x for x in d if x > 0), 1e-4)),
                    np.log10(max(d)) + 1e-9,
                    bins + 1,
                )
                if min(d) > 0
                else bins
            )
            ax.hist(d, bins=edges)
            if min(d) > 0:
                ax.set_xscale("log")
        elif d:
            ax.hist(d, bins=bins)
        ax.set_title(f"{name}: {len(d)} detections", fontsize="medium")
        ax.set_xlabel("detection delay (s)")
        ax.set_ylabel("runs")
    return fig


def plot_estimation_error(table: CampaignTable):
    """Relative estimation error vs relative magnitude, one panel per fault family.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rows = [{"index": 0, "family": "f", "relative": 1.0, "estimate_error": 0.01}]
    >>> len(plot_estimation_error(CampaignTable(rows)).axes)
    1
    """
    fams = [f for f in dict.fromkeys(table.column("family")) if f is not None]
    fig, axes = _figure(len(fams))
    for ax, name in zip(axes, fams, strict=False):
        pts = [
            (float(r["relative"]), float(r["estimate_error"]))
            for r in table.rows
            if r.get("family") == name and r.get("estimate_error") is not None
        ]
        if pts:
            x, y = np.array(pts).T
            jitter = np.exp(np.random.default_rng(0).uniform(-0.04, 0.04, x.size))
            ax.scatter(x * jitter, y, s=8, alpha=0.5)
            ax.set_xscale("log")
        ax.axhline(0.0, color="0.5", lw=1)
        ax.set_title(name, fontsize="medium")
        ax.set_xlabel("magnitude / reference magnitude")
        ax.set_ylabel("(estimate - injected) / injected")
    return fig


def save_figures(
    table: CampaignTable,
    out: str | os.PathLike,
    *,
    dpi: int = 90,
    stats: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Write ``detection_probability.png``, ``delays.png`` and ``estimation_error.png``.

    Returns
    -------
    list of Path
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stats = stats if stats is not None else table.statistics()
    paths = []
    for name, fig in (
        ("detection_probability", plot_detection_probability(stats)),
        ("delays", plot_delay_histograms(table)),
        ("estimation_error", plot_estimation_error(table)),
    ):
        p = out / f"{name}.png"
        fig.savefig(p, dpi=dpi)
        paths.append(p)
    return paths
