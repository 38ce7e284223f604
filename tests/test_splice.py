"""``splice_rows`` (mdp/splice.py) against a row-by-row rebuild: rows replaced with other
lengths or the same, rows appended, through the stretch copies, the gather and the compiled
stretch copies (ltlshield._growth)."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.mdp import splice
from ltlshield.mdp.splice import splice_rows
from ltlshield.solve import native

COMPILED = -1  # max_moved value: the compiled kernels' path


def rebuilt(ptr: np.ndarray, col: np.ndarray, rows: np.ndarray, lengths: np.ndarray,
            values: np.ndarray, n_rows: int) -> tuple[list[int], list[int]]:  # fmt: skip
    """The spliced CSR, row by row."""
    old = [col[ptr[r] : ptr[r + 1]].tolist() for r in range(ptr.size - 1)]
    old += [[] for _ in range(n_rows - len(old))]
    at = 0
    for r, n in zip(rows.tolist(), lengths.tolist(), strict=True):
        old[r], at = values[at : at + n].tolist(), at + n
    out_ptr = np.cumsum([0] + [len(x) for x in old]).tolist()
    return out_ptr, [v for x in old for v in x]


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("max_moved", [512, 0, COMPILED])
def test_splice_rows_equals_a_rebuild(
    seed: int, max_moved: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    kernel = native.growth() if max_moved == COMPILED else None
    if max_moved == COMPILED and kernel is None:
        pytest.skip("compiled kernels not built")
    monkeypatch.setattr(splice, "BLOCK_COPY_MAX_ROWS", max(max_moved, 0))  # 0: the gather
    rng = np.random.default_rng(seed)
    n_old = int(rng.integers(0, 30))
    sizes = rng.integers(0, 4, size=n_old)
    ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    col = rng.integers(0, 100, size=int(ptr[-1])).astype(np.int32)
    n_rows = n_old + int(rng.integers(0, 5))
    k = int(rng.integers(0, n_rows + 1))
    rows = np.sort(rng.choice(n_rows, size=k, replace=False)).astype(np.int64)
    same = rng.random(k) < 0.5  # about half the old rows keep their length
    lengths = rng.integers(0, 4, size=k)
    inside = rows < n_old
    lengths[inside & same] = sizes[rows[inside & same]]
    values = rng.integers(100, 200, size=int(lengths.sum())).astype(np.int32)
    got_ptr, (got,) = splice_rows(ptr, [col], rows, lengths, [values], n_rows, kernel)
    want_ptr, want = rebuilt(ptr, col, rows, lengths, values, n_rows)
    assert got_ptr.tolist() == want_ptr and got.tolist() == want and got.dtype == np.int32
