"""The product after some MDP rows changed, from the previous product: only the product rows
built from those rows are rewritten, and the product grows by the states they newly reach.

``build_product`` on the new MDP would give the same product states (as (s, q) pairs), the
same rows and the same entries (in each row the MDP row's order) -- only numbered in
breadth-first order. Here the previous states keep their indices and the states found now
(new MDP states, or (s', q) pairs a changed row reaches first) are appended, discovered
breadth-first from the changed rows, with the restart states of ``restarts=True``. That is
the product of the new MDP as long as no state of the previous product became unreachable,
which holds when no changed row lost a successor (an online shield's counts only grow);
otherwise ``update_product`` returns None and the caller builds the product again.

The changed product states (a row whose known flag or entries differ, or new) are returned
with the product: they seed the warm value updates (solve/warm.py, solve/incremental.py),
the region update (solve/region_update.py) and the table's rewrite.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.automata.safety import SINK
from ltlshield.mdp.appended import appended
from ltlshield.mdp.csr import distinct, entries_of_rows, member, ranges
from ltlshield.mdp.model import MDP
from ltlshield.mdp.splice import splice_rows
from ltlshield.product import ProductMDP, letter_table

__all__ = ["ProductUpdate", "update_product"]


@dataclass(frozen=True)
class ProductUpdate:
    """The new product, how many of its first states are the previous product's (same
    indices), the changed states (bool[n]: a row differs, or new), the previous states with
    a row enabled now that was not (``opened``, bool[n]) and the transitions the previous
    product lacked (``added``: successor state, product row; for the reverse graph)."""

    product: ProductMDP
    n_old: int
    changed: np.ndarray
    opened: np.ndarray
    added: tuple[np.ndarray, np.ndarray]


def update_product(
    previous: ProductMDP,
    mdp: MDP,
    changed_rows: np.ndarray,
    *,
    action_props: Mapping[str, frozenset[str]] | None = None,
    restarts: bool = True,
    starts: np.ndarray | None = None,
    kernel: Any = None,
) -> ProductUpdate | None:
    """``build_product(previous.automaton, mdp, restarts=restarts, ...)`` up to the numbering
    of new states (module docstring), given that ``previous`` was built that way from an MDP
    that differs from ``mdp`` only in ``changed_rows`` (sorted MDP rows; rows of appended MDP
    states included). ``starts``: MDP states added to the start states (their (s, q0) are
    appended to ``initial_states``). None if a changed row lost a successor. ``kernel``: the
    compiled searches (``solve.native.growth()``, handed in by the caller: this layer does not
    import the solver's) expand the new states in one call, or None (numpy)."""
    n_a, aut = mdp.n_actions, previous.automaton
    n_q = max(aut.n_states, 1)
    table = _letters(aut, mdp, action_props)
    table = table.reshape(-1, n_a)  # row q * n_labels + label
    n_labels = table.shape[0] // n_q
    rows = np.asarray(changed_rows, dtype=np.int64)
    old_rows, old_mdp_rows = _owned_rows(previous, mdp, rows, n_q, kernel)
    if old_rows.size > 1 and not bool((old_rows[1:] > old_rows[:-1]).all()):
        # in product row order (found in key order): the rewrites are spliced in that order,
        # and the new states' numbering does not depend on it (each lookup numbers its
        # unseen keys in key order)
        order = np.argsort(old_rows, kind="stable")
        old_rows, old_mdp_rows = old_rows[order], old_mdp_rows[order]
    grow = _Growth(previous, mdp, table, n_q, n_labels, restarts, kernel)
    old = _old_rows(previous, grow, old_rows, old_mdp_rows, kernel)
    if old is None:
        return None
    succ_old, prob_old, len_old, known_old, fresh_old = old
    start_idx = previous.initial_states
    if starts is not None and len(starts):
        start_idx = _with_starts(grow, start_idx, starts, n_q, aut.initial)
    grow.expand()
    n_old, n_new = previous.n_states, grow.n
    len_before = previous.row_ptr[old_rows + 1] - previous.row_ptr[old_rows]
    if n_new == n_old and np.array_equal(len_before, len_old):
        same = _same_graph(previous, mdp, old_rows, succ_old, prob_old, known_old, start_idx)
        if same is not None:
            return same
    new_rows = np.arange(n_old * n_a, n_new * n_a, dtype=np.int64)
    succ_new, prob_new, len_new, known_new = grow.new_rows()
    changed = np.zeros(n_new, dtype=bool)
    changed[n_old:] = True
    opened = np.zeros(n_new, dtype=bool)
    if old_rows.size:
        row_ptr, (succ, prob) = splice_rows(
            previous.row_ptr, [previous.succ, previous.prob],
            np.concatenate([old_rows, new_rows]), np.concatenate([len_old, len_new]),
            [np.concatenate([succ_old, succ_new]), np.concatenate([prob_old, prob_new])],
            n_new * n_a, kernel,
        )  # fmt: skip
        known = np.concatenate([previous.known, known_new])
        known[old_rows] = known_old
        row_changed = (known_old != previous.known[old_rows]) | (len_old > 0) | (len_before > 0)
        changed[old_rows[row_changed] // n_a] = True
        opened[old_rows[(len_old > 0) & (len_before == 0)] // n_a] = True
    else:  # only new states' rows (a new layout): appended, grown in place when they can
        row_ptr, (succ, prob) = splice_rows(
            previous.row_ptr, [previous.succ, previous.prob], new_rows, len_new,
            [succ_new, prob_new], n_new * n_a, kernel,
        )  # fmt: skip
        known = appended(previous.known, known_new)
    keys_new = grow.new_keys()
    sorted_keys, sorted_index = _sorted_keys(previous, keys_new)
    product = ProductMDP(
        mdp=mdp, automaton=aut,
        s_of=appended(previous.s_of, keys_new // n_q),
        q_of=appended(previous.q_of, keys_new % n_q),
        initial=previous.initial, initial_states=start_idx,
        next_q=appended(previous.next_q, grow.new_next_q()), known=known,
        row_ptr=row_ptr, succ=succ, prob=prob, sorted_keys=sorted_keys,
        sorted_index=sorted_index,
    )  # fmt: skip
    added = _added(old_rows, fresh_old, succ_old, len_old, succ_new, len_new, new_rows)
    return ProductUpdate(product, n_old, changed, opened, added)


# The last answers of _letters, by the automaton's identity and equal letters: every update
# of an online shield's product asks the same table (~0.06 ms to build at MiniGrid's sizes).
_LETTERS: list[tuple[tuple[Any, ...], np.ndarray]] = []


def _letters(aut: Any, mdp: MDP, action_props: Mapping[str, frozenset[str]] | None) -> np.ndarray:
    """``letter_table(aut, mdp, action_props)`` as a contiguous read-only int32 array."""
    key = (tuple(mdp.label_sets), tuple(mdp.actions),
           None if action_props is None else dict(action_props))  # fmt: skip
    for (kept_aut, *kept_key), table in _LETTERS:
        if kept_aut is aut and tuple(kept_key) == key:
            return table
    table = np.ascontiguousarray(letter_table(aut, mdp, action_props), dtype=np.int32)
    table.setflags(write=False)
    _LETTERS.insert(0, ((aut, *key), table))
    del _LETTERS[2:]
    return table


def _with_starts(
    grow: _Growth, start_idx: np.ndarray, starts: np.ndarray, n_q: int, q0: int
) -> np.ndarray:
    """``start_idx`` followed by the product states (s, ``q0``) of the MDP states ``starts``
    it lacks (indexed by ``grow`` when unseen; in first-occurrence order). One start state
    (an online shield's new layout: its first state, new to the MDP) by scalar steps, the
    same index as the vectorized ``lookup`` and ``member`` path (~25 small array calls)."""
    keys = np.asarray(starts, dtype=np.int64) * n_q + q0
    once = np.fromiter(dict.fromkeys(keys.tolist()), np.int64)  # (few: first occurrences)
    if once.size == 1:
        idx = grow.lookup_one(int(once[0]))
        # (an index past the previous product's states cannot be among its start states)
        if idx < grow.previous.n_states and bool((start_idx == idx).any()):
            return start_idx
        return np.concatenate([start_idx, np.array([idx], dtype=start_idx.dtype)])
    found_starts = grow.lookup(once)
    fresh = found_starts[~member(found_starts, start_idx)]
    return np.concatenate([start_idx, fresh.astype(start_idx.dtype)])


def _same_graph(
    previous: ProductMDP,
    mdp: MDP,
    rows: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
    known: np.ndarray,
    starts: np.ndarray,
) -> ProductUpdate | None:
    """When the rewritten rows have their previous successors (only probabilities moved):
    the previous product sharing every array but ``prob`` (and ``known``, unchanged then);
    None otherwise."""
    pos, _ = entries_of_rows(previous.row_ptr, rows)
    if not np.array_equal(previous.succ[pos], succ) or not np.array_equal(
        previous.known[rows], known
    ):
        return None
    new_prob = previous.prob.copy()
    new_prob[pos] = prob
    product = dataclasses.replace(previous, mdp=mdp, prob=new_prob)
    changed = np.zeros(previous.n_states, dtype=bool)
    moved = previous.prob[pos].view(np.int64) != prob.view(np.int64)
    owner = np.repeat(rows, previous.row_ptr[rows + 1] - previous.row_ptr[rows])
    changed[owner[moved] // previous.n_actions] = True
    if not np.array_equal(starts, previous.initial_states):
        product = dataclasses.replace(product, initial_states=starts)
    z = np.zeros(0, dtype=np.int64)
    return ProductUpdate(product, previous.n_states, changed, np.zeros_like(changed), (z, z))


def _sorted_keys(previous: ProductMDP, keys_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``previous``'s sorted keys and their product indices with the appended states' keys
    ``keys_new`` (numbered from ``previous.n_states`` on, in that order) merged in."""
    order = np.argsort(keys_new, kind="stable")
    index_new = (previous.n_states + order).astype(previous.sorted_index.dtype)
    old_keys = previous.sorted_keys
    if not keys_new.size or not old_keys.size or int(keys_new.min()) > int(old_keys[-1]):
        # (new MDP states only, the usual case: their keys follow every previous key)
        return appended(old_keys, keys_new[order]), appended(previous.sorted_index, index_new)
    pos = np.searchsorted(old_keys, keys_new)[order]
    return (np.insert(old_keys, pos, keys_new[order]),
            np.insert(previous.sorted_index, pos, index_new))  # fmt: skip


def _empty(dtype: Any) -> np.ndarray:
    out = np.zeros(0, dtype=dtype)
    out.flags.writeable = False
    return out


# the old part of an update that rewrites no previous row: successors, probabilities,
# lengths, known flags and the entries' "new transition" flags, all empty
_NO_OLD_ROWS = (_empty(np.int32), _empty(np.float64), _empty(np.int64), _empty(bool),
                _empty(bool))  # fmt: skip


def _old_rows(
    previous: ProductMDP, grow: _Growth, rows: np.ndarray, mdp_rows: np.ndarray, kernel: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The rewrites of the previous product's ``rows`` (built from ``mdp_rows``): their
    successors, probabilities, lengths, known flags and per entry whether it is a new
    transition (``_row_news``); None if a row lost a successor. No array operation when
    there are none (a new layout's update: only new states' rows)."""
    if not rows.size:
        return _NO_OLD_ROWS
    found = grow.rows(mdp_rows, previous.next_q[rows].astype(np.int64))
    if found is None:
        return None
    kept, fresh = _row_news(previous, rows, found[0], found[2], kernel)
    return (*found, fresh) if kept else None


def _added(
    old_rows: np.ndarray,
    fresh: np.ndarray,
    succ_old: np.ndarray,
    len_old: np.ndarray,
    succ_new: np.ndarray,
    len_new: np.ndarray,
    new_rows: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(successor, row) of the transitions the previous product lacked: the rewritten rows'
    ``fresh`` entries (``_row_news``) and every entry of the new states' rows."""
    if not old_rows.size:
        return succ_new.astype(np.int64), np.repeat(new_rows, len_new)
    owner = np.repeat(old_rows, len_old)
    targets = np.concatenate([succ_old[fresh], succ_new]).astype(np.int64)
    rows = np.concatenate([owner[fresh], np.repeat(new_rows, len_new)])
    return targets, rows


SHORT_ROW = 64  # row_news compares rows pairwise: rows up to this long go to it


def _owned_rows(
    previous: ProductMDP, mdp: MDP, rows: np.ndarray, n_q: int, kernel: Any
) -> tuple[np.ndarray, np.ndarray]:
    """The previous product's rows built from a changed MDP row of ``rows`` (sorted), and
    those MDP rows: per MDP state its product states in key order (``kernel.owned_rows``
    when given: the same rows)."""
    n_a = mdp.n_actions
    if kernel is not None and previous.sorted_keys.dtype == np.int64:
        got = kernel.owned_rows(
            rows, n_a, n_q, previous.sorted_keys, np.ascontiguousarray(previous.sorted_index),
            previous.n_states,
        )  # fmt: skip
        return np.frombuffer(got[0], dtype=np.int64), np.frombuffer(got[1], dtype=np.int64)
    mdp_states = distinct(rows // n_a)
    lo = np.searchsorted(previous.sorted_keys, mdp_states * n_q)
    hi = np.searchsorted(previous.sorted_keys, (mdp_states + 1) * n_q)
    owners = previous.sorted_index[ranges(lo, hi)].astype(np.int64)  # product states
    hit = np.zeros(mdp.n_states * n_a, dtype=bool)
    hit[rows] = True
    cand = (owners[:, None] * n_a + np.arange(n_a)).ravel()
    mdp_row = (previous.s_of[owners].astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    keep = hit[mdp_row]
    return cand[keep], mdp_row[keep]


def _row_news(
    previous: ProductMDP, rows: np.ndarray, succ: np.ndarray, length: np.ndarray, kernel: Any
) -> tuple[bool, np.ndarray]:
    """Whether every previous successor of the rewritten ``rows`` is still one (new
    successors ``succ``, ``length`` per row), and per new entry whether its successor is new
    to its row (``kernel.row_news`` when given and the rows are short: the same answers)."""
    ptr = previous.row_ptr
    before = ptr[rows + 1] - ptr[rows]
    short = not rows.size or max(int(before.max()), int(length.max())) <= SHORT_ROW
    if kernel is not None and short and ptr.dtype == np.int64:
        kept, fresh = kernel.row_news(ptr, np.ascontiguousarray(previous.succ), rows,
                                      np.ascontiguousarray(succ), length)  # fmt: skip
        return bool(kept), np.frombuffer(fresh, dtype=bool)
    pos, n = entries_of_rows(ptr, rows)
    big = np.int64(2) ** 32
    old_keys = np.repeat(np.arange(rows.size, dtype=np.int64), n) * big + previous.succ[pos]
    new_keys = np.repeat(np.arange(rows.size, dtype=np.int64), length) * big + succ
    return bool(member(old_keys, new_keys).all()), ~member(new_keys, old_keys)


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a)


class _Growth:
    """The rows of changed MDP rows and of the product states found from them, breadth-first
    (the new states' keys in discovery order, indexed from the previous product's size).

    New product states of MDP states the previous product lacks (appended MDP states: an
    online shield's new layout) are indexed in a dense window over their keys (its size the
    new MDP states times the automaton states: the new part only); new pairs of previous MDP
    states (rare) in a small sorted array."""

    def __init__(
        self,
        previous: ProductMDP,
        mdp: MDP,
        table: np.ndarray,
        n_q: int,
        n_labels: int,
        restarts: bool,
        kernel: Any = None,
    ) -> None:
        self.previous, self.mdp, self.table, self.kernel = previous, mdp, table, kernel
        self.n_q, self.n_labels, self.restarts = n_q, n_labels, restarts
        self.n = previous.n_states
        self.keys: list[np.ndarray] = []  # new keys, per discovery round
        self.base = np.int64(previous.mdp.n_states) * n_q  # first key of an appended MDP state
        self.window = np.full(int(mdp.n_states * n_q - self.base), -1, dtype=np.int64)
        self.old_keys = np.zeros(0, dtype=np.int64)  # new pairs of previous MDP states, sorted
        self.old_index = np.zeros(0, dtype=np.int64)  # their product indices
        self.found: list[np.ndarray] = []  # keys indexed since the last round, in index order
        self.pieces: list[tuple[np.ndarray, ...]] = []  # per expanded frontier: row data

    def _index(self, fresh: np.ndarray) -> np.ndarray:
        """Product indices for ``fresh`` (sorted distinct unseen keys), appended."""
        idx = np.arange(self.n, self.n + fresh.size, dtype=np.int64)
        self.n += fresh.size
        self.found.append(fresh)
        return idx

    def _lookup_old(self, keys: np.ndarray) -> np.ndarray:
        """``lookup`` for keys of previous MDP states."""
        out = self.previous.index_of_keys(keys)
        miss = out < 0
        if not miss.any():
            return out
        want = keys[miss]
        hit = np.zeros(want.size, dtype=bool)
        if self.old_keys.size:
            pos = np.minimum(np.searchsorted(self.old_keys, want), self.old_keys.size - 1)
            hit = self.old_keys[pos] == want
        if not hit.all():
            fresh = distinct(want[~hit])
            merged = np.concatenate([self.old_keys, fresh])
            order = np.argsort(merged, kind="stable")
            self.old_keys = merged[order]
            self.old_index = np.concatenate([self.old_index, self._index(fresh)])[order]
        out[miss] = self.old_index[np.searchsorted(self.old_keys, want)]
        return out

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Product indices of ``keys`` (int64), indexing the unseen ones (in key order)."""
        tail = keys >= self.base
        if not tail.any():
            return self._lookup_old(keys)
        out = np.empty(keys.size, dtype=np.int64)
        head = ~tail
        if head.any():  # first: their keys are smaller (the numbering follows key order)
            out[head] = self._lookup_old(keys[head])
        local = keys[tail] - self.base
        idx = self.window[local]
        miss = idx < 0
        if miss.any():
            fresh = distinct(local[miss])
            self.window[fresh] = self._index(fresh + self.base)
            idx = self.window[local]
        out[tail] = idx
        return out

    def lookup_one(self, key: int) -> int:
        """``lookup`` of the one key ``key``: the window read and written by scalar steps for
        an appended MDP state's key (the same index, the same ``found``)."""
        if key < self.base:
            return int(self.lookup(np.array([key], dtype=np.int64))[0])
        local = key - int(self.base)
        idx = int(self.window[local])
        if idx < 0:
            idx = self.n
            self.window[local] = idx
            self.n += 1
            self.found.append(np.array([key], dtype=np.int64))
        return idx

    def rows(
        self, mdp_rows: np.ndarray, next_q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Successors (product indices), probabilities, lengths and known flags of product
        rows built from ``mdp_rows`` with automaton successors ``next_q``."""
        mdp = self.mdp
        known = mdp.known[mdp_rows]
        live = known & (next_q != SINK)
        pos, length = entries_of_rows(mdp.row_ptr, mdp_rows[live])
        lengths = np.zeros(mdp_rows.size, dtype=np.int64)
        lengths[live] = length
        s2 = mdp.succ[pos].astype(np.int64)
        keys = s2 * self.n_q + np.repeat(next_q[live], length)
        succ = self.lookup(keys).astype(np.int32)
        if self.restarts:
            dead = mdp_rows[known & (next_q == SINK)]
            if dead.size:
                d_pos, _ = entries_of_rows(mdp.row_ptr, dead)
                q0 = self.previous.automaton.initial
                self.lookup(distinct(mdp.succ[d_pos].astype(np.int64)) * self.n_q + q0)
        return succ, mdp.prob[pos].astype(np.float64, copy=False), lengths, known

    def expand(self) -> None:
        """Rows of every new state, breadth-first until no new state is found (by the compiled
        ``kernel.grow`` when given: the same numbering and rows)."""
        n_a = self.mdp.n_actions
        if self.found and self._expand_compiled():
            return
        while self.found:
            keys = np.concatenate(self.found) if len(self.found) > 1 else self.found[0]
            self.found = []
            self.keys.append(keys)
            s, q = keys // self.n_q, keys % self.n_q
            letters = q * self.n_labels + self.mdp.label_of[s].astype(np.int64)
            next_q = self.table[letters].astype(np.int64).ravel()
            mdp_rows = (s[:, None] * n_a + np.arange(n_a)).ravel()
            found = self.rows(mdp_rows, next_q)
            assert found is not None
            self.pieces.append((*found, next_q))

    def _expand_compiled(self) -> bool:
        """``expand`` by ``kernel.grow`` (False: no kernel, or a new pair of a previous MDP
        state met, which only the numpy path indexes; nothing changed then)."""
        kernel = self.kernel
        if kernel is None:
            return False
        mdp, previous = self.mdp, self.previous
        front = np.concatenate(self.found) if len(self.found) > 1 else self.found[0]
        window = self.window.copy()
        got = kernel.grow(
            np.ascontiguousarray(front, dtype=np.int64), self.n, _c(mdp.row_ptr), _c(mdp.succ),
            np.ascontiguousarray(mdp.prob, dtype=np.float64), _c(mdp.known), _c(mdp.label_of),
            self.table.reshape(-1), self.n_q, self.n_labels, mdp.n_actions, int(self.base),
            window, previous.sorted_keys, previous.sorted_index, self.old_keys,
            self.old_index, int(self.restarts), int(previous.automaton.initial),
        )  # fmt: skip
        if got is None:
            return False
        n, keys, next_q, known, lengths, succ, prob = got
        self.n, self.window, self.found = n, window, []
        self.keys.append(np.frombuffer(keys, dtype=np.int64))
        self.pieces.append((
            np.frombuffer(succ, dtype=np.int32), np.frombuffer(prob, dtype=np.float64),
            np.frombuffer(lengths, dtype=np.int64), np.frombuffer(known, dtype=bool),
            np.frombuffer(next_q, dtype=np.int64),
        ))  # fmt: skip
        return True

    def new_keys(self) -> np.ndarray:
        return np.concatenate(self.keys) if self.keys else np.zeros(0, dtype=np.int64)

    def new_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The new states' rows (in product order): successors, probabilities, lengths,
        known flags."""
        if not self.pieces:
            z = np.zeros(0, dtype=np.int64)
            return z.astype(np.int32), z.astype(np.float64), z, z.astype(bool)
        cols = list(zip(*self.pieces, strict=True))
        return (
            np.concatenate(cols[0]), np.concatenate(cols[1]), np.concatenate(cols[2]),
            np.concatenate(cols[3]),
        )  # fmt: skip

    def new_next_q(self) -> np.ndarray:
        if not self.pieces:
            return np.zeros(0, dtype=np.int32)
        return np.concatenate([p[4] for p in self.pieces]).astype(np.int32)
