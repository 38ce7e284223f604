"""Sets of MDP row indices kept as marks (one byte per row), for the rows an online shield
gathers between two syntheses: ``OnlineShield._dirty`` (rows recorded since the last
synthesis or skip test; ``record`` marks one per step) and ``_pending`` (rows new to the
last synthesis that built a table, as of the skip tests since).

As Python sets they cost what touching ~250 int objects costs, cold after the environment's
steps, several times per skip test (the set taken and sorted, ``|=`` into a set of up to
~3 000, and freed) and a sort of the whole pending set at every re-synthesis and re-tabled
table (``sorted_rows``: 0.13-0.6 ms in-run at 300 000 MiniGrid steps). Marks are a
``bytearray`` (``record``'s ``marks[r] = 1`` costs what ``set.add`` does) read by one
``flatnonzero`` over the rows (a sequential pass over ~23 KB there), sorted as
``sorted_rows`` gave them. numpy views of the bytes are made per call and never kept, so
the array can grow in place (``fit``). With the compiled kernels (solve/native.py:
``online``) ``take`` and ``add`` are one call each (``_online.take_marks``: the bytes read
eight at a time, the rows written to a new bytearray; ``put_marks``), the same rows: the
numpy calls' frombuffer, nonzero, cast and fancy writes cost ~23 and ~10 µs per skip test
in-run at 300 000 MiniGrid steps (6 and 1.7 µs hot).
"""

from __future__ import annotations

import numpy as np

from ltlshield.solve.native import online

__all__ = ["RowMarks"]


class RowMarks:
    """Distinct row indices (each >= 0) as marks over a ``bytearray`` grown on demand.
    ``marks`` is the array itself: ``marks[r] = 1`` marks row r (below ``len(marks)``:
    ``fit``)."""

    __slots__ = ("marks",)

    def __init__(self) -> None:
        self.marks = bytearray()

    def __bool__(self) -> bool:
        return self.marks.find(1) >= 0

    def fit(self, n_rows: int) -> None:
        """Room for rows below ``n_rows`` (grown in place, unmarked)."""
        more = n_rows - len(self.marks)
        if more > 0:
            self.marks.extend(bytes(more))

    def add(self, rows: np.ndarray) -> None:
        """Mark ``rows`` (int64, each >= 0; any order, repeats allowed)."""
        if not rows.size:
            return
        kernel = online()
        try:  # (no max() first: the rows are below len(marks) but after growth)
            if kernel is not None:
                kernel.put_marks(self.marks, rows)
            else:
                np.frombuffer(self.marks, dtype=bool)[rows] = True
        except IndexError:
            self.fit(int(rows.max()) + 1)
            np.frombuffer(self.marks, dtype=bool)[rows] = True

    def rows(self) -> np.ndarray:
        """The marked rows, ascending (int64)."""
        at = np.frombuffer(self.marks, dtype=bool).nonzero()[0]  # (flatnonzero's ravel: ~4 us)
        return at.astype(np.int64, copy=False)

    def take(self) -> np.ndarray:
        """``rows()``, then none marked."""
        kernel = online()
        if kernel is not None:
            return np.frombuffer(kernel.take_marks(self.marks), dtype=np.int64)
        view = np.frombuffer(self.marks, dtype=bool)
        at = view.nonzero()[0].astype(np.int64, copy=False)
        if at.size:
            view[at] = False
        return at

    def with_rows(self, rows: np.ndarray) -> np.ndarray:
        """The marked rows and ``rows`` (int64, each >= 0), ascending, distinct; the marks
        unchanged."""
        if not rows.size:
            return self.rows()
        marks = np.zeros(max(len(self.marks), int(rows.max()) + 1), dtype=bool)
        marks[: len(self.marks)] = np.frombuffer(self.marks, dtype=bool)
        marks[rows] = True
        return np.flatnonzero(marks).astype(np.int64, copy=False)

    def without(self, *drop: np.ndarray) -> np.ndarray:
        """The marked rows not in any of ``drop`` (int64 arrays, each >= 0), ascending; the
        marks unchanged."""
        marks = np.frombuffer(self.marks, dtype=bool).copy()
        for rows in drop:
            marks[rows[rows < marks.shape[0]]] = False
        return np.flatnonzero(marks).astype(np.int64, copy=False)

    def clear(self) -> None:
        """No row marked (the array kept for the next ones)."""
        np.frombuffer(self.marks, dtype=bool)[:] = False
