"""Formulas within the documented bounds translate in seconds; others are refused at once
(issue 12, class 2). Times are generous: the machine is shared (docs/limits.md has figures)."""

from __future__ import annotations

import time

import pytest
from test_automata_support import minimality_problems

from ltlshield.automata.translate import translate
from ltlshield.cli import main
from ltlshield.errors import SpecError
from ltlshield.logic.bounded import MAX_DEPTH, MAX_WINDOW_PRODUCT


def _timed(text: str) -> tuple[int, float]:
    start = time.perf_counter()
    aut = translate(text)
    return aut.n_states, time.perf_counter() - start


@pytest.mark.parametrize(("k", "limit"), [(1000, 4.0), (4000, 10.0)])
def test_long_bounded_always_is_fast(k: int, limit: float) -> None:
    """``G[0..1000] a`` took 6.4 s (Moore: one refinement round per state); 4000 over 100 s."""
    n, seconds = _timed(f"G[0..{k}] a")
    assert n == k + 2 and seconds < limit


@pytest.mark.slow
def test_bounds_at_the_limit_are_seconds() -> None:
    for text, states in [("F[0..10000] a", 10002), ("G[0..10000] a", 10002)]:
        n, seconds = _timed(text)
        assert n == states and seconds < 30.0, (text, seconds)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("G[0..10000] G[0..10000] a", "looks 20000 steps ahead"),
        ("G[0..5000] X[5000] F[0..5000] a", "looks 15000 steps ahead"),
        ("X " * 20000 + "a", f"more than the limit {MAX_DEPTH}"),
        ("G(a -> " + "X(" * 12000 + "b" + ")" * 12001, f"more than the limit {MAX_DEPTH}"),
        ("G[0..300] F[0..300] a", f"windows of 90601 steps.*limit {MAX_WINDOW_PRODUCT}"),
        ("G[0..1000] G[0..1000] a", "windows of 1002001 steps"),
    ],
)
def test_too_large_formulas_are_refused_at_once(text: str, message: str) -> None:
    """These hung for minutes at up to 1.1 GB (the X chain bypassed the bound check)."""
    start = time.perf_counter()
    with pytest.raises(SpecError, match=message):
        translate(text)
    assert time.perf_counter() - start < 3.0


def test_refusal_is_one_line_on_the_cli(capsys) -> None:
    assert main(["translate", "G[0..5000] X[5000] F[0..5000] a"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "docs/limits.md" in err


def test_nested_windows_within_the_limit_are_minimal() -> None:
    n, seconds = _timed("G[0..30] F[0..30] a")
    assert n == 497 and seconds < 10.0  # the size the Moore-minimized translation had
    assert minimality_problems(translate("G[0..12] X[3] F[0..5] a")) == []


def test_hopcroft_matches_moore_on_redundant_automata() -> None:
    """The quotient of an automaton with many equivalent states equals Moore's."""
    from ltlshield.automata.bdd import new_manager
    from ltlshield.automata.minimize import SymbolicAutomaton, minimize

    bdd = new_manager(["p0", "p1"])
    a, b = bdd.var("p0"), bdd.var("p1")
    # a chain of 3 copies of the two-state "never two b in a row" monitor, plus a loop state
    n = 7
    edges: list[list[tuple[int, object]]] = []
    for q in range(6):
        pair, second = divmod(q, 2)
        nxt = (2 * ((pair + 1) % 3)) if pair < 3 else 0
        edges.append([(nxt, ~b), (nxt + 1, b)] if second == 0 else [(nxt, ~b)])
    edges.append([(6, a | ~a)])
    aut = SymbolicAutomaton(0, edges, [a] * n)
    out = minimize(aut)
    assert out.n_states == 2
    assert sorted(len(e) for e in out.edges) == [1, 2]


def test_a_thousand_propositions_translate_without_recursion() -> None:
    """``G(p0 | ... | p999)`` was ``internal error: RecursionError`` (ISOP recursed per level)."""
    from ltlshield.logic import ast

    f = ast.always(ast.or_(*[ast.ap(f"p{i}") for i in range(1000)]))
    start = time.perf_counter()
    aut = translate(f)
    assert aut.n_states == 1 and len(aut.edges[0].guard) == 1000
    assert time.perf_counter() - start < 10.0


def test_too_many_propositions_are_refused_at_once() -> None:
    """10^5 propositions hung (and crashed inside CUDD): refused before any BDD is built."""
    from ltlshield.automata.limits import MAX_PROPOSITIONS
    from ltlshield.logic import ast

    f = ast.always(ast.or_(*[ast.ap(f"p{i}") for i in range(MAX_PROPOSITIONS + 1)]))
    start = time.perf_counter()
    with pytest.raises(SpecError, match=f"more than the limit {MAX_PROPOSITIONS}"):
        translate(f)
    assert time.perf_counter() - start < 3.0


@pytest.mark.slow
def test_bdd_blowup_is_refused_by_the_memory_limit() -> None:
    """``G(p0 & X p1 | p1 & X p2 | ...)`` needs 2^n BDD nodes with propositions on top: it took
    6 GB before; now CUDD stops at MAX_BDD_BYTES and the formula is refused."""
    from ltlshield.logic import ast

    n = 4096
    p = [ast.ap(f"p{i}") for i in range(n)]
    f = ast.always(ast.or_(*[ast.and_(p[i], ast.next_(p[(i + 1) % n])) for i in range(n)]))
    with pytest.raises(SpecError, match="BDDs need more than"):
        translate(f)


@pytest.mark.parametrize("text", ["[](a -> ()b)", "[](a -> () b)", "G(a -> ○b)"])
def test_spot_spellings_of_next(text: str) -> None:
    """Spot's ``()`` for X was refused although ``[]`` and ``<>`` worked (issue 12, class 13)."""
    from ltlshield.logic.parser import parse_formula

    assert parse_formula(text) is parse_formula("G(a -> X b)")
