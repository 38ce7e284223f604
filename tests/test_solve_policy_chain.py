"""Modified policy iteration inside optimistic value iteration (solve/policy_chain.py).

The cold unbounded point solve of large products takes this path; here it is forced on small
products too (``POLICY_CHAIN_MIN_TRANSITIONS = 0``) and checked against the layout path
(Gauss-Seidel sweeps over all actions, run to 1e-13), on random models and the hard pit grid,
with the sound bounds checked on every state. Storm comparisons of this path are in
``test_solve_storm.py``.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor

import ltlshield.solve.policy_chain as pc
import ltlshield.solve.values as values_mod
from ltlshield.automata.safety import Edge, SafetyAutomaton
from ltlshield.mdp.generate import pit_grid_mdp, random_mdp
from ltlshield.mdp.sparsetools import kernel
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import almost_sure_region, native, safety_values
from ltlshield.solve.layout import layers_from
from ltlshield.solve.rows import reverse_graph

NEVER = 10**15


def hazard_monitor() -> SafetyAutomaton:
    """G !crash & G !(hazard & X hazard & X X hazard), as in the benchmarks."""
    free, haz = ((0, False), (1, False)), ((0, True), (1, False))
    return SafetyAutomaton(
        ("hazard", "crash"), 3, 0,
        (Edge(0, (free,), 0), Edge(0, (haz,), 1), Edge(1, (free,), 0), Edge(1, (haz,), 2),
         Edge(2, (free,), 0)),
    )  # fmt: skip


def reference(prod: ProductMDP, monkeypatch: pytest.MonkeyPatch) -> np.ndarray:
    """The value to 1e-13 by the layout path (sweeps over all actions)."""
    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", NEVER)
    ref = safety_values(prod, None, tol=1e-13)
    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", 0)
    return ref.V


def bounds_of(prod: ProductMDP, tol: float, max_iterations: int = 10**6) -> pc.PolicyBounds:
    region = almost_sure_region(prod)
    layers = layers_from(prod, region, reverse_graph(prod))
    res = pc.policy_bounds(prod, region, layers >= 0, layers, tol, max_iterations)
    assert res is not None
    return res


def random_products() -> list[ProductMDP]:
    out = []
    for seed in range(24):
        mdp = random_mdp(30 + 9 * seed, 2 + seed % 4, seed=seed, unknown=0.05, label_density=0.35)
        out.append(build_product(bomb_monitor() if seed % 2 else action_monitor(), mdp))
    return out


@pytest.mark.parametrize("tol", [1e-10, 1e-6])
def test_random_models_agree_with_the_layout_path_and_bounds_are_sound(
    tol: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    for prod in random_products():
        ref = reference(prod, monkeypatch)
        res = safety_values(prod, None, tol=tol)
        assert res.exact
        assert res.error <= tol / 2 + 1e-15  # (x + tol) - x is tol up to rounding
        assert np.abs(res.V - ref).max() <= res.error + 1e-13
        b = bounds_of(prod, tol)
        assert b.certified
        assert (b.lower <= ref + 1e-13).all()  # the lower bound is below the value ...
        assert (b.upper >= ref - 1e-13).all()  # ... and the certified upper bound above it
        assert (b.upper - b.lower).max() <= tol + 1e-15


def test_the_chain_sweep_is_an_in_place_gauss_seidel_sweep() -> None:
    """One compiled call = the state-by-state Gauss-Seidel sweep of the chosen rows, to the
    last bit (each row summed in the product's entry order from 0.0)."""
    prod = build_product(bomb_monitor(), random_mdp(60, 3, seed=4, label_density=0.3))
    region = almost_sure_region(prod)
    layers = layers_from(prod, region, reverse_graph(prod))
    todo = np.flatnonzero((layers >= 0) & ~region)
    order = todo[np.argsort(layers[todo], kind="stable")]
    it = pc._Iteration(prod, region, order, kernel("csr_matvec"))
    rng = np.random.default_rng(0)
    choice = rng.integers(0, prod.n_actions, order.size)
    it.chain.choose(np.arange(order.size), choice)
    it.chain.choose(np.arange(0, order.size, 3), (choice[::3] + 1) % prod.n_actions)  # switch
    x = it.x.copy()
    x[: order.size] = rng.random(order.size)
    expected = it.product_vector(x[: order.size])
    for i, p in enumerate(order.tolist()):  # Gauss-Seidel in the chain's order, plain Python
        row = p * prod.n_actions + int(it.chain.sigma[i])
        total = 0.0
        for e in range(int(prod.row_ptr[row]), int(prod.row_ptr[row + 1])):
            total += float(prod.prob[e]) * float(expected[prod.succ[e]])
        expected[p] = total
    it.chain.sweep(x)
    assert x[order.size] == 1.0 and x[order.size + 1] == 0.0
    np.testing.assert_array_equal(x[: order.size], expected[order])


@pytest.mark.parametrize("compiled", [True, False])
def test_pit_grid_policy_changes_many_times(
    compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The hard grid: the greedy policy is switched in many improvement steps; the values
    still agree with the layout path and the default (large-product) path is this one.
    ``compiled``: with the compiled kernels (if built) or their numpy fallbacks."""
    if compiled and native.kernels() is None:
        pytest.skip("compiled kernels not built")
    prod = build_product(hazard_monitor(), pit_grid_mdp(64, 64, seed=1))
    assert values_mod.uses_policy_chain(prod)  # above SMALL transitions: the default path
    ref = reference(prod, monkeypatch)
    switched: list[int] = []  # states whose row changed, per step (the first policy first)
    improve, start = pc._Iteration.improve, pc._Iteration.start

    def counting(step: Any) -> Any:
        def run(self: pc._Iteration, *args: Any) -> Any:
            before = self.chain.sigma.copy()
            out = step(self, *args)
            switched.append(int((self.chain.sigma != before).sum()))
            return out

        return run

    monkeypatch.setattr(pc._Iteration, "improve", counting(improve))
    monkeypatch.setattr(pc._Iteration, "start", counting(start))
    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", values_mod.SMALL + 1)
    with contextlib.nullcontext() if compiled else native.disabled():
        res = safety_values(prod, None)
    assert sum(1 for k in switched[1:] if k) >= 4, switched  # switches after the first policy
    assert sum(switched[1:]) > prod.n_states // 10, switched
    assert res.exact and res.error == pytest.approx(5e-11)
    assert np.abs(res.V - ref).max() <= res.error + 1e-13
    inner = (ref > 1e-9) & (ref < 1 - 1e-9)
    assert inner.mean() > 0.9  # values strictly between 0 and 1 almost everywhere


def test_failed_guesses_fall_back_to_interval_iteration(monkeypatch: pytest.MonkeyPatch) -> None:
    prod = build_product(hazard_monitor(), pit_grid_mdp(12, 12, seed=3))
    ref = reference(prod, monkeypatch)
    monkeypatch.setattr(pc._Iteration, "certify", lambda self, tol: None)

    def two(*args: Any) -> pc.PolicyBounds:
        out = pc.policy_bounds(*args[:6], attempts=2)
        assert out is not None
        return out

    monkeypatch.setattr(values_mod, "policy_bounds", two)
    res = safety_values(prod, None, tol=1e-8)
    assert res.exact and res.error <= 1e-8
    assert np.abs(res.V - ref).max() <= res.error + 1e-13
    region = almost_sure_region(prod)
    layers = layers_from(prod, region, reverse_graph(prod))
    b = two(prod, region, layers >= 0, layers, 1e-8, 10**6)
    assert not b.certified and (b.lower <= ref + 1e-13).all()


def test_iteration_limit_keeps_the_upper_bound_sound(monkeypatch: pytest.MonkeyPatch) -> None:
    prod = build_product(hazard_monitor(), pit_grid_mdp(12, 12, seed=3))
    ref = reference(prod, monkeypatch)
    res = safety_values(prod, None, max_iterations=4)
    assert not res.exact
    assert (ref - 1e-13 <= res.V).all()  # V is the upper bound
    assert np.abs(res.V - ref).max() <= res.error + 1e-13


def test_robust_and_warm_solves_do_not_take_the_chain(monkeypatch: pytest.MonkeyPatch) -> None:
    """Robust (interval) and warm-started solves keep their paths, bit for bit."""
    from test_solve_robust import _counts_of

    from ltlshield.mdp.estimate import estimate

    prod = build_product(bomb_monitor(), estimate(_counts_of(2), confidence=0.9))
    init = np.full(prod.n_states, 0.5)
    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", NEVER)
    before = [safety_values(prod, None, robust=True), safety_values(prod, None, init=init)]
    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", 0)
    monkeypatch.setattr(values_mod, "policy_bounds", None)  # calling it would fail
    after = [safety_values(prod, None, robust=True), safety_values(prod, None, init=init)]
    for old, new in zip(before, after, strict=True):
        np.testing.assert_array_equal(old.V, new.V)
        np.testing.assert_array_equal(old.Q, new.Q)
        assert old.iterations == new.iterations and old.error == new.error


def test_sizes_of_the_default_switch() -> None:
    small = build_product(bomb_monitor(), random_mdp(30, 2, seed=1, label_density=0.3))
    assert not values_mod.uses_policy_chain(small)  # numpy layout sweeps, no scipy import


def test_a_given_reverse_graph_gives_the_same_solve() -> None:
    """``safety_values(..., reverse=...)`` (the caller's reverse graph) changes nothing."""
    prod = build_product(hazard_monitor(), pit_grid_mdp(40, 40, seed=2))
    plain = safety_values(prod, None)
    given = safety_values(prod, None, reverse=reverse_graph(prod))
    np.testing.assert_array_equal(plain.V, given.V)
    np.testing.assert_array_equal(plain.Q, given.Q)
    assert plain.iterations == given.iterations and plain.error == given.error


def test_many_switches_are_gathered_in_product_order() -> None:
    """A switch of most states (rows gathered in the product's order) writes the same chain
    as the same switches made a few states at a time (rows gathered in sweep order)."""
    prod = build_product(hazard_monitor(), pit_grid_mdp(48, 48, seed=5))
    region = almost_sure_region(prod)
    layers = layers_from(prod, region, reverse_graph(prod))
    todo = np.flatnonzero((layers >= 0) & ~region)
    order = todo[np.argsort(layers[todo], kind="stable")]
    rng = np.random.default_rng(3)
    first = rng.integers(0, prod.n_actions, order.size)
    second = rng.integers(0, prod.n_actions, order.size)
    chains = []
    for step in (order.size, 7):
        it = pc._Iteration(prod, region, order, kernel("csr_matvec"))
        it.chain.choose(np.arange(order.size), first, fresh=True)
        for lo in range(0, order.size, step):
            states = np.arange(lo, min(lo + step, order.size))[::-1]  # any order of states
            it.chain.choose(states, second[states])
        chains.append(it.chain)
    for name in ("indices", "data", "sigma"):
        np.testing.assert_array_equal(getattr(chains[0], name), getattr(chains[1], name))
