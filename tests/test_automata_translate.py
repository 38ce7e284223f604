"""Translation LTL -> minimal safety automaton, judged by the independent lasso-word oracle.

For random safety formulas and random lassos u·v^ω, "the automaton never reaches the sink"
must equal the oracle's verdict; every result must be minimal by an explicit-letter check
(tests/test_automata_support.py), and published formulas must have their known minimal sizes.
"""

from __future__ import annotations

import hashlib
import json
import random

import pytest
from formula_gen import formulas, lassos, random_formula, random_lasso
from hypothesis import given, settings
from ltl_oracle import holds
from test_automata_support import accepts_lasso, all_letters, minimality_problems

from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.automata.translate import translate, translate_nnf
from ltlshield.errors import NotSafetyError
from ltlshield.logic import ast
from ltlshield.logic.bounded import expand_bounded
from ltlshield.logic.nnf import nnf
from ltlshield.logic.parser import parse_formula

APS = ("a", "b", "c")


def nnf_automaton(f: ast.Formula) -> SafetyAutomaton:
    """The core translation alone: NNF and bounded expansion, no simplification, no check."""
    return translate_nnf(nnf(expand_bounded(f)))


def check_against_oracle(f: ast.Formula, aut: SafetyAutomaton, rng: random.Random, n: int) -> None:
    for _ in range(n):
        prefix, loop = random_lasso(rng, APS, max_prefix=4, max_loop=3)
        assert accepts_lasso(aut, prefix, loop) == holds(f, prefix, loop), (str(f), prefix, loop)


def test_random_safety_formulas_agree_with_the_oracle_and_are_minimal() -> None:
    rng = random.Random(20261214)
    for _ in range(300):
        f = random_formula(rng, APS, depth=4, safety_only=True)
        aut = nnf_automaton(f)
        check_against_oracle(f, aut, rng, 25)
        assert minimality_problems(aut) == [], str(f)


def test_random_formulas_through_the_full_pipeline() -> None:
    """translate() = safety check + simplification + core: still the oracle's language."""
    rng = random.Random(42)
    for _ in range(150):
        f = random_formula(rng, APS, depth=4, safety_only=True)
        aut = translate(f)
        check_against_oracle(f, aut, rng, 20)
        assert minimality_problems(aut) == [], str(f)


@settings(max_examples=150, deadline=None)
@given(formulas(APS, max_depth=4, safety_only=True), lassos(APS, max_prefix=4, max_loop=4))
def test_hypothesis_formulas_and_lassos(f: ast.Formula, lasso: tuple[list, list]) -> None:
    prefix, loop = lasso
    aut = nnf_automaton(f)
    assert accepts_lasso(aut, prefix, loop) == holds(f, prefix, loop)
    assert minimality_problems(aut) == []


# Minimal sizes (sink not counted): the published formulas, as written and in NNF.
SIZES = [
    ("G(p0 -> G!p1)", "G(!p0 | G !p1)", 2),
    ("!p0 W (p0 W (!p0 W (p0 W G!p0)))", "!p0 W (p0 W (!p0 W (p0 W G!p0)))", 5),
    ("Gp1 | Gp2 | Gp3", "G p1 | G p2 | G p3", 7),
    ("((p1 R p2) R p3) R p4", "((p1 R p2) R p3) R p4", 8),
    ("G(p -> (q | Xq | XXq))", "G(!p | q | X q | X X q)", 3),
    (
        "G((Xp0 -> p0) -> (p1 <-> Xp1))",
        "G((X p0 & !p0) | (p1 & X p1) | (!p1 & X !p1))",
        5,
    ),
    ("G !(bomb & X bomb & X X bomb)", "G(!bomb | X !bomb | X X !bomb)", 3),
    (
        "G !wall & G !outside & G !(bomb & X bomb & X X bomb)",
        "G !wall & G !outside & G(!bomb | X !bomb | X X !bomb)",
        3,
    ),
]


@pytest.mark.parametrize(("text", "nnf_text", "size"), SIZES)
def test_minimal_sizes_in_nnf(text: str, nnf_text: str, size: int) -> None:
    aut = nnf_automaton(parse_formula(nnf_text))
    assert aut.n_states == size
    assert minimality_problems(aut) == []


