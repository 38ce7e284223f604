"""``region_update.update_positive`` when states left W: the positive region of the new
product (the states with a path into the new W) from the previous one, equal to
``positive_region``'s whenever it answers, and it answers when the leavers still reach W.
Counts grow a few observations at a time on random models (rows gain successors, so W
shrinks now and then), with the product updated incrementally as an online shield does."""

from __future__ import annotations

import numpy as np
import pytest
from incremental_cases import GrowingCounts, re_estimated

from ltlshield.automata.translate import translate
from ltlshield.mdp.estimate import estimate
from ltlshield.product import build_product
from ltlshield.product_update import update_product
from ltlshield.solve import almost_sure_region, positive_region, region_update
from ltlshield.solve.region_update import extend_reverse, update_positive, update_region
from ltlshield.solve.rows import reverse_graph

SPEC = "G !(bad & X bad) & G (p -> X !p)"


@pytest.mark.parametrize("hidden", [0, 8])
def test_the_positive_region_is_updated_when_states_leave_w(
    hidden: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    aut = translate(SPEC)
    left = answered = 0
    for seed in range(16):
        case = GrowingCounts(seed, hidden=hidden)
        counts = case.counts()
        mdp = estimate(counts)
        product = build_product(aut, mdp, restarts=True)
        reverse = reverse_graph(product)
        region = almost_sure_region(product)
        positive = positive_region(product, region)
        for _ in range(8):
            rows = case.step(int(case.rng.integers(1, 6)))
            new_counts = case.counts()
            new_mdp, changed = re_estimated(counts, mdp, new_counts, rows)
            up = update_product(product, new_mdp, changed)
            assert up is not None
            new = up.product
            reverse = extend_reverse(reverse, new.n_states, up.added)
            new_region = update_region(new, up.n_old, region, up.changed, reverse, up.opened)
            pos = update_positive(new, up.n_old, positive, region, new_region, up.changed,
                                  reverse)  # fmt: skip
            want = positive_region(new, new_region)
            assert pos is None or np.array_equal(pos, want)
            if (region & ~new_region[: up.n_old]).any():
                left += 1
                leavers = np.flatnonzero(region & ~new_region[: up.n_old])
                found = region_update._leavers_positive(new, leavers, new_region)
                with monkeypatch.context() as m:  # the numpy rounds: the same answer
                    m.setattr(region_update, "online", lambda: None)
                    assert region_update._leavers_positive(new, leavers, new_region) == found
                answered += pos is not None
            positive = want
            counts, mdp, product, region = new_counts, new_mdp, new, new_region
    assert left > 0 and answered > 0  # states left W, and the update answered there too
