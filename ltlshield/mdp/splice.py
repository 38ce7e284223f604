"""CSR arrays with some rows replaced: the cost of an update is the rows it names plus one
copy of the untouched entries (block copies, no per-entry index arithmetic).

An incremental re-synthesis rewrites the few MDP rows with new counts and the product rows
built from them (shield/resynth.py), and appends the rows of states found since; rebuilding
the whole arrays for it would cost as much as the first build. Only the replaced rows whose
length changes move the entries after them: between two such rows the untouched entries are
one slice copy (``shift_blocks``), however many rows of unchanged length are replaced there
(they are written over afterwards).

>>> import numpy as np
>>> ptr, (col,) = splice_rows(np.array([0, 2, 3, 5]), [np.array([1, 2, 3, 4, 5])],
...                           np.array([1, 3]), np.array([2, 1]), [np.array([7, 8, 9])], 4)
>>> ptr.tolist(), col.tolist()
([0, 2, 4, 6, 7], [1, 2, 7, 8, 4, 5, 9])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ltlshield.mdp.appended import appended, buffer_with_room, growable, used_part
from ltlshield.mdp.csr import entries_of_rows

__all__ = ["few_stretches", "shift_blocks", "splice_rows"]

BLOCK_COPY_MAX_ROWS = 512  # up to this many rows changing length: one slice copy per stretch
# A stretch's Python-level cost (a few µs) is that of a vectorized pass over about this many
# entries: with more stretches than entries / STRETCH_ENTRIES, one gather over all is cheaper.
STRETCH_ENTRIES = 128


def few_stretches(n_stretches: int, n_entries: int) -> bool:
    """Whether stretch-by-stretch copies or compares beat one vectorized pass over all
    ``n_entries`` entries (measured unit costs: ``STRETCH_ENTRIES``)."""
    return n_stretches <= min(BLOCK_COPY_MAX_ROWS, max(16, n_entries // STRETCH_ENTRIES))


def shift_blocks(
    lo_old: np.ndarray, hi_old: np.ndarray, lo_new: np.ndarray, hi_new: np.ndarray, end: int
) -> tuple[list[int], list[int], list[int]]:
    """The stretches of entries that keep their order between two CSR-like layouts whose named
    segments (sorted, disjoint) are [lo_old, hi_old) before and [lo_new, hi_new) after: the
    pieces between the segments whose length changed, as (old starts, old ends, new starts);
    ``end`` is the old layout's last position. Segments of unchanged length lie inside a
    piece (at the same offset in it)."""
    moved = np.flatnonzero((hi_old - lo_old) != (hi_new - lo_new))
    moved = moved[lo_old[moved] < end]  # segments past the old entries (appended) split nothing
    a = [0, *hi_old[moved].tolist()]
    b = [*lo_old[moved].tolist(), end]
    c = [0, *hi_new[moved].tolist()]
    return a, b, c


def splice_rows(
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
    kernel: Any = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The CSR (``row_ptr``, ``columns``) with ``rows`` (sorted, distinct) replaced by rows of
    ``lengths`` entries whose column data are ``values`` (concatenated in row order), and
    grown to ``n_rows`` rows (rows past the old end that ``rows`` does not name are empty).
    ``kernel``: the compiled stretch copies (``solve.native.growth()``, handed in by the
    caller: this layer does not import the solver's), or None (numpy; the same arrays).

    Returns the new int64 row pointer and the new columns (same dtypes as ``columns``);
    read-only views of buffers grown in place when only rows past the old ones are named
    (``_append_rows``)."""
    old_n = int(row_ptr.shape[0]) - 1
    if n_rows < old_n:
        raise ValueError(f"splice_rows: cannot shrink {old_n} rows to {n_rows}")
    rows = np.asarray(rows, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    appends = not rows.size or int(rows[0]) >= old_n  # appended rows only: nothing moves
    if appends and _grows_in_place(row_ptr, columns, values, n_rows - old_n):
        return _append_rows(row_ptr, columns, rows, lengths, values, n_rows)
    if kernel is not None:
        return _splice_compiled(kernel, row_ptr, columns, rows, lengths, values, n_rows)
    inside = int(np.searchsorted(rows, old_n))  # rows[:inside] are old rows
    old_rows = rows[:inside]
    before = row_ptr[old_rows + 1] - row_ptr[old_rows]
    delta = lengths[:inside] - before
    moved = np.flatnonzero(delta)
    if not few_stretches(moved.size + 1, int(row_ptr[-1])):
        return _splice_gather(row_ptr, columns, rows, lengths, values, n_rows)
    ptr = np.empty(n_rows + 1, dtype=np.int64)
    shifts = [0, *np.cumsum(delta[moved]).tolist()]
    cuts = [0, *(old_rows[moved] + 1).tolist(), old_n + 1]  # row-pointer pieces
    for i, shift in enumerate(shifts):
        np.add(row_ptr[cuts[i] : cuts[i + 1]], shift, out=ptr[cuts[i] : cuts[i + 1]])
    size = np.zeros(n_rows - old_n, dtype=np.int64)  # the appended rows
    size[rows[inside:] - old_n] = lengths[inside:]
    np.cumsum(size, out=ptr[old_n + 1 :])
    ptr[old_n + 1 :] += ptr[old_n]
    out = [np.empty(int(ptr[-1]), dtype=c.dtype) for c in columns]
    lo_old, hi_old = row_ptr[old_rows], row_ptr[old_rows + 1]
    lo_new, hi_new = ptr[old_rows], ptr[old_rows + 1]
    a, b, c = shift_blocks(lo_old, hi_old, lo_new, hi_new, int(row_ptr[-1]))
    for lo, hi, at in zip(a, b, c, strict=True):  # the stretches between moved rows
        if lo < hi:
            for new, old in zip(out, columns, strict=True):
                new[at : at + hi - lo] = old[lo:hi]
    _write_rows(ptr, rows, out, values)
    return ptr, out


def _grows_in_place(
    row_ptr: np.ndarray, columns: Sequence[np.ndarray], values: Sequence[np.ndarray], more: int
) -> bool:
    """Whether the row pointer and every column are the used parts of ``mdp.appended``
    buffers with room for ``more`` rows and the new entries (else the splice, which writes
    an exact-size copy, is the cheaper way)."""
    return growable(row_ptr, more) and all(
        growable(c, len(v)) for c, v in zip(columns, values, strict=True)
    )


def _append_rows(
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``splice_rows`` when every replaced row is past the old ones (a growth that rewrote
    no old row): the old arrays followed by the new rows, grown in place when they are the
    whole used part of a buffer ``mdp.appended`` handed out (read-only views; else copied
    once into a buffer with room)."""
    old_n = int(row_ptr.shape[0]) - 1
    size = np.zeros(n_rows - old_n, dtype=np.int64)
    size[rows - old_n] = lengths
    tail = np.cumsum(size)
    tail += int(row_ptr[-1])
    prefix = row_ptr if row_ptr.dtype == np.int64 else row_ptr.astype(np.int64)
    out = [appended(c, np.asarray(v)) for c, v in zip(columns, values, strict=True)]
    return appended(prefix, tail), out


def _splice_compiled(
    kernel: Any,
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``splice_rows`` by ``kernel.splice`` (the row pointer, the stretches between the
    replaced rows and the replaced rows' entries in one call, into ``mdp.appended`` buffers
    with room: read-only views; older builds: ``splice_ptr``, one ``copy_outside`` per column
    and ``_write_rows``)."""
    row_ptr = np.ascontiguousarray(row_ptr, dtype=np.int64)
    one_call = getattr(kernel, "splice", None)
    if one_call is not None and 1 <= len(columns) <= 4:
        total = int(row_ptr[-1]) + int(lengths.sum())
        if rows.size:  # minus the replaced old rows' previous entries
            old_rows = rows[: int(np.searchsorted(rows, int(row_ptr.shape[0]) - 1))]
            total -= int((row_ptr[old_rows + 1] - row_ptr[old_rows]).sum())
        olds = tuple(np.ascontiguousarray(c) for c in columns)
        vals = tuple(
            np.ascontiguousarray(v, dtype=c.dtype) for v, c in zip(values, olds, strict=True)
        )
        # into buffers with room: a later update that only appends rows grows them in place
        bufs = [buffer_with_room(n_rows + 1, np.int64)]
        bufs += [buffer_with_room(total, c.dtype) for c in olds]
        one_call(row_ptr, rows, lengths, bufs[0][: n_rows + 1], olds,
                 tuple(b[:total] for b in bufs[1:]), vals)  # fmt: skip
        return used_part(bufs[0], n_rows + 1), [used_part(b, total) for b in bufs[1:]]
    ptr = np.empty(n_rows + 1, dtype=np.int64)
    kernel.splice_ptr(row_ptr, rows, lengths, ptr)
    old_rows = rows[: int(np.searchsorted(rows, int(row_ptr.shape[0]) - 1))]
    segments = (row_ptr[old_rows], row_ptr[old_rows + 1], ptr[old_rows], ptr[old_rows + 1])
    out = [np.empty(int(ptr[-1]), dtype=c.dtype) for c in columns]
    for new, old in zip(out, columns, strict=True):
        kernel.copy_outside(np.ascontiguousarray(old), new, *segments)
    _write_rows(ptr, rows, out, values)
    return ptr, out


def _splice_gather(
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``splice_rows`` when many rows change length: the untouched entries by one gather."""
    old_n = int(row_ptr.shape[0]) - 1
    size = np.zeros(n_rows, dtype=np.int64)
    size[:old_n] = np.diff(row_ptr)
    size[rows] = lengths
    ptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(size, out=ptr[1:])
    out = [np.empty(int(ptr[-1]), dtype=c.dtype) for c in columns]
    keep = np.ones(old_n, dtype=bool)
    keep[rows[rows < old_n]] = False
    kept = np.flatnonzero(keep)
    src, _ = entries_of_rows(row_ptr, kept)
    dst, _ = entries_of_rows(ptr, kept)
    for new, old in zip(out, columns, strict=True):
        new[dst] = old[src]
    _write_rows(ptr, rows, out, values)
    return ptr, out


def _write_rows(
    ptr: np.ndarray, rows: np.ndarray, out: Sequence[np.ndarray], values: Sequence[np.ndarray]
) -> None:
    """The replaced rows' entries (``values``, one array per column, in row order) into their
    places of the spliced columns ``out`` (row pointer ``ptr``): the last step of every path."""
    if rows.size:
        at, _ = entries_of_rows(ptr, rows)
        for new, val in zip(out, values, strict=True):
            new[at] = val
