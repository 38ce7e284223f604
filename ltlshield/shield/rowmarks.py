"""A set of MDP row indices kept as marks (bool per row), for the rows an online shield
holds across many skip tests (``OnlineShield._pending``: the rows new to the last synthesis
that built a table).

As a Python set it cost O(rows) hashing per skip (``|=`` of ~250 rows into a set of up to
~3 000 at 300 000 MiniGrid steps) and a sort of the whole set at every re-synthesis and
re-tabled table (``sorted_rows``: 0.13-0.6 ms in-run). Marks cost one fancy-index write per
skip (the rows are an array already: the skip test's) and one ``flatnonzero`` over the rows
marked so far when read (rows below ``_hi`` only). Reading gives the rows sorted, as
``sorted_rows`` did.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RowMarks"]


class RowMarks:
    """Distinct row indices (each >= 0) as marks over a bool array grown on demand."""

    __slots__ = ("_hi", "_marks")

    def __init__(self) -> None:
        self._marks = np.zeros(0, dtype=bool)
        self._hi = 0  # every marked row is below this

    def __bool__(self) -> bool:
        return bool(self._hi) and bool(self._marks[: self._hi].any())

    def add(self, rows: np.ndarray) -> None:
        """Mark ``rows`` (int64, each >= 0; any order, repeats allowed)."""
        if not rows.size:
            return
        top = int(rows.max()) + 1
        if top > self._marks.shape[0]:
            grown = np.zeros(max(top, 2 * self._marks.shape[0], 1024), dtype=bool)
            grown[: self._hi] = self._marks[: self._hi]
            self._marks = grown
        self._marks[rows] = True
        self._hi = max(self._hi, top)

    def rows(self) -> np.ndarray:
        """The marked rows, ascending (int64)."""
        return np.flatnonzero(self._marks[: self._hi]).astype(np.int64, copy=False)

    def with_rows(self, rows: np.ndarray) -> np.ndarray:
        """The marked rows and ``rows`` (int64, each >= 0), ascending, distinct; the marks
        unchanged."""
        if not rows.size:
            return self.rows()
        top = max(self._hi, int(rows.max()) + 1)
        marks = np.zeros(top, dtype=bool)
        marks[: self._hi] = self._marks[: self._hi]
        marks[rows] = True
        return np.flatnonzero(marks).astype(np.int64, copy=False)

    def without(self, *drop: np.ndarray) -> np.ndarray:
        """The marked rows not in any of ``drop`` (int64 arrays, each >= 0), ascending; the
        marks unchanged."""
        marks = self._marks[: self._hi].copy()
        for rows in drop:
            marks[rows[rows < self._hi]] = False
        return np.flatnonzero(marks).astype(np.int64, copy=False)

    def clear(self) -> None:
        """No row marked (the array kept for the next ones)."""
        self._marks[: self._hi] = False
        self._hi = 0
