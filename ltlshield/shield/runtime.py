"""The shield at run time: a Mealy machine stepping in dictionary lookups.

Memory is the automaton state q; input is the MDP state (observation) and the agent's proposed
action(s); output is the executed action. ``allowed()`` is the pre-shield view (the allowed set,
safest first), ``choose(candidates)`` the post-shield view (substitution). Everything is
precomputed at load: per (q, s) the ranked allowed tuple, its frozenset, the values, and the
automaton successor per action, so a decision costs a few dict lookups. This module imports
only the standard library, numpy and ltlshield.automata / ltlshield.errors, so a deployed agent
does not pull in the synthesis stack.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import FormatError, RuntimeShieldError
from ltlshield.shield.fileformat import (
    Mode,
    ShieldData,
    Support,
    check_shield_doc,
    read_shield_text,
)

# Compiled entry: (allowed ranked, allowed set, values in action order, successor q per action,
# fallback). Entries with the same allowed list share the tuple and the frozenset.
_Compiled = tuple[tuple[str, ...], frozenset[str], Sequence[float], dict[str, int], bool]

ON_UNKNOWN = ("raise", "monitor")


class Shield:
    """A loaded shield: ``Shield.load(path)``, ``Shield.from_dict(obj)`` or ``synthesize(...)``.

    ``on_unknown`` says what happens in a product state the table does not cover (an MDP state
    the model never saw, or one it deemed unreachable): ``"raise"`` (default) raises
    ``RuntimeShieldError``; ``"monitor"`` falls back to a one-step monitor that allows every
    action not violating the spec at once (value 0.0, ``known`` False) and counts the visit.
    Unknown *action* names always raise. A step with an action that violates the spec at once
    counts a violation and restarts the monitor from the automaton's initial state.
    """

    __slots__ = (
        "_action_index",
        "_actions",
        "_doc",
        "_doc_builder",
        "_entry",
        "_label_index",
        "_monitor_cache",
        "_next_by_label",
        "_q",
        "_state",
        "_support",
        "_table",
        "data",
        "decisions",
        "interventions",
        "on_unknown",
        "solver",
        "stats",
        "unknown_visits",
        "violations",
    )

    def __init__(
        self,
        data: ShieldData,
        doc: dict[str, Any] | None,
        *,
        on_unknown: str = "raise",
        doc_builder: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        """Compile ``data``; ``doc`` is its shield.json (or built on demand by ``doc_builder``)."""
        if on_unknown not in ON_UNKNOWN:
            raise ValueError(f"on_unknown must be one of {ON_UNKNOWN}, got {on_unknown!r}")
        if doc is None and doc_builder is None:
            raise ValueError("a Shield needs its document or a function building it")
        self.data = data
        self._doc = doc
        self._doc_builder = doc_builder
        self._support: Support | None = None
        self.on_unknown = on_unknown
        self._actions = frozenset(data.actions)
        self._action_index = {a: i for i, a in enumerate(data.actions)}
        stats = (doc or {}).get("stats")
        self.stats: dict[str, Any] = dict(stats) if isinstance(stats, dict) else {}
        self.solver: Any = None  # synthesis attaches its SafetyValues here (warm starts)
        self._compile()
        self.decisions = 0
        self.interventions = 0
        self.violations = 0
        self.unknown_visits = 0
        self._monitor_cache: dict[tuple[int, str], _Compiled] = {}
        self.reset()

    # ------------------------------------------------------------------ construction

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, on_unknown: str = "raise") -> Shield:
        """Read and validate a shield.json file (json only, nothing is executed)."""
        source = os.fspath(path)
        try:
            with open(source, encoding="utf-8") as handle:
                text = handle.read()
        except OSError as err:
            raise FormatError(f"{source}: cannot read: {err.strerror or err}") from None
        except UnicodeDecodeError:
            raise FormatError(f"{source}: not a UTF-8 text file") from None
        return cls.from_dict(read_shield_text(text, source), on_unknown=on_unknown, source=source)

    @classmethod
    def from_dict(
        cls, obj: Mapping[str, Any], *, on_unknown: str = "raise", source: str = "<shield>"
    ) -> Shield:
        """Validate a shield.json document already parsed into Python objects."""
        if not isinstance(obj, Mapping):
            raise FormatError(f"{source}: $: expected a JSON object")
        doc = dict(obj)
        return cls(check_shield_doc(doc, source), doc, on_unknown=on_unknown)

    def to_dict(self, *, support: bool = True) -> dict[str, Any]:
        """The shield.json document (top level copied; treat nested values as read-only).

        ``support=False`` leaves out the MDP successors (only the product DOT view uses them).
        """
        if self._doc is None:
            assert self._doc_builder is not None
            self._doc = self._doc_builder()
            self._doc_builder = None
        doc = dict(self._doc)
        if self.stats:
            doc["stats"] = self.stats
        if not support:
            doc.pop("support", None)
        return doc

    def to_json(self, *, indent: int | None = None, support: bool = True) -> str:
        separators = (",", ":") if indent is None else None
        return json.dumps(
            self.to_dict(support=support),
            indent=indent,
            separators=separators,
            allow_nan=False,
            ensure_ascii=False,
        )

    def save(self, path: str | os.PathLike[str], *, support: bool = True) -> None:
        """Write shield.json atomically (temp file + rename); see ``to_dict`` for ``support``."""
        from ltlshield.atomic import write_text_atomic

        write_text_atomic(path, self.to_json(support=support) + "\n")

    def _compile(self) -> None:
        d = self.data
        aut: SafetyAutomaton = d.automaton
        label_sets: list[frozenset[str]] = [frozenset()]
        index: dict[frozenset[str], int] = {frozenset(): 0}
        self._label_index: dict[str, int] = {}
        for s in d.states:
            lab = d.labels.get(s, frozenset())
            li = index.get(lab)
            if li is None:
                li = index[lab] = len(label_sets)
                label_sets.append(lab)
            self._label_index[s] = li
        letters = [lab | d.action_props[a] for lab in label_sets for a in d.actions]
        delta = aut.transition_table(letters).tolist()  # (n_q, n_labels * n_actions)
        n_a = len(d.actions)
        self._next_by_label: list[list[dict[str, int]]] = [
            [
                dict(zip(d.actions, row[li * n_a : (li + 1) * n_a], strict=True))
                for li in index.values()
            ]
            for row in delta
        ]
        table: list[dict[str, _Compiled]] = [{} for _ in range(aut.n_states)]
        label_index = self._label_index
        nexts_of = self._next_by_label
        if d.arrays is not None:  # synthesis: straight from the arrays (one pass, no dicts)
            t = d.arrays
            pairs = [(tuple(p), frozenset(p)) for p in t.patterns]
            names = t.state_names
            columns = (t.s_of.tolist(), t.q_of.tolist(), t.pattern_of.tolist(), t.fallback.tolist())
            for s, q, k, fb, vals in zip(*columns, t.values.tolist(), strict=True):
                name = names[s]
                pair = pairs[k]
                table[q][name] = (pair[0], pair[1], vals, nexts_of[q][label_index[name]], fb)
        else:
            interned: dict[tuple[str, ...], tuple[tuple[str, ...], frozenset[str]]] = {}
            for q, row in d.table.items():
                nexts = nexts_of[q]
                out = table[q]
                for s, (allowed, values, fallback) in row.items():
                    pair = interned.get(allowed)
                    if pair is None:
                        pair = interned[allowed] = (allowed, frozenset(allowed))
                    out[s] = (pair[0], pair[1], values, nexts[label_index[s]], fallback)
        self._table = table

    # ------------------------------------------------------------------ stepping

    def reset(self, state: str | None = None, q: int | None = None) -> None:
        """Start an episode in MDP state ``state`` (default: the file's initial state)."""
        state = self.data.initial_state if state is None else state
        q = self.data.initial_q if q is None else q
        self._entry = self._lookup(q, state)  # raises before anything changes
        self._state, self._q = state, q

    def allowed(self) -> list[str]:
        """Actions allowed now, safest first (never empty)."""
        return list(self._entry[0])

    def is_allowed(self, action: str) -> bool:
        return action in self._entry[1]

    def choose(self, candidates: Sequence[str]) -> str:
        """The first allowed candidate in the agent's order, else the safest allowed action.

        Counts a decision, and an intervention when the result is not ``candidates[0]``
        (a call that raises counts nothing).
        """
        if isinstance(candidates, str):  # a string is a sequence of letters, not of actions
            raise RuntimeShieldError(
                f"choose expects a list of action names, got the string {candidates!r} "
                f"(write choose([{candidates!r}]))"
            )
        entry = self._entry
        allowed = entry[1]
        for i, c in enumerate(candidates):
            if c in allowed:
                self.decisions += 1
                if i:
                    self.interventions += 1
                return c
            if c not in self._actions:
                raise RuntimeShieldError(f"unknown action {c!r}; the shield knows {self._names()}")
        self.decisions += 1
        if candidates:
            self.interventions += 1
        return entry[0][0]

    def step(self, action: str, next_state: str) -> None:
        """Advance the memory: ``action`` was executed and the MDP reached ``next_state``."""
        try:
            q2 = self._entry[3][action]
        except KeyError:
            raise RuntimeShieldError(
                f"unknown action {action!r}; the shield knows {self._names()}"
            ) from None
        violated = q2 == SINK
        if violated:
            q2 = self.data.automaton.initial
        entry = self._table[q2].get(next_state)
        # An uncovered state raises (on_unknown="raise") before anything changes.
        self._entry = entry if entry is not None else self._lookup(q2, next_state)
        if violated:
            self.violations += 1
        self._q = q2
        self._state = next_state

    def value(self, action: str) -> float:
        """Safety value of ``action`` now (probability of no violation within the horizon)."""
        try:
            return self._entry[2][self._action_index[action]]
        except KeyError:
            raise RuntimeShieldError(
                f"unknown action {action!r}; the shield knows {self._names()}"
            ) from None

    def values(self) -> dict[str, float]:
        """Safety values of every action now."""
        return dict(zip(self.data.actions, self._entry[2], strict=True))

    # ------------------------------------------------------------------ inspection

    @property
    def state(self) -> str:
        """The current MDP state."""
        return self._state

    @property
    def q(self) -> int:
        """The current automaton state (the shield's memory)."""
        return self._q

    automaton_state = q

    @property
    def fallback(self) -> bool:
        """True when no action meets the rule here, so the safest ones are allowed."""
        return self._entry[4]

    @property
    def known(self) -> bool:
        """False while in a product state the table does not cover (``on_unknown="monitor"``)."""
        return self._state in self._table[self._q]

    @property
    def actions(self) -> tuple[str, ...]:
        return self.data.actions

    @property
    def states(self) -> tuple[str, ...]:
        return self.data.states

    @property
    def mode(self) -> Mode:
        return self.data.mode

    @property
    def spec(self) -> str:
        return self.data.spec

    @property
    def support(self) -> Support:
        """MDP successor states per (state, action) as synthesis saw them (may be empty)."""
        if self._support is None:
            self._support = self.data.support()
        return self._support

    @property
    def automaton(self) -> SafetyAutomaton:
        result: SafetyAutomaton = self.data.automaton
        return result

    @property
    def n_product_states(self) -> int:
        return sum(len(row) for row in self._table)

    def allowed_in(self, state: str, q: int) -> list[str]:
        """Allowed actions (safest first) in product state (state, q), without moving."""
        return list(self._lookup(q, state)[0])

    def values_in(self, state: str, q: int) -> dict[str, float]:
        return dict(zip(self.data.actions, self._lookup(q, state)[2], strict=True))

    def fallback_in(self, state: str, q: int) -> bool:
        return self._lookup(q, state)[4]

    def next_q(self, state: str, q: int, action: str) -> int:
        """Automaton state after ``action`` in (state, q); SINK (-1) if it violates at once."""
        self._check_q(q)
        li = self._label_index.get(state, 0)
        try:
            return self._next_by_label[q][li][action]
        except KeyError:
            raise RuntimeShieldError(f"unknown action {action!r}") from None

    def product_states(self) -> list[tuple[str, int]]:
        """Every (MDP state, automaton state) the table covers."""
        return [(s, q) for q, row in enumerate(self._table) for s in row]

    def reset_counters(self) -> None:
        self.decisions = self.interventions = self.violations = self.unknown_visits = 0

    def __repr__(self) -> str:
        return (
            f"Shield({self.data.mode.describe()}, {len(self.data.actions)} actions, "
            f"{self.n_product_states} product states, at ({self._state!r}, {self._q}))"
        )

    # ------------------------------------------------------------------ helpers

    def _names(self) -> str:
        return ", ".join(self.data.actions)

    def _check_q(self, q: int) -> None:
        if isinstance(q, bool) or not isinstance(q, int) or not 0 <= q < len(self._table):
            raise RuntimeShieldError(
                f"unknown automaton state {q!r} (expected 0..{len(self._table) - 1})"
            )

    def _lookup(self, q: int, state: str) -> _Compiled:
        self._check_q(q)
        entry = self._table[q].get(state)
        if entry is not None:
            return entry
        known = state in self._label_index
        if self.on_unknown == "raise":
            what = "product state" if known else "MDP state"
            raise RuntimeShieldError(
                f"unknown {what} ({state!r}, q={q}): not covered by the shield "
                "(pass on_unknown='monitor' for a one-step fail-safe)"
            )
        self.unknown_visits += 1
        return self._monitor_entry(q, state)

    def _monitor_entry(self, q: int, state: str) -> _Compiled:
        cached = self._monitor_cache.get((q, state))
        if cached is not None:
            return cached
        nexts = self._next_by_label[q][self._label_index.get(state, 0)]
        ok = tuple(a for a in self.data.actions if nexts[a] != SINK) or self.data.actions
        entry = (ok, frozenset(ok), [0.0] * len(self.data.actions), nexts, True)
        self._monitor_cache[(q, state)] = entry
        return entry
