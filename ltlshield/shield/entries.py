"""The runtime's compiled entries, kept as the table's arrays and compiled on first use.

A ``ShieldTable`` answers, per automaton state q and MDP state name, one compiled entry
``(allowed, allowed set, values, nexts, fallback, mask, doomed)`` (runtime.py's
``_Compiled``). Building those tuples for every product state up front cost ~1.5-2 µs per
state, more than the solve of a 10-step horizon (issue 14). So the decisions stay the arrays
synthesis (or the file) handed over (``shield.table.Table``) and ``LazyEntries`` compiles:

- an entry on the first lookup of its product state (a few numpy scalar reads, ~1 µs), kept
  in a per-q cache dict: a cursor's step is one lookup in that dict, as before;
- the per-q index ``{MDP state name: product index}`` after the first few lookups in that q
  (``SCANS_BEFORE_INDEX``, answered by C-level scans; then one ``dict(zip(...))``);
- a whole row at once (numpy gathers, ``tolist`` and ``dict(zip(...))``, no Python statement
  per state) when someone iterates its entries (``items``/``values``).

Entries with the same allowed list share one tuple, frozenset and read-only mask, whichever
way they were compiled. ``EntryRow`` is the read-only mapping view of one q that
``ShieldTable.entries[q]`` returns. Imports only numpy (the runtime's rule).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from ltlshield.mdp.appended import appended

__all__ = [
    "EntryRow",
    "LazyEntries",
    "label_classes_from_codes",
    "label_index_from_codes",
]

# Lookups per automaton state answered by scanning (O(states) in C, ~10 ns per state) before
# its index is built (O(states) dict inserts, ~0.2-0.4 µs each): a table that answers a few
# lookups (a loaded shield's reset, an online re-synthesis's rebind) builds no index at all.
SCANS_BEFORE_INDEX = 8
SORT_ROWS_ABOVE = 8  # more automaton states than this: one sort finds every row's positions
FEW_LABEL_SETS = 64  # up to this many distinct label sets: one scan per set instead of a sort
FEW_BY_MINIMUM = 4096  # up to this many values: first appearances by one unbuffered minimum


def _objects(items: Sequence[Any]) -> np.ndarray:
    """A 1-d object array holding ``items`` themselves (tuples and arrays are not unpacked)."""
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):  # one per distinct pattern or label: few
        out[i] = item
    return out


def label_index_from_codes(
    states: Sequence[str], label_of: np.ndarray, label_sets: Sequence[frozenset[str]]
) -> tuple[dict[str, int], list[frozenset[str]]]:
    """Per state its label class (0 = no label, then by first appearance in state order) and
    the classes' label sets: what the runtime derives from the ``labels`` mapping, from the
    MDP's label codes in bulk (codes naming equal sets share a class)."""
    of_state, sets = label_classes_from_codes(label_of, label_sets)
    return dict(zip(states, of_state.tolist(), strict=True)), sets


# The last answers of label_classes_from_codes, by identity of its arguments: an incremental
# re-synthesis builds a new runtime table from the same MDP label arrays (O(n) passes each).
_CLASSES: list[tuple[Any, Any, tuple[np.ndarray, list[frozenset[str]]]]] = []


def label_classes_from_codes(
    label_of: np.ndarray, label_sets: Sequence[frozenset[str]]
) -> tuple[np.ndarray, list[frozenset[str]]]:
    """The label class of every state (int64, in state order, read-only) and the classes'
    label sets, from the MDP's label codes (``label_index_from_codes`` without the
    per-state dict). The last two answers are kept by the arguments' identity (a model's
    arrays are not changed in place); codes that extend a kept answer's (states appended, label
    sets too: an online model) are classified from it, the appended states only."""
    grown = None
    for codes, sets, got in _CLASSES:
        if codes is label_of and sets is label_sets:
            return got[0], list(got[1])
        if grown is None:
            grown = _grown_classes(label_of, label_sets, codes, sets, got)
    of_state, classes = _label_classes_from_codes(label_of, label_sets) if grown is None else grown
    of_state.setflags(write=False)
    _CLASSES.insert(0, (label_of, label_sets, (of_state, classes)))
    del _CLASSES[2:]
    return of_state, list(classes)


