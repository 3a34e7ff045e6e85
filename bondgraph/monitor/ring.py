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

    It holds ``length`` samples plus the longest block put so far, so that the samples
    ``length`` before a block's start are still there after it (the diagnosis' window may
    end inside the block).  Single samples wait in a short list and move into the array
    256 at a time: a numpy row write per sample costs more than the monitor's whole
    per-sample step.

    Examples
    --------
    >>> ring = SampleRing(4)
    >>> for k in range(6):
    ...     ring.put_one((float(k), 2.0 * k))
    >>> ring.recent(10)[:, 1].tolist(), ring.count
    ([4.0, 6.0, 8.0, 10.0], 6)
    >>> ring.put(np.arange(6.0, 13.0), [np.arange(7.0)])   # longer than the ring
    >>> ring.slice(5, 8).tolist()     # samples 5..7, from before and inside the block
    [[5.0, 10.0], [6.0, 0.0], [7.0, 1.0]]
    """

    def __init__(self, length: int) -> None:
        self.length = int(length)
        #: samples put in since the start
        self.count = 0
        self._size = self.length + 256
        self._buf: np.ndarray | None = None
        self._chunk: list[tuple] = []

    @property
    def oldest(self) -> int:
        """The index (since the start) of the oldest sample still held."""
        return max(0, self.count + len(self._chunk) - self._size)

    def put(self, t: np.ndarray, columns: Sequence[np.ndarray]) -> None:
        """A block of samples: its time stamps and one array per signal."""
        self._flush()
        if self.length + len(t) > self._size:
            self._grow(self.length + len(t))
        self._write(np.column_stack([t, *columns]))

    def put_one(self, row: tuple) -> None:
        """One sample: ``(t, signal values...)``."""
        self._chunk.append(row)
        if len(self._chunk) >= 256:
            self._flush()

    def slice(self, start: int, stop: int) -> np.ndarray:
        """Samples ``start`` to ``stop - 1`` (indices since the start), oldest first."""
        self._flush()
        start = max(start, self.oldest)
        if self._buf is None or stop <= start:
            return np.empty((0, 0))
        return self._buf[np.arange(start, stop) % self._size]

    def recent(self, count: int) -> np.ndarray:
        """The last ``count`` samples (at most ``length``), oldest first."""
        return self.slice(self.count + len(self._chunk) - min(count, self.length),
                          self.count + len(self._chunk))

    def _flush(self) -> None:
        if self._chunk:
            rows = np.array(self._chunk, dtype=float)
            self._chunk = []
            self._write(rows)

    def _grow(self, size: int) -> None:
        if self._buf is not None:
            keep = self.slice(self.oldest, self.count)
            self._buf = np.empty((size, self._buf.shape[1]))
            self._size = size
            start = self.count - keep.shape[0]
            self._buf[np.arange(start, self.count) % size] = keep
        self._size = size

    def _write(self, rows: np.ndarray) -> None:
        if self._buf is None:
            self._buf = np.empty((self._size, rows.shape[1]))
        k = rows.shape[0]
        self._buf[np.arange(self.count, self.count + k) % self._size] = rows
        self.count += k
