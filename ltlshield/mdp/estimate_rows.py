"""The point estimate of new counts from the previous estimate, recomputing only the rows
that may have changed.

``estimate(counts)`` is row-local: a row's probabilities are its counts plus pseudo-counts
over their sum (Eq. 7). So when ``counts`` differs from the counts of a previous estimate
only in some rows (an online shield's new observations, states found online appended), the
new MDP is the previous one with those rows estimated again -- the very floats ``estimate``
gives (the same entries summed in the same order), at a cost proportional to the rows plus
one block copy of the untouched arrays. The caller's list of rows is checked, not trusted:
the counts outside them must equal the previous counts (integer compares over block
slices), else None (estimate in full) -- unless the code that made the new counts recorded
the rows it rewrote (mdp/counts_lineage.py: the online model does): then those rows are
re-estimated too and the rest is not compared (only each row's segment is located).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlshield.mdp.appended import appended
from ltlshield.mdp.counts_lineage import rows_since
from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.csr import (
    canonical_coo,
    entries_of_rows,
    ranges,
    rows_differ,
    union_sorted,
)
from ltlshield.mdp.model import MDP
from ltlshield.mdp.space import note_extends, states_extend
from ltlshield.mdp.splice import few_stretches, shift_blocks, splice_rows

__all__ = ["estimate_rows"]


def estimate_rows(
    previous: Counts,
    previous_mdp: MDP,
    counts: Counts,
    rows: np.ndarray,
    kernel: Any = None,
    settled: np.ndarray | None = None,
) -> tuple[MDP, np.ndarray] | None:
    """``estimate(counts)`` (point estimate) and the sorted MDP rows whose data (known,
    successors, probabilities bit for bit) differ from ``previous_mdp`` = ``estimate(previous)``
    -- every row of a state ``previous`` lacks counts as differing.

    ``rows``: the MDP rows whose counts or pseudo-counts may differ; states may have been
    appended (their rows are added to ``rows``). None when ``counts`` is not ``previous``
    with only those rows changed (other rows, the states, actions, initial state or labels of
    the old states differ) or its entries are not sorted by row. ``kernel``: the compiled
    stretch compares and copies (``solve.native.growth()``: ``equal_outside``,
    ``splice_rows``), or None (numpy; the same results). ``settled``: sorted rows of old
    states whose estimate from ``counts`` the caller knows ``previous_mdp`` already holds bit
    for bit (an online shield's skips absorbed them into the solver state's MDP, and their
    counts did not change since): they are neither estimated nor compared, and do not differ.
    Only used with recorded rows (lineage); without it the outside check needs them."""
    n_old, n_a = previous.n_states, previous.n_actions
    n_new = counts.n_states
    since = rows_since(counts, previous)  # recorded by the code that made ``counts``
    if not _same_space(previous, counts, since is None) or previous.has_prior != counts.has_prior:
        return None
    if previous_mdp.n_states != n_old or previous_mdp.l1_radius is not None:
        return None
    n_rows = n_new * n_a
    hint = np.asarray(rows, dtype=np.int64).reshape(-1)
    hint = hint[(hint >= 0) & (hint < n_rows)]
    extra = [] if since is None else [since[: int(np.searchsorted(since, n_rows))]]
    # (sorted pieces, mostly: the caller's rows, the appended states' rows, the recorded ones)
    todo = union_sorted([hint, np.arange(n_old * n_a, n_rows, dtype=np.int64), *extra])
    check = since is None
    if settled is not None and not check and len(settled) and len(todo):
        settled = np.asarray(settled, dtype=np.int64)
        settled = settled[settled < n_old * n_a]  # rows of appended states are estimated
        at = np.minimum(np.searchsorted(settled, todo), max(len(settled) - 1, 0))
        if len(settled):
            todo = todo[settled[at] != todo]
    got = None
    if kernel is not None:
        got = _compiled_rows(kernel, previous, counts, todo, n_new, check)
    if got is None:
        got = _new_rows(previous, counts, todo, n_new, kernel, check)
        if got is None:
            return None
    length, succ, prob, live = got
    succ = succ.astype(previous_mdp.succ.dtype, copy=False)
    moved = None
    if kernel is not None:  # which rows' estimates moved, before the splice (one pass)
        c = np.ascontiguousarray
        flags = kernel.differing(
            todo, c(previous_mdp.row_ptr, dtype=np.int64), c(previous_mdp.succ),
            c(previous_mdp.prob, dtype=np.float64), c(previous_mdp.known),
            c(length, dtype=np.int64), c(succ), c(prob, dtype=np.float64), c(live, dtype=bool),
        )  # fmt: skip
        moved = todo[np.frombuffer(flags, dtype=bool)]
    old_ptr = previous_mdp.row_ptr
    if n_new == n_old and np.array_equal(old_ptr[todo + 1] - old_ptr[todo], length):
        # the rows kept their lengths: the row pointer is shared, successors too if equal
        ptr, at = old_ptr, entries_of_rows(old_ptr, todo)[0]
        new_succ = previous_mdp.succ
        if not np.array_equal(new_succ[at], succ):
            new_succ = new_succ.copy()
            new_succ[at] = succ
        new_prob = previous_mdp.prob.copy()
        new_prob[at] = prob
    else:
        ptr, (new_succ, new_prob) = splice_rows(
            old_ptr,
            [previous_mdp.succ, previous_mdp.prob],
            todo,
            length,
            [succ, prob],
            n_rows,
            kernel,
        )
    if not todo.size or int(todo[0]) >= n_old * n_a:  # appended rows only (in order)
        known = appended(previous_mdp.known, np.asarray(live, dtype=bool))
    else:
        known = np.zeros(n_rows, dtype=bool)
        known[: n_old * n_a] = previous_mdp.known
        known[todo] = live
    if since is not None:  # recorded: the states extend previous' (= previous_mdp's) states
        note_extends(counts.states, previous_mdp.states)
    mdp = MDP(
        states=counts.states, actions=counts.actions, initial=counts.initial,
        label_sets=counts.label_sets, label_of=counts.label_of, row_ptr=ptr, succ=new_succ,
        prob=new_prob, known=known,
    )  # fmt: skip
    return mdp, _differing(previous_mdp, mdp, todo) if moved is None else moved


def _new_rows(
    previous: Counts, counts: Counts, todo: np.ndarray, n_new: int, kernel: Any, check: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The estimates of the rows ``todo`` (sorted) from ``counts`` -- their lengths,
    successors, probabilities (in row order) and known flags -- if ``counts`` equals
    ``previous`` outside those rows (``_same_outside``; not compared when not ``check``:
    recorded, mdp/counts_lineage.py); else None."""
    parts = [
        (previous.row, counts.row, (previous.succ, previous.count), (counts.succ, counts.count))
    ]
    if counts.has_prior:
        parts.append(
            (previous.prior_row, counts.prior_row,
             (previous.prior_succ, previous.prior_value), (counts.prior_succ, counts.prior_value))
        )  # fmt: skip
    taken = []
    for old_row, new_row, old_cols, new_cols in parts:
        at = _same_outside(old_row, old_cols, new_row, new_cols, todo, kernel, check)
        if at is None:
            return None
        taken.append(at)
    pos = taken[0]
    if counts.has_prior:
        pp = taken[1]
        row, succ, w = canonical_coo(
            np.concatenate([counts.row[pos], counts.prior_row[pp]]),
            np.concatenate([counts.succ[pos], counts.prior_succ[pp]]),
            np.concatenate([counts.count[pos].astype(np.float64), counts.prior_value[pp]]),
            n_new, np.float64,
        )  # fmt: skip
    else:
        row, succ, w = counts.row[pos], counts.succ[pos], counts.count[pos].astype(np.float64)
    local = np.searchsorted(todo, row)  # row's position in todo (every row is in todo)
    total = np.bincount(local, weights=w, minlength=todo.size)
    prob = w / total[local]
    length = np.bincount(local, minlength=todo.size)
    return length, succ, prob, total > 0


