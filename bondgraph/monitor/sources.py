"""Robot logs as monitor input: CSV, Parquet and ROS 2 bags, streamed block by block.

:func:`read_blocks` yields ``(first sample index, {"t": ..., signal: ...})`` blocks from a
file without loading it whole; :func:`stream` feeds them to a
:class:`~bondgraph.monitor.Monitor`, checking every block first (a NaN, a time stamp that
is not the previous one plus the sample time) and either raising a
:class:`~bondgraph.errors.DataError` naming the signal and the sample of the file, or, with
``gaps="skip"``, reporting a :class:`Gap` and restarting the monitor after it (the filters
start again with their start-up bound).

Formats
-------
CSV (``.csv``)
    A header row; a column ``t`` (seconds) and one column per signal, named as the signal
    or mapped by ``mapping`` (``{"i": "current_A"}``; ``"t"`` may be mapped too).  Without
    a time column, ``rate`` numbers the samples ``t = k / rate``.
Parquet (``.parquet``, ``.pq``; the ``[parquet]`` extra, pyarrow)
    The same columns, read by record batches.
ROS 2 bag (a bag directory, ``.db3`` or ``.mcap``; the ``[ros]`` extra, rosbags)
    sqlite3 or MCAP storage.  Each signal maps to ``/topic.field`` (``.data`` by default;
    indices as in ``/joint_states.velocity[0]``).  A sample is the set of messages logged
    at one time stamp, ``t`` the log time in seconds from the first message.

Examples
--------
>>> import io, tempfile, os
>>> path = os.path.join(tempfile.mkdtemp(), "log.csv")
>>> _ = open(path, "w").write("t,U\\n0.0,1.0\\n0.5,2.0\\n")
>>> [(k, b["U"].tolist()) for k, b in read_blocks(path, ["U"])]
[(0, [1.0, 2.0])]
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bondgraph.errors import DataError
from bondgraph.monitor.core import Monitor, MonitorBlock
from codegen.filters import UNIFORM_RTOL

__all__ = ["BLOCK", "Feeder", "Gap", "bag_field", "read_blocks", "sample_time", "stream"]

#: Samples per block read from a file.
BLOCK = 1000


@dataclass(frozen=True)
class Gap:
    """Samples left out (``gaps="skip"``): the monitor restarts at ``sample``.

    Examples
    --------
    >>> Gap(1.5, 1500, "i", "not finite").to_json()["event"]
    'gap'
    """

    t: float
    sample: int
    signal: str
    reason: str

    @property
    def kind(self) -> str:
        return "gap"

    def to_json(self) -> dict[str, Any]:
        """A JSON object: ``event``, ``t``, ``sample``, ``signal``, ``reason``."""
        t = float(self.t) if math.isfinite(self.t) else None
        return {"event": "gap", "t": t, "sample": self.sample, "signal": self.signal,
                "reason": self.reason}


# ------------------------------------------------------------------------- readers
def read_blocks(
    path: str | Path,
    signals: Sequence[str],
    *,
    mapping: Mapping[str, str] | None = None,
    rate: float | None = None,
    block: int = BLOCK,
) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """The file's samples of ``signals`` (and ``t``) in blocks of ``block`` samples.

    Raises
    ------
    DataError
        An unknown format, a missing column or topic (naming the signal), a cell that is
        not a number (naming the column and the sample), no time column and no ``rate``.
    """
    path = Path(path)
    mapping = dict(mapping or {})
    unknown = sorted(set(mapping) - set(signals) - {"t"})
    if unknown:
        raise DataError(f"--map names {unknown[0]!r}, not a signal of the model "
                        f"({', '.join(signals)})")
    if not path.exists():
        raise DataError(f"no such input file {str(path)!r}")
    suffix = path.suffix.lower()
    if path.is_dir() or suffix in (".db3", ".mcap"):
        return _bag_blocks(path, signals, mapping, block)
    if suffix == ".csv":
        return _table_blocks(_csv_batches(path, block), path, signals, mapping, rate)
    if suffix in (".parquet", ".pq"):
        return _table_blocks(_parquet_batches(path, block), path, signals, mapping, rate)
    raise DataError(
        f"{str(path)!r}: unknown input format {suffix or '(none)'!r}: use .csv, .parquet, "
        "or a ROS 2 bag (its directory, .db3 or .mcap)"
    )


def _csv_batches(path: Path, block: int) -> Iterator[tuple[list[str], dict[str, list[str]]]]:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise DataError(f"{str(path)!r} is empty: no header row")
        header = [h.strip() for h in header]
        rows: list[list[str]] = []
        for row in reader:
            if not row:
                continue
            rows.append(row)
            if len(rows) == block:
                yield header, _columns(header, rows)
                rows = []
        if rows:
            yield header, _columns(header, rows)


def _columns(header: list[str], rows: list[list[str]]) -> dict[str, list[str]]:
    return {h: [r[j] if j < len(r) else "" for r in rows] for j, h in enumerate(header)}


def _parquet_batches(path: Path, block: int):
    try:
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - the extra
        raise DataError(
            "reading Parquet needs pyarrow: pip install 'bondgraph-fdi[parquet]'"
        ) from exc
    f = pq.ParquetFile(path)
    header = list(f.schema_arrow.names)
    for batch in f.iter_batches(batch_size=block):
        yield header, {h: batch.column(h).to_numpy(zero_copy_only=False) for h in header}


def _table_blocks(batches, path: Path, signals, mapping, rate):
    k = 0
    for header, cols in batches:
        tcol = mapping.get("t", "t")
        if k == 0:
            for s in signals:
                if mapping.get(s, s) not in header:
                    raise DataError(
                        f"{str(path)!r}: signal {s!r} has no column {mapping.get(s, s)!r} "
                        f"(columns: {', '.join(header)}); map it with --map {s}=COLUMN"
                    )
            if tcol not in header and rate is None:
                raise DataError(
                    f"{str(path)!r}: no time column {tcol!r}: give the sampling rate (--rate)"
                )
        n = len(next(iter(cols.values()))) if cols else 0
        out = {}
        for s in ["t", *signals]:
            col = mapping.get(s, s)
            if s == "t" and col not in cols:
                out["t"] = (k + np.arange(n)) / float(rate)
                continue
            out[s] = _numbers(cols[col], col, k, path)
        yield k, out
        k += n


def _numbers(values, column: str, k0: int, path: Path) -> np.ndarray:
    if isinstance(values, np.ndarray) and values.dtype.kind in "fiu":
        return values.astype(float)
    out = np.empty(len(values))
    for j, v in enumerate(values):
        try:
            out[j] = float(v) if v is not None and v != "" else math.nan
        except (TypeError, ValueError):
            raise DataError(
                f"{str(path)!r}: column {column!r} holds {v!r} at sample {k0 + j}, not a number"
            ) from None
    return out


_FIELD = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def bag_field(spec: str) -> tuple[str, list[str | int]]:
    """``/topic.field[0].sub`` as the topic and the path into its message.

    Examples
    --------
    >>> bag_field("/joint_states.velocity[1]")
    ('/joint_states', ['velocity', 1])
    >>> bag_field("/motor/current")
    ('/motor/current', ['data'])
    """
    topic, _, field = spec.partition(".")
    if not topic.startswith("/"):
        raise DataError(f"{spec!r} is not /topic.field (a ROS 2 topic starts with '/')")
    path: list[str | int] = []
    for part in (field or "data").split("."):
        m = _FIELD.fullmatch(part)
        if m is None:
            raise DataError(f"{spec!r}: {part!r} is not a message field (name or name[i])")
        path.append(m.group(1))
        if m.group(2) is not None:
            path.append(int(m.group(2)))
    return topic, path


def _get(msg: Any, path: list[str | int], spec: str) -> float:
    x = msg
    for p in path:
        try:
            x = x[p] if isinstance(p, int) else getattr(x, p)
        except (AttributeError, IndexError, TypeError):
            raise DataError(f"{spec!r}: the message has no field {p!r}") from None
    try:
        return float(x)
    except (TypeError, ValueError):
        raise DataError(f"{spec!r} is not a number in the message") from None


def _bag_blocks(path: Path, signals, mapping, block: int):
    try:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - the extra
        raise DataError("reading ROS 2 bags needs rosbags: pip install 'bondgraph-fdi[ros]'") \
            from exc
    bag = path if path.is_dir() else path.parent
    specs = {}
    for s in signals:
        if s not in mapping:
            raise DataError(
                f"ROS 2 bag: signal {s!r} has no topic: map it with --map {s}=/topic.field"
            )
        specs[s] = (mapping[s], *bag_field(mapping[s]))
    typestore = get_typestore(Stores.LATEST)
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
        for s, (_, topic, _) in specs.items():
            if topic not in topics:
                raise DataError(
                    f"ROS 2 bag {str(bag)!r}: signal {s!r}: no topic {topic!r} "
                    f"(topics: {', '.join(sorted(topics))})"
                )
        wanted = {topic for _, topic, _ in specs.values()}
        conns = [c for c in reader.connections if c.topic in wanted]
        by_topic = {}
        for s, (spec, topic, fpath) in specs.items():
            by_topic.setdefault(topic, []).append((s, fpath, spec))
        stamp0 = None
        k = 0
        times: list[float] = []
        cols: dict[str, list[float]] = {s: [] for s in signals}
        current: int | None = None
        values: dict[str, float] = {}

        def close() -> None:
            times.append((current - stamp0) * 1e-9)
            for s in signals:
                cols[s].append(values.get(s, math.nan))

        for conn, stamp, raw in reader.messages(connections=conns):
            if stamp0 is None:
                stamp0 = stamp
            if current is not None and stamp != current:
                close()
                values = {}
                if len(times) == block:
                    yield k, {"t": np.array(times), **{s: np.array(v) for s, v in cols.items()}}
                    k += len(times)
                    times.clear()
                    for v in cols.values():
                        v.clear()
            current = stamp
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            for s, fpath, spec in by_topic[conn.topic]:
                values[s] = _get(msg, fpath, spec)
        if current is not None:
            close()
        if times:
            yield k, {"t": np.array(times), **{s: np.array(v) for s, v in cols.items()}}


def sample_time(t: np.ndarray, rate: float | None) -> float:
    """The sample time: ``1 / rate``, else the first interval of the time stamps.

    Examples
    --------
    >>> sample_time(np.array([0.0, 0.002, 0.004]), None), sample_time(np.zeros(1), 500.0)
    (0.002, 0.002)
    """
    if rate is not None:
        if not (math.isfinite(rate) and rate > 0):
            raise DataError(f"--rate must be positive, got {rate}")
        return 1.0 / rate
    if t.shape[0] < 2 or not t[1] > t[0]:
        raise DataError("cannot tell the sample time from the first two time stamps: "
                        "give the sampling rate (--rate)")
    return float(t[1] - t[0])


# ------------------------------------------------------------------------- streaming
def _first_bad(t: np.ndarray, block: Mapping[str, np.ndarray], signals, last: float | None,
               dt: float) -> tuple[int, str, str] | None:
    """The first sample of the block that cannot be fed: (index, signal, reason)."""
    worst = None
    for s in ["t", *signals]:
        bad = ~np.isfinite(block[s])
        if bad.any():
            j = int(np.argmax(bad))
            if worst is None or j < worst[0]:
                worst = (j, s, f"not finite ({block[s][j]})")
    prev = np.concatenate([[last], t]) if last is not None else t
    off = 1 if last is not None else 0
    if prev.shape[0] > 1:
        d = np.diff(prev)
        wrong = ~(np.abs(d - dt) <= UNIFORM_RTOL * dt)
        if wrong.any():
            j = int(np.argmax(wrong)) + 1 - off
            if worst is None or j < worst[0]:
                what = "decreasing" if d[j - 1 + off] <= 0 else "not uniform"
                worst = (j, "t", f"time stamps {what}: t = {float(prev[j + off])!r} after "
                         f"{float(prev[j + off - 1])!r}, the sample time is {dt!r}")
    return worst


class Feeder:
    """The engine of :func:`stream`: checks blocks and feeds them, restarting after a gap.

    ``feed(k0, block)`` takes a block whose first sample is sample ``k0`` of the source,
    ``gap(g)`` reports a gap the source itself saw (a lost connection) and restarts the
    monitor, ``close()`` releases the held sample at the end.  Live sources
    (:mod:`bondgraph.monitor.opcua`) keep one across their blocks.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> mon = Monitor(dc_motor_joint().arrs(), dt=1.0, diagnose=False)
    >>> f = Feeder(mon, gaps="skip")
    >>> f.feed(0, {"t": np.arange(3.0), "U": np.ones(3), "i": np.zeros(3),
    ...            "omega": np.zeros(3)})
    >>> f.close(); f.fed
    3
    """

    def __init__(
        self,
        monitor: Monitor,
        *,
        gaps: str = "error",
        on_block: Callable[[MonitorBlock], None] | None = None,
        on_event: Callable[[Any], None] | None = None,
    ) -> None:
        if gaps not in ("error", "skip"):
            raise DataError(f"gaps must be 'error' or 'skip', got {gaps!r}")
        self.monitor = monitor
        self.gaps = gaps
        self.on_block = on_block
        self.on_event = on_event
        #: the number of samples fed
        self.fed = 0
        self._last: float | None = None

    def _emit(self, out: MonitorBlock) -> None:
        if self.on_block is not None and len(out):
            self.on_block(out)
        if self.on_event is not None:
            for e in out.events:
                self.on_event(e)

    def feed(self, k0: int, block: Mapping[str, np.ndarray]) -> None:
        """Check and feed one block (``t`` and every signal of the monitor as arrays)."""
        monitor = self.monitor
        signals = monitor.signals
        t = block["t"]
        i = 0
        while i < t.shape[0]:
            part = {s: block[s][i:] for s in ("t", *signals)}
            bad = _first_bad(part["t"], part, signals, self._last, monitor.dt)
            stop = part["t"].shape[0] if bad is None else bad[0]
            if stop:
                self._emit(monitor.update({s: v[:stop] for s, v in part.items()}))
                self.fed += stop
                self._last = float(part["t"][stop - 1])
            if bad is None:
                break
            j, signal, reason = bad
            k = k0 + i + j
            if self.gaps == "error":
                what = "time stamps 't'" if signal == "t" else f"signal {signal!r}"
                raise DataError(f"{monitor.arrs.model}: {what}: {reason} at sample {k}")
            self.gap(Gap(float(part["t"][j]), k, signal, reason))
            nan = not reason.startswith("time stamps")
            i += j + (1 if nan else 0)

    def gap(self, gap: Gap) -> None:
        """Report ``gap`` and restart the monitor: the next sample starts the filters."""
        self._emit(self.monitor.flush())
        if self.on_event is not None:
            self.on_event(gap)
        self.monitor.reset()
        self._last = None

    def close(self) -> None:
        """The end of the record: release the held sample, if any."""
        self._emit(self.monitor.flush())


def stream(
    monitor: Monitor,
    blocks: Iterator[tuple[int, dict[str, np.ndarray]]],
    *,
    gaps: str = "error",
    on_block: Callable[[MonitorBlock], None] | None = None,
    on_event: Callable[[Any], None] | None = None,
) -> int:
    """Feed ``blocks`` to ``monitor``; returns the number of samples fed.

    Each block is checked before it is fed: a NaN or inf in a signal or a time stamp, or a
    time stamp that is not the previous one plus ``monitor.dt`` (uniform within
    :data:`codegen.filters.UNIFORM_RTOL`), is a :class:`DataError` naming the signal and
    the sample of the file (``gaps="error"``, the default); with ``gaps="skip"`` a
    :class:`Gap` is reported, a sample with a NaN is left out, and the monitor restarts
    (:meth:`Monitor.reset`) at the next sample it can take.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> mon = Monitor(dc_motor_joint().arrs(), dt=1.0, diagnose=False)
    >>> blocks = iter([(0, {"t": np.arange(4.0), "U": np.zeros(4), "i": np.zeros(4),
    ...                     "omega": np.array([0.0, np.nan, 0.0, 0.0])})])
    >>> stream(mon, blocks, gaps="skip", on_event=lambda e: print(e.to_json()["reason"]))
    not finite (nan)
    3
    """
    feeder = Feeder(monitor, gaps=gaps, on_block=on_block, on_event=on_event)
    for k0, block in blocks:
        feeder.feed(k0, block)
    feeder.close()
    return feeder.fed
