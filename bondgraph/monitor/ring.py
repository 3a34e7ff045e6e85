"""The fixed-size buffer of the last raw samples that the online diagnosis reads.

Examples
--------
>>> ring = SampleRing(3)
>>> ring.put(np.arange(5.0), [10 + np.arange(5.0)])
>>> ring.recent(2).tolist()
[[3.0, 13.0], [4.0, 14.0]]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["SampleRing"]


class SampleRing:
    """The last ``length`` samples (``t`` and the signals as columns), in fixed memory.

    Single samples wait in a short list and move into the array 256 at a time: a numpy
    row write per sample costs more than the monitor's whole per-sample step.

    Examples
    --------
    >>> ring = SampleRing(4)
    >>> for k in range(6):
    ...     ring.put_one((float(k), 2.0 * k))
    >>> ring.recent(10)[:, 1].tolist(), ring.count
    ([4.0, 6.0, 8.0, 10.0], 6)
    >>> ring.put(np.arange(6.0, 13.0), [np.arange(7.0)])   # longer than the ring
    >>> ring.recent(4).tolist()
    [[9.0, 3.0], [10.0, 4.0], [11.0, 5.0], [12.0, 6.0]]
    """

    def __init__(self, length: int) -> None:
        self.length = int(length)
        #: samples put in since the start
        self.count = 0
        self._buf: np.ndarray | None = None
        self._chunk: list[tuple] = []

    def put(self, t: np.ndarray, columns: Sequence[np.ndarray]) -> None:
        """A block of samples: its time stamps and one array per signal."""
        self._flush()
        L = self.length
        self._write(np.column_stack([t[-L:], *(c[-L:] for c in columns)]), len(t))

    def put_one(self, row: tuple) -> None:
        """One sample: ``(t, signal values...)``."""
        self._chunk.append(row)
        if len(self._chunk) >= 256:
            self._flush()

    def recent(self, count: int) -> np.ndarray:
        """The last ``count`` samples (at most the buffer's length), oldest first."""
        self._flush()
        L = self.length
        count = min(count, self.count, L)
        if self._buf is None or count <= 0:
            return np.empty((0, 0))
        end = self.count % L
        return self._buf[np.arange(end - count, end) % L]

    def _flush(self) -> None:
        if self._chunk:
            rows = np.array(self._chunk, dtype=float)
            self._chunk = []
            self._write(rows, rows.shape[0])

    def _write(self, rows: np.ndarray, count: int) -> None:
        L = self.length
        rows = rows[-L:]
        if self._buf is None:
            self._buf = np.empty((L, rows.shape[1]))
        k = rows.shape[0]
        pos = (self.count + count - k) % L  # past the rows of a long block left out
        first = min(k, L - pos)
        self._buf[pos : pos + first] = rows[:first]
        if k > first:
            self._buf[: k - first] = rows[first:]
        self.count += count
