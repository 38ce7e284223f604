"""The online model's observations in index space (shield/online_model.py): ``record`` keeps
(row, successor) pairs for a plain ``CellCounts`` store, the skip test's ``row_estimates``
reads its rows from the kept arrays plus those pairs (``_recorded_rows``) and ``counts()``
folds them in (``_fold_recorded``) -- the same estimates, online log and tables as the
by-name re-read of the store, bit for bit; any other store, or a change past ``record``,
takes the by-name path."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from test_online_kept_arrays import CountedStore, assert_same, online_on, rebuilt
from test_online_skip import random_walk

import ltlshield.shield.online as online_module
import ltlshield.shield.online_arrays as online_arrays
import ltlshield.shield.online_model as online_model
from ltlshield.mdp.generate import random_mdp
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_model import OnlineModel
from ltlshield.shield.store import CellCounts
from ltlshield.solve import native


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def make(seed: int, store: Any = None) -> tuple[Any, OnlineShield]:
    mdp = random_mdp(16, 2, seed=seed, props=("bad",), label_density=0.3)
    return mdp, online_on(mdp, store=store)


def same_estimates(a: Any, b: Any) -> bool:
    return all(
        getattr(a, f).dtype == getattr(b, f).dtype
        and getattr(a, f).tobytes() == getattr(b, f).tobytes()
        for f in ("rows", "owner", "succ", "prob")
    )


def kernels(on: bool) -> contextlib.AbstractContextManager[Any]:
    return contextlib.nullcontext() if on else native.disabled()


@contextlib.contextmanager
def by_name() -> Iterator[None]:
    """Every store read by name, as before the pairs were kept (no mark ever holds)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(OnlineModel, "_mark_now", lambda self: None)
        yield


def run(seed: int, steps: int, on: bool) -> tuple[list[tuple[Any, ...]], Any, OnlineShield]:
    mdp, shield = make(seed)
    with kernels(on):
        random_walk(shield, mdp, np.random.default_rng(seed), steps)
    log = [(e.step, e.reason, e.state, e.q, e.action, e.changed, e.observations, e.kind,
            e.recomputed, e.decisions, e.not_skipped) for e in shield.log]  # fmt: skip
    assert shield.table is not None
    table = shield.table.to_dict()
    table["stats"].pop("timings")  # (the only field a run's timing changes)
    return log, table, shield


