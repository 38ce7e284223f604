"""The finite-horizon warm start (solve/warm.py) gives bit for bit the full solve's V and Q:
random MDPs x monitors, random new counts in random rows, chains of warm solves, and the
wiring through ``synthesize(..., warm_start=..., changed_rows=...)``."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_product_build import action_monitor, bomb_monitor

from ltlshield.mdp.counts import Counts, canonical_coo
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.generate import random_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.shield.synthesis import solver_state, synthesize
from ltlshield.solve import almost_sure_region, safety_values
from ltlshield.solve.warm import changed_mdp_rows, warm_safety_values


def base_counts(n: int, n_a: int, seed: int, unknown: float) -> Counts:
    mdp = random_mdp(n, n_a, seed=seed, unknown=unknown, label_density=0.4)
    rows = np.repeat(np.arange(n * n_a, dtype=np.int64), np.diff(mdp.row_ptr))
    counts = np.maximum(np.round(mdp.prob * 30), 1).astype(np.int64)
    r, j, c = canonical_coo(rows, mdp.succ, counts, n, np.int64)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
    return Counts(
        mdp.states, mdp.actions, 0, mdp.label_sets, mdp.label_of, r, j.astype(np.int32), c,
        *empty,
    )  # fmt: skip


def add_counts(c: Counts, rng: np.random.Generator, n_rows_changed: int) -> tuple[Counts, list]:
    """New observations in a few random rows: mostly on known successors, sometimes a new
    successor or a row that had no data (which may change the product's state set)."""
    n, n_a = len(c.states), len(c.actions)
    rows = rng.choice(n * n_a, size=min(n_rows_changed, n * n_a), replace=False)
    new_r, new_j, new_c = [], [], []
    for r in rows.tolist():
        have = c.succ[c.row == r]
        known = have.size and rng.random() < 0.7
        j = int(rng.choice(have)) if known else int(rng.integers(n))
        new_r.append(r)
        new_j.append(j)
        new_c.append(int(rng.integers(1, 6)))
    r, j, v = canonical_coo(
        np.concatenate([c.row, np.array(new_r, np.int64)]),
        np.concatenate([c.succ, np.array(new_j, np.int32)]),
        np.concatenate([c.count, np.array(new_c, np.int64)]),
        n, np.int64,
    )  # fmt: skip
    out = Counts(
        c.states, c.actions, c.initial, c.label_sets, c.label_of, r, j.astype(np.int32), v,
        c.prior_row, c.prior_succ, c.prior_value,
    )  # fmt: skip
    return out, sorted(set(rows.tolist()))


def bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.int64)


def check_step(
    prev: ProductMDP, new: ProductMDP, horizon: int, use_region: bool, prev_vals, hint
) -> tuple[object, bool]:
    """Warm vs full on ``new``; returns the full solve (the next step's previous) and whether
    the warm path applied."""
    r_prev = almost_sure_region(prev) if use_region else None
    r_new = almost_sure_region(new) if use_region else None
    full = safety_values(new, horizon, region=r_new)
    warm = warm_safety_values(
        new, horizon, prev, prev_vals.V, prev_vals.Q,
        region=r_new, previous_region=r_prev, changed_rows=hint,
    )  # fmt: skip
    assert warm is not None  # also when the product gained or lost states (matched by (s, q))
    assert np.array_equal(bits(warm.values.V), bits(full.V))
    assert np.array_equal(bits(warm.values.Q), bits(full.Q.reshape(new.n_states, -1)))
    assert 0 <= warm.affected <= warm.swept <= new.n_states
    return warm.values, True


models = st.tuples(
    st.integers(2, 40),  # states
    st.integers(1, 4),  # actions
    st.integers(0, 10_000),  # seed
    st.floats(0.0, 0.3),  # unknown rows
    st.booleans(),  # which monitor
    st.integers(0, 7),  # horizon
    st.booleans(),  # with the almost-sure region
    st.booleans(),  # every MDP state initial (keeps the product's state set stable)
)


