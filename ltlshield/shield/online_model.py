"""What an online shield knows of the environment: states found online, labels, prior, counts.

``OnlineModel`` is a base of ``OnlineShield`` (shield/online.py): the states met so far (any
hashable, named by ``str()``) with their labels from ``labels(state)``, the prior's
pseudo-counts per row (from a ``Counts`` or a prior function, whose rows may name further
states), the count store of observations, and the ``Counts`` value synthesis estimates from
(Eq. 7: prior + observations, the unknown-row rule for rows nothing is known about).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import Any, TypeAlias

import numpy as np

from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.counts import Counts
from ltlshield.shield.protocols import CountStore
from ltlshield.shield.runtime import state_name

__all__ = ["MAX_PRIOR_STATES", "UNKNOWN_RULES", "LabelFn", "OnlineModel", "PriorFn"]

MAX_PRIOR_STATES = 1_000_000  # states a prior function may name transitively (then an error)
UNKNOWN_RULES = ("stay", "unsafe")

PriorFn: TypeAlias = Callable[[Any, str], Mapping[Any, float] | None]
LabelFn: TypeAlias = Callable[[Any], Iterable[str]]


def _coo(
    entries: list[tuple[int, int, float]], n_s: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canonical float64 COO arrays (row, successor as int32, value) of (r, j, w) entries."""
    from ltlshield.mdp.counts import canonical_coo

    r0, j0, v0 = zip(*entries, strict=True) if entries else ((), (), ())
    r, j, v = canonical_coo(
        np.array(r0, np.int64), np.array(j0, np.int64), np.array(v0, np.float64), n_s,
        np.float64,
    )  # fmt: skip
    return r, j.astype(np.int32), v


