"""Sparse-array helpers (numpy only): COO canonicalization for counts and models, CSR rows for
the product construction and the solvers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The positions lo[0] .. hi[0] - 1, lo[1] .. hi[1] - 1, ... concatenated (int64)."""
    length = hi - lo
    offsets = np.cumsum(length) - length
    return np.arange(int(length.sum()), dtype=np.int64) + np.repeat(lo - offsets, length)


def entries_of_rows(row_ptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the entries of CSR rows ``rows`` (concatenated, in order) and row lengths."""
    start, end = row_ptr[rows], row_ptr[rows + 1]
    return ranges(start, end), end - start


def rows_differ(
    old: tuple[np.ndarray, np.ndarray, np.ndarray],
    old_rows: np.ndarray,
    new: tuple[np.ndarray, np.ndarray, np.ndarray],
    new_rows: np.ndarray,
) -> np.ndarray:
    """bool per row pair: CSR row ``old_rows[i]`` of ``old`` = (row_ptr, columns, float values)
    and row ``new_rows[i]`` of ``new`` (rows of equal lengths) differ in a column or in a
    value's bits (an estimate moved at all, -0.0 against 0.0 included)."""
    (old_ptr, old_col, old_val), (new_ptr, new_col, new_val) = old, new
    at, length = entries_of_rows(old_ptr, old_rows)
    new_at, _ = entries_of_rows(new_ptr, new_rows)
    entry = (old_col[at] != new_col[new_at]) | (
        old_val[at].view(np.int64) != new_val[new_at].view(np.int64)
    )
    differs = np.zeros(len(old_rows), dtype=bool)
    differs[np.repeat(np.arange(len(old_rows)), length)[entry]] = True
    return differs


def row_pointer(row: np.ndarray, n_rows: int) -> np.ndarray:
    """CSR row pointer (int64[n_rows + 1]) for COO entries sorted by ``row``.

    Examples
    --------
    >>> import numpy as np
    >>> row_pointer(np.array([0, 0, 2]), 3).tolist()
    [0, 2, 2, 3]
    """
    ptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(np.bincount(row, minlength=n_rows), out=ptr[1:])
    return ptr


def distinct(values: np.ndarray) -> np.ndarray:
    """Sorted distinct values (sort-based: faster than numpy's hashing ``unique`` here)."""
    if values.size < 2:
        return values
    return _without_repeats(np.sort(values))


def _without_repeats(values: np.ndarray) -> np.ndarray:
    """``values`` (sorted, at least two) with each run of equal values kept once."""
    return values[np.concatenate(([True], values[1:] != values[:-1]))]


def union_sorted(pieces: Sequence[np.ndarray]) -> np.ndarray:
    """``distinct`` of the int64 concatenation of ``pieces``, each sorted (any order gives
    the same result, only slower): numpy's stable sort (timsort) merges the sorted runs,
    2-6x cheaper on them than the default sort at a few hundred rows each (the row sets
    of an incremental estimate: mdp/estimate_rows.py, mdp/counts_lineage.py)."""
    values = np.concatenate([np.zeros(0, np.int64), *pieces])
    if values.size < 2:
        return values
    values.sort(kind="stable")
    return _without_repeats(values)


def member(values: np.ndarray, among: np.ndarray) -> np.ndarray:
    """``np.isin(values, among)`` by one sort and a binary search (numpy's isin costs ~0.2 ms
    of set-up on small arrays and, through ``np.unique``, imports numpy.ma once)."""
    if not among.size:
        return np.zeros(values.shape, dtype=bool)
    ref = np.sort(among)
    pos = np.minimum(np.searchsorted(ref, values), ref.size - 1)
    return ref[pos] == values


def _sorted_distinct(row: np.ndarray, succ: np.ndarray) -> bool:
    """Entries already sorted by (row, succ) with no pair twice (what canonical_coo makes)."""
    if row.size < 2:
        return True
    d_row = np.diff(row)
    return bool(((d_row > 0) | ((d_row == 0) & (np.diff(succ.astype(np.int64)) > 0))).all())


def summed_by_key(key: np.ndarray, val: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``key`` sorted (stably) with the values of equal keys summed in their order (the first
    one's value plus the later ones', by ``np.add.reduceat``).

    >>> k, v = summed_by_key(np.array([3, 1, 3]), np.array([1.0, 2.0, 4.0]))
    >>> k.tolist(), v.tolist()
    ([1, 3], [2.0, 5.0])
    """
    if key.size < 2:
        return key, val
    order = np.argsort(key, kind="stable")
    key, val = key[order], val[order]
    starts = np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1])))
    if starts.size != key.size:
        return key[starts], np.add.reduceat(val, starts)
    return key, val


def canonical_coo(
    row: np.ndarray, succ: np.ndarray, value: np.ndarray, n_states: int, dtype: type
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sort COO entries by (row, succ), sum duplicates, drop zeros (sorted input costs O(k)).

    Examples
    --------
    >>> import numpy as np
    >>> r, s, v = canonical_coo(np.array([1, 0, 1]), np.array([0, 1, 0]), np.array([2, 3, 4]),
    ...                         2, np.int64)
    >>> r.tolist(), s.tolist(), v.tolist()
    ([0, 1], [1, 0], [3, 6])
    """
    n = max(n_states, 1)
    val: np.ndarray = np.asarray(value, dtype=dtype)
    row, succ = np.array(row, dtype=np.int64), np.asarray(succ)  # (row: a copy, as before)
    if _sorted_distinct(row, succ):  # files written by save_counts: no key arithmetic
        keep = val != 0
        if not keep.all():
            row, succ, val = row[keep], succ[keep], val[keep]
        return row, succ.astype(np.int32), val
    key = row * n + succ.astype(np.int64)
    if key.size > 1 and not bool((key[1:] > key[:-1]).all()):
        key, val = summed_by_key(key, val)
    keep = val != 0
    if not keep.all():
        key, val = key[keep], val[keep]
    return key // n, (key % n).astype(np.int32), val


def grown(prefix: np.ndarray, n: int, fill: bool | float = 0, dtype: Any = None) -> np.ndarray:
    """``prefix`` (along its first axis) followed by ``fill`` up to ``n`` items, in a new
    array: ``np.empty`` and two writes, not a zeroed array written again (at the incremental
    re-synthesis' sizes the zeroing is a pass of its own over fresh, uncached memory)."""
    prefix = np.asarray(prefix)
    out = np.empty((n, *prefix.shape[1:]), dtype=prefix.dtype if dtype is None else dtype)
    k = prefix.shape[0]
    out[:k] = prefix
    out[k:] = fill
    return out
