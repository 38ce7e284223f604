"""Obligations: their closure and the syntactic implication test (sound by the oracle)."""

from __future__ import annotations

import random

from formula_gen import random_formula, random_lasso
from ltl_oracle import holds

from ltlshield.automata.obligations import Implication, closure, implies
from ltlshield.logic.bounded import expand_bounded
from ltlshield.logic.parser import parse_formula

APS = ("a", "b")


def test_closure_of_bounded_response() -> None:
    f = expand_bounded(parse_formula("G(!a | F[1..3] b)"))
    obs = [str(o) for o in closure(f)]
    assert obs == ["G(!a | X(b | X(b | X b)))", "b | X(b | X b)", "b | X b", "b"]


def test_deadlines_imply_later_deadlines() -> None:
    obs = closure(expand_bounded(parse_formula("G(!a | F[1..4] b)")))
    # obligations 1.. are "b within 3, 2, 1, 0 steps": the tighter implies the looser.
    for i in range(1, len(obs)):
        for j in range(1, len(obs)):
            assert implies(obs[i], obs[j]) == (i >= j)
    long_g = closure(expand_bounded(parse_formula("G(!a | G[0..3] b)")))
    for i in range(1, len(long_g)):
        for j in range(1, len(long_g)):
            assert implies(long_g[i], long_g[j]) == (i <= j)


def test_deep_chains_do_not_overflow_the_stack() -> None:
    obs = closure(expand_bounded(parse_formula("G(!a | F[1..2000] b)")))
    assert implies(obs[-5], obs[1])
    assert not implies(obs[1], obs[-5])


def test_implication_is_sound_on_random_pairs() -> None:
    rng = random.Random(5)
    proven = 0
    for _ in range(3000):
        a = expand_bounded(random_formula(rng, APS, depth=3, safety_only=True))
        b = expand_bounded(random_formula(rng, APS, depth=3, safety_only=True))
        for x, y in ((a, b), (a, a.children[0] if a.children else b)):
            if x is y or not Implication().imp(x, y):
                continue
            proven += 1
            for _ in range(15):
                prefix, loop = random_lasso(rng, APS, max_prefix=3, max_loop=3)
                if holds(x, prefix, loop):
                    assert holds(y, prefix, loop), (str(x), str(y), prefix, loop)
    assert proven > 100  # the test exercised the rules


def test_canonical_keys_keep_the_explored_graph_linear() -> None:
    """Before minimization: k + 1 explored states, not 2^k sets of pending deadlines."""
    from ltlshield.automata.translate import _Progression

    for text in ("G(!a | F[1..12] b)", "G(!a | G[0..12] b)"):
        f = expand_bounded(parse_formula(text))
        explored = _Progression(f, ("a", "b")).explore()
        assert explored.n_states == 13, text
