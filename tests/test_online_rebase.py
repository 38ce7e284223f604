"""The value check's base per row index (shield/online.py ``_set_table``): with a plain
``CellCounts`` store whose every change came through ``record`` the base of the rows a
re-synthesis takes is read from the kept observation arrays in one vectorized pass
(``OnlineModel._kept_samples``), and equals the store's ``samples`` row by row; the online
log, the base (in its saved order) and the final table are those of the by-name loop; any
other store, or a change past ``record``, takes the by-name loop."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_online_kept_arrays import CountedStore
from test_online_recorded import make, run
from test_online_skip import random_walk

import ltlshield.shield.online as online_module
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_base import row_totals
from ltlshield.shield.online_model import OnlineModel


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def spy_rebase(mp: pytest.MonkeyPatch, used: list[bool]) -> None:
    """After every ``_set_table``: each taken row's base is the store's ``samples`` now;
    ``used`` gets whether the kept arrays answered."""
    real_kept, real_set = OnlineModel._kept_samples, OnlineShield._set_table

    def kept(self: OnlineModel, rows: np.ndarray) -> Any:
        out = real_kept(self, rows)
        used.append(out is not None)
        return out

    def set_table(self: OnlineShield, table: Any, rows: np.ndarray) -> None:
        real_set(self, table, rows)
        n_a = len(self.actions)
        assert len(self._base) == len(self._states) * n_a  # (grown with the states)
        for r in rows.tolist():
            want = self.store.samples(self._states[r // n_a], self.actions[r % n_a])
            assert self._base[r] == want

    mp.setattr(OnlineModel, "_kept_samples", kept)
    mp.setattr(OnlineShield, "_set_table", set_table)


@pytest.mark.parametrize("on", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_base_from_the_kept_arrays_equals_the_by_name_loop(seed: int, on: bool) -> None:
    used: list[bool] = []
    with pytest.MonkeyPatch.context() as mp:
        spy_rebase(mp, used)
        log, table, shield = run(seed, 1500, on)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(OnlineModel, "_kept_samples", lambda self, rows: None)
        log0, table0, shield0 = run(seed, 1500, on)
    assert log == log0 and table == table0
    assert shield._base == shield0._base
    assert any(e.kind == "skipped" for e in shield.log)
    assert sum(used) >= len(shield.log) - sum(e.kind == "skipped" for e in shield.log) - 1


def test_other_stores_and_changes_past_record_use_the_by_name_loop() -> None:
    used: list[bool] = []
    with pytest.MonkeyPatch.context() as mp:
        spy_rebase(mp, used)
        mdp, shield = make(2, store=CountedStore())
        random_walk(shield, mdp, np.random.default_rng(2), 600)
        assert used and not any(used)  # (a CellCounts subclass: no mark)
        used.clear()
        mdp, shield = make(3)
        rng = np.random.default_rng(3)

        def poke(t: int) -> None:
            if t == 300:  # a change the model did not see through ``record``
                shield.store.record(mdp.states[0], mdp.actions[0], mdp.states[1])

        random_walk(shield, mdp, rng, 900, after_step=poke)
        # (before the change, and again once counts() re-read the rows by name; every
        # base was checked against the store by the spy)
        assert any(used)


def test_row_totals() -> None:
    r = np.array([0, 0, 2, 5, 5, 5], dtype=np.int64)
    w = np.array([1.0, 2.0, 4.0, 1.0, 1.0, 3.0])
    j = np.zeros(6, dtype=np.int32)
    at = np.array([5, 1, 0, 2, 7], dtype=np.int64)
    assert row_totals((r, j, w), at, 8).tolist() == [5, 0, 3, 4, 0]
    assert row_totals((r[:0], j[:0], w[:0]), at, 8).tolist() == [0] * 5
    assert row_totals((r, j, w), at[:0], 8).tolist() == []


def _random_kept(rng: np.random.Generator, n_rows: int) -> tuple[Any, Any]:
    """Canonical kept arrays (r ascending, integer weights) and grouped pairs."""
    m = int(rng.integers(0, 400))
    r = np.sort(rng.integers(0, n_rows, size=m)).astype(np.int64)
    w = rng.integers(1, 50, size=m).astype(np.float64)
    g = int(rng.integers(0, 100))
    gr = np.sort(rng.integers(0, n_rows, size=g)).astype(np.int64)
    gc = rng.integers(1, 9, size=g).astype(np.float64)
    return (r, np.zeros(m, np.int64), w), (gr, np.zeros(g, np.int64), gc)


@pytest.mark.parametrize("seed", range(40))
def test_row_totals_compiled_equal_numpy(seed: int) -> None:
    """``row_totals`` by the compiled ``row_sums`` (galloping per row) equals the numpy
    bincounts on random kept arrays and groups, rows sorted, shuffled, repeated or empty."""
    from ltlshield.solve import native

    if native.online() is None:
        pytest.skip("compiled kernels not built")
    rng = np.random.default_rng(seed)
    n_rows = int(rng.integers(1, 300))
    observed, groups = _random_kept(rng, n_rows)
    at = np.unique(rng.integers(0, n_rows, size=int(rng.integers(0, n_rows + 1))))
    for rows in (at, rng.permutation(at), np.repeat(at, 2), at[::-1].copy(), at[:0]):
        for g in (groups, None):
            got = row_totals(observed, rows, n_rows, g)
            with native.disabled():
                want = row_totals(observed, rows, n_rows, g)
            assert got.dtype == want.dtype == np.int64
            assert got.tolist() == want.tolist()


def test_rebase_compiled_equals_the_loop() -> None:
    """``rebase`` by the compiled ``list_put`` writes the base as the loop does (Python
    ints); bad rows are a ValueError with nothing written, a non-list base a TypeError."""
    from ltlshield.shield.online_base import rebase
    from ltlshield.solve import native

    kernel = native.online()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    rng = np.random.default_rng(5)
    base: list[float] = [0] * 50
    rows = rng.permutation(50)[:30].astype(np.int64)
    kept = rng.integers(0, 1000, size=30).astype(np.int64)
    loop = list(base)
    with native.disabled():
        rebase(loop, rows, kept, None, (), ())  # type: ignore[arg-type]
    rebase(base, rows, kept, None, (), ())  # type: ignore[arg-type]
    assert base == loop and all(type(x) is type(y) for x, y in zip(base, loop, strict=True))
    before = list(base)
    with pytest.raises(ValueError):
        kernel.list_put(base, np.array([1, 50], dtype=np.int64), kept[:2])
    with pytest.raises(ValueError):
        kernel.list_put(base, np.array([-1], dtype=np.int64), kept[:1])
    with pytest.raises(ValueError):
        kernel.list_put(base, rows, kept[:3])
    with pytest.raises(TypeError):
        kernel.list_put(tuple(base), rows, kept)
    assert base == before
    out = np.empty(1, dtype=np.int64)
    r = np.array([0, 1], dtype=np.int64)
    with pytest.raises(ValueError):
        kernel.row_sums(r, np.array([1.0, np.nan]), r[:0], np.zeros(0), r[1:], out)
    with pytest.raises(ValueError):
        kernel.row_sums(r, np.ones(2), r[:0], np.zeros(0), np.array([-1]), out)
    with pytest.raises(ValueError):
        kernel.row_sums(r, np.ones(1), r[:0], np.zeros(0), r[:1], out)
    with pytest.raises(ValueError):
        kernel.row_sums(r, np.ones(2), r[:0], np.zeros(0), r, out)


def test_shared_empty_arrays_are_read_only() -> None:
    """The online path's shared empty arrays (``online_base``'s, which the other modules
    use) cannot be written, and the checks that move no value hand out ``NO_ROWS``."""
    from ltlshield.shield import online_arrays, online_base, skipbound

    shared = [online_base.NO_ROWS, online_base.NO_MASK, online_base.NO_PROB]
    shared += [*online_base.EMPTY_GROUPS, *online_base.NO_EDGES, *online_arrays.EMPTY_GROUPS]
    for x in shared:
        assert x.size == 0 and not x.flags.writeable
        with pytest.raises(ValueError):
            x[...] = 0
    assert online_base.NO_ROWS.dtype == np.int64
    assert online_base.NO_MASK.dtype == np.bool_ and online_base.NO_PROB.dtype == np.float64
    assert online_arrays.EMPTY_GROUPS is online_base.EMPTY_GROUPS
    check = skipbound._unmoved(3)
    assert check.states is online_base.NO_ROWS and check.q is not None
    assert check.q.shape == (0, 3)
    empty = skipbound._stack([], {})
    assert empty.rows is online_base.NO_ROWS and empty.prob.dtype == np.float64
