"""The online skip test's compiled kernels (ltlshield._online) against their numpy paths,
and the skip test's soundness check once more with the numpy paths (native.disabled())."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_skipbound import run_case
from test_solve_warm import add_counts, base_counts

from ltlshield.mdp.estimate import estimate
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import _changed_product_rows, _recomputed, rows_of
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve import native
from ltlshield.solve.qualitative import affected_depth
from ltlshield.solve.rows import reverse_graph

_k = native.online()
needs_kernels = pytest.mark.skipif(_k is None, reason="compiled kernels not built")


def _states(seed: int):
    """A solved random model and a chain of new row estimates on it (state, NewRows)."""
    from test_product_build import bomb_monitor

    rng = np.random.default_rng(seed)
    n, n_a = int(rng.integers(5, 40)), int(rng.integers(1, 4))
    counts = base_counts(n, n_a, seed, 0.1)
    synth = Synthesizer(bomb_monitor(), Rule.max_risk(0.2, horizon=4),
                        initial_states=list(counts.states), warn_unlabelled=False)  # fmt: skip
    synth.run(counts)
    counts, rows = add_counts(counts, rng, int(rng.integers(1, 5)))
    state = synth.state
    assert state is not None and state.product is not None
    return state, rows_of(estimate(counts), np.array(rows)), rng


def _changed_or_skip(seed: int):
    """``_states(seed)``'s state, its product, the changed product rows and the generator;
    the test is skipped when skipbound gives up on the rows (its reason)."""
    state, new, rng = _states(seed)
    product = state.product
    rows = _changed_product_rows(product, state.V, new)
    if isinstance(rows, str):
        pytest.skip(rows)
    return state, product, rows, rng


@needs_kernels
@pytest.mark.parametrize("seed", range(12))
def test_backward_depth_matches_numpy(seed: int) -> None:
    state, _, rng = _states(seed)
    product = state.product
    assert product is not None
    rev = reverse_graph(product)
    seeds = rng.random(product.n_states) < 0.1
    through = rng.random(product.n_states) < 0.6
    for expand in (None, through):
        for steps in (None, 0, 1, 3):
            got = affected_depth(rev, product.n_actions, seeds, expand, steps)
            with native.disabled():
                want = affected_depth(rev, product.n_actions, seeds, expand, steps)
            assert np.array_equal(got, want)


@needs_kernels
@pytest.mark.parametrize("seed", range(12))
def test_finite_q_matches_numpy(seed: int) -> None:
    state, product, rows, rng = _changed_or_skip(seed)
    for horizon in (1, 2, 5):
        cone = np.flatnonzero(rng.random(product.n_states) < 0.4).astype(np.int64)
        fixed = state.almost_sure & (rng.random(product.n_states) < 0.5)
        got = _recomputed(product, rows, horizon, cone, fixed)
        with native.disabled():
            want = _recomputed(product, rows, horizon, cone, fixed)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


@needs_kernels
def test_kernels_reject_bad_input() -> None:
    state, new, _ = _states(3)
    product = state.product
    assert product is not None
    rev = reverse_graph(product)
    n = product.n_states
    depth = np.full(n, -1, dtype=np.int64)
    depth[0] = 0
    with pytest.raises(ValueError, match="rev_ptr"):
        _k.backward_depth(rev[0][:-1], rev[1], product.n_actions, depth)
    bad = rev[1].astype(np.int64)
    bad[:] = n * product.n_actions + 7
    with pytest.raises(ValueError, match="out of range"):
        _k.backward_depth(rev[0], bad, product.n_actions, np.zeros(n, dtype=np.int64))
    with pytest.raises(TypeError, match="int64"):
        _k.backward_depth(rev[0], rev[1], product.n_actions, depth.astype(np.int32))
    rows = _changed_product_rows(product, state.V, new)
    assert not isinstance(rows, str)
    args = [product.row_ptr, product.succ, product.prob, rows.changed, rows.new_ptr,
            rows.new_col, rows.new_prob, product.n_actions]  # fmt: skip
    fixed = np.zeros(n, dtype=bool)
    with pytest.raises(ValueError, match="out of range"):
        _k.finite_q(*args, np.array([n], dtype=np.int64), fixed, 3, np.empty(product.n_actions))
    with pytest.raises(ValueError, match="len"):
        _k.finite_q(*args, np.array([0], dtype=np.int64), fixed, 3, np.empty(1 + product.n_actions))
    with pytest.raises(TypeError, match="bool"):
        _k.finite_q(*args, np.array([0], dtype=np.int64), fixed.astype(np.int64), 3,
                    np.empty(product.n_actions))  # fmt: skip


def test_online_kernels_turned_off() -> None:
    with native.disabled():
        assert native.online() is None
    assert native.online() is _k


def test_skip_is_sound_with_numpy_paths() -> None:
    with native.disabled():
        outcomes = [run_case(seed) for seed in range(0, 120, 3)]
    assert any(s for s, _ in outcomes) and any(n for _, n in outcomes)


@needs_kernels
@pytest.mark.parametrize("seed", range(20))
def test_merge_coo_matches_numpy(seed: int) -> None:
    from ltlshield.shield.online_model import _merge_rows

    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 80))
    r = np.sort(rng.integers(0, 30, size=n)).astype(np.int64)
    arrays = (r, rng.integers(0, 9, size=n).astype(np.int32), rng.random(n))
    rows = np.flatnonzero(rng.random(30) < 0.3).astype(np.int64)
    k = int(rng.integers(0, 10)) if rows.size else 0
    nr = np.sort(rng.choice(rows, size=k)) if k else np.zeros(0, dtype=np.int64)
    new = (nr.astype(np.int64), rng.integers(0, 9, size=k).astype(np.int64), rng.random(k))
    got = _merge_rows(arrays, rows, new)
    with native.disabled():
        want = _merge_rows(arrays, rows, new)
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype and np.array_equal(g, w)
    with pytest.raises(ValueError, match="merge_coo"):
        size = got[0].size + 1
        outs = (np.empty(size, np.int64), np.empty(size, np.int32), np.empty(size))
        _k.merge_coo(*arrays, rows, new[0], new[1].astype(np.int32), new[2], *outs)


@needs_kernels
def test_row_estimates_reject_bad_input() -> None:
    pj, pv = np.array([2, 1], dtype=np.int32), np.array([1.0, 1.0])  # not ascending
    lo, hi = np.array([0]), np.array([2])
    empty_lo = np.array([0])
    out = (np.empty(2, np.int64), np.empty(2, np.int64), np.empty(2))
    with pytest.raises(ValueError, match="ascending"):
        _k.row_estimates(pj, pv, pj[:0], pv[:0], lo, hi, empty_lo, empty_lo, *out)
    m = _k.row_estimates(pj[::-1].copy(), pv, pj[:0], pv[:0], lo, hi, empty_lo, empty_lo, *out)
    assert m == 2 and out[1].tolist() == [1, 2] and out[2].tolist() == [0.5, 0.5]


@needs_kernels
@pytest.mark.parametrize("seed", range(30))
def test_changed_rows_match_numpy(seed: int) -> None:
    state, new, _ = _states(seed)
    product = state.product
    assert product is not None
    got = _changed_product_rows(product, state.V, new)
    with native.disabled():
        want = _changed_product_rows(product, state.V, new)
    if isinstance(want, str):
        assert got == want
        return
    assert not isinstance(got, str)
    for name in want.__dataclass_fields__:
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and g.shape == w.shape, name
        if name == "new_ptr":  # sparse: defined at r, r + 1 of the changed rows and the end
            defined = np.concatenate([want.prow, want.prow + 1, [w.size - 1]])
            g, w = g[defined], w[defined]
        assert np.array_equal(g.view(np.uint8), w.view(np.uint8)), name  # bit for bit


@needs_kernels
@pytest.mark.parametrize("seed", range(12))
def test_changed_rows_with_a_wrong_state_start_table(seed: int, monkeypatch: Any) -> None:
    """``changed_rows``' table of where each MDP state's keys begin (skipbound._state_starts)
    only saves searches: with no table, a stale one (every start 0, every start past the
    end, random starts) the same product rows and entries come out."""
    from ltlshield.shield import skipbound

    state, new, _ = _states(seed)
    product = state.product
    assert product is not None
    want = _changed_product_rows(product, state.V, new)
    n_s, n_keys = product.mdp.n_states + 1, product.sorted_keys.size
    rng = np.random.default_rng(seed)
    tables = [
        None, np.zeros(n_s, np.int64), np.full(n_s, n_keys, np.int64),
        rng.integers(-2, n_keys + 3, size=n_s).astype(np.int64), np.zeros(2, np.int64),
    ]  # fmt: skip
    for table in tables:
        monkeypatch.setattr(skipbound, "_state_starts", lambda *a, t=table: t)
        got = _changed_product_rows(product, state.V, new)
        if isinstance(want, str):
            assert got == want
            continue
        assert not isinstance(got, str)
        for name in ("prow", "owner", "cost", "e_row", "e_succ", "support_grows", "e_prob"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


@needs_kernels
@pytest.mark.parametrize("seed", range(12))
def test_overlay_pointer_is_read_only_where_changed(seed: int) -> None:
    """The overlay's row pointer is sparse (changed_rows writes only the changed rows' r and
    r + 1): every reader gives the same arrays with the other entries poisoned."""
    import dataclasses

    from ltlshield.shield.skipbound import _bound, _overlay_rows

    state, product, rows, rng = _changed_or_skip(seed)
    defined = np.zeros(rows.new_ptr.size, dtype=bool)
    defined[np.concatenate([rows.prow, rows.prow + 1, [rows.new_ptr.size - 1]])] = True
    poisoned = np.where(defined, rows.new_ptr, np.int64(2**62))
    bad = dataclasses.replace(rows, new_ptr=poisoned)
    cone = np.flatnonzero(rng.random(product.n_states) < 0.4).astype(np.int64)
    fixed = state.almost_sure & (rng.random(product.n_states) < 0.5)
    got, want = _overlay_rows(product, bad, cone), _overlay_rows(product, rows, cone)
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(_bound(product, rows, 5, cone), _bound(product, bad, 5, cone))
    assert np.array_equal(_recomputed(product, rows, 5, cone, fixed),
                          _recomputed(product, bad, 5, cone, fixed))  # fmt: skip
    with native.disabled():
        assert np.array_equal(_recomputed(product, rows, 5, cone, fixed),
                              _recomputed(product, bad, 5, cone, fixed))  # fmt: skip


def _same_bits(a: np.ndarray, b: np.ndarray, name: str) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape, name
    assert np.array_equal(np.ascontiguousarray(a).view(np.uint8),
                          np.ascontiguousarray(b).view(np.uint8)), name  # fmt: skip


@needs_kernels
@pytest.mark.parametrize("seed", range(30))
@pytest.mark.parametrize("with_reverse", [False, True])
def test_rewritten_product_matches_numpy(seed: int, with_reverse: bool) -> None:
    """apply_rows: with the state's reverse graph kept, one absorb_rows call (MDP and
    product rewritten, reverse graph, W, almost-sure actions, redo, gained transitions),
    else the separate kernels; both bit for bit the numpy path's."""
    import dataclasses

    from ltlshield.shield.absorb import apply_rows

    state, new, _ = _states(seed)
    product = state.product
    assert product is not None
    if with_reverse:
        state = dataclasses.replace(state, reverse=reverse_graph(product))
    rows = _changed_product_rows(product, state.V, new)
    if isinstance(rows, str):
        return
    got = apply_rows(state, new, rows)
    with native.disabled():
        want = apply_rows(state, new, rows)
    assert (got is None) == (want is None)
    if got is None or want is None:
        return
    g, w = got.increment.update, want.increment.update
    assert np.array_equal(g.changed, w.changed) and g.n_old == w.n_old
    assert np.array_equal(g.opened, w.opened)
    for a, b, name in zip(g.added, w.added, ("added succ", "added row"), strict=True):
        assert np.array_equal(a, b), name
    for name in ("row_ptr", "succ", "prob"):
        _same_bits(getattr(g.product, name), getattr(w.product, name), name)
        _same_bits(getattr(got.mdp, name), getattr(want.mdp, name), "mdp " + name)
    assert g.product.mdp is got.mdp
    assert np.array_equal(got.increment.region, want.increment.region)
    assert np.array_equal(got.increment.actions, want.increment.actions)
    assert got.increment.actions.shape == want.increment.actions.shape
    assert np.array_equal(got.increment.redo, want.increment.redo)
    for a, b in zip(got.increment.reverse, want.increment.reverse, strict=True):
        _same_bits(np.asarray(a), np.asarray(b), "reverse")


