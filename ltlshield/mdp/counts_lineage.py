"""Which rows a ``Counts`` value may differ in from an earlier one it was made from.

``estimate_rows`` (mdp/estimate_rows.py) re-estimates only some rows of new counts, after
checking that the counts of every other row equal the previous ones: a bytewise compare of
the whole COO arrays, which at MiniGrid's sizes (~35 000 entries, a new layout per episode)
cost as much as the rest of the estimate. The code that builds a ``Counts`` from an earlier
one often knows which rows it rewrote (the online model re-reads only rows with new data,
and appends the rows of states found since: shield/online_model.py). It records that here,
``derived(child, parent, rows)``: the states and state labels of ``child`` extend those of
``parent`` (states appended), and its arrays hold, for every row outside ``rows``, exactly
the entries ``parent`` holds for it (same successors and values, in the same order), sorted
by row (a child may be recorded against several parents).
``rows_since(new, old)`` returns the rows recorded for that pair (None if none are): the
estimate then re-estimates those rows too and skips the compare.

Records are kept by the values' identity while both are alive (weak references); a
``Counts`` is immutable (its arrays read-only when the online model makes them), so a record
stays true.

>>> import numpy as np
>>> from ltlshield.mdp.counts import Counts
>>> z = np.zeros(0, dtype=np.int64)
>>> a = Counts(("s",), ("go",), 0, (frozenset(),), np.zeros(1, np.int32), z, z, z, z, z,
...            np.zeros(0))
>>> b = Counts(("s",), ("go",), 0, (frozenset(),), np.zeros(1, np.int32), z, z, z, z, z,
...            np.zeros(0))
>>> derived(b, a, np.array([0]))
>>> rows_since(b, a).tolist(), rows_since(a, b)
([0], None)
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["derived", "rows_since"]

# id(child) -> (child, [(parent, rows), ...]): weak references, the entry dropped with the child
_LINKS: dict[int, tuple[weakref.ref[Any], list[tuple[weakref.ref[Any], Sequence[np.ndarray]]]]] = {}


def derived(child: Any, parent: Any, rows: np.ndarray | Sequence[np.ndarray]) -> None:
    """Record that ``child``'s states and labels extend ``parent``'s and its COO arrays hold
    ``parent``'s entries for every row outside ``rows`` (int64, any order; duplicates
    allowed; or a sequence of such arrays, joined when asked), sorted by row."""
    key = id(child)
    link = _LINKS.get(key)
    if link is None or link[0]() is not child:

        def forget(_: Any, key: int = key) -> None:
            _LINKS.pop(key, None)

        link = _LINKS[key] = (weakref.ref(child, forget), [])
    pieces = [rows] if isinstance(rows, np.ndarray) else list(rows)
    link[1].append(
        (weakref.ref(parent), [np.asarray(x, dtype=np.int64).reshape(-1) for x in pieces])
    )


def rows_since(new: Any, old: Any) -> np.ndarray | None:
    """The rows in which ``new`` may differ from ``old`` (sorted, distinct int64): an empty
    array if they are the same value, the recorded rows if ``new`` was recorded as made from
    ``old``, else None."""
    from ltlshield.mdp.csr import union_sorted

    if new is old:
        return np.zeros(0, dtype=np.int64)
    link = _LINKS.get(id(new))
    if link is None or link[0]() is not new:
        return None
    for parent, rows in link[1]:
        if parent() is old:
            return union_sorted(rows)  # (the pieces: sorted, mostly)
    return None
