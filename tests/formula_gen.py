"""Random LTL formulas for property tests: a hypothesis strategy and a seeded generator.

``safety_only=True`` draws from Spot's syntactic safety fragment in negation normal form:
literals, true/false, &, |, X, G, R, W, X[n], and G[a..b]/F[a..b] with finite bounds.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

from hypothesis import strategies as st

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

MAX_TEST_BOUND = 3
"""Bounds of X[n], F[a..b], G[a..b] are drawn from 0..MAX_TEST_BOUND (keeps oracles fast)."""

UNARY_ALL = ("!", "X", "F", "G", "X[n]", "F[a..b]", "G[a..b]", "F[a..]", "G[a..]")
BINARY_ALL = ("&", "|", "xor", "->", "<->", "U", "R", "W", "M")
UNARY_SAFETY = ("X", "G", "X[n]", "F[a..b]", "G[a..b]")
BINARY_SAFETY = ("&", "|", "R", "W")

_BINARY: dict[str, Callable[[Formula, Formula], Formula]] = {
    "&": lambda a, b: ast.and_(a, b),
    "|": lambda a, b: ast.or_(a, b),
    "xor": ast.xor,
    "->": ast.implies,
    "<->": ast.equiv,
    "U": ast.until,
    "R": ast.release,
    "W": ast.weak_until,
    "M": ast.strong_release,
}


def _unary(op: str, f: Formula, lo: int, width: int) -> Formula:
    if op == "!":
        return ast.not_(f)
    if op == "X":
        return ast.next_(f)
    if op == "F":
        return ast.eventually(f)
    if op == "G":
        return ast.always(f)
    if op == "X[n]":
        return ast.next_n(lo, f)
    if op == "F[a..b]":
        return ast.eventually_bounded(lo, lo + width, f)
    if op == "G[a..b]":
        return ast.always_bounded(lo, lo + width, f)
    if op == "F[a..]":
        return ast.eventually_bounded(lo, None, f)
    if op == "G[a..]":
        return ast.always_bounded(lo, None, f)
    raise ValueError(op)


def _leaf(aps: Sequence[str], choice: int, negate: bool, safety_only: bool) -> Formula:
    if choice >= len(aps):
        return ast.const(choice == len(aps))
    leaf = ast.ap(aps[choice])
    return ast.not_(leaf) if negate and safety_only else leaf


@st.composite
def _formulas(draw: st.DrawFn, aps: tuple[str, ...], depth: int, safety_only: bool) -> Formula:
    if depth <= 0 or draw(st.integers(0, 3)) == 0:
        choice = draw(st.integers(0, len(aps) + 1))
        return _leaf(aps, choice, draw(st.booleans()), safety_only)
    unary = UNARY_SAFETY if safety_only else UNARY_ALL
    binary = BINARY_SAFETY if safety_only else BINARY_ALL
    op = draw(st.sampled_from(unary + binary))
    if op in _BINARY:
        left = draw(_formulas(aps, depth - 1, safety_only))
        right = draw(_formulas(aps, depth - 1, safety_only))
        return _BINARY[op](left, right)
    lo = draw(st.integers(0, MAX_TEST_BOUND))
    width = draw(st.integers(0, MAX_TEST_BOUND - 1))
    return _unary(op, draw(_formulas(aps, depth - 1, safety_only)), lo, width)


def formulas(
    aps: Sequence[str] = ("a", "b", "c"), max_depth: int = 4, safety_only: bool = False
) -> st.SearchStrategy[Formula]:
    """Hypothesis strategy of formulas over ``aps`` with nesting depth at most ``max_depth``."""
    return _formulas(tuple(aps), max_depth, safety_only)


def random_formula(
    rng: random.Random, aps: Sequence[str], depth: int, safety_only: bool = False
) -> Formula:
    """A seeded random formula over ``aps`` of nesting depth at most ``depth``."""
    if depth <= 0 or rng.randrange(4) == 0:
        return _leaf(aps, rng.randrange(len(aps) + 2), rng.random() < 0.5, safety_only)
    unary = UNARY_SAFETY if safety_only else UNARY_ALL
    binary = BINARY_SAFETY if safety_only else BINARY_ALL
    op = rng.choice(unary + binary)
    if op in _BINARY:
        left = random_formula(rng, aps, depth - 1, safety_only)
        return _BINARY[op](left, random_formula(rng, aps, depth - 1, safety_only))
    lo, width = rng.randrange(MAX_TEST_BOUND + 1), rng.randrange(MAX_TEST_BOUND)
    return _unary(op, random_formula(rng, aps, depth - 1, safety_only), lo, width)


@st.composite
def lassos(
    draw: st.DrawFn, aps: Sequence[str] = ("a", "b", "c"), max_prefix: int = 3, max_loop: int = 3
) -> tuple[list[frozenset[str]], list[frozenset[str]]]:
    """Hypothesis strategy of lasso words (prefix, loop) over ``aps`` (loop non-empty)."""
    letter = st.frozensets(st.sampled_from(tuple(aps)))
    prefix = draw(st.lists(letter, max_size=max_prefix))
    loop = draw(st.lists(letter, min_size=1, max_size=max_loop))
    return prefix, loop


def random_lasso(
    rng: random.Random, aps: Sequence[str], max_prefix: int = 3, max_loop: int = 3
) -> tuple[list[frozenset[str]], list[frozenset[str]]]:
    """A seeded random lasso word (prefix, loop) over ``aps``."""

    def letter() -> frozenset[str]:
        return frozenset(a for a in aps if rng.random() < 0.5)

    prefix = [letter() for _ in range(rng.randrange(max_prefix + 1))]
    loop = [letter() for _ in range(1 + rng.randrange(max_loop))]
    return prefix, loop