@needs_kernels
def test_absorb_rows_refuses_bad_input() -> None:
    """absorb_rows checks its arrays' lengths and every index it reads (ValueError)."""
    import dataclasses

    from ltlshield.shield.absorb import _apply_compiled

    for seed in range(30):
        state, new, _ = _states(seed)
        product = state.product
        rows = _changed_product_rows(product, state.V, new)
        if not isinstance(rows, str) and rows.support_grows.any():
            break
    else:
        pytest.skip("no seed with a gained successor")
    state = dataclasses.replace(state, reverse=reverse_graph(product))
    assert _apply_compiled(_k, state, product, new, rows) is not None
    n_rows = product.n_states * product.n_actions
    for prow in (np.repeat(rows.prow[:1], rows.prow.size), rows.prow + n_rows):
        if prow.size < 2 and prow[0] < n_rows:
            continue  # (one row cannot repeat)
        with pytest.raises(ValueError, match="absorb_rows"):  # repeated / out of range
            _apply_compiled(_k, state, product, new, dataclasses.replace(rows, prow=prow))
    far = dataclasses.replace(rows, e_succ=rows.e_succ + product.n_states)
    with pytest.raises(ValueError, match="absorb_rows"):
        _apply_compiled(_k, state, product, new, far)
    short = dataclasses.replace(state, almost_sure=state.almost_sure[:-1])
    with pytest.raises(ValueError, match="absorb_rows"):
        _apply_compiled(_k, short, product, new, rows)
    with pytest.raises(ValueError, match="absorb_rows"):
        _k.absorb_rows((), ())


