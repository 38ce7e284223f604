"""``OnlineShield``: shield synthesis while the agent learns (report Algorithm 1), any environment.

It starts from the shield of the spec with a prior model (a ``Counts`` of pseudo-counts such as
the nominal grid world, a function ``(state, action) -> {next_state: weight}``, or nothing),
records every observed transition in a count store, and re-synthesizes from prior + counts
(Eq. 7), warm-started by its ``Synthesizer``, only when an *unsafe state* is reached. A step
reaches an unsafe state when

1. the action violated the specification (the automaton hit its rejecting sink, or reached a
   product state where every action does: the third step on a bomb), or
2. the action just taken in (s, q) met the shield's rule (it was allowed and (s, q) is not a
   fallback state) but no longer meets it once its row P(s, a, .) is re-estimated from the
   updated counts, using the current table's values of the successors (a one-step Bellman
   backup; a successor the table does not cover counts as unsafe, value 0) and the same
   ``Rule.allows`` that built the table. To bound work, this check runs only once
   ``min_new_samples`` new observations of that row have arrived since the row was last
   checked or the shield last re-synthesized, or
3. the agent reached a product state the table does not cover, of an MDP state whose rows
   the model knows something about (prior or observations; a state met for the first time
   with nothing known is handled by the fail-safe, which a table could not improve on).

**States found online.** No state list is needed: a state met for the first time (in
``reset``, ``record`` or ``step``; any hashable, named by ``str()``) gets its label from
``labels(state)`` and enters the model; with a prior function its rows come from the prior
(and the states those rows name, transitively); rows nothing is known about follow the
``unknown`` rule: ``"stay"`` (a pseudo-count of ``prior_weight`` on staying put, so the shield
blocks only what data show to be risky; the default without a ``Counts`` prior) or
``"unsafe"`` (DESIGN.md's rule for counts files: an unknown row is a violation; the default
with a ``Counts`` prior). Episode starts met in ``reset`` are added to the states the table
must cover.

Between re-syntheses stepping costs what ``Shield`` costs plus a few dictionary updates.
``cursor()`` gives one more cursor sharing the table and the count store (one per vectorized
sub-environment); every cursor, and ``.shield``, stays valid across re-syntheses.
"""

from __future__ import annotations

import json
import math
import os
import time
import weakref
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import EllipsisType
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from ltlshield.atomic import write_text_atomic
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import ModelError, RuntimeShieldError, UserError
from ltlshield.mdp.counts import Counts
from ltlshield.shield.online_file import FORMAT, SavedOnline, read_online
from ltlshield.shield.protocols import CountStore
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import Shield, ShieldTable, monitor_entry, state_name
from ltlshield.shield.skipbound import Skipper
from ltlshield.shield.store import CellCounts

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import SpecLike, SpecParts, Synthesizer

__all__ = ["FORMAT", "NotStartedError", "OnlineCursor", "OnlineShield", "Resynthesis"]

MAX_PRIOR_STATES = 1_000_000  # states a prior function may name transitively (then an error)
UNKNOWN_RULES = ("stay", "unsafe")
SKIPPABLE = ("violation", "value")  # re-synthesis reasons the skip test may answer

PriorFn: TypeAlias = Callable[[Any, str], Mapping[Any, float] | None]
LabelFn: TypeAlias = Callable[[Any], Iterable[str]]


@dataclass(frozen=True)
class Resynthesis:
    """One entry of the re-synthesis log."""

    step: int  # the OnlineShield's step counter when it happened
    reason: str  # "violation", "value", "new state" or what resynthesize() was given
    state: str  # the MDP state and automaton state where the unsafe state was detected
    q: int
    action: str
    seconds: float  # wall time of estimate + synthesize
    changed: int  # product states whose allowed set changed (or that are newly covered)
    observations: int  # total recorded transitions at that point
    warm: bool = False  # the finite-horizon warm path was used (else a full solve)
    recomputed: int = 0  # product states whose values were recomputed (all of them if not warm)
    kind: str = "full"  # "skipped" (no decision could change), "incremental" or "full"
    decisions: int = 0  # product states whose allowed *set* changed (or that are newly covered)
    not_skipped: str = ""  # why the skip test did not skip ("" if it skipped or was not asked)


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


