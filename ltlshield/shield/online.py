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

The class is put together from modules of one concept each: the model of what is known
(shield/online_model.py: states, labels, prior, counts), the per-step checks
(shield/online_check.py: automaton by label, fail-safe, the rule re-check), saving
(shield/online_save.py; online_file.py reads it back), installing tables
(shield/online_retable.py, with the tables a failed skip test finishes) and the cursor
(shield/online_cursor.py); this module holds construction, stepping and re-synthesis.
``cursor()`` gives one more cursor sharing the table and the count store (one per vectorized
sub-environment); every cursor, and ``.shield``, stays valid across re-syntheses.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Hashable, Sequence
from pathlib import Path
from types import EllipsisType
from typing import TYPE_CHECKING, Any

from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import RuntimeShieldError, UserError
from ltlshield.mdp.counts import Counts
from ltlshield.shield import online_base, skipbound
from ltlshield.shield.online_cursor import NotStartedError, OnlineCursor, Resynthesis, _NotStarted
from ltlshield.shield.online_diff import table_changes
from ltlshield.shield.online_file import FORMAT, SavedOnline, read_online
from ltlshield.shield.online_model import (
    MAX_PRIOR_STATES,
    UNKNOWN_RULES,
    LabelFn,
    PriorFn,
)
from ltlshield.shield.online_names import resolve_actions
from ltlshield.shield.online_retable import CursorRefs, OnlineRetabling
from ltlshield.shield.protocols import CountStore
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import Shield, ShieldTable, state_name
from ltlshield.shield.skipunbounded import OnlineSkipper
from ltlshield.shield.store import CellCounts

if TYPE_CHECKING:
    import numpy as np

    from ltlshield.shield.synthesis import SpecLike, SpecParts, Synthesizer

__all__ = [
    "FORMAT",
    "MAX_PRIOR_STATES",
    "UNKNOWN_RULES",
    "LabelFn",
    "NotStartedError",
    "OnlineCursor",
    "OnlineShield",
    "PriorFn",
    "Resynthesis",
]

SKIPPABLE = ("violation", "value")  # re-synthesis reasons the skip test may answer
# A skip not absorbed into the solver state (shield/absorb.py; rare) keeps its rows to
# test, so later tests re-check them; past max(PENDING_MIN, MDP rows / PENDING_SHARE) such
# rows a re-synthesis (which clears them) is cheaper than testing.
PENDING_MIN = 512
PENDING_SHARE = 8
# Below this many product states a re-synthesis costs about what the skip test does (Fig. 2,
# 102 states: test 1.6 ms, re-synthesis 2.1 ms; MiniGrid LavaCrossingS9N1, 7 446 states:
# 2.5 vs 4.1 ms), so the test is not run there and every trigger re-synthesizes.
SKIP_MIN_PRODUCT_STATES = 1024


