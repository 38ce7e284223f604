"""The monitor of prioritized safety lines: the product of the levels' monitors, kept apart.

A lexicographic shield needs, in every product state, each level's own monitor state: level
i's value is the probability that *level i's* formula is not violated, and a violation of
level 2 must not end the run for level 1. The conjunction's minimal automaton cannot give
that (once any line is violated it is in the sink, and it merges states that differ only in
which line is closer to failing). So the monitor here is the synchronous product of the
levels' minimal monitors over tuples (q_1, ..., q_k) in which a component may be ``SINK``
(that level has been violated, and stays so); only the tuple with every component violated
is the rejecting sink of the combined ``SafetyAutomaton``. ``components[t, i]`` is level i's
state in tuple state t (``SINK`` = violated), which is all the solver needs to tell, for each
level, which product rows violate it.

The tuple monitor is exactly as large as the reachable part of the product of the levels'
monitors (it is not minimized across levels: two tuples with the same future for every level
are rare and merging them would need a per-level equivalence, which costs more than it
saves). Guards are conjunctions of the levels' guards (DNF cubes).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ltlshield.automata.guards import TRUE_GUARD, guard_and, guard_not, guard_or, merge_cubes
from ltlshield.automata.safety import SINK, Edge, Guard, SafetyAutomaton
from ltlshield.errors import SpecError

MAX_TUPLE_STATES = 1 << 16  # refuse rather than exhaust memory on many large levels


@dataclass(frozen=True, eq=False)
class LevelMonitor:
    """The combined monitor, each level's own monitor, and the level state of every tuple."""

    automaton: SafetyAutomaton
    levels: tuple[SafetyAutomaton, ...]
    components: np.ndarray  # int32[n_states, n_levels]: level i's state, SINK once violated
    labels: tuple[str, ...]  # a name per level (``holes``, ``[2]``, ...)

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def violates(self, next_q: np.ndarray) -> np.ndarray:
        """bool[len(next_q), n_levels]: whether reaching tuple state ``next_q`` (SINK: every
        level violated) means that level is violated."""
        nq = np.asarray(next_q, dtype=np.int64)
        out = np.ones((nq.size, self.n_levels), dtype=bool)
        live = nq != SINK
        out[live] = self.components[nq[live]] == SINK
        return out


def _remap(guard: Guard, index: Sequence[int]) -> Guard:
    """A guard over one level's propositions rewritten over the union's indices."""
    return tuple(tuple(sorted((index[i], pol) for i, pol in cube)) for cube in guard)


def _options(aut: SafetyAutomaton, q: int, index: Sequence[int]) -> list[tuple[Guard, int]]:
    """The moves of one level from state q: its edges and, for the rest, the sink."""
    if q == SINK:
        return [(TRUE_GUARD, SINK)]
    edges = [(_remap(e.guard, index), e.dst) for e in aut.out_edges(q)]
    covered: Guard = ()
    for guard, _ in edges:
        covered = guard_or(covered, guard)
    rest = guard_not(covered)
    return edges + ([(rest, SINK)] if rest else [])


def level_monitor(
    levels: Sequence[SafetyAutomaton], labels: Sequence[str], formula: str = ""
) -> LevelMonitor:
    """The tuple monitor of ``levels`` (most important first); see the module docstring."""
    if not levels:
        raise ValueError("level_monitor needs at least one level")
    ap = tuple(sorted({p for aut in levels for p in aut.ap}))
    pos = {p: i for i, p in enumerate(ap)}
    index = [[pos[p] for p in aut.ap] for aut in levels]
    start = tuple(aut.initial for aut in levels)
    if all(q == SINK for q in start):
        aut = SafetyAutomaton(ap, 0, SINK, (), formula=formula)
        return LevelMonitor(aut, tuple(levels), np.zeros((0, len(levels)), np.int32), tuple(labels))
    ids: dict[tuple[int, ...], int] = {start: 0}
    order = [start]
    edges: list[Edge] = []
    k = 0
    while k < len(order):
        state = order[k]
        moves = [
            _options(aut, q, index[i]) for i, (aut, q) in enumerate(zip(levels, state, strict=True))
        ]
        merged: dict[tuple[int, ...], Guard] = {}
        for combo in itertools.product(*moves):
            guard: Guard = TRUE_GUARD
            for g, _ in combo:
                guard = guard_and(guard, g)
                if not guard:
                    break
            dst = tuple(d for _, d in combo)
            if not guard or all(d == SINK for d in dst):
                continue
            merged[dst] = guard_or(merged.get(dst, ()), guard)
        for dst, guard in merged.items():
            if dst not in ids:
                if len(order) >= MAX_TUPLE_STATES:
                    raise SpecError(
                        f"the monitor of the prioritized lines exceeds {MAX_TUPLE_STATES} "
                        "states (the product of the levels' monitors); merge some levels"
                    )
                ids[dst] = len(order)
                order.append(dst)
            edges.append(Edge(k, merge_cubes(guard), ids[dst]))
        k += 1
    names = tuple(
        " ".join(
            f"{lab}:{'violated' if q == SINK else q}" for lab, q in zip(labels, t, strict=True)
        )
        for t in order
    )
    aut = SafetyAutomaton(ap, len(order), 0, tuple(edges), names=names, formula=formula)
    components = np.array(order, dtype=np.int32).reshape(len(order), len(levels))
    return LevelMonitor(aut, tuple(levels), components, tuple(labels))