class NotStartedError(RuntimeShieldError, AttributeError):
    """The online shield knows no state yet (an AttributeError too, so ``hasattr`` and
    protocol checks see "not available yet" rather than a crash)."""


class _NotStarted:
    """Stands in for the shield before any state is known: every use says what to do."""

    def __getattr__(self, name: str) -> Any:
        raise NotStartedError(
            "the online shield knows no state yet: call reset(state) first "
            "(or give a Counts prior or initial_states)"
        )


class OnlineCursor:
    """One agent's position in an ``OnlineShield``: the stepping API of ``Shield`` plus
    ``record``; ``step`` returns whether it re-synthesized. Shares the table, the model and
    the count store with the shield that made it (``OnlineShield.cursor()``)."""

    __slots__ = ("__weakref__", "_owner", "shield")

    def __init__(self, owner: OnlineShield, shield: Shield | _NotStarted) -> None:
        self._owner = owner
        self.shield: Shield = shield  # type: ignore[assignment]

    # ------------------------------------------------------------------ stepping

    def reset(self, state: Hashable | None = None, q: int | None = None) -> None:
        """Start an episode in ``state`` (a state met for the first time is learned)."""
        self._owner._reset(self, state, q)

    def allowed(self) -> list[str]:
        return self.shield.allowed()

    def is_allowed(self, action: str) -> bool:
        return self.shield.is_allowed(action)

    def mask(self) -> np.ndarray:
        return self.shield.mask()

    def choose(self, candidates: Sequence[str]) -> str:
        return self.shield.choose(candidates)

    def value(self, action: str) -> float:
        return self.shield.value(action)

    def values(self) -> dict[str, float]:
        return self.shield.values()

    def allowed_in(self, state: Hashable, q: int) -> list[str]:
        return self.shield.allowed_in(state_name(state), q)

    def values_in(self, state: Hashable, q: int) -> dict[str, float]:
        return self.shield.values_in(state_name(state), q)

    def step(self, action: str, next_state: Hashable) -> bool:
        """Advance like ``Shield.step``; re-synthesize if an unsafe state was reached.

        Returns True when a re-synthesis happened (every cursor continues from its product
        state in the new table, or from the automaton's initial state after a violation).
        """
        return self._owner._step(self, action, next_state)

    def record(self, s: Hashable, a: str, s2: Hashable) -> None:
        """Count one observed transition (shared by every cursor of the shield)."""
        self._owner.record(s, a, s2)

    def cursor(self) -> OnlineCursor:
        """A new cursor over the same online shield."""
        return self._owner.cursor()

    # ------------------------------------------------------------------ inspection

    @property
    def state(self) -> str:
        return self.shield.state

    @property
    def q(self) -> int:
        return self.shield.q

    @property
    def fallback(self) -> bool:
        return self.shield.fallback

    @property
    def known(self) -> bool:
        return self.shield.known

    @property
    def actions(self) -> tuple[str, ...]:
        return self._owner._actions

    @property
    def decisions(self) -> int:
        return self.shield.decisions

    @property
    def interventions(self) -> int:
        return self.shield.interventions

    @property
    def violations(self) -> int:
        return self.shield.violations

    @property
    def unknown_visits(self) -> int:
        return self.shield.unknown_visits

    def counters(self) -> dict[str, int]:
        """decisions, interventions, violations and unknown_visits."""
        return self.shield.counters()

    def reset_counters(self) -> None:
        self.shield.reset_counters()


