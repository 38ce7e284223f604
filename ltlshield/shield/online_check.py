"""The online shield's checks: the automaton by label, the fail-safe, and the rule re-check.

``OnlineRecheck`` (a base of ``OnlineShield``, shield/online.py) answers, per step, what the
automaton does from a state's label (cached per (q, label)), whether a state is *doomed*
(every action violates at once), the fail-safe entry of an uncovered state from the current
estimate, and whether an allowed action still meets the shield's rule once its row is
re-estimated from the updated counts (a one-step backup over the current table's values, with
the same ``Rule.allows`` that built the table): the online shield's "unsafe state" test.
"""

from __future__ import annotations

from typing import Any

from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.shield.online_model import OnlineModel
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import ShieldTable, monitor_entry

__all__ = ["OnlineRecheck"]


class OnlineRecheck(OnlineModel):
    """The per-step checks of the online shield (module docstring)."""

    automaton: SafetyAutomaton
    rule: Rule
    table: ShieldTable | None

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

    def _fails_rule(self, r: int, s: str, q: int, q2: int, samples: float) -> bool:
        """One-step re-evaluation of row r in (s, q) with the updated estimate: does the
        action still meet the rule (``Rule.allows``, the one the table was built with)?
        ``samples`` (the row's count now) becomes the row's base for the next check."""
        table = self.table
        assert table is not None
        weights = self._row_weights(r)
        total = sum(weights.values())
        self._base[r] = samples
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
