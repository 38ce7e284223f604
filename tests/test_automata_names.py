"""State names: folding bounded operators back keeps the meaning; long names are cut."""

from __future__ import annotations

import random

from formula_gen import random_formula, random_lasso
from ltl_oracle import holds

from ltlshield.automata.names import NAME_BUDGET, Folder, abbreviate
from ltlshield.automata.translate import translate
from ltlshield.logic.bounded import expand_bounded
from ltlshield.logic.parser import parse_formula


def test_folding_keeps_the_meaning() -> None:
    rng = random.Random(8)
    folder = Folder()
    for _ in range(300):
        f = expand_bounded(random_formula(rng, ("a", "b"), depth=4, safety_only=True))
        g = folder.fold(f)
        for _ in range(10):
            prefix, loop = random_lasso(rng, ("a", "b"), max_prefix=4, max_loop=3)
            assert holds(f, prefix, loop) == holds(g, prefix, loop), (str(f), str(g))


def test_folding_restores_bounded_operators() -> None:
    folder = Folder()
    for text, folded in [
        ("F[1..5] b", "F[1..5] b"),
        ("G[0..4] b", "G[0..4] b"),
        ("X[7] a", "X[7] a"),
        ("G(!a | F[2..3] b)", "G(!a | F[2..3] b)"),
        ("X X a", "X X a"),
        ("(b | X b) & X[3] a", "F[0..1] b & X[3] a"),
    ]:
        assert str(folder.fold(expand_bounded(parse_formula(text)))) == folded


def test_long_names_are_cut_small_ones_kept() -> None:
    small = parse_formula("G(a | X b)")
    assert abbreviate(small) is small
    big = expand_bounded(parse_formula("X[500] a"))
    cut = abbreviate(big)
    assert cut.size <= NAME_BUDGET + 1 and str(cut).endswith("...")
    aut = translate("G(p -> F[1..300] q)")
    assert max(len(n) for n in aut.names) < 60
    assert aut.names[1] == "G(!p | F[1..300] q) & F[0..299] q"