class OnlineShield(OnlineCursor):
    r"""Report Algorithm 1 around a ``Shield``, for any environment (module docstring).

    Parameters
    ----------
    spec
        Path, spec text, Spec, formula or SafetyAutomaton.
    prior
        ``Counts`` (its states, actions, labels and initial state are the model's start; its
        counts and pseudo-counts are both used as pseudo-counts), a function ``(state,
        action) -> {next_state: weight}`` (None or {} for "nothing known"), or None.
        Pseudo-counts are scaled by ``prior_weight`` (a prior of weight w is as strong as w
        observations per row).
    actions
        Action names (name of env action 0, 1, ...); default the ``Counts`` prior's, else the
        spec's ``action`` declaration.
    labels
        ``labels(state) -> propositions`` for states the prior does not label.
    rule, mode, delta, lam, horizon, confidence, support
        The rule (``Rule`` or the old keywords; default max-risk), as ``synthesize``, except
        the default of ``support``: with a ``confidence`` an online shield assumes nothing
        about successors it has not seen (``support="unknown"``: their mass is a violation;
        docs/solver.md, "What the robust bound guarantees"); pass ``support="observed"`` for
        the known-graph assumption or a function / mapping of possible successors.
    unknown
        ``"stay"`` or ``"unsafe"``: what a row nothing is known about means (module docstring).
    store
        A ``CountStore`` for the observations (default ``CellCounts``: per cell).

    Examples
    --------
    >>> holes = {1}
    >>> shield = OnlineShield("state hole\naction left, right\nsafety no_hole: G !hole",
    ...                       actions=["left", "right"],
    ...                       labels=lambda s: {"hole"} if s in holes else set(),
    ...                       mode="max-risk", delta=0.1, horizon=5)
    >>> shield.reset(0)                    # states are found as they are met
    >>> shield.allowed()                   # nothing known yet: nothing blocked
    ['left', 'right']
    >>> shield.record(0, "right", 1)       # (ShieldWrapper records for you)
    >>> shield.step("right", 1)            # fell into the hole: re-synthesized
    True
    >>> shield.violations
    1
    >>> shield.reset(0)
    >>> shield.allowed()
    ['left']
    """

    def __init__(
        self,
        spec: SpecLike | SpecParts,
        prior: Counts | PriorFn | None = None,
        *,
        actions: Sequence[str] | None = None,
        labels: LabelFn | None = None,
        rule: Rule | None = None,
        mode: str | None = None,
        delta: float | None = None,
        lam: float | None = None,
        horizon: int | EllipsisType | None = ...,
        confidence: float | None = None,
        support: Any = None,
        prior_weight: float = 1.0,
        initial_states: Sequence[Hashable] | None = None,
        min_new_samples: int = 5,
        value_check: bool = True,
        unknown: str | None = None,
        store: CountStore | None = None,
        skip_unchanged: bool = True,
    ) -> None:
        from ltlshield.shield.synthesis import Synthesizer, load_spec_parts, make_rule

        if isinstance(prior_weight, bool) or not (
            isinstance(prior_weight, int | float)
            and prior_weight > 0
            and math.isfinite(prior_weight)
        ):
            raise UserError(f"prior_weight must be a positive number, got {prior_weight!r}")
        if isinstance(min_new_samples, bool) or not isinstance(min_new_samples, int):
            raise UserError(f"min_new_samples must be an integer, got {min_new_samples!r}")
        if min_new_samples < 1:
            raise UserError("min_new_samples must be at least 1")
        if prior is not None and not isinstance(prior, Counts) and not callable(prior):
            raise UserError(
                "prior must be Counts, a function (state, action) -> {next_state: weight}, "
                f"or None; got {type(prior).__name__}"
            )
        if labels is not None and not callable(labels):
            raise UserError(f"labels must be a function state -> propositions, got {labels!r}")
        if unknown is None:
            unknown = "unsafe" if isinstance(prior, Counts) else "stay"
        if unknown not in UNKNOWN_RULES:
            raise UserError(f"unknown must be one of {', '.join(UNKNOWN_RULES)}, got {unknown!r}")
        if isinstance(initial_states, str):
            raise UserError(f"initial_states must be a list of state names, got {initial_states!r}")
        if mode is None and rule is None:
            mode = "max-risk"
        robust = confidence is not None or (rule is not None and rule.confidence is not None)
        if support is None and robust and (rule is None or rule.support is None):
            support = "unknown"  # an online shield assumes nothing of successors not yet seen
        self.rule = make_rule(
            rule, mode=mode, delta=delta, lam=lam, horizon=horizon, confidence=confidence,
            support=support,
        )  # fmt: skip
        self._support_arg = support
        parts = load_spec_parts(spec)
        self.automaton: SafetyAutomaton = parts.automaton
        self.spec_text = parts.text
        self._parts = parts
        self._actions = self._resolve_actions(prior, actions, parts.action_props)
        self._a_index = {a: i for i, a in enumerate(self._actions)}
        self._n_actions = len(self._actions)
        self.prior = prior
        self.prior_weight = float(prior_weight)
        self.unknown = unknown
        self.labels = labels
        self.min_new_samples = int(min_new_samples)
        self.value_check = bool(value_check)
        self.skip_unchanged = bool(skip_unchanged)  # skip re-syntheses that change no decision
        self._skipper = Skipper()
        self.store: CountStore = CellCounts() if store is None else store
        self._init_model()
        self.initial_states: tuple[str, ...] | None = (
            None if initial_states is None else tuple(state_name(s) for s in initial_states)
        )
        self._starts: list[str] = []
        self._start_set: set[str] = set()
        # the Counts' initial state stays the model's (synthesis starts from the starts)
        self._initial_name = prior.states[prior.initial] if isinstance(prior, Counts) else None
        if isinstance(prior, Counts) and self.initial_states is None:
            self._add_start(prior.states[prior.initial])
        for s in self.initial_states or ():
            self._add_start(s)
        # a Counts prior lists its states and labels: warn as synthesize does; else states
        # (and the propositions their labels make true) are still to be found
        self._synth: Synthesizer = Synthesizer(
            parts, self.rule, warn_unlabelled=isinstance(prior, Counts), support=support
        )
        self.observations = 0
        self.t = 0
        self.log: list[Resynthesis] = []
        self.table: ShieldTable | None = None
        self._cursors: weakref.WeakSet[OnlineCursor] = weakref.WeakSet()
        super().__init__(self, _NotStarted())
        if self._starts or isinstance(prior, Counts):
            self._first_table()

    # ------------------------------------------------------------------ set-up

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

    def _first_table(self) -> None:
        self._synth.initial_states = tuple(self._starts)
        rows = self._take_changed()
        table = self._synth.run(self.counts(), warm=False)
        self._set_table(table, rows)
        self.shield = self._new_shield(table)
        self._cursors.add(self)

    def _new_shield(self, table: ShieldTable) -> Shield:
        return Shield(table, on_unknown="monitor", monitor=self._monitor_entry)

    # ------------------------------------------------------------------ learning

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

    # ------------------------------------------------------------------ the automaton, by label

    def _nexts_of(self, i: int, q: int) -> dict[str, int]:
        """Automaton successor per action from (state index i, q), with the owner's labels."""
        lid = self._state_label[i]
        key = (q, lid)
        nexts = self._nexts.get(key)
        if nexts is None:
            label = self._label_sets[lid]
            aut = self.automaton
            nexts = {a: aut.step(q, label | {a}) for a in self._actions}
            self._nexts[key] = nexts
        return nexts

    def _is_doomed(self, i: int, q: int) -> bool:
        """Every action in (state i, q) violates at once: the spec is already lost (e.g. the
        third consecutive step on a bomb), so reaching it is the violation. Cached per
        (q, label): bounded by the automaton size times the distinct labels."""
        key = (q, self._state_label[i])
        hit = self._doomed.get(key)
        if hit is None:
            hit = all(q2 == SINK for q2 in self._nexts_of(i, q).values())
            self._doomed[key] = hit
        return hit

    def _monitor_entry(self, q: int, state: str) -> Any:
        """The fail-safe for an uncovered (state, q): as the runtime's, with the successors
        of the current estimate and the labels of ``labels`` (not cached: counts change)."""
        i = self._index_of(state)
        n_a = len(self._actions)
        nexts = self._nexts_of(i, q)

        def lost(a: str, q2: int) -> bool:
            row = self._row_weights(i * n_a + self._a_index[a])
            return any(w > 0 and self._is_doomed(j, q2) for j, w in row.items())

        return monitor_entry(self._actions, nexts, self._is_doomed(i, q), lost)

    # ------------------------------------------------------------------ stepping

    def cursor(self) -> OnlineCursor:
        """A new cursor (one per vectorized sub-environment) sharing table and counts."""
        cur = OnlineCursor(
            self, _NotStarted() if self.table is None else self._new_shield(self.table)
        )
        self._cursors.add(cur)
        return cur

    def _reset(self, cursor: OnlineCursor, state: Hashable | None, q: int | None) -> None:
        if state is None:
            if self.table is None:
                raise RuntimeShieldError("reset needs a state: the online shield knows none yet")
            cursor.shield.reset(None, q)
            return
        name = state if type(state) is str else state_name(state)
        self._index_of(state)
        if q is None and name not in self._start_set:
            covered = self.table is not None and self.table.covers(name, self.automaton.initial)
            if not covered:
                self._add_start(name)
                if self.table is None:
                    self._first_table()
                else:
                    self._resynthesize("new state", name, self.automaton.initial, "")
        if isinstance(cursor.shield, _NotStarted):
            assert self.table is not None
            cursor.shield = self._new_shield(self.table)
        cursor.shield.reset(name, q)

    def _step(self, cursor: OnlineCursor, action: str, next_state: Hashable) -> bool:
        # the per-step path of training: cached lookups inlined (_nexts_of, _is_doomed)
        sh = cursor.shield
        s, q = sh.state, sh.q
        ai = self._a_index.get(action) if isinstance(action, str) else None
        if ai is None:
            raise RuntimeShieldError(f"unknown action {action!r}; the shield knows {self._names()}")
        name = next_state if type(next_state) is str else state_name(next_state)
        i = self._s_index[s]
        label = self._state_label
        nexts = self._nexts.get((q, label[i]))
        q2 = (self._nexts_of(i, q) if nexts is None else nexts)[action]
        j = self._s_index.get(name)
        if j is None:
            j = self._learn_state(next_state, name)
        self.t += 1
        reason = None
        if q2 == SINK:
            reason = "violation"
        else:
            doomed = self._doomed.get((q2, label[j]))
            if doomed is None:
                doomed = self._is_doomed(j, q2)
            if doomed:
                reason = "violation"
            elif self.value_check and not sh.fallback and sh.is_allowed(action):
                r = i * self._n_actions + ai
                fresh = self.store.samples(s, action) - self._base.get(r, 0)
                if fresh >= self.min_new_samples and self._fails_rule(r, s, q, q2):
                    reason = "value"
        sh.step(action, name)
        if reason is None and not sh.known and self._informed(j):
            reason = "new state"
        if reason is None:
            return False
        return self._resynthesize(reason, s, q, action)

    def _informed(self, j: int) -> bool:
        """Whether re-synthesizing could improve on the fail-safe in uncovered state j: the
        model knows something of its rows (prior or observations). A state met for the first
        time with nothing known gets the same allowed set from the monitor as from a table
        (its rows follow the unknown-row rule), so it waits for the next re-synthesis."""
        n_a, name = len(self._actions), self._states[j]
        base = j * n_a
        return any(
            self._prior_rows.get(base + k) or self.store.samples(name, a) > 0
            for k, a in enumerate(self._actions)
        )

    def resynthesize(self, reason: str = "manual") -> None:
        """Re-synthesize now from prior + counts (also logged), staying in the current state."""
        sh = self.shield
        self._resynthesize(reason, sh.state, sh.q, "")

    # ------------------------------------------------------------------ internals

    def _fails_rule(self, r: int, s: str, q: int, q2: int) -> bool:
        """One-step re-evaluation of row r in (s, q) with the updated estimate: does the
        action still meet the rule (``Rule.allows``, the one the table was built with)?"""
        table = self.table
        assert table is not None
        weights = self._row_weights(r)
        total = sum(weights.values())
        n_a = len(self._actions)
        self._base[r] = self.store.samples(s, self._actions[r % n_a])
        if total <= 0:
            return False
        value = 0.0
        region = True  # every successor in the almost-sure region (covered, not a fallback)
        row_q2 = table.entries[q2]
        states = self._states
        for j, w in weights.items():
            entry = row_q2.get(states[j])
            if entry is None:  # a state the table never considered: unsafe (value 0)
                region = False
                continue
            value += w / total * max(entry[2], default=0.0)
            region = region and not entry[4]
        here = table.entries[q].get(s)
        best = max(here[2], default=0.0) if here is not None else 0.0
        return not self.rule.allows(value, best, region)

    def _take_changed(self) -> set[int]:
        """Rows with new data since the last synthesis (recorded here or reported by the
        store, which may change many rows per observation)."""
        rows = set(self._dirty)
        n_a = len(self._actions)
        for s1, a1 in self.store.pop_changed():
            i = self._index_of(s1)
            if a1 in self._a_index:
                rows.add(i * n_a + self._a_index[a1])
        return rows

    def _set_table(self, table: ShieldTable, rows: set[int]) -> None:
        """Install a new table; the value check counts samples of ``rows`` from now on."""
        self.table = table
        self._dirty.clear()
        n_a, states, actions = len(self._actions), self._states, self._actions
        for r in rows:
            self._base[r] = self.store.samples(states[r // n_a], actions[r % n_a])
        self._new_states = False

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        """Re-synthesize (or skip: shield/skipbound.py); True if a new table was installed."""
        old = self.table
        assert old is not None
        start = time.perf_counter()
        rows = self._take_changed()
        where = (self.t, reason, s, q, action)
        why = ""
        if self.skip_unchanged and reason in SKIPPABLE:
            check = self._skipper.check(self._synth, rows, self._row_weights)
            if check.fixed:
                self._dirty = rows  # still new to the last synthesis
                seconds = time.perf_counter() - start
                skip = Resynthesis(*where, seconds, 0, self.observations, kind="skipped")
                self.log.append(skip)
                return False
            why = check.reason
        counts = self.counts()
        self._synth.initial_states = tuple(self._starts)
        new = self._synth.run(counts, changed_rows=sorted(rows))
        seconds = time.perf_counter() - start
        changed = decisions = 0
        for row_new, row_old in zip(new.entries, old.entries, strict=True):
            for name, entry in row_new.items():
                prev = row_old.get(name)
                changed += prev is None or prev[0] != entry[0]
                decisions += prev is None or prev[1] != entry[1]
        self._set_table(new, rows)
        for cur in list(self._cursors):
            if not isinstance(cur.shield, _NotStarted):
                cur.shield.rebind(new)  # same (s, q), counters kept
        info = new.stats.get("warm_start", {})
        warm, recomputed = bool(info.get("used", False)), int(info.get("recomputed_states", 0))
        kind = "incremental" if warm else "full"
        self.log.append(
            Resynthesis(
                *where,
                seconds,
                changed,
                self.observations,
                warm,
                recomputed,
                kind,
                decisions,
                why,
            )
        )
        return True

    def _names(self) -> str:
        return ", ".join(self._actions)

    # ------------------------------------------------------------------ reporting

    @property
    def states(self) -> tuple[str, ...]:
        """The states known so far (prior states first, then in the order met)."""
        return tuple(self._states)

    @property
    def actions(self) -> tuple[str, ...]:
        return self._actions

    @property
    def options(self) -> dict[str, Any]:
        """The rule as ``synthesize``'s old keywords (mode, delta, lam, horizon, confidence)."""
        r = self.rule
        return {
            "mode": r.kind, "delta": r.delta, "lam": r.lam, "horizon": r.horizon,
            "confidence": r.confidence, "support": self._support_arg,
        }  # fmt: skip

    @property
    def resyntheses(self) -> int:
        return len(self.log)

    @property
    def resynthesis_seconds(self) -> float:
        return sum(entry.seconds for entry in self.log)

    def log_dicts(self) -> list[dict[str, Any]]:
        return [asdict(entry) for entry in self.log]

    # ------------------------------------------------------------------ persistence

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``shield.json`` (the current shield), ``counts.json`` (prior + observations),
        ``resyntheses.json`` (the log) and ``online.json`` (everything ``load`` needs to
        resume: options, states, labels, prior and counts kept apart, log, counters) into
        ``directory``; returns the shield path."""
        from ltlshield.mdp.counts import save_counts

        if self.table is None:
            raise RuntimeShieldError("nothing to save yet: the online shield knows no state")
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        self.table.save(out / "shield.json")
        save_counts(self.counts(), out / "counts.json")
        log = {"format": "ltlshield.resyntheses/1", "resyntheses": self.log_dicts()}
        write_text_atomic(out / "resyntheses.json", json.dumps(log, indent=1) + "\n")
        write_text_atomic(out / "online.json", json.dumps(self._state_obj(), indent=1) + "\n")
        return out / "shield.json"

    def _labels_obj(self) -> dict[str, list[str]]:
        sets = self._label_sets
        pairs = zip(self._states, self._state_label, strict=True)
        return {s: sorted(sets[k]) for s, k in pairs if sets[k]}

    def _state_obj(self) -> dict[str, Any]:
        states, actions, n_a = self._states, self._actions, len(self._actions)
        prior: dict[str, dict[str, dict[str, float]]] = {}
        for r, row in self._prior_rows.items():
            if row:
                by = prior.setdefault(states[r // n_a], {})
                by[actions[r % n_a]] = {states[j]: w for j, w in row.items()}
        to_json = getattr(self.store, "to_json_obj", None)
        if callable(to_json):
            store_obj = to_json()
        else:
            cells = CellCounts()
            for s1, a1, counted in self.store.rows(self._states, self._actions):
                for s2, n in counted.items():
                    for _ in range(int(n)):
                        cells.record(s1, a1, s2)
            store_obj = cells.to_json_obj()
        return {
            "format": FORMAT,
            "spec": self.spec_text,
            "automaton": self.automaton.to_json_obj(),
            "state_props": list(self._parts.state_props),
            "action_props": list(self._parts.action_props),
            "rule": self.rule.to_json_obj(),
            "actions": list(actions),
            "states": list(states),
            "labels": self._labels_obj(),
            "starts": list(self._starts),
            "initial_states": None if self.initial_states is None else list(self.initial_states),
            "options": {
                "prior_weight": self.prior_weight, "min_new_samples": self.min_new_samples,
                "value_check": self.value_check, "unknown": self.unknown,
                "skip_unchanged": self.skip_unchanged,
                "initial": self._initial_name,
            },
            "prior": prior,
            "store": store_obj,
            "t": self.t,
            "observations": self.observations,
            "counters": self.shield.counters(),
            "at": [self.shield.state, self.shield.q],
            "base": {str(r): n for r, n in self._base.items()},
            "dirty": sorted(self._dirty),
            "new_states": self._new_states,
            "log": self.log_dicts(),
        }  # fmt: skip

    @classmethod
    def load(
        cls,
        directory: str | os.PathLike[str],
        *,
        labels: LabelFn | None = None,
        prior: PriorFn | None = None,
        store: CountStore | None = None,
    ) -> OnlineShield:
        """Resume an online shield saved by ``save`` (its ``online.json`` and ``shield.json``).

        The learner continues exactly where it stopped: same table, prior and observations
        (kept apart), log, counters and position. Functions are not saved: pass ``labels``
        (and a prior function) again for states still to be found; a custom ``store`` must
        have ``restore(obj, source)`` for what its ``to_json_obj()`` saved.

        Raises
        ------
        FormatError
            A missing or malformed file (the file and JSON path are named).
        """
        saved = read_online(Path(directory))
        o = saved.options
        online = cls(
            saved.parts, prior, actions=saved.actions, labels=labels, rule=saved.rule,
            prior_weight=o["prior_weight"], min_new_samples=o["min_new_samples"],
            value_check=o["value_check"], unknown=o["unknown"], store=store,
            skip_unchanged=o["skip_unchanged"],
        )  # fmt: skip
        online._restore(saved)
        return online

    def _restore(self, saved: SavedOnline) -> None:
        """Fill a fresh shield (no state known yet) with what ``saved`` holds."""
        for name in saved.states:
            self._append_state(name, saved.labels.get(name, frozenset()))
        self._initial_name = saved.options["initial"]
        n_a, index = len(self._actions), self._s_index
        for s, by_action in saved.prior.items():
            for a, row in by_action.items():
                r = index[s] * n_a + self._a_index[a]
                self._prior_rows[r] = {index[s2]: float(w) for s2, w in row.items()}
        self._prior_version += 1
        restore = getattr(self.store, "restore", None)
        if not callable(restore):
            kind = type(self.store).__name__
            raise UserError(f"{saved.source}: the count store {kind} has no restore()")
        restore(saved.store, saved.source)
        for s, _a, seen in list(self.store.rows(self._states, self._actions)):
            self._index_of(s)
            for s2 in seen:
                self._index_of(s2)
        for name in saved.starts:
            self._add_start(name)
        self.initial_states = saved.initial_states
        self.t, self.observations = saved.t, saved.observations
        self.log = [Resynthesis(**entry) for entry in saved.log]
        self._synth.initial_states = tuple(self._starts)
        self.store.pop_changed()
        self._set_table(saved.table, set())
        self.shield = self._new_shield(saved.table)
        self._cursors.add(self)
        if saved.at is not None:
            self.shield.reset(*saved.at)
        for key, n in saved.counters.items():
            setattr(self.shield, key, n)
        self._base = dict(saved.base)
        self._dirty = set(saved.dirty)
        self._new_states = saved.new_states

    def __repr__(self) -> str:
        at = "not started" if self.table is None else f"at ({self.shield.state!r}, {self.shield.q})"
        return (
            f"OnlineShield({self.rule.describe()}, {len(self._states)} states, "
            f"{self.observations} observations, {self.resyntheses} re-syntheses, {at})"
        )
