"""The lasso-word oracle itself, and meaning preservation of NNF, expansion and simplification."""

from __future__ import annotations

import random

import pytest
from formula_gen import formulas, lassos, random_formula, random_lasso
from hypothesis import given, settings
from ltl_oracle import holds, values

from ltlshield.errors import SpecError
from ltlshield.logic import ast
from ltlshield.logic.bounded import MAX_BOUND, expand_bounded
from ltlshield.logic.nnf import is_nnf, nnf
from ltlshield.logic.parser import parse_formula
from ltlshield.logic.simplify import simplify

Letter = frozenset[str]
Word = tuple[list[Letter], list[Letter]]

A, B = frozenset({"a"}), frozenset({"b"})
AB, E = frozenset({"a", "b"}), frozenset[str]()


def ev(text: str, prefix: list[frozenset[str]], loop: list[frozenset[str]]) -> bool:
    return holds(parse_formula(text), prefix, loop)


@pytest.mark.parametrize(
    ("text", "prefix", "loop", "expected"),
    [
        ("a", [A], [E], True),
        ("X a", [A], [E], False),
        ("X X a", [E, E], [A], True),
        ("F a", [E, E, E], [E, A], True),
        ("F a", [A], [E], True),
        ("F a", [E], [B], False),
        ("G a", [A, A], [A, AB], True),
        ("G a", [A], [A, E], False),
        ("G F a", [], [E, E, A], True),
        ("F G a", [E], [A, E], False),
        ("F G a", [E, E], [A], True),
        ("a U b", [A, A], [B], True),
        ("a U b", [A, E], [B], False),
        ("a U b", [], [A], False),
        ("a W b", [], [A], True),
        ("a W b", [A, E], [B], False),
        ("a R b", [B, B], [AB, E], True),
        ("a R b", [], [B], True),
        ("a R b", [B], [E], False),
        ("a M b", [], [B], False),
        ("a M b", [B], [AB, E], True),
        ("X[3] a", [E, E, E], [A], True),
        ("X[3] a", [E, E], [A, E], False),
        ("F[2..3] a", [E, E, E], [A, E], True),
        ("F[2..3] a", [A, E, E, E], [E], False),
        ("G[1..2] a", [E, A, A], [E], True),
        ("G[1..2] a", [E, A], [E], False),
        ("F[2..] a", [A, A], [E, E, A], True),
        ("G[2..] a", [E, E], [A], True),
        ("a xor b", [A], [E], True),
        ("a <-> b", [AB], [E], True),
        ("a -> b", [E], [E], True),
    ],
)
def test_oracle_on_hand_computed_words(
    text: str, prefix: list[Letter], loop: list[Letter], expected: bool
) -> None:
    assert ev(text, prefix, loop) is expected


@settings(max_examples=200, deadline=None)
@given(formulas(max_depth=3), lassos())
def test_oracle_is_invariant_under_unrolling(f: ast.Formula, word: Word) -> None:
    prefix, loop = word
    expected = values(f, prefix, loop)
    assert holds(f, prefix + loop, loop) == expected[0]
    assert holds(f, prefix, loop + loop) == expected[0]
    # position i of the lasso is the word's suffix from i
    for i in range(len(prefix)):
        assert holds(f, prefix[i:], loop) == expected[i]


IDENTITIES = [
    ("F a", "true U a"),
    ("G a", "!F !a"),
    ("a W b", "(a U b) | G a"),
    ("a R b", "b W (a & b)"),
    ("a R b", "!(!a U !b)"),
    ("a M b", "b U (a & b)"),
    ("a M b", "!(!a W !b)"),
    ("X[2] a", "X X a"),
    ("F[1..3] a", "X a | X X a | X X X a"),
    ("G[1..3] a", "X a & X X a & X X X a"),
    ("F[2..] a", "X X F a"),
    ("G[2..] a", "X X G a"),
    ("a xor b", "!(a <-> b)"),
    ("a -> b", "!a | b"),
    ("G F a", "G F X a"),
    ("F(a U b)", "F b"),
]


@pytest.mark.parametrize(("lhs", "rhs"), IDENTITIES)
def test_oracle_agrees_with_textbook_identities(lhs: str, rhs: str) -> None:
    f, g = parse_formula(lhs), parse_formula(rhs)
    rng = random.Random(lhs)
    for _ in range(300):
        word = random_lasso(rng, ("a", "b"), max_prefix=4, max_loop=4)
        assert holds(f, *word) == holds(g, *word), (lhs, rhs, word)