@pytest.mark.parametrize(("text", "nnf_text", "size"), SIZES)
def test_minimal_sizes_through_the_safety_check(text: str, nnf_text: str, size: int) -> None:
    aut = translate(text)
    assert aut.n_states == size
    assert minimality_problems(aut) == []
    # Independent semantic check of the whole pipeline (parse, NNF, simplify, translate).
    f = parse_formula(text)
    rng = random.Random(size)
    ap = sorted(f.atomic_propositions())
    for _ in range(200):
        prefix, loop = random_lasso(rng, ap, max_prefix=4, max_loop=3)
        assert accepts_lasso(aut, prefix, loop) == holds(f, prefix, loop)


def test_bomb_monitor_shape() -> None:
    aut = nnf_automaton(parse_formula("G(!bomb | X !bomb | X X !bomb)"))
    assert aut.ap == ("bomb",)
    bomb, calm = frozenset({"bomb"}), frozenset()
    assert aut.step(0, calm) == 0
    q1 = aut.step(0, bomb)
    q2 = aut.step(q1, bomb)
    assert len({0, q1, q2}) == 3
    assert aut.step(q2, bomb) == SINK
    assert aut.step(q2, calm) == 0 and aut.step(q1, calm) == 0


def test_constants_and_doomed_formulas() -> None:
    top = nnf_automaton(ast.true())
    assert (top.n_states, top.initial, len(top.edges)) == (1, 0, 1)
    for f in (ast.false(), parse_formula("X false"), parse_formula("G a & G !a")):
        aut = nnf_automaton(f)
        assert aut.n_states == 0 and aut.initial == SINK, str(f)
    # Doomed obligations go to the sink at once: after `a`, X(b & !b) can never be met.
    aut = nnf_automaton(parse_formula("!a | X(G b & G !b)"))
    assert aut.step(aut.initial, frozenset({"a"})) == SINK
    assert aut.step(aut.initial, frozenset()) != SINK


def test_edges_are_disjoint_and_ap_sorted() -> None:
    rng = random.Random(7)
    for _ in range(60):
        f = random_formula(rng, ("c", "a", "b"), depth=4, safety_only=True)
        aut = nnf_automaton(f)
        assert list(aut.ap) == sorted(aut.ap)
        for letter in all_letters(aut.ap):
            for q in range(aut.n_states):
                hits = [e for e in aut.out_edges(q) if aut.step(q, letter) == e.dst]
                matching = sum(
                    1
                    for e in aut.out_edges(q)
                    if any(all((aut.ap[i] in letter) == p for i, p in c) for c in e.guard)
                )
                assert matching <= 1 and len(hits) <= 1


def test_state_names_are_obligations() -> None:
    aut = nnf_automaton(parse_formula("G(!bomb | X !bomb | X X !bomb)"))
    assert aut.names[0] == "G(!bomb | X !bomb | X X !bomb)"
    assert all(n.startswith("G(!bomb | X !bomb | X X !bomb)") for n in aut.names)
    assert len(set(aut.names)) == 3


def test_bounded_families_stay_linear() -> None:
    for k in (5, 20):
        f = parse_formula(f"G(!a | F[1..{k}] b)")
        aut = nnf_automaton(f)
        assert aut.n_states == k + 1
        g = parse_formula(f"G(!a | G[0..{k}] b)")
        assert nnf_automaton(g).n_states == k + 1
    f = parse_formula("G(!a | F[1..6] b)")
    aut = nnf_automaton(f)
    check_against_oracle(f, aut, random.Random(1), 200)
    assert minimality_problems(aut) == []


def test_long_x_chains_are_linear() -> None:
    """``G X[n] a`` has n + 1 states (and explores no more); cubic before the window filter."""
    text = "G X[300] a"
    aut = translate(text)
    assert (aut.n_states, len(aut.edges)) == (301, 301)
    assert all(e.dst == (e.src + 1 if e.src < 300 else 300) for e in aut.edges)
    from ltlshield.automata.translate import _Progression
    from ltlshield.logic.classify import require_safety

    f = require_safety(parse_formula(text), source="t")
    assert _Progression(f, ("a",)).explore().n_states == 301
    small = parse_formula("G X[4] a")
    check_against_oracle(small, translate(small), random.Random(2), 100)


def _chain(op: str, n: int) -> str:
    return f" {op} ".join(("X" * i + " q").strip() for i in range(n + 1))


