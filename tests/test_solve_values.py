"""Safety values: hand-computed cases and a plain-Python reference iteration on random models."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, as_dict, bomb_monitor

from ltlshield.automata.safety import Edge, SafetyAutomaton
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.mdp.generate import grid_mdp, random_mdp
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_actions, almost_sure_region, positive_region, safety_values


def bomb_crossing(p: float):  # type: ignore[no-untyped-def]
    """start --go--> bomb; on the bomb "go" fails (stays) with probability p."""
    mdp = mdp_from_transitions(
        ["start", "bomb", "after"], ["go", "stay"], "start", {"bomb": ["p"]},
        [
            ("start", "go", "bomb", 1.0), ("start", "stay", "start", 1.0),
            ("bomb", "go", "after", 1 - p), ("bomb", "go", "bomb", p),
            ("bomb", "stay", "bomb", 1.0),
            ("after", "go", "after", 1.0), ("after", "stay", "after", 1.0),
        ],
    )  # fmt: skip
    return build_product(bomb_monitor(), mdp)


@pytest.mark.parametrize("p", [0.2, 0.4, 0.9])
def test_bomb_crossing_violates_with_p_squared(p: float) -> None:
    prod = bomb_crossing(p)
    go, stay = 0, 1
    for horizon in (None, 3, 4, 50):
        r = safety_values(prod, horizon)
        assert r.Q[prod.initial, go] == pytest.approx(1 - p * p, abs=1e-12)
        assert r.Q[prod.initial, stay] == 1.0 and r.V[prod.initial] == 1.0
    # the third bomb step is only seen with H >= 3
    assert safety_values(prod, 2).Q[prod.initial, go] == 1.0
    region = almost_sure_region(prod)
    assert region[prod.initial]
    assert almost_sure_actions(prod, region)[prod.initial].tolist() == [False, True]


def test_single_risky_action_at_horizon_one() -> None:
    # "jump" reaches the wall cell with probability 0.3; on a wall every action violates
    mdp = mdp_from_transitions(
        ["s", "ok", "wall"], ["jump", "wait"], "s", {"wall": ["wall"]},
        [("s", "jump", "wall", 0.3), ("s", "jump", "ok", 0.7), ("s", "wait", "s", 1.0)]
        + [(x, a, x, 1.0) for x in ("ok", "wall") for a in ("jump", "wait")],
    )  # fmt: skip
    aut = SafetyAutomaton(("wall",), 1, 0, (Edge(0, (((0, False),),), 0),))  # G !wall
    prod = build_product(aut, mdp)
    r0 = safety_values(prod, 0)
    assert r0.Q[prod.initial].tolist() == [1.0, 1.0]  # nothing violates at once
    r1 = safety_values(prod, 1)
    assert r1.Q[prod.initial].tolist() == pytest.approx([0.7, 1.0])
    wall = int(prod.index_of(2, 0)[()])
    assert r1.V[wall] == 0.0 and r1.Q[wall].tolist() == [0.0, 0.0]


def reference_values(prod, horizon: int | None, sweeps: int = 4000) -> np.ndarray:  # type: ignore[no-untyped-def]
    """DESIGN.md's recursion on the dict form of the product (unbounded: many sweeps)."""
    table = as_dict(prod)
    v = {k: 1.0 if any(x is not None for x in rows.values()) else 0.0 for k, rows in table.items()}
    for _ in range(horizon if horizon is not None else sweeps):
        v = {
            k: max(
                (sum(pr * v[t] for t, pr in row.items()) if row is not None else 0.0)
                for row in rows.values()
            )
            for k, rows in table.items()
        }
    keys = list(zip(prod.s_of.tolist(), prod.q_of.tolist(), strict=True))
    return np.array([v[k] for k in keys])


def reference_region(prod) -> np.ndarray:  # type: ignore[no-untyped-def]
    table = as_dict(prod)
    w = set(table)
    changed = True
    while changed:
        changed = False
        for k in list(w):
            if not any(row is not None and set(row) <= w for row in table[k].values()):
                w.discard(k)
                changed = True
    keys = list(zip(prod.s_of.tolist(), prod.q_of.tolist(), strict=True))
    return np.array([k in w for k in keys])


@pytest.mark.parametrize("seed", range(8))
def test_against_reference_iteration(seed: int) -> None:
    mdp = random_mdp(25, 3, seed=seed, unknown=0.05, label_density=0.4)
    prod = build_product(bomb_monitor() if seed % 2 else action_monitor(), mdp)
    for horizon in (1, 2, 5, 13):
        np.testing.assert_allclose(
            safety_values(prod, horizon).V, reference_values(prod, horizon), atol=1e-12
        )
    r = safety_values(prod, None)
    assert r.exact and r.error <= 1e-10
    np.testing.assert_allclose(r.V, reference_values(prod, None), atol=1e-9)
    region = almost_sure_region(prod)
    np.testing.assert_array_equal(region, reference_region(prod))
    assert (r.V[region] == 1.0).all() and (r.V[~positive_region(prod, region)] == 0.0).all()
    # Q is consistent with V
    np.testing.assert_allclose(r.V, r.Q.max(axis=1), atol=1e-9)