def _label_classes_from_codes(
    label_of: np.ndarray, label_sets: Sequence[frozenset[str]]
) -> tuple[np.ndarray, list[frozenset[str]]]:
    set_ids: dict[frozenset[str], int] = {frozenset(): 0}
    code_set = np.asarray(
        [set_ids.setdefault(frozenset(ls), len(set_ids)) for ls in label_sets], dtype=np.int64
    )
    codes = np.asarray(label_of, dtype=np.int64)
    per_state = code_set[codes] if codes.size else code_set[:0]
    sets_by_id = list(set_ids)
    present, first = _first_appearances(per_state, len(sets_by_id))
    order = present[np.argsort(first, kind="stable")]
    order = order[order != 0]
    cls = np.zeros(len(sets_by_id), dtype=np.int64)
    cls[order] = np.arange(1, order.size + 1)
    return cls[per_state], [frozenset(), *(sets_by_id[int(i)] for i in order)]


def _grown_classes(
    label_of: np.ndarray,
    label_sets: Sequence[frozenset[str]],
    codes: np.ndarray,
    sets: Sequence[frozenset[str]],
    got: tuple[np.ndarray, list[frozenset[str]]],
) -> tuple[np.ndarray, list[frozenset[str]]] | None:
    """``_label_classes_from_codes(label_of, label_sets)`` from the kept answer ``got`` of
    (``codes``, ``sets``) when ``label_of`` starts with ``codes`` and ``label_sets`` with
    ``sets``; else None. Classes go by first appearance, so the kept states keep theirs and
    label sets first met among the appended states follow in their order of appearance."""
    k, n_sets = int(codes.shape[0]), len(sets)
    label_of = np.asarray(label_of)
    if label_of.ndim != 1 or label_of.shape[0] < k or len(label_sets) < n_sets:
        return None
    if tuple(label_sets[:n_sets]) != tuple(sets) or not np.array_equal(label_of[:k], codes):
        return None
    of_state, classes = got
    classes = list(classes)
    tail = np.asarray(label_of[k:], dtype=np.int64)
    if not tail.size:
        return of_state, classes
    index = {ls: i for i, ls in enumerate(classes)}
    code_class = np.zeros(len(label_sets), dtype=np.int64)
    present, first = _first_appearances(tail, len(label_sets))
    for code in present[np.argsort(first, kind="stable")].tolist():  # distinct sets: few
        ls = frozenset(label_sets[code])
        cls = index.get(ls)
        if cls is None:
            cls = index[ls] = len(classes)
            classes.append(ls)
        code_class[code] = cls
    return appended(of_state, code_class[tail]), classes  # (the kept prefix: in place)