@needs_kernels
@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("bound_first", [False, True])
def test_exact_check_matches_numpy(seed: int, bound_first: bool) -> None:
    """decisions_fixed after the changed rows: one exact_check call gives the numpy stages'
    outcome (fixed, reason, cone, whether the exact check ran, the bound bit for bit,
    states) and their Q'_H up to rounding, for the three rule kinds and horizons 1-6, W
    leavers included (the rounding answer asked only when needed)."""
    from test_skipbound import rule_of

    from ltlshield.shield.skipbound import decisions_fixed

    state, new, rng = _states(seed)
    product = state.product
    assert product is not None
    rev = reverse_graph(product)
    for kind in range(3):
        rule = rule_of(rng, kind, int(rng.integers(1, 7)))
        answer = bool(rng.random() < 0.7)  # is_rounding_safe's, as a skipper caches it
        known = answer if kind == 1 else (lambda a=answer: a)  # the answer, or asked for it
        args = (product, state.V, state.Q, state.almost_sure, rule, new, rev, known)
        got = decisions_fixed(*args, bound_first=bound_first, values=True)
        with native.disabled():
            want = decisions_fixed(*args, bound_first=bound_first, values=True)
        assert (got.fixed, got.reason, got.cone, got.exact) == (
            want.fixed, want.reason, want.cone, want.exact), (kind, got, want)  # fmt: skip
        assert np.isnan(got.bound) == np.isnan(want.bound)
        assert np.isnan(want.bound) or got.bound == want.bound
        assert (got.states is None) == (want.states is None)
        if got.states is not None and want.states is not None:
            assert np.array_equal(got.states, want.states)
            assert got.q is not None and want.q is not None and got.q.shape == want.q.shape
            np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-14)
        assert (got.rows is None) == (want.rows is None)