def test_values_decrease_with_horizon_and_bound_the_limit() -> None:
    mdp = grid_mdp(12, 12, slip=0.2, crash=0.01, seed=1)
    aut = SafetyAutomaton(
        ("hazard", "crash"), 3, 0,
        (
            Edge(0, (((0, False), (1, False)),), 0), Edge(0, (((0, True), (1, False)),), 1),
            Edge(1, (((0, False), (1, False)),), 0), Edge(1, (((0, True), (1, False)),), 2),
            Edge(2, (((0, False), (1, False)),), 0),
        ),
    )  # fmt: skip
    prod = build_product(aut, mdp)
    prev = safety_values(prod, 0).V
    for h in (1, 2, 4, 8, 16, 32):
        v = safety_values(prod, h).V
        assert (v <= prev + 1e-15).all()
        prev = v
    limit = safety_values(prod, None)
    assert (prev + 1e-9 >= limit.V).all()
    np.testing.assert_allclose(safety_values(prod, 3000).V, limit.V, atol=1e-9)


def test_warm_start_is_sound() -> None:
    mdp = random_mdp(40, 3, seed=11, label_density=0.4)
    prod = build_product(action_monitor(), mdp)
    cold = safety_values(prod, None)
    warm = safety_values(prod, None, init=cold.V)
    assert warm.iterations * 3 <= cold.iterations, (warm.iterations, cold.iterations)
    np.testing.assert_allclose(warm.V, cold.V, atol=2e-10)
    rng = np.random.default_rng(0)
    garbage = safety_values(prod, None, init=rng.random(prod.n_states))
    np.testing.assert_allclose(garbage.V, cold.V, atol=2e-10)


def test_region_argument_and_transfer() -> None:
    from ltlshield.mdp.counts import counts_from_transitions
    from ltlshield.mdp.estimate import estimate
    from ltlshield.solve import transfer_values

    mdp = random_mdp(30, 3, seed=21, label_density=0.4)
    prod = build_product(action_monitor(), mdp)
    region = almost_sure_region(prod)
    for h in (1, 4, 9):
        with_region = safety_values(prod, h, region=region)
        plain = safety_values(prod, h)
        np.testing.assert_allclose(with_region.V, plain.V, atol=1e-14)
        assert (with_region.V[region] == 1.0).all() and with_region.region is region
    # the online shield re-synthesizes after new counts: warm start through (s, q)
    names = ["a", "b", "c"]
    base = [("a", "go", "b", 5), ("b", "go", "c", 5), ("c", "go", "a", 5), ("b", "go", "b", 5)]
    c1 = counts_from_transitions(names, ["go"], "a", {"b": ["p"]}, base)
    more = [*base, ("b", "go", "b", 20)]
    c2 = counts_from_transitions(names, ["go"], "a", {"b": ["p"]}, more)
    p1, p2 = (
        build_product(bomb_monitor(), estimate(c1)),
        build_product(bomb_monitor(), estimate(c2)),
    )
    v1 = safety_values(p1, None)
    init = transfer_values(p1, v1.V, p2)
    warm, cold = safety_values(p2, None, init=init), safety_values(p2, None)
    np.testing.assert_allclose(warm.V, cold.V, atol=2e-10)
    with pytest.raises(ValueError):
        safety_values(p2, -1)


def test_skipping_converged_states_changes_nothing() -> None:
    """The local sweeps of solve/sweep.py give bit-identical iterates to full sweeps."""
    from ltlshield.solve.values import max_over_actions, q_backup

    mdp = grid_mdp(30, 30, slip=0.1, crash=0.001, seed=4)
    prod = build_product(SafetyAutomaton(("crash",), 1, 0, (Edge(0, (((0, False),),), 0),)), mdp)
    full = q_backup(prod, False)
    v = prod.enabled.reshape(prod.n_states, prod.n_actions).any(axis=1).astype(np.float64)
    for h in range(1, 160):
        v = max_over_actions(full(v), prod.n_actions)
        if h in (5, 40, 159):
            r = safety_values(prod, h + 1)
            np.testing.assert_array_equal(r.V, max_over_actions(full(v), prod.n_actions))


def test_trailing_empty_rows_regression() -> None:
    """Found by hypothesis: rows without successors at the end of the CSR arrays."""
    from ltlshield.solve.rows import any_per_row

    ptr = np.array([0, 2, 4, 4, 4])
    assert any_per_row(np.array([False, False, False, True]), ptr).tolist() == [
        False, True, False, False,
    ]  # fmt: skip
    mdp = random_mdp(4, 2, seed=869, unknown=0.25, label_density=0.4)
    prod = build_product(action_monitor(), mdp)
    np.testing.assert_array_equal(almost_sure_region(prod), reference_region(prod))
    assert not almost_sure_region(prod).any()
    np.testing.assert_allclose(safety_values(prod, None).V, reference_values(prod, None), atol=1e-9)