class OnlineModel:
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

    @staticmethod
    def _resolve_actions(
        prior: Any, actions: Sequence[str] | None, declared: tuple[str, ...]
    ) -> tuple[str, ...]:
        if isinstance(actions, str):
            raise UserError(f"actions must be a list of action names, got {actions!r}")
        if isinstance(prior, Counts):
            if actions is not None and tuple(actions) != prior.actions:
                raise ModelError(
                    f"actions {list(actions)} differ from the prior's {list(prior.actions)}"
                )
            return prior.actions
        names = tuple(actions) if actions is not None else declared
        if not names:
            raise UserError(
                "the online shield needs the action names: pass actions=[name of env action "
                "0, 1, ...] or declare them in the spec ('action left, right')"
            )
        bad = [a for a in names if not isinstance(a, str) or not a]
        if bad or len(set(names)) != len(names):
            raise UserError(f"actions must be distinct non-empty strings, got {list(names)}")
        return names

    def _init_model(self) -> None:
        """States, labels and prior pseudo-counts per row (r = s * n_actions + a)."""
        self._states: list[str] = []
        self._s_index: dict[str, int] = {}
        self._raw_names: dict[str, Any] = {}  # the user's objects for names (labels, prior)
        self._label_sets: list[frozenset[str]] = []
        self._label_id: dict[frozenset[str], int] = {}
        self._state_label: list[int] = []
        self._prior_rows: dict[int, dict[int, float]] = {}
        self._prior_version = 0  # bumped whenever _prior_rows changes (see _prior_coo)
        self._prior_cache: tuple[tuple[int, int], tuple[np.ndarray, ...]] | None = None
        # the store's samples(s, a) of row r when it was last value-checked or re-synthesized
        self._base: dict[int, float] = {}
        self._dirty: set[int] = set()  # rows with new observations since the last synthesis
        self._pending: set[int] = set()  # rows new to the last synthesis, as of a skipped one
        self._new_states = False  # states added since the last synthesis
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
        props = fn(self._raw_names.get(name, name))
        if props is None:
            return frozenset()
        if isinstance(props, str):
            raise UserError(
                f"labels({name!r}) returned the string {props!r}; return a set of propositions "
                f"({{{props!r}}})"
            )
        out = frozenset(props)
        bad = [p for p in out if not isinstance(p, str) or not p]
        if bad:
            raise UserError(f"labels({name!r}): propositions must be non-empty strings, got {bad}")
        return out

    def _append_state(self, name: str, label: frozenset[str]) -> int:
        i = len(self._states)
        self._states.append(name)
        self._s_index[name] = i
        lid = self._label_id.get(label)
        if lid is None:
            lid = self._label_id[label] = len(self._label_sets)
            self._label_sets.append(label)
        self._state_label.append(lid)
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
                self._prior_version += 1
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
        if n2 not in index:
            self._learn_state(s2, n2)
        self.store.record(n1, a, n2)
        self._dirty.add(i * self._n_actions + ai)
        self.observations += 1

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
        pseudo-count of ``prior_weight`` on staying put) in the prior part.
        """
        from ltlshield.mdp.counts import canonical_coo

        obs_r: list[int] = []
        obs_j: list[int] = []
        obs_n: list[float] = []
        a_index, n_a, s_index = self._a_index, len(self._actions), self._s_index
        for s, a, row in list(self.store.rows(self._states, self._actions)):
            i = s_index.get(s)
            base = (self._index_of(s) if i is None else i) * n_a + a_index[a]
            for n2, n in row.items():
                k = s_index.get(n2)
                obs_r.append(base)
                obs_j.append(self._index_of(n2) if k is None else k)
                obs_n.append(n)
        n_s = len(self._states)
        as_float = np.array(obs_n, np.float64)
        integral = bool((np.isfinite(as_float) & (as_float == np.trunc(as_float))).all())
        r, j, c = canonical_coo(
            np.array(obs_r, np.int64), np.array(obs_j, np.int64),
            np.array(obs_n, np.int64) if integral else as_float, n_s,
            np.int64 if integral else np.float64,
        )  # fmt: skip
        if integral:
            pr, pj, pv = self._prior_coo()
        else:  # a pooled store's fractional weights go with the pseudo-counts
            pri = self._prior_entries()
            pri.extend(zip(r.tolist(), j.tolist(), c.tolist(), strict=True))
            r, j, c = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64))
            pr, pj, pv = _coo(pri, n_s)
        first = self._initial_name or (self._starts[0] if self._starts else None)
        initial = 0 if first is None else self._s_index[first]
        return Counts(
            tuple(self._states), self._actions, initial, tuple(self._label_sets),
            np.asarray(self._state_label, dtype=np.int32),
            r, j.astype(np.int32), c.astype(np.int64), pr, pj, pv,
        )  # fmt: skip

    def _prior_entries(self) -> list[tuple[int, int, float]]:
        """The prior's pseudo-counts (r, j, w), with the unknown-row rule's rows."""
        pri = [(r, j, w) for r, row in self._prior_rows.items() for j, w in row.items()]
        if self.unknown == "stay":
            n_a = len(self._actions)
            have = np.zeros(len(self._states) * n_a, dtype=bool)
            have[[r for r, row in self._prior_rows.items() if row]] = True
            missing = np.flatnonzero(~have).tolist()
            pri.extend((r, r // n_a, self.prior_weight) for r in missing)
        return pri

    def _prior_coo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_coo(_prior_entries())``, kept until a state or a prior row is added (a
        re-synthesis does not rebuild the prior's arrays; they are never mutated)."""
        key = (len(self._states), self._prior_version)
        if self._prior_cache is None or self._prior_cache[0] != key:
            arrays = _coo(self._prior_entries(), len(self._states))
            for a in arrays:
                a.flags.writeable = False  # shared by every Counts made from this cache
            self._prior_cache = (key, arrays)
        pr, pj, pv = self._prior_cache[1]
        return pr, pj, pv

    def _names(self) -> str:
        return ", ".join(self._actions)

    @property
    def states(self) -> tuple[str, ...]:
        """The states known so far (prior states first, then in the order met)."""
        return tuple(self._states)
