"""Pseudo-counts (mdp/pseudocounts.py): the recoding-probability formula on known sequences."""

from __future__ import annotations

import math

import pytest

from ltlshield.mdp.pseudocounts import (
    GridKernel,
    KernelPseudoCounts,
    kernel_pseudo_count,
    pseudo_count,
    total_variation,
)


def test_empirical_model_gives_the_counts() -> None:
    seq = ["a", "b", "a", "c", "a", "b"]
    n = len(seq)
    for x in "abc":
        count = seq.count(x)
        rho, rho2 = count / n, (count + 1) / (n + 1)
        assert pseudo_count(rho, rho2) == pytest.approx(count)


def test_formula_refuses_non_learning_positive_models() -> None:
    with pytest.raises(ValueError, match="recoding"):
        pseudo_count(0.5, 0.5)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        pseudo_count(-0.1, 0.5)


def test_kernel_closed_form_matches_the_recoding_definition() -> None:
    """Build rho and rho' from the mixture by hand and compare with the closed form."""
    kernel = GridKernel((3,), radius=1, decay=0.5)
    store = KernelPseudoCounts(kernel, outside=None)
    seq = [("0", "r", "1"), ("1", "r", "2"), ("1", "r", "2"), ("2", "r", "2"), ("1", "l", "0")]
    for s, a, s2 in seq:
        store.record(s, a, s2)
    n = len(seq)
    # the event (cell 0, right, +1): mass from each observation with the same action/effect
    k = {src: dict(kernel.neighbours(src)) for src in "012"}
    mass = k["0"]["0"] + k["1"]["0"] + k["1"]["0"]  # obs 1 (at 0), obs 2 and 3 (at 1)
    k0 = k["0"]["0"]
    rho, rho2 = store.density("0", "r", "1")
    assert rho == pytest.approx(mass / n)
    assert rho2 == pytest.approx((mass + k0) / (n + 1))
    assert store.row("0", "r")["1"] == pytest.approx(pseudo_count(rho, rho2))
    assert kernel_pseudo_count(mass, n, k0) == pytest.approx(pseudo_count(rho, rho2))


def test_no_sharing_is_plain_counts_and_sharing_generalizes() -> None:
    plain = KernelPseudoCounts(GridKernel((5, 5), decay=0.0))
    shared = KernelPseudoCounts(GridKernel((5, 5), decay=0.25))
    obs = [("2,2", "down", "2,3")] * 6 + [("2,2", "down", "2,2")] * 4 + [("0,0", "up", "0,0")] * 90
    for t in obs:
        plain.record(*t)
        shared.record(*t)
    assert plain.row("2,2", "down") == {"2,3": 6.0, "2,2": 4.0}
    assert plain.samples("2,2", "down") == 10.0 and set(plain.rows()) == {
        ("2,2", "down"),
        ("0,0", "up"),
    }
    assert plain.row("2,1", "down") == {}
    # the neighbour (2,1) learns the same *effects*: one cell down, or stay
    row = shared.row("2,1", "down")
    assert set(row) == {"2,2", "2,1"}
    assert row["2,2"] / row["2,1"] == pytest.approx(6 / 4, rel=0.05)
    assert 0 < sum(row.values()) < 10
    # far cells learn nothing; a move off the grid from the border goes to "outside"
    assert shared.row("4,4", "down") == {}
    assert set(shared.row("2,3", "down")) == {"2,4", "2,3"}
    changed = shared.take_changed()
    assert ("2,1", "down") in changed and ("2,2", "down") in changed
    assert ("4,4", "down") not in changed and shared.take_changed() == set()


def test_border_and_excluded_cells() -> None:
    k = GridKernel((3, 3), decay=0.5, exclude=frozenset({"1,0"}))
    names = dict(k.neighbours("0,0"))
    assert set(names) == {"0,0", "0,1", "1,1"}  # inside the grid, wall excluded
    assert math.isclose(sum(names.values()), 1.0)
    assert k.apply("2,2", (1, 0), "outside") == "outside"
    assert k.effect("0,0", "outside") == "outside" and k.neighbours("outside") == (
        ("outside", 1.0),
    )


def test_saturated_model_uses_the_large_n_limit() -> None:
    # all data in one place: n k0 == S, the formula has no finite value
    assert kernel_pseudo_count(5.0, 10, 0.5) == pytest.approx(10.0)
    assert kernel_pseudo_count(0.0, 10, 0.5) == 0.0


def test_total_variation() -> None:
    assert total_variation({"a": 1}, {"a": 3}) == 0.0
    assert total_variation({"a": 1}, {"b": 1}) == 1.0
    assert total_variation({"a": 1, "b": 1}, {"a": 1}) == pytest.approx(0.5)


def test_no_evidence_is_lent_towards_walls_or_off_the_grid() -> None:
    walls = frozenset({"1,2"})
    store = KernelPseudoCounts(GridKernel((3, 3), decay=0.5, exclude=walls), outside=None)
    store.record("1,0", "down", "1,1")  # one cell down, seen at (1, 0)
    # from (1, 1) one cell down is the wall: the neighbour learns nothing for that effect
    assert store.row("1,1", "down") == {}
    # from (2, 1) and (0, 1) it is free; from (2, 0) too; off the grid nothing is lent
    assert set(store.row("2,1", "down")) == {"2,2"} and set(store.row("0,0", "down")) == {"0,1"}
    store.record("1,1", "right", "2,1")
    assert store.row("2,0", "right") == {}  # (3, 0) is off the grid
    assert store.row("1,1", "right")["2,1"] > 0  # the observation itself always counts
