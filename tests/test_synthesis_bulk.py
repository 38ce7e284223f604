"""Bulk (vectorized) helpers of synthesis checked against plain-Python definitions:
reachability under the allowed actions, and the labels of the shield.json head."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from test_product_build import bomb_monitor

from ltlshield.mdp.generate import random_mdp
from ltlshield.product import build_product
from ltlshield.shield import reach
from ltlshield.shield.reach import reachable_under
from ltlshield.shield.synthesis import _labels
from ltlshield.solve import native


def reference_reachable(product, allowed: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    seen = set(int(p) for p in product.initial_states)
    todo = deque(seen)
    n_a = product.n_actions
    while todo:
        p = todo.popleft()
        for a in range(n_a):
            r = p * n_a + a
            if not allowed[p, a]:
                continue
            for j in range(int(product.row_ptr[r]), int(product.row_ptr[r + 1])):
                t = int(product.succ[j])
                if t not in seen:
                    seen.add(t)
                    todo.append(t)
    out = np.zeros(product.n_states, dtype=bool)
    out[list(seen)] = True
    return out


@pytest.mark.parametrize("compiled", [False, True, "kernel"])
@pytest.mark.parametrize("seed", range(6))
def test_reachable_under_matches_a_plain_search(
    seed: int, compiled: bool | str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # compiled: scipy's csgraph search (large products), else the numpy frontier search;
    # "kernel": the compiled breadth-first search (_kernels.reach_rows, when built)
    if compiled == "kernel" and native.kernels() is None:
        pytest.skip("compiled kernels not built")
    if compiled != "kernel":
        monkeypatch.setattr(reach, "_reachable_compiled", lambda *args: None)
    monkeypatch.setattr(reach, "SCIPY_REACH_MIN_TRANSITIONS", 0 if compiled else 1 << 62)
    monkeypatch.setattr(reach, "SCIPY_REACH_ALWAYS", 0 if compiled else 1 << 62)
    mdp = random_mdp(150, 3, seed=seed, unknown=0.1)
    product = build_product(bomb_monitor(), mdp, initial_states=[0, 7, 7, 3], restarts=True)
    rng = np.random.default_rng(seed)
    for density in (1.0, 0.6, 0.3):
        allowed = rng.random((product.n_states, product.n_actions)) < density
        got = reachable_under(product, allowed)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, reference_reachable(product, allowed))


def test_reach_rows_checks_its_input() -> None:
    kernel = native.kernels()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    product = build_product(bomb_monitor(), random_mdp(40, 2, seed=1), restarts=True)
    ok = np.ones(product.n_states * product.n_actions, dtype=bool)
    starts = np.array([0], dtype=np.int64)
    seen = np.zeros(product.n_states, dtype=bool)
    args = (product.row_ptr, product.succ, ok, product.n_actions)
    assert kernel.reach_rows(*args, starts, seen) == int(seen.sum()) > 0
    bad = product.succ.copy()
    bad[:] = product.n_states  # every successor past the states
    with pytest.raises(ValueError, match="out of range"):
        kernel.reach_rows(product.row_ptr, bad, ok, product.n_actions, starts,
                          np.zeros(product.n_states, dtype=bool))  # fmt: skip
    with pytest.raises(ValueError, match="out of range"):
        kernel.reach_rows(*args, np.array([product.n_states]), np.zeros(product.n_states, bool))
    with pytest.raises(ValueError, match="allowed flag"):
        kernel.reach_rows(*args, starts, np.zeros(product.n_states + 1, dtype=bool))
    with pytest.raises(TypeError, match="int32"):
        kernel.reach_rows(product.row_ptr, product.succ.astype(np.int64), ok, product.n_actions,
                          starts, seen)  # fmt: skip


def test_labels_lists_the_labelled_states_in_state_order() -> None:
    mdp = random_mdp(40, 2, seed=3, label_density=0.3)
    expected = {
        s: sorted(mdp.label_sets[k])
        for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
        if mdp.label_sets[k]
    }
    got = _labels(mdp)
    assert got == expected and list(got) == list(expected)


def test_cold_unbounded_synthesis_builds_one_reverse_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    """On the hard grid W's wide first frontier takes the full pass without a reverse graph, so
    a cold unbounded synthesis builds one, the solver's (it was built twice: once for W)."""
    from ltlshield.mdp.generate import pit_grid_mdp
    from ltlshield.shield.rule import Rule
    from ltlshield.shield.synthesis import Synthesizer
    from ltlshield.solve import qualitative, rows, values

    built: list[int] = []
    original = rows.reverse_graph

    def counting(product):  # type: ignore[no-untyped-def]
        built.append(product.n_states)
        return original(product)

    for module in (rows, values, qualitative):
        monkeypatch.setattr(module, "reverse_graph", counting)
    mdp = pit_grid_mdp(70, 70, seed=3)
    table = Synthesizer("G !crash & G !(hazard & X hazard)", Rule.max_risk(0.1, horizon=None)).run(
        mdp, warm=False
    )
    assert built == [table.stats["product_states"]]
