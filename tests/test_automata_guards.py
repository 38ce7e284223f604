"""The runtime's guard reader: Spot-syntax Boolean formulas (and HOA labels) into DNF cubes.

Judged by brute force: the parsed guard must hold on exactly the letters where a direct
evaluation of the text (with Python's own Boolean operators) holds.
"""

from __future__ import annotations

import random
from itertools import product

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltlshield.automata.guards import guard_not, merge_cubes, parse_guard
from ltlshield.automata.safety import Guard, guard_holds, guard_to_text
from ltlshield.errors import FormatError

AP = ("a", "b", "c", "d")


def letters(ap: tuple[str, ...]) -> list[frozenset[str]]:
    return [
        frozenset(p for p, on in zip(ap, bits, strict=True) if on)
        for bits in product((0, 1), repeat=len(ap))
    ]


def truth(guard: Guard, ap: tuple[str, ...]) -> list[bool]:
    return [guard_holds(guard, letter, ap) for letter in letters(ap)]


def random_expr(rng: random.Random, depth: int) -> tuple[str, str]:
    """(guard text, equivalent Python expression over the letter set ``s``)."""
    if depth == 0 or rng.random() < 0.3:
        choice = rng.randrange(len(AP) + 2)
        if choice == len(AP):
            return rng.choice([("true", "True"), ("1", "True")])
        if choice == len(AP) + 1:
            return rng.choice([("false", "False"), ("0", "False")])
        return AP[choice], f"('{AP[choice]}' in s)"
    kind = rng.randrange(3)
    if kind == 0:
        t, p = random_expr(rng, depth - 1)
        return f"!{t}" if rng.random() < 0.5 else f"!({t})", f"(not {p})"
    (t1, p1), (t2, p2) = random_expr(rng, depth - 1), random_expr(rng, depth - 1)
    op, pop = ("&", "and") if kind == 1 else ("|", "or")
    return f"({t1} {op} {t2})", f"({p1} {pop} {p2})"


def test_random_expressions_match_brute_force() -> None:
    rng = random.Random(3)
    for _ in range(400):
        text, py = random_expr(rng, 5)
        guard = parse_guard(text, AP)
        expected = [eval(py, {}, {"s": s}) for s in letters(AP)]  # the test's own reference
        assert truth(guard, AP) == expected, text


def test_precedence_constants_and_spellings() -> None:
    assert parse_guard("a | b & c", AP) == parse_guard("a | (b & c)", AP)
    assert parse_guard("!a & b", AP) == (((0, False), (1, True)),)
    assert parse_guard("true", AP) == ((),)
    assert parse_guard("false | 0", AP) == ()
    assert parse_guard("a && b || c", AP) == parse_guard("a & b | c", AP)
    assert parse_guard("a /\\ ~b", AP) == parse_guard("a & !b", AP)
    assert parse_guard("a & !a", AP) == ()
    assert parse_guard("a | a & b", AP) == (((0, True),),)  # subsumed cube dropped


def test_quoted_and_odd_names() -> None:
    ap = ("on bomb", 'say "hi"', "X0", "t", "a.b")
    assert parse_guard('"on bomb" & !"say \\"hi\\""', ap) == (((0, True), (1, False)),)
    assert parse_guard("X0 | a.b", ap) == (((2, True),), ((4, True),))
    assert parse_guard("t", ap) == (((3, True),),)  # a proposition named t wins over `t`
    assert parse_guard("t", ("a",)) == ((),)


def test_hoa_label_mode() -> None:
    alias = parse_guard("0 & !1", ("p", "q"), indices=True)
    assert parse_guard("@x | t", ("p", "q"), indices=True, aliases={"x": alias}) == ((),)
    assert parse_guard("@x", ("p", "q"), indices=True, aliases={"x": alias}) == alias
    assert parse_guard("f", ("p",), indices=True) == ()
    with pytest.raises(FormatError, match="below 2"):
        parse_guard("2", ("p", "q"), indices=True)
    with pytest.raises(FormatError, match="alias"):
        parse_guard("@y", ("p",), indices=True)


@pytest.mark.parametrize(
    "text", ["", "a &", "(a", "a)", "a b", "zz", "a & $", '"a', "!", "()", "a | | b", "@a"]
)
def test_junk_is_a_one_line_format_error(text: str) -> None:
    with pytest.raises(FormatError) as err:
        parse_guard(text, AP, source="shield.json: automaton.edges[0]")
    message = str(err.value)
    assert "\n" not in message and message.startswith("shield.json: automaton.edges[0]: guard")


def test_deep_nesting_does_not_recurse() -> None:
    text = "(" * 20000 + "a" + ")" * 20000
    assert parse_guard(text, AP) == (((0, True),),)
    text = "!" * 10001 + "a"
    assert parse_guard(text, AP) == (((0, False),),)


def test_non_string_is_refused() -> None:
    with pytest.raises(FormatError):
        parse_guard(3, AP)  # type: ignore[arg-type]


guards = st.lists(
    st.dictionaries(st.integers(0, 3), st.booleans(), max_size=4).map(
        lambda d: tuple(sorted(d.items()))
    ),
    max_size=5,
).map(tuple)


@settings(max_examples=200, deadline=None)
@given(guards)
def test_print_parse_round_trip_keeps_the_function(guard: Guard) -> None:
    text = guard_to_text(guard, AP)
    back = parse_guard(text, AP)
    assert truth(back, AP) == truth(guard, AP)
    assert truth(merge_cubes(guard), AP) == truth(guard, AP)
    assert truth(guard_not(guard), AP) == [not v for v in truth(guard, AP)]


def test_merge_cubes_tidies() -> None:
    g = parse_guard("a & b | a & !b | !a & c", AP)
    assert merge_cubes(g) in (
        (((0, True),), ((0, False), (2, True))),
        (((0, False), (2, True)), ((0, True),)),
    )


def test_long_guards_round_trip() -> None:
    """shield.json guards of many-proposition specs: thousands of cubes read back exactly."""
    rng = random.Random(25)
    ap = tuple(f"x{i}" for i in range(25))
    guard = tuple(
        tuple(sorted({(i, rng.random() < 0.5) for i in rng.sample(range(25), 15)}))
        for _ in range(3000)
    )
    assert parse_guard(guard_to_text(guard, ap), ap) == guard
