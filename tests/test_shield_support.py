"""Shared helpers for the shield tests: hand-built monitors, random MDPs, an independent
reference (a brute-force product in plain Python and finite-horizon values by dense numpy),
so the tests never check the solver against itself.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from ltlshield.automata.guards import parse_guard
from ltlshield.automata.safety import SINK, Edge, SafetyAutomaton
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.mdp.model import MDP

GRID_SPEC = "G !wall & G !outside & G !(bomb & X bomb & X X bomb)"


def grid_monitor() -> SafetyAutomaton:
    """G !wall & G !outside & G !(bomb & X bomb & X X bomb), built by hand (q = bombs in a row)."""
    ap = ("bomb", "outside", "wall")
    ok = "!wall & !outside"
    edges = [
        (0, f"{ok} & !bomb", 0),
        (0, f"{ok} & bomb", 1),
        (1, f"{ok} & !bomb", 0),
        (1, f"{ok} & bomb", 2),
        (2, f"{ok} & !bomb", 0),
    ]
    return SafetyAutomaton(
        ap, 3, 0, tuple(Edge(a, parse_guard(g, ap), b) for a, g, b in edges), formula=GRID_SPEC
    )


def bomb_monitor() -> SafetyAutomaton:
    """G !(bomb & X bomb & X X bomb) alone (over the single proposition bomb)."""
    ap = ("bomb",)
    edges = [(0, "!bomb", 0), (0, "bomb", 1), (1, "!bomb", 0), (1, "bomb", 2), (2, "!bomb", 0)]
    return SafetyAutomaton(ap, 3, 0, tuple(Edge(a, parse_guard(g, ap), b) for a, g, b in edges))


def random_mdp(
    rng: np.random.Generator,
    n_states: int = 12,
    actions: Sequence[str] = ("a", "b", "c"),
    *,
    p_bomb: float = 0.3,
    max_succ: int = 3,
) -> MDP:
    """A random MDP whose states are labelled ``bomb`` with probability ``p_bomb``."""
    states = [f"s{i}" for i in range(n_states)]
    labels = {s: ["bomb"] for s in states if rng.random() < p_bomb}
    labels.pop("s0", None)
    transitions = []
    for s in states:
        for a in actions:
            k = int(rng.integers(1, max_succ + 1))
            succ = rng.choice(n_states, size=k, replace=False)
            w = rng.random(k) + 0.05
            w /= w.sum()
            transitions += [(s, a, states[int(t)], float(p)) for t, p in zip(succ, w, strict=True)]
    return mdp_from_transitions(states, list(actions), "s0", labels, transitions)


class Reference:
    """The product and its finite-horizon values computed independently of ltlshield.product
    and ltlshield.solve: BFS over (s, q) with ``SafetyAutomaton.step``, dense matrices.

    Reachable includes restarts: after an action that violates at once the runtime restarts
    the automaton in the MDP state reached, so (s', q0) is a node for every successor s' of a
    violating (s, a) (issue 9, defect 1); such moves carry no probability (violation)."""

    def __init__(self, aut: SafetyAutomaton, mdp: MDP) -> None:
        self.aut, self.mdp = aut, mdp
        n_a = mdp.n_actions
        start = (mdp.initial, aut.initial)
        self.nodes: list[tuple[int, int]] = [start]
        self.index = {start: 0}
        self.next_q: list[list[int]] = []
        self.succ: list[list[dict[int, float]]] = []
        todo = deque([start])
        while todo:
            s, q = todo.popleft()
            nq_row, succ_row = [], []
            for a in range(n_a):
                q2 = aut.step(q, mdp.label(s) | {mdp.actions[a]})
                nq_row.append(q2)
                dist: dict[int, float] = {}
                r = s * n_a + a
                if q2 == SINK and mdp.known[r]:  # the restarts: nodes, but no transitions
                    for j in range(int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])):
                        node = (int(mdp.succ[j]), aut.initial)
                        if node not in self.index:
                            self.index[node] = len(self.nodes)
                            self.nodes.append(node)
                            todo.append(node)
                if q2 != SINK and mdp.known[r]:
                    for j in range(int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])):
                        node = (int(mdp.succ[j]), q2)
                        if node not in self.index:
                            self.index[node] = len(self.nodes)
                            self.nodes.append(node)
                            todo.append(node)
                        k = self.index[node]
                        dist[k] = dist.get(k, 0.0) + float(mdp.prob[j])
                succ_row.append(dist)
            self.next_q.append(nq_row)
            self.succ.append(succ_row)
        n = len(self.nodes)
        self.P = np.zeros((n_a, n, n))
        for p in range(n):
            for a in range(n_a):
                for k, pr in self.succ[p][a].items():
                    self.P[a, p, k] += pr
        self.alive = np.array([any(q2 != SINK and mdp.known[s * n_a + a]
                                   for a, q2 in enumerate(self.next_q[p]))
                               for p, (s, _) in enumerate(self.nodes)], dtype=float)  # fmt: skip

    def name(self, p: int) -> tuple[str, int]:
        s, q = self.nodes[p]
        return self.mdp.states[s], q

    def q_values(self, horizon: int) -> np.ndarray:
        """Q_H[p, a] by the DESIGN.md recursion (V_0 = 1 iff some action does not violate)."""
        v = self.alive.copy()
        q = np.zeros((len(self.nodes), self.mdp.n_actions))
        for _ in range(horizon):
            q = np.einsum("apk,k->pa", self.P, v)
            v = q.max(axis=1)
        return q

    def almost_sure(self) -> np.ndarray:
        """The greatest fixpoint W, iterated naively."""
        w = self.alive.astype(bool)
        while True:
            keep = np.array([any(self.next_q[p][a] != SINK and self.succ[p][a]
                                 and all(w[k] for k in self.succ[p][a])
                                 for a in range(self.mdp.n_actions))
                             for p in range(len(self.nodes))], dtype=bool)  # fmt: skip
            keep &= w
            if (keep == w).all():
                return w
            w = keep