@needs_kernels
def test_exact_check_refuses_bad_input() -> None:
    """exact_check checks its arrays' lengths and every index it reads (ValueError)."""
    import dataclasses

    from ltlshield.shield.skipbound import _exact_compiled

    state, product, rows, _ = _changed_or_skip(3)
    rev = reverse_graph(product)
    rule = Rule.max_risk(0.2, horizon=4)
    args = (product, state.Q, state.almost_sure, rule)
    _exact_compiled(_k, *args, rows, rev, lambda: True, True)
    n_rows = product.n_states * product.n_actions
    for bad in (
        dataclasses.replace(rows, prow=rows.prow + n_rows),
        dataclasses.replace(rows, e_row=rows.e_row + rows.prow.size,
                            support_grows=np.ones_like(rows.support_grows)),
        dataclasses.replace(rows, new_col=rows.new_col + product.n_states),
    ):  # fmt: skip
        with pytest.raises(ValueError, match="exact_check"):
            _exact_compiled(_k, *args, bad, rev, lambda: True, True)
    with pytest.raises(ValueError, match="exact_check"):
        _exact_compiled(_k, *args, rows, (rev[0], rev[1] + n_rows), lambda: True, True)
    with pytest.raises(ValueError, match="exact_check"):
        _exact_compiled(_k, product, state.Q[:-1], state.almost_sure, rule, rows, rev,
                        lambda: True, True)  # fmt: skip


