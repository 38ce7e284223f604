"""The online model's kept COO arrays (shield/online_model.py): rows of canonical COO arrays
gathered or replaced, and the tested rows' estimates (Eq. 7) by the compiled kernels.

The observations and the prior's pseudo-counts are kept as canonical COO arrays (row,
successor, weight; sorted by (row, successor), no pair twice). A re-read of some rows
replaces their entries (``_merge_rows``); the skip test asks the estimates of some rows
(``OnlineModel.row_estimates``, or ``compiled_estimates`` when the kernels are built); each
``counts()`` records the rows rewritten since recent values (``record_rows``).
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from ltlshield.mdp.counts_lineage import derived
from ltlshield.mdp.csr import ranges
from ltlshield.shield.skipbound import NewRows
from ltlshield.solve.native import online

__all__ = ["GrowingCoo", "compiled_estimates", "record_rows"]


def _gather(sorted_rows: np.ndarray, want: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the entries of ``sorted_rows`` (ascending row per entry) that belong to the rows
    ``want``: their position in ``want`` and in ``sorted_rows`` (in ``want`` order)."""
    lo = np.searchsorted(sorted_rows, want, side="left")
    hi = np.searchsorted(sorted_rows, want, side="right")
    return np.repeat(np.arange(want.size, dtype=np.int64), hi - lo), ranges(lo, hi)


def _merge_rows(
    arrays: tuple[np.ndarray, np.ndarray, np.ndarray],
    rows: np.ndarray,
    new: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canonical COO ``arrays`` (row, successor, weight) with the entries of ``rows``
    (sorted, distinct) replaced by the canonical ``new`` ones (all in ``rows``). Once the
    old entries of those rows are gone an entry's place is set by its row alone, so the new
    ones go in before the first kept entry of a later row; one output array per field,
    written by two masks (no key arithmetic over the arrays, no three ``np.insert``). With
    the compiled kernels (solve/native.py: ``online``) one ``merge_coo`` pass (same arrays)."""
    r, j, w = arrays
    kernel = online()
    if kernel is not None:
        dropped = np.searchsorted(r, rows, "right") - np.searchsorted(r, rows, "left")
        size = r.size - int(dropped.sum()) + new[0].size
        out_r, out_j, out_w = np.empty(size, r.dtype), np.empty(size, j.dtype), np.empty(size)
        nj, nw = new[1].astype(j.dtype, copy=False), new[2].astype(w.dtype, copy=False)
        kernel.merge_coo(r, j, w, rows, new[0], nj, nw, out_r, out_j, out_w)
        return out_r, out_j, out_w
    drop = _gather(r, rows)[1]
    n_out = r.size - drop.size + new[0].size
    keep = np.ones(r.size, dtype=bool)
    keep[drop] = False
    kept_r = r[keep]
    at = np.searchsorted(kept_r, new[0]) + np.arange(new[0].size)
    old_place = np.ones(n_out, dtype=bool)
    old_place[at] = False
    out = []
    for x, y, kept in ((r, new[0], kept_r), (j, new[1], None), (w, new[2], None)):
        z = np.empty(n_out, dtype=x.dtype)
        z[old_place] = x[keep] if kept is None else kept
        z[at] = y
        out.append(z)
    return out[0], out[1], out[2]


def compiled_estimates(
    kernel: Any,
    want: np.ndarray,
    prior: tuple[np.ndarray, np.ndarray, np.ndarray],
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> NewRows:
    """``OnlineModel.row_estimates`` by the kernel: the rows' entry ranges in both arrays by
    binary search, the merge, sums and normalization in one call."""
    (pr, pj, pv), (r, j, w) = prior, observed
    p_lo, p_hi = np.searchsorted(pr, want, "left"), np.searchsorted(pr, want, "right")
    o_lo, o_hi = np.searchsorted(r, want, "left"), np.searchsorted(r, want, "right")
    room = int((p_hi - p_lo).sum() + (o_hi - o_lo).sum())
    owner, succ, prob = np.empty(room, np.int64), np.empty(room, np.int64), np.empty(room)
    m = kernel.row_estimates(pj, pv, j, w, p_lo, p_hi, o_lo, o_hi, owner, succ, prob)
    return NewRows(want, owner[:m], succ[:m], prob[:m])


def record_rows(
    counts: Any,
    since: list[tuple[weakref.ref[Any], list[np.ndarray]]],
    rewritten: list[np.ndarray] | None,
    keep: int,
) -> list[tuple[weakref.ref[Any], list[np.ndarray]]]:
    """Record ``counts`` (mdp/counts_lineage.py) against the recent Counts values of
    ``since`` still alive -- (value, the rows rewritten since it, as pieces) pairs -- with the
    rows ``rewritten`` since the last of them added (None: the arrays were rebuilt whole, no
    record); the new ``since`` (at most ``keep`` values, ``counts`` last). The pieces are
    joined only when the estimate asks (``rows_since``)."""
    out: list[tuple[weakref.ref[Any], list[np.ndarray]]] = []
    if rewritten is not None:
        for ref, rows in since[-keep + 1 :]:
            parent = ref()
            if parent is not None:
                rows = [*rows, *rewritten]
                derived(counts, parent, rows)
                out.append((ref, rows))
    out.append((weakref.ref(counts), []))
    return out


class GrowingCoo:
    """COO arrays (row, successor, weight) grown at their end in place, the capacity doubled
    when full (the prior's pseudo-counts: a new layout appends its rows; a copy of the whole
    arrays per layout cost ~0.05 ms at MiniGrid's sizes). What ``replace_from`` hands out
    are read-only views of a prefix of the buffers, which are never written again: only
    past their end (an append), else new buffers are made."""

    __slots__ = ("_bufs", "size")

    def __init__(self) -> None:
        self._bufs: list[np.ndarray] | None = None
        self.size = 0

    def replace_from(
        self, cut: int, chunk: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The first ``cut`` entries of the arrays followed by ``chunk``'s (same dtypes)."""
        size = cut + int(chunk[0].size)
        bufs = self._bufs
        if bufs is None or cut != self.size or size > bufs[0].size:
            room = max(size, 2 * (0 if bufs is None else int(bufs[0].size)), 64)
            fresh = [np.empty(room, dtype=c.dtype) for c in chunk]
            if bufs is not None and cut:
                for new, old in zip(fresh, bufs, strict=True):
                    new[:cut] = old[:cut]
            bufs = self._bufs = fresh
        views = []
        for buf, c in zip(bufs, chunk, strict=True):
            buf[cut:size] = c
            view = buf[:size]
            view.flags.writeable = False
            views.append(view)
        self.size = size
        return views[0], views[1], views[2]
