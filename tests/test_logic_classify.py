"""Spot's syntactic classes on Dwyer's specification patterns, and the safety verdict."""

from __future__ import annotations

import pytest
from formula_gen import formulas, lassos
from hypothesis import given, settings
from ltl_oracle import holds

from ltlshield.errors import NotSafetyError
from ltlshield.logic import ast
from ltlshield.logic.classify import classify, require_safety, safety_verdict, syntactic_classes
from ltlshield.logic.nnf import is_nnf
from ltlshield.logic.parser import parse_formula

Word = tuple[list[frozenset[str]], list[frozenset[str]]]

# Dwyer, Avrunin & Corbett's patterns as Spot writes them (genltl --dac-patterns), with the
# class Spot's syntactic rules give them (derived by hand from is_syntactic_safety & co.).
DWYER = [
    ("absence, globally", "G !p", "safety"),
    ("absence, before r", "F r -> (!p U r)", "obligation"),
    ("absence, after q", "G(q -> G !p)", "safety"),
    ("absence, between q and r", "G((q & !r & F r) -> (!p U r))", "recurrence"),
    ("absence, after q until r", "G(q & !r -> (!p W r))", "safety"),
    ("existence, globally", "F p", "guarantee"),
    ("existence, before r", "G !r | F(p & F r)", "obligation"),
    ("existence, after q", "G !q | F(q & F p)", "obligation"),
    ("existence, between q and r", "G(q & !r -> (!r W (p & !r)))", "safety"),
    ("existence, after q until r", "G(q & !r -> (!r U (p & !r)))", "recurrence"),
    ("universality, globally", "G p", "safety"),
    ("universality, before r", "F r -> (p U r)", "obligation"),
    ("universality, after q", "G(q -> G p)", "safety"),
    ("universality, between q and r", "G((q & !r & F r) -> (p U r))", "recurrence"),
    ("universality, after q until r", "G(q & !r -> (p W r))", "safety"),
    ("precedence, globally", "!p W s", "safety"),
    ("precedence, before r", "F r -> (!p U (s | r))", "obligation"),
    ("precedence, after q", "G !q | F(q & (!p W s))", "persistence"),
    ("precedence, between q and r", "G((q & !r & F r) -> (!p U (s | r)))", "recurrence"),
    ("precedence, after q until r", "G(q & !r -> (!p W (s | r)))", "safety"),
    ("response, globally", "G(p -> F s)", "recurrence"),
    ("response, after q", "G(q -> G(p -> F s))", "recurrence"),
    ("response, between q and r", "G((q & !r & F r) -> (p -> (!r U (s & !r))) U r)", "recurrence"),
    ("bounded response", "G(p -> F[0..3] s)", "safety"),
    ("bounded invariance", "G(p -> G[1..3] s)", "safety"),
]

# Manna & Pnueli's canonical members of each class.
CANONICAL = [
    ("G a", "safety"),
    ("F a", "guarantee"),
    ("G a | F b", "obligation"),
    ("G F a", "recurrence"),
    ("F G a", "persistence"),
    ("G F a | F G b", "reactivity"),
    ("a", "safety"),
    ("X[3] a", "safety"),
    ("F[1..2] a", "safety"),
    ("F[1..] a", "guarantee"),
    ("G[1..] a", "safety"),
    ("a U b", "guarantee"),
    ("a M b", "guarantee"),
    ("a R b", "safety"),
    ("!(a U b)", "safety"),
    ("!F G a", "recurrence"),
    ("G a <-> F b", "obligation"),
    ("G F a <-> b", "reactivity"),
]


@pytest.mark.parametrize(("name", "text", "klass"), DWYER, ids=[n for n, _, _ in DWYER])
def test_dwyer_patterns(name: str, text: str, klass: str) -> None:
    assert classify(parse_formula(text)) == klass


@pytest.mark.parametrize(("text", "klass"), CANONICAL)
def test_canonical_classes(text: str, klass: str) -> None:
    assert classify(parse_formula(text)) == klass


def test_boolean_formulas_are_in_every_class() -> None:
    classes = syntactic_classes(parse_formula("a & !b | c"))
    assert classes == {
        "safety",
        "guarantee",
        "obligation",
        "recurrence",
        "persistence",
        "reactivity",
    }


def test_verdict_on_grid_world_spec() -> None:
    f = parse_formula("G !wall & G !outside & G !(bomb & X bomb & X X bomb)")
    v = safety_verdict(f)
    assert v.ok and v.klass == "safety" and v.reason == ""
    assert v.formula is parse_formula("G !wall & G !outside & G(!bomb | X !bomb | X X !bomb)")


def test_verdict_expands_bounded_operators() -> None:
    v = safety_verdict(parse_formula("G(a -> X[2] b)"))
    assert v.ok and v.formula is parse_formula("G(!a | X X b)")


@pytest.mark.parametrize(
    ("text", "culprit", "klass"),
    [
        ("F goal", "F goal", "guarantee"),
        ("G !wall & F goal", "F goal", "obligation"),
        ("G(req -> F grant)", "F grant", "recurrence"),
        ("a U b", "a U b", "guarantee"),
        ("F[3..] a", "F a", "guarantee"),
    ],
)
def test_verdict_explains_refusal(text: str, culprit: str, klass: str) -> None:
    v = safety_verdict(parse_formula(text))
    assert not v.ok and v.klass == klass
    assert v.reason.startswith(f"{culprit} is a liveness objective (")
    assert v.reason.endswith("put it in the reward, not the shield")
    with pytest.raises(NotSafetyError, match="put it in the reward"):
        require_safety(parse_formula(text), source="spec.ltl")


def test_simplification_can_rescue_a_formula() -> None:
    # a U false is false and F false is false: trivially safety after simplification.
    assert safety_verdict(parse_formula("G a | (b U false) | F false")).ok
    assert safety_verdict(parse_formula("a M false | G a")).ok
    assert safety_verdict(parse_formula("G((a U b) | G a)")).ok  # = G(a W b)


@settings(max_examples=200, deadline=None)
@given(formulas(max_depth=4), lassos())
def test_verdict_formula_is_equivalent_nnf(f: ast.Formula, word: Word) -> None:
    v = safety_verdict(f)
    assert is_nnf(v.formula)
    assert not any(n.op in (ast.XN, ast.FB, ast.GB) for n in v.formula.subformulas())
    assert holds(v.formula, *word) == holds(f, *word)
    assert v.ok == (classify(v.formula) == "safety")


@settings(max_examples=200, deadline=None)
@given(formulas(max_depth=4, safety_only=True))
def test_safety_only_generator_yields_safety(f: ast.Formula) -> None:
    assert classify(f) == "safety" and safety_verdict(f).ok