@settings(max_examples=80, deadline=None)
@given(models, st.integers(1, 6), st.booleans())
def test_warm_equals_full_bitwise(params, n_changed: int, with_hint: bool) -> None:
    n, n_a, seed, unknown, bomb, horizon, use_region, all_initial = params
    aut = bomb_monitor() if bomb else action_monitor()
    starts = list(range(n)) if all_initial else None
    rng = np.random.default_rng(seed + 1)
    counts = base_counts(n, n_a, seed, unknown)
    prev = build_product(aut, estimate(counts), initial_states=starts)
    r_prev = almost_sure_region(prev) if use_region else None
    prev_vals = safety_values(prev, horizon, region=r_prev)
    for _ in range(3):  # a chain: each warm solve starts from the previous (warm) one
        counts, rows = add_counts(counts, rng, n_changed)
        new = build_product(aut, estimate(counts), initial_states=starts)
        hint = rows if with_hint else None
        if horizon == 0:
            got = warm_safety_values(new, 0, prev, prev_vals.V, prev_vals.Q)
            assert got is None
            prev_vals = safety_values(new, 0)
        else:
            prev_vals, _ = check_step(prev, new, horizon, use_region, prev_vals, hint)
        prev = new


def test_partial_recomputation_on_a_larger_model() -> None:
    """A few changed rows in a 400-state model recompute only part of the product, and the
    values are still the full solve's, also along a chain of ten warm solves."""
    n, n_a, horizon = 400, 3, 4
    rng = np.random.default_rng(5)
    counts = base_counts(n, n_a, 11, 0.0)
    aut = bomb_monitor()
    starts = list(range(n))
    prev = build_product(aut, estimate(counts), initial_states=starts)
    prev_vals = safety_values(prev, horizon, region=almost_sure_region(prev))
    partial = 0
    for _ in range(10):
        counts, rows = add_counts(counts, rng, 2)
        new = build_product(aut, estimate(counts), initial_states=starts)
        region = almost_sure_region(new)
        warm = warm_safety_values(
            new, horizon, prev, prev_vals.V, prev_vals.Q, region=region,
            previous_region=almost_sure_region(prev), changed_rows=rows,
        )  # fmt: skip
        full = safety_values(new, horizon, region=region)
        if warm is None:
            prev_vals = full
        else:
            assert np.array_equal(bits(warm.values.V), bits(full.V))
            assert np.array_equal(bits(warm.values.Q), bits(full.Q))
            partial += warm.affected < new.n_states
            prev_vals = warm.values
        prev = new
    assert partial >= 5


def test_changed_rows_finds_rows_with_different_data() -> None:
    counts = base_counts(20, 3, 3, 0.2)
    rng = np.random.default_rng(0)
    new_counts, rows = add_counts(counts, rng, 4)
    old, new = estimate(counts), estimate(new_counts)
    changed = changed_mdp_rows(old, new)
    assert changed is not None
    assert set(np.flatnonzero(changed).tolist()) <= set(rows)
    assert changed.any()
    assert not changed_mdp_rows(old, old).any()


def test_no_changes_copies_everything() -> None:
    counts = base_counts(30, 2, 7, 0.0)
    prod = build_product(bomb_monitor(), estimate(counts), initial_states=list(range(30)))
    vals = safety_values(prod, 5)
    warm = warm_safety_values(prod, 5, prod, vals.V, vals.Q)
    assert warm is not None and warm.affected == 0
    assert np.array_equal(bits(warm.values.V), bits(vals.V))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    ("mode", "kw"), [("max-risk", {"delta": 0.1}), ("threshold", {"lam": 0.9})]
)
def test_synthesize_warm_equals_from_scratch(seed: int, mode: str, kw: dict) -> None:
    n = 60
    rng = np.random.default_rng(seed)
    counts = base_counts(n, 3, seed, 0.05)
    aut = bomb_monitor()
    names = [f"s{i}" for i in range(n)]
    opts = {"mode": mode, "horizon": 5, "initial_states": names, **kw}
    shield = synthesize(aut, counts, **opts)
    used = 0
    for _ in range(6):
        counts, rows = add_counts(counts, rng, 3)
        warm = synthesize(aut, counts, warm_start=shield, changed_rows=rows, **opts)
        cold = synthesize(aut, counts, **opts)
        info = warm.stats["warm_start"]
        used += info["used"]
        assert not cold.stats["warm_start"]["used"]
        assert warm.product_states() == cold.product_states()
        for s, q in cold.product_states():
            assert warm.allowed_in(s, q) == cold.allowed_in(s, q)
            assert warm.values_in(s, q) == cold.values_in(s, q)
        assert np.array_equal(
            bits(solver_state(warm).V), bits(solver_state(cold).V[_perm(warm, cold)])
        )
        shield = warm
    assert used >= 1


