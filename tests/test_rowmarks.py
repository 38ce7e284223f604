"""shield/rowmarks.py: row marks give what the Python sets of rows they replaced gave
(OnlineShield's ``_dirty`` and ``_pending``), sorted, on random sequences of operations."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.shield.rowmarks import RowMarks
from ltlshield.solve.native import disabled, online


def _sorted(rows: set[int]) -> list[int]:
    return sorted(rows)


def test_marks_equal_a_set_along_random_operations() -> None:
    rng = np.random.default_rng(5)
    for _ in range(60):
        marks, ref = RowMarks(), set()
        top = int(rng.integers(1, 3000))
        for _ in range(40):
            op = int(rng.integers(6))
            rows = rng.integers(0, top, size=int(rng.integers(0, 50))).astype(np.int64)
            if op == 0:  # record's path: one byte per row, after fit
                marks.fit(top)
                for r in rows.tolist():
                    marks.marks[r] = 1
                ref.update(rows.tolist())
            elif op == 1:
                marks.add(rows)
                ref.update(rows.tolist())
            elif op == 2:
                taken = marks.take()
                assert taken.dtype == np.int64 and taken.tolist() == _sorted(ref)
                ref = set()
            elif op == 3:
                got = marks.with_rows(rows)
                assert got.dtype == np.int64 and got.tolist() == _sorted(ref | set(rows.tolist()))
            elif op == 4:
                other = rng.integers(0, 2 * top, size=10).astype(np.int64)
                got = marks.without(rows, other)
                assert got.tolist() == _sorted(ref - set(rows.tolist()) - set(other.tolist()))
            else:
                marks.clear()
                ref = set()
            assert bool(marks) == bool(ref)
            assert marks.rows().tolist() == _sorted(ref)


def test_marks_grow_in_place_and_start_empty() -> None:
    marks = RowMarks()
    assert not marks and marks.rows().size == 0 and marks.take().size == 0
    assert marks.with_rows(np.zeros(0, np.int64)).size == 0
    same = marks.marks
    marks.fit(10)
    marks.marks[9] = 1
    marks.add(np.array([4000, 3], dtype=np.int64))  # (grows past the fitted length)
    assert marks.marks is same and len(same) >= 4001
    assert marks.rows().tolist() == [3, 9, 4000]
    marks.clear()
    assert not marks and marks.marks is same


def test_marks_kernels_equal_the_numpy_path() -> None:
    """``_online.take_marks`` / ``put_marks`` (RowMarks.take / add with the kernels) give the
    numpy path's marks and rows bit for bit, whatever the marked bytes hold and wherever they
    lie (word edges, the tail past the last whole word)."""
    if online() is None:
        pytest.skip("compiled kernels not built or off")
    rng = np.random.default_rng(11)
    for _ in range(300):
        fast, slow = RowMarks(), RowMarks()
        top = int(rng.integers(1, 200))
        for _ in range(12):
            rows = rng.integers(0, top, size=int(rng.integers(0, 12)))
            rows = rows.astype(np.int32 if rng.random() < 0.3 else np.int64)
            fast.add(rows)
            with disabled():
                slow.add(rows)
            if fast.marks and rng.random() < 0.3:  # (any non-zero byte is a mark)
                at, value = int(rng.integers(len(fast.marks))), int(rng.integers(256))
                fast.marks[at] = slow.marks[at] = value
            assert fast.marks == slow.marks
            if rng.random() < 0.4:
                got = fast.take()
                with disabled():
                    want = slow.take()
                assert got.dtype == want.dtype == np.int64 and got.tolist() == want.tolist()
                assert fast.marks == slow.marks


def test_marks_kernels_refuse_bad_input() -> None:
    """Bad marks or rows are a Python exception, never a crash; nothing marked then."""
    kernel = online()
    if kernel is None:
        pytest.skip("compiled kernels not built or off")
    marks = bytearray(16)
    for bad in (b"read-only", np.zeros(4), np.zeros(4, np.int64), None, 3):
        with pytest.raises(TypeError):
            kernel.take_marks(bad)
    with pytest.raises(ValueError):
        kernel.put_marks(marks, np.array([1, -1]))
    with pytest.raises(IndexError):
        kernel.put_marks(marks, np.array([2, 16]))
    for bad_rows in (np.zeros(2), np.zeros((2, 2), np.int64), [1, 2]):
        with pytest.raises(TypeError):
            kernel.put_marks(marks, bad_rows)
    assert marks == bytearray(16)
    with pytest.raises(TypeError):
        kernel.put_marks(b"read-only", np.array([1]))
