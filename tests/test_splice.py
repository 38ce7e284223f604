"""``splice_rows`` (mdp/splice.py) against a row-by-row rebuild: rows replaced with other
lengths or the same, rows appended, through the stretch copies, the gather and the compiled
stretch copies (ltlshield._growth)."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.mdp import splice
from ltlshield.mdp.splice import splice_rows
from ltlshield.solve import native

COMPILED = -1  # max_moved value: the compiled kernels' path (one ``splice`` call)
STRETCHES = -2  # max_moved value: the compiled stretch copies (splice_ptr, copy_outside)


class _Stretches:
    """The growth module without its one-call ``splice`` (the three-kernel path)."""

    def __init__(self, module: object) -> None:
        self.module = module

    def __getattr__(self, name: str) -> object:
        if name == "splice":
            raise AttributeError(name)
        return getattr(self.module, name)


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
@pytest.mark.parametrize("max_moved", [512, 0, COMPILED, STRETCHES])
def test_splice_rows_equals_a_rebuild(
    seed: int, max_moved: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    kernel: object = native.growth() if max_moved < 0 else None
    if max_moved < 0 and kernel is None:
        pytest.skip("compiled kernels not built")
    if max_moved == STRETCHES:
        kernel = _Stretches(kernel)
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


@pytest.mark.parametrize("seed", range(12))
def test_one_call_splice_of_two_columns_is_the_stretch_path(seed: int) -> None:
    """succ (int32) and prob (float64) spliced together by ``splice``: the arrays of the
    three-kernel path and of numpy, dtypes included."""
    kernel = native.growth()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    rng = np.random.default_rng(100 + seed)
    n_old = int(rng.integers(1, 400))
    sizes = rng.integers(0, 5, size=n_old)
    ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    succ = rng.integers(0, 1000, size=int(ptr[-1])).astype(np.int32)
    prob = rng.random(int(ptr[-1]))
    n_rows = n_old + int(rng.integers(0, 60))
    k = int(rng.integers(0, n_rows + 1))
    rows = np.sort(rng.choice(n_rows, size=k, replace=False)).astype(np.int64)
    lengths = rng.integers(0, 6, size=k)
    values = [rng.integers(0, 1000, size=int(lengths.sum())).astype(np.int32),
              rng.random(int(lengths.sum()))]  # fmt: skip
    got = splice_rows(ptr, [succ, prob], rows, lengths, values, n_rows, kernel)
    three = splice_rows(ptr, [succ, prob], rows, lengths, values, n_rows, _Stretches(kernel))
    plain = splice_rows(ptr, [succ, prob], rows, lengths, values, n_rows)
    for other in (three, plain):
        assert np.array_equal(got[0], other[0]) and got[0].dtype == np.int64
        for x, y in zip(got[1], other[1], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y)


def test_one_call_splice_checks_its_input() -> None:
    g = native.growth()
    if g is None:
        pytest.skip("compiled kernels not built")
    ptr = np.array([0, 2, 3, 5], dtype=np.int64)
    col = np.arange(5, dtype=np.int32)
    rows, lengths = np.array([1, 4], dtype=np.int64), np.array([2, 1], dtype=np.int64)
    vals = np.array([7, 8, 9], dtype=np.int32)

    def call(p=ptr, r=rows, n=lengths, out_ptr=None, old=(col,), new=None, v=(vals,)):
        out_ptr = np.empty(6, dtype=np.int64) if out_ptr is None else out_ptr
        new = (np.empty(7, dtype=np.int32),) if new is None else new
        g.splice(p, r, n, out_ptr, old, new, v)
        return out_ptr, new

    out_ptr, (new,) = call()
    assert out_ptr.tolist() == [0, 2, 4, 6, 6, 7] and new.tolist() == [0, 1, 7, 8, 3, 4, 9]
    with pytest.raises(ValueError, match="non-decreasing"):
        call(p=np.array([0, 3, 2, 5], dtype=np.int64))
    with pytest.raises(ValueError, match="non-decreasing"):
        call(p=np.array([1, 2, 3, 5], dtype=np.int64))
    with pytest.raises(ValueError, match="non-decreasing"):
        call(p=np.array([0, 2, 3, 9], dtype=np.int64))  # past the old column
    with pytest.raises(ValueError, match="out of order"):
        call(r=np.array([4, 1], dtype=np.int64))
    with pytest.raises(ValueError, match="out of order"):
        call(r=np.array([1, 5], dtype=np.int64))  # past the new rows
    with pytest.raises(ValueError, match="out of order"):
        call(n=np.array([-1, 4], dtype=np.int64))
    with pytest.raises(ValueError, match="lengths"):
        call(n=np.array([2, 2], dtype=np.int64))  # more than the values hold
    with pytest.raises(ValueError, match="lengths"):
        call(new=(np.empty(6, dtype=np.int32),))
    with pytest.raises(ValueError, match="one length per row"):
        call(n=np.array([2], dtype=np.int64))
    with pytest.raises(ValueError, match="one length per row"):
        call(out_ptr=np.empty(3, dtype=np.int64))
    with pytest.raises(TypeError, match="dtype"):
        call(v=(vals.astype(np.int64),))
    with pytest.raises(TypeError, match="new"):
        frozen = np.empty(7, dtype=np.int32)
        frozen.setflags(write=False)
        call(new=(frozen,))
    with pytest.raises(ValueError, match="columns"):
        call(old=(), new=(), v=())
    with pytest.raises(ValueError, match="columns"):
        call(old=(col, col), v=(vals, vals))
    with pytest.raises(TypeError):
        call(old=[col])