def _perm(a, b) -> np.ndarray:
    """Index of a's product states in b's product."""
    sa, sb = solver_state(a), solver_state(b)
    return sb.product.index_of(sa.s_of, sa.q_of)


def test_robust_and_unbounded_do_not_take_the_finite_warm_path() -> None:
    counts = base_counts(20, 2, 4, 0.0)
    aut = bomb_monitor()
    names = [f"s{i}" for i in range(20)]
    rng = np.random.default_rng(1)
    for opts in ({"horizon": None}, {"horizon": 3, "confidence": 0.9}):
        first = synthesize(aut, counts, mode="max-risk", delta=0.1, initial_states=names, **opts)
        more, rows = add_counts(counts, rng, 2)
        again = synthesize(
            aut, more, mode="max-risk", delta=0.1, initial_states=names, warm_start=first,
            changed_rows=rows, **opts,
        )  # fmt: skip
        assert not again.stats["warm_start"]["used"]


def test_a_far_change_of_the_almost_sure_region_is_recomputed() -> None:
    """A change more than H steps away can only move a state out of W; the full solve then
    iterates that state (1/10 summed ten times is not 1.0 in floats), so the warm solve must
    recompute it too."""
    length = 12  # chain 11 -> 12 -> ... -> 11 + length, far beyond the horizon
    n = 12 + length + 1
    dead = n - 1  # a state without data: value 0
    last = 11 + length
    rows = [0] * 10 + list(range(1, 11)) + list(range(11, last)) + [last]
    succ = list(range(1, 11)) + [11] * 10 + list(range(12, last + 1)) + [last]
    names = tuple(f"s{i}" for i in range(n))

    def counts_of(r: list[int], j: list[int]) -> Counts:
        cr, cj, cc = canonical_coo(
            np.array(r, np.int64), np.array(j, np.int64), np.ones(len(r), np.int64), n, np.int64
        )
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
        return Counts(
            names, ("a0",), 0, (frozenset(),), np.zeros(n, np.int32), cr, cj.astype(np.int32),
            cc, *empty,
        )  # fmt: skip

    aut = bomb_monitor()
    starts = list(range(n))
    horizon = 4
    prev = build_product(aut, estimate(counts_of(rows, succ)), initial_states=starts)
    new = build_product(
        aut, estimate(counts_of([*rows, last], [*succ, dead])), initial_states=starts
    )
    r_prev, r_new = almost_sure_region(prev), almost_sure_region(new)
    p0 = int(new.index_of(0, 0)[()])
    assert r_prev[prev.index_of(0, 0)[()]] and not r_new[p0]
    prev_vals = safety_values(prev, horizon, region=r_prev)
    full = safety_values(new, horizon, region=r_new)
    assert full.V[p0] != 1.0  # the float sum: the case this test is about
    warm = warm_safety_values(
        new, horizon, prev, prev_vals.V, prev_vals.Q, region=r_new, previous_region=r_prev
    )
    assert warm is not None
    assert np.array_equal(bits(warm.values.V), bits(full.V))
    assert np.array_equal(bits(warm.values.Q), bits(full.Q))


