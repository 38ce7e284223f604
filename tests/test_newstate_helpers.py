"""Small helpers of the new-state re-synthesis (docs/shield.md, "New-state re-synthesis,
eighth session"): shortcuts that answer without a compare only what a compare would."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.mdp import space


def test_noted_extensions_answer_without_a_compare_and_others_still_compare() -> None:
    old = ("a", "b")
    new = ("a", "b", "c")
    other = ("x", "y", "z")
    space._EXTENDS.clear()
    assert not space.states_extend(other, old)
    space.note_extends(new, old)
    assert space._EXTENDS[0] == (new, old, True)
    assert space.states_extend(new, old)
    assert not space.states_extend(other, old)  # not noted: compared
    space.note_extends(["a", "b", "c"], ["a"])  # not tuples: nothing kept
    assert all(isinstance(a, tuple) for a, _, _ in space._EXTENDS)
    assert len(space._EXTENDS) <= 2


@pytest.mark.parametrize("seed", range(8))
def test_reverse_extended_into_new_states_only_is_appended(seed: int) -> None:
    """``extend_reverse`` with every added transition into a state past the old ones (a new
    layout) appends the new states' predecessor lists: the same arrays as a rebuild, old
    arrays untouched, and a second extension of the result grows the same buffer."""
    from ltlshield.mdp.appended import appended
    from ltlshield.solve.region_update import extend_reverse

    rng = np.random.default_rng(seed)
    n_old, n_rows = int(rng.integers(1, 20)), int(rng.integers(1, 200))
    lists = [sorted(rng.choice(n_rows, size=int(rng.integers(0, 5)), replace=False).tolist())
             for _ in range(n_old)]  # fmt: skip
    ptr = np.cumsum([0, *map(len, lists)]).astype(np.int64)
    rows = np.array([r for lst in lists for r in lst], dtype=np.int32)
    reverse = (appended(ptr, ptr[:0]), appended(rows, rows[:0]))  # (growable, as synthesis')
    for _ in range(3):
        n = len(lists)
        grow = int(rng.integers(0, 6))
        k = int(rng.integers(0, 12)) if grow else 0
        targets = (
            rng.integers(n, n + grow, size=k).astype(np.int64) if grow else np.zeros(0, np.int64)
        )
        new_rows = rng.choice(10 * n_rows, size=k, replace=False).astype(np.int64)
        before = (reverse[0].copy(), reverse[1].copy())
        got = extend_reverse(reverse, n + grow, (targets, new_rows))
        assert np.array_equal(reverse[0], before[0]) and np.array_equal(reverse[1], before[1])
        lists += [sorted(new_rows[targets == t].tolist()) for t in range(n, n + grow)]
        want_ptr = np.cumsum([0, *map(len, lists)])
        want_rows = [r for lst in lists for r in lst]
        assert got[0].tolist() == want_ptr.tolist() and got[1].tolist() == want_rows
        assert got[1].dtype == rows.dtype and got[0].dtype == np.int64
        assert grow == 0 or np.shares_memory(got[0], reverse[0])  # grown in place
        reverse = got


def test_appended_grows_only_the_used_part_of_its_own_buffers() -> None:
    """``mdp.appended`` writes in place only past the whole used part of a buffer it made,
    whatever view of it is handed back: a reversed or shifted view of the same length, or
    another array, is copied."""
    from ltlshield.mdp.appended import appended

    a = appended(np.arange(4, dtype=np.int64), np.array([4, 5]))
    b = appended(a[:], np.array([6]))  # a slice of the last view: the same used part
    assert np.shares_memory(a, b) and b.tolist() == list(range(7))
    for other in (b[::-1], b.base[1:8], b.copy()):
        c = appended(other, np.array([9]))
        assert not np.shares_memory(c, b) and c.tolist() == [*other.tolist(), 9]
    assert b.tolist() == list(range(7))
    d = appended(b, np.array([7]))  # b is still the used part: in place
    assert np.shares_memory(b, d) and d.tolist() == list(range(8))


@pytest.mark.parametrize("compiled", [False, True])
def test_spliced_rows_then_appended_rows_grow_in_place(compiled: bool) -> None:
    """The compiled splice writes into buffers with room; a later splice that only appends
    rows grows those in place (read-only views, the old ones unchanged), the same arrays as
    the numpy splice; a second append from the older arrays copies."""
    from ltlshield.mdp.splice import splice_rows
    from ltlshield.solve import native

    kernel = native.growth() if compiled else None
    if compiled and kernel is None:
        pytest.skip("compiled kernels not built")
    ptr = np.array([0, 2, 3, 5], dtype=np.int64)
    col = np.array([1, 2, 3, 4, 5], dtype=np.int32)
    ptr1, (col1,) = splice_rows(ptr, [col], np.array([1]), np.array([2]), [np.array([7, 8])],
                                4, kernel)  # fmt: skip
    assert ptr1.tolist() == [0, 2, 4, 6, 6] and col1.tolist() == [1, 2, 7, 8, 4, 5]
    ptr2, (col2,) = splice_rows(ptr1, [col1], np.array([5]), np.array([1]), [np.array([9])],
                                6, kernel)  # fmt: skip
    assert ptr2.tolist() == [0, 2, 4, 6, 6, 6, 7] and col2.tolist() == [1, 2, 7, 8, 4, 5, 9]
    assert np.shares_memory(ptr1, ptr2) == compiled and np.shares_memory(col1, col2) == compiled
    assert ptr1.tolist() == [0, 2, 4, 6, 6] and col1.tolist() == [1, 2, 7, 8, 4, 5]
    ptr3, (col3,) = splice_rows(ptr1, [col1], np.array([4]), np.array([1]), [np.array([3])],
                                5, kernel)  # fmt: skip
    assert ptr3.tolist() == [0, 2, 4, 6, 6, 7] and col3.tolist() == [1, 2, 7, 8, 4, 5, 3]
    assert not np.shares_memory(col3, col2) and col2.tolist() == [1, 2, 7, 8, 4, 5, 9]
    if compiled:  # (the numpy splice writes plain arrays)
        assert not (ptr2.flags.writeable or col2.flags.writeable or col3.flags.writeable)
