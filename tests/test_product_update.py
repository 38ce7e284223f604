"""Incremental estimate and product: ``estimate_rows`` gives ``estimate``'s MDP bit for bit
and exactly the rows that differ; ``update_product`` gives ``build_product``'s product up to
the numbering of new states, with the changed states marked."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from incremental_cases import GrowingCounts, same_mdp, same_product

from ltlshield.automata.translate import translate
from ltlshield.mdp import splice
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.estimate_rows import estimate_rows
from ltlshield.product import build_product
from ltlshield.product_update import update_product
from ltlshield.solve import almost_sure_actions, almost_sure_region, native, positive_region
from ltlshield.solve.region_update import (
    extend_reverse,
    update_actions,
    update_positive,
    update_region,
)
from ltlshield.solve.rows import reverse_graph
from ltlshield.solve.warm import changed_mdp_rows

SPEC = "G !(bad & X bad) & G (p -> X !p)"
COMPILED = "compiled"  # the compiled kernels' paths (ltlshield._growth: checks, splices, growth)


def _kernel(stretches: bool | str) -> Any:
    """The kernel module for the ``COMPILED`` case (skipped when it is not built), else None."""
    if stretches != COMPILED:
        return None
    kernel = native.growth()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    return kernel


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("stretches", [True, False, COMPILED])
def test_incremental_estimate_and_product_match_a_full_build(
    seed: int, stretches: bool | str, monkeypatch: pytest.MonkeyPatch
) -> None:
    kernel = _kernel(stretches)
    if not stretches:  # the one-gather paths of the splice and of the counts comparison
        monkeypatch.setattr(splice, "BLOCK_COPY_MAX_ROWS", 0)
    case = GrowingCounts(seed, hidden=8 if seed % 2 else 0, prior=seed % 3 == 0)
    aut = translate(SPEC)
    counts = case.counts()
    mdp = estimate(counts)
    product = build_product(aut, mdp, restarts=True)
    reverse = reverse_graph(product)
    region = almost_sure_region(product)
    actions = almost_sure_actions(product, region)
    positive = positive_region(product, region)
    grew = updated = 0
    for _ in range(8):
        rows = case.step(int(case.rng.integers(1, 6)))
        new_counts = case.counts()
        got = estimate_rows(counts, mdp, new_counts, np.array(rows), kernel)
        assert got is not None
        new_mdp, changed = got
        full = estimate(new_counts)
        assert same_mdp(new_mdp, full)
        assert np.array_equal(changed, np.flatnonzero(changed_mdp_rows(mdp, full)))
        up = update_product(product, new_mdp, changed, kernel=kernel)
        assert up is not None
        ref = build_product(aut, full, restarts=True)
        assert same_product(up.product, ref)
        assert up.n_old == product.n_states and np.array_equal(
            up.product.s_of[: up.n_old], product.s_of
        )
        grew += up.product.n_states > product.n_states
        new = up.product
        reverse = extend_reverse(reverse, new.n_states, up.added)
        want = reverse_graph(new)
        assert np.array_equal(reverse[0], want[0]) and np.array_equal(reverse[1], want[1])
        new_region = update_region(new, up.n_old, region, up.changed, reverse, up.opened)
        assert np.array_equal(new_region, almost_sure_region(new))
        actions, redo = update_actions(new, up.n_old, actions, region, new_region, up.changed,
                                       reverse)  # fmt: skip
        assert np.array_equal(actions, almost_sure_actions(new, new_region))
        assert redo[up.n_old :].all()
        pos = update_positive(new, up.n_old, positive, region, new_region, up.changed, reverse)
        want_pos = positive_region(new, new_region)
        assert pos is None or np.array_equal(pos, want_pos)
        assert pos is not None or (region & ~new_region[: up.n_old]).any()
        updated += pos is not None
        positive = want_pos
        counts, mdp, product, region = new_counts, new_mdp, new, new_region
    assert seed % 2 == 0 or grew  # states found later: the product grew
    assert updated


@pytest.mark.parametrize("stretches", [True, False, COMPILED])
def test_estimate_rows_checks_the_hint(
    stretches: bool | str, monkeypatch: pytest.MonkeyPatch
) -> None:
    kernel = _kernel(stretches)
    if not stretches:
        monkeypatch.setattr(splice, "BLOCK_COPY_MAX_ROWS", 0)
    case = GrowingCounts(3)
    counts = case.counts()
    mdp = estimate(counts)
    rows = case.step(4)
    assert rows
    got = estimate_rows(counts, mdp, case.counts(), np.array(rows[1:]), kernel)
    assert got is None or len(rows) == 1


def test_update_product_refuses_a_lost_successor() -> None:
    case = GrowingCounts(5)
    aut = translate(SPEC)
    mdp = estimate(case.counts())
    product = build_product(aut, mdp, restarts=True)
    r = int(np.flatnonzero(np.diff(mdp.row_ptr) > 1)[0])
    lo = int(mdp.row_ptr[r])
    prob = mdp.prob.copy()
    prob[lo], prob[lo + 1] = prob[lo] + prob[lo + 1], 0.0  # a successor with probability 0
    from ltlshield.mdp.splice import splice_rows

    one = [mdp.succ[lo : lo + 1], prob[lo : lo + 1]]
    ptr, (succ, pr) = splice_rows(
        mdp.row_ptr, [mdp.succ, prob], np.array([r]), np.array([1]), one, mdp.row_ptr.size - 1
    )
    import dataclasses

    smaller = dataclasses.replace(mdp, row_ptr=ptr, succ=succ, prob=pr)
    up = update_product(product, smaller, np.array([r]))
    owners = product.index_of(np.full(3, r // mdp.n_actions), np.arange(3))
    live = [
        p for p in owners.tolist()
        if p >= 0 and product.row_ptr[p * 3 + r % 3 + 1] - product.row_ptr[p * 3 + r % 3] > 1
    ]  # fmt: skip
    assert (up is None) == bool(live)


def test_estimate_rows_refuses_unsorted_counts() -> None:
    import dataclasses

    case = GrowingCounts(4)
    counts = case.counts()
    mdp = estimate(counts)
    rows = case.step(3)
    new = case.counts()
    got = estimate_rows(counts, mdp, new, np.array(rows))
    assert got is not None and same_mdp(got[0], estimate(new))
    n = new.row.size
    for i, j in [(0, n - 1), (1, 2), (n // 2, n // 2 + 1)]:
        order = np.arange(n)
        order[i], order[j] = j, i
        if np.array_equal(new.row[order], new.row) and np.array_equal(new.succ[order], new.succ):
            continue  # the swap changed nothing
        shuffled = dataclasses.replace(
            new, row=new.row[order], succ=new.succ[order], count=new.count[order]
        )
        assert estimate_rows(counts, mdp, shuffled, np.array(rows)) is None
