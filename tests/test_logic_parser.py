"""Parser: every operator spelling, Spot's precedence and lexical rules, bounded operators."""

from __future__ import annotations

import pytest

from ltlshield.logic import ast
from ltlshield.logic.parser import parse_formula

a, b, c, d = (ast.ap(n) for n in "abcd")
T, Fl = ast.true(), ast.false()


def p(text: str) -> ast.Formula:
    return parse_formula(text)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # negation
        ("!a", ast.not_(a)),
        ("~a", ast.not_(a)),
        ("¬a", ast.not_(a)),
        # conjunction / disjunction
        ("a & b", ast.and_(a, b)),
        ("a && b", ast.and_(a, b)),
        ("a /\\ b", ast.and_(a, b)),
        ("a ∧ b", ast.and_(a, b)),
        ("a | b", ast.or_(a, b)),
        ("a || b", ast.or_(a, b)),
        ("a \\/ b", ast.or_(a, b)),
        ("a ∨ b", ast.or_(a, b)),
        # implication, equivalence, xor
        ("a -> b", ast.implies(a, b)),
        ("a => b", ast.implies(a, b)),
        ("a --> b", ast.implies(a, b)),
        ("a <-> b", ast.equiv(a, b)),
        ("a <=> b", ast.equiv(a, b)),
        ("a <--> b", ast.equiv(a, b)),
        ("a xor b", ast.xor(a, b)),
        ("a ^ b", ast.xor(a, b)),
        # temporal
        ("X a", ast.next_(a)),
        ("F a", ast.eventually(a)),
        ("<> a", ast.eventually(a)),
        ("G a", ast.always(a)),
        ("[] a", ast.always(a)),
        ("a U b", ast.until(a, b)),
        ("a R b", ast.release(a, b)),
        ("a V b", ast.release(a, b)),
        ("a W b", ast.weak_until(a, b)),
        ("a M b", ast.strong_release(a, b)),
        # constants
        ("true", T),
        ("false", Fl),
        ("1", T),
        ("0", Fl),
        ("TRUE", T),
        ("False", Fl),
        # quoted propositions
        ('"a"', a),
        ('"a b"', ast.ap("a b")),
        ('"U"', ast.ap("U")),
        ('"true"', ast.ap("true")),
        ('"x\\"y"', ast.ap('x"y')),
        ('"back\\\\slash"', ast.ap("back\\slash")),
        # bounded operators
        ("X[3] a", ast.next_n(3, a)),
        ("X [3] a", ast.next_n(3, a)),
        ("F[2..4] a", ast.eventually_bounded(2, 4, a)),
        ("F[2:4] a", ast.eventually_bounded(2, 4, a)),
        ("F[2,4] a", ast.eventually_bounded(2, 4, a)),
        ("F[2 to 4] a", ast.eventually_bounded(2, 4, a)),
        ("G[0..5] a", ast.always_bounded(0, 5, a)),
        ("F[3..] a", ast.eventually_bounded(3, None, a)),
        ("G[3..] a", ast.always_bounded(3, None, a)),
        ("G[3..$] a", ast.always_bounded(3, None, a)),
        ("F[3..inf] a", ast.eventually_bounded(3, None, a)),
        ("X[]a", ast.next_(ast.always(a))),
        ("G[]a", ast.always(ast.always(a))),
    ],
)
def test_operator_spellings(text: str, expected: ast.Formula) -> None:
    assert p(text) is expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a U b U c", ast.until(a, ast.until(b, c))),
        ("a R b U c", ast.release(a, ast.until(b, c))),
        ("a W b M c", ast.weak_until(a, ast.strong_release(b, c))),
        ("!a & b", ast.and_(ast.not_(a), b)),
        ("!a U b", ast.until(ast.not_(a), b)),
        ("a -> b -> c", ast.implies(a, ast.implies(b, c))),
        ("a <-> b -> c", ast.equiv(a, ast.implies(b, c))),
        ("a -> b <-> c", ast.implies(a, ast.equiv(b, c))),
        ("a | b & c", ast.or_(a, ast.and_(b, c))),
        ("a & b | c", ast.or_(ast.and_(a, b), c)),
        ("a xor b | c", ast.or_(ast.xor(a, b), c)),
        ("a | b xor c", ast.or_(a, ast.xor(b, c))),
        ("a xor b & c", ast.xor(a, ast.and_(b, c))),
        ("a xor b xor c", ast.xor(ast.xor(a, b), c)),
        ("a & b U c", ast.and_(a, ast.until(b, c))),
        ("a U b & c", ast.and_(ast.until(a, b), c)),
        ("F a U b", ast.until(ast.eventually(a), b)),
        ("X a U b", ast.until(ast.next_(a), b)),
        ("G a -> F b", ast.implies(ast.always(a), ast.eventually(b))),
        ("a | b -> c & d", ast.implies(ast.or_(a, b), ast.and_(c, d))),
        ("a & b & c", ast.and_(a, b, c)),
        ("a & (b & c)", ast.and_(a, b, c)),
        ("(a | b) | c", ast.or_(a, b, c)),
        ("X[2] a U b", ast.until(ast.next_n(2, a), b)),
        ("G(a -> X[2] b)", ast.always(ast.implies(a, ast.next_n(2, b)))),
        ("!(a U b)", ast.not_(ast.until(a, b))),
        ("((a))", a),
    ],
)
def test_precedence_and_associativity(text: str, expected: ast.Formula) -> None:
    assert p(text) is expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("GFa", ast.always(ast.eventually(a))),
        ("XXq", ast.next_(ast.next_(ast.ap("q")))),
        ("FGXa", ast.eventually(ast.always(ast.next_(a)))),
        ("X0", ast.ap("X0")),
        ("F1x", ast.ap("F1x")),
        ("G2", ast.ap("G2")),
        ("X 0", ast.next_(Fl)),
        ("Ua", ast.ap("Ua")),  # an operand position: a proposition, as in Spot
        ("a Ub", ast.until(a, b)),  # after an operand: U then b, as in Spot
        ("(a)Ub", ast.until(a, b)),
        ("aUb", ast.ap("aUb")),
        ("a_b.c1", ast.ap("a_b.c1")),
        ("_x", ast.ap("_x")),
        ("truex", ast.ap("truex")),
        ("xorb", ast.ap("xorb")),
        ("Gtrue", ast.always(T)),
        ("GF a", ast.always(ast.eventually(a))),
    ],
)
def test_spot_lexical_rules(text: str, expected: ast.Formula) -> None:
    assert p(text) is expected