# ------------------------------------------------------------------------ NNF


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("!X a", "X !a"),
        ("!F a", "G !a"),
        ("!G a", "F !a"),
        ("!(a U b)", "!a R !b"),
        ("!(a R b)", "!a U !b"),
        ("!(a W b)", "!a M !b"),
        ("!(a M b)", "!a W !b"),
        ("!X[3] a", "X[3] !a"),
        ("!F[1..2] a", "G[1..2] !a"),
        ("!G[1..] a", "F[1..] !a"),
        ("!(a & !b)", "!a | b"),
        ("a -> b", "!a | b"),
        ("!(a -> b)", "a & !b"),
        ("a <-> b", "a & b | !a & !b"),
        ("a xor b", "a & !b | !a & b"),
        ("!!a", "a"),
    ],
)
def test_nnf_rules(text: str, expected: str) -> None:
    assert nnf(parse_formula(text)) is parse_formula(expected)


@settings(max_examples=300, deadline=None)
@given(formulas(max_depth=4), lassos())
def test_nnf_preserves_meaning(f: ast.Formula, word: Word) -> None:
    g = nnf(f)
    assert is_nnf(g)
    assert holds(g, *word) == holds(f, *word)


# ------------------------------------------------------------------------ bounded


@settings(max_examples=300, deadline=None)
@given(formulas(max_depth=4), lassos())
def test_expand_bounded_preserves_meaning(f: ast.Formula, word: Word) -> None:
    g = expand_bounded(f)
    assert not any(n.op in (ast.XN, ast.FB, ast.GB) for n in g.subformulas())
    assert holds(g, *word) == holds(f, *word)


def test_expand_bounded_shapes() -> None:
    assert expand_bounded(parse_formula("X[2] a")) is parse_formula("X X a")
    assert expand_bounded(parse_formula("F[1..3] a")) is parse_formula("X(a | X(a | X a))")
    assert expand_bounded(parse_formula("G[0..2] a")) is parse_formula("a & X(a & X a)")
    assert expand_bounded(parse_formula("F[2..] a")) is parse_formula("X X F a")


def test_expand_bounded_at_the_limit_and_above() -> None:
    f = expand_bounded(ast.always_bounded(0, MAX_BOUND, ast.ap("a")))
    assert sum(1 for _ in f.subformulas()) == 2 * MAX_BOUND + 1  # a, and N X and N & nodes
    with pytest.raises(SpecError, match="above the limit"):
        expand_bounded(ast.next_n(MAX_BOUND + 1, ast.ap("a")))


# ------------------------------------------------------------------------ simplify


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("X true", "true"),
        ("X false", "false"),
        ("G G a", "G a"),
        ("F F a", "F a"),
        ("G true", "true"),
        ("F false", "false"),
        ("a W false", "G a"),
        ("a U false", "false"),
        ("a U true", "true"),
        ("true U a", "F a"),
        ("false R a", "G a"),
        ("a M true", "F a"),
        ("a & true", "a"),
        ("a & false", "false"),
        ("a | true", "true"),
        ("a & a & b", "a & b"),
        ("a | b | a", "a | b"),
        ("a & !a", "false"),
        ("a | !a", "true"),
        ("a & (a | b)", "a"),
        ("a | (a & b)", "a"),
        ("!!a", "a"),
        ("a -> false", "!a"),
        ("true -> a", "a"),
        ("a <-> true", "a"),
        ("a xor true", "!a"),
        ("a U a", "a"),
        ("F G F a", "G F a"),
        ("G F G a", "F G a"),
        ("F(a U b)", "F b"),
        ("F(a U b U F c)", "F c"),
        ("F(a U G F c)", "G F c"),
        ("X[0] a", "a"),
        ("X[2] X[3] a", "X[5] a"),
        ("F[2..2] a", "X[2] a"),
        ("G[0..] a", "G a"),
        ("G[1..4] true", "true"),
        ("(a U b) | G a", "a W b"),
        ("G b | c | a M b", "c | a R b"),
    ],
)
def test_simplify_rules(text: str, expected: str) -> None:
    assert simplify(parse_formula(text)) is parse_formula(expected)


@settings(max_examples=400, deadline=None)
@given(formulas(max_depth=4), lassos())
def test_simplify_preserves_meaning(f: ast.Formula, word: Word) -> None:
    assert holds(simplify(f), *word) == holds(f, *word)
    g = simplify(nnf(f))
    assert is_nnf(g)
    assert holds(g, *word) == holds(f, *word)


def test_simplify_never_grows_is_idempotent_and_keeps_meaning() -> None:
    rng = random.Random(11)
    for _ in range(500):
        f = random_formula(rng, ("a", "b"), 5)
        g = simplify(f)
        assert g.size <= f.size
        assert simplify(g) is g
        for _ in range(3):
            word = random_lasso(rng, ("a", "b"))
            assert holds(g, *word) == holds(f, *word)
