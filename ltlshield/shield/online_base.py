"""The online value check's base per row index: the samples a row had when it was last
checked or re-synthesized (shield/online.py ``_step``: a row is re-checked once
``min_new_samples`` more have arrived).

The base is a list over the MDP rows (r = s * n_actions + a; 0 where never set), grown with
the states (``OnlineModel._append_state``) and read once per training step: a list index is
the cheapest read there is (18 ns against 36 ns for the dictionary it replaces and 65 ns
for an ``array("d")``, whose items are made afresh; measured on CPython 3.11). A
re-synthesis re-bases every row it takes (thousands after a run of absorbed skips on
MiniGrid at 300 000 steps): ``rebase`` writes them from the rows' samples that the online
model gives from its kept observation arrays (``row_totals``: a plain ``CellCounts`` store
whose every change came through ``record``; shield/online_model.py), with no store lookup
(~40 µs for 2 000 rows), else asks the store by name row by row, as before (1.5-1.8 ms).
With the compiled kernels (solve/native.py: ``online``) the rows' sums are found by
galloping through the kept arrays (``_online.row_sums``: the rows' own entries, not a
``bincount`` over all ~40 000) and the list written by one call (``_online.list_put``):
~0.05 ms instead of ~0.35 ms for ~2 900 rows, the same base bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ltlshield.solve.native import online

__all__ = [
    "EMPTY_GROUPS",
    "NO_EDGES",
    "NO_MASK",
    "NO_PROB",
    "NO_ROWS",
    "joined",
    "read_only",
    "rebase",
    "restore",
    "row_totals",
    "saved_obj",
    "sorted_rows",
    "union",
]


def sorted_rows(rows: set[int]) -> np.ndarray:
    """``rows`` as a sorted int64 array (a re-synthesis's ``changed_rows``, the rows it
    re-bases)."""
    at = np.fromiter(rows, dtype=np.int64, count=len(rows))
    at.sort()
    return at


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (the shared empties below; buffers handed out as views)."""
    array.flags.writeable = False
    return array


# The online path's shared empties (read-only): no rows (int64), no marks (bool), no
# probabilities (float64), no (row, successor, count) groups, no (source, target) edges
NO_ROWS = read_only(np.zeros(0, dtype=np.int64))
NO_MASK = read_only(np.zeros(0, dtype=bool))
NO_PROB = read_only(np.zeros(0, dtype=np.float64))
EMPTY_GROUPS = (NO_ROWS, NO_ROWS, NO_PROB)
NO_EDGES = (NO_ROWS, NO_ROWS)


def union(rows: np.ndarray, more: np.ndarray) -> np.ndarray:
    """``rows`` and ``more`` (each sorted, distinct int64), sorted and distinct (``rows``
    itself when ``more`` is empty)."""
    if not more.size:
        return rows
    return np.union1d(rows, more).astype(np.int64, copy=False)


def joined(rows: np.ndarray, more: set[int]) -> np.ndarray:
    """``rows`` (sorted, distinct int64) and ``more``, sorted and distinct (one sort: what
    ``np.union1d`` does, without sorting ``more`` first)."""
    extra = np.fromiter(more, dtype=np.int64, count=len(more))
    return np.unique(np.concatenate((rows.astype(np.int64, copy=False), extra)))


def row_totals(
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    at: np.ndarray,
    n_rows: int,
    groups: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Per row of ``at`` (any order, each below ``n_rows``, which bounds the rows of
    ``observed``) the sum of its weights in the COO ``observed`` arrays, as int64 (integer
    counts below 2^53: the sums are exact, the store's ``samples``); ``groups``: recorded
    pairs not folded in yet (row, successor, count: ``online_arrays.group_pairs``), added.
    Compiled: ``_online.row_sums`` (the kept arrays' r ascending, as canonical arrays are),
    galloping from each row's entries to the next row's; else one ``bincount`` over the
    entries (~40 000 on MiniGrid), which costs less than a numpy binary search per row of
    ~2 000. The same sums (each row's in entry order, the groups' added last)."""
    r, w = observed[0], observed[2]
    kernel = online()
    if kernel is not None and r.dtype == np.int64 and at.dtype == np.int64:
        g = EMPTY_GROUPS if groups is None else groups
        if g[0].dtype == np.int64:  # (by binary search per row: O(len(at) log len(r)))
            out = np.empty(at.shape[0], dtype=np.int64)
            kernel.row_sums(r, w, g[0], np.asarray(g[2], dtype=np.float64), at, out)
            return out
    total = np.bincount(r, weights=w, minlength=n_rows).astype(np.float64, copy=False)
    # (float64 also when r is empty: numpy's bincount then gives int64 whatever the weights)
    if groups is not None:  # (a table installed before counts() folds them: _retable)
        total += np.bincount(groups[0], weights=groups[2], minlength=n_rows)
    return total[at].astype(np.int64)


def rebase(
    base: list[float],
    rows: np.ndarray,
    kept: np.ndarray | None,
    samples: Callable[[str, str], float],
    states: Sequence[str],
    actions: Sequence[str],
) -> None:
    """Set ``base`` of ``rows`` to ``kept`` (their samples, in ``rows`` order; as Python
    ints, what a ``CellCounts`` store's ``samples`` gives; one ``_online.list_put`` call
    when compiled), or, when None, to the store's ``samples(state, action)`` row by row."""
    kernel = online()
    if kept is not None and kernel is not None and kept.dtype == np.int64:
        kernel.list_put(base, rows, kept)
    elif kept is not None:
        for r, n in zip(rows.tolist(), kept.tolist(), strict=True):
            base[r] = n
    elif rows.size:
        n_a = len(actions)
        for r in rows.tolist():
            base[r] = samples(states[r // n_a], actions[r % n_a])


def restore(base: list[float], saved: Mapping[int, float]) -> None:
    """``base`` as saved (row -> samples, rows below its size: online_file.py), 0 elsewhere."""
    base[:] = [0] * len(base)
    for r, n in saved.items():
        base[r] = n


def saved_obj(base: list[float]) -> dict[str, float]:
    """``base`` as ``online.json`` saves it: the rows with a base (row index as a string)."""
    return {str(r): n for r, n in enumerate(base) if n}
