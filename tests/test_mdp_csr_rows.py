"""mdp.csr.rows_differ (the row comparison the counts check and the absorbed skip share)
against a plain-Python comparison, -0.0 against 0.0 included."""

from __future__ import annotations

import numpy as np

from ltlshield.mdp.csr import rows_differ


def _rows(ptr: np.ndarray, col: np.ndarray, val: np.ndarray, r: int) -> list[tuple[int, bytes]]:
    return [
        (int(c), v.tobytes())
        for c, v in zip(col[ptr[r] : ptr[r + 1]], val[ptr[r] : ptr[r + 1]], strict=True)
    ]


def test_rows_differ_matches_a_plain_comparison() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        lengths = rng.integers(0, 4, size=12)
        ptr = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        col = rng.integers(0, 5, size=int(ptr[-1])).astype(np.int32)
        val = rng.choice([0.25, 0.5, 0.0], size=int(ptr[-1]))
        new_col, new_val = col.copy(), val.copy()
        touched = rng.random(col.size) < 0.15
        new_col[touched] = rng.integers(0, 5, size=int(touched.sum()))
        flips = rng.random(col.size) < 0.1
        new_val[flips] = np.where(new_val[flips] == 0.0, -0.0, new_val[flips] / 2)
        rows = np.flatnonzero(rng.random(12) < 0.7)
        got = rows_differ((ptr, col, val), rows, (ptr, new_col, new_val), rows)
        want = [_rows(ptr, col, val, r) != _rows(ptr, new_col, new_val, r) for r in rows]
        assert got.tolist() == want


def test_rows_differ_of_no_rows() -> None:
    ptr = np.array([0, 1], dtype=np.int64)
    col, val = np.array([0], dtype=np.int32), np.array([1.0])
    none = np.array([], dtype=np.int64)
    assert rows_differ((ptr, col, val), none, (ptr, col, val), none).shape == (0,)
