"""``mdp.splice.splice_rows`` by the compiled kernels when they are built (solve/native.py:
``online``): the absorbed skip's rewrites of the MDP, the product and the reverse graph.

A skip test on a product of a few thousand states replaces a few hundred rows three times
(MDP, product, reverse graph); numpy's splice costs a few dozen array operations each (its
stretch copies are Python-level slices), the kernels one pass over the row pointer and one
block copy per stretch of untouched rows. Same arrays, bit for bit (tests/test_online_kernels.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ltlshield.mdp import splice as numpy_splice
from ltlshield.solve.native import online

__all__ = ["splice_rows"]


def splice_rows(
    row_ptr: np.ndarray,
    columns: Sequence[np.ndarray],
    rows: np.ndarray,
    lengths: np.ndarray,
    values: Sequence[np.ndarray],
    n_rows: int,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``mdp.splice.splice_rows`` (same arguments, same result): the CSR with ``rows``
    (sorted, distinct) replaced by rows of ``lengths`` entries of ``values``, grown to
    ``n_rows`` rows."""
    kernel = online()
    if kernel is None:
        return numpy_splice.splice_rows(row_ptr, columns, rows, lengths, values, n_rows)
    if n_rows < int(row_ptr.shape[0]) - 1:
        raise ValueError(f"splice_rows: cannot shrink {row_ptr.shape[0] - 1} rows to {n_rows}")
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    lengths = np.ascontiguousarray(lengths, dtype=np.int64)
    ptr = np.empty(n_rows + 1, dtype=np.int64)
    total = kernel.splice_ptr(row_ptr, rows, lengths, ptr)
    out = []
    for old, new in zip(columns, values, strict=True):
        col = np.empty(total, dtype=old.dtype)
        kernel.splice_copy(row_ptr, ptr, rows, old, np.ascontiguousarray(new, dtype=old.dtype), col)
        out.append(col)
    return ptr, out