@needs_kernels
@pytest.mark.parametrize("seed", range(20))
def test_extend_reverse_matches_numpy(seed: int) -> None:
    from ltlshield.solve.region_update import extend_reverse

    state, _, rng = _states(seed)
    product = state.product
    assert product is not None
    rev = reverse_graph(product)
    n = product.n_states
    grow = int(rng.integers(0, 3))
    k = int(rng.integers(1, 12))
    targets = rng.integers(0, n + grow, size=k).astype(np.int64)
    new_rows = rng.integers(0, (n + grow) * product.n_actions, size=k).astype(np.int64)
    got = extend_reverse(rev, n + grow, (targets, new_rows))
    with native.disabled():
        want = extend_reverse(rev, n + grow, (targets, new_rows))
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype and np.array_equal(g, w)
    with pytest.raises(ValueError, match="sorted"):
        out = (np.empty(n + 1, dtype=np.int64), np.empty(rev[1].size + 2, dtype=rev[1].dtype))
        _k.extend_reverse(rev[0], rev[1], np.array([1, 0]), np.array([0, 0]), *out)


@needs_kernels
@pytest.mark.parametrize("seed", range(20))
def test_row_leaves_match_numpy(seed: int) -> None:
    from ltlshield.shield.skipbound import _region_leavers
    from ltlshield.solve.region_update import _safe_rows

    state, new, rng = _states(seed)
    product = state.product
    assert product is not None
    region = rng.random(product.n_states) < 0.7
    states = np.flatnonzero(rng.random(product.n_states) < 0.5).astype(np.int64)
    got = _safe_rows(product, states, region)
    with native.disabled():
        want = _safe_rows(product, states, region)
    assert np.array_equal(got, want)
    rows = _changed_product_rows(product, state.V, new)
    if not isinstance(rows, str):
        got = _region_leavers(product, region, rows)
        with native.disabled():
            want = _region_leavers(product, region, rows)
        assert np.array_equal(got, want)


