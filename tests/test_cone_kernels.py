"""The warm cone's and the region update's compiled passes (ltlshield._growth:
``forward_marks``, ``region_fixpoint``) against their numpy paths on random products, and
their refusals of bad input (ValueError/TypeError, never a crash)."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.automata.translate import translate
from ltlshield.mdp.generate import pit_grid_mdp, random_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import native
from ltlshield.solve.qualitative import alive_states, almost_sure_region, any_action
from ltlshield.solve.region_update import update_region
from ltlshield.solve.rows import reverse_graph
from ltlshield.solve.warm import forward_closure

_g = native.growth()
needs_kernels = pytest.mark.skipif(_g is None, reason="compiled kernels not built")


def _product(seed: int) -> ProductMDP:
    if seed % 2:
        mdp = random_mdp(60 + 20 * seed, 3, seed=seed, unknown=0.1)
        return build_product(translate("G !(p & X p) & G (r -> X !r)"), mdp, restarts=True)
    return build_product(translate("G !crash"), pit_grid_mdp(9, 7, seed=seed))


def _sized(product: ProductMDP) -> tuple[ProductMDP, int, int]:
    """The product with its numbers of states and actions (the refusal tests' arguments)."""
    return product, product.n_states, product.n_actions


@pytest.mark.parametrize("seed", range(6))
def test_alive_states_is_any_enabled_action(seed: int) -> None:
    product = _product(seed)
    want = any_action(product.enabled, product.n_actions)
    assert np.array_equal(alive_states(product), want)


@needs_kernels
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("steps", [0, 1, 3, 40])
def test_forward_marks_is_the_numpy_closure(seed: int, steps: int) -> None:
    product = _product(seed)
    start = np.random.default_rng(seed).random(product.n_states) < 0.02
    start[0] = True
    got = forward_closure(product, start, steps)
    with native.disabled():
        want = forward_closure(product, start, steps)
    assert np.array_equal(got, want)
    assert got.dtype == np.bool_ and np.array_equal(start, start & got)
    if steps:
        assert got.sum() > start.sum()


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_region_fixpoint_is_the_numpy_rounds(seed: int) -> None:
    """From the true W with random states added back (and marked changed), both paths remove
    the same states, and land on the true W when every added state is checked."""
    product = _product(seed)
    true_w = almost_sure_region(product)
    reverse = reverse_graph(product)
    rng = np.random.default_rng(seed)
    n = product.n_states
    for share in (0.05, 0.3, 1.0):
        extra = (rng.random(n) < share) & ~true_w
        previous = true_w | extra  # a superset of W: the rounds remove what is not safe
        changed = extra | (rng.random(n) < 0.05)
        got = update_region(product, n, previous, changed, reverse)
        with native.disabled():
            want = update_region(product, n, previous, changed, reverse)
        assert np.array_equal(got, want)
        assert np.array_equal(got, true_w)


@needs_kernels
def test_forward_and_region_kernels_check_their_input() -> None:
    assert _g is not None
    product, n, n_a = _sized(_product(0))
    ptr, succ = product.row_ptr, np.ascontiguousarray(product.succ)
    rptr, rrows = reverse_graph(product)
    mark = np.zeros(n, dtype=bool)
    mark[0] = True
    bad = succ.copy()
    bad[:] = n + 3
    with pytest.raises(ValueError, match="out of range"):
        _g.forward_marks(ptr, bad, n_a, mark.copy(), 2)
    with pytest.raises(ValueError, match="sizes"):
        _g.forward_marks(ptr, succ, n_a, mark[:-1].copy(), 2)
    with pytest.raises(ValueError, match="sizes"):
        _g.forward_marks(ptr, succ, 0, mark.copy(), 2)
    with pytest.raises(ValueError, match="sizes"):
        _g.forward_marks(ptr, succ, n_a, mark.copy(), -1)
    with pytest.raises(TypeError, match="mark"):
        _g.forward_marks(ptr, succ, n_a, mark.astype(np.int64), 2)
    with pytest.raises(TypeError, match="row_ptr"):
        _g.forward_marks(ptr.astype(np.float64), succ, n_a, mark.copy(), 2)
    torn = ptr.copy()
    torn[1] = torn[-1] + 10  # a pointer past the entries
    with pytest.raises(ValueError, match="out of range"):
        _g.forward_marks(torn, succ, n_a, mark.copy(), 2)
    torn = ptr.copy()
    torn[1], torn[2] = torn[2] + 1, torn[1]  # out of order
    with pytest.raises(ValueError, match="out of range"):
        _g.forward_marks(torn, succ, n_a, mark.copy(), 5)
    region = np.ones(n, dtype=bool)
    check = np.arange(n, dtype=np.int64)
    with pytest.raises(ValueError, match="out of range"):
        _g.region_fixpoint(ptr, bad, rptr, rrows, n_a, region.copy(), check)
    with pytest.raises(ValueError, match="out of range"):
        _g.region_fixpoint(ptr, succ, rptr, rrows, n_a, region.copy(), check + 1)
    with pytest.raises(ValueError, match="sizes"):
        _g.region_fixpoint(ptr, succ, rptr[:-1], rrows, n_a, region.copy(), check)
    with pytest.raises(ValueError, match="sizes"):
        _g.region_fixpoint(ptr, succ, rptr, rrows, n_a + 1, region.copy(), check)
    into_0 = np.zeros_like(succ)  # every row leads to state 0, outside the region: all fail
    outside_0 = np.ones(n, dtype=bool)
    outside_0[0] = False
    torn_rows = np.full_like(rrows, n * n_a)  # predecessor rows past the product's rows
    with pytest.raises(ValueError, match="out of range"):
        _g.region_fixpoint(ptr, into_0, rptr, torn_rows, n_a, outside_0.copy(), check)
    torn = rptr.copy()
    torn[-2:] = rrows.size + 6, rrows.size + 5  # the last state's predecessors: torn
    with pytest.raises(ValueError, match="out of range"):
        _g.region_fixpoint(ptr, into_0, torn, rrows, n_a, outside_0.copy(), check[-1:])
    w = outside_0.copy()
    assert _g.region_fixpoint(ptr, into_0, rptr, rrows, n_a, w, check[-1:]) > 0
    with pytest.raises(TypeError, match="region"):
        _g.region_fixpoint(ptr, succ, rptr, rrows, n_a, np.ones(n, dtype=np.int32), check)
    frozen = np.ones(n, dtype=bool)
    frozen.setflags(write=False)
    with pytest.raises(TypeError, match="writable"):
        _g.region_fixpoint(ptr, succ, rptr, rrows, n_a, frozen, check)
    assert _g.region_fixpoint(ptr, succ, rptr, rrows, n_a, np.ones(n, dtype=bool),
                              check[:0]) == 0  # fmt: skip


@needs_kernels
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("horizon", [1, 2, 5, 300])
def test_warm_sweeps_are_the_numpy_sweeps(seed: int, horizon: int) -> None:
    """The restricted sweeps and final backup: the same floats bit for bit (300 steps: the
    fixpoint stop is reached)."""
    from ltlshield.solve.warm import _sweeps

    product = _product(seed)
    rng = np.random.default_rng(seed)
    alive = alive_states(product)
    upd = np.flatnonzero((rng.random(product.n_states) < 0.5) & alive).astype(np.int64)
    a_idx = np.flatnonzero(rng.random(product.n_states) < 0.3).astype(np.int64)
    got_v = alive.astype(np.float64)
    got = _sweeps(product, horizon, upd, got_v, a_idx)
    want_v = alive.astype(np.float64)
    with native.disabled():
        want = _sweeps(product, horizon, upd, want_v, a_idx)
    assert got.shape == want.shape == (a_idx.size, product.n_actions)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    assert np.array_equal(got_v.view(np.int64), want_v.view(np.int64))


@needs_kernels
def test_warm_sweeps_checks_its_input() -> None:
    assert _g is not None
    product = _product(1)
    n, n_a = product.n_states, product.n_actions
    ptr, succ, prob = product.row_ptr, np.ascontiguousarray(product.succ), product.prob
    upd, states = np.arange(n, dtype=np.int64), np.arange(3, dtype=np.int64)

    def call(p=ptr, s=succ, pr=prob, a=n_a, u=upd, v=None, steps=3, st=states, q=None):
        v = np.ones(n) if v is None else v
        q = np.empty(st.size * n_a) if q is None else q
        return _g.warm_sweeps(p, s, pr, a, u, v, steps, st, q)

    assert 0 <= call() <= 3
    with pytest.raises(ValueError, match="out of range"):
        call(s=np.full_like(succ, n))
    with pytest.raises(ValueError, match="out of range"):
        call(u=upd + 1)
    with pytest.raises(ValueError, match="out of range"):
        call(st=np.array([-1]))
    torn = ptr.copy()
    torn[1] = torn[-1] + 7
    with pytest.raises(ValueError, match="out of range"):
        call(p=torn)
    with pytest.raises(ValueError, match="sizes"):
        call(pr=prob[:-1])
    with pytest.raises(ValueError, match="sizes"):
        call(q=np.empty(2))
    with pytest.raises(ValueError, match="sizes"):
        call(v=np.ones(n - 1))
    with pytest.raises(ValueError, match="sizes"):
        call(steps=-1)
    with pytest.raises(OverflowError):  # (a C int: a fuzzed 2^40 sweeps ran for hours)
        call(steps=2**40)
    with pytest.raises(TypeError, match="prob"):
        call(pr=prob.astype(np.float32))
    with pytest.raises(TypeError, match="values"):
        frozen = np.ones(n)
        frozen.setflags(write=False)
        call(v=frozen)


@needs_kernels
def test_warm_sweeps_past_a_c_int_take_numpy_to_the_same_fixpoint() -> None:
    from ltlshield.solve.warm import MAX_KERNEL_HORIZON, _sweeps

    product = _product(3)
    alive = alive_states(product)
    upd = np.flatnonzero(alive).astype(np.int64)
    a_idx = np.arange(product.n_states, dtype=np.int64)
    short_v, long_v = alive.astype(np.float64), alive.astype(np.float64)
    short = _sweeps(product, 5000, upd, short_v, a_idx)  # the fixpoint is reached
    long = _sweeps(product, MAX_KERNEL_HORIZON + 5, upd, long_v, a_idx)  # numpy's loop
    assert np.array_equal(short, long) and np.array_equal(short_v, long_v)


@needs_kernels
@pytest.mark.parametrize("seed", range(6))
def test_owned_rows_and_row_news_are_the_numpy_answers(seed: int) -> None:
    """The product update's old rows of changed MDP rows, and the successor checks of their
    rewrites (random new successors: some keep every old one, some lose one)."""
    from ltlshield.product_update import _owned_rows, _row_news

    product = _product(seed)
    mdp, n_a = product.mdp, product.n_actions
    n_q = max(product.automaton.n_states, 1)
    rng = np.random.default_rng(seed)
    rows = np.flatnonzero(rng.random(mdp.n_states * n_a) < 0.2).astype(np.int64)
    got = _owned_rows(product, mdp, rows, n_q, _g)
    want = _owned_rows(product, mdp, rows, n_q, None)
    assert all(np.array_equal(x, y) for x, y in zip(got, want, strict=True))
    assert got[0].size > 0
    old_rows = got[0]
    ptr = product.row_ptr
    for lose in (False, True):
        pieces, lengths = [], []
        for r in old_rows.tolist():
            old = product.succ[ptr[r] : ptr[r + 1]].tolist()
            if lose and old and rng.random() < 0.3:
                old = old[1:]
            extra = rng.integers(0, product.n_states, size=int(rng.integers(0, 3))).tolist()
            row = sorted(set(old + extra))
            pieces.append(row)
            lengths.append(len(row))
        succ = np.array([s for row in pieces for s in row], dtype=np.int32)
        length = np.array(lengths, dtype=np.int64)
        a = _row_news(product, old_rows, succ, length, _g)
        b = _row_news(product, old_rows, succ, length, None)
        assert a[0] == b[0] and np.array_equal(a[1], b[1])


@needs_kernels
def test_owned_rows_and_row_news_check_their_input() -> None:
    assert _g is not None
    product, n, n_a = _sized(_product(0))
    keys, index = product.sorted_keys, np.ascontiguousarray(product.sorted_index)
    rows = np.array([0, 1, 5], dtype=np.int64)
    _g.owned_rows(rows, n_a, 1, keys, index, n)
    with pytest.raises(ValueError, match="out of order"):
        _g.owned_rows(rows[::-1].copy(), n_a, 1, keys, index, n)
    with pytest.raises(ValueError, match="out of order"):
        _g.owned_rows(np.array([0, 0]), n_a, 1, keys, index, n)
    with pytest.raises(ValueError, match="out of order"):
        _g.owned_rows(np.array([-3]), n_a, 1, keys, index, n)
    far = _g.owned_rows(np.array([2**62]), n_a, 1, keys, index, n)  # no such state: none
    assert far == (b"", b"")
    with pytest.raises(ValueError, match="out of order"):  # (its keys would overflow)
        _g.owned_rows(np.array([2**63 - 1]), n_a, 1, keys, index, n)
    with pytest.raises(ValueError, match="out of range"):
        _g.owned_rows(rows, n_a, 1, keys, np.full_like(index, n), n)
    with pytest.raises(ValueError, match="sizes"):
        _g.owned_rows(rows, n_a, 1, keys, index[:-1], n)
    with pytest.raises(ValueError, match="out of range"):  # repeated keys: more than fit
        _g.owned_rows(rows, n_a, 1, np.zeros_like(keys), index, n)
    with pytest.raises(ValueError, match="sizes"):
        _g.owned_rows(rows, 0, 1, keys, index, n)
    with pytest.raises(ValueError, match="sizes"):
        _g.owned_rows(rows, n_a, 1, keys.astype(np.int32), index, n)
    ptr, succ = product.row_ptr, np.ascontiguousarray(product.succ)
    prow = np.array([0, 1], dtype=np.int64)
    new = succ[ptr[0] : ptr[2]].copy()
    lengths = np.array([ptr[1] - ptr[0], ptr[2] - ptr[1]], dtype=np.int64)
    kept, fresh = _g.row_news(ptr, succ, prow, new, lengths)
    assert kept is True and not any(fresh)
    with pytest.raises(ValueError, match="out of range"):
        _g.row_news(ptr, succ, np.array([n * n_a, 0]), new, lengths)
    with pytest.raises(ValueError, match="out of range"):
        _g.row_news(ptr, succ, prow, new, lengths + 5)
    with pytest.raises(ValueError, match="out of range"):
        _g.row_news(ptr, succ, prow, new, lengths - 1)  # (entries left over)
    torn = ptr.copy()
    torn[1] = torn[-1] + 4
    with pytest.raises(ValueError, match="out of range"):
        _g.row_news(torn, succ, prow, new, lengths)
    with pytest.raises(ValueError, match="sizes"):
        _g.row_news(ptr, succ, prow, new, lengths[:1])


def test_appended_grows_in_place_and_never_rewrites_a_view() -> None:
    """``product_update.appended``: a chain of appends shares one buffer; a second append
    from an older view (or a full buffer, or another array) copies, so no view handed out
    ever changes."""
    from ltlshield.product_update import appended

    base = np.arange(5, dtype=np.int32)
    a = appended(base, np.array([5, 6], dtype=np.int64))
    assert a.dtype == np.int32 and a.tolist() == list(range(7)) and not a.flags.writeable
    assert not np.shares_memory(a, base)  # (not one of its views: copied)
    b = appended(a, np.array([7]))
    assert np.shares_memory(a, b) and b.tolist() == list(range(8))
    c = appended(a, np.array([70, 71]))  # a second child of a: b holds the buffer's end
    assert not np.shares_memory(c, b) and c.tolist() == [*range(7), 70, 71]
    assert a.tolist() == list(range(7)) and b.tolist() == list(range(8))
    d = appended(b, np.arange(8, 200))  # past the buffer's room: a new one
    assert d.tolist() == list(range(200)) and b.tolist() == list(range(8))
    e = appended(d, np.zeros(0, dtype=np.int32))
    assert e.tolist() == d.tolist() and np.shares_memory(d, e)
    f = appended(e, np.array([9]))
    assert f.tolist() == [*range(200), 9] and d.tolist() == list(range(200))
    with pytest.raises(ValueError):
        f[0] = 1
