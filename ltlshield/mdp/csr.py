"""CSR helpers (numpy only) shared by the product construction and the solvers."""

from __future__ import annotations

import numpy as np


def entries_of_rows(row_ptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the entries of CSR rows ``rows`` (concatenated, in order) and row lengths."""
    start = row_ptr[rows]
    length = row_ptr[rows + 1] - start
    offsets = np.cumsum(length) - length
    pos = np.arange(int(length.sum()), dtype=np.int64) + np.repeat(start - offsets, length)
    return pos, length


def row_pointer(row: np.ndarray, n_rows: int) -> np.ndarray:
    """CSR row pointer (int64[n_rows + 1]) for COO entries sorted by ``row``."""
    ptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(np.bincount(row, minlength=n_rows), out=ptr[1:])
    return ptr


def distinct(values: np.ndarray) -> np.ndarray:
    """Sorted distinct values (sort-based: faster than numpy's hashing ``unique`` here)."""
    if values.size < 2:
        return values
    values = np.sort(values)
    return values[np.concatenate(([True], values[1:] != values[:-1]))]