def test_changed_action_propositions_are_seen_through_next_q() -> None:
    """Same MDP, other action propositions: rows whose automaton successor differs count as
    changed even though no MDP row did."""
    warm_used = 0
    for seed in range(30):
        n = 15
        mdp = estimate(base_counts(n, 3, seed, 0.1))
        starts = list(range(n))
        aut = action_monitor()
        prev = build_product(aut, mdp, initial_states=starts)
        props = {"a2": frozenset({"a1"})}
        new = build_product(aut, mdp, initial_states=starts, action_props=props)
        if np.array_equal(prev.next_q, new.next_q):
            continue
        vals = safety_values(prev, 3)
        warm = warm_safety_values(new, 3, prev, vals.V, vals.Q)
        if warm is None:
            assert not np.array_equal(prev.sorted_keys, new.sorted_keys)
            continue
        full = safety_values(new, 3)
        assert np.array_equal(bits(warm.values.V), bits(full.V))
        assert np.array_equal(bits(warm.values.Q), bits(full.Q))
        warm_used += 1
    assert warm_used >= 3


def grow_counts(c: Counts, rng: np.random.Generator, m: int) -> tuple[Counts, list[int]]:
    """``m`` new MDP states appended (states found online), labelled at random, each reached
    by a new observation from a random old row and with observed rows of its own."""
    n, n_a = len(c.states), len(c.actions)
    states = c.states + tuple(f"new{n + i}" for i in range(m))
    label_of = np.concatenate([c.label_of, rng.integers(0, len(c.label_sets), m)]).astype(
        c.label_of.dtype
    )
    src = rng.choice(n * n_a, size=m).astype(np.int64)
    own = (np.arange(n, n + m)[:, None] * n_a + np.arange(n_a)).ravel()
    row = np.concatenate([c.row, src, own])
    succ = np.concatenate([c.succ, np.arange(n, n + m), rng.integers(0, n + m, own.size)])
    cnt = np.concatenate([c.count, rng.integers(1, 4, m + own.size)])
    r, j, v = canonical_coo(row, succ.astype(np.int32), cnt.astype(np.int64), n + m, np.int64)
    out = Counts(
        states, c.actions, c.initial, c.label_sets, label_of, r, j.astype(np.int32), v,
        c.prior_row, c.prior_succ, c.prior_value,
    )  # fmt: skip
    return out, sorted(set(src.tolist()) | set(own.tolist()))


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("use_region", [False, True])
def test_product_growth_is_bitwise_the_full_solve(seed: int, use_region: bool) -> None:
    """States found online (new MDP states, hence new product states and rows): the previous
    values are carried over by (s, q), the new states and their cone recomputed, bit for bit
    the full solve's; also along a chain that grows and changes counts."""
    rng = np.random.default_rng(seed)
    aut = bomb_monitor() if seed % 2 else action_monitor()
    horizon = int(rng.integers(1, 7))
    counts = base_counts(int(rng.integers(5, 40)), int(rng.integers(1, 4)), seed, 0.1)
    starts = list(range(len(counts.states)))  # the old states; new ones are reached by rows
    prev = build_product(aut, estimate(counts), initial_states=starts)
    r_prev = almost_sure_region(prev) if use_region else None
    prev_vals = safety_values(prev, horizon, region=r_prev)
    grown = 0
    for step in range(4):
        if step % 2 == 0:
            counts, rows = grow_counts(counts, rng, int(rng.integers(1, 5)))
        else:
            counts, rows = add_counts(counts, rng, 3)
        new = build_product(aut, estimate(counts), initial_states=starts)
        grown += new.n_states != prev.n_states
        prev_vals, _ = check_step(prev, new, horizon, use_region, prev_vals, rows)
        prev = new
    assert grown >= 1


def test_changed_rows_of_a_grown_mdp() -> None:
    counts = base_counts(10, 2, 4, 0.0)
    grown, rows = grow_counts(counts, np.random.default_rng(1), 3)
    changed = changed_mdp_rows(estimate(counts), estimate(grown))
    assert changed is not None and changed.size == 13 * 2
    assert changed[20:].all()  # every row of a new state
    assert set(np.flatnonzero(changed).tolist()) <= set(rows)
    assert changed_mdp_rows(estimate(grown), estimate(counts)) is None  # states lost
