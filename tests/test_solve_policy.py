"""The policy-iteration guess of the unbounded value (solve/policy.py): certified bounds.

Checked independently of the layout: the returned bounds satisfy F(lower) >= lower and
F(upper) <= upper with the plain product backup, contain the value of a long reference
iteration (and Storm's sound value), are at most 2 tol apart; a failing guess falls back soundly.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor
from test_solve_layout import pit_monitor, products, reference_values, small_chunks  # noqa: F401

import ltlshield.solve.policy as policy_mod
import ltlshield.solve.values as values_mod
from ltlshield.mdp.generate import grid_mdp, pit_grid_mdp, random_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import almost_sure_region, safety_values
from ltlshield.solve.layout import layers_from, make_layout
from ltlshield.solve.policy import PolicyResult, policy_bounds
from ltlshield.solve.rows import SMALL, reverse_graph
from ltlshield.solve.values import max_over_actions, q_backup


def hard_products() -> list[ProductMDP]:
    """Products where graph analysis decides little (values strictly between 0 and 1), so the
    warm-up sweeps do not finish the job and the policy rounds run."""
    out = []
    for seed in range(4):
        pit = pit_grid_mdp(8 + seed, 6 + 2 * seed, seed=seed, slip=0.05 * (seed + 1),
                           hazard_density=0.1 * seed)  # fmt: skip
        out.append(build_product(pit_monitor(), pit))
        grid = grid_mdp(10, 8, slip=0.2, crash=0.01, hazard_density=0.15, seed=seed)
        out.append(build_product(pit_monitor(), grid))
    return out


def solve_with_policy(
    prod: ProductMDP, tol: float, **kwargs: int
) -> tuple[PolicyResult, np.ndarray]:
    """policy_bounds on the ranked layout, set up as safety_values does; and the iterated
    states."""
    rev = reverse_graph(prod)
    region = almost_sure_region(prod, rev)
    layers = layers_from(prod, region, rev)
    positive = layers >= 0
    todo = np.flatnonzero(positive & ~region)
    lay = make_layout(prod, todo, layers)
    lower, upper = region.astype(np.float64), positive.astype(np.float64)
    kwargs.setdefault("rounds", 8)  # enough rounds to certify (safety_values stops at 3)
    return policy_bounds(lay, lower, upper, tol, 100_000, **kwargs), todo


def check_certificate(prod: ProductMDP, res: PolicyResult, todo: np.ndarray, tol: float) -> None:
    step = q_backup(prod, False)
    f_lo = max_over_actions(step(res.lower), prod.n_actions)
    f_hi = max_over_actions(step(res.upper), prod.n_actions)
    assert (f_lo[todo] >= res.lower[todo] - 1e-15).all()
    assert (f_hi[todo] <= res.upper[todo] + 1e-15).all()
    assert float((res.upper[todo] - res.lower[todo]).max(initial=0.0)) <= 2 * tol


@pytest.mark.usefixtures("small_chunks")
def test_policy_bounds_are_certified_and_contain_the_value() -> None:
    rounds = 0
    for prod in products() + hard_products():
        value = reference_values(prod, None)  # one reference, both tolerances
        for tol in (1e-10, 1e-6):
            res, todo = solve_with_policy(prod, tol)
            if not todo.size:
                continue
            rounds += res.sweeps > policy_mod.WARMUP
            assert (res.lower[todo] <= value[todo] + 1e-12).all()
            assert res.certified
            check_certificate(prod, res, todo, tol)
            assert (res.upper[todo] >= value[todo] - 1e-12).all()
    assert rounds >= 12


def test_policy_bounds_on_a_large_pit_grid_agree_with_value_iteration(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    prod = build_product(pit_monitor(), pit_grid_mdp(64, 64, seed=5))
    assert prod.n_transitions > SMALL  # scipy's kernels, not the numpy path
    res, todo = solve_with_policy(prod, 1e-10)
    assert res.certified
    check_certificate(prod, res, todo, 1e-10)
    new = safety_values(prod, None)
    off = PolicyResult  # optimistic value iteration alone (the path before the policy guess)
    monkeypatch.setattr(
        values_mod, "policy_bounds", lambda lay, lo, hi, *a, **k: off(lo, hi, 0, False)
    )
    old = safety_values(prod, None)
    assert new.exact and old.exact
    np.testing.assert_allclose(new.V, old.V, atol=2e-10, rtol=0)
    assert new.error <= 1e-10


def test_failed_guess_falls_back_soundly(monkeypatch: pytest.MonkeyPatch) -> None:
    prod = hard_products()[3]
    res, todo = solve_with_policy(prod, 1e-10, rounds=0)
    assert not res.certified and todo.size
    value = reference_values(prod, None)
    assert (res.lower[todo] <= value[todo] + 1e-12).all()  # the warm-up lower bound
    monkeypatch.setattr(policy_mod, "ROUNDS", 0)
    monkeypatch.setattr(values_mod, "policy_bounds", policy_mod.policy_bounds)
    fallback = safety_values(prod, None)
    assert fallback.exact
    np.testing.assert_allclose(fallback.V, value, atol=1e-9)


@pytest.mark.storm
@pytest.mark.parametrize("seed", range(8))
def test_policy_bounds_contain_storms_value_on_random_mdps(seed: int) -> None:
    pytest.importorskip("stormpy")
    from ltlshield.solve.storm import storm_environment, storm_values, to_storm

    if seed % 2:
        mdp = pit_grid_mdp(7 + seed, 5 + seed, seed=seed, hazard_density=0.05 * seed)
        prod = build_product(pit_monitor(), mdp)
    else:
        mdp = random_mdp(50 + 9 * seed, 2 + seed % 3, seed=200 + seed, label_density=0.3)
        prod = build_product((action_monitor, bomb_monitor)[seed % 4 // 2](), mdp)
    res, todo = solve_with_policy(prod, 1e-9)
    storm = storm_values(to_storm(prod), None, storm_environment(1e-12))
    assert (res.lower[todo] <= storm[todo] + 1e-11).all()
    assert res.certified
    check_certificate(prod, res, todo, 1e-9)
    assert (res.upper[todo] >= storm[todo] - 1e-11).all()
    np.testing.assert_allclose(safety_values(prod, None, tol=1e-9).V, storm, atol=2e-9)


def test_patched_chain_gives_the_rebuilt_chains_floats() -> None:
    from ltlshield.solve.layout import Iterator
    from ltlshield.solve.policy import patch_chain, policy_layout

    rng = np.random.default_rng(3)
    patched_some = False
    for prod in hard_products() + products():
        rev = reverse_graph(prod)
        region = almost_sure_region(prod, rev)
        layers = layers_from(prod, region, rev)
        todo = np.flatnonzero((layers >= 0) & ~region)
        if todo.size < 4:
            continue
        lay = make_layout(prod, todo, layers)
        x = rng.random(prod.n_states)
        sigma = rng.integers(0, prod.n_actions, todo.size)
        chain = policy_layout(lay, sigma)
        for _ in range(5):
            new = sigma.copy()
            states = rng.choice(todo.size, size=max(1, todo.size // 10), replace=False)
            new[states] = rng.integers(0, prod.n_actions, states.size)
            changed = np.flatnonzero(new != sigma)
            patched = patch_chain(chain, lay, changed, new)
            want = Iterator(policy_layout(lay, new)).q_values(x)
            if patched is None:  # some new row is longer: the caller rebuilds
                chain = policy_layout(lay, new)
            else:
                patched_some = True
                got = Iterator(patched).q_values(x)
                np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))
                chain = patched
            sigma = new
    assert patched_some
