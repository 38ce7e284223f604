"""The compiled kernels (ltlshield._kernels) against numpy on the product's own arrays."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.automata.translate import translate
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import build_product
from ltlshield.solve import native

_k = native.kernels()
pytestmark = pytest.mark.skipif(_k is None, reason="compiled kernels not built")


def _reference(product, order, x):
    """Jacobi max backup of the states ``order`` with numpy."""
    n_a = product.n_actions
    rows = np.repeat(np.arange(product.n_states * n_a), np.diff(product.row_ptr))
    q = np.bincount(rows, product.prob * x[product.succ], minlength=product.n_states * n_a)
    return q.reshape(-1, n_a).max(axis=1)[order]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_max_backup_matches_numpy(seed):
    product = build_product(translate("G !crash"), pit_grid_mdp(9, 7, seed=seed))
    rng = np.random.default_rng(seed)
    x = rng.random(product.n_states)
    order = rng.permutation(product.n_states)
    out = np.empty(order.size)
    top = _k.max_backup(order, product.row_ptr, product.succ, product.prob, product.n_actions,
                        x, out)  # fmt: skip
    want = _reference(product, order, x)
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-15)
    assert top == pytest.approx(float((want - x[order]).max()), abs=1e-15)
    # in place: a Gauss-Seidel sweep; each state sees the values updated before it
    y = x.copy()
    _k.max_backup(order, product.row_ptr, product.succ, product.prob, product.n_actions, y)
    z = x.copy()
    for p in order.tolist():
        z[p] = max(z[p], _reference(product, np.array([p]), z)[0])
    np.testing.assert_allclose(y, z, rtol=0, atol=1e-15)


def test_max_backup_rejects_bad_input():
    product = build_product(translate("G !crash"), pit_grid_mdp(4, 4))
    x = np.zeros(product.n_states)
    args = (product.row_ptr, product.succ, product.prob, product.n_actions)
    with pytest.raises(ValueError, match="out of range"):
        _k.max_backup(np.array([product.n_states]), *args, x)
    with pytest.raises(TypeError, match="float64"):
        _k.max_backup(np.array([0]), *args, x.astype(np.float32))
    with pytest.raises(TypeError, match="writable"):
        x.flags.writeable = False
        _k.max_backup(np.array([0]), *args, x)
    bad = product.succ.copy()
    bad[0] = product.n_states + 5
    with pytest.raises(ValueError, match="out of range"):
        _k.max_backup(np.arange(product.n_states), product.row_ptr, bad, product.prob,
                      product.n_actions, np.zeros(product.n_states))  # fmt: skip
    with pytest.raises(ValueError, match="row_ptr"):
        _k.max_backup(np.array([0]), product.row_ptr[:-1], *args[1:], np.zeros(product.n_states))


def test_disabled_turns_kernels_off():
    with native.disabled():
        assert native.kernels() is None
    assert native.kernels() is _k


def _iteration(product):
    """A policy-chain iteration (solve/policy_chain.py) of ``product``, with its order."""
    from ltlshield.mdp.sparsetools import kernel
    from ltlshield.solve import almost_sure_region
    from ltlshield.solve.layout import layers_from
    from ltlshield.solve.policy_chain import _Iteration
    from ltlshield.solve.rows import reverse_graph

    region = almost_sure_region(product)
    layers = layers_from(product, region, reverse_graph(product))
    todo = np.flatnonzero((layers >= 0) & ~region)
    order = todo[np.argsort(layers[todo], kind="stable")]
    return _Iteration(product, region, order, kernel("csr_matvec")), layers


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_greedy_matches_the_numpy_improvement_step(seed):
    """Choices (ties keep sigma; -1 takes action 0 on ties), best values and margins as
    policy_chain._best_and_margin gives them from the Q of all actions, bit for bit."""
    from ltlshield.mdp.generate import random_mdp
    from ltlshield.solve.policy_chain import _best_and_margin

    mdp = pit_grid_mdp(9, 7, seed=seed) if seed % 2 else random_mdp(40, 1 + seed, seed=seed)
    product = build_product(translate("G !crash"), mdp)
    n, n_a = product.n_states, product.n_actions
    rng = np.random.default_rng(seed)
    for x in (rng.random(n), rng.integers(0, 3, n) / 2.0):  # the second: many ties
        states = rng.permutation(n)[: n // 2 + 1]
        slots = rng.permutation(states.size)
        sigma = rng.integers(-1, n_a, states.size)
        q = np.zeros(n * n_a)
        rows = np.repeat(np.arange(n * n_a), np.diff(product.row_ptr))
        np.add.at(q, rows, product.prob * x[product.succ])
        q_by_slot = np.zeros((n_a, states.size))
        q_by_slot[:, slots] = q.reshape(n, n_a)[states].T
        choice, best, margin, _ = _best_and_margin(q_by_slot.copy(), np.maximum(sigma, 0))
        got, out_best, out_margin = sigma.copy(), np.empty(states.size), np.empty(states.size)
        top, changed = _k.greedy(states, slots, product.row_ptr, product.succ, product.prob,
                                 n_a, x, got, out_best, out_margin)  # fmt: skip
        np.testing.assert_array_equal(got, choice)
        np.testing.assert_allclose(out_best, best, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out_margin, margin, rtol=0, atol=1e-15)
        assert changed == int((got != sigma).sum())
        assert top == pytest.approx(float((out_best[slots] - x[states]).max()), abs=1e-15)


def test_greedy_rewrites_the_chain_as_choose_does():
    """greedy(..., chain=...) leaves the same rows as the numpy step + PolicyChain.choose."""
    from ltlshield.solve.policy_chain import _best_and_margin

    product = build_product(translate("G !crash"), pit_grid_mdp(12, 10, seed=4))
    x = np.random.default_rng(5).random(product.n_states)
    results = []
    it, _ = _iteration(product)
    it.chain.greedy(_k, it.by_product, it.slot_of, x, it.best)  # the first policy
    it.chain.greedy(_k, it.by_product, it.slot_of, 1.0 - x, it.best)  # switches
    results.append(it.chain)
    with native.disabled():
        it, _ = _iteration(product)
        for i, values in enumerate((x, 1.0 - x)):
            q = np.zeros(product.n_states * product.n_actions)
            rows = np.repeat(np.arange(q.size), np.diff(product.row_ptr))
            np.add.at(q, rows, product.prob * values[product.succ])
            q_in = q.reshape(-1, product.n_actions)[it.order].T.copy()
            sigma = np.maximum(it.chain.sigma, 0)
            choice, _, _, changed = _best_and_margin(q_in, sigma, margin=False)
            if i == 0:
                changed = np.arange(it.t)
            it.chain.choose(changed, choice[changed], fresh=i == 0)
        results.append(it.chain)
    compiled, plain = results
    assert compiled.lead == 0 and plain.lead == 1  # (the numpy chain has -1 diagonals)
    rows = np.ones(plain.data.size, dtype=bool)
    rows[plain.ptr[:-1]] = False
    np.testing.assert_array_equal(compiled.ptr, plain.ptr - np.arange(plain.ptr.size))
    np.testing.assert_array_equal(compiled.indices, plain.indices[rows])
    np.testing.assert_array_equal(compiled.weights(), plain.data[rows])
    np.testing.assert_array_equal(compiled.sigma, plain.sigma)


def test_bfs_layers_matches_the_numpy_search():
    from ltlshield.solve import almost_sure_region
    from ltlshield.solve.layout import layers_from
    from ltlshield.solve.rows import reverse_graph

    for seed in range(4):
        product = build_product(translate("G !crash"), pit_grid_mdp(15, 11, seed=seed))
        region, reverse = almost_sure_region(product), reverse_graph(product)
        compiled = layers_from(product, region, reverse)
        with native.disabled():
            plain = layers_from(product, region, reverse)
        np.testing.assert_array_equal(compiled, plain)
        assert (compiled == -1).any() and compiled.max() > 5


def test_new_kernels_reject_bad_input():
    product = build_product(translate("G !crash"), pit_grid_mdp(4, 4))
    n, n_a = product.n_states, product.n_actions
    x, best = np.zeros(n), np.zeros(n)
    sigma = np.zeros(n, dtype=np.int64)
    args = (product.row_ptr, product.succ, product.prob, n_a, x, sigma, best)
    with pytest.raises(ValueError, match="out of range"):
        _k.greedy(np.array([n]), np.array([0]), *args)
    with pytest.raises(ValueError, match="out of range"):
        _k.greedy(np.array([0]), np.array([n]), *args)
    bad = product.succ.copy()
    bad[-1] = n + 3
    with pytest.raises(ValueError, match="out of range"):
        _k.greedy(np.arange(n), np.arange(n), product.row_ptr, bad, product.prob, n_a, x,
                  sigma, best)  # fmt: skip
    with pytest.raises(ValueError, match="equal lengths"):
        _k.greedy(np.arange(n), np.arange(n - 1), *args)
    for lo, hi in ((0, 10**9), (-7, 2), (5, 3)):  # row pointers past the entries / out of order
        ptr = product.row_ptr.copy()  # (found by fuzzing: greedy read past succ)
        ptr[2], ptr[3] = lo, hi
        with pytest.raises(ValueError, match="out of range"):
            _k.greedy(np.arange(n), np.arange(n), ptr, *args[1:])
    with pytest.raises(TypeError, match="int64"):
        _k.greedy(np.arange(n), np.arange(n), *args[:5], sigma.astype(np.int32), best)
    tight = (np.arange(n + 1, dtype=np.int64), np.zeros(n, dtype=np.int32), np.zeros(n),
             np.zeros(n, dtype=np.int32), n, 1)  # fmt: skip
    with pytest.raises(ValueError, match="longer than its slot"):  # slots of one entry
        _k.greedy(np.arange(n), np.arange(n), *args[:5], np.full(n, -1), best, None, tight)
    room = np.array([1])
    out_idx, out_data = np.zeros(4, dtype=np.int32), np.zeros(4)
    row = int(np.argmax(np.diff(product.row_ptr)))
    with pytest.raises(ValueError, match="longer than its room"):
        _k.copy_rows(np.array([row]), np.array([0]), room, product.row_ptr, product.succ,
                     product.prob, np.zeros(n, dtype=np.int32), 0, out_idx, out_data)  # fmt: skip
    with pytest.raises(ValueError, match="out of range"):
        _k.copy_rows(np.array([row]), np.array([3]), np.array([4]), product.row_ptr,
                     product.succ, product.prob, np.zeros(n, dtype=np.int32), 0, out_idx,
                     out_data)  # fmt: skip
    from ltlshield.solve.rows import reverse_graph

    rev_ptr, rev_rows = reverse_graph(product)
    with pytest.raises(ValueError, match="bad entry"):
        _k.bfs_layers(rev_ptr, rev_rows, n_a, np.full(n, 2, dtype=np.int64))
    bad_rows = rev_rows.copy()
    bad_rows[0] = n * n_a
    with pytest.raises(ValueError, match="out of range"):  # (all seeds: every list is read)
        _k.bfs_layers(rev_ptr, bad_rows, n_a, np.zeros(n, dtype=np.int64))
    with pytest.raises(ValueError, match="len"):
        _k.bfs_layers(rev_ptr[:-1], rev_rows, n_a, np.zeros(n, dtype=np.int64))


def test_compiled_and_numpy_unbounded_solves_agree(monkeypatch):
    """The default unbounded solve (policy chain) with and without the kernels: the same
    floats (every row is summed in the same order on both paths)."""
    import ltlshield.solve.values as values_mod
    from ltlshield.solve import safety_values
    from ltlshield.solve.values import uses_policy_chain

    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", 0)  # (large products')
    for seed in (1, 2):
        product = build_product(translate("G !crash"), pit_grid_mdp(60, 50, seed=seed))
        assert uses_policy_chain(product)
        a = safety_values(product, None)
        with native.disabled():
            b = safety_values(product, None)
        np.testing.assert_array_equal(a.V, b.V)
        np.testing.assert_array_equal(a.Q, b.Q)
        assert a.iterations == b.iterations and a.error == b.error and a.exact


def test_almost_sure_matches_the_numpy_fixpoint():
    """W and its kept rows by the compiled worklist = the numpy fixpoint (hard grids, and
    random models with two monitors)."""
    from test_solve_policy_chain import random_products

    from ltlshield.solve.qualitative import almost_sure_region_actions
    from ltlshield.solve.rows import reverse_graph

    products = [build_product(translate("G !crash"), pit_grid_mdp(15, 11, seed=s)) for s in (0, 1)]
    nontrivial = 0
    for product in products + random_products():
        reverse = reverse_graph(product)
        region, actions = almost_sure_region_actions(product, reverse)
        with native.disabled():
            plain_region, plain_actions = almost_sure_region_actions(product, reverse)
        np.testing.assert_array_equal(region, plain_region)
        np.testing.assert_array_equal(actions, plain_actions)
        nontrivial += bool(0 < region.sum() < product.n_states)
    assert nontrivial >= 10
    n, n_a = products[0].n_states, products[0].n_actions
    rev_ptr, rev_rows = reverse_graph(products[0])
    bad = rev_rows.copy()
    bad[:] = n * n_a  # every entry out of range
    with pytest.raises(ValueError, match="out of range"):
        _k.almost_sure(rev_ptr, bad, n_a, products[0].enabled.copy(), np.empty(n, dtype=bool))
    with pytest.raises(TypeError, match="bool"):
        _k.almost_sure(rev_ptr, rev_rows, n_a, products[0].enabled.astype(np.int64),
                       np.empty(n, dtype=bool))  # fmt: skip
    with pytest.raises(ValueError, match="len"):
        _k.almost_sure(rev_ptr, rev_rows, n_a, products[0].enabled.copy(), np.empty(n - 1, bool))


def test_backup_all_is_the_product_mat_vec_and_its_max():
    from ltlshield.mdp.sparsetools import kernel
    from ltlshield.solve.rows import ProductRows

    product = build_product(translate("G !crash"), pit_grid_mdp(20, 13, seed=2))
    n, n_a = product.n_states, product.n_actions
    x = np.random.default_rng(2).random(n)
    q, v = np.empty(n * n_a), np.empty(n)
    _k.backup_all(product.row_ptr, product.succ, product.prob, n_a, x, q, v)
    want = ProductRows(product, kernel("csr_matvec")).matvec(x, np.empty(n * n_a))
    np.testing.assert_array_equal(q, want)  # the same floats as scipy's mat-vec
    np.testing.assert_array_equal(v, want.reshape(n, n_a).max(axis=1))
    bad = product.succ.copy()
    bad[5] = -1
    with pytest.raises(ValueError, match="out of range"):
        _k.backup_all(product.row_ptr, bad, product.prob, n_a, x, q, v)
    with pytest.raises(ValueError, match="len"):
        _k.backup_all(product.row_ptr, product.succ, product.prob, n_a, x, q[:-1], v)


def test_chain_weights_as_codes_and_the_full_palette_fallback(monkeypatch):
    """The compiled chain keeps its weights as one-byte codes into a palette (the pit grid
    has a handful of distinct probabilities); a model with more than 256 of them turns the
    weights into float64 mid-solve (PolicyChain.widen) -- both solves give the numpy path's
    floats."""
    import dataclasses

    import ltlshield.solve.policy_chain as pc
    import ltlshield.solve.values as values_mod
    from ltlshield.solve import safety_values

    monkeypatch.setattr(values_mod, "POLICY_CHAIN_MIN_TRANSITIONS", 0)
    chains = []
    init = pc.PolicyChain.__init__

    def keep(self, *args, **kw):
        init(self, *args, **kw)
        chains.append(self)

    monkeypatch.setattr(pc.PolicyChain, "__init__", keep)
    grid = build_product(translate("G !crash"), pit_grid_mdp(30, 20, seed=3))
    shrink = np.random.default_rng(7).uniform(0.99, 1.0, grid.prob.size)  # (sub-stochastic)
    many = dataclasses.replace(grid, prob=grid.prob * shrink)
    assert np.unique(many.prob).size > 256
    for product, coded in ((grid, True), (many, False)):
        chains.clear()
        a = safety_values(product, None)
        assert len(chains) == 1 and (chains[0].palette is not None) == coded
        if coded:
            assert 1 < int(chains[0].codes[2][0]) <= 8
        with native.disabled():
            b = safety_values(product, None)
        np.testing.assert_array_equal(a.V, b.V)
        np.testing.assert_array_equal(a.Q, b.Q)
        assert a.iterations == b.iterations and a.error == b.error


def test_codes_are_checked():
    """Palettes of the wrong size, slots beyond the palette's fill and float weights given
    as codes are refused before any kernel reads them."""
    ptr, idx = np.array([0, 2], dtype=np.int32), np.array([1, 2], dtype=np.int32)
    codes = np.zeros(2, dtype=np.uint8)
    x = np.array([0.5, 1.0, 0.0])
    with pytest.raises(ValueError, match="256"):
        _k.chain_sweeps(ptr, idx, codes, x, 1, np.empty(1), np.zeros(255))
    with pytest.raises(TypeError, match="bool"):
        _k.chain_residual(ptr, idx, codes.astype(np.float64), x, np.empty(1), np.zeros(256))
    out = np.empty(1)
    pal = np.zeros(256)
    pal[1] = 0.25
    _k.chain_residual(ptr, idx, np.array([1, 1], dtype=np.uint8), x, out, pal)
    assert out[0] == 0.25 * 1.0 + 0.25 * 0.0 - 0.5
    product = build_product(translate("G !crash"), pit_grid_mdp(4, 4))
    row = 0
    args = (np.array([row]), np.array([0]), np.array([8]), product.row_ptr, product.succ,
            product.prob, np.zeros(product.n_states, dtype=np.int32), 0,
            np.zeros(8, dtype=np.int32), np.zeros(8, dtype=np.uint8))  # fmt: skip
    slots = np.full(1024, -1, dtype=np.int32)
    for fill, bad_slot in ((300, -1), (0, 0), (2, 5)):
        s = slots.copy()
        if bad_slot >= 0:
            s[17] = bad_slot
        with pytest.raises(ValueError, match="fill"):
            _k.copy_rows(*args, (np.zeros(256), s, np.array([fill])))
    with pytest.raises(ValueError, match="palette"):
        _k.copy_rows(*args, (np.zeros(10), slots, np.array([0])))
    palette, fill = np.zeros(256), np.array([0])
    assert _k.copy_rows(*args, (palette, slots.copy(), fill)) is True
    assert fill[0] >= 2 and palette[0] == 0.0  # 0.0 (the padding) first, then the row's
    full = np.arange(1, 257) / 512.0  # a palette full of other floats
    s = slots.copy()
    assert _k.copy_rows(*args, (full, s, np.array([256]))) is False


def test_row_widths_are_the_longest_action_rows():
    """row_widths gives each state's longest action row (+ lead), as the numpy strided max."""
    product = build_product(translate("G !crash"), pit_grid_mdp(9, 7, seed=3))
    n, n_a = product.n_states, product.n_actions
    want = np.diff(product.row_ptr).reshape(n, n_a).max(axis=1)
    out = np.empty(n, dtype=np.int32)
    _k.row_widths(product.row_ptr, n_a, None, 1, out)
    np.testing.assert_array_equal(out, want + 1)
    states = np.random.default_rng(3).permutation(n)[: n // 2]
    some = np.empty(states.size, dtype=np.int64)
    _k.row_widths(product.row_ptr, n_a, states, 0, some)
    np.testing.assert_array_equal(some, want[states])
    with pytest.raises(ValueError, match="out of range"):
        _k.row_widths(product.row_ptr, n_a, np.array([n]), 0, np.empty(1, dtype=np.int64))
    bad = product.row_ptr.copy()
    bad[2] = bad[3] + 1  # row 1 runs backwards
    with pytest.raises(ValueError, match="out of range"):
        _k.row_widths(bad, n_a, None, 0, np.empty(n, dtype=np.int64))
    with pytest.raises(ValueError, match="len"):
        _k.row_widths(product.row_ptr, n_a, None, 0, np.empty(n - 1, dtype=np.int64))
    with pytest.raises(ValueError, match="n_actions"):
        _k.row_widths(product.row_ptr[:-1], n_a, None, 0, np.empty(n, dtype=np.int64))
    with pytest.raises(TypeError, match="int32 or int64"):
        _k.row_widths(product.row_ptr, n_a, None, 0, np.empty(n))
    with pytest.raises(ValueError, match="lead"):
        _k.row_widths(product.row_ptr, n_a, None, 2, np.empty(n, dtype=np.int64))