# (formula, states, edges, SHA-1 prefix of the JSON automaton: structure, guards and names),
# all computed by the translation before the candidate filter of canonical.py; the filter
# must change none of them (the benchmark's families and some mixed bounded formulas).
FROZEN_AUTOMATA = [
    (f"G(p -> ({_chain('|', 20)}))", 21, 41, "895839909621cb54"),
    (f"G(p -> ({_chain('&', 20)}))", 21, 42, "4eeeb058345aa757"),
    ("G p1 | G p2 | G p3 | G p4 | G p5 | G p6", 63, 665, "bb260e0907db238a"),
    ("G(a -> G[0..50] b)", 51, 102, "b681850cb87f240d"),
    ("G(a -> F[1..50] b)", 51, 151, "c45245ac5e4e1274"),
    ("G X[40] a", 41, 41, "d92eea9f016ea32c"),
    ("G(a -> (b W (c & X d))) & G(e -> X X !f) & (g R h)", 32, 360, "fa271cf9f25fff19"),
    ("G(p -> X[3] q) & G X[6] (a | X b)", 47, 126, "f147783fef81044c"),
    ("G (X[5] a | X[2] b) & G(c -> F[1..6] d) & G(e -> G[0..6] a)", 80, 584, "d2917919429397ee"),
]


@pytest.mark.parametrize(("text", "states", "edges", "digest"), FROZEN_AUTOMATA)
def test_bounded_families_are_unchanged(text: str, states: int, edges: int, digest: str) -> None:
    aut = translate(text)
    assert (aut.n_states, len(aut.edges)) == (states, edges)
    dump = json.dumps(aut.to_json_obj(), sort_keys=True).encode()
    assert hashlib.sha1(dump).hexdigest()[:16] == digest


def test_many_propositions_without_enumerating_letters() -> None:
    names = [f"x{i:02d}" for i in range(28)]
    text = (
        f"G({' | '.join(names)}) & G(!x00 | X !x01) & G(!x10 | X X x11) "
        "& G !(x25 & x26 & x27) & (x05 W x06)"
    )
    f = parse_formula(text)
    aut = nnf_automaton(f)
    assert len(aut.ap) == 28
    # x00 pending (2) x the last two x10 (4) x x05 W x06 still open (2), all distinguishable.
    assert aut.n_states == 16
    assert sum(len(e.guard) for e in aut.edges) < 200 * len(aut.edges)
    rng = random.Random(28)
    for _ in range(300):
        prefix, loop = random_lasso(rng, names, max_prefix=5, max_loop=3)
        assert accepts_lasso(aut, prefix, loop) == holds(f, prefix, loop)


def test_refuses_non_safety() -> None:
    with pytest.raises(NotSafetyError):
        translate("G(a -> F b)")
    with pytest.raises(NotSafetyError):
        translate_nnf(parse_formula("a U b"))


@pytest.mark.slow
def test_many_deeper_random_formulas() -> None:
    aps = ("a", "b", "c", "d")
    rng = random.Random(99)
    for _ in range(1500):
        f = random_formula(rng, aps, depth=6, safety_only=True)
        aut = nnf_automaton(f)
        for _ in range(20):
            prefix, loop = random_lasso(rng, aps, max_prefix=5, max_loop=4)
            assert accepts_lasso(aut, prefix, loop) == holds(f, prefix, loop), str(f)
        if aut.n_states <= 40:
            assert minimality_problems(aut) == [], str(f)


TEMPLATES = [
    "G({x} -> F[{i}..{j}] {y})",
    "G({x} -> G[{i}..{j}] {y})",
    "({x} W F[{i}..{j}] {y})",
    "G(F[{i}..{j}] {x} | G[{i}..{j}] {y})",
    "X[{i}] {x} R F[0..{j}] {y}",
    "G({x} -> X[{i}] ({y} | F[0..{j}] {x}))",
]


def test_wider_bounded_combinations() -> None:
    """Overlapping deadlines (bounds up to 7) exercise the canonical keys; oracle + minimality."""
    rng = random.Random(1)
    for _ in range(60):
        parts = []
        for _ in range(rng.randint(1, 3)):
            i = rng.randint(0, 3)
            x, y = rng.choice(APS), rng.choice(APS)
            x = "!" + x if rng.random() < 0.3 else x
            parts.append(rng.choice(TEMPLATES).format(x=x, y=y, i=i, j=i + rng.randint(0, 4)))
        f = parse_formula((" & " if rng.random() < 0.6 else " | ").join(parts))
        aut = translate(f)
        check_against_oracle(f, aut, rng, 30)
        if aut.n_states <= 40:
            assert minimality_problems(aut) == [], str(f)
