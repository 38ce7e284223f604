"""Against Storm: values and the almost-sure region on the product with an absorbing "bad".

V_H = 1 - Pmin=? [F<=H+1 "bad"] and the unbounded value 1 - Pmin=? [F "bad"] (DESIGN.md),
compared on all product states; the almost-sure region is Storm's prob0 set of Pmin [F "bad"].
"""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor

from ltlshield.mdp.generate import grid_mdp, random_mdp
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_region, safety_values

stormpy = pytest.importorskip("stormpy")
pytestmark = pytest.mark.storm

from ltlshield.solve.storm import (  # noqa: E402
    storm_almost_sure,
    storm_environment,
    storm_values,
    to_storm,
)


@pytest.mark.parametrize("seed", range(10))
def test_random_products_equal_storm(seed: int) -> None:
    mdp = random_mdp(40 + 7 * seed, 2 + seed % 3, seed=seed, unknown=0.05, label_density=0.35)
    aut = bomb_monitor() if seed % 2 else action_monitor()
    starts = [0] if seed % 3 else [0, 3, 9]
    prod = build_product(aut, mdp, initial_states=starts)
    model = to_storm(prod)
    env = storm_environment(1e-12)
    for horizon in (0, 1, 3, 10, 25):
        ours = safety_values(prod, horizon).V
        np.testing.assert_allclose(ours, storm_values(model, horizon), atol=1e-9, rtol=0)
    ours = safety_values(prod, None)
    np.testing.assert_allclose(ours.V, storm_values(model, None, env), atol=1e-9, rtol=0)
    np.testing.assert_array_equal(almost_sure_region(prod), storm_almost_sure(model))


def test_grid_product_equals_storm() -> None:

    mdp = grid_mdp(15, 15, slip=0.2, crash=0.01, hazard_density=0.15, seed=2)
    from ltlshield.automata.safety import Edge, SafetyAutomaton

    free = ((0, False), (1, False))
    haz = ((0, True), (1, False))
    aut = SafetyAutomaton(
        ("hazard", "crash"), 3, 0,
        (Edge(0, (free,), 0), Edge(0, (haz,), 1), Edge(1, (free,), 0), Edge(1, (haz,), 2),
         Edge(2, (free,), 0)),
    )  # fmt: skip
    prod = build_product(aut, mdp)
    model = to_storm(prod)
    for horizon in (10, 100):
        np.testing.assert_allclose(
            safety_values(prod, horizon).V, storm_values(model, horizon), atol=1e-9, rtol=0
        )
    np.testing.assert_allclose(
        safety_values(prod, None).V, storm_values(model, None, storm_environment()), atol=1e-9
    )
    np.testing.assert_array_equal(almost_sure_region(prod), storm_almost_sure(model))


@pytest.mark.parametrize("seed", range(25))
def test_tiny_products_with_many_unknown_rows_equal_storm(seed: int) -> None:
    mdp = random_mdp(3 + seed % 6, 1 + seed % 3, seed=100 + seed, unknown=0.3, label_density=0.4)
    prod = build_product(bomb_monitor() if seed % 2 else action_monitor(), mdp)
    model = to_storm(prod)
    for horizon in (0, 2, 6):
        np.testing.assert_allclose(
            safety_values(prod, horizon).V, storm_values(model, horizon), atol=1e-9, rtol=0
        )
    np.testing.assert_allclose(
        safety_values(prod, None).V, storm_values(model, None, storm_environment()), atol=1e-9
    )
    np.testing.assert_array_equal(almost_sure_region(prod), storm_almost_sure(model))


@pytest.mark.parametrize("seed", range(8))
def test_policy_chain_path_equals_storm(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """The unbounded path of large products (modified policy iteration, solve/policy_chain.py)
    forced on small ones: Storm's sound values to 1e-9 on every state."""
    from test_solve_policy_chain import hazard_monitor

    import ltlshield.solve.values as values_mod
    from ltlshield.mdp.generate import pit_grid_mdp

    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", 0)
    if seed < 6:
        mdp = random_mdp(50 + 11 * seed, 2 + seed % 4, seed=seed, unknown=0.05, label_density=0.35)
        prod = build_product(bomb_monitor() if seed % 2 else action_monitor(), mdp)
    else:
        prod = build_product(hazard_monitor(), pit_grid_mdp(14, 14, seed=seed))  # 0 < V < 1
    ours = safety_values(prod, None)
    assert ours.exact
    theirs = storm_values(to_storm(prod), None, storm_environment(1e-12))
    np.testing.assert_allclose(ours.V, theirs, atol=1e-9, rtol=0)
