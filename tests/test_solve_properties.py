"""Properties of the solvers on random models (hypothesis): monotone in H, bounded by the
limit, W has value 1, robust values below the point estimate, Q consistent with V."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_product_build import action_monitor, bomb_monitor

from ltlshield.mdp.counts import Counts
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.generate import random_mdp
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_actions, almost_sure_region, safety_values
from ltlshield.solve.qualitative import almost_sure_region_actions

models = st.tuples(
    st.integers(2, 30),  # states
    st.integers(1, 4),  # actions
    st.integers(0, 10_000),  # seed
    st.floats(0.0, 0.3),  # unknown rows
    st.booleans(),  # which monitor
)


@settings(max_examples=30, deadline=None)
@given(models)
def test_value_properties(params: tuple[int, int, int, float, bool]) -> None:
    n, n_a, seed, unknown, bomb = params
    mdp = random_mdp(n, n_a, seed=seed, unknown=unknown, label_density=0.4)
    prod = build_product(bomb_monitor() if bomb else action_monitor(), mdp)
    region = almost_sure_region(prod)
    limit = safety_values(prod, None)
    prev = safety_values(prod, 0).V
    for h in (1, 2, 3, 6):
        r = safety_values(prod, h)
        assert (prev + 1e-12 >= r.V).all()
        assert (limit.V <= r.V + 1e-9).all()
        np.testing.assert_allclose(r.V, r.Q.max(axis=1), atol=1e-12)
        assert (r.Q[~prod.enabled.reshape(r.Q.shape)] == 0.0).all()
        prev = r.V
    assert (limit.V[region] == 1.0).all() and (limit.V[~region] < 1.0 - 1e-12).all()
    # an almost-sure action has Q = 1 at every horizon
    mask = almost_sure_actions(prod, region)
    assert np.allclose(safety_values(prod, 7).Q[mask], 1.0)


@settings(max_examples=20, deadline=None)
@given(models, st.sampled_from([0.5, 0.9, 0.99]), st.sampled_from([3, None]))
def test_robust_is_below_point(
    params: tuple[int, int, int, float, bool], confidence: float, horizon: int | None
) -> None:
    n, n_a, seed, unknown, bomb = params
    mdp = random_mdp(n, n_a, seed=seed, unknown=unknown, label_density=0.4)
    rows = np.repeat(np.arange(n * n_a), np.diff(mdp.row_ptr))
    counts = np.maximum(np.round(mdp.prob * 30), 1).astype(np.int64)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
    c = Counts(
        mdp.states, mdp.actions, 0, mdp.label_sets, mdp.label_of,
        rows.astype(np.int64), mdp.succ, counts, *empty,
    )  # fmt: skip
    aut = bomb_monitor() if bomb else action_monitor()
    point = safety_values(build_product(aut, estimate(c)), horizon)
    robust = safety_values(
        build_product(aut, estimate(c, confidence=confidence)), horizon, robust=True
    )
    assert (robust.V <= point.V + 1e-9).all()
    assert (robust.Q <= point.Q + 1e-9).all()


@settings(max_examples=40, deadline=None)
@given(models)
def test_region_and_actions_from_one_fixpoint(params: tuple[int, int, int, float, bool]) -> None:
    """The fixpoint's kept rows are almost_sure_actions of its region (synthesis uses both)."""
    n, n_a, seed, unknown, bomb = params
    mdp = random_mdp(n, n_a, seed=seed, unknown=unknown, label_density=0.4)
    prod = build_product(bomb_monitor() if bomb else action_monitor(), mdp, restarts=True)
    region, actions = almost_sure_region_actions(prod)
    assert np.array_equal(region, almost_sure_region(prod))
    assert np.array_equal(actions, almost_sure_actions(prod, region))


def test_region_and_actions_on_a_large_product() -> None:
    """Above SMALL transitions (scipy's mat-vec passes and the reverse graph both used)."""
    from ltlshield.automata.translate import translate
    from ltlshield.mdp.generate import pit_grid_mdp
    from ltlshield.solve.rows import SMALL

    mdp = pit_grid_mdp(70, 70, seed=3)
    prod = build_product(translate("G !crash & G !(hazard & X hazard)"), mdp, restarts=True)
    assert prod.n_transitions > SMALL
    region, actions = almost_sure_region_actions(prod)
    assert 0 < region.sum() < prod.n_states
    assert np.array_equal(region, almost_sure_region(prod))
    assert np.array_equal(actions, almost_sure_actions(prod, region))


def test_wide_frontier_builds_no_reverse_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    """On the hard grid the first frontier (the pit and the doomed states, a few % of the
    states) takes the full pass: its in-degree is counted without the reverse graph, which no
    round then needs. W and the actions are those with the reverse graph given."""
    from ltlshield.automata.translate import translate
    from ltlshield.mdp.generate import pit_grid_mdp
    from ltlshield.solve import qualitative
    from ltlshield.solve.rows import reverse_graph

    mdp = pit_grid_mdp(70, 70, seed=3)
    prod = build_product(translate("G !crash & G !(hazard & X hazard)"), mdp, restarts=True)
    given = almost_sure_region_actions(prod, reverse_graph(prod))
    built: list[int] = []

    def counting(product: object) -> object:
        built.append(1)
        return reverse_graph(product)  # type: ignore[arg-type]

    monkeypatch.setattr(qualitative, "reverse_graph", counting)
    region, actions = almost_sure_region_actions(prod)
    assert not built
    assert np.array_equal(region, given[0]) and np.array_equal(actions, given[1])
