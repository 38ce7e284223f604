"""Trimming and minimization of a deterministic safety automaton with BDD guards.

``prune_doomed`` merges every state whose language is empty into the rejecting sink (the
greatest fixpoint of "has an edge to a live state"); ``minimize`` is Hopcroft's partition
refinement for symbolic automata (D'Antoni and Veanes, POPL 2014): a splitter block S splits
every block whose states disagree on the guard leading into S (the union of their edges' BDD
guards), and of the parts of a split block all but the largest become splitters. Each state
is in a splitter O(log n) times, so the cost is O(m log n) BDD operations for m edges, where
Moore's rounds were O(n m) (``G[0..1000] a``: 2 s). BDDs are canonical, so guards compare
exactly without enumerating letters.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from ltlshield.automata.bdd import Function


@dataclass
class SymbolicAutomaton:
    """Intermediate result of the translation: states 0..n-1, ``edges[q]`` = [(dst, guard)].

    The sink is implicit (the complement of the union of a state's guards); ``reps[q]`` is the
    obligation BDD a state stands for (used to name it). Guards of one state are disjoint.
    """

    initial: int  # -1 when the initial state itself is doomed
    edges: list[list[tuple[int, Function]]]
    reps: list[Function]

    @property
    def n_states(self) -> int:
        return len(self.edges)


def prune_doomed(aut: SymbolicAutomaton) -> SymbolicAutomaton:
    """Drop states with an empty language and the edges into them (they go to the sink)."""
    n = aut.n_states
    preds: list[list[int]] = [[] for _ in range(n)]
    live_succ = [0] * n
    for q, out in enumerate(aut.edges):
        for dst, _ in out:
            preds[dst].append(q)
        live_succ[q] = len(out)
    alive = [True] * n
    queue = deque(q for q in range(n) if live_succ[q] == 0)
    for q in queue:
        alive[q] = False
    while queue:
        q = queue.popleft()
        for p in preds[q]:
            if alive[p]:
                live_succ[p] -= 1
                if live_succ[p] == 0:
                    alive[p] = False
                    queue.append(p)
    if all(alive):
        return aut
    return _restrict(aut, alive)


def _restrict(aut: SymbolicAutomaton, keep: list[bool]) -> SymbolicAutomaton:
    """The automaton on the kept states reachable from the initial one, renumbered by BFS."""
    if aut.initial < 0 or not keep[aut.initial]:
        return SymbolicAutomaton(-1, [], [])
    number = {aut.initial: 0}
    order = [aut.initial]
    for q in order:
        for dst, _ in aut.edges[q]:
            if keep[dst] and dst not in number:
                number[dst] = len(order)
                order.append(dst)
    edges = [[(number[d], g) for d, g in aut.edges[q] if keep[d]] for q in order]
    return SymbolicAutomaton(0, edges, [aut.reps[q] for q in order])


def minimize(aut: SymbolicAutomaton) -> SymbolicAutomaton:
    """The minimal equivalent automaton (all states live assumed: call ``prune_doomed`` first).

    Hopcroft refinement from the partition {live states} / {sink}; the result is renumbered in
    BFS order from the initial state and keeps, for each block, its lowest-numbered state as
    representative (the one discovered first). An automaton that is already minimal is
    returned unchanged.
    """
    n = aut.n_states
    if n == 0:
        return aut
    block = _hopcroft(aut)
    n_blocks = max(block) + 1
    if n_blocks == n:
        return aut
    rep_of_block: dict[int, int] = {}
    for q in range(n):
        rep_of_block.setdefault(block[q], q)
    edges: list[list[tuple[int, Function]]] = []
    for b in range(n_blocks):
        q = rep_of_block[b]
        merged_out: dict[int, Function] = {}
        for dst, guard in aut.edges[q]:
            prev = merged_out.get(block[dst])
            merged_out[block[dst]] = guard if prev is None else prev | guard
        edges.append(list(merged_out.items()))
    reps = [aut.reps[rep_of_block[b]] for b in range(n_blocks)]
    quotient = SymbolicAutomaton(block[aut.initial], edges, reps)
    return _restrict(quotient, [True] * n_blocks)


def _predecessors(aut: SymbolicAutomaton) -> list[list[tuple[int, Function]]]:
    """``preds[q]`` = [(p, guard of p -> q)], with the implicit sink as state n."""
    n = aut.n_states
    true = aut.reps[0].bdd.true
    preds: list[list[tuple[int, Function]]] = [[] for _ in range(n + 1)]
    for p, out in enumerate(aut.edges):
        union = ~true
        for dst, guard in out:
            preds[dst].append((p, guard))
            union = union | guard
        if union != true:
            preds[n].append((p, ~union))
    return preds


def _hopcroft(aut: SymbolicAutomaton) -> list[int]:
    """Block numbers 0..k-1 of the coarsest stable partition of the live states."""
    n = aut.n_states
    preds = _predecessors(aut)
    members: list[set[int]] = [set(range(n)), {n}]  # block 1: the sink, never split
    block = [0] * n + [1]
    todo = [1]  # splitters: all blocks but the largest of the initial partition
    while todo:
        into: dict[int, Function] = {}  # state -> union of its guards into the splitter
        for q in members[todo.pop()]:
            for p, guard in preds[q]:
                prev = into.get(p)
                into[p] = guard if prev is None else prev | guard
        touched: dict[int, list[int]] = {}
        for p in into:
            touched.setdefault(block[p], []).append(p)
        for b, states in touched.items():
            _split(b, states, into, members, block, todo)
    return _renumber(block[:n])


def _split(
    b: int,
    states: list[int],
    into: dict[int, Function],
    members: list[set[int]],
    block: list[int],
    todo: list[int],
) -> None:
    """Split block ``b`` by the guards ``into`` the splitter of its ``states`` (the others of
    ``b`` have none). Costs O(len(states)): the untouched states are listed only when they are
    fewer than the largest touched group, so the largest part keeps ``b`` without a scan."""
    parts: dict[Function, list[int]] = {}
    for p in states:
        parts.setdefault(into[p], []).append(p)
    n_untouched = len(members[b]) - len(states)
    if len(parts) + (n_untouched > 0) < 2:
        return
    groups = sorted(parts.values(), key=len, reverse=True)
    if n_untouched >= len(groups[0]):
        new_groups = groups  # the untouched states keep b
        for group in groups:
            members[b].difference_update(group)
    else:
        hit = set(states)
        untouched = [q for q in members[b] if q not in hit]  # fewer than len(groups[0])
        members[b] = set(groups[0])
        new_groups = [g for g in (untouched, *groups[1:]) if g]
    for group in new_groups:  # the largest part keeps b (still a splitter if b was)
        new = len(members)
        members.append(set(group))
        for q in group:
            block[q] = new
        todo.append(new)


def _renumber(block: list[int]) -> list[int]:
    """Blocks numbered 0.. in order of their lowest state (deterministic output)."""
    number: dict[int, int] = {}
    return [number.setdefault(b, len(number)) for b in block]
