"""What a re-synthesis changed: product states whose allowed actions differ between two tables.

``OnlineShield`` logs, per re-synthesis, how many product states got another ranked allowed
list (``changed``) or another allowed set (``decisions``), newly covered states counted in
both. Vectorized over the tables' arrays (``ShieldTable.data.arrays``) when the new table's
MDP states extend the old one's, as an online model's do (states are only appended): no
Python loop over product states (and no index of the old states when the new table keeps
them first, in place: an incremental re-synthesis); otherwise entry by entry.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlshield.mdp.space import states_extend
from ltlshield.shield.runtime import ShieldTable
from ltlshield.solve.native import growth

__all__ = ["table_changes"]


def table_changes(
    old: ShieldTable, new: ShieldTable, rewritten: np.ndarray | None = None
) -> tuple[int, int]:
    """(changed, decisions): the product states of ``new`` whose ranked allowed list /
    allowed set differs from ``old``'s or that ``old`` does not cover. Vectorized over the
    tables' arrays when ``new``'s states extend ``old``'s (an online model only appends
    states); else entry by entry. ``rewritten`` (int64): the only product states whose
    lists may differ when ``new`` has ``old``'s product states in place (a table re-tabled
    from ``old``'s: shield/online_retable.py); only they are compared then."""
    a, b = getattr(old.data, "arrays", None), getattr(new.data, "arrays", None)
    if rewritten is not None and _same_states(a, b):
        return _rewritten_changes(a, b, rewritten)
    n_q = len(new.entries)
    if (
        a is None
        or b is None
        or len(old.entries) != n_q
        or not states_extend(tuple(b.state_names), tuple(a.state_names))
    ):
        return _entry_changes(old, new)
    ids: dict[tuple[str, ...], int] = {}
    sets: dict[frozenset[str], int] = {}
    per_pattern = [
        (np.array([ids.setdefault(tuple(p), len(ids)) for p in t.patterns], np.int64),
         np.array([sets.setdefault(frozenset(p), len(sets)) for p in t.patterns], np.int64))
        for t in (a, b)
    ]  # fmt: skip
    n_old = len(a.s_of)
    if _kept_in_place(a, b):  # the incremental path: old states first, in their places
        pa, pb = np.asarray(a.pattern_of), np.asarray(b.pattern_of)[:n_old]
        fresh = len(b.s_of) - n_old
        (ranked_a, set_a), (ranked_b, set_b) = per_pattern
        changed = fresh + int(np.count_nonzero(ranked_b[pb] != ranked_a[pa]))
        return changed, fresh + int(np.count_nonzero(set_b[pb] != set_a[pa]))
    codes = [
        (ranked[np.asarray(t.pattern_of, dtype=np.int64)],
         as_set[np.asarray(t.pattern_of, dtype=np.int64)])
        for t, (ranked, as_set) in zip((a, b), per_pattern, strict=True)
    ]  # fmt: skip
    where = np.full(len(a.state_names) * n_q, -1, dtype=np.int64)
    where[np.asarray(a.s_of, np.int64) * n_q + np.asarray(a.q_of, np.int64)] = np.arange(
        len(a.s_of)
    )
    key = np.asarray(b.s_of, np.int64) * n_q + np.asarray(b.q_of, np.int64)
    known = key < where.size
    prev = np.full(key.size, -1, dtype=np.int64)
    prev[known] = where[key[known]]
    covered = prev >= 0
    fresh = int((~covered).sum())
    at = prev[covered]
    changed = fresh + int((codes[1][0][covered] != codes[0][0][at]).sum())
    decisions = fresh + int((codes[1][1][covered] != codes[0][1][at]).sum())
    return changed, decisions


def _same_states(a: Any, b: Any) -> bool:
    """Both tables' arrays over the same product states: the very same arrays."""
    if a is None or b is None:
        return False
    return a.s_of is b.s_of and a.q_of is b.q_of and a.state_names is b.state_names


def _rewritten_changes(a: Any, b: Any, at: np.ndarray) -> tuple[int, int]:
    """``table_changes`` of two tables over the same product states (the same arrays)
    that differ at most at the states ``at``. When ``b``'s ranked lists extend ``a``'s
    (``table_update`` numbers new lists after the previous ones) and are distinct, a state's
    list changed iff its pattern index did: only those states' sets are compared (one
    ``_growth.pattern_changes`` call when compiled)."""
    old, new = a.patterns, b.patterns
    of_a, of_b = np.asarray(a.pattern_of), np.asarray(b.pattern_of)
    if len(new) < len(old) or new[: len(old)] != old or len({tuple(p) for p in new}) < len(new):
        return _coded_changes(a, b, of_a[at].astype(np.int64), of_b[at].astype(np.int64))
    sets: dict[frozenset[str], int] = {}
    as_set = np.array([sets.setdefault(frozenset(p), len(sets)) for p in new], np.int64)
    kernel = growth()
    if kernel is not None and of_a.dtype == of_b.dtype == at.dtype == np.int64:
        changed, decisions = kernel.pattern_changes(of_a, of_b, at, as_set)
        return int(changed), int(decisions)
    pa, pb = of_a[at], of_b[at]
    moved = (pa != pb).nonzero()[0]  # (flatnonzero: its wrappers cost more, cold)
    return int(moved.size), int(np.count_nonzero(as_set[pa[moved]] != as_set[pb[moved]]))


def _coded_changes(a: Any, b: Any, pa: np.ndarray, pb: np.ndarray) -> tuple[int, int]:
    """``_rewritten_changes`` of the pattern indexes ``pa`` / ``pb`` (of ``a`` / ``b``) by
    numbering both tables' ranked lists and sets."""
    ids: dict[tuple[str, ...], int] = {}
    sets: dict[frozenset[str], int] = {}
    codes = []
    for t, of in ((a, pa), (b, pb)):
        ranked = np.array([ids.setdefault(tuple(p), len(ids)) for p in t.patterns], np.int64)
        as_set = np.array([sets.setdefault(frozenset(p), len(sets)) for p in t.patterns],
                          np.int64)  # fmt: skip
        codes.append((ranked[of], as_set[of]))
    (ranked_a, set_a), (ranked_b, set_b) = codes
    return int(np.count_nonzero(ranked_a != ranked_b)), int(np.count_nonzero(set_a != set_b))


def _kept_in_place(a: Any, b: Any) -> bool:
    """Whether ``b``'s first product states are ``a``'s, in the same order (an incremental
    re-synthesis appends the new ones): then state i of both is the same (s, q)."""
    n_old = len(a.s_of)
    return len(b.s_of) >= n_old and bool(
        np.array_equal(np.asarray(b.s_of)[:n_old], a.s_of)
        and np.array_equal(np.asarray(b.q_of)[:n_old], a.q_of)
    )


def _entry_changes(old: ShieldTable, new: ShieldTable) -> tuple[int, int]:
    """``table_changes`` entry by entry (tables without arrays or of other state lists)."""
    changed = decisions = 0
    for row_new, row_old in zip(new.entries, old.entries, strict=True):
        for name, entry in row_new.items():
            prev = row_old.get(name)
            changed += prev is None or prev[0] != entry[0]
            decisions += prev is None or prev[1] != entry[1]
    return changed, decisions
