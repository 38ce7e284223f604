"""The online model's kept COO arrays (shield/online_model.py): rows of canonical COO arrays
gathered or replaced, and the tested rows' estimates (Eq. 7) by the compiled kernels.

The observations and the prior's pseudo-counts are kept as canonical COO arrays (row,
successor, weight; sorted by (row, successor), no pair twice). A re-read of some rows
replaces their entries (``_merge_rows``); the pairs ``record`` kept since the last fold are
grouped per (row, successor) as the skip tests come (``group_pairs``), and a test's rows'
estimates read the three (``grouped_estimates``; ``OnlineModel.row_estimates``); each
``counts()`` folds the pairs in (``fold_pairs``) and records the rows rewritten since recent
values (``record_rows``).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from itertools import chain, repeat, starmap
from typing import Any, TypeAlias

import numpy as np

from ltlshield.mdp.counts_lineage import derived
from ltlshield.mdp.csr import canonical_coo, ranges, summed_by_key
from ltlshield.shield import online_base
from ltlshield.shield.skipbound import NewRows
from ltlshield.solve.native import online

__all__ = [
    "EMPTY_GROUPS",
    "EstimateWork",
    "Estimated",
    "Groups",
    "GrowingCoo",
    "all_entries",
    "copied_estimates",
    "expanded_pairs",
    "fold_groups",
    "fold_pairs",
    "group_pairs",
    "grouped_estimates",
    "made",
    "numpy_estimates",
    "prior_arrays",
    "record_rows",
    "regrouped",
    "row_entries",
    "rows_with_pairs",
]


_NONE: dict[int, float] = {}  # (a row without prior pseudo-counts; never mutated)


def prior_arrays(
    prior_rows: dict[int, dict[int, float]], first: int, n: int, n_a: int, stay: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pseudo-counts ``prior_rows`` (row -> successor -> weight) of the states from
    ``first`` to ``n``, with the unknown-row rule's rows (a row without a dict stays put
    with weight ``stay``; None: no rule), as canonical COO arrays (row int64, successor
    int32, weight float64).

    Read without a Python loop per entry (hundreds of rows per new layout on MiniGrid):
    each row's dict by one ``map``, its keys and values by ``np.fromiter`` over chained
    dicts. A row's successors are distinct dict keys and the rule's rows are rows without
    a dict, so no pair occurs twice: the canonical sort only orders them (the arrays the
    per-entry loop gave, bit for bit). With the compiled kernels (solve/native.py:
    ``online``) one ``prior_rows`` pass over the dicts instead (the same arrays; ~550 rows
    per new MiniGrid layout, whose reads and sort were ~0.2 ms of each new-state trigger)."""
    lo, hi = first * n_a, n * n_a
    kernel = online()
    if kernel is not None:
        read = kernel.prior_rows(prior_rows, lo, hi, n_a, stay, max(n, 1))
        return (
            np.frombuffer(read[0], dtype=np.int64), np.frombuffer(read[1], dtype=np.int32),
            np.frombuffer(read[2], dtype=np.float64),
        )  # fmt: skip
    got: list[dict[int, float]] = list(map(prior_rows.get, range(lo, hi), repeat(_NONE)))
    sizes = np.fromiter(map(len, got), dtype=np.int64, count=hi - lo)
    total = int(sizes.sum())
    rows = np.arange(lo, hi, dtype=np.int64)
    r = np.repeat(rows, sizes)
    j = np.fromiter(chain.from_iterable(got), dtype=np.int64, count=total)
    w = np.fromiter(chain.from_iterable(map(dict.values, got)), dtype=np.float64, count=total)
    if stay is not None:
        unknown = rows[sizes == 0]
        r = np.concatenate([r, unknown])
        j = np.concatenate([j, unknown // n_a])
        w = np.concatenate([w, np.full(unknown.size, stay)])
    pr, pj, pv = canonical_coo(r, j, w, n, np.float64)
    return pr, pj.astype(np.int32, copy=False), pv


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


def numpy_estimates(
    want: np.ndarray,
    prior: tuple[np.ndarray, np.ndarray, np.ndarray],
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    n: int,
) -> NewRows:
    """``OnlineModel.row_estimates`` without the kernels (``n``: states known, at least 1).

    Both arrays are canonical (sorted by (row, successor), no pair twice), so the gathered
    prior and observation entries are each sorted by (owner, successor) and a pair occurs at
    most once in each: one stable merge sort and a neighbour test sum them (prior weight +
    observation, as ``_row_weights`` adds them), no ``np.unique``."""
    (pr, pj, pv), (r, j, w) = prior, observed
    o_owner, o_pos = _gather(r, want)
    p_owner, p_pos = _gather(pr, want)
    live = w[o_pos] > 0
    if not live.all():
        o_owner, o_pos = o_owner[live], o_pos[live]
    key = np.concatenate([p_owner * n + pj[p_pos], o_owner * n + j[o_pos]])
    weight = np.concatenate([pv[p_pos], w[o_pos]])
    if p_pos.size and o_pos.size:  # (stable: prior before observation per pair)
        key, weight = summed_by_key(key, weight)
    keep = weight > 0
    if not keep.all():
        key, weight = key[keep], weight[keep]
    owner, succ = np.divmod(key, n)
    per_row = np.bincount(owner, weights=weight, minlength=want.size)
    return NewRows(want, owner, succ, weight / per_row[owner])


def _with_pairs(
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    pos: np.ndarray,
    add_r: np.ndarray,
    add_j: np.ndarray,
    n: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The canonical entries ``pos`` of ``observed`` plus one count per (``add_r``,
    ``add_j``) pair (not none), summed per pair (integer counts: exact in any order). What
    ``canonical_coo`` gives, without its checks: the keys are not sorted and no weight is 0."""
    r, j, w = observed
    key = np.concatenate([r[pos] * n + j[pos], add_r * n + add_j])
    key, weight = summed_by_key(key, np.concatenate([w[pos], np.ones(add_r.size)]))
    return key // n, (key % n).astype(np.int32), weight


def rows_with_pairs(
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    pairs: np.ndarray,
    want: np.ndarray,
    n: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The canonical observation arrays of the rows ``want`` (distinct, ascending, not
    empty) once the flat (row, successor) ``pairs`` (int64, one count each;
    ``OnlineModel.record``) are added to ``observed``: only those rows' entries and pairs
    are touched. (The skip test reads grouped pairs instead, ``grouped_estimates``; this is
    the reference its tests compare with: every pair scanned per call.) With the compiled
    kernels (solve/native.py: ``online``) one ``pair_rows`` call (the same arrays: the rows'
    segments by binary search, their pairs bucketed and merged); else the rows' keys with
    the pairs' summed by ``summed_by_key``."""
    kernel = online()
    if kernel is not None and pairs.size:  # (one call: no sort of the rows' keys)
        got = kernel.pair_rows(observed[0], observed[1], observed[2], pairs, want, n)
        j_type = observed[1].dtype
        return (
            np.frombuffer(got[0], dtype=np.int64), np.frombuffer(got[1], dtype=j_type),
            np.frombuffer(got[2], dtype=np.float64),
        )  # fmt: skip
    r = observed[0]
    pos = ranges(np.searchsorted(r, want, "left"), np.searchsorted(r, want, "right"))
    hit = None
    if pairs.size:
        add_r, add_j = pairs[0::2], pairs[1::2]
        hit = want.take(np.searchsorted(want, add_r), mode="clip") == add_r
    if hit is None or not hit.any():
        return r[pos], observed[1][pos], observed[2][pos]
    return _with_pairs(observed, pos, add_r[hit], add_j[hit], n)


def fold_pairs(
    observed: tuple[np.ndarray, np.ndarray, np.ndarray], pairs: np.ndarray, n: int
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray | None]:
    """``observed`` (canonical, successors below ``n``) with the flat (row, successor)
    ``pairs`` (int64, one count each, not empty) added, the rows they touch (sorted,
    distinct), and the weights as an int64 count array when the kernel gave it (every
    weight integral; else None). Equal, bit for bit, to re-reading the rows' integer counts.

    With the compiled kernels (solve/native.py: ``online``) one ``fold_pairs`` pass over
    the kept entries and the pairs' sorted keys (row * n + successor), which also writes the
    count array ``counts()`` needs; else those rows' entries and the pairs summed
    (``_with_pairs``), merged in by ``_merge_rows`` (~15 numpy calls: 1.2 ms for ~5 800
    pairs into ~39 000 entries at 300 000 MiniGrid steps)."""
    add_r, add_j = pairs[0::2], pairs[1::2]
    kernel = online()
    if kernel is not None:
        keys = add_r * n + add_j
        keys.sort()
        return _fold_keys(kernel, observed, keys, n)
    rows = np.unique(add_r)
    merged = _with_pairs(observed, _gather(observed[0], rows)[1], add_r, add_j, n)
    return _merge_rows(observed, rows, merged), rows, None


def _fold_keys(
    kernel: Any, observed: tuple[np.ndarray, np.ndarray, np.ndarray], keys: np.ndarray, n: int
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray | None]:
    """``fold_pairs`` by the kernel, from the pairs' keys (row * n + successor, sorted)."""
    r, j, w = observed
    room = r.size + keys.size
    out_r, out_j = np.empty(room, np.int64), np.empty(room, j.dtype)
    out_w, out_c = np.empty(room), np.empty(room, np.int64)
    out_rows = np.empty(keys.size, np.int64)
    m, k, integral = kernel.fold_pairs(r, j, w, keys, n, out_r, out_j, out_w, out_c, out_rows)
    return (out_r[:m], out_j[:m], out_w[:m]), out_rows[:k], out_c[:m] if integral else None


def fold_groups(
    observed: tuple[np.ndarray, np.ndarray, np.ndarray], groups: Groups, n: int
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray | None]:
    """``fold_pairs`` of the grouped pairs (``group_pairs``; not empty), the same arrays: the
    kernel is fed the groups' keys repeated by their counts (already sorted: no flat pairs
    made, no sort); without the kernels the pairs expanded (``expanded_pairs``)."""
    kernel = online()
    if kernel is None:
        return fold_pairs(observed, expanded_pairs(groups), n)
    keys = np.repeat(groups[0] * n + groups[1], groups[2].astype(np.int64))
    return _fold_keys(kernel, observed, keys, n)


def row_entries(
    store: Any,
    rows: list[int],
    states: list[str],
    actions: tuple[str, ...],
    s_index: dict[str, int],
    index_of: Callable[[str], int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``store``'s entries (row, successor, weight) of ``rows`` (ascending), in store
    order (the online model's ``_observed`` sorts them by ``canonical_coo``; a row's
    successors are distinct names, so no pair occurs twice). Read without a Python loop per
    row or entry: the rows by the store's ``rows_of`` (or one ``map`` over its ``row``),
    their names, weights and lengths by ``np.fromiter`` over the chained rows (~150 rows per
    skip test on MiniGrid). Names not in ``s_index`` are learned by ``index_of`` in the
    order met, as a loop over the entries would."""
    n_a = len(actions)
    at = np.asarray(rows, dtype=np.int64)
    s_of, a_of = np.divmod(at, n_a)
    names = map(states.__getitem__, s_of.tolist())
    keys = zip(names, map(actions.__getitem__, a_of.tolist()), strict=True)
    bulk = getattr(store, "rows_of", None)  # (CellCounts: one map, store.py)
    got = bulk(keys) if bulk is not None else list(starmap(store.row, keys))
    sizes = np.fromiter(map(len, got), dtype=np.int64, count=len(got))
    total = int(sizes.sum())
    met: list[str] = list(chain.from_iterable(got))
    index = list(map(s_index.get, met))
    if None in index:
        for k, i in enumerate(index):
            if i is None:
                index[k] = index_of(met[k])
    weight = np.fromiter(
        chain.from_iterable(row.values() for row in got), dtype=np.float64, count=total
    )
    return np.repeat(at, sizes), np.array(index, dtype=np.int64), weight


def all_entries(
    store: Any,
    states: list[str],
    actions: tuple[str, ...],
    s_index: dict[str, int],
    index_of: Callable[[str], int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every entry (row, successor, weight) of ``store``, in store order (names not in
    ``s_index`` learned by ``index_of`` in the order met): the first read, or after a
    restore."""
    obs_r: list[int] = []
    obs_j: list[int] = []
    obs_n: list[float] = []
    n_a, a_index = len(actions), {a: k for k, a in enumerate(actions)}
    for s, a, row in list(store.rows(states, actions)):
        i = s_index.get(s)
        base = (index_of(s) if i is None else i) * n_a + a_index[a]
        for n2, n in row.items():
            k = s_index.get(n2)
            obs_r.append(base)
            obs_j.append(index_of(n2) if k is None else k)
            obs_n.append(n)
    return np.array(obs_r, np.int64), np.array(obs_j, np.int64), np.array(obs_n, np.float64)


Groups: TypeAlias = tuple[np.ndarray, np.ndarray, np.ndarray]  # (row, successor, count)
EMPTY_GROUPS: Groups = online_base.EMPTY_GROUPS  # (read-only, shared)


def _empty_triple(room: int) -> Groups:
    """Uninitialized (row int64, successor int64, count/weight float64) arrays of ``room``
    items: the kernels' output buffers for groups and estimates."""
    return np.empty(room, np.int64), np.empty(room, np.int64), np.empty(room)


def _with_views(bufs: Groups) -> tuple[Groups, Groups]:
    """``bufs`` and read-only views of them (their slices are read-only too)."""
    read_only = online_base.read_only
    return bufs, (read_only(bufs[0].view()), read_only(bufs[1].view()), read_only(bufs[2].view()))


def group_pairs(groups: Groups, pairs: list[int], start: int) -> Groups:
    """The recorded pairs grouped: ``groups`` (row int64, successor int64, count float64;
    canonical: sorted by (row, successor), no pair twice) with the flat (row, successor)
    pairs ``pairs[start:]`` (one count each; what ``OnlineModel.record`` appended to its
    list since) added. Only the new pairs are sorted, so a skip test reads its rows' pairs
    by binary search instead of scanning every pair recorded since the last ``counts()``
    (~3 900 mean, up to 24 000 at 300 000 MiniGrid steps). With the compiled kernels
    (solve/native.py: ``online``) one ``group_pairs`` call, which reads the list in place
    (no int64 array of it) and radix-sorts the new pairs; else a stable sort of both
    together (integer counts: the same arrays)."""
    if start >= len(pairs):
        return groups
    kernel = online()
    if kernel is not None:
        room = groups[0].size + (len(pairs) - start) // 2
        out = _empty_triple(room)
        m = kernel.group_pairs(groups[0], groups[1], groups[2], pairs, start, *out)
        return out[0][:m], out[1][:m], out[2][:m]
    tail = np.array(pairs[start:], dtype=np.int64)
    r = np.concatenate([groups[0], tail[0::2]])
    j = np.concatenate([groups[1], tail[1::2]])
    c = np.concatenate([groups[2], np.ones(tail.size // 2)])
    order = np.lexsort((j, r))
    r, j, c = r[order], j[order], c[order]
    first = np.ones(r.size, dtype=bool)
    first[1:] = (r[1:] != r[:-1]) | (j[1:] != j[:-1])
    at = np.flatnonzero(first)
    return r[at], j[at], np.add.reduceat(c, at)


def regrouped(
    pairs: list[int], kept: tuple[list[int], int, Groups] | None
) -> tuple[list[int], int, Groups]:
    """(``pairs``, its length, its items grouped: ``group_pairs``) from ``kept`` = the same
    for an earlier length of that list (``OnlineModel.record`` only appends; a fold starts
    a new list, which is grouped from its start)."""
    if kept is None or kept[0] is not pairs or kept[1] > len(pairs):
        kept = (pairs, 0, EMPTY_GROUPS)
    groups = kept[2]
    if kept[1] < len(pairs):
        groups = group_pairs(groups, pairs, kept[1])
    return pairs, len(pairs), groups


def expanded_pairs(groups: Groups) -> np.ndarray:
    """The grouped pairs as flat (row, successor) int64 pairs, one per count, in (row,
    successor) order (what ``fold_pairs`` takes)."""
    counts = groups[2].astype(np.int64)
    out = np.empty(2 * int(counts.sum()), dtype=np.int64)
    out[0::2] = np.repeat(groups[0], counts)
    out[1::2] = np.repeat(groups[1], counts)
    return out


def grouped_estimates(
    want: np.ndarray,
    prior: tuple[np.ndarray, np.ndarray, np.ndarray],
    observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    groups: Groups,
    n: int,
) -> NewRows:
    """``OnlineModel.row_estimates``: the estimates (Eq. 7) of the rows ``want`` (distinct,
    ascending) from the prior's and the observations' canonical arrays and the grouped
    pairs not folded in yet (``group_pairs``; ``n``: states known, at least 1). With the
    compiled kernels one ``pair_estimates`` call (every row's segments by binary search,
    the three merged, summed and normalized); else the rows' observations with their
    groups' counts added (``summed_by_key``: kept weight + count) and ``numpy_estimates``.
    Both give the arrays ``rows_with_pairs`` + ``numpy_estimates`` give, bit for bit."""
    kernel = online()
    if kernel is not None:
        got = kernel.pair_estimates(*prior, *observed, *groups, want)
        return NewRows(
            want, np.frombuffer(got[0], dtype=np.int64), np.frombuffer(got[1], dtype=np.int64),
            np.frombuffer(got[2], dtype=np.float64),
        )  # fmt: skip
    if groups[0].size and want.size:
        r, j, w = observed
        pos = ranges(np.searchsorted(r, want, "left"), np.searchsorted(r, want, "right"))
        dr, dj, dc = groups
        gpos = ranges(np.searchsorted(dr, want, "left"), np.searchsorted(dr, want, "right"))
        if gpos.size:
            key = np.concatenate([r[pos] * n + j[pos], dr[gpos] * n + dj[gpos]])
            key, weight = summed_by_key(key, np.concatenate([w[pos], dc[gpos]]))
            observed = (key // n, (key % n).astype(np.int32), weight)
    return numpy_estimates(want, prior, observed, n)


# Positions in ``estimate_pairs``' 18 arguments (``EstimateWork.inputs``; _online.c's
# estimate_absorb reads the same): the prior COO, the observed COO, the recorded pairs, the
# tested rows and the three work arrays the estimates are written into
_PRIOR, _OBSERVED, _PAIRS, _WANT, _EST = slice(0, 3), slice(3, 6), 9, 11, slice(15, 18)


class EstimateWork:
    """Work arrays of the skip test's row estimates with the compiled kernels
    (``OnlineModel.row_estimates``): ``inputs`` gives one ``estimate_pairs`` call (alone, or
    inside ``estimate_absorb``: ``Estimated``) that merges the pairs recorded since the last
    test into the groups and estimates the tested rows (what
    ``regrouped`` + ``grouped_estimates`` give, bit for bit), into arrays kept here instead
    of ~10 fresh ones and ~15 Python calls per test (~250 rows, ~2 000 groups at 300 000
    MiniGrid steps).

    The groups go into two buffer triples in turn (the new ones are written while the old
    ones are read): the groups handed out are slices of read-only views of them, made once
    per buffer (no flags set per test), that stay valid until the second test after them
    (the online model keeps only the newest, in ``_obs_groups``). The estimates are copied
    out of their work arrays only when a ``NewRows`` is asked for (it may outlive the next
    test): a fused test that skips reads them where they lie."""

    __slots__ = ("_est", "_groups", "_side")

    def __init__(self) -> None:
        # per side: (the kernel's output buffers, read-only views of them)
        self._groups: list[tuple[Groups, Groups] | None] = [None, None]
        self._side = 0
        self._est: Groups = _empty_triple(1024)

    def inputs(
        self,
        kept: tuple[list[int], int, Groups] | None,
        pairs: list[int],
        want: np.ndarray,
        prior: tuple[np.ndarray, np.ndarray, np.ndarray],
        observed: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> tuple[Any, ...]:
        """``estimate_pairs``' 18 arguments (the next group buffers made ready), for
        ``taken`` once the kernel ran on them (``estimate`` or ``_online.estimate_absorb``)."""
        if kept is None or kept[0] is not pairs or kept[1] > len(pairs):
            kept = (pairs, 0, EMPTY_GROUPS)
        groups, start = kept[2], kept[1]
        need = groups[0].size + (len(pairs) - start) // 2
        side = 1 - self._side  # (the current groups may lie in the other triple)
        kept_bufs = self._groups[side]
        if kept_bufs is None or kept_bufs[0][0].size < need:
            kept_bufs = self._groups[side] = _with_views(_empty_triple(max(2 * need, 1024)))
        return (*prior, *observed, *groups, pairs, start, want, *kept_bufs[0], *self._est)

    def taken(
        self, args: tuple[Any, ...], m: int, k: int, n: int
    ) -> tuple[tuple[list[int], int, Groups], NewRows | None]:
        """After the kernel ran on ``inputs``' ``args`` and gave (``m`` groups, ``k``
        entries): the merged groups to keep, and the estimates when they had no room (then
        made apart, the buffers grown for the next tests); None: they are ``args``' last
        three arrays' first ``k`` items (``copied_estimates``)."""
        side = self._side = 1 - self._side
        views = self._groups[side]
        assert views is not None
        merged = (views[1][0][:m], views[1][1][:m], views[1][2][:m])  # (read-only: the views')
        new = None
        if k < 0:  # (more entries than room: grown for the next tests, this one estimated apart)
            self._est = _empty_triple(max(2 * -k, 2 * int(args[_EST][0].size)))
            new = grouped_estimates(args[_WANT], args[_PRIOR], args[_OBSERVED], merged, n)
        pairs = args[_PAIRS]
        return (pairs, len(pairs), merged), new


class Estimated:
    """A skip test's row estimates (``NewRows`` of ``rows``) not made yet: the fused skip test
    makes them in its own kernel call (shield/skipfused.py, ``_online.estimate_absorb``), so
    a test that skips hands no ``NewRows`` around (its entries stay in ``EstimateWork``'s
    arrays); any other reader asks ``made()``, which makes them as ``row_estimates`` does."""

    __slots__ = ("_entries", "_kernel", "_new", "_taken", "args", "rows")

    def __init__(
        self,
        kernel: Any,
        args: tuple[Any, ...],
        taken: Callable[[tuple[Any, ...], int, int], NewRows | None],
    ) -> None:
        self.rows: np.ndarray = args[_WANT]  # (the rows, int64 ascending)
        self.args = args  # (estimate_pairs' arguments: EstimateWork.inputs)
        self._kernel, self._taken = kernel, taken  # (taken: the model's groups kept)
        self._entries: int | None = None
        self._new: NewRows | None = None

    @property
    def ran_yet(self) -> bool:
        """Whether the kernel ran on ``args`` (``ran``): a fused test then reads the estimates."""
        return self._entries is not None

    def ran(self, m: int, k: int) -> None:
        """The kernel ran on ``args`` and gave ``m`` groups and ``k`` entries (``taken``)."""
        assert self._entries is None
        self._entries = k
        self._new = self._taken(self.args, m, k)

    def viewed(self) -> NewRows:
        """After ``ran``: the estimates, as views of the work arrays while the test runs."""
        k = self._entries
        assert k is not None
        return _estimates_in(self.args, k) if self._new is None else self._new

    def made(self) -> NewRows:
        """The estimates (the kernel run first when it has not been), copied out."""
        if self._entries is None:
            self.ran(*self._kernel.estimate_pairs(*self.args))
        if self._new is None:
            assert self._entries is not None
            self._new = copied_estimates(self.args, self._entries)
        return self._new


def made(new: NewRows | Estimated) -> NewRows:
    """``new`` as ``NewRows`` (an ``Estimated``'s made)."""
    return new if isinstance(new, NewRows) else new.made()


def copied_estimates(args: tuple[Any, ...], k: int) -> NewRows:
    """The ``k`` estimates a kernel wrote into ``EstimateWork.inputs``' ``args``, copied out
    of the work arrays (a ``NewRows`` may outlive the next test)."""
    est = _estimates_in(args, k)
    return NewRows(est.rows, est.owner.copy(), est.succ.copy(), est.prob.copy())


def _estimates_in(args: tuple[Any, ...], k: int) -> NewRows:
    """The ``k`` estimates a kernel wrote into ``args``' work arrays, as views of them."""
    owner, succ, prob = args[_EST]
    return NewRows(args[_WANT], owner[:k], succ[:k], prob[:k])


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