class OnlineShield(OnlineRetabling, OnlineCursor):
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
        self._actions = resolve_actions(prior, actions, parts.action_props)
        self._a_index = {a: i for i, a in enumerate(self._actions)}
        self._n_actions = len(self._actions)
        self.prior = prior
        self.prior_weight = float(prior_weight)
        self.unknown = unknown
        self.labels = labels
        self.min_new_samples = int(min_new_samples)
        self.value_check = bool(value_check)
        self.skip_unchanged = bool(skip_unchanged)  # skip re-syntheses that change no decision
        self._skipper = OnlineSkipper()
        self.store: CountStore = CellCounts() if store is None else store
        self._init_model()
        self._unabsorbed = online_base.NO_ROWS  # rows a skip did not absorb (sorted): tested again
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
        self._cursors = CursorRefs()
        super().__init__(self, _NotStarted())
        if self._starts or isinstance(prior, Counts):
            self._first_table()

    # ------------------------------------------------------------------ set-up

    def _first_table(self) -> None:
        self._synth.initial_states = tuple(self._starts)
        rows = self._take_changed()
        table = self._synth.run(self.counts(), warm=False)
        self._set_table(table, rows)
        self.shield = self._new_shield(table)
        self._cursors.add(self)

    def _new_shield(self, table: ShieldTable) -> Shield:
        return Shield(table, on_unknown="monitor", monitor=self._monitor_entry)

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
                samples = self.store.samples(s, action)
                fresh = samples - self._base[r]
                if fresh >= self.min_new_samples and self._fails_rule(r, s, q, q2, samples):
                    reason = "value"
        sh.step(action, name)
        if reason is None and not sh.known and self._informed(j):
            reason = "new state"
        if reason is None:
            return False
        self._resynthesize(reason, s, q, action)  # or skipped: no decision could change
        return True

    def resynthesize(self, reason: str = "manual") -> None:
        """Re-synthesize now from prior + counts (also logged), staying in the current state."""
        sh = self.shield
        self._resynthesize(reason, sh.state, sh.q, "")

    # ------------------------------------------------------------------ internals

    def _take_changed(self) -> np.ndarray:
        """Rows with new data since the last synthesis (recorded here or reported by the
        store, which may change many rows per observation), sorted; they are re-read into
        the kept observation arrays at the next ``counts()`` / ``row_estimates``. A per-cell
        store grown only by ``record`` since its report was last taken in full (its total
        and ``observations`` grew alike) reports rows ``_dirty`` has: left unread.

        ``_dirty``'s marks are taken (every caller skips or installs a table next), with the
        store's rows added (stale by ``_pull_changes`` already); recorded rows need no stale
        mark while ``record`` keeps their pairs (``_obs_new``)."""
        # (not read while record made every change: _pull_changes)
        self._store_mark = self._pull_changes()
        rows = self._dirty.take()
        if self._popped:
            rows = online_base.joined(rows, self._popped)
            self._popped = set()
        if self._obs_new is None:
            self._obs_stale.update(rows.tolist())
        return rows

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        """Re-synthesize (or skip: shield/skipbound.py); True if a new table was installed."""
        old = self.table
        assert old is not None
        start = time.perf_counter()
        fresh = self._take_changed()  # new data since the last synthesis or skip test
        where = (self.t, reason, s, q, action)
        why = ""
        if self.skip_unchanged and reason in SKIPPABLE:
            # the solver state has the other rows' estimates
            test = online_base.union(fresh, self._unabsorbed)
            pending_max = max(PENDING_MIN, len(self._states) * self._n_actions // PENDING_SHARE)
            if old.n_product_states < SKIP_MIN_PRODUCT_STATES:
                why = "small product (a re-synthesis costs about what the skip test does)"
            elif self.rule.horizon is not None and self.rule.horizon > skipbound.MAX_HORIZON:
                why = skipbound.LONG_HORIZON
            elif test.size > pending_max:
                why = "too many rows pending since the last synthesis (re-synthesizing clears them)"
            else:
                at = (self._s_index[s], q)
                fused = self._skipper.absorb and self.rule.horizon is not None  # (skipfused)
                new_rows = self.skip_estimates(test) if fused else self.row_estimates(test)
                check = self._skipper.check_rows(self._synth, new_rows, at, finish=self._finish)
                if not check.fixed and check.absorbed and self._retable(where, start, fresh):
                    return True  # the failed test's values absorbed: only the table built
                if check.fixed:
                    self._pending.add(fresh)  # still new to the last synthesis (marks)
                    self._unabsorbed = online_base.NO_ROWS if check.absorbed else test
                    seconds = time.perf_counter() - start
                    skip = Resynthesis(*where, seconds, 0, self.observations, False, check.cone,
                                       "skipped", absorbed=check.absorbed)  # fmt: skip
                    self.log.append(skip)
                    return False
                why = check.reason
        counts = self.counts()
        self._skipper.settle(self._synth)  # what absorbed skips deferred (shield/absorb.py)
        self._synth.initial_states = tuple(self._starts)
        taken, settled, rebased = self._run_rows(fresh)  # (with the pending and re-tabled)
        new = self._synth.run(counts, changed_rows=taken, settled_rows=settled)
        seconds = time.perf_counter() - start
        changed, decisions = table_changes(old, new)
        self._set_table(new, rebased)
        self._rebind(new)  # same (s, q), counters kept
        info = new.stats.get("warm_start", {})
        warm, recomputed = bool(info.get("used", False)), int(info.get("recomputed_states", 0))
        kind = "incremental" if warm or info.get("incremental") else "full"
        entry = Resynthesis(*where, seconds, changed, self.observations, warm, recomputed, kind,
                            decisions, why)  # fmt: skip
        self.log.append(entry)
        return True

    # ------------------------------------------------------------------ reporting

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

    # ------------------------------------------------------------------ persistence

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
        self._prior_from = 0
        restore = getattr(self.store, "restore", None)
        if not callable(restore):
            kind = type(self.store).__name__
            raise UserError(f"{saved.source}: the count store {kind} has no restore()")
        restore(saved.store, saved.source)
        self._forget_observed()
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
        self._set_table(saved.table, online_base.NO_ROWS)
        self.shield = self._new_shield(saved.table)
        self._cursors.add(self)
        if saved.at is not None:
            self.shield.reset(*saved.at)
        for key, n in saved.counters.items():
            setattr(self.shield, key, n)
        online_base.restore(self._base, saved.base)
        self._dirty.clear()
        self._dirty.add(online_base.sorted_rows(set(saved.dirty)))
        self._new_states = saved.new_states

    def __repr__(self) -> str:
        at = "not started" if self.table is None else f"at ({self.shield.state!r}, {self.shield.q})"
        return (
            f"OnlineShield({self.rule.describe()}, {len(self._states)} states, "
            f"{self.observations} observations, {self.resyntheses} re-syntheses, {at})"
        )
