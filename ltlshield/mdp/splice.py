"""CSR arrays with some rows replaced: the cost of an update is the rows it names plus one
copy of the untouched entries (block copies, no per-entry index arithmetic).

An incremental re-synthesis rewrites the few MDP rows with new counts and the product rows
built from them (shield/resynth.py); rebuilding the whole arrays for it would cost as much
as the first build.

>>> import numpy as np
>>> ptr, (col,) = splice_rows(np.array([0, 2, 3, 5]), [np.array([1, 2, 3, 4, 5])],
...                           np.array([1, 3]), np.array([2, 1]), [np.array([7, 8, 9])], 4)
>>> ptr.tolist(), col.tolist()
([0, 2, 4, 6, 7], [1, 2, 7, 8, 4, 5, 9])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ltlshield.mdp.csr import entries_of_rows

__all__ = ["splice_rows"]

BLOCK_COPY_MAX_ROWS = 512  # up to this many replaced rows: one slice copy per untouched block


def splice_rows(
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The CSR (``row_ptr``, ``columns``) with ``rows`` (sorted, distinct) replaced by rows of
    ``lengths`` entries whose column data are ``values`` (concatenated in row order), and
    grown to ``n_rows`` rows (rows past the old end that ``rows`` does not name are empty).

    Returns the new int64 row pointer and the new columns (same dtypes as ``columns``)."""
    old_n = int(row_ptr.shape[0]) - 1
    if n_rows < old_n:
        raise ValueError(f"splice_rows: cannot shrink {old_n} rows to {n_rows}")
    rows = np.asarray(rows, dtype=np.int64)
    size = np.zeros(n_rows, dtype=np.int64)
    size[:old_n] = np.diff(row_ptr)
    size[rows] = lengths
    ptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(size, out=ptr[1:])
    out = [np.empty(int(ptr[-1]), dtype=c.dtype) for c in columns]
    old_rows = rows[rows < old_n]
    if old_rows.size <= BLOCK_COPY_MAX_ROWS:
        firsts = np.concatenate(([0], old_rows + 1))
        ends = np.concatenate((old_rows, [old_n]))
        starts = row_ptr[firsts].tolist()
        blocks = zip(starts, row_ptr[ends].tolist(), ptr[firsts].tolist(), strict=True)
        for lo, hi, at in blocks:  # the untouched blocks of rows [first, end)
            if lo < hi:
                for new, old in zip(out, columns, strict=True):
                    new[at : at + hi - lo] = old[lo:hi]
    else:  # many rows: the untouched entries by one gather
        keep = np.ones(old_n, dtype=bool)
        keep[old_rows] = False
        kept = np.flatnonzero(keep)
        src, _ = entries_of_rows(row_ptr, kept)
        dst, _ = entries_of_rows(ptr, kept)
        for new, old in zip(out, columns, strict=True):
            new[dst] = old[src]
    if rows.size:
        at, _ = entries_of_rows(ptr, rows)
        for new, val in zip(out, values, strict=True):
            new[at] = val
    return ptr, out
