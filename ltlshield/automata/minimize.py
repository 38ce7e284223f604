"""Trimming and minimization of a deterministic safety automaton with BDD guards.

``prune_doomed`` merges every state whose language is empty into the rejecting sink (the
greatest fixpoint of "has an edge to a live state"); ``minimize`` is Moore's partition
refinement where a state's signature maps each successor block to the union of the guards
leading there. BDDs are canonical, so signatures compare exactly without enumerating letters.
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


def _distance_to_sink(aut: SymbolicAutomaton) -> list[int]:
    """For each state, the length of its shortest rejected word (n + 1 if it has none).

    Equivalent states have equal distances, so this is a sound initial partition; it makes
    chains such as ``X[k] a`` or pending deadlines discrete at once, where plain Moore
    refinement from one block would need k rounds.
    """
    n = aut.n_states
    preds: list[list[int]] = [[] for _ in range(n)]
    dist = [n + 1] * n
    frontier: list[int] = []
    for q, out in enumerate(aut.edges):
        union = None
        for dst, guard in out:
            preds[dst].append(q)
            union = guard if union is None else union | guard
        if union is None or union != union.bdd.true:
            dist[q] = 1
            frontier.append(q)
    d = 1
    while frontier:
        d += 1
        nxt = []
        for q in frontier:
            for p in preds[q]:
                if dist[p] == n + 1:
                    dist[p] = d
                    nxt.append(p)
        frontier = nxt
    return dist


def _first(item: tuple[int, Function]) -> int:
    return item[0]


def minimize(aut: SymbolicAutomaton) -> SymbolicAutomaton:
    """The minimal equivalent automaton (all states live assumed: call ``prune_doomed`` first).

    Moore refinement, started from the partition by distance to the sink (``_distance_to_sink``)
    rather than from one block; the result is renumbered in BFS order from the initial state
    and keeps, for each block, the representative discovered first.
    """
    n = aut.n_states
    if n == 0:
        return aut
    block = _distance_to_sink(aut)
    n_blocks = len(set(block))
    while True:
        signatures: dict[tuple[object, ...], int] = {}
        new_block = [0] * n
        for q in range(n):
            merged: dict[int, Function] = {}
            for dst, guard in aut.edges[q]:
                b = block[dst]
                prev = merged.get(b)
                merged[b] = guard if prev is None else prev | guard
            sig = (block[q], *sorted(merged.items(), key=_first))
            new_block[q] = signatures.setdefault(sig, len(signatures))
        block = new_block
        if len(signatures) == n_blocks:
            break
        n_blocks = len(signatures)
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