@pytest.mark.parametrize("on", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_log_and_tables_equal_the_by_name_ones(seed: int, on: bool) -> None:
    """The same walk with the pairs and with every row re-read by name: same online log
    (skips, cones, changed decisions) and the same final table, kernels on and off."""
    used: list[int] = []
    fast = OnlineModel._under_mark  # (the pairs' condition: _recorded_rows and EstimateWork)

    def counted(self: OnlineModel, want: np.ndarray) -> Any:
        out = fast(self, want)
        used.append(out)
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(OnlineModel, "_under_mark", counted)
        log, table, shield = run(seed, 1500, on)
    with by_name():
        log0, table0, shield0 = run(seed, 1500, on)
    assert log == log0 and table == table0
    assert_same(shield.counts(), shield0.counts())
    assert any(e.kind == "skipped" for e in shield.log) and sum(used) > 0


@pytest.mark.parametrize("on", [True, False])
def test_row_estimates_from_the_pairs_equal_the_by_name_ones(on: bool) -> None:
    """Mid-walk, with recorded pairs not folded in yet: ``row_estimates`` from the pairs
    equals the by-name re-read bit for bit (then the kept arrays equal a rebuild)."""
    mdp, shield = make(7)
    rng = np.random.default_rng(3)
    checked = []

    def check(t: int) -> None:
        if t % 41 or not shield._obs_new:
            return
        n_rows = len(shield._states) * mdp.n_actions
        rows = sorted(rng.choice(n_rows, size=min(8, n_rows), replace=False).tolist())
        rows = sorted(set(rows) | set(shield._obs_new[::2][:4]))  # (rows with pairs)
        with kernels(on):
            got = shield.row_estimates(rows)
        assert shield._obs_new  # not folded
        shield._obs_mark = None  # (no mark: read by name)
        with kernels(on):
            want = shield.row_estimates(rows)
        assert same_estimates(got, want)
        assert_same(shield.counts(), rebuilt(shield))
        checked.append(t)

    with kernels(on):
        random_walk(shield, mdp, rng, 1500, after_step=check)
    assert len(checked) > 10


def test_custom_store_and_changes_past_record_read_by_name() -> None:
    """A store other than a plain CellCounts keeps no pairs; a change made to the store
    past ``record`` breaks the mark: the rows are read by name (the change is seen), and
    the pairs are kept again from the next full read on."""
    mdp, shield = make(2, CountedStore())
    random_walk(shield, mdp, np.random.default_rng(0), 400)
    assert shield._obs_new is None and shield._recorded_rows(np.arange(3)) is None
    assert_same(shield.counts(), rebuilt(shield))

    mdp, shield = make(2)
    random_walk(shield, mdp, np.random.default_rng(0), 400)
    assert shield._obs_new is not None
    s0, s1, act = mdp.states[0], mdp.states[1], mdp.actions[1]
    row = shield._s_index[s0] * mdp.n_actions + 1
    shield.record(s0, act, s1)
    assert shield._recorded_rows(np.array([row])) is not None
    assert isinstance(shield.store, CellCounts)
    shield.store.record(s0, act, s0)  # past record: only the store knows
    assert shield._recorded_rows(np.array([row])) is None
    est = shield.row_estimates([row])
    weights = shield._row_weights(row)
    total = sum(weights.values())
    assert dict(zip(est.succ.tolist(), est.prob.tolist(), strict=True)) == pytest.approx(
        {j: w / total for j, w in weights.items()}
    )
    assert_same(shield.counts(), rebuilt(shield))
    shield.record(s0, act, s1)
    assert shield._recorded_rows(np.array([row])) is not None  # consistent again


def test_many_pairs_are_folded_by_record(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past ``MAX_RECORDED`` kept values ``record`` folds the pairs in (bounded memory
    between re-syntheses); the kept arrays still equal a rebuild."""
    monkeypatch.setattr(online_model, "MAX_RECORDED", 10)
    mdp, shield = make(5)
    sizes: list[int] = []
    random_walk(shield, mdp, np.random.default_rng(1), 600,
                after_step=lambda t: sizes.append(len(shield._obs_new or ())))  # fmt: skip
    assert max(sizes) <= 10
    assert_same(shield.counts(), rebuilt(shield))


@pytest.mark.parametrize("on", [True, False])
def test_many_groups_are_folded_by_the_skip_test(on: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Past ``MAX_GROUPS`` distinct unfolded pairs a skip test folds them into the kept
    arrays (the groups it reads stay small: folded first by ``_recorded_rows``; with the
    kernels, ``EstimateWork`` reads the groups with the test's new pairs merged in, and the
    test folds them right after, so no more than ``MAX_GROUPS`` are carried to the next
    test): the same online log and final table as without the fold, and the kept arrays
    still equal a rebuild."""
    log0, table0, _ = run(4, 1500, on)
    monkeypatch.setattr(online_model, "MAX_GROUPS", 3)
    sizes: list[int] = []
    fast = OnlineModel._recorded_rows

    def counted(self: OnlineModel, want: np.ndarray) -> Any:
        out = fast(self, want)
        sizes.append(-1 if out is None else int(out[0].size))
        return out

    monkeypatch.setattr(OnlineModel, "_recorded_rows", counted)
    read: list[tuple[int, int]] = []  # (groups read, the test's new pairs): EstimateWork
    carried: list[int] = []  # groups kept after each test
    taken, plain = online_arrays.EstimateWork.taken, OnlineModel._estimates_taken

    def merged(self: Any, args: Any, m: int, k: int, n: int) -> Any:
        out = taken(self, args, m, k, n)
        pairs, start = args[9], args[10]
        read.append((int(out[0][2][0].size), (len(pairs) - start) // 2))
        return out

    def after(self: OnlineModel, args: Any, m: int, k: int) -> Any:  # (once the kernel ran)
        out = plain(self, args, m, k)
        groups = self._obs_groups  # (of an older list after a fold: none carried)
        carried.append(int(groups[2][0].size) if groups and groups[0] is self._obs_new else 0)
        return out

    monkeypatch.setattr(online_arrays.EstimateWork, "taken", merged)
    monkeypatch.setattr(OnlineModel, "_estimates_taken", after)
    log, table, shield = run(4, 1500, on)
    assert log == log0 and table == table0
    if on and online_arrays.online() is not None:  # (the kernels' path)
        assert read and not sizes and max(carried) <= 3 and carried.count(0) > 0
        assert all(g <= 3 + new for g, new in read)
    else:
        assert max(sizes) <= 3 and sizes.count(0) > 0  # (folded: no group left at some tests)
    assert_same(shield.counts(), rebuilt(shield))