def test_whitespace_and_comments_are_ignored() -> None:
    assert p("  G\n(\ta ->\r\n b ) # trailing comment") is ast.always(ast.implies(a, b))


def test_hash_consing_shares_structure() -> None:
    f = p("G(a & b) | G(a & b)")
    g = p("G (a&b)")
    assert f.children[0] is g and f.children[1] is g


@pytest.mark.parametrize("depth", [100_000])
def test_deep_nesting_parses_without_recursion(depth: int) -> None:
    f = p("(" * depth + "a" + ")" * depth)
    assert f is a
    g = p("!" * depth + "a")
    for _ in range(depth):
        assert g.op == ast.NOT
        g = g.children[0]
    assert g is a


def test_large_formula_parses() -> None:
    # about 300 KB; the 10 MB case runs in test_logic_errors (slow)
    text = " & ".join(f"(p{i % 97} | X q{i % 89})" for i in range(20_000))
    f = p(text)
    assert f.op == ast.AND and len(f.children) == 20_000  # duplicates are kept, not simplified
    assert len(set(f.children)) == 97 * 89
    assert f.children[5] is ast.or_(ast.ap("p5"), ast.next_(ast.ap("q5")))


def test_right_nested_junctions_flatten() -> None:
    depth = 20_000
    f = p("a & (" * depth + "b" + ")" * depth)
    assert f.op == ast.AND and len(f.children) == depth + 1
    assert f.children[0] is a and f.children[-1] is b
    g = p("a & (b | " * 1000 + "c" + ")" * 1000)
    for _ in range(1000):
        assert g.op == ast.AND and g.children[0] is a
        g = g.children[1]
        assert g.op == ast.OR and g.children[0] is b
        g = g.children[1]
    assert g is ast.ap("c")
