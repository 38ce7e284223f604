"""Obligations: their closure and the syntactic implication test (sound by the oracle)."""

from __future__ import annotations

import random

from formula_gen import random_formula, random_lasso
from ltl_oracle import holds

from ltlshield.automata.obligations import Implication, closure, depth_windows, implies
from ltlshield.logic import ast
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


def _safety_nnf(rng: random.Random, aps: tuple[str, ...], depth: int) -> ast.Formula:
    from ltlshield.logic.classify import require_safety

    return require_safety(random_formula(rng, aps, depth=depth, safety_only=True), source="t")


def test_depth_window_filter_never_hides_a_proven_implication() -> None:
    """``imp(a, b)`` True implies that a's depth window contains b's (canonical.py's filter)."""
    rng = random.Random(11)
    proven = refused = 0
    for _ in range(1500):
        a, b = _safety_nnf(rng, APS, 4), _safety_nnf(rng, APS, 4)
        pool = closure(a) + closure(b) + [a, b]
        pool += [rng.choice(list(a.subformulas())), rng.choice(list(b.subformulas()))]
        windows = dict(zip((p.id for p in pool), depth_windows(pool), strict=True))
        for _ in range(6):
            x, y = rng.choice(pool), rng.choice(pool)
            (lx, hx), (ly, hy) = windows[x.id], windows[y.id]
            if Implication().imp(x, y):
                proven += x is not y
                assert lx <= ly and hx >= hy, (str(x), str(y), windows[x.id], windows[y.id])
            else:
                refused += 1
    assert proven > 300 and refused > 300  # both sides exercised


def test_depth_windows_of_chains() -> None:
    obs = closure(expand_bounded(parse_formula("G(!a | F[1..4] b) & G(!c | G[0..3] d)")))
    windows = {str(o): w for o, w in zip(obs, depth_windows(obs), strict=True)}
    assert windows["b | X(b | X b)"] == (2, 0)  # OR-chain of length 2: (max low + 2, min high)
    assert windows["d & X(d & X d)"] == (0, 2)  # AND-chain of length 2: (min low, max high + 2)
    xs = closure(expand_bounded(parse_formula("G X[5] a")))
    assert depth_windows(xs) == [(5, float("inf"))] + [(k, k) for k in range(4, -1, -1)]


def test_canonical_candidate_bitsets_match_the_pairwise_filter() -> None:
    """The bitsets ``_implied_by``/``_may_imply`` are exactly the pairs ``_passes`` admits,
    and ``implies`` answers as before the filter: the full ``Implication`` on the pairs whose
    propositions are included (the earlier, deliberate restriction: skipping is sound)."""
    from ltlshield.automata.translate import _Progression

    rng = random.Random(3)
    for _ in range(150):
        f = _safety_nnf(rng, ("a", "b", "c"), 5)
        prog = _Progression(f, tuple(sorted(f.atomic_propositions())))
        canon = prog.canon
        n = len(prog.obligations)
        for i in range(n):
            below = {j for j in range(n) if j != i and canon._passes(i, j)}
            above = {k for k in range(n) if k != i and canon._passes(k, i)}
            assert {j for j in range(n) if canon._may_imply(i) >> j & 1} == below
            assert {k for k in range(n) if canon._implied_by(i) >> k & 1} == above
            for j in range(n):
                a, b = prog.obligations[i], prog.obligations[j]
                old = i == j or (
                    b.atomic_propositions() <= a.atomic_propositions() and Implication().imp(a, b)
                )
                assert canon.implies(i, j) == old, (str(a), str(b))
