"""The table of a campaign: one row of plain values per run, and its CSV and Parquet files.

CSV cells are written so that they read back to the same values (None as an empty cell,
floats to round-trip exactly); Parquet needs the optional pyarrow.  The table's
:meth:`~CampaignTable.statistics` are
:func:`~bondgraph.campaign.stats.campaign_statistics` of its rows.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bondgraph.campaign.stats import DETECTION_LEVEL, campaign_statistics
from bondgraph.errors import DataError

__all__ = ["CampaignTable"]


def _parse(cell: str) -> Any:
    """A CSV cell back to None, bool, int, float or str."""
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


def _format(value: Any) -> str:
    """A value as a CSV cell that :func:`_parse` reads back to it."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(float(value))  # a numpy float's repr is "np.float64(0.1)"
    return str(value)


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
            :func:`~bondgraph.campaign.stats.campaign_statistics` of the rows: the
            false-alarm rate of the healthy runs, and per fault family the detection and
            missed-detection rates, delays, minimum detectable magnitude, isolation and
            estimation accuracy, with Clopper-Pearson 95 % intervals on the rates.

        Examples
        --------
        >>> rows = [{"index": i, "family": None, "false_alarm": i == 0, "error": None}
        ...         for i in range(4)]
        >>> CampaignTable(rows).statistics()["healthy"]["false_alarm_rate"]
        0.25
        """
        return campaign_statistics(self.rows, level)


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError(
            "Parquet tables need pyarrow (pip install pyarrow); use a .csv path otherwise"
        ) from exc
    return pa, pq
