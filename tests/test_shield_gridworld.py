"""Minimal interference on the deterministic 9x9 grid world (DESIGN.md map).

Brute force: an action is safe iff some continuation avoids violations for K more steps
(plain recursion over the hand-built monitor, no solver). The shield must allow exactly the
safe actions, and the blocked ones are exactly the moves into a wall or off the grid and
staying on a bomb for a third step.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest
from design_grid import DESIGN_GRID
from test_shield_support import grid_monitor

from ltlshield.automata.safety import SINK
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.mdp.model import MDP
from ltlshield.shield.synthesis import synthesize

MOVES = {"right": (1, 0), "down": (0, 1), "left": (-1, 0), "up": (0, -1), "stay": (0, 0)}
SPECS = Path(__file__).resolve().parent.parent / "specs"


def grid() -> tuple[MDP, set[tuple[int, int]], set[tuple[int, int]]]:
    rows = [line.split() for line in DESIGN_GRID.splitlines()]
    walls = {(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "#"}
    bombs = {(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "*"}
    cells = [(x, y) for y in range(9) for x in range(9)]
    states = [f"{x},{y}" for x, y in cells] + ["outside"]
    labels = {f"{x},{y}": ["wall"] for x, y in walls} | {f"{x},{y}": ["bomb"] for x, y in bombs}
    labels["outside"] = ["outside"]
    transitions = []
    for x, y in cells:
        for a, (dx, dy) in MOVES.items():
            nx, ny = x + dx, y + dy
            target = f"{nx},{ny}" if 0 <= nx < 9 and 0 <= ny < 9 else "outside"
            transitions.append((f"{x},{y}", a, target, 1.0))
    transitions += [("outside", a, "outside", 1.0) for a in MOVES]
    return mdp_from_transitions(states, list(MOVES), "0,0", labels, transitions), walls, bombs


@pytest.mark.parametrize(("mode", "kw"), [("almost-sure", {}), ("max-risk", {"delta": 0.0}),
                                          ("threshold", {"lam": 1.0})])  # fmt: skip
def test_minimal_interference(mode, kw):
    mdp, walls, bombs = grid()
    aut = grid_monitor()
    sh = synthesize(aut, mdp, mode=mode, horizon=10, **kw)
    succ = {(s, a): mdp.states[int(mdp.succ[mdp.row_ptr[i * 5 + j]])]
            for i, s in enumerate(mdp.states) for j, a in enumerate(mdp.actions)}  # fmt: skip
    label = {s: mdp.label(i) for i, s in enumerate(mdp.states)}

    @functools.cache
    def can_survive(s: str, q: int, k: int) -> bool:
        if k == 0:
            return True
        return any(safe(s, q, a, k) for a in mdp.actions)

    def safe(s: str, q: int, a: str, k: int) -> bool:
        q2 = aut.step(q, label[s] | {a})
        return q2 != SINK and can_survive(succ[(s, a)], q2, k - 1)

    checked = 0
    for s, q in sh.product_states():
        if not can_survive(s, q, 12):
            continue  # doomed states (walls, outside, third bomb step): nothing to allow
        allowed = set(sh.allowed_in(s, q))
        assert allowed == {a for a in mdp.actions if safe(s, q, a, 12)}, (s, q)
        assert not sh.fallback_in(s, q)
        x, y = map(int, s.split(","))
        for a, (dx, dy) in MOVES.items():
            nx, ny = x + dx, y + dy
            into_wall = (nx, ny) in walls or not (0 <= nx < 9 and 0 <= ny < 9)
            third_bomb = a == "stay" and (x, y) in bombs and q == 1
            assert (a not in allowed) == (into_wall or third_bomb), (s, q, a)
            checked += 1
    assert checked > 300
    assert sh.stats["shielded_fallback_states"] == 0


def test_case_study_counts_file_gives_the_same_shield():
    path = SPECS / "gridworld.counts.json"
    if not path.exists():
        pytest.skip("specs/gridworld.counts.json not written yet")
    mdp, _, _ = grid()
    ours = synthesize(grid_monitor(), mdp)
    theirs = synthesize(grid_monitor(), path)
    assert set(theirs.product_states()) == set(ours.product_states())
    for s, q in ours.product_states():
        assert theirs.allowed_in(s, q) == ours.allowed_in(s, q)


def test_gridworld_spec_file_gives_the_same_shield():
    path = SPECS / "gridworld.ltl"
    if not path.exists():
        pytest.skip("specs/gridworld.ltl not written yet")
    mdp, _, _ = grid()
    ours = synthesize(grid_monitor(), mdp)
    theirs = synthesize(path, mdp)
    assert "bomb" in theirs.spec and "wall" in theirs.spec

    def by_state(sh):  # automaton numbering may differ: compare the allowed sets per MDP state
        out: dict[str, list[tuple[str, ...]]] = {}
        for s, q in sh.product_states():
            out.setdefault(s, []).append(tuple(sh.allowed_in(s, q)))
        return {s: sorted(v) for s, v in out.items()}

    assert by_state(theirs) == by_state(ours)
