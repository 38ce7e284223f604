"""The cursor's decision path (``choose`` + ``step``, with their common-case shortcuts) against
a reference walk that reads nothing but the table's own lookups (``ShieldTable.entry``): the
same choices, (state, q), masks and counters on random tables, candidates and moves, through
interventions, violations at once, doomed states, uncovered states and non-str state names."""

from __future__ import annotations

import random

import numpy as np
import pytest
from test_shield_support import bomb_monitor, random_mdp

from ltlshield.automata.safety import SINK
from ltlshield.errors import RuntimeShieldError
from ltlshield.shield.runtime import ShieldCursor, ShieldTable
from ltlshield.shield.synthesis import synthesize


class Named:
    """A hashable state object whose name is ``str()`` of it (the runtime's naming rule)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __str__(self) -> str:
        return self.name

    def __hash__(self) -> int:
        return hash(("Named", self.name))


class ReferenceWalk:
    """The cursor's documented behaviour, from ``ShieldTable.entry`` lookups only."""

    def __init__(self, table: ShieldTable, on_unknown: str) -> None:
        self.table, self.on_unknown = table, on_unknown
        self.state, self.q = table.initial
        self.decisions = self.interventions = self.counted = self.unknown_visits = 0
        self.entry = self._entry(self.state, self.q)

    def _entry(self, state: str, q: int) -> tuple:
        entry = self.table.entry(q, state, self.on_unknown)  # raises first under "raise"
        self.unknown_visits += not self.table.covers(state, q)
        return entry

    def choose(self, candidates: list[str] | tuple[str, ...]) -> str:
        allowed = self.entry[0]
        pick = next((c for c in candidates if c in allowed), allowed[0])
        self.decisions += 1
        self.interventions += bool(candidates) and candidates[0] not in allowed
        return pick

    def step(self, action: str, next_state: object) -> None:
        q2 = self.entry[3][action]
        violated = q2 == SINK
        if violated:
            q2 = self.table.initial[1]
        name = next_state if type(next_state) is str else str(next_state)
        self.entry = self._entry(name, q2)  # (a raise changes nothing)
        self.counted += violated
        self.state, self.q = name, q2

    @property
    def violations(self) -> int:
        return self.counted + self.entry[6]


def _candidates(rng: random.Random, actions: list[str]) -> list[str] | tuple[str, ...]:
    picked = [rng.choice(actions) for _ in range(rng.randrange(0, len(actions) + 2))]
    return tuple(picked) if rng.random() < 0.3 else picked


def _next_state(rng: random.Random, cursor: ShieldCursor, action: str, names: list[str]) -> object:
    succ = cursor.table.support.get(cursor.state, {}).get(action) or names
    name = rng.choice(succ) if rng.random() < 0.9 else rng.choice(names)
    return Named(name) if rng.random() < 0.1 else name


def _agree(cursor: ShieldCursor, ref: ReferenceWalk) -> None:
    assert (cursor.state, cursor.q) == (ref.state, ref.q)
    assert cursor.counters() == {
        "decisions": ref.decisions,
        "interventions": ref.interventions,
        "violations": ref.violations,
        "unknown_visits": ref.unknown_visits,
    }
    assert cursor.allowed() == list(ref.entry[0])
    assert cursor.mask() is ref.entry[5]


@pytest.mark.parametrize("seed", range(6))
def test_choose_and_step_match_the_reference_walk(seed):
    rng = random.Random(seed)
    mdp = random_mdp(np.random.default_rng(seed), n_states=14, p_bomb=0.4)
    rule = {"mode": "max-risk", "delta": 0.2} if seed % 2 else {"mode": "almost-sure"}
    shield = synthesize(bomb_monitor(), mdp, horizon=4, **rule)  # type: ignore[arg-type]
    table = shield.table
    actions = list(table.actions)
    names = [*table.states, "nowhere"]  # one name the table never covers
    for on_unknown in ("monitor", "raise"):
        cursor = table.cursor(on_unknown=on_unknown)
        ref = ReferenceWalk(table, on_unknown)
        for _ in range(3000):
            candidates = _candidates(rng, actions)
            pick = cursor.choose(candidates)
            assert pick == ref.choose(candidates)
            # mostly the shield's pick; sometimes any action (violations at once, doomed states)
            action = pick if rng.random() < 0.7 else rng.choice(actions)
            next_state = _next_state(rng, cursor, action, names)
            try:
                ref.step(action, next_state)
            except RuntimeShieldError:  # uncovered under "raise": the cursor raises, unchanged
                with pytest.raises(RuntimeShieldError):
                    cursor.step(action, next_state)
                _agree(cursor, ref)
                cursor.reset()
                ref = _restart(ref, table, on_unknown)
                continue
            cursor.step(action, next_state)
            _agree(cursor, ref)
        assert ref.interventions and ref.violations  # the walk met both


def _restart(ref: ReferenceWalk, table: ShieldTable, on_unknown: str) -> ReferenceWalk:
    """``reset()`` of the reference: the initial state, the counters kept."""
    fresh = ReferenceWalk(table, on_unknown)
    fresh.decisions, fresh.interventions = ref.decisions, ref.interventions
    fresh.counted = ref.counted + ref.entry[6] - fresh.entry[6]
    fresh.unknown_visits += ref.unknown_visits
    return fresh


def test_the_shortcuts_refuse_what_the_full_path_refuses():
    shield = synthesize(bomb_monitor(), random_mdp(np.random.default_rng(1)), horizon=3)
    allowed = shield.allowed()
    before = shield.counters()
    for bad in (allowed[0], [["a"]], [{"a": 1}], ["jump"], ["jump", allowed[0]]):
        with pytest.raises(RuntimeShieldError):
            shield.choose(bad)  # type: ignore[arg-type]
    with pytest.raises(RuntimeShieldError):
        shield.step(allowed[0], ["s1"])  # unhashable
    with pytest.raises(RuntimeShieldError):
        shield.step("jump", "s1")
    assert shield.counters() == before and (shield.state, shield.q) == shield.table.initial