@needs_kernels
def test_row_kernels_reject_bad_input() -> None:
    state, new, _ = _states(5)
    product = state.product
    assert product is not None
    n, n_a = product.n_states, product.n_actions
    region = np.ones(n, dtype=bool)
    out = (np.empty(1, dtype=bool), np.empty(1, dtype=bool))
    with pytest.raises(ValueError, match="out of range"):
        _k.row_leaves(product.row_ptr, product.succ, region, np.array([n * n_a]), *out)
    bad = product.succ.astype(np.int64)
    bad[:] = n + 3
    rows = np.arange(n * n_a, dtype=np.int64)
    many = (np.empty(rows.size, dtype=bool), np.empty(rows.size, dtype=bool))
    with pytest.raises(ValueError, match="out of range"):
        _k.row_leaves(product.row_ptr, bad, region, rows, *many)
    with pytest.raises(ValueError, match="one output"):
        _k.row_leaves(product.row_ptr, product.succ, region, rows, *out)
    changed = _changed_product_rows(product, state.V, new)
    assert not isinstance(changed, str)
    size = product.succ.size + changed.new_col.size
    res = (np.empty(n * n_a + 1, dtype=np.int64), np.empty(size, dtype=product.succ.dtype),
           np.empty(size), np.empty(1, dtype=bool))  # fmt: skip
    with pytest.raises(ValueError, match="rewrite_rows"):  # prow not ascending / sizes
        _k.rewrite_rows(product.row_ptr, product.succ, product.prob, np.array([3, 1]),
                        changed.new_ptr, changed.new_col, changed.new_prob, *res)  # fmt: skip
    inputs = (
        product.mdp.row_ptr, product.mdp.succ, product.mdp.prob, product.mdp.known,
        np.array([product.mdp.n_states * n_a + 5]), new.owner[:0], new.succ[:0], new.prob[:0],
        product.sorted_keys, product.sorted_index, product.next_q, state.V,
        product.automaton.n_states, n_a, 0,
    )  # fmt: skip
    kinds = (np.int64, np.int64, float, float, np.int64, np.int64, bool, float)
    outs = (
        *(np.empty(4, dtype=d) for d in kinds), np.zeros(n * n_a, bool),
        np.empty(n * n_a + 1, np.int64), np.empty(4, np.int64), np.empty(4),
    )  # fmt: skip
    with pytest.raises(ValueError, match="out of range"):
        _k.changed_rows(inputs, outs)


@needs_kernels
@pytest.mark.parametrize("seed", range(6))
def test_finite_q_stops_at_a_fixpoint(seed: int) -> None:
    """A horizon of 2**40 (a user may write one) ends once a sweep changes nothing: both
    paths give the same Q as each other (found by fuzzing: the kernel ran 2**40 sweeps)."""
    state, product, rows, rng = _changed_or_skip(seed)
    cone = np.flatnonzero(rng.random(product.n_states) < 0.4).astype(np.int64)
    fixed = state.almost_sure & (rng.random(product.n_states) < 0.5)
    got = _recomputed(product, rows, 2**40, cone, fixed)
    with native.disabled():
        want = _recomputed(product, rows, 2**40, cone, fixed)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@needs_kernels
@pytest.mark.parametrize("n_q", [2**40, 2**62])
def test_changed_rows_with_a_huge_automaton_size(n_q: int) -> None:
    """A hostile n_q is answered at once (a result or ValueError): the kernel walks the sorted
    product keys of each MDP state instead of searching every q, and rejects keys s * n_q + q
    that would overflow (found by fuzzing: it ran n_q searches per row)."""
    state, new, _ = _states(3)
    product = state.product
    assert product is not None
    mdp, n_a, i64 = product.mdp, product.n_actions, np.int64
    cap, n_rows = 64, product.n_states * n_a
    outs = (
        np.empty(cap, i64), np.empty(cap, i64), np.empty(cap), np.empty(cap),
        np.empty(cap, i64), np.empty(cap, i64), np.empty(cap, bool), np.empty(cap),
        np.zeros(n_rows, bool), np.empty(n_rows + 1, i64), np.empty(cap, i64), np.empty(cap),
    )  # fmt: skip
    inputs = (
        mdp.row_ptr, mdp.succ, mdp.prob, mdp.known, new.rows, new.owner, new.succ, new.prob,
        product.sorted_keys, product.sorted_index, product.next_q, state.V, n_q, n_a,
        int(product.automaton.initial),
    )  # fmt: skip
    try:
        code, _, _ = _k.changed_rows(inputs, outs)
    except ValueError:
        return
    assert code in (0, 1, 2)