def _first_appearances(values: np.ndarray, n_values: int) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values of ``values`` (ints in [0, n_values)) and where each first appears:
    ``np.unique(values, return_index=True)``, by a count and one scan per value when there are
    few (label sets are: no sort of a 10^6-state array)."""
    if values.shape[0] <= FEW_BY_MINIMUM:  # (an online table's appended states)
        first = np.full(n_values, values.shape[0], dtype=np.int64)
        np.minimum.at(first, values, np.arange(values.shape[0], dtype=np.int64))
        present = (first < values.shape[0]).nonzero()[0]
        return present, first[present]
    if n_values > FEW_LABEL_SETS:
        return np.unique(values, return_index=True)
    present = np.flatnonzero(np.bincount(values, minlength=n_values))
    first = np.array([int(np.argmax(values == v)) for v in present.tolist()], dtype=np.int64)
    return present, first


RECENT_STATES = 1024  # the state names a scan searches first (the newest: at the end)

# The per-q indexes of the newest LazyEntries, with the arrays they were built from (state
# names, s_of, q_of): a table made over the very same arrays (an online shield's re-tabled
# table: the same product, the document head reused) shares them, so its rebind's lookup is
# one dict get instead of a scan of the names (~0.05-0.15 ms at 7 400 states) and its
# indexes are not built again. The same objects give the same indexes; only one set is kept.
_SHARED: list[tuple[Sequence[str], np.ndarray, np.ndarray, list[dict[str, int] | None]]] = []


def _shared_index(
    names: Sequence[str], s_of: np.ndarray, q_of: np.ndarray, n_q: int
) -> list[dict[str, int] | None]:
    """The per-q index list of a new LazyEntries: the newest one's (``_SHARED``) when made
    over the same names, ``s_of`` and ``q_of`` objects (shared: either one's builds serve
    both), else a new empty one, kept as the newest."""
    if _SHARED:
        last_names, last_s, last_q, kept = _SHARED[0]
        if names is last_names and s_of is last_s and q_of is last_q and len(kept) == n_q:
            return kept
    index: list[dict[str, int] | None] = [None] * n_q
    _SHARED[:] = [(names, s_of, q_of, index)]
    return index


def _index_recent_first(names: Sequence[str], name: str) -> int | None:
    """``names.index(name)`` (None if absent), the last ``RECENT_STATES`` names searched
    first (C-level scans; each name searched once)."""
    split = max(len(names) - RECENT_STATES, 0)
    index = names.index
    try:
        return index(name, split)
    except ValueError:
        pass
    try:
        return index(name, 0, split)
    except ValueError:
        return None


class LazyEntries:
    """Every product state's compiled entry, compiled from ``table``'s arrays on first use.

    ``table``: a ``shield.table.Table``; ``state_class[s]``: MDP state s's label class (the
    index into ``nexts_of[q]`` and ``doomed_of[q]``); ``mask_of(allowed)``: the read-only
    bool mask of an allowed list. ``caches[q]`` holds the entries of q compiled so far
    (cursors read it directly: their step is one lookup there); ``get`` compiles the rest.
    """

    __slots__ = (
        "_doomed_of",
        "_fallback",
        "_index",
        "_masks",
        "_names",
        "_nexts_of",
        "_pattern_of",
        "_positions",
        "_q_of",
        "_ranked",
        "_s_of",
        "_scans",
        "_sets",
        "_state_class",
        "_values",
        "caches",
        "full",
        "rows",
        "sizes",
    )

    def __init__(
        self,
        table: Any,
        n_q: int,
        state_class: np.ndarray,
        nexts_of: list[list[dict[str, int]]],
        doomed_of: list[list[bool]],
        mask_of: Callable[[Sequence[str]], np.ndarray],
    ) -> None:
        ranked = [tuple(p) for p in table.patterns]
        self._ranked, self._sets = ranked, [frozenset(p) for p in ranked]
        self._masks = [mask_of(p) for p in ranked]
        self._names: Sequence[str] = table.state_names
        self._s_of = np.asarray(table.s_of)
        self._q_of = np.asarray(table.q_of)
        self._pattern_of = np.asarray(table.pattern_of)
        self._values = np.asarray(table.values)
        self._fallback = np.asarray(table.fallback, dtype=bool)
        self._state_class = state_class
        self._nexts_of, self._doomed_of = nexts_of, doomed_of
        self.sizes: list[int] = (
            [int(self._q_of.shape[0])]  # (one automaton state: every product state's q is 0)
            if n_q == 1
            else np.bincount(self._q_of, minlength=n_q).tolist()[:n_q]
        )
        self.caches: list[dict[str, Any]] = [{} for _ in range(n_q)]
        self.full = [False] * n_q  # caches[q] holds every entry of q, in product order
        self._index: list[dict[str, int] | None] = _shared_index(
            self._names, self._s_of, self._q_of, n_q
        )
        self._scans = [0] * n_q  # lookups answered by a scan, before q's index is built
        self._positions: list[np.ndarray] | None = None
        self.rows = [EntryRow(self, q) for q in range(n_q)]

    # ------------------------------------------------------------------ lookups

    def get(self, q: int, name: str) -> Any:
        """The entry of (name, q), compiled now if it was not yet; None when not covered."""
        entry = self.caches[q].get(name)
        if entry is not None:
            return entry
        index = self._index[q]
        if index is None and self._scans[q] < SCANS_BEFORE_INDEX:
            self._scans[q] += 1
            p = self._scan(q, name)
        else:
            p = self.index(q).get(name)
        if p is None:
            return None
        entry = self._compile(q, p)
        self.caches[q][name] = entry
        return entry

    def carried(self, q: int, name: str, other: LazyEntries) -> bool:
        """Compile the entry of (name, q) into ``caches[q]`` from the product index an earlier
        table's entries (``other``) have for it, when ``other``'s index of q is built and that
        product state is (name, q) here too (a product state is one pair, so it is the one
        ``get`` finds): an online shield's rebind onto a grown table, whose index is not
        built yet, without scanning the state names. False (nothing done) otherwise."""
        if not 0 <= q < len(self.caches) or name in self.caches[q]:
            return False
        index = other._index[q] if q < len(other._index) else None
        p = None if index is None else index.get(name)
        if p is None or p >= self._s_of.shape[0] or self._q_of.item(p) != q:
            return False
        s = self._s_of.item(p)
        if s >= len(self._names) or self._names[s] != name:
            return False
        self.caches[q][name] = self._compile(q, p)
        return True

    def index(self, q: int) -> dict[str, int]:
        """``{MDP state name: product index}`` of q (built on its first use)."""
        index = self._index[q]
        if index is None:
            at = self.positions(q)
            index = dict(zip(self.names_at(at), at.tolist(), strict=True))
            self._index[q] = index
        return index

    def _scan(self, q: int, name: str) -> int | None:
        """The product index of (name, q) without the row's index: a C-level scan of the
        state names (the last ``RECENT_STATES`` first: an online shield's rebind looks up the
        state just found, appended at the end) and one vectorized compare over the product's
        states (no per-q positions: a re-synthesis's table answers a lookup or two)."""
        s = _index_recent_first(self._names, name)
        if s is None:
            return None
        hit = np.flatnonzero(self._s_of == s)
        if hit.size > 1 or (hit.size and self._q_of.item(int(hit[0])) != q):
            hit = hit[self._q_of[hit] == q]
        return int(hit[0]) if hit.size else None

    def positions(self, q: int) -> np.ndarray:
        """The product indices of q's states, in product order."""
        if self._positions is None:
            n_q = len(self.caches)
            if n_q > SORT_ROWS_ABOVE:
                order = np.argsort(self._q_of, kind="stable")
                bounds = np.searchsorted(self._q_of[order], np.arange(n_q + 1)).tolist()
                self._positions = [order[bounds[i] : bounds[i + 1]] for i in range(n_q)]
            else:
                self._positions = [np.flatnonzero(self._q_of == i) for i in range(n_q)]
        return self._positions[q]

    def names_at(self, at: np.ndarray) -> list[str]:
        """The MDP state names of the product states ``at``."""
        return list(map(self._names.__getitem__, self._s_of[at].tolist()))  # C-level

    def _compile(self, q: int, p: int) -> Any:
        s = self._s_of.item(p)  # .item: a Python int, no numpy scalar in between
        k = self._pattern_of.item(p)
        c = self._state_class.item(s)
        return (
            self._ranked[k], self._sets[k], self._values[p].tolist(), self._nexts_of[q][c],
            self._fallback.item(p), self._masks[k], self._doomed_of[q][c],
        )  # fmt: skip

    def complete(self, q: int) -> dict[str, Any]:
        """Every entry of q compiled (in bulk), in product order: ``caches[q]`` from now on.
        Entries compiled before are kept (same objects), in their product-order place."""
        if self.full[q]:
            return self.caches[q]
        paused = gc.isenabled()
        gc.disable()  # many new tuples: the cyclic collector would rescan them over and over
        try:
            row = self._bulk(q)
        finally:
            if paused:
                gc.enable()
        row.update(self.caches[q])
        self.caches[q] = row  # cursors index the list on every step: they see the new dict
        self.full[q] = True
        return row

    def _bulk(self, q: int) -> dict[str, Any]:
        at = self.positions(q)
        s = self._s_of[at]
        k = self._pattern_of[at]
        cls = self._state_class[s]
        nexts = _objects(self._nexts_of[q])[cls].tolist()
        doomed = np.asarray(self._doomed_of[q], dtype=bool)[cls].tolist()
        columns = zip(
            _objects(self._ranked)[k].tolist(),
            _objects(self._sets)[k].tolist(),
            self._values[at].tolist(),
            nexts,
            self._fallback[at].tolist(),
            _objects(self._masks)[k].tolist(),
            doomed,
            strict=True,
        )
        return dict(zip(self.names_at(at), columns, strict=True))


class EntryRow(Mapping[str, Any]):
    """``ShieldTable.entries[q]``: the read-only mapping {MDP state name: compiled entry} of
    automaton state q, in product order. A lookup compiles one entry; iterating the entries
    (``items``, ``values``) compiles the whole row in bulk; the names alone need neither."""

    __slots__ = ("_entries", "_q")

    def __init__(self, entries: LazyEntries, q: int) -> None:
        self._entries = entries
        self._q = q

    def get(self, name: str, default: Any = None) -> Any:
        entry = self._entries.caches[self._q].get(name)  # compiled already: the common case
        if entry is None:
            entry = self._entries.get(self._q, name)
        return default if entry is None else entry

    def __getitem__(self, name: str) -> Any:
        entry = self._entries.get(self._q, name)
        if entry is None:
            raise KeyError(name)
        return entry

    def __contains__(self, name: object) -> bool:
        return self.get(name) is not None  # type: ignore[arg-type]

    def __len__(self) -> int:
        return self._entries.sizes[self._q]

    def __iter__(self) -> Iterator[str]:
        entries = self._entries
        if entries.full[self._q]:
            return iter(entries.caches[self._q])
        return iter(entries.names_at(entries.positions(self._q)))

    def items(self) -> Any:
        return self._entries.complete(self._q).items()

    def values(self) -> Any:
        return self._entries.complete(self._q).values()

    def __repr__(self) -> str:
        return f"EntryRow(q={self._q}, {len(self)} states)"