def _compiled_rows(
    kernel: Any, previous: Counts, counts: Counts, todo: np.ndarray, n_new: int, check: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """``_new_rows`` by the kernel's ``estimate`` (one call: both parts' checks and the rows'
    merge; the same arrays, bit for bit). None when it declines (the parts differ outside
    the rows, unordered rows, other dtypes): the numpy path decides then."""
    if counts.count.dtype.kind != "i" or previous.count.dtype.kind != "i":
        return None
    c = np.ascontiguousarray
    parts: list[tuple[np.ndarray, ...] | None] = [
        (c(x.row), c(x.succ), c(x.count)) for x in (previous, counts)
    ]
    if counts.has_prior:
        parts += [(c(x.prior_row), c(x.prior_succ), c(x.prior_value, dtype=np.float64))
                  for x in (previous, counts)]  # fmt: skip
    else:
        parts += [None, None]
    got = kernel.estimate(todo, n_new, *parts, int(check))
    if got is None:
        return None
    length, succ, prob, known = got
    return (
        np.frombuffer(length, dtype=np.int64), np.frombuffer(succ, dtype=np.int32),
        np.frombuffer(prob, dtype=np.float64), np.frombuffer(known, dtype=bool),
    )  # fmt: skip


def _same_space(previous: Counts, counts: Counts, check: bool = True) -> bool:
    """Same actions and initial state; ``counts``' states extend ``previous``' with the same
    labels (the label table may have grown at its end; the states and labels of the old
    states not compared when not ``check``: recorded, mdp/counts_lineage.py)."""
    n_old = previous.n_states
    if previous.actions != counts.actions or previous.initial != counts.initial:
        return False
    k = len(previous.label_sets)
    if counts.n_states < n_old or counts.label_sets[:k] != previous.label_sets:
        return False
    if not check:
        return True
    if not states_extend(counts.states, previous.states):
        return False
    return bool(np.array_equal(previous.label_of, np.asarray(counts.label_of)[:n_old]))


def _same_outside(
    old_row: np.ndarray,
    old_cols: tuple[np.ndarray, ...],
    new_row: np.ndarray,
    new_cols: tuple[np.ndarray, ...],
    rows: np.ndarray,
    kernel: Any = None,
    check: bool = True,
) -> np.ndarray | None:
    """Positions of the new COO entries in ``rows`` (sorted), if the entries of the other
    rows are the same in both COO arrays; else None. ``old_row`` is sorted (a previous
    estimate's counts); the new entries are then sorted too, without a pass over them: the
    blocks between the rows' segments equal the old blocks (sorted, rows strictly between),
    and each segment holds its row only. Compared stretch by stretch (``shift_blocks``:
    between the rows whose entry count changed), one vectorized compare per stretch and
    array; arrays that are the very objects of the previous counts are not compared."""
    lo_new, hi_new = np.searchsorted(new_row, rows), np.searchsorted(new_row, rows, "right")
    if not check:  # recorded equal outside the rows (mdp/counts_lineage.py): segments only
        if (hi_new < lo_new).any() or (lo_new[1:] < hi_new[:-1]).any():
            return None
        at = ranges(lo_new, hi_new)
        return at if np.array_equal(new_row[at], np.repeat(rows, hi_new - lo_new)) else None
    lo_old, hi_old = np.searchsorted(old_row, rows), np.searchsorted(old_row, rows, "right")
    ends_old = np.concatenate(([0], hi_old))
    ends_new = np.concatenate(([0], hi_new))
    starts_old = np.concatenate((lo_old, [old_row.shape[0]]))
    starts_new = np.concatenate((lo_new, [new_row.shape[0]]))
    if (starts_new < ends_new).any() or (hi_new < lo_new).any():
        return None  # not sorted: segments out of order
    if not np.array_equal(starts_new - ends_new, starts_old - ends_old):
        return None  # blocks of other lengths
    at = ranges(lo_new, hi_new)
    if not np.array_equal(new_row[at], np.repeat(rows, hi_new - lo_new)):
        return None
    pairs = list(zip((old_row, *old_cols), (new_row, *new_cols), strict=True))
    if all(old is new for old, new in pairs):
        return at  # the same arrays (an online model's unchanged parts): equal everywhere
    if kernel is not None:  # every stretch between the rows' segments, by memcmp
        same = all(
            kernel.equal_outside(np.ascontiguousarray(old), np.ascontiguousarray(new),
                                 lo_old, hi_old, lo_new, hi_new)
            for old, new in pairs if old is not new
        )  # fmt: skip
        return at if same else None
    a, b, c = shift_blocks(lo_old, hi_old, lo_new, hi_new, int(old_row.shape[0]))
    if few_stretches(len(a), int(old_row.shape[0])):
        # compare stretch by stretch; the differences must all lie in the rows' segments
        bad = [np.flatnonzero(old[lo:hi] != new[at_new : at_new + hi - lo]) + lo
               for lo, hi, at_new in zip(a, b, c, strict=True) if lo < hi
               for old, new in pairs if old is not new]  # fmt: skip
        if bad and not _inside(np.concatenate(bad), lo_old, hi_old):
            return None
    else:
        keep_old = np.ones(old_row.shape[0], dtype=bool)
        keep_new = np.ones(new_row.shape[0], dtype=bool)
        keep_old[ranges(lo_old, hi_old)] = False
        keep_new[ranges(lo_new, hi_new)] = False
        for old, new in pairs:
            if not np.array_equal(old[keep_old], new[keep_new]):
                return None
    return at


def _inside(where: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether every position of ``where`` lies in one of the segments [lo, hi) (sorted,
    disjoint)."""
    if not where.size:
        return True
    if not lo.size:
        return False
    seg = np.minimum(np.searchsorted(hi, where, side="right"), lo.size - 1)
    return bool((lo[seg] <= where).all() and (where < hi[seg]).all())


def _differing(old: MDP, new: MDP, rows: np.ndarray) -> np.ndarray:
    """The rows of ``rows`` (sorted) whose data differ between ``old`` and ``new`` (rows
    ``old`` lacks count as differing)."""
    n_old_rows = old.n_states * old.n_actions
    mine = rows[rows < n_old_rows]
    length_old = old.row_ptr[mine + 1] - old.row_ptr[mine]
    length_new = new.row_ptr[mine + 1] - new.row_ptr[mine]
    differs = (length_old != length_new) | (old.known[mine] != new.known[mine])
    same = np.flatnonzero(~differs)
    if same.size:
        rows_of = (old.row_ptr, old.succ, old.prob), (new.row_ptr, new.succ, new.prob)
        differs[same] = rows_differ(rows_of[0], mine[same], rows_of[1], mine[same])
    return np.concatenate([mine[differs], rows[rows >= n_old_rows]])