def _decision_case(seed: int, kind: str):
    """A solved product and Q arrays near the rule's boundaries and in exact ties (so every
    reason of _same_decisions occurs among the seeds)."""
    state, _, rng = _states(seed)
    product = state.product
    assert product is not None
    n, n_a = product.n_states, product.n_actions
    rule = {"max-risk": Rule.max_risk(0.2, horizon=4), "threshold": Rule.threshold(0.9, horizon=4),
            "almost-sure": Rule.almost_sure(horizon=4)}[kind]  # fmt: skip
    q_old = rng.choice([0.0, 0.5, 0.8, 0.8 + 1e-13, 0.9, 1.0], size=(n, n_a))
    q_old[rng.random((n, n_a)) < 0.5] = rng.random()
    center = q_old + rng.choice([0.0, 0.0, 1e-13, -0.05, 0.3], size=(n, n_a))
    width = rng.choice([0.0, 1e-14, 1e-3, 0.1], size=(n, n_a)) * (rng.random() < 0.5)
    return product, q_old, center, width, np.arange(n, dtype=np.int64), rule, state.almost_sure


@needs_kernels
@pytest.mark.parametrize("kind", ["max-risk", "threshold", "almost-sure"])
def test_same_decisions_matches_numpy(kind: str) -> None:
    from ltlshield.shield.skipbound import _same_decisions

    reasons = set()
    for seed in range(40):
        product, q_old, center, width, cone, rule, region = _decision_case(seed, kind)
        singles = [cone[i : i + 1] for i in range(min(cone.size, 8))]
        for states in [cone, cone[: max(1, cone.size // 3)], cone[:0], *singles]:
            args = (product, q_old[states], center[states], width[states], states, rule, region)
            got = _same_decisions(*args)
            with native.disabled():
                want = _same_decisions(*args)
            assert got == want
            reasons.add(got)
            same = (product, q_old[states], q_old[states], np.zeros_like(width[states]))
            got = _same_decisions(*same, states, rule, region)
            with native.disabled():
                assert got == _same_decisions(*same, states, rule, region)
    assert len(reasons) >= 3  # the cases reach several outcomes


@needs_kernels
def test_same_decisions_rejects_bad_input() -> None:
    q = np.zeros(6)
    none = np.zeros(0, dtype=bool)
    assert _k.same_decisions(0, 3, q, q, q, none, 0.9, 0.0, 1e-12) in (0, 1, 2, 3, 4)
    with pytest.raises(ValueError, match="n_actions"):
        _k.same_decisions(0, 4, q, q, q, none, 0.9, 0.0, 1e-12)
    with pytest.raises(ValueError, match="kind"):
        _k.same_decisions(3, 3, q, q, q, none, 0.9, 0.0, 1e-12)
    with pytest.raises(ValueError, match="admitted"):
        _k.same_decisions(2, 3, q, q, q, none, 0.9, 0.0, 1e-12)
    with pytest.raises(ValueError, match="n_actions"):
        _k.same_decisions(0, 0, q, q, q, none, 0.9, 0.0, 1e-12)
    with pytest.raises(ValueError):
        _k.same_decisions(1, 3, q, q[:5], q, none, 0.9, 0.9, 1e-12)
    with pytest.raises(TypeError, match="float64"):
        _k.same_decisions(0, 3, q.astype(np.int64), q, q, none, 0.9, 0.0, 1e-12)


def _lying_in_buffers(state: Any, room: int) -> tuple[Any, Any]:
    """``state`` with its MDP, product, reverse graph, W and actions copied into buffers
    with ``room`` more entries (absorb.Buffers), and those buffers."""
    import dataclasses

    from ltlshield.shield.absorb import Buffers

    def spare(a: np.ndarray, extra: int) -> tuple[np.ndarray, np.ndarray]:
        buf = np.empty(a.size + extra, a.dtype)
        buf[: a.size] = a
        return buf, buf[: a.size]

    product = state.product
    mdp = product.mdp
    (ms, msv), (mp, mpv) = spare(mdp.succ, room), spare(mdp.prob, room)
    (ps, psv), (pp, ppv) = spare(product.succ, room), spare(product.prob, room)
    (rr, rrv) = spare(state.reverse[1], room)
    buffers = Buffers(
        (mdp.row_ptr.copy(), ms, mp), (product.row_ptr.copy(), ps, pp),
        (state.reverse[0].copy(), rr), state.almost_sure.copy(), state.action_mask.ravel().copy(),
    )  # fmt: skip
    mdp2 = dataclasses.replace(mdp, row_ptr=buffers.mdp[0], succ=msv, prob=mpv)
    product2 = dataclasses.replace(product, mdp=mdp2, row_ptr=buffers.product[0], succ=psv,
                                   prob=ppv)  # fmt: skip
    state2 = dataclasses.replace(
        state, product=product2, reverse=(buffers.reverse[0], rrv), almost_sure=buffers.region,
        action_mask=buffers.actions.reshape(state.action_mask.shape),
    )  # fmt: skip
    return state2, buffers


@needs_kernels
@pytest.mark.parametrize("seed", range(30))
def test_absorb_rows_in_place_matches_copy(seed: int) -> None:
    """absorb_rows in place (rows rewritten where they lie, the stretches after them moved,
    the reverse graph merged backwards) gives the copying call's arrays bit for bit; without
    room it writes nothing and apply_rows copies."""
    import dataclasses

    from ltlshield.shield.absorb import _apply_compiled, _lies_in, apply_rows

    state, new, _ = _states(seed)
    product = state.product
    state = dataclasses.replace(state, reverse=reverse_graph(product))
    rows = _changed_product_rows(product, state.V, new)
    if isinstance(rows, str):
        return
    want = _apply_compiled(_k, state, product, new, rows)
    for room in (0, 10_000):
        state2, buffers = _lying_in_buffers(state, room)
        assert _lies_in(state2, state2.product, buffers)
        saved = [np.array(a, copy=True) for a in (*buffers.mdp, *buffers.product)]
        got = _apply_compiled(_k, state2, state2.product, new, rows, buffers)
        if want is None:
            assert got is None
            continue
        assert not isinstance(want, str)
        grows = (want.mdp.succ.size > product.mdp.succ.size
                 or want.increment.update.product.succ.size > product.succ.size
                 or want.increment.update.added[0].size > 0)  # fmt: skip
        if room == 0 and grows:
            assert isinstance(got, str)  # no room: nothing written
            for a, b in zip(saved, (*buffers.mdp, *buffers.product), strict=True):
                _same_bits(a, b, "untouched")
            again = apply_rows(state2, new, rows, buffers)  # copies instead
            assert again is not None and again.buffers is not None
            assert again.buffers.mdp[1] is not buffers.mdp[1]
            got = again
        assert got is not None and not isinstance(got, str)
        g, w = got.increment.update, want.increment.update
        assert np.array_equal(g.changed, w.changed)
        for a, b in zip(g.added, w.added, strict=True):
            assert np.array_equal(a, b)
        for name in ("row_ptr", "succ", "prob"):
            _same_bits(getattr(g.product, name), getattr(w.product, name), name)
            _same_bits(getattr(got.mdp, name), getattr(want.mdp, name), "mdp " + name)
        for a, b in zip(got.increment.reverse, want.increment.reverse, strict=True):
            _same_bits(np.asarray(a), np.asarray(b), "reverse")
        for name in ("region", "actions", "redo"):
            a, b = getattr(got.increment, name), getattr(want.increment, name)
            assert np.array_equal(a, b) and a.shape == b.shape, name
