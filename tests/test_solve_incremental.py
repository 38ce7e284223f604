"""The incremental unbounded update (solve/incremental.py) keeps the full solve's guarantee
|V - value| <= error <= tol along chains of count updates and product growth, on
random MDPs x two monitors; it recomputes only part of a larger model; and synthesis uses it."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor
from test_solve_warm import add_counts, base_counts, grow_counts

from ltlshield.mdp.estimate import estimate
from ltlshield.product import build_product
from ltlshield.shield.rule import Rule
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve import almost_sure_region, safety_values
from ltlshield.solve.incremental import incremental_unbounded

TOL = 1e-10


def truth(product, region):  # a much tighter full solve stands in for the value
    return safety_values(product, None, region=region, tol=1e-14)


@pytest.mark.parametrize("seed", range(40))
def test_incremental_is_within_the_error_of_the_value(seed: int) -> None:
    rng = np.random.default_rng(seed)
    aut = bomb_monitor() if seed % 2 else action_monitor()
    counts = base_counts(int(rng.integers(3, 40)), int(rng.integers(1, 4)), seed, 0.1)
    starts = list(range(len(counts.states)))
    prev = build_product(aut, estimate(counts), initial_states=starts)
    r_prev = almost_sure_region(prev)
    vals = safety_values(prev, None, region=r_prev)
    used = 0
    for step in range(5):
        if step % 3 == 2:
            counts, rows = grow_counts(counts, rng, int(rng.integers(1, 4)))
        else:
            counts, rows = add_counts(counts, rng, int(rng.integers(1, 5)))
        new = build_product(aut, estimate(counts), initial_states=starts)
        region = almost_sure_region(new)
        got = incremental_unbounded(
            new, prev, vals.V, vals.Q, vals.error, region=region, previous_region=r_prev,
            changed_rows=np.array(rows) if step % 2 else None,
        )  # fmt: skip
        if got is None:
            vals = safety_values(new, None, region=region)
        else:
            used += 1
            exact = truth(new, region)
            assert got.values.error <= TOL  # the full solve's guarantee (its error <= tol)
            assert np.abs(got.values.V - exact.V).max() <= got.values.error + 1e-13
            q = got.values.Q.reshape(new.n_states, -1)
            assert np.abs(q - exact.Q.reshape(new.n_states, -1)).max() <= got.values.error + 1e-13
            assert (got.values.V[region] == 1.0).all()
            vals = got.values
        prev, r_prev = new, region
    assert used >= 3


def test_only_the_affected_cone_is_iterated() -> None:
    """400 states, a few changed rows: part of the product is affected; along ten updates the
    values stay within the error of the value (no accumulation)."""
    rng = np.random.default_rng(3)
    counts = base_counts(400, 3, 11, 0.0)
    aut = bomb_monitor()
    starts = list(range(400))
    prev = build_product(aut, estimate(counts), initial_states=starts)
    r_prev = almost_sure_region(prev)
    vals = safety_values(prev, None, region=r_prev)
    partial = 0
    for _ in range(10):
        counts, _rows = add_counts(counts, rng, 2)
        new = build_product(aut, estimate(counts), initial_states=starts)
        region = almost_sure_region(new)
        got = incremental_unbounded(
            new, prev, vals.V, vals.Q, vals.error, region=region, previous_region=r_prev
        )
        assert got is not None
        assert np.abs(got.values.V - truth(new, region).V).max() <= got.values.error + 1e-13
        assert got.values.error <= TOL
        partial += got.affected < new.n_states
        vals, prev, r_prev = got.values, new, region
    assert partial >= 5


def test_synthesizer_uses_it_and_matches_a_full_synthesis() -> None:
    rng = np.random.default_rng(0)
    counts = base_counts(60, 3, 2, 0.0)
    rule = Rule.max_risk(0.3, horizon=None)
    synth = Synthesizer(bomb_monitor(), rule, initial_states=list(counts.states))
    synth.run(counts)
    for _ in range(4):
        counts, rows = add_counts(counts, rng, 3)
        warm = synth.run(counts, changed_rows=rows)
        assert warm.stats["warm_start"]["incremental"]
        full = Synthesizer(bomb_monitor(), rule, initial_states=list(counts.states)).run(counts)
        st = synth.state
        assert st is not None and st.error <= TOL
        for q, row in enumerate(full.entries):
            for s, entry in row.items():
                mine = warm.entries[q][s]
                close = np.abs(np.asarray(entry[2]) - np.asarray(mine[2])).max()
                assert close <= TOL
                margins = np.abs(np.asarray(entry[2]) - 0.7)
                if margins.min() > 2 * TOL:
                    assert mine[1] == entry[1]
