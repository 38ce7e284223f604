"""What an online shield knows of the environment: states found online, labels, prior, counts.

``OnlineModel`` is a base of ``OnlineShield`` (shield/online.py): the states met so far (any
hashable, named by ``str()``) with their labels from ``labels(state)``, the prior's
pseudo-counts per row (from a ``Counts`` or a prior function, whose rows may name further
states), the count store of observations, and the ``Counts`` value synthesis estimates from
(Eq. 7: prior + observations, the unknown-row rule for rows nothing is known about).

**Kept incrementally** (issue 14: a re-synthesis after k new rows costs O(k) Python work plus
numpy copies): the prior's pseudo-counts as canonical COO arrays, extended by the rows of
states added since (prior rows belong to the state that was new when they were made), and the
observations as canonical COO arrays in which only the rows the store reports changed
(``pop_changed``, plus the rows ``record`` saw) are re-read. ``counts()`` and
``row_estimates(rows)`` (the new estimates of some rows, for the skip test) read those arrays.
With the default ``CellCounts`` store, while every change came through ``record``, the
observations are kept in index space: ``record`` appends (row, successor) pairs that the skip
test reads with the kept arrays and ``counts()`` folds in, so no row is re-read by name.
Each ``counts()`` records which rows its arrays rewrote since the previous one
(mdp/counts_lineage.py), so the incremental estimate need not compare the others.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import Any, TypeAlias

import numpy as np

from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.counts import Counts
from ltlshield.shield import online_arrays, online_base
from ltlshield.shield.online_arrays import Groups, GrowingCoo, _merge_rows, record_rows
from ltlshield.shield.online_estimates import SkipEstimates
from ltlshield.shield.online_names import checked_label
from ltlshield.shield.protocols import CountStore
from ltlshield.shield.rowmarks import RowMarks
from ltlshield.shield.runtime import state_name
from ltlshield.shield.skipbound import NewRows
from ltlshield.shield.store import CellCounts

__all__ = ["MAX_PRIOR_STATES", "UNKNOWN_RULES", "LabelFn", "OnlineModel", "PriorFn"]

MAX_PRIOR_STATES = 1_000_000  # states a prior function may name transitively (then an error)
MAX_RECORDED = 1 << 16  # flat (row, successor) pairs kept by record before a fold
MAX_GROUPS = 4096  # distinct unfolded pairs a skip test reads before they are folded in
KEPT_LINEAGE = 3  # recent Counts values a new one is recorded against (counts_lineage.py)
UNKNOWN_RULES = ("stay", "unsafe")

PriorFn: TypeAlias = Callable[[Any, str], Mapping[Any, float] | None]
LabelFn: TypeAlias = Callable[[Any], Iterable[str]]


class OnlineModel(SkipEstimates):
    """States, labels, prior pseudo-counts per row (r = s * n_actions + a) and the count
    store, as the online shield sees them (module docstring). ``OnlineShield.__init__`` sets
    the options below, then calls ``_init_model``."""

    _actions: tuple[str, ...]
    _a_index: dict[str, int]
    _n_actions: int
    prior: Counts | PriorFn | None
    prior_weight: float
    unknown: str
    labels: LabelFn | None
    store: CountStore
    _starts: list[str]
    _start_set: set[str]
    _initial_name: str | None
    observations: int

    def _init_model(self) -> None:
        """States, labels and prior pseudo-counts per row (r = s * n_actions + a)."""
        self._states: list[str] = []
        self._states_kept: tuple[str, ...] = ()  # _states as a tuple, kept (states only append)
        self._s_index: dict[str, int] = {}
        self._raw_names: dict[str, Any] = {}  # the user's objects for names (labels, prior)
        self._label_sets: list[frozenset[str]] = []
        self._label_id: dict[frozenset[str], int] = {}
        self._state_label: list[int] = []
        self._label_kept = np.zeros(0, dtype=np.int32)  # _state_label as an array (so far)
        self._prior_rows: dict[int, dict[int, float]] = {}
        # the prior's canonical COO arrays (unknown-row rule included) of the states below
        # _prior_done; _prior_from: the first state whose prior rows changed since
        self._prior_cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._prior_grown = GrowingCoo()
        self._prior_done = 0
        self._prior_from = 0
        # the observations' canonical COO arrays (row, successor, weight as float64; None:
        # rebuild from the store) and the rows to re-read into them
        self._obs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._obs_stale: set[int] = set()
        # (row, successor) pairs ``record`` counted since the arrays matched a plain
        # CellCounts store, flat (None: read rows by name), and its mark then (_mark_now)
        self._obs_new: list[int] | None = None
        # (that list, how many of its items are grouped, the groups: online_arrays.group_pairs)
        self._obs_groups: tuple[list[int], int, Groups] | None = None
        self._obs_c: tuple[np.ndarray, np.ndarray] | None = None  # (weights, as int64 counts)
        self._obs_mark: tuple[Any, int] | None = None
        self._store_mark: tuple[Any, int] | None = None  # _mark_now() when the report was read
        self._popped: set[int] = set()  # rows the store reported, not yet taken by a synthesis
        # per row r the store's samples(s, a) when it was last value-checked or re-synthesized
        # (0 if never), by row index (shield/online_base.py): grown with the states
        self._base: list[float] = []
        self._base_row: list[float] = [0] * self._n_actions  # (one state's rows)
        self._dirty = RowMarks()  # rows with new observations since the last synthesis
        self._dirty_marks = self._dirty.marks  # (its bytes, grown in place: record's)
        self._pending = RowMarks()  # rows new to the last synthesis, as of a skipped one
        self._new_states = False  # states added since the last synthesis
        # the rows the kept arrays rewrote since the last counts() (None: rebuilt whole), and
        # per recent Counts value (up to KEPT_LINEAGE) the rows rewritten since it: each
        # counts() records its rows against those (mdp/counts_lineage.py)
        self._rewritten: list[np.ndarray] | None = None
        self._since: list[tuple[weakref.ref[Counts], list[np.ndarray]]] = []
        # False: the skip test's estimates by _recorded_rows + grouped_estimates (the tests)
        self._estimating = True
        self._estimate_work = online_arrays.EstimateWork()
        self._nexts: dict[tuple[int, int], dict[str, int]] = {}
        self._doomed: dict[tuple[int, int], bool] = {}
        prior = self.prior
        if isinstance(prior, Counts):
            for label in prior.label_sets:  # the prior's label order, so models stay identical
                self._label_id.setdefault(label, len(self._label_sets))
                if len(self._label_sets) < len(self._label_id):
                    self._label_sets.append(label)
            for i, name in enumerate(prior.states):
                self._append_state(name, prior.label(i))
            for rows, succ, val in (
                (prior.row, prior.succ, prior.count.astype(np.float64)),
                (prior.prior_row, prior.prior_succ, prior.prior_value),
            ):
                for r, s2, v in zip(rows.tolist(), succ.tolist(), val.tolist(), strict=True):
                    d = self._prior_rows.setdefault(r, {})
                    d[s2] = d.get(s2, 0.0) + v * self.prior_weight

    def _label_of(self, name: str) -> frozenset[str]:
        fn = self.labels
        if fn is None:
            return frozenset()
        return checked_label(fn(self._raw_names.get(name, name)), name)

    def _append_state(self, name: str, label: frozenset[str]) -> int:
        i = len(self._states)
        self._states.append(name)
        self._s_index[name] = i
        lid = self._label_id.get(label)
        if lid is None:
            lid = self._label_id[label] = len(self._label_sets)
            self._label_sets.append(label)
        self._state_label.append(lid)
        self._base.extend(self._base_row)
        self._dirty.fit(len(self._base))  # (record marks its rows)
        self._new_states = True
        return i

    def _learn_state(self, raw: Hashable, name: str) -> int:
        """Add a state met for the first time (and, with a prior function, those its rows
        name); returns its index."""
        self._raw_names.setdefault(name, raw)
        first = self._append_state(name, self._label_of(name))
        prior = self.prior
        if prior is None or isinstance(prior, Counts):
            return first
        queue = [first]
        while queue:
            i = queue.pop()
            raw_i = self._raw_names.get(self._states[i], self._states[i])
            for a, ai in self._a_index.items():
                dist = prior(raw_i, a)
                if not dist:
                    continue
                row = self._prior_rows.setdefault(i * len(self._actions) + ai, {})
                self._prior_from = min(self._prior_from, i)
                for s2, w in dist.items():
                    if (
                        isinstance(w, bool)
                        or not isinstance(w, int | float)
                        or not (w >= 0 and math.isfinite(w))
                    ):
                        raise UserError(
                            f"prior({raw_i!r}, {a!r})[{s2!r}]: expected a non-negative weight, "
                            f"got {w!r}"
                        )
                    n2 = state_name(s2)
                    j = self._s_index.get(n2)
                    if j is None:
                        if len(self._states) >= MAX_PRIOR_STATES:
                            raise UserError(f"the prior names more than {MAX_PRIOR_STATES} states")
                        self._raw_names.setdefault(n2, s2)
                        j = self._append_state(n2, self._label_of(n2))
                        queue.append(j)
                    if w:
                        row[j] = row.get(j, 0.0) + float(w) * self.prior_weight
        return first

    def _index_of(self, state: Hashable) -> int:
        name = state if type(state) is str else state_name(state)
        i = self._s_index.get(name)
        return self._learn_state(state, name) if i is None else i

    def _add_start(self, name: str) -> None:
        if name not in self._start_set:
            self._index_of(name)
            self._starts.append(name)
            self._start_set.add(name)
            self._new_states = True

    def record(self, s: Hashable, a: str, s2: Hashable) -> None:
        """Count one observed transition (s, a) -> s2 (states any hashable, named by str())."""
        ai = self._a_index.get(a) if isinstance(a, str) else None
        if ai is None:
            raise ModelError(f"record: unknown action {a!r}; the shield knows {self._names()}")
        n1 = s if type(s) is str else state_name(s)
        n2 = s2 if type(s2) is str else state_name(s2)
        index = self._s_index
        i = index.get(n1)
        if i is None:
            i = self._learn_state(s, n1)
        j = index.get(n2)
        if j is None:
            j = self._learn_state(s2, n2)
        self.store.record(n1, a, n2)
        r = i * self._n_actions + ai
        self._dirty_marks[r] = 1
        self.observations += 1
        new = self._obs_new
        if new is not None:  # (the kept arrays take it by index: fold_pairs)
            new += (r, j)
            if len(new) > MAX_RECORDED:
                self._observed()

    def estimate_row(self, s: Hashable, a: str) -> dict[str, float]:
        """The current estimate of P(s, a, .) (Eq. 7 with the prior as pseudo-counts)."""
        i = self._s_index.get(state_name(s))
        if i is None or a not in self._a_index:
            return {}
        weights = self._row_weights(i * len(self._actions) + self._a_index[a])
        total = sum(weights.values())
        return {self._states[j]: w / total for j, w in weights.items()} if total else {}

    def _row_weights(self, r: int) -> dict[int, float]:
        """Prior (or the unknown-row rule) plus observations of row r, by successor index."""
        prior = self._prior_rows.get(r)
        weights = dict(prior) if prior else {}
        n_a = len(self._actions)
        if not weights and self.unknown == "stay":
            weights[r // n_a] = self.prior_weight
        observed = self.store.row(self._states[r // n_a], self._actions[r % n_a])
        for n2, w in observed.items():
            if not w > 0:
                continue
            j = self._s_index.get(n2)
            if j is None:
                j = self._learn_state(n2, n2)
            weights[j] = weights.get(j, 0.0) + w
        return weights

    def counts(self) -> Counts:
        """Observations and (weighted) prior as a ``Counts`` value (what synthesis estimates).

        Rows nothing is known about get the unknown-row rule (``unknown="stay"``: a
        pseudo-count of ``prior_weight`` on staying put) in the prior part. Built from the
        arrays kept incrementally (module docstring): only rows with new data are re-read.
        """
        r, j, w = self._observed()
        n_s = len(self._states)
        pr, pj, pv = self._prior_coo()
        kept = self._obs_c if self._obs_c is not None and self._obs_c[0] is w else None
        integral = kept is not None or bool((np.isfinite(w) & (w == np.trunc(w))).all())
        if integral:
            c = w.astype(np.int64) if kept is None else kept[1]
        else:  # a pooled store's fractional weights go with the pseudo-counts
            from ltlshield.mdp.counts import canonical_coo

            pr, pj, pv = canonical_coo(
                np.concatenate([pr, r]), np.concatenate([pj.astype(np.int64), j]),
                np.concatenate([pv, w]), n_s, np.float64,
            )  # fmt: skip
            r, j, c = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int64))
            self._rewritten = None  # (rows may have moved between the parts: no record)
        first = self._initial_name or (self._starts[0] if self._starts else None)
        initial = 0 if first is None else self._s_index[first]
        counts = Counts(
            self._states_tuple(), self._actions, initial, tuple(self._label_sets),
            self._label_array(),
            r, j.astype(np.int32, copy=False), c, pr, pj.astype(np.int32, copy=False), pv,
        )  # fmt: skip
        self._since = record_rows(counts, self._since, self._rewritten, KEPT_LINEAGE)
        self._rewritten = []
        return counts

    def _states_tuple(self) -> tuple[str, ...]:
        """``tuple(_states)``, made again only when states were added (7 600 names: ~0.06
        ms a copy, for every ``counts()``)."""
        if len(self._states_kept) != len(self._states):
            self._states_kept = tuple(self._states)
        return self._states_kept

    def _label_array(self) -> np.ndarray:
        """``_state_label`` as a read-only int32 array, kept: states are only appended, so
        only the labels of the states added since the last call are converted (the whole
        list took ~0.15 ms per ``counts()`` at 7 400 states)."""
        kept, n = self._label_kept, len(self._state_label)
        if kept.size < n:
            tail = np.array(self._state_label[kept.size :], dtype=np.int32)
            kept = np.concatenate([kept, tail])
            kept.flags.writeable = False  # shared by the Counts values made from it
            self._label_kept = kept
        return kept

    def row_estimates(self, rows: Sequence[int] | np.ndarray) -> NewRows:
        """The current estimates (Eq. 7) of MDP rows ``rows`` (distinct, ascending) as
        ``NewRows``: ``_row_weights`` of each, normalized, vectorized over the kept arrays.

        Both kept arrays are canonical (sorted by (row, successor), no pair twice), and so
        are the pairs not folded in yet once grouped (``_recorded_rows``): each row's
        entries are found by binary search and merged (prior weight + observation, as
        ``_row_weights`` adds them), so a test costs what its rows hold, not what was
        recorded since the last ``counts()`` (online_arrays.grouped_estimates; with the
        compiled kernels one ``pair_estimates`` call, the same arrays bit for bit; under the
        mark the grouping too, into kept work arrays: ``online_arrays.EstimateWork``)."""
        want = np.asarray(rows, dtype=np.int64)
        kernel = online_arrays.online() if self._estimating else None
        if kernel is not None and self._under_mark(want):  # (one call: EstimateWork)
            args = self._estimate_inputs(want)
            m, k = kernel.estimate_pairs(*args)
            new = self._estimates_taken(args, m, k)
            return online_arrays.copied_estimates(args, k) if new is None else new
        groups = self._recorded_rows(want)
        observed = self._observed() if groups is None else self._obs
        assert observed is not None
        n = max(len(self._states), 1)
        groups = online_arrays.EMPTY_GROUPS if groups is None else groups
        return online_arrays.grouped_estimates(want, self._prior_coo(), observed, groups, n)

    def _estimates_taken(self, args: tuple[Any, ...], m: int, k: int) -> NewRows | None:
        """After the kernel: groups kept (folded past ``MAX_GROUPS``), estimates if no room."""
        n = max(len(self._states), 1)
        self._obs_groups, new = self._estimate_work.taken(args, m, k, n)
        if self._obs_groups[2][0].size > MAX_GROUPS:
            self._observed()  # (the fold, as _recorded_rows would have done before)
        return new

    # ------------------------------------------------------------------ kept arrays

    def _pull_changes(self) -> tuple[Any, int] | None:
        """Move the rows the store reports changed into the rows to re-read and the rows a
        synthesis takes (``_popped``), learning states they name. Not while every change of a
        plain ``CellCounts`` since its report was last read came through ``record``
        (``_store_mark``): the report then names rows ``_dirty`` had, and is left to grow
        (up to one key per row) instead of being emptied at every test (freeing its ~250
        fresh ``(s, a)`` tuples, ~25 µs cold); once the mark breaks it is read in full.
        Returns ``_mark_now()`` (the same after the read: it moves only with the counts)."""
        mark = self._mark_now()
        if mark is not None and mark == self._store_mark:
            return mark
        changed = self.store.pop_changed()
        if not changed:
            return mark
        n_a, a_index, s_index = self._n_actions, self._a_index, self._s_index
        rows = []
        for s1, a1 in changed:
            i = s_index.get(s1)
            if i is None:
                i = self._index_of(s1)
            ai = a_index.get(a1)
            if ai is not None:
                rows.append(i * n_a + ai)
        self._popped.update(rows)
        self._obs_stale.update(rows)
        return mark

    def _observed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The observations as canonical COO (row int64, successor int32, weight float64),
        re-reading only rows with new data (all of them the first time or after a restore);
        while the mark holds (``_mark_now``) the pairs ``record`` kept are added instead."""
        from ltlshield.mdp.counts import canonical_coo

        mark = self._pull_changes()
        new = self._obs_new
        if new is not None and self._obs is not None and self._obs_mark == mark:
            self._obs_stale = set()  # (their data: in the arrays or in ``new``)
            if not new:
                return self._obs
            groups, self._obs_new = self._groups(), []
            n = max(len(self._states), 1)
            (r, j, w), at, c = online_arrays.fold_groups(self._obs, groups, n)
            if self._rewritten is not None:
                self._rewritten.append(at)
            return self._keep_observed(r, j, w, c)
        stale = self._obs_stale.union(self._dirty.rows().tolist())
        stale.update(new[::2] if new else ())
        self._obs_stale, self._obs_mark = set(), mark  # (pairs from now on)
        self._obs_new = None if self._obs_mark is None else []
        if self._obs is not None and not stale:
            return self._obs
        entries = self._store_entries(None if self._obs is None else stale)
        n = max(len(self._states), 1)  # (reading rows may have met new states)
        if self._obs is None:
            r, j, w = canonical_coo(*entries, n, np.float64)
            self._rewritten = None
        else:  # drop the stale rows' entries, merge their new ones in (no sort of the rest)
            at = np.fromiter(sorted(stale), dtype=np.int64, count=len(stale))
            r, j, w = _merge_rows(self._obs, at, canonical_coo(*entries, n, np.float64))
            if self._rewritten is not None:
                self._rewritten.append(at)
        return self._keep_observed(r, j, w)

    def _keep_observed(
        self, r: np.ndarray, j: np.ndarray, w: np.ndarray, c: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keep (r, j, w) (and ``c``, w as int64 counts, when a fold gave it)."""
        for x in (r, j, w) if c is None else (r, j, w, c):
            x.flags.writeable = False  # shared by the Counts values made from them
        self._obs = (r, j, w)
        self._obs_c = None if c is None else (w, c)
        return self._obs

    def _groups(self) -> Groups:
        """The recorded pairs grouped, the new ones merged in (online_arrays.regrouped)."""
        assert self._obs_new is not None
        self._obs_groups = online_arrays.regrouped(self._obs_new, self._obs_groups)
        return self._obs_groups[2]

    def _mark_now(self) -> tuple[Any, int] | None:
        """(store, total - observations) for a plain ``CellCounts`` store (else None): the
        same while every change of the store came through ``record``."""
        store = self.store
        return (store, store.total - self.observations) if type(store) is CellCounts else None

    def _under_mark(self, want: np.ndarray) -> bool:
        """Whether the pairs ``record`` kept, grouped, hold every observation not in the kept
        arrays (``_recorded_rows``' condition, without its grouping)."""
        if self._obs_new is None or self._obs is None or not want.size:
            return False
        # (keeps the rows a synthesis takes; the report is mostly empty)
        return self._obs_mark == self._pull_changes()

    def _recorded_rows(self, want: np.ndarray) -> Groups | None:
        """The pairs not folded in yet, grouped (``_groups``): with the kept arrays they give
        ``_observed()``'s entries of the rows ``want`` bit for bit; None: no mark. Past
        ``MAX_GROUPS`` groups they are folded in first (as ``record`` does past
        ``MAX_RECORDED``): each test merges its new pairs into the groups, O(groups)."""
        if not self._under_mark(want):
            return None
        groups = self._groups()
        if groups[0].size > MAX_GROUPS:
            self._observed()  # (the fold: the kept arrays rewritten, recorded in _rewritten)
            groups = self._groups()
        return groups

    def _rebase(self, rows: np.ndarray) -> None:
        """The value check's base of ``rows`` (sorted, distinct): the store's ``samples``
        now (shield/online_base.py), from the kept arrays when they hold every count."""
        got = self._kept_samples(rows)
        online_base.rebase(self._base, rows, got, self.store.samples, self._states, self._actions)

    def _kept_samples(self, rows: np.ndarray) -> np.ndarray | None:
        """The store's ``samples`` of ``rows`` (int64) from the kept observation arrays and
        the pairs ``record`` kept since (one count each), or None unless they hold every
        count: a plain ``CellCounts`` store (integer counts) under the mark."""
        obs = self._obs
        if obs is None or self._obs_new is None or self._obs_mark != self._mark_now():
            return None
        groups = self._groups() if self._obs_new else None  # (not folded: online_retable.py)
        return online_base.row_totals(obs, rows, len(self._states) * self._n_actions, groups)

    def _store_entries(self, rows: set[int] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The store's entries (row, successor, weight) of ``rows`` (None: every row), in
        store order (online_arrays: ``row_entries``, ``all_entries``; names not known yet
        are learned)."""
        got = (self.store, self._states, self._actions, self._s_index, self._index_of)
        if rows is None:
            return online_arrays.all_entries(*got)
        return online_arrays.row_entries(got[0], sorted(rows), *got[1:])

    def _forget_observed(self) -> None:
        """The store was replaced (restore): re-read every row at the next use."""
        self._obs = None
        self._obs_stale = set()
        self._obs_new = self._obs_mark = None
        self._rewritten = None

    def _prior_arrays(self, first: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The prior's pseudo-counts of the states from ``first`` on, with the unknown-row
        rule's rows, as canonical COO arrays (online_arrays.prior_arrays)."""
        stay = float(self.prior_weight) if self.unknown == "stay" else None
        n, n_a = len(self._states), self._n_actions
        return online_arrays.prior_arrays(self._prior_rows, first, n, n_a, stay)

    def _prior_coo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_prior_arrays()``, extended by the rows of the states added since the
        last call (the arrays of the others are kept; they are never mutated)."""
        n = len(self._states)
        first = min(self._prior_done, self._prior_from)
        if self._prior_cache is not None and first >= n:
            return self._prior_cache
        chunk = self._prior_arrays(first)
        if self._prior_cache is None or first == 0:
            self._rewritten = None
        elif self._rewritten is not None:  # (the rows of states appended, mostly)
            self._rewritten.append(np.arange(first * self._n_actions, n * self._n_actions))
        cut = 0
        if self._prior_cache is not None and first > 0:
            cut = int(np.searchsorted(self._prior_cache[0], first * self._n_actions))
        # (read-only views, shared by every Counts made from them: grown in place at the end)
        chunk = self._prior_grown.replace_from(cut, chunk)
        self._prior_cache = chunk
        self._prior_done = self._prior_from = n
        return chunk

    def _names(self) -> str:
        return ", ".join(self._actions)

    @property
    def states(self) -> tuple[str, ...]:
        """The states known so far (prior states first, then in the order met)."""
        return tuple(self._states)
