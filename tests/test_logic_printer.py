"""Printer: Spot syntax, minimal parentheses, quoting; parse(print(f)) is f."""

from __future__ import annotations

import copy
import pickle
import random

import pytest
from formula_gen import formulas, random_formula
from hypothesis import given, settings
from hypothesis import strategies as st

from ltlshield.logic import ast
from ltlshield.logic.parser import parse_formula
from ltlshield.logic.printer import quote_ap, to_spot

a, b, c = (ast.ap(n) for n in "abc")

WEIRD_NAMES = (
    "a",
    "X0",
    "F1x",
    "Ua",
    "U",
    "V",
    "xor",
    "true",
    "False",
    "a b",
    'q"x',
    "1x",
    "é",
    "a\\b",
)


@pytest.mark.parametrize(
    ("formula", "text"),
    [
        (ast.until(a, ast.until(b, c)), "a U b U c"),
        (ast.until(ast.until(a, b), c), "(a U b) U c"),
        (ast.and_(ast.not_(a), b), "!a & b"),
        (ast.not_(ast.and_(a, b)), "!(a & b)"),
        (ast.implies(a, ast.implies(b, c)), "a -> b -> c"),
        (ast.implies(ast.implies(a, b), c), "(a -> b) -> c"),
        (ast.xor(ast.xor(a, b), c), "a xor b xor c"),
        (ast.xor(a, ast.xor(b, c)), "a xor (b xor c)"),
        (ast.or_(a, ast.and_(b, c)), "a | b & c"),
        (ast.and_(a, ast.or_(b, c)), "a & (b | c)"),
        (ast.until(ast.eventually(a), b), "F a U b"),
        (ast.eventually(ast.until(a, b)), "F(a U b)"),
        (ast.always(ast.implies(a, ast.next_n(2, b))), "G(a -> X[2] b)"),
        (ast.always(ast.not_(a)), "G !a"),
        (ast.next_(ast.next_(a)), "X X a"),
        (ast.eventually_bounded(1, None, a), "F[1..] a"),
        (ast.always_bounded(0, 3, ast.or_(a, b)), "G[0..3](a | b)"),
        (ast.and_(ast.true(), ast.false()), "true & false"),
        (ast.ap("a b"), '"a b"'),
    ],
)
def test_printed_form(formula: ast.Formula, text: str) -> None:
    assert to_spot(formula) == text
    assert parse_formula(text) is formula


@pytest.mark.parametrize(
    ("name", "quoted"),
    [
        ("a", "a"),
        ("X0", "X0"),
        ("F1x", "F1x"),
        ("Ua", "Ua"),
        ("a.b_c9", "a.b_c9"),
        ("U", '"U"'),
        ("V", '"V"'),
        ("xor", '"xor"'),
        ("true", '"true"'),
        ("FALSE", '"FALSE"'),
        ("Fa", '"Fa"'),
        ("Xa", '"Xa"'),
        ("1x", '"1x"'),
        ("a b", '"a b"'),
        ('q"x', '"q\\"x"'),
        ("é", '"é"'),
    ],
)
def test_quote_ap(name: str, quoted: str) -> None:
    assert quote_ap(name) == quoted
    assert parse_formula(quoted) is ast.ap(name)


@settings(max_examples=300, deadline=None)
@given(formulas(aps=("a", "b", "c"), max_depth=6))
def test_round_trip(f: ast.Formula) -> None:
    assert parse_formula(to_spot(f)) is f


@settings(max_examples=150, deadline=None)
@given(formulas(aps=WEIRD_NAMES, max_depth=4))
def test_round_trip_with_names_that_need_quoting(f: ast.Formula) -> None:
    assert parse_formula(to_spot(f)) is f


@given(st.text(min_size=1, max_size=12))
@settings(max_examples=200, deadline=None)
def test_any_name_round_trips(name: str) -> None:
    assert parse_formula(quote_ap(name)) is ast.ap(name)


def test_round_trip_seeded_deep() -> None:
    rng = random.Random(7)
    for _ in range(200):
        f = random_formula(rng, ("a", "b"), 8)
        assert parse_formula(to_spot(f)) is f


def test_pickle_and_copy_keep_identity() -> None:
    f = parse_formula('G("a b" -> X[2] F[1..] c) & (d W e)')
    assert pickle.loads(pickle.dumps(f)) is f
    assert copy.deepcopy(f) is f


def test_deep_formula_prints_iteratively() -> None:
    f = ast.ap("a")
    for i in range(100_000):
        f = ast.next_(f) if i % 2 else ast.until(ast.ap("b"), f)
    text = to_spot(f)
    assert text.startswith("X(b U X(b U ")
    assert parse_formula(text) is f
    assert len(repr(f)) < 300
