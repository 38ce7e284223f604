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
from ltlshield.solve.qualitative import almost_sure_region, any_action
from ltlshield.solve.region_update import update_region
from ltlshield.solve.rows import reverse_graph
from ltlshield.solve.warm import alive_states, forward_closure

_g = native.growth()
needs_kernels = pytest.mark.skipif(_g is None, reason="compiled kernels not built")


def _product(seed: int) -> ProductMDP:
    if seed % 2:
        mdp = random_mdp(60 + 20 * seed, 3, seed=seed, unknown=0.1)
        return build_product(translate("G !(p & X p) & G (r -> X !r)"), mdp, restarts=True)
    return build_product(translate("G !crash"), pit_grid_mdp(9, 7, seed=seed))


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


def test_forward_and_region_kernels_check_their_input() -> None:
    if _g is None:
        pytest.skip("compiled kernels not built")
    product = _product(0)
    n, n_a = product.n_states, product.n_actions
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


def test_warm_sweeps_checks_its_input() -> None:
    if _g is None:
        pytest.skip("compiled kernels not built")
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
