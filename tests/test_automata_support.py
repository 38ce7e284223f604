"""Explicit-letter reference checks for safety automata, independent of the BDD translation.

Everything here enumerates letters (2^|AP|, fine for the small alphabets of tests) and walks
``SafetyAutomaton.step``: lasso acceptance, live states, language equality by a product
construction, minimality (all states reachable and live, no two equivalent).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from itertools import product

from ltlshield.automata.safety import SINK, SafetyAutomaton

Letter = frozenset[str]


def all_letters(ap: Sequence[str]) -> list[Letter]:
    return [
        frozenset(p for p, bit in zip(ap, bits, strict=True) if bit)
        for bits in product((0, 1), repeat=len(ap))
    ]


def accepts_lasso(aut: SafetyAutomaton, prefix: Sequence[Letter], loop: Sequence[Letter]) -> bool:
    """Whether the run on prefix·loop^ω never reaches the sink (stops when a loop repeats)."""
    q = aut.initial
    for letter in prefix:
        q = aut.step(q, letter)
    seen: set[int] = set()
    while q != SINK and q not in seen:
        seen.add(q)
        for letter in loop:
            q = aut.step(q, letter)
            if q == SINK:
                return False
    return q != SINK


def live_states(aut: SafetyAutomaton, letters: Sequence[Letter]) -> set[int]:
    """States with a non-empty language: greatest fixpoint of "a letter leads to a live state"."""
    live = set(range(aut.n_states))
    changed = True
    while changed:
        changed = False
        for q in list(live):
            if not any(aut.step(q, a) in live for a in letters):
                live.discard(q)
                changed = True
    return live


def reachable_states(aut: SafetyAutomaton, letters: Sequence[Letter]) -> set[int]:
    if aut.initial == SINK:
        return set()
    seen = {aut.initial}
    queue = deque([aut.initial])
    while queue:
        q = queue.popleft()
        for a in letters:
            r = aut.step(q, a)
            if r != SINK and r not in seen:
                seen.add(r)
                queue.append(r)
    return seen


def _pair_equivalent(
    a1: SafetyAutomaton, q1: int, a2: SafetyAutomaton, q2: int, letters: Sequence[Letter]
) -> bool:
    """Same language from q1 in a1 and q2 in a2 (doomed states count as the sink)."""
    live1, live2 = live_states(a1, letters), live_states(a2, letters)

    def norm(live: set[int], q: int) -> int:
        return q if q in live else SINK

    start = (norm(live1, q1), norm(live2, q2))
    seen = {start}
    queue = deque([start])
    while queue:
        p1, p2 = queue.popleft()
        if (p1 == SINK) != (p2 == SINK):
            return False
        if p1 == SINK:
            continue
        for a in letters:
            nxt = (norm(live1, a1.step(p1, a)), norm(live2, a2.step(p2, a)))
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return True


def same_language(a1: SafetyAutomaton, a2: SafetyAutomaton) -> bool:
    letters = all_letters(sorted(set(a1.ap) | set(a2.ap)))
    return _pair_equivalent(a1, a1.initial, a2, a2.initial, letters)


def minimality_problems(aut: SafetyAutomaton) -> list[str]:
    """Reasons the automaton is not minimal (empty when it is)."""
    letters = all_letters(aut.ap)
    problems = []
    unreachable = set(range(aut.n_states)) - reachable_states(aut, letters)
    if unreachable:
        problems.append(f"unreachable states {sorted(unreachable)}")
    doomed = set(range(aut.n_states)) - live_states(aut, letters)
    if doomed:
        problems.append(f"states with an empty language {sorted(doomed)}")
    for q1 in range(aut.n_states):
        for q2 in range(q1 + 1, aut.n_states):
            if _pair_equivalent(aut, q1, aut, q2, letters):
                problems.append(f"states {q1} and {q2} are equivalent")
    return problems


def test_helpers_on_a_hand_built_automaton() -> None:
    from ltlshield.automata.safety import Edge

    # q0 --a--> q1, q0 --!a--> q0, q1 --true--> q1, q2 unreachable and doomed; q1 ~ q3.
    aut = SafetyAutomaton(
        ("a",),
        4,
        0,
        (
            Edge(0, (((0, True),),), 1),
            Edge(0, (((0, False),),), 0),
            Edge(1, ((),), 1),
            Edge(3, ((),), 3),
        ),
    )
    probs = minimality_problems(aut)
    assert "unreachable states [2, 3]" in probs
    assert "states with an empty language [2]" in probs
    assert "states 1 and 3 are equivalent" in probs
    assert accepts_lasso(aut, [], [frozenset()])
    assert accepts_lasso(aut, [frozenset({"a"})], [frozenset()])
    empty = SafetyAutomaton(("a",), 0, SINK, ())
    assert not accepts_lasso(empty, [], [frozenset()])
    assert not same_language(aut, empty)
    assert same_language(aut, aut)
