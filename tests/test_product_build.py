"""The product: checked state by state against a plain-Python construction from the definition."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from ltlshield.automata.safety import SINK, Edge, SafetyAutomaton
from ltlshield.errors import ModelError
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.mdp.generate import random_mdp
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP, build_product

P_, NP_ = ((0, True),), ((0, False),)


def bomb_monitor(prop: str = "p") -> SafetyAutomaton:
    """G !(p & X p & X X p): q counts the consecutive p-steps read so far."""
    yes, no = (P_,), (NP_,)
    edges = (Edge(0, no, 0), Edge(0, yes, 1), Edge(1, no, 0), Edge(1, yes, 2), Edge(2, no, 0))
    return SafetyAutomaton((prop,), 3, 0, edges)


def action_monitor() -> SafetyAutomaton:
    """G !(r & a1) & G (p -> X !a0) over labels and action propositions."""
    # ap: 0 = r, 1 = a1, 2 = p, 3 = a0; state 1 = "the last state had p"
    ok0 = (((0, False), (2, False)), ((1, False), (2, False)))
    to1 = (((0, False), (2, True)), ((1, False), (2, True)))
    ok1 = tuple((*c, (3, False)) for c in ok0)
    to1b = tuple((*c, (3, False)) for c in to1)
    edges = (Edge(0, ok0, 0), Edge(0, to1, 1), Edge(1, ok1, 0), Edge(1, to1b, 1))
    return SafetyAutomaton(("r", "a1", "p", "a0"), 2, 0, edges)


def reference(aut: SafetyAutomaton, mdp: MDP, starts: list[int]) -> dict:  # type: ignore[type-arg]
    """{(s, q): {action: None if violating/unknown else {(s', q'): prob}}} by BFS over dicts."""
    out: dict = {}  # type: ignore[type-arg]
    todo = deque((s, aut.initial) for s in starts)
    seen = set(todo)
    while todo:
        s, q = todo.popleft()
        rows = {}
        for a, name in enumerate(mdp.actions):
            r = mdp.row(s, a)
            q2 = aut.step(q, mdp.label(s) | {name})
            if q2 == SINK or not mdp.known[r]:
                rows[name] = None
                continue
            succ = {}
            for j in range(int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])):
                key = (int(mdp.succ[j]), q2)
                succ[key] = float(mdp.prob[j])
                if key not in seen:
                    seen.add(key)
                    todo.append(key)
            rows[name] = succ
        out[(s, q)] = rows
    return out


def as_dict(prod: ProductMDP) -> dict:  # type: ignore[type-arg]
    out = {}
    n_a = prod.n_actions
    for p in range(prod.n_states):
        rows = {}
        for a, name in enumerate(prod.mdp.actions):
            r = p * n_a + a
            lo, hi = int(prod.row_ptr[r]), int(prod.row_ptr[r + 1])
            if lo == hi:
                rows[name] = None
                continue
            rows[name] = {
                (int(prod.s_of[j]), int(prod.q_of[j])): float(x)
                for j, x in zip(prod.succ[lo:hi], prod.prob[lo:hi], strict=True)
            }
        out[(int(prod.s_of[p]), int(prod.q_of[p]))] = rows
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("which", ["bomb", "action"])
def test_product_matches_definition(seed: int, which: str) -> None:
    mdp = random_mdp(30, 3, seed=seed, unknown=0.1)
    aut = bomb_monitor() if which == "bomb" else action_monitor()
    starts = [0] if seed % 2 else [0, 5, 7]
    prod = build_product(aut, mdp, initial_states=starts)
    assert as_dict(prod) == reference(aut, mdp, starts)
    # indices and bookkeeping
    assert prod.succ.dtype == np.int32 and prod.s_of.dtype == np.int32
    assert [int(prod.s_of[p]) for p in prod.initial_states] == starts
    keys = list(zip(prod.s_of.tolist(), prod.q_of.tolist(), strict=True))
    assert len(set(keys)) == prod.n_states
    s = np.array([k[0] for k in keys] + [1, 2])
    q = np.array([k[1] for k in keys] + [7, -1])
    assert prod.index_of(s, q).tolist() == [*range(prod.n_states), -1, -1]
    # next_q is δ for every row, SINK exactly where the automaton rejects
    for p, (sp, qp) in enumerate(keys):
        for a, name in enumerate(mdp.actions):
            assert prod.next_q[p * 3 + a] == aut.step(qp, mdp.label(sp) | {name})
    assert (prod.known == mdp.known[(prod.s_of[:, None] * 3 + np.arange(3)).ravel()]).all()


def test_action_props_and_unknown_propositions() -> None:
    mdp = mdp_from_transitions(
        ["x", "y"], ["go", "wait"], "x", {},
        [("x", "go", "y", 1.0), ("x", "wait", "x", 1.0), ("y", "go", "y", 1.0)],
    )  # fmt: skip
    # G !moving: "moving" is the proposition of "go" only under the custom mapping
    aut = SafetyAutomaton(("moving",), 1, 0, (Edge(0, (((0, False),),), 0),))
    default = build_product(aut, mdp)
    assert default.enabled.tolist() == [
        True,
        True,
        True,
        False,
    ]  # "moving" stays false; (y, wait) unknown
    custom = build_product(aut, mdp, action_props={"go": frozenset({"moving"})})
    assert custom.violating.tolist() == [True, False] and custom.n_states == 1
    with pytest.raises(ModelError):
        build_product(aut, mdp, action_props={"fly": frozenset()})
    with pytest.raises(ModelError):
        build_product(aut, mdp, initial_states=[5])


def test_networkx_view() -> None:
    mdp = random_mdp(8, 2, seed=3)
    prod = build_product(bomb_monitor(), mdp)
    g = prod.to_networkx()
    assert g.number_of_nodes() == prod.n_states + 1
    viol = int(prod.violating.sum())
    assert g.number_of_edges() == prod.n_transitions + viol
    assert g.nodes[prod.initial]["s"] == mdp.states[mdp.initial]


def test_sparse_key_index_gives_the_same_product(monkeypatch: pytest.MonkeyPatch) -> None:
    from ltlshield import product as product_module

    mdp = random_mdp(40, 3, seed=9, label_density=0.4)
    dense = build_product(action_monitor(), mdp, initial_states=[0, 4])
    monkeypatch.setattr(product_module.KeyIndex, "DENSE_LIMIT", 0)
    sparse = build_product(action_monitor(), mdp, initial_states=[0, 4])
    for field in ("s_of", "q_of", "next_q", "row_ptr", "succ", "prob", "sorted_keys"):
        np.testing.assert_array_equal(getattr(dense, field), getattr(sparse, field))


def test_unsatisfiable_spec_is_refused() -> None:
    mdp = random_mdp(3, 2, seed=0)
    with pytest.raises(ModelError, match="rejects every behaviour"):
        build_product(SafetyAutomaton(("p",), 0, -1, ()), mdp)
