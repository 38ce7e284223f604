"""Small helpers of the new-state re-synthesis (docs/shield.md, "New-state re-synthesis,
eighth session"): shortcuts that answer without a compare only what a compare would."""

from __future__ import annotations

import numpy as np

from ltlshield.mdp import space
from ltlshield.mdp.csr import same_memory


def test_same_memory_only_for_views_of_the_same_bytes() -> None:
    buf = np.arange(10, dtype=np.int64)
    assert same_memory(buf[:5], buf[:5]) and same_memory(buf, buf)
    assert not same_memory(buf[:5], buf[:5].copy())  # equal values, other bytes
    assert not same_memory(buf[:5], buf[1:6]) and not same_memory(buf[:5], buf[:4])
    assert not same_memory(buf[::2], buf[:5]) and not same_memory(buf.view(np.float64), buf)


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
