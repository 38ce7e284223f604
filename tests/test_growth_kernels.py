"""The incremental re-synthesis' compiled searches (ltlshield._growth) against their numpy
paths: the product growth gives the same arrays (same numbering), the reachable-set search
the same set; bad input is a ValueError/TypeError, never a crash."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from incremental_cases import DisjointRooms, GrowingCounts, re_estimated, same_mdp, same_product

from ltlshield.automata.translate import translate
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.estimate_rows import estimate_rows
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.product_update import ProductUpdate, _Growth, update_product
from ltlshield.shield import resynth
from ltlshield.solve import native

_g = native.growth()
pytestmark = pytest.mark.skipif(_g is None, reason="compiled kernels not built")

SPEC = "G !(bad & X bad) & G (p -> X !p)"
ROOMS_SPEC = "G !crash & G !(hazard & X hazard)"


def _same_update(a: ProductUpdate, b: ProductUpdate) -> None:
    """Every array of the two updates equal, dtypes included."""
    for f in dataclasses.fields(ProductMDP):
        x, y = getattr(a.product, f.name), getattr(b.product, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
    assert a.n_old == b.n_old
    assert np.array_equal(a.changed, b.changed) and np.array_equal(a.opened, b.opened)
    assert all(np.array_equal(x, y) for x, y in zip(a.added, b.added, strict=True))


def _both(previous, mdp, rows, starts=None):
    """``update_product`` compiled and numpy; how often the kernel ran."""
    ran = []
    real = _Growth._expand_compiled

    def spy(self: _Growth) -> bool:
        ran.append(real(self))
        return ran[-1]

    _Growth._expand_compiled = spy  # type: ignore[method-assign]
    try:
        got = update_product(previous, mdp, rows, starts=starts, kernel=_g)
    finally:
        _Growth._expand_compiled = real  # type: ignore[method-assign]
    want = update_product(previous, mdp, rows, starts=starts)
    assert (got is None) == (want is None)
    if got is not None and want is not None:
        _same_update(got, want)
    return got, sum(ran)


@pytest.mark.parametrize("seed", range(8))
def test_grow_numbers_and_rows_as_numpy(seed: int) -> None:
    """Rows gaining successors, states found later: the kernel's product is numpy's."""
    case = GrowingCounts(seed, hidden=8 if seed % 2 else 0, prior=seed % 3 == 0)
    aut = translate(SPEC)
    counts = case.counts()
    mdp = estimate(counts)
    product = build_product(aut, mdp, restarts=True)
    compiled = 0
    for _ in range(8):
        rows = case.step(int(case.rng.integers(1, 6)))
        new_counts = case.counts()
        new_mdp, changed = re_estimated(counts, mdp, new_counts, rows)
        up, ran = _both(product, new_mdp, changed)
        assert up is not None
        assert same_product(up.product, build_product(aut, new_mdp, restarts=True))
        counts, mdp, product = new_counts, new_mdp, up.product
        compiled += ran
    assert compiled  # (other rounds: new pairs of known MDP states, which numpy indexes)


@pytest.mark.parametrize("seed", range(3))
def test_grow_disjoint_rooms_as_numpy(seed: int) -> None:
    """A new component with a start state per round (an online shield's new layout): the
    kernel expands it (never gives up there)."""
    case = DisjointRooms(seed)
    aut = translate(ROOMS_SPEC)
    counts = case.counts()
    mdp = estimate(counts)
    start = [mdp.states.index(case.names[0])]
    product = build_product(aut, mdp, restarts=True, initial_states=start)
    for _ in range(4):
        name = case.grow()
        rows = case.step(3)
        new_counts = case.counts()
        new_mdp, changed = re_estimated(counts, mdp, new_counts, rows)
        starts = np.array([new_mdp.states.index(name)])
        up, ran = _both(product, new_mdp, changed, starts)
        assert up is not None and ran == 1
        assert up.product.n_states > product.n_states
        start.append(int(starts[0]))
        ref = build_product(aut, new_mdp, restarts=True, initial_states=start)
        assert same_product(up.product, ref)
        counts, mdp, product = new_counts, new_mdp, up.product


@pytest.mark.parametrize("seed", range(4))
def test_reach_is_the_numpy_search(seed: int) -> None:
    product = build_product(translate("G !crash"), pit_grid_mdp(12, 9, seed=seed))
    rng = np.random.default_rng(seed)
    allowed = rng.random((product.n_states, product.n_actions)) < 0.4
    seen = rng.random(product.n_states) < 0.05
    frontier = np.flatnonzero(seen)[:3].astype(np.int64)
    got = resynth._search(product, allowed, seen.copy(), frontier)
    with native.disabled():
        want = resynth._search(product, allowed, seen.copy(), frontier)
    assert np.array_equal(got, want)
    assert got.sum() > seen.sum()


def test_kernels_check_their_input() -> None:
    assert _g is not None
    product = build_product(translate("G !crash"), pit_grid_mdp(4, 4, seed=0))
    n, n_a = product.n_states, product.n_actions
    ok = np.ones(n * n_a, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    bad = product.succ.copy()
    bad[0] = n + 5
    reach = native.kernels().reach_rows  # (resynth._search's kernel)
    with pytest.raises(ValueError, match="out of range"):
        reach(product.row_ptr, bad, ok, n_a, np.array([0]), seen.copy())
    with pytest.raises(ValueError, match="reach"):
        reach(product.row_ptr, product.succ, ok[:-1], n_a, np.array([0]), seen.copy())
    with pytest.raises(TypeError):
        reach(product.row_ptr, product.prob, ok, n_a, np.array([0]), seen.copy())
    with pytest.raises(ValueError, match="out of range"):
        reach(product.row_ptr, product.succ, ok, n_a, np.array([n]), seen.copy())
    mdp = product.mdp
    table = np.zeros(2 * n_a, dtype=np.int32)
    z = np.zeros(0, dtype=np.int64)
    args = [np.array([0], dtype=np.int64), 1, mdp.row_ptr, mdp.succ, mdp.prob, mdp.known,
            mdp.label_of, table, 1, 1, n_a, 0, np.full(1, -1, dtype=np.int64), z, z, z, z, 1,
            0]  # fmt: skip
    with pytest.raises(ValueError):  # the window covers one key only
        _g.grow(*args)
    args[4] = mdp.prob[:-1]
    with pytest.raises(ValueError, match="sizes"):
        _g.grow(*args)
    args[4], args[5] = mdp.prob, mdp.known.astype(np.int64)
    with pytest.raises(TypeError, match="known"):
        _g.grow(*args)


def test_stretch_kernels_compare_copy_and_check() -> None:
    assert _g is not None
    old = np.arange(10, dtype=np.int64)
    new = np.array([0, 1, 99, 98, 97, 4, 5, 6, 7, 8, 9], dtype=np.int64)  # row [2, 4) -> 3
    seg = (np.array([2]), np.array([4]), np.array([2]), np.array([5]))
    assert _g.equal_outside(old, new, *seg)
    assert not _g.equal_outside(old, new[:-1], *seg)  # a last stretch of another length
    changed = new.copy()
    changed[9] = -1
    assert not _g.equal_outside(old, changed, *seg)
    out = np.full(13, -5, dtype=np.int64)  # two entries of an appended row at the end
    _g.copy_outside(old, out, *seg)
    assert out.tolist() == [0, 1, -5, -5, -5, 4, 5, 6, 7, 8, 9, -5, -5]
    with pytest.raises(TypeError, match="dtype"):
        _g.equal_outside(old, new.astype(np.int32), *seg)
    with pytest.raises(ValueError, match="segments"):
        _g.equal_outside(old, new, np.array([4]), np.array([2]), *seg[2:])
    with pytest.raises(ValueError, match="one length"):
        _g.copy_outside(old, out, np.array([2, 5]), *seg[1:])
    ptr = np.array([0, 2, 2, 5], dtype=np.int64)
    got = np.empty(5, dtype=np.int64)
    _g.splice_ptr(ptr, np.array([1, 3]), np.array([4, 1]), got)
    assert got.tolist() == [0, 2, 6, 9, 10]
    with pytest.raises(ValueError, match="order"):
        _g.splice_ptr(ptr, np.array([3, 1]), np.array([4, 1]), got)
    with pytest.raises(ValueError, match="order"):
        _g.splice_ptr(ptr, np.array([1, 7]), np.array([4, 1]), got)


class _Counted:
    """The growth kernels, counting ``estimate`` calls and what they returned."""

    def __init__(self) -> None:
        self.answers: list[bool] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(_g, name)

    def estimate(self, *args: Any) -> Any:
        got = _g.estimate(*args)  # type: ignore[union-attr]
        self.answers.append(got is not None)
        return got


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("prior", [False, True])
def test_compiled_estimate_is_the_numpy_and_the_full_estimate(seed: int, prior: bool) -> None:
    """estimate_rows with the ``estimate`` kernel: the numpy path's MDP and rows, and the full
    estimate's arrays (probabilities bit for bit), states found on the way included."""
    case = GrowingCounts(seed, hidden=8, prior=prior)
    counts = case.counts()
    mdp = estimate(counts)
    spy = _Counted()
    for _ in range(8):
        rows = np.array(case.step(int(case.rng.integers(1, 8))), dtype=np.int64)
        new = case.counts()
        got = estimate_rows(counts, mdp, new, rows, kernel=spy)
        want = estimate_rows(counts, mdp, new, rows)
        assert got is not None and want is not None
        assert same_mdp(got[0], want[0]) and np.array_equal(got[1], want[1])
        assert same_mdp(got[0], estimate(new))
        counts, mdp = new, got[0]
    assert spy.answers and all(spy.answers)


def test_compiled_estimate_declines_what_numpy_decides() -> None:
    """Counts that differ outside the named rows: None on both paths; a row's successors out
    of order (not canonical): the kernel declines and the numpy path answers."""
    case = GrowingCounts(5, prior=True)
    counts = case.counts()
    mdp = estimate(counts)
    rows = case.step(6)
    new = case.counts()
    spy = _Counted()
    assert estimate_rows(counts, mdp, new, np.array(rows[1:]), kernel=spy) is None
    assert estimate_rows(counts, mdp, new, np.array(rows[1:])) is None
    assert spy.answers == [False]
    lo, hi = np.searchsorted(new.row, rows[0]), np.searchsorted(new.row, rows[0], "right")
    if hi - lo >= 2:  # swap a row's two first observations
        succ, count = new.succ.copy(), new.count.copy()
        succ[[lo, lo + 1]], count[[lo, lo + 1]] = succ[[lo + 1, lo]], count[[lo + 1, lo]]
        swapped = dataclasses.replace(new, succ=succ, count=count)
        got = estimate_rows(counts, mdp, swapped, np.array(rows), kernel=spy)
        want = estimate_rows(counts, mdp, swapped, np.array(rows))
        assert spy.answers[-1] is False and got is not None and want is not None
        assert same_mdp(got[0], want[0]) and same_mdp(got[0], estimate(new))


def test_estimate_kernel_checks_its_input() -> None:
    assert _g is not None
    r = np.array([0, 0, 1], dtype=np.int64)
    j = np.array([0, 1, 1], dtype=np.int32)
    c = np.array([1, 2, 3], dtype=np.int64)
    part = (r, j, c)
    lengths, succ, prob, known = _g.estimate(np.array([0, 1]), 2, part, part, None, None, 1)
    assert np.frombuffer(lengths, np.int64).tolist() == [2, 1]
    assert np.frombuffer(succ, np.int32).tolist() == [0, 1, 1]
    assert np.frombuffer(prob, np.float64).tolist() == [1 / 3, 2 / 3, 1.0]
    assert np.frombuffer(known, bool).tolist() == [True, True]
    with pytest.raises(ValueError, match="sorted"):
        _g.estimate(np.array([1, 0]), 2, part, part, None, None, 1)
    with pytest.raises(TypeError, match="triples"):
        _g.estimate(np.array([0]), 2, part, part, None, part, 1)
    with pytest.raises(TypeError, match="float64"):  # pseudo-counts are floats
        _g.estimate(np.array([0]), 2, part, part, part, part, 1)
    with pytest.raises(TypeError):
        _g.estimate(np.array([0]), 2, part, (r, j, c.astype(np.float64)), None, None, 1)
    assert _g.estimate(np.array([0]), 2, part, (r[:2], j[:2], c[:2]), None, None, 1) is None
    assert _g.estimate(np.array([1]), 2, part, (r, j, c[::-1].copy()), None, None, 1) is None
    z = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
    prior = (r, j, np.array([0.5, 0.5, 0.5]))
    got = _g.estimate(np.array([0]), 2, part, part, prior, prior, 1)
    assert np.frombuffer(got[2], np.float64).tolist() == [1.5 / 4, 2.5 / 4]
    assert _g.estimate(np.array([0]), 1, part, part, prior, prior, 1) is None  # succ >= n_states
    assert _g.estimate(np.array([0]), 2, part, part, z, prior, 1) is None  # row 1 differs
    assert _g.estimate(np.array([0]), 2, part, part, z, prior, 0) is not None  # (not compared)


def test_differing_kernel_flags_moved_rows_and_checks_its_input() -> None:
    assert _g is not None
    ptr = np.array([0, 2, 2, 3], dtype=np.int64)
    succ, prob = np.array([0, 1, 2], dtype=np.int32), np.array([0.5, 0.5, 1.0])
    known = np.array([True, False, True])
    rows = np.array([0, 1, 2, 3])  # row 3 is new
    lengths = np.array([2, 0, 1, 1], dtype=np.int64)
    new_succ = np.array([0, 1, 2, 0], dtype=np.int32)
    new_prob = np.array([0.5, 0.5, -0.0 + 1.0, 1.0])
    new_known = np.array([True, True, True, True])
    got = _g.differing(rows, ptr, succ, prob, known, lengths, new_succ, new_prob, new_known)
    assert np.frombuffer(got, bool).tolist() == [False, True, False, True]
    moved = new_prob.copy()
    moved[1] = np.nextafter(0.5, 1.0)
    got = _g.differing(rows, ptr, succ, prob, known, lengths, new_succ, moved, new_known)
    assert np.frombuffer(got, bool).tolist()[0]
    with pytest.raises(ValueError, match="order"):
        _g.differing(rows[::-1].copy(), ptr, succ, prob, known, lengths, new_succ, new_prob,
                     new_known)  # fmt: skip
    with pytest.raises(ValueError, match="range"):
        _g.differing(rows, ptr, succ, prob, known, lengths + 1, new_succ, new_prob, new_known)
    with pytest.raises(ValueError, match="sizes"):
        _g.differing(rows, ptr, succ, prob[:2], known, lengths, new_succ, new_prob, new_known)


def test_data_start_is_the_array_interface_address() -> None:
    """``data_start`` gives ``__array_interface__["data"][0]`` for every layout appended.py
    meets (views at an offset, reversed, strided, empty, read-only, int32/int64/float64/bool),
    refuses objects without a buffer, and ``appended._start`` gives the same with the kernel
    or without it."""
    from ltlshield.mdp import appended as ap

    base = np.arange(64, dtype=np.float64)
    ro = base.copy()
    ro.flags.writeable = False
    arrays = [base, base[5:], base[::-1], base[::3], base[:0], ro, np.zeros((4, 6))[:, 2]]
    arrays += [np.ones(9, dtype=t)[2:] for t in (np.int32, np.int64, np.bool_)]
    kept = list(ap._KERNEL)
    try:
        for kernel in (kept[0] if kept else _g, None):
            ap._KERNEL[:] = [kernel]
            for a in arrays:
                want = a.__array_interface__["data"][0]
                assert ap._start(a) == want
                if kernel is not None:
                    assert _g.data_start(a) == want
    finally:
        ap._KERNEL[:] = kept
    for bad in (None, 3, "abc", [1.0, 2.0]):
        with pytest.raises(TypeError):
            _g.data_start(bad)


def _append_chain() -> list[tuple[list[int], bool]]:
    """An appended.py workout (grow in place, copy from an older view, lock, unlock, grow
    the unlocked view): each result's items and whether it shares its predecessor's buffer."""
    from ltlshield.mdp import appended as ap

    out: list[tuple[list[int], bool]] = []
    a = ap.appended(np.arange(5, dtype=np.int64), np.array([5, 6]))
    b = ap.appended(a, np.array([7]))
    c = ap.appended(a, np.array([8]))  # a is no longer the used part: copied
    out += [(a.tolist(), False), (b.tolist(), np.shares_memory(a, b))]
    out += [(c.tolist(), np.shares_memory(a, c))]
    locked = ap.locked_buffer(16, np.int32)
    locked[:3] = [1, 2, 3]
    view = locked[:3]
    out.append(([int(ap.growable(view, 1))], ap.unlock(view)))  # locked: not growable
    d = ap.appended(view, np.array([4], dtype=np.int32))
    out.append((d.tolist(), np.shares_memory(view, d)))
    room = ap.buffer_with_room(4, np.float64)
    room[:4] = 0.5
    e = ap.appended(ap.used_part(room, 4), np.array([1.5]))
    out.append(([int(10 * x) for x in e], np.shares_memory(room, e)))
    return out


def test_appended_follows_native_disabled() -> None:
    """mdp/appended.py's own ``_growth`` (``data_start``) is off within ``native.disabled()``
    like every kernel (it reads extensions.KERNELS_OFF, not a switch of its own), and the
    numpy fallback (the array interface) gives the same appends, sharing and locks."""
    from ltlshield.mdp import appended as ap

    calls: list[int] = []

    class Spy:
        @staticmethod
        def data_start(array: np.ndarray) -> int:
            calls.append(1)
            return int(_g.data_start(array))

    kept = list(ap._KERNEL)
    try:
        ap._KERNEL[:] = [Spy]
        with_kernel = _append_chain()
        assert calls
        calls.clear()
        with native.disabled():
            assert native.growth() is None
            fallback = _append_chain()
        assert not calls
        assert fallback == with_kernel
        assert with_kernel[1][1] and not with_kernel[2][1] and with_kernel[3] == ([0], True)
    finally:
        ap._KERNEL[:] = kept


@pytest.mark.parametrize("seed", range(4))
def test_pattern_changes_counts_as_numpy_and_checks_its_input(seed: int) -> None:
    """``_growth.pattern_changes`` (online_diff's re-tabled diff) counts the states whose
    pattern number and whose set code differ, as numpy does, for int32 and int64 input;
    states or pattern numbers out of range and bad kinds are refused, never a crash."""
    assert _g is not None
    rng = np.random.default_rng(seed)
    for _ in range(50):
        m, n = int(rng.integers(1, 12)), int(rng.integers(1, 60))
        codes = rng.integers(0, m, m)
        old_of, new_of = rng.integers(0, m, n), rng.integers(0, m, n + int(rng.integers(0, 5)))
        new_of[: n // 2] = old_of[: n // 2]
        at = rng.choice(n, int(rng.integers(0, n + 1)), replace=False)
        pa, pb = old_of[at], new_of[at]
        want = (int((pa != pb).sum()), int((codes[pa] != codes[pb]).sum()))
        assert _g.pattern_changes(old_of, new_of, at, codes) == want
        small = [x.astype(np.int32) for x in (old_of, new_of, at, codes)]
        assert _g.pattern_changes(*small) == want
    one = np.zeros(3, dtype=np.int64)
    for args in (
        (one, one, np.array([3]), one),  # a state past old_of
        (one, one[:2], np.array([2]), one),  # a state past new_of
        (one, one, np.array([-1]), one),
        (one, np.array([0, 0, 5]), np.array([2]), one),  # a pattern number past set_code
        (np.array([0, 0, -1]), one, np.array([2]), one),
    ):
        with pytest.raises(ValueError):
            _g.pattern_changes(*args)
    for args in (
        (one.astype(float), one, one, one),
        (one.reshape(1, 3), one, one, one),
        (one, one, [0], one),
        (one, one, one, one.astype(bool)),
    ):
        with pytest.raises(TypeError):
            _g.pattern_changes(*args)
    with pytest.raises(TypeError):
        _g.pattern_changes(one, one, one)
